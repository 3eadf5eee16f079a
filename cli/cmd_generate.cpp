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
std::string default_double_take_model_path() {
  return std::string(PRIORMDM_SOURCE_DIR) + "/data/models/prior_doubletake.h5";
}
std::string default_evaluator_path() { return std::string(PRIORMDM_SOURCE_DIR) + "/data/models/evaluator.h5"; }

namespace {
std::string g_clip;
}  // namespace

void add_clip_option(CLI::App* cmd) {
  cmd->add_option("--clip", g_clip, "CLIP file (tools/convert_checkpoint.py clip) for models whose text encoder is "
                                    "CLIP (converted official checkpoints)")
      ->check(CLI::ExistingFile);
}
const std::string& clip_option() { return g_clip; }

std::unique_ptr<nn::Mdm> load_prior(const std::string& path) {
  if (!std::filesystem::exists(path))
    throw Error("no model at " + path +
                (path == default_model_path() || path == default_double_take_model_path()
                     ? " (a built-in model is missing from this checkout)"
                     : ""));
  std::unique_ptr<nn::Mdm> model = nn::load_mdm(path);
  nn::attach_clip(*model, g_clip);
  model->eval();
  return model;
}

void warn_unknown_words(const std::vector<std::string>& unknown) {
  if (unknown.empty()) return;
  std::string words;
  for (const auto& w : unknown) words += (words.empty() ? "'" : ", '") + w + "'";
  std::fprintf(stderr, "warning: words not in the model's vocabulary (encoded as unknown): %s\n", words.c_str());
}

void write_outputs(const data::MotionFile& mf, const MotionOutputs& out) {
  data::write_motion_file(out.out, mf);
  std::printf("wrote %s\n", out.out.c_str());
  if (!out.html.empty()) data::write_html(out.html, mf), std::printf("wrote %s\n", out.html.c_str());
  if (!out.npy.empty()) data::export_npy(mf, out.npy), std::printf("wrote %s\n", out.npy.c_str());
  if (!out.bvh.empty())
    for (const auto& f : data::export_bvh(mf, out.bvh)) std::printf("wrote %s\n", f.c_str());
}

void add_output_options(CLI::App* cmd, MotionOutputs& out) {
  cmd->add_option("--out", out.out, "Motion file to write (.h5)")->required();
  cmd->add_option("--html", out.html, "Also write the HTML viewer here");
  cmd->add_option("--bvh", out.bvh, "Also write BVH files (name_s00.bvh, ...)");
  cmd->add_option("--npy", out.npy, "Also write joints as .npy");
}

void add_plant_feet_option(CLI::App* cmd, infer::FootGuidanceOptions& foot) {
  foot.from_step = kPlantFeetSteps;
  cmd->add_option("--plant-feet", foot.from_step,
                  "Hold feet still where they touch the floor, in the last N sampling steps (0: off)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
}

void add_generate(CLI::App& app) {
  struct Opts {
    infer::GenerateOptions g;
    std::vector<std::string> texts;
    double seconds = 0;
    int64_t frames = 0;
    std::string model = default_model_path();
    MotionOutputs out;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("generate", "Text to motion with a prior (the built-in one by default)");
  cmd->add_option("--text", o->texts, "Prompt (repeat for several)")->required();
  auto* sec = cmd->add_option("--seconds", o->seconds, "Length in seconds (20 fps)");
  cmd->add_option("--frames", o->frames, "Length in frames")->excludes(sec);
  cmd->add_option("--samples", o->g.samples, "Samples per prompt")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o->g.seed, "Random seed")->capture_default_str();
  cmd->add_option("--steps", o->g.steps, "Sampling steps (respaced; 0: the model's default)")->capture_default_str();
  cmd->add_option("--guidance", o->g.guidance, "Classifier-free guidance scale")->capture_default_str();
  add_plant_feet_option(cmd, o->g.foot);
  cmd->add_option("--model", o->model, "Prior checkpoint (.h5)")->capture_default_str();
  add_output_options(cmd, o->out);
  add_clip_option(cmd);
  cmd->callback([o] {
    const std::unique_ptr<nn::Mdm> model = load_prior(o->model);
    o->g.texts = o->texts;
    const int64_t frames = o->frames > 0 ? o->frames : static_cast<int64_t>(std::lround((o->seconds > 0 ? o->seconds : 6.0) * 20));
    o->g.frames = {frames};
    Progress bar("sampling");
    o->g.progress = bar.callback();
    std::vector<std::string> unknown;
    data::MotionFile mf = infer::generate(*model, o->g, &unknown);
    bar.finish();
    warn_unknown_words(unknown);
    write_outputs(mf, o->out);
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
  cmd->add_option("--steps", o->e.steps, "Sampling steps (respaced; 0: the model's default)")->capture_default_str();
  cmd->add_option("--guidance", o->e.guidance, "Classifier-free guidance scale (with --text)")->capture_default_str();
  cmd->add_option("--model", o->model, "Prior checkpoint (.h5)")->capture_default_str();
  cmd->add_option("--out", o->out, "Motion file to write (.h5)")->required();
  cmd->add_option("--html", o->html, "Also write the HTML viewer here");
  add_clip_option(cmd);
  cmd->callback([o] {
    const std::unique_ptr<nn::Mdm> model = load_prior(o->model);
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
