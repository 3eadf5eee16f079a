// priormdm: the one command-line entry point. Thin by design: it parses, validates and calls the
// library; it is the only place where a pm::Error becomes a message and an exit code.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>
#include <fstream>
#include <string>

#include "infer/denoise_file.h"
#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace {

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

void print_info() {
  std::printf("priormdm %s\n", PRIORMDM_VERSION);
  std::printf("cpu:          %s\n", cpu_model().c_str());
  std::printf("threads:      %d\n", pm::num_threads());
  std::printf("simd:         %s, %lld floats per vector\n", xsimd::default_arch::name(),
              static_cast<long long>(pm::simd::kWidth));
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"priormdm: human motion diffusion as a generative prior, on the CPU.\n"
               "Sequential (DoubleTake), parallel (ComMDM) and model (DiffusionBlending) composition."};
  app.set_version_flag("--version", std::string("priormdm ") + PRIORMDM_VERSION);
  int threads = 0;
  app.add_option("--threads", threads, "Worker threads for the kernels (default: all cores)")
      ->check(CLI::PositiveNumber);
  app.require_subcommand(0, 1);

  auto* info = app.add_subcommand("info", "Print the build: CPU, threads and SIMD target");

  std::string ckpt, in_path, out_path;
  auto* denoise = app.add_subcommand("denoise", "Run the denoiser once (eval mode) and write its x0 prediction: "
                                                "the parity harness for converted checkpoints");
  denoise->add_option("--checkpoint", ckpt, "Model checkpoint (.h5)")->required()->check(CLI::ExistingFile);
  denoise->add_option("--input", in_path, "IN.h5 with x_t [B,T,F], t int64 [B], text_embedding [B,clip_dim], "
                                          "optional uncond uint8 [B]")
      ->required()
      ->check(CLI::ExistingFile);
  denoise->add_option("--output", out_path, "OUT.h5 to write x0 [B,T,F] into")->required();

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  try {
    if (threads > 0) pm::set_num_threads(threads);
    if (denoise->parsed()) {
      pm::infer::denoise_file(ckpt, in_path, out_path);
      std::printf("wrote %s\n", out_path.c_str());
      return 0;
    }
    if (info->parsed() || app.get_subcommands().empty()) {
      if (app.get_subcommands().empty()) {
        std::printf("%s", app.help().c_str());
        return 0;
      }
      print_info();
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "priormdm: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
