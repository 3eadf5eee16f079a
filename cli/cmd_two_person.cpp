// `priormdm two-person`: parallel composition with ComMDM: text to two (or more) persons, or
// prefix completion of a multi-person motion file. The built-in blocks (text and prefix mode,
// trained on the built-in prior and the procedural corpus's pairs) are the defaults.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/progress.h"
#include "infer/two_person.h"

namespace pm::cli {

std::string default_commdm_path(const std::string& mode) {
  return std::string(PRIORMDM_SOURCE_DIR) + "/data/models/commdm_" + mode + ".h5";
}

std::unique_ptr<nn::ComMdm> load_commdm_model(const std::string& path, const std::string& mode) {
  if (!std::filesystem::exists(path))
    throw Error("no ComMDM model at " + path +
                (path == default_commdm_path(mode) ? " (the built-in " + mode + " block is missing from this checkout)"
                                                    : ""));
  std::unique_ptr<nn::ComMdm> model = nn::load_commdm(path);
  nn::attach_clip(*model, clip_option());
  model->eval();
  return model;
}

void add_two_person(CLI::App& app) {
  struct Opts {
    infer::MultiPersonOptions m;
    std::vector<std::string> texts;
    std::string prefix, model, group = "chain";
    double seconds = 0;
    int64_t frames = 0;
    bool no_block = false;
    MotionOutputs out;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("two-person", "Two-person motion (ComMDM): from text, or completing the prefix of a "
                                               "two-person motion file");
  auto* text = cmd->add_option("--text", o->texts, "Prompt for the scene (repeat for several)");
  auto* prefix_opt = cmd->add_option("--prefix", o->prefix, "Complete this multi-person motion file (with /features and /canon, e.g. "
                                         "from `priormdm dataset pairs` or an earlier two-person run)")
      ->excludes(text)
      ->check(CLI::ExistingFile);
  auto* persons = cmd->add_option("--persons", o->m.persons, "Persons per scene (text mode; the block was trained on "
                                                             "pairs: see --group for more)")
                      ->capture_default_str()
                      ->excludes(prefix_opt)
                      ->check(CLI::Range(int64_t{2}, int64_t{16}));
  cmd->add_option("--group", o->group, "How more than 2 persons meet: chain (person k paired with person k-1, "
                                       "each pair as the block was trained) or mean (each reads the mean of the "
                                       "others)")
      ->capture_default_str()
      ->check(CLI::IsMember({"chain", "mean"}))
      ->needs(persons);
  auto* sec = cmd->add_option("--seconds", o->seconds, "Length in seconds (20 fps; default 6 for text, 4 for prefix)")
                  ->check(CLI::PositiveNumber);
  cmd->add_option("--frames", o->frames, "Length in frames")->excludes(sec)->check(CLI::PositiveNumber);
  cmd->add_option("--prefix-frames", o->m.prefix, "Known frames after the canon frame (prefix mode; default: the "
                                                  "block's training prefix, 20)")
      ->excludes(text)
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--samples", o->m.samples, "Samples per prompt or input scene")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o->m.seed, "Random seed")->capture_default_str();
  cmd->add_option("--steps", o->m.steps, "Sampling steps (respaced; 0: the model's default)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--no-block", o->no_block, "Baseline: the frozen priors alone, without the communication block");
  cmd->add_option("--model", o->model, "ComMDM checkpoint (default: the built-in text or prefix block)");
  add_output_options(cmd, o->out);
  add_clip_option(cmd);
  cmd->callback([o] {
    const bool prefix = !o->prefix.empty();
    if (!prefix && o->texts.empty()) throw Error("two-person: give --text \"...\" or --prefix FILE");
    const std::string mode = prefix ? "prefix" : "text";
    const auto model = load_commdm_model(o->model.empty() ? default_commdm_path(mode) : o->model, mode);
    o->m.frames = o->frames > 0 ? o->frames : static_cast<int64_t>(std::lround((o->seconds > 0 ? o->seconds : prefix ? 4.0 : 6.0) * 20));
    o->m.block = !o->no_block;
    o->m.group = o->group == "mean" ? infer::Group::mean : infer::Group::chain;
    Progress bar("sampling");
    o->m.progress = bar.callback();
    std::vector<std::string> unknown;
    data::MotionFile mf = prefix ? infer::complete_prefix(*model, data::read_motion_file(o->prefix), o->m)
                                 : infer::multi_person_text(*model, o->texts, o->m, &unknown);
    bar.finish();
    warn_unknown_words(unknown);
    std::printf("%lld scenes of %lld persons, %lld frames\n", static_cast<long long>(mf.num_samples()),
                static_cast<long long>(mf.num_persons()), static_cast<long long>(mf.num_frames()));
    write_outputs(mf, o->out);
  });
}

}  // namespace pm::cli
