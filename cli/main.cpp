// priormdm: the one command-line entry point. Thin by design: each subcommand (cli/cmd_*.cpp)
// parses, validates and calls the library; this is the only place where an error becomes a
// message and an exit code.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>
#include <string>

#include "cli/commands.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/ops/matmul.h"
#include "tensor/parallel.h"

int main(int argc, char** argv) {
  CLI::App app{"priormdm: human motion diffusion as a generative prior, on the CPU.\n"
               "Sequential (DoubleTake), parallel (ComMDM) and model (DiffusionBlending) composition."};
  app.set_version_flag("--version", std::string("priormdm ") + PRIORMDM_VERSION);
  int threads = 0;
  app.add_option("--threads", threads, "Worker threads for the kernels (default: all cores)")
      ->check(CLI::PositiveNumber)
      ->each([](const std::string& v) { pm::set_num_threads(std::stoi(v)); });
  // bf16 is the default where the CPU has AVX512-BF16: it passed its gates (x0 within 1e-2 of
  // PyTorch fp32 on the parity fixtures; the built-in prior's accuracy and FID within seed noise,
  // bench/NOTES.md). --precision fp32 is the exact path.
  if (pm::kernels::bf16_supported()) pm::set_inference_precision(pm::Precision::kBf16);
  app.add_option("--precision", "Linear layers when sampling: bf16 (AVX512-BF16, weights packed once; the default "
                                "where the CPU has it) or fp32 (exact). Training and `denoise` stay fp32 unless asked")
      ->default_str(pm::kernels::bf16_supported() ? "bf16" : "fp32")
      ->check(CLI::IsMember({"fp32", "bf16"}))
      ->each([](const std::string& v) { pm::set_inference_precision(pm::parse_precision(v)); });
  pm::cli::add_info(app);
  pm::cli::add_dataset(app);
  pm::cli::add_denoise(app);
  pm::cli::add_export(app);
  pm::cli::add_pack(app);
  pm::cli::add_tokenize(app);
  pm::cli::add_train(app);
  pm::cli::add_generate(app);
  pm::cli::add_edit(app);
  pm::cli::add_double_take(app);
  pm::cli::add_two_person(app);
  pm::cli::add_control(app);
  pm::cli::add_eval(app);
  app.require_subcommand(0, 1);
  try {
    app.parse(argc, argv);
    if (app.get_subcommands().empty()) std::printf("%s", app.help().c_str());
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "priormdm: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
