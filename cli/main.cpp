// priormdm: the one command-line entry point. Thin by design: it parses, validates and calls the
// library; it is the only place where a pm::Error becomes a message and an exit code.
#include <CLI/CLI.hpp>

#include <cstdio>
#include <exception>
#include <fstream>
#include <string>

#include "data/export_bvh.h"
#include "data/export_html.h"
#include "data/export_npy.h"
#include "data/motion_file.h"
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

  std::string export_in, bvh_out, npy_out, html_out;
  auto* exporter = app.add_subcommand("export", "Convert a motion file (HDF5) to BVH, NPY or a self-contained HTML viewer");
  exporter->add_option("input", export_in, "Motion file written by a sampler (.h5)")->required()->check(CLI::ExistingFile);
  exporter->add_option("--bvh", bvh_out, "BVH path; one file per sample and person (name_s00[_p0].bvh)");
  exporter->add_option("--npy", npy_out, "NPY path: joints [S, T, 22, 3] (or [S, P, T, 22, 3])");
  exporter->add_option("--html", html_out, "HTML viewer path (plays in any browser, no network)");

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
    if (exporter->parsed()) {
      if (bvh_out.empty() && npy_out.empty() && html_out.empty())
        throw pm::Error("export: nothing to do; give at least one of --bvh, --npy, --html");
      const pm::data::MotionFile mf = pm::data::read_motion_file(export_in);
      if (!bvh_out.empty())
        for (const auto& f : pm::data::export_bvh(mf, bvh_out)) std::printf("wrote %s\n", f.c_str());
      if (!npy_out.empty()) {
        pm::data::export_npy(mf, npy_out);
        std::printf("wrote %s\n", npy_out.c_str());
      }
      if (!html_out.empty()) {
        pm::data::write_html(html_out, mf);
        std::printf("wrote %s\n", html_out.c_str());
      }
      return 0;
    }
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
