// The priormdm subcommands. Each add_* registers one subcommand on the app with its options and a
// callback that validates them and calls the library; main() only parses and reports errors.
#pragma once

#include <CLI/CLI.hpp>

#include <memory>
#include <string>
#include <vector>

#include "data/motion_file.h"
#include "infer/double_take.h"
#include "infer/foot_guidance.h"
#include "nn/mdm.h"

namespace pm::cli {

void add_info(CLI::App& app);
void add_denoise(CLI::App& app);
void add_export(CLI::App& app);
void add_pack(CLI::App& app);
void add_tokenize(CLI::App& app);
void add_dataset(CLI::App& app);
void add_train(CLI::App& app);
void add_generate(CLI::App& app);
void add_edit(CLI::App& app);
void add_eval(CLI::App& app);

void add_double_take(CLI::App& app);
void add_two_person(CLI::App& app);
void add_control(CLI::App& app);  // also `trajectory`

// Where the built-in prior and the evaluator's classifier are shipped, in the source tree.
std::string default_model_path();
// DoubleTake's default: the built-in prior continued on a corpus with two-action clips (README,
// 'DoubleTake on the built-in prior'), as the original runs DoubleTake on its own BABEL model.
std::string default_double_take_model_path();
std::string default_evaluator_path();
// The built-in ComMDM blocks: data/models/commdm_<mode>.h5, mode text or prefix.
std::string default_commdm_path(const std::string& mode);
// The shipped joint-control fine-tunes: data/models/control_<mask>.h5.
std::string default_control_path(const std::string& mask);
// A --model value of the control commands: a checkpoint path, or a shipped model's mask name.
std::string control_model_path(const std::string& model);

// --clip CLIP.h5 on a command (one per process, so one value): the CLIP file that models whose text
// encoder is CLIP need. load_prior and the two-person loader attach it; training and evaluation
// commands pass it on in their options.
void add_clip_option(CLI::App* cmd);
const std::string& clip_option();

// Loads a prior in eval mode, with --clip attached where its text encoder is CLIP; a missing file gets an error that says so (and, for the default path,
// that the checkout lacks the built-in prior).
std::unique_ptr<nn::Mdm> load_prior(const std::string& path);
// Prints the prompt words that the model's vocabulary lacks, by name, to stderr.
void warn_unknown_words(const std::vector<std::string>& unknown);

// The DoubleTake options that `double-take` and `eval doubletake` share: --handshake, --blend,
// --skip-steps, --soft-mask code|paper (into *mask; apply it with soft_mask_from), --m-hard, --m-soft.
void add_double_take_options(CLI::App* cmd, infer::DoubleTakeOptions& d, std::string& mask);
infer::SoftMask soft_mask_from(const std::string& mask);

// --plant-feet N of the sampling commands that plant feet (infer/foot_guidance.h): the last N
// sampling steps, kPlantFeetSteps unless given; 0: off (the original's sampler).
constexpr int64_t kPlantFeetSteps = 10;
void add_plant_feet_option(CLI::App* cmd, infer::FootGuidanceOptions& foot);

// --out (required), --html, --bvh, --npy of the sampling commands.
struct MotionOutputs {
  std::string out, html, bvh, npy;
};
void add_output_options(CLI::App* cmd, MotionOutputs& out);
void write_outputs(const data::MotionFile& mf, const MotionOutputs& out);

}  // namespace pm::cli
