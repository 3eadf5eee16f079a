// `priormdm eval prior`: the evaluator's scores of a prior on a corpus's test split (accuracy, FID,
// diversity, multimodality, foot skating; real motions as the ceiling); `priormdm eval doubletake`:
// naive concatenation, the first take and DoubleTake on the same packed test prompts; `priormdm
// eval commdm`: ComMDM's prefix completion and text-to-two-person evidence; `priormdm eval
// pool-doubletake`: several doubletake draws pooled. Each prints a table and can write JSON.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/progress.h"
#include "train/eval_commdm.h"
#include "train/eval_control.h"
#include "train/eval_double_take.h"
#include "train/eval_prior.h"

namespace pm::cli {

namespace {
std::unique_ptr<train::Evaluator> load_evaluator_or_explain(const std::string& path) {
  if (!std::filesystem::exists(path))
    throw Error("no evaluator at " + path + "; train one with `priormdm train classifier --data DIR --out " + path + "`");
  return std::make_unique<train::Evaluator>(path);
}

void write_json(const std::string& path, const nlohmann::json& j) {
  if (path.empty()) return;
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp);
    PM_CHECK(f.good(), "cannot write ", tmp);
    f << j.dump(2) << "\n";
    PM_CHECK(f.good(), "writing ", tmp, " failed");
  }
  std::filesystem::rename(tmp, path);
  std::printf("wrote %s\n", path.c_str());
}

// What both subcommands share: the model, the evaluator, the corpus and the JSON path.
struct EvalFiles {
  std::string data, model = default_model_path(), classifier = default_evaluator_path(), json;
};

void add_file_options(CLI::App* sub, EvalFiles& f) {
  sub->add_option("--data", f.data, "Corpus folder (test split and families.txt)")->required()->check(CLI::ExistingDirectory);
  sub->add_option("--model", f.model, "Prior checkpoint (.h5)")->capture_default_str();
  sub->add_option("--classifier", f.classifier, "Evaluator checkpoint (from `priormdm train classifier`)")
      ->capture_default_str();
}

// Loads the model and the evaluator, runs `evaluate` under a progress bar, prints its table and
// writes its JSON with the file names added. `evaluate` returns a result with table() and to_json().
template <class Evaluate>
void run_eval(const EvalFiles& f, Evaluate evaluate) {
  const auto model = load_prior(f.model);
  const auto evaluator = load_evaluator_or_explain(f.classifier);
  Progress bar("eval");
  const auto r = evaluate(*model, *evaluator, bar.callback());
  bar.finish();
  std::printf("%s", r.table().c_str());
  nlohmann::json j = r.to_json();
  j["model"] = f.model, j["classifier"] = f.classifier, j["data"] = f.data;
  write_json(f.json, j);
}
}  // namespace

void add_eval(CLI::App& app) {
  auto* eval = app.add_subcommand("eval", "Evaluation with the evaluator's classifier");
  eval->require_subcommand(1);
  struct Opts {
    train::PriorEvalOptions e;
    EvalFiles f;
  };
  auto o = std::make_shared<Opts>();
  auto* prior = eval->add_subcommand("prior", "Score a prior on a corpus's test split: accuracy, FID, diversity, "
                                              "multimodality and foot skating, against real motions");
  add_file_options(prior, o->f);
  prior->add_option("--prompts", o->e.prompts, "Test prompts (one generated sample each)")->capture_default_str()->check(CLI::PositiveNumber);
  prior->add_option("--mm-prompts", o->e.mm_prompts, "Prompts for multimodality (0: skip)")->capture_default_str();
  prior->add_option("--mm-repeats", o->e.mm_repeats, "Samples per multimodality prompt")->capture_default_str();
  prior->add_option("--steps", o->e.steps, "Sampling steps (0: the model's default)")->capture_default_str();
  prior->add_option("--guidance", o->e.guidance, "Classifier-free guidance scale")->capture_default_str();
  add_plant_feet_option(prior, o->e.foot);
  prior->add_option("--batch", o->e.batch, "Prompts per sampling batch")->capture_default_str()->check(CLI::PositiveNumber);
  prior->add_option("--seed", o->e.seed, "Seed of the prompt draw and the sampling")->capture_default_str();
  prior->add_option("--json", o->f.json, "Also write the scores as JSON here");
  add_clip_option(prior);
  prior->callback([o] {
    o->e.data = o->f.data;
    run_eval(o->f, [&](const nn::Mdm& model, const train::Evaluator& ev, ProgressFn progress) {
      o->e.progress = std::move(progress);
      train::PriorEvalResult r = train::evaluate_prior(model, ev, o->e);
      warn_unknown_words(r.unknown_words);
      return r;
    });
  });

  struct DtOpts {
    train::DoubleTakeEvalOptions e;
    EvalFiles f;
    std::string mask = "code";
  };
  auto d = std::make_shared<DtOpts>();
  d->f.model = default_double_take_model_path();  // as double-take's
  auto* dt = eval->add_subcommand("doubletake", "Compare naive concatenation, the first take and DoubleTake on test "
                                                "prompts packed into long sequences: interval accuracy and FID, "
                                                "transition jerk and foot skating");
  add_file_options(dt, d->f);
  dt->add_option("--sequences", d->e.sequences, "Long sequences per method")->capture_default_str()->check(CLI::PositiveNumber);
  dt->add_option("--intervals", d->e.intervals, "Prompts per sequence")->capture_default_str()->check(CLI::PositiveNumber);
  dt->add_option("--margin", d->e.margin, "Transition window: the handshake plus margin/2 frames each side")
      ->capture_default_str();
  add_double_take_options(dt, d->e.dt, d->mask);
  dt->add_option("--steps", d->e.dt.steps, "Sampling steps (0: the model's default)")->capture_default_str();
  dt->add_option("--guidance", d->e.dt.guidance, "Classifier-free guidance scale")->capture_default_str();
  dt->add_option("--max-rows", d->e.dt.max_rows, "Rows per network forward (0: all)")->capture_default_str();
  dt->add_option("--seed", d->e.dt.seed, "Seed of the prompt draw and the sampling")->capture_default_str();
  dt->add_option("--json", d->f.json, "Also write the scores as JSON here");
  dt->add_flag("--score-from-joints", d->e.score_from_joints,
               "Score every interval, real motion and reference motion as the clip its joints show (its features "
               "re-derived from its joints as the corpus makes a clip; not the original's, which scores the sampled "
               "features, including rotations, velocities and contacts that no output joint depends on)");
  dt->add_option("--dump", d->e.dump, "Also write each method's long motions here, as METHOD_SEQUENCE.h5")
      ->check(CLI::ExistingDirectory);
  add_clip_option(dt);
  dt->callback([d] {
    d->e.data = d->f.data;
    d->e.dt.mask = soft_mask_from(d->mask);
    run_eval(d->f, [&](const nn::Mdm& model, const train::Evaluator& ev, ProgressFn progress) {
      d->e.progress = std::move(progress);
      return train::evaluate_double_take(model, ev, d->e);
    });
  });

  struct PoolOpts {
    std::vector<std::string> files;
    std::string json;
  };
  auto po = std::make_shared<PoolOpts>();
  auto* pool = eval->add_subcommand("pool-doubletake", "Pool several `eval doubletake --json` draws: each method's "
                                                       "accuracy over all their intervals and its difference from "
                                                       "naive's, paired by interval, with its 95 % interval");
  pool->add_option("files", po->files, "eval doubletake JSON files")->required()->check(CLI::ExistingFile);
  pool->add_option("--json", po->json, "Also write the pooled scores as JSON here");
  pool->callback([po] {
    const train::PooledDoubleTake r = train::pool_double_take(po->files);
    std::printf("%s", r.table().c_str());
    write_json(po->json, r.to_json());
  });

  struct CtlOpts {
    train::ControlEvalOptions e;
    EvalFiles f;
    std::vector<std::string> models, blends;
  };
  auto k = std::make_shared<CtlOpts>();
  auto* ctl = eval->add_subcommand("control", "Joint control: trajectory, location and average error, foot skating and "
                                              "accuracy at dense and sparse keyframes, for plain inpainting, the "
                                              "fine-tuned models and their blends");
  add_file_options(ctl, k->f);
  ctl->get_option("--model")->description("The plain prior (the inpainting baseline)");
  ctl->add_option("--control-model", k->models, "Fine-tuned control model: a checkpoint or a shipped one by mask name "
                                                "(repeat)")
      ->required();
  ctl->add_option("--blend", k->blends, "A blend of --control-model entries, comma-separated (repeat)");
  ctl->add_option("--motions", k->e.motions, "Test motions (control signals)")->capture_default_str()->check(CLI::PositiveNumber);
  ctl->add_option("--densities", k->e.densities, "Keyframes per motion, comma-separated (0: every frame)")
      ->delimiter(',')
      ->capture_default_str();
  ctl->add_option("--steps", k->e.steps, "Sampling steps (0: the model's default)")->capture_default_str();
  ctl->add_option("--guidance", k->e.guidance, "Classifier-free guidance scale")->capture_default_str();
  ctl->add_option("--guidance-steps", k->e.guidance_steps, "Also evaluate each fine-tune with spatial guidance at the "
                                                           "last N steps (0: off)")
      ->capture_default_str();
  ctl->add_option("--seed", k->e.seed, "Seed of the motion draw, keyframes and sampling")->capture_default_str();
  ctl->add_option("--json", k->f.json, "Also write the scores as JSON here");
  add_clip_option(ctl);
  ctl->callback([k] {
    k->e.data = k->f.data;
    std::vector<std::unique_ptr<nn::Mdm>> owned;
    std::vector<train::ControlModel> singles;
    for (const auto& m : k->models) {
      owned.push_back(load_prior(control_model_path(m)));
      singles.push_back({m, owned.back().get()});
    }
    std::vector<std::vector<int>> blends;
    for (const auto& b : k->blends) {
      std::vector<int> members;
      std::stringstream ss(b);
      for (std::string name; std::getline(ss, name, ',');) {
        const auto it = std::find(k->models.begin(), k->models.end(), name);
        if (it == k->models.end()) throw Error("eval control: --blend " + b + " names " + name + ", which is no --control-model");
        members.push_back(static_cast<int>(it - k->models.begin()));
      }
      blends.push_back(members);
    }
    run_eval(k->f, [&](const nn::Mdm& prior, const train::Evaluator& ev, ProgressFn progress) {
      k->e.progress = std::move(progress);
      return train::evaluate_control(prior, singles, blends, ev, k->e);
    });
  });

  struct ComOpts {
    train::ComMdmEvalOptions e;
    std::string json;
    bool no_text = false, no_prefix = false;
  };
  auto c = std::make_shared<ComOpts>();
  auto* com = eval->add_subcommand("commdm", "ComMDM: prefix completion MPJPE on the validation split against the "
                                             "zero-velocity and no-block baselines; text-to-two-person interaction "
                                             "statistics against the corpus, with and without the block");
  com->add_option("--data", c->e.data, "Two-person corpus folder (validation split; labels.json for text)")
      ->required()
      ->check(CLI::ExistingDirectory);
  com->add_option("--prefix-model", c->e.prefix_models, "Prefix-mode ComMDM (repeat to compare several, e.g. "
                                                        "--max-train runs; default: the built-in one)");
  com->add_option("--text-model", c->e.text_model, "Text-mode ComMDM (default: the built-in one)");
  com->add_flag("--no-text", c->no_text, "Skip the text evaluation");
  com->add_flag("--no-prefix", c->no_prefix, "Skip the prefix evaluation");
  com->add_option("--crops", c->e.crops, "Windows per validation sequence")->capture_default_str()->check(CLI::PositiveNumber);
  com->add_option("--samples", c->e.samples, "Text scenes per interaction family")->capture_default_str()->check(CLI::PositiveNumber);
  com->add_option("--steps", c->e.steps, "Sampling steps (0: the model's default)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  com->add_option("--seed", c->e.seed, "Seed of the sampling")->capture_default_str();
  com->add_option("--json", c->json, "Also write the scores as JSON here");
  add_clip_option(com);
  com->callback([c] {
    c->e.clip = clip_option();
    if (c->no_text && c->no_prefix) throw Error("eval commdm: --no-text and --no-prefix leave nothing to evaluate");
    if (c->no_prefix) c->e.prefix_models.clear();
    else if (c->e.prefix_models.empty()) c->e.prefix_models = {default_commdm_path("prefix")};
    if (c->no_text) c->e.text_model.clear();
    else if (c->e.text_model.empty()) c->e.text_model = default_commdm_path("text");
    for (const auto& p : c->e.prefix_models)
      if (!std::filesystem::exists(p)) throw Error("eval commdm: no model at " + p);
    if (!c->e.text_model.empty() && !std::filesystem::exists(c->e.text_model))
      throw Error("eval commdm: no model at " + c->e.text_model);
    Progress bar("eval");
    c->e.progress = bar.callback();
    const train::ComMdmEvalResult r = train::evaluate_commdm(c->e);
    bar.finish();
    std::printf("%s", r.table().c_str());
    nlohmann::json j = r.to_json();
    j["prefix_models"] = c->e.prefix_models, j["text_model"] = c->e.text_model, j["data"] = c->e.data;
    write_json(c->json, j);
  });
}

}  // namespace pm::cli
