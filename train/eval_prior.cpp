// See eval_prior.h.
#include "train/eval_prior.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <set>

#include "data/distribution_metrics.h"
#include "data/humanml_dataset.h"
#include "data/metrics.h"
#include "data/motion_repr.h"
#include "infer/diffusion.h"
#include "infer/generate.h"
#include "train/train_classifier.h"

namespace pm::train {

namespace {

double mean_foot_skating(const Tensor& features, const std::vector<int64_t>& lengths) {
  const Tensor joints = data::recover_from_ric(features);  // (N, T, 22, 3)
  const int64_t N = joints.size(0), T = joints.size(1), per_frame = 22 * 3;
  double total = 0;
  for (int64_t i = 0; i < N; ++i) {
    const int64_t n = lengths[static_cast<size_t>(i)];
    if (n < 2) continue;
    Tensor one = Tensor::zeros(Shape{n, 22, 3});
    std::memcpy(one.data(), joints.data() + i * T * per_frame, static_cast<size_t>(n * per_frame) * sizeof(float));
    total += data::foot_skating_ratio(one);
  }
  return N ? total / static_cast<double>(N) : 0.0;
}

std::string fmt(double v, const char* f = "%.3f") {
  char b[32];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

}  // namespace

RealSet real_set(const data::HumanMLDataset& ds, const std::vector<int64_t>& indices, Generator& rng) {
  const int64_t N = static_cast<int64_t>(indices.size()), T = ds.options().max_motion_length, F = ds.mean().numel();
  RealSet r;
  r.features = Tensor::zeros(Shape{N, T, F});
  for (int64_t i = 0; i < N; ++i) {
    const auto item = ds.get(indices[static_cast<size_t>(i)], rng);
    std::memcpy(r.features.data() + i * T * F, item.motion.data(), static_cast<size_t>(T * F) * sizeof(float));
    r.lengths.push_back(item.length);
    r.captions.push_back(item.caption);
    r.names.push_back(item.name);
  }
  r.features = data::denormalize(r.features, ds.mean(), ds.std_dev());
  return r;
}

SetScores score_set(const Evaluator& evaluator, const Tensor& features, const std::vector<int64_t>& lengths,
                    const std::vector<int64_t>& labels, const Tensor& reference, int64_t diversity_pairs, uint64_t seed,
                    std::vector<int64_t>* predicted) {
  PM_CHECK(labels.size() == lengths.size(), "score_set: expected one label per motion (", lengths.size(), "), got ",
           labels.size());
  const Evaluator::Output out = evaluator.run(features, lengths);
  SetScores s;
  s.count = static_cast<int64_t>(labels.size());
  int64_t correct = 0;
  for (size_t i = 0; i < labels.size(); ++i) correct += out.predicted[i] == labels[i];
  s.accuracy = s.count ? static_cast<double>(correct) / static_cast<double>(s.count) : 0.0;
  s.fid = data::frechet_distance(out.embedding, reference);
  Generator rng(seed);
  s.diversity = data::diversity(out.embedding, diversity_pairs, rng);
  s.foot_skating = mean_foot_skating(features, lengths);
  if (predicted) *predicted = out.predicted;
  return s;
}

PriorEvalResult evaluate_prior(const nn::Mdm& model, const Evaluator& evaluator, const PriorEvalOptions& opt) {
  PM_CHECK(opt.prompts >= 2, "eval prior: expected at least 2 prompts, got ", opt.prompts);
  PM_CHECK(opt.mm_prompts >= 0 && opt.mm_prompts <= opt.prompts && (opt.mm_prompts == 0 || opt.mm_repeats >= 2),
           "eval prior: multimodality needs 0 <= prompts (", opt.mm_prompts, ") <= ", opt.prompts,
           " and at least 2 repeats (", opt.mm_repeats, ")");
  PM_CHECK(opt.batch >= 1, "eval prior: expected a batch of at least 1, got ", opt.batch);
  const std::string fam_path = opt.data + "/families.txt";
  const auto families = read_families(fam_path);
  data::HumanMLDataset test(opt.data, "test");
  PM_CHECK(test.size() >= 2 * opt.prompts, "eval prior: ", opt.data, " has ", test.size(), " test items; ", opt.prompts,
           " prompts need at least ", 2 * opt.prompts, " (as many again for the reference set)");

  // The prompt set P and the reference set R: a seeded shuffle of the test items, split.
  const std::vector<int64_t> order = data::shuffled_indices(test.size(), opt.seed, 0);
  const std::vector<int64_t> p_idx(order.begin(), order.begin() + opt.prompts), r_idx(order.begin() + opt.prompts, order.end());
  Generator draw(opt.seed + 17);
  const RealSet prompts = real_set(test, p_idx, draw);
  const RealSet reference = real_set(test, r_idx, draw);
  std::vector<int64_t> labels;
  for (const auto& n : prompts.names) labels.push_back(evaluator.class_index(family_of(families, n, fam_path)));
  const Tensor ref_embedding = evaluator.run(reference.features, reference.lengths).embedding;

  PriorEvalResult r;
  r.reference = static_cast<int64_t>(r_idx.size());
  r.steps = infer::GaussianDiffusion(infer::model_diffusion(model, opt.steps)).num_steps();
  r.plant_feet = opt.foot.from_step;
  r.real = score_set(evaluator, prompts.features, prompts.lengths, labels, ref_embedding, opt.diversity_pairs, opt.seed + 1);

  // Generation: P's prompts once each, then the multimodality prompts mm_repeats times, in batches.
  struct Job {
    std::vector<std::string> texts;
    std::vector<int64_t> frames;
    int64_t samples = 1;
  };
  std::vector<Job> jobs;
  for (int64_t at = 0; at < opt.prompts; at += opt.batch) {
    Job j;
    for (int64_t i = at; i < std::min(opt.prompts, at + opt.batch); ++i)
      j.texts.push_back(prompts.captions[static_cast<size_t>(i)]), j.frames.push_back(prompts.lengths[static_cast<size_t>(i)]);
    jobs.push_back(j);
  }
  const int64_t mm_per_job = std::max<int64_t>(1, opt.batch / std::max<int64_t>(1, opt.mm_repeats));
  for (int64_t at = 0; at < opt.mm_prompts; at += mm_per_job) {
    Job j;
    j.samples = opt.mm_repeats;
    for (int64_t i = at; i < std::min(opt.mm_prompts, at + mm_per_job); ++i)
      j.texts.push_back(prompts.captions[static_cast<size_t>(i)]), j.frames.push_back(prompts.lengths[static_cast<size_t>(i)]);
    jobs.push_back(j);
  }
  const int64_t total = opt.prompts + opt.mm_prompts * opt.mm_repeats, T = test.options().max_motion_length;
  const int64_t F = model.config.input_feats();
  Tensor gen = Tensor::zeros(Shape{opt.prompts, T, F});
  Tensor mm = Tensor::zeros(Shape{opt.mm_prompts * opt.mm_repeats, T, F});
  std::vector<int64_t> mm_lengths;
  std::set<std::string> unknown;
  int64_t done = 0, gen_rows = 0, mm_rows = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (size_t k = 0; k < jobs.size(); ++k) {
    infer::GenerateOptions g;
    g.texts = jobs[k].texts;
    g.frames = jobs[k].frames;
    g.samples = jobs[k].samples;
    g.steps = opt.steps;
    g.guidance = opt.guidance;
    g.foot = opt.foot;
    g.seed = opt.seed * 1000003 + k;
    const int64_t rows = static_cast<int64_t>(g.texts.size()) * g.samples;
    if (opt.progress)
      g.progress = [&, rows](int64_t step, int64_t steps, const std::string& info) {
        opt.progress(done * steps + rows * step, total * steps, info);
      };
    std::vector<std::string> unk;
    const data::MotionFile mf = infer::generate(model, g, &unk);
    unknown.insert(unk.begin(), unk.end());
    const int64_t Tg = mf.features.size(1);
    for (int64_t i = 0; i < rows; ++i) {
      const bool is_mm = jobs[k].samples > 1;
      float* dst = is_mm ? mm.data() + (mm_rows++) * T * F : gen.data() + (gen_rows++) * T * F;
      std::memcpy(dst, mf.features.data() + i * Tg * F, static_cast<size_t>(Tg * F) * sizeof(float));
      if (is_mm) mm_lengths.push_back(mf.lengths[static_cast<size_t>(i)]);
    }
    done += rows;
  }
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  r.unknown_words.assign(unknown.begin(), unknown.end());

  r.generated = score_set(evaluator, gen, prompts.lengths, labels, ref_embedding, opt.diversity_pairs, opt.seed + 1);
  if (opt.mm_prompts > 0) {
    const Tensor e = evaluator.run(mm, mm_lengths).embedding;
    Generator rng(opt.seed + 2);
    r.generated.multimodality =
        data::multimodality(e.reshape(Shape{opt.mm_prompts, opt.mm_repeats, e.size(1)}), opt.mm_pairs, rng);
  }
  r.gates = {{"accuracy", r.generated.accuracy, 0.8, true},
             {"fid", r.generated.fid, 5.0 * r.real.fid, false},
             {"foot_skating", r.generated.foot_skating, 1.5 * r.real.foot_skating, false}};
  return r;
}

nlohmann::json PriorEvalResult::to_json() const {
  auto set = [](const SetScores& s) {
    nlohmann::json j = {{"count", s.count}, {"accuracy", s.accuracy}, {"fid", s.fid}, {"diversity", s.diversity},
                        {"foot_skating", s.foot_skating}};
    j["multimodality"] = s.multimodality >= 0 ? nlohmann::json(s.multimodality) : nlohmann::json();
    return j;
  };
  const nlohmann::json g = gates_json(gates);
  return {{"real", set(real)},        {"generated", set(generated)}, {"reference_count", reference},
          {"sampling_steps", steps},  {"plant_feet_steps", plant_feet}, {"sampling_seconds", seconds}, {"unknown_words", unknown_words},
          {"gates", g}};
}

std::string PriorEvalResult::table() const {
  std::string t;
  t += "                 accuracy      FID  diversity  multimodality  foot skating\n";
  auto row = [&](const char* name, const SetScores& s) {
    char b[160];
    std::snprintf(b, sizeof b, "%-13s %8.1f %% %8.3f %10.3f %14s %13.4f\n", name, 100 * s.accuracy, s.fid, s.diversity,
                  s.multimodality >= 0 ? fmt(s.multimodality).c_str() : "-", s.foot_skating);
    t += b;
  };
  row("real", real);
  row("generated", generated);
  char b[260];
  std::snprintf(b, sizeof b,
                "(%lld prompts from the test split, %lld reference clips, %lld sampling steps, the last %lld "
                "planting feet, %.0f s sampling)\n",
                static_cast<long long>(generated.count), static_cast<long long>(reference), static_cast<long long>(steps),
                static_cast<long long>(plant_feet), seconds);
  t += b;
  return t + gates_table(gates);
}

std::string gates_table(const std::vector<Gate>& gates) {
  std::string t;
  for (const auto& g : gates) {
    char b[200];
    std::snprintf(b, sizeof b, "gate %-20s %10.4f %s %10.4f  %s\n", g.name.c_str(), g.value,
                  g.at_least ? (g.strict ? "> " : ">=") : (g.strict ? "< " : "<="),
                  g.limit, g.passed() ? "pass" : "FAIL");
    t += b;
  }
  return t;
}

nlohmann::json gates_json(const std::vector<Gate>& gates) {
  nlohmann::json g = nlohmann::json::array();
  for (const auto& x : gates)
    g.push_back({{"name", x.name}, {"value", x.value}, {"limit", x.limit}, {"at_least", x.at_least}, {"strict", x.strict},
                 {"passed", x.passed()}});
  return g;
}

}  // namespace pm::train
