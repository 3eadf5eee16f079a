// See eval_control.h.
#include "train/eval_control.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "data/humanml_dataset.h"
#include "data/skeleton.h"
#include "infer/control.h"
#include "infer/diffusion.h"
#include "infer/generate.h"
#include "train/train_classifier.h"

namespace pm::train {

namespace {

std::string join(const std::vector<std::string>& v, const char* sep) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "" : sep) + s;
  return out;
}

std::string density_name(int64_t d) { return d == 0 ? "dense" : std::to_string(d) + " key"; }

// k distinct random frames of [0, length) per motion (all of them when k >= length).
Tensor keyframes(const std::vector<int64_t>& lengths, int64_t T, int64_t k, uint64_t seed) {
  const int64_t S = static_cast<int64_t>(lengths.size());
  Tensor f = Tensor::zeros(Shape{S, T});
  for (int64_t s = 0; s < S; ++s) {
    const std::vector<int64_t> order = data::shuffled_indices(lengths[static_cast<size_t>(s)], seed, s);
    for (int64_t i = 0; i < std::min<int64_t>(k, static_cast<int64_t>(order.size())); ++i)
      f.data()[s * T + order[static_cast<size_t>(i)]] = 1.0f;
  }
  return f;
}

// Errors of the generated joints against the targets (the signal's positions on controlled frames).
ControlScores control_errors(const data::MotionFile& mf, bool pelvis_xz) {
  ControlScores s;
  const int64_t S = mf.joints.size(0), T = mf.joints.size(1), K = static_cast<int64_t>(mf.target_joints.size());
  std::vector<double> joint_sum(static_cast<size_t>(K), 0.0);
  std::vector<int64_t> joint_n(static_cast<size_t>(K), 0);
  int64_t over50 = 0, traj50 = 0, traj20 = 0, n = 0;
  double total = 0;
  for (int64_t b = 0; b < S; ++b) {
    bool any50 = false, any20 = false;
    for (int64_t t = 0; t < T; ++t)
      for (int64_t k = 0; k < K; ++k) {
        const float* tg = mf.targets.data() + ((b * T + t) * K + k) * 3;
        if (std::isnan(tg[0])) continue;
        const int j = data::joint_index(mf.target_joints[static_cast<size_t>(k)]);
        const float* g = mf.joints.data() + ((b * T + t) * data::kJoints + j) * 3;
        const bool xz = pelvis_xz && j == 0;
        const double dx = g[0] - tg[0], dy = xz ? 0.0 : g[1] - tg[1], dz = g[2] - tg[2];
        const double e = std::sqrt(dx * dx + dy * dy + dz * dz);
        total += e, ++n;
        joint_sum[static_cast<size_t>(k)] += e, ++joint_n[static_cast<size_t>(k)];
        over50 += e > 0.5;
        any50 = any50 || e > 0.5, any20 = any20 || e > 0.2;
      }
    traj50 += any50, traj20 += any20;
  }
  s.avg_err = n ? total / static_cast<double>(n) : 0.0;
  s.loc_err_50 = n ? static_cast<double>(over50) / static_cast<double>(n) : 0.0;
  s.traj_err_50 = S ? static_cast<double>(traj50) / static_cast<double>(S) : 0.0;
  s.traj_err_20 = S ? static_cast<double>(traj20) / static_cast<double>(S) : 0.0;
  for (int64_t k = 0; k < K; ++k)
    s.joint_err[mf.target_joints[static_cast<size_t>(k)]] =
        joint_n[static_cast<size_t>(k)] ? joint_sum[static_cast<size_t>(k)] / static_cast<double>(joint_n[static_cast<size_t>(k)]) : 0.0;
  return s;
}

// The mean over densities of one joint's error for rows of `method` with exactly `masks`.
double mean_joint_err(const std::vector<ControlEvalRow>& rows, const std::string& method,
                      const std::vector<std::string>& masks, const std::string& joint) {
  double sum = 0;
  int64_t n = 0;
  for (const auto& r : rows)
    if (r.method == method && r.masks == masks && r.scores.joint_err.count(joint)) sum += r.scores.joint_err.at(joint), ++n;
  return n ? sum / static_cast<double>(n) : NAN;
}

}  // namespace

ControlEvalResult evaluate_control(const nn::Mdm& prior, const std::vector<ControlModel>& singles,
                                   const std::vector<std::vector<int>>& blends, const Evaluator& evaluator,
                                   const ControlEvalOptions& opt) {
  PM_CHECK(opt.motions >= 2, "eval control: expected at least 2 motions, got ", opt.motions);
  PM_CHECK(!opt.densities.empty(), "eval control: expected at least one density");
  for (int64_t d : opt.densities) PM_CHECK(d >= 0, "eval control: a density of ", d, " keyframes");
  PM_CHECK(!singles.empty(), "eval control: expected at least one fine-tuned model");
  std::vector<std::vector<std::string>> single_masks;
  for (const auto& m : singles) {
    single_masks.push_back(infer::model_masks(*m.model));
    PM_CHECK(!single_masks.back().empty(), "eval control: ", m.name, " is not fine-tuned for control (no inpainting_mask)");
    PM_CHECK(!infer::controlled_joints(single_masks.back()).empty(), "eval control: ", m.name, "'s masks (",
             join(single_masks.back(), ", "), ") control no joint");
  }
  for (const auto& b : blends) {
    PM_CHECK(b.size() >= 2, "eval control: a blend needs at least two models");
    for (int i : b) PM_CHECK(i >= 0 && i < static_cast<int>(singles.size()), "eval control: blend member ", i, " is not a model");
  }
  const std::string fam_path = opt.data + "/families.txt";
  const auto families = read_families(fam_path);
  data::HumanMLDataset test(opt.data, "test");
  PM_CHECK(test.size() >= opt.motions, "eval control: ", opt.data, " has ", test.size(), " test items, fewer than ",
           opt.motions);
  const std::vector<int64_t> order = data::shuffled_indices(test.size(), opt.seed, 0);
  Generator draw(opt.seed + 17);
  const RealSet set = real_set(test, std::vector<int64_t>(order.begin(), order.begin() + opt.motions), draw);
  std::vector<int64_t> labels;
  for (const auto& n : set.names) labels.push_back(evaluator.class_index(family_of(families, n, fam_path)));
  const Tensor reference = evaluator.run(set.features, set.lengths).embedding;
  const int64_t T = set.features.size(1);

  struct Job {
    std::string method;
    std::vector<const nn::Mdm*> models;
    std::vector<std::string> masks;
    int filter;
    int64_t guidance_steps;
  };
  std::vector<Job> jobs;
  for (size_t i = 0; i < singles.size(); ++i) jobs.push_back({"inpaint", {&prior}, single_masks[i], 0, 0});
  for (size_t i = 0; i < singles.size(); ++i) jobs.push_back({"finetuned", {singles[i].model}, single_masks[i], 1, 0});
  if (opt.guidance_steps > 0)
    for (size_t i = 0; i < singles.size(); ++i)
      jobs.push_back({"finetuned+guidance", {singles[i].model}, single_masks[i], 1, opt.guidance_steps});
  for (const auto& b : blends) {
    Job j{"blend", {}, {}, 1, 0};
    for (int i : b) {
      j.models.push_back(singles[static_cast<size_t>(i)].model);
      for (const auto& m : single_masks[static_cast<size_t>(i)])
        if (std::find(j.masks.begin(), j.masks.end(), m) == j.masks.end()) j.masks.push_back(m);
    }
    jobs.push_back(j);
  }

  ControlEvalResult r;
  r.motions = opt.motions;
  for (const auto& m : singles) r.control_models.push_back(m.name);
  r.steps = infer::GaussianDiffusion(infer::model_diffusion(prior, opt.steps)).num_steps();
  const int64_t total = static_cast<int64_t>(jobs.size() * opt.densities.size());
  int64_t done = 0;
  if (opt.progress) opt.progress(0, total, "");
  for (int64_t d : opt.densities) {
    infer::ControlSignal signal;
    signal.features = set.features;
    signal.lengths = set.lengths;
    signal.texts = set.captions;
    if (d > 0) signal.frames = keyframes(set.lengths, T, d, opt.seed + 1000 + static_cast<uint64_t>(d));
    for (const Job& j : jobs) {
      infer::ControlOptions co;
      co.masks = j.masks;
      co.guidance = opt.guidance;
      co.steps = opt.steps;
      co.seed = opt.seed;
      co.filter_noise = j.filter;
      co.guidance_steps = j.guidance_steps;
      const auto t0 = std::chrono::steady_clock::now();
      const data::MotionFile mf = infer::control(j.models, signal, co);
      ControlEvalRow row;
      row.method = j.method;
      row.masks = j.masks;
      row.density = d;
      const bool xz = std::find(j.masks.begin(), j.masks.end(), "root_horizontal") != j.masks.end() &&
                      std::find(j.masks.begin(), j.masks.end(), "root") == j.masks.end();
      row.scores = control_errors(mf, xz);
      const SetScores s = score_set(evaluator, mf.features, mf.lengths, labels, reference,
                                    std::max<int64_t>(opt.motions / 2, 1), opt.seed + 1);
      row.scores.accuracy = s.accuracy;
      row.scores.foot_skating = s.foot_skating;
      row.scores.fid = s.fid;
      row.scores.diversity = s.diversity;
      row.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      r.rows.push_back(row);
      if (opt.progress) opt.progress(++done, total, j.method + " " + join(j.masks, "+") + " " + density_name(d));
    }
  }

  for (size_t i = 0; i < singles.size(); ++i)
    for (const auto& joint : infer::controlled_joints(single_masks[i])) {
      Gate g{"finetuned_beats_inpainting_" + join(single_masks[i], "+"), mean_joint_err(r.rows, "finetuned", single_masks[i], joint),
             mean_joint_err(r.rows, "inpaint", single_masks[i], joint)};
      g.strict = true;
      r.gates.push_back(g);
    }
  for (const Job& j : jobs) {
    if (j.method != "blend") continue;
    for (size_t i = 0; i < singles.size(); ++i) {
      if (std::find(j.models.begin(), j.models.end(), singles[i].model) == j.models.end()) continue;
      for (const auto& joint : infer::controlled_joints(single_masks[i]))
        r.gates.push_back({"blend_" + join(j.masks, "+") + "_" + joint, mean_joint_err(r.rows, "blend", j.masks, joint),
                           1.5 * mean_joint_err(r.rows, "finetuned", single_masks[i], joint)});
    }
  }
  return r;
}

nlohmann::json ControlEvalResult::to_json() const {
  nlohmann::json rows_j = nlohmann::json::array();
  for (const auto& r : rows)
    rows_j.push_back({{"method", r.method},
                      {"masks", r.masks},
                      {"density", r.density},
                      {"traj_err_50", r.scores.traj_err_50},
                      {"traj_err_20", r.scores.traj_err_20},
                      {"loc_err_50", r.scores.loc_err_50},
                      {"avg_err", r.scores.avg_err},
                      {"joint_err", r.scores.joint_err},
                      {"foot_skating", r.scores.foot_skating},
                      {"accuracy", r.scores.accuracy},
                      {"fid", r.scores.fid},
                      {"diversity", r.scores.diversity},
                      {"seconds", r.seconds}});
  return {{"motions", motions},
          {"steps", steps},
          {"control_models", control_models},
          {"rows", rows_j},
          {"gates", gates_json(gates)}};
}

std::string ControlEvalResult::table() const {
  std::string t;
  char line[256];
  std::snprintf(line, sizeof line, "eval control: %lld test motions, %lld sampling steps; errors in metres (pelvis in xz "
                "under root_horizontal)\n", static_cast<long long>(motions), static_cast<long long>(steps));
  t += line;
  t += "method               masks                         density  traj50  traj20   loc50  avg err  skating  accuracy     FID  diversity\n";
  for (const auto& r : rows) {
    std::snprintf(line, sizeof line, "%-20s %-29s %-7s  %6.3f  %6.3f  %6.3f  %7.4f  %7.4f  %7.1f %%  %6.2f  %9.2f\n", r.method.c_str(),
                  join(r.masks, "+").c_str(), density_name(r.density).c_str(), r.scores.traj_err_50, r.scores.traj_err_20,
                  r.scores.loc_err_50, r.scores.avg_err, r.scores.foot_skating, 100 * r.scores.accuracy,
                  r.scores.fid, r.scores.diversity);
    t += line;
  }
  return t + gates_table(gates);
}

}  // namespace pm::train
