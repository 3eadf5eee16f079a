// `priormdm generate`: text to motion with a prior, written as a motion file and optionally
// exported (HTML viewer, BVH, NPY); `priormdm edit`: MDM's editing by inpainting.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "cli/commands.h"
#include "cli/progress.h"
#include "data/export_bvh.h"
#include "data/export_html.h"
#include "data/export_npy.h"
#include "infer/edit.h"
#include "infer/generate.h"

namespace pm::cli {

std::string default_model_path() { return std::string(PRIORMDM_SOURCE_DIR) + "/data/models/prior.h5"; }
std::string default_evaluator_path() { return std::string(PRIORMDM_SOURCE_DIR) + "/data/models/evaluator.h5"; }

void add_generate(CLI::App& app) {
  struct Opts {
    infer::GenerateOptions g;
    std::vector<std::string> texts;
    double seconds = 0;
    int64_t frames = 0;
    std::string model = default_model_path(), out, html, bvh, npy;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("generate", "Text to motion with a prior (the built-in one by default)");
  cmd->add_option("--text", o->texts, "Prompt (repeat for several)")->required();
  auto* sec = cmd->add_option("--seconds", o->seconds, "Length in seconds (20 fps)");
  cmd->add_option("--frames", o->frames, "Length in frames")->excludes(sec);
  cmd->add_option("--samples", o->g.samples, "Samples per prompt")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o->g.seed, "Random seed")->capture_default_str();
  cmd->add_option("--steps", o->g.steps, "Sampling steps (respaced; 0: the model's full process)")->capture_default_str();
  cmd->add_option("--guidance", o->g.guidance, "Classifier-free guidance scale")->capture_default_str();
  cmd->add_option("--model", o->model, "Prior checkpoint (.h5)")->capture_default_str();
  cmd->add_option("--out", o->out, "Motion file to write (.h5)")->required();
  cmd->add_option("--html", o->html, "Also write the HTML viewer here");
  cmd->add_option("--bvh", o->bvh, "Also write BVH files (name_s00.bvh, ...)");
  cmd->add_option("--npy", o->npy, "Also write joints as .npy");
  cmd->callback([o] {
    if (!std::filesystem::exists(o->model))
      throw Error("generate: no model at " + o->model +
                  (o->model == default_model_path() ? " (the built-in prior is not shipped yet: pass --model CKPT.h5)" : ""));
    const std::unique_ptr<nn::Mdm> model = nn::load_mdm(o->model);
    model->eval();
    o->g.texts = o->texts;
    const int64_t frames = o->frames > 0 ? o->frames : static_cast<int64_t>(std::lround((o->seconds > 0 ? o->seconds : 6.0) * 20));
    o->g.frames = {frames};
    Progress bar("sampling");
    o->g.progress = bar.callback();
    std::vector<std::string> unknown;
    data::MotionFile mf = infer::generate(*model, o->g, &unknown);
    bar.finish();
    if (!unknown.empty()) {
      std::string words;
      for (const auto& w : unknown) words += (words.empty() ? "'" : ", '") + w + "'";
      std::fprintf(stderr, "warning: words not in the model's vocabulary (encoded as unknown): %s\n", words.c_str());
    }
    data::write_motion_file(o->out, mf);
    std::printf("wrote %s\n", o->out.c_str());
    if (!o->html.empty()) data::write_html(o->html, mf), std::printf("wrote %s\n", o->html.c_str());
    if (!o->npy.empty()) data::export_npy(mf, o->npy), std::printf("wrote %s\n", o->npy.c_str());
    if (!o->bvh.empty())
      for (const auto& f : data::export_bvh(mf, o->bvh)) std::printf("wrote %s\n", f.c_str());
  });
}

}  // namespace pm::cli

namespace pm::cli {

void add_edit(CLI::App& app) {
  struct Opts {
    infer::EditOptions e;
    std::string model = default_model_path(), in, out, html;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("edit", "Edit a motion by inpainting: in_between, upper_body or prefix completion");
  cmd->add_option("input", o->in, "Motion file with /features (from generate or a dataset)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--mode", o->e.mode, "in_between, upper_body, prefix, or comma-separated mask names")->capture_default_str();
  cmd->add_option("--text", o->e.text, "Text for the generated part (default: unconditional)");
  cmd->add_option("--prefix-frames", o->e.mask.prefix_length, "Frames kept by prefix")->capture_default_str();
  cmd->add_option("--samples", o->e.samples, "Samples per input motion")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o->e.seed, "Random seed")->capture_default_str();
  cmd->add_option("--steps", o->e.steps, "Sampling steps (respaced; 0: the full process)")->capture_default_str();
  cmd->add_option("--guidance", o->e.guidance, "Classifier-free guidance scale (with --text)")->capture_default_str();
  cmd->add_option("--model", o->model, "Prior checkpoint (.h5)")->capture_default_str();
  cmd->add_option("--out", o->out, "Motion file to write (.h5)")->required();
  cmd->add_option("--html", o->html, "Also write the HTML viewer here");
  cmd->callback([o] {
    if (!std::filesystem::exists(o->model))
      throw Error("edit: no model at " + o->model +
                  (o->model == default_model_path() ? " (the built-in prior is not shipped yet: pass --model CKPT.h5)" : ""));
    const std::unique_ptr<nn::Mdm> model = nn::load_mdm(o->model);
    model->eval();
    Progress bar("editing");
    o->e.progress = bar.callback();
    data::MotionFile mf = infer::edit(*model, data::read_motion_file(o->in), o->e);
    bar.finish();
    data::write_motion_file(o->out, mf);
    std::printf("wrote %s\n", o->out.c_str());
    if (!o->html.empty()) data::write_html(o->html, mf), std::printf("wrote %s\n", o->html.c_str());
  });
}

}  // namespace pm::cli
