// `priormdm eval prior`: the evaluator's scores of a prior on a corpus's test split (accuracy, FID,
// diversity, multimodality, foot skating; real motions as the ceiling); `priormdm eval doubletake`:
// naive concatenation, the first take and DoubleTake on the same packed test prompts. Both print a
// table and can write JSON.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "cli/commands.h"
#include "cli/progress.h"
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
}  // namespace

void add_eval(CLI::App& app) {
  auto* eval = app.add_subcommand("eval", "Evaluation with the evaluator's classifier");
  eval->require_subcommand(1);
  struct Opts {
    train::PriorEvalOptions e;
    std::string model = default_model_path(), classifier = default_evaluator_path(), json;
  };
  auto o = std::make_shared<Opts>();
  auto* prior = eval->add_subcommand("prior", "Score a prior on a corpus's test split: accuracy, FID, diversity, "
                                              "multimodality and foot skating, against real motions");
  prior->add_option("--data", o->e.data, "Corpus folder (test split and families.txt)")->required()->check(CLI::ExistingDirectory);
  prior->add_option("--model", o->model, "Prior checkpoint (.h5)")->capture_default_str();
  prior->add_option("--classifier", o->classifier, "Evaluator checkpoint (from `priormdm train classifier`)")
      ->capture_default_str();
  prior->add_option("--prompts", o->e.prompts, "Test prompts (one generated sample each)")->capture_default_str()->check(CLI::PositiveNumber);
  prior->add_option("--mm-prompts", o->e.mm_prompts, "Prompts for multimodality (0: skip)")->capture_default_str();
  prior->add_option("--mm-repeats", o->e.mm_repeats, "Samples per multimodality prompt")->capture_default_str();
  prior->add_option("--steps", o->e.steps, "Sampling steps (0: the model's default)")->capture_default_str();
  prior->add_option("--guidance", o->e.guidance, "Classifier-free guidance scale")->capture_default_str();
  prior->add_option("--batch", o->e.batch, "Prompts per sampling batch")->capture_default_str()->check(CLI::PositiveNumber);
  prior->add_option("--seed", o->e.seed, "Seed of the prompt draw and the sampling")->capture_default_str();
  prior->add_option("--json", o->json, "Also write the scores as JSON here");
  prior->callback([o] {
    const auto model = load_prior(o->model);
    const auto evaluator = load_evaluator_or_explain(o->classifier);
    Progress bar("eval");
    o->e.progress = bar.callback();
    const train::PriorEvalResult r = train::evaluate_prior(*model, *evaluator, o->e);
    bar.finish();
    warn_unknown_words(r.unknown_words);
    std::printf("%s", r.table().c_str());
    nlohmann::json j = r.to_json();
    j["model"] = o->model, j["classifier"] = o->classifier, j["data"] = o->e.data;
    write_json(o->json, j);
  });

  struct DtOpts {
    train::DoubleTakeEvalOptions e;
    std::string model = default_model_path(), classifier = default_evaluator_path(), json;
  };
  auto d = std::make_shared<DtOpts>();
  auto* dt = eval->add_subcommand("doubletake", "Compare naive concatenation, the first take and DoubleTake on test "
                                                "prompts packed into long sequences: interval accuracy and FID, "
                                                "transition jerk and foot skating");
  dt->add_option("--data", d->e.data, "Corpus folder (test split and families.txt)")->required()->check(CLI::ExistingDirectory);
  dt->add_option("--model", d->model, "Prior checkpoint (.h5)")->capture_default_str();
  dt->add_option("--classifier", d->classifier, "Evaluator checkpoint")->capture_default_str();
  dt->add_option("--sequences", d->e.sequences, "Long sequences per method")->capture_default_str()->check(CLI::PositiveNumber);
  dt->add_option("--intervals", d->e.intervals, "Prompts per sequence")->capture_default_str()->check(CLI::PositiveNumber);
  dt->add_option("--margin", d->e.margin, "Transition window: the handshake plus margin/2 frames each side")
      ->capture_default_str();
  dt->add_option("--handshake", d->e.dt.handshake, "Handshake frames")->capture_default_str();
  dt->add_option("--blend", d->e.dt.blend, "Second-take ramp frames")->capture_default_str();
  dt->add_option("--steps", d->e.dt.steps, "Sampling steps (0: the model's default)")->capture_default_str();
  dt->add_option("--guidance", d->e.dt.guidance, "Classifier-free guidance scale")->capture_default_str();
  dt->add_option("--max-rows", d->e.dt.max_rows, "Rows per network forward (0: all)")->capture_default_str();
  dt->add_option("--seed", d->e.dt.seed, "Seed of the prompt draw and the sampling")->capture_default_str();
  dt->add_option("--json", d->json, "Also write the scores as JSON here");
  dt->callback([d] {
    const auto model = load_prior(d->model);
    const auto evaluator = load_evaluator_or_explain(d->classifier);
    Progress bar("eval");
    d->e.progress = bar.callback();
    const train::DoubleTakeEvalResult r = train::evaluate_double_take(*model, *evaluator, d->e);
    bar.finish();
    std::printf("%s", r.table().c_str());
    nlohmann::json j = r.to_json();
    j["model"] = d->model, j["classifier"] = d->classifier, j["data"] = d->e.data;
    write_json(d->json, j);
  });
}

}  // namespace pm::cli
