// `priormdm eval prior`: the evaluator's scores of a prior on a corpus's test split (accuracy, FID,
// diversity, multimodality, foot skating; real motions as the ceiling), printed and written as JSON.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "cli/commands.h"
#include "cli/progress.h"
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
}

}  // namespace pm::cli
