// The priormdm subcommands. Each add_* registers one subcommand on the app with its options and a
// callback that validates them and calls the library; main() only parses and reports errors.
#pragma once

#include <CLI/CLI.hpp>

#include <string>

namespace pm::cli {

void add_info(CLI::App& app);
void add_denoise(CLI::App& app);
void add_export(CLI::App& app);
void add_pack(CLI::App& app);
void add_dataset(CLI::App& app);
void add_train(CLI::App& app);
void add_generate(CLI::App& app);
void add_edit(CLI::App& app);
void add_eval(CLI::App& app);

// Where the built-in prior and the evaluator's classifier are shipped, in the source tree.
std::string default_model_path();
std::string default_evaluator_path();

}  // namespace pm::cli
