// See eval_double_take.h.
#include "train/eval_double_take.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>

#include "data/humanml_dataset.h"
#include "data/metrics.h"
#include "data/motion_file.h"
#include "data/motion_repr.h"
#include "train/train_classifier.h"

namespace pm::train {

namespace {

// (T, 22, 3) joints of frames [begin, end) of a (1, T, 22, 3) or (T, 22, 3) tensor, a copy.
Tensor joint_window(const Tensor& joints, int64_t begin, int64_t end) {
  const int64_t per = 22 * 3;
  Tensor w = Tensor::zeros(Shape{end - begin, 22, 3});
  std::memcpy(w.data(), joints.data() + begin * per, static_cast<size_t>((end - begin) * per) * sizeof(float));
  return w;
}

}  // namespace

void features_from_joints(Tensor& feats, std::vector<int64_t>& lengths) {
  PM_CHECK(feats.ndim() == 3, "features_from_joints: expected features (N, T, F), got ", feats.shape());
  const int64_t N = feats.size(0), T = feats.size(1), F = feats.size(2);
  PM_CHECK(F == data::kFeatures, "features_from_joints: expected HumanML3D's ", data::kFeatures,
           " features per row, got ", F);
  PM_CHECK(static_cast<int64_t>(lengths.size()) == N, "features_from_joints: expected ", N, " lengths, got ",
           lengths.size());
  for (int64_t n : lengths)
    PM_CHECK(n >= 2 && n <= T, "features_from_joints: expected lengths in [2, ", T, "] (n frames give n − 1 rows), got ",
             n);
  Tensor out = Tensor::zeros(feats.shape());
  for (int64_t i = 0; i < N; ++i) {
    const int64_t n = lengths[static_cast<size_t>(i)];
    Tensor rows = Tensor::zeros(Shape{n, F});
    std::memcpy(rows.data(), feats.data() + i * T * F, static_cast<size_t>(n * F) * sizeof(float));
    const Tensor again = data::joints_to_features(data::recover_from_ric(rows));  // (n − 1, F)
    std::memcpy(out.data() + i * T * F, again.data(), static_cast<size_t>((n - 1) * F) * sizeof(float));
    lengths[static_cast<size_t>(i)] = n - 1;
  }
  feats = out;
}

namespace {

struct TransitionScores {
  double peak = 0, area = 0, skating = 0;
  int64_t count = 0;
  void add(const Tensor& window) {
    const data::JerkStats j = data::jerk_stats(window, 0, window.size(0));
    peak += j.peak, area += j.area, skating += data::foot_skating_ratio(window), ++count;
  }
  void finish(MethodScores& m) const {
    const double n = count ? static_cast<double>(count) : 1.0;
    m.transitions = count, m.peak_jerk = peak / n, m.area_under_jerk = area / n, m.transition_skating = skating / n;
  }
};

// Accuracy of the sequences' end intervals and of their middle ones (rows are sequence-major), and
// the middle ones by family.
void split_accuracy(const std::vector<int64_t>& predicted, const std::vector<int64_t>& labels, int64_t intervals,
                    const std::vector<std::string>& classes, MethodScores& m) {
  int64_t ends = 0, ends_right = 0, middle = 0, middle_right = 0;
  m.right.resize(labels.size());
  for (size_t i = 0; i < labels.size(); ++i) {
    const int64_t k = static_cast<int64_t>(i) % intervals;
    const bool right = predicted[i] == labels[i];
    m.right[i] = right;
    if (k == 0 || k == intervals - 1) {
      ++ends, ends_right += right;
    } else {
      ++middle, middle_right += right;
      MethodScores::FamilyScore& f = m.middle_by_family[classes[static_cast<size_t>(labels[i])]];
      ++f.count;
      if (!right) ++f.mistaken_for[classes[static_cast<size_t>(predicted[i])]];
    }
  }
  m.accuracy_ends = ends ? static_cast<double>(ends_right) / static_cast<double>(ends) : 0.0;
  m.accuracy_middle = middle ? static_cast<double>(middle_right) / static_cast<double>(middle) : 0.0;
}

// "accuracy against naive, paired by interval (95 % interval): first_take -4.3 ± 3.8 points, ..."
// for methods 1.. (naive is methods[0]); empty with naive alone.
std::string vs_naive_line(const std::vector<std::string>& names, const std::function<PairedDifference(size_t)>& vs) {
  if (names.size() < 2) return "";
  std::string t = "accuracy against naive, paired by interval (95 % interval):";
  for (size_t i = 1; i < names.size(); ++i) {
    const PairedDifference p = vs(i);
    char b[200];
    std::snprintf(b, sizeof b, "%s %s %+.1f ± %.1f points", i > 1 ? "," : "", names[i].c_str(), 100 * p.difference,
                  100 * p.half_width_95);
    t += b;
  }
  return t + "\n";
}

nlohmann::json paired_json(const PairedDifference& p) {
  return {{"count", p.count}, {"difference", p.difference}, {"half_width_95", p.half_width_95}};
}

}  // namespace

PairedDifference paired_difference(const std::vector<int8_t>& method, const std::vector<int8_t>& baseline) {
  PM_CHECK(method.size() == baseline.size() && !method.empty(), "paired_difference: expected two equal, non-empty "
           "sets of intervals, got ", method.size(), " and ", baseline.size());
  PairedDifference p;
  p.count = static_cast<int64_t>(method.size());
  const double n = static_cast<double>(p.count);
  double sum = 0;
  for (size_t i = 0; i < method.size(); ++i) sum += method[i] - baseline[i];
  p.difference = sum / n;
  if (p.count > 1) {
    double ss = 0;
    for (size_t i = 0; i < method.size(); ++i) {
      const double d = (method[i] - baseline[i]) - p.difference;
      ss += d * d;
    }
    p.half_width_95 = 1.96 * std::sqrt(ss / (n - 1) / n);
  }
  return p;
}

DoubleTakeEvalResult evaluate_double_take(const nn::Mdm& model, const Evaluator& evaluator,
                                          const DoubleTakeEvalOptions& opt) {
  PM_CHECK(opt.sequences >= 1 && opt.intervals >= 2, "eval doubletake: expected at least 1 sequence of at least 2 "
           "intervals, got ", opt.sequences, " of ", opt.intervals);
  PM_CHECK(opt.margin >= 0 && opt.margin % 2 == 0, "eval doubletake: the margin must be even and >= 0, got ", opt.margin);
  const std::string fam_path = opt.data + "/families.txt";
  const auto families = read_families(fam_path);
  data::HumanMLDataset test(opt.data, "test");
  const int64_t P = opt.sequences * opt.intervals, h = opt.dt.handshake, win = h + opt.margin;
  PM_CHECK(test.size() >= 2 * P, "eval doubletake: ", opt.data, " has ", test.size(), " test items; ", opt.sequences,
           " × ", opt.intervals, " intervals need at least ", 2 * P, " (as many again for the reference set)");
  const std::vector<int64_t> order = data::shuffled_indices(test.size(), opt.dt.seed, 0);
  Generator draw(opt.dt.seed + 17);
  const RealSet prompts = real_set(test, std::vector<int64_t>(order.begin(), order.begin() + P), draw);
  // The reference set is the rest of the test split, disjoint from the prompts, as in eval prior.
  RealSet reference = real_set(test, std::vector<int64_t>(order.begin() + P, order.end()), draw);
  if (opt.score_from_joints) features_from_joints(reference.features, reference.lengths);
  const Tensor ref_embedding = evaluator.run(reference.features, reference.lengths).embedding;
  std::vector<int64_t> labels;
  for (const auto& n : prompts.names) labels.push_back(evaluator.class_index(family_of(families, n, fam_path)));

  DoubleTakeEvalResult r;
  r.settings = {{"sequences", opt.sequences},       {"intervals", opt.intervals},
                {"margin", opt.margin},             {"handshake", opt.dt.handshake},
                {"blend", opt.dt.blend},            {"skip_steps", opt.dt.skip_steps},
                {"guidance", opt.dt.guidance},      {"steps", opt.dt.steps},
                {"soft_mask", opt.dt.mask == infer::SoftMask::kPaper ? "paper" : "code"},
                {"m_hard", opt.dt.m_hard},          {"m_soft", opt.dt.m_soft},
                {"anchor_heading", opt.dt.anchor_heading},
                {"score_from_joints", opt.score_from_joints},
                {"seed", opt.dt.seed}};
  const int64_t F = model.config.input_feats();
  // The real row: the prompts' own motions, and random windows of `win` frames inside real clips.
  r.real.method = "real";
  std::vector<int64_t> real_predicted;
  {
    Tensor f = prompts.features;
    std::vector<int64_t> n = prompts.lengths;
    if (opt.score_from_joints) features_from_joints(f, n);
    r.real.intervals = score_set(evaluator, f, n, labels, ref_embedding, opt.diversity_pairs, opt.dt.seed + 1,
                                 &real_predicted);
  }
  split_accuracy(real_predicted, labels, opt.intervals, evaluator.classes(), r.real);
  {
    TransitionScores ts;
    const Tensor joints = data::recover_from_ric(prompts.features);  // (P, T, 22, 3)
    const int64_t T = joints.size(1);
    for (int64_t i = 0; i < P; ++i) {
      const int64_t n = prompts.lengths[static_cast<size_t>(i)];
      if (n < win) continue;
      const int64_t at = static_cast<int64_t>(data::uniform_below(draw, static_cast<uint64_t>(n - win + 1)));
      ts.add(joint_window(joints.narrow(0, i, 1).reshape(Shape{T, 22, 3}), at, at + win));
    }
    ts.finish(r.real);
  }

  struct Method {
    const char* name;
    bool first, second;
  };
  const Method methods[] = {{"naive", false, false}, {"first_take", true, false}, {"double_take", true, true}};
  const int64_t min_len = 2 * h + 2 * opt.dt.blend + 10;
  int64_t max_len = 0;
  for (int64_t l : prompts.lengths) max_len = std::max(max_len, std::max(l, min_len));
  // One progress total over the three methods (the second take adds steps to double_take's).
  auto method_options = [&](const Method& m) {
    infer::DoubleTakeOptions d = opt.dt;
    d.first_take = m.first, d.second_take = m.second, d.first_take_rows = nullptr;
    return d;
  };
  int64_t done = 0, total = 0;
  for (const Method& m : methods) total += opt.sequences * infer::double_take_steps(model, method_options(m), opt.intervals);
  for (const Method& m : methods) {
    MethodScores ms;
    ms.method = m.name;
    Tensor feats = Tensor::zeros(Shape{P, max_len, F});
    std::vector<int64_t> lengths(static_cast<size_t>(P));
    TransitionScores ts;
    for (int64_t s = 0; s < opt.sequences; ++s) {
      std::vector<infer::Interval> iv;
      for (int64_t k = 0; k < opt.intervals; ++k) {
        const size_t p = static_cast<size_t>(s * opt.intervals + k);
        iv.push_back({prompts.captions[p], prompts.lengths[p]});
      }
      infer::DoubleTakeOptions d = method_options(m);
      d.seed = opt.dt.seed * 1000003 + static_cast<uint64_t>(s);
      if (opt.progress) d.progress = [&](int64_t a, int64_t, const std::string& info) { opt.progress(done + a, total, info); };
      const auto t0 = std::chrono::steady_clock::now();
      const data::MotionFile mf = infer::double_take(model, iv, d);
      ms.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();  // sampling only
      if (!opt.dump.empty())
        data::write_motion_file(opt.dump + "/" + m.name + "_" + std::to_string(s) + ".h5", mf);
      // Interval k's own frames: its segment without the handshakes.
      const int64_t T = mf.num_frames();
      // With anchors the stitched rotations are in interval 0's frame: the whole motion's headings.
      const bool turn = d.anchor_heading && F == data::kFeatures;
      const std::vector<double> theta = turn ? data::facing_angles(mf.features.data(), T) : std::vector<double>();
      for (int64_t k = 0; k < opt.intervals; ++k) {
        const int64_t row = s * opt.intervals + k;
        int64_t n = 0, first = 0;
        for (int64_t f = 0; f < T; ++f)
          if (mf.segment[static_cast<size_t>(f)] == k && mf.frame_kind[static_cast<size_t>(f)] != data::kFrameHandshake) {
            PM_CHECK(n < max_len, "eval doubletake: interval longer than its clamped length");
            if (n == 0) first = f;
            std::memcpy(feats.data() + (row * max_len + n) * F, mf.features.data() + f * F, static_cast<size_t>(F) * sizeof(float));
            ++n;
          }
        lengths[static_cast<size_t>(row)] = n;
        // Scored as a clip of its own: turned to face the way the window's first frame does (its
        // frames are contiguous, so their headings are theta's).
        if (turn && n > 0)
          data::shift_heading(feats.data() + row * max_len * F, n, theta.data() + first, theta[static_cast<size_t>(first)]);
      }
      // Transition k (between intervals k and k+1): the handshake ends where segment k + 1 begins.
      for (int64_t f = 1; f < T; ++f)
        if (mf.segment[static_cast<size_t>(f)] != mf.segment[static_cast<size_t>(f - 1)]) {
          const int64_t begin = f - h - opt.margin / 2, end = f + opt.margin / 2;
          if (begin >= 0 && end <= T) ts.add(joint_window(mf.joints, begin, end));
        }
      done += infer::double_take_steps(model, d, opt.intervals);
    }
    if (opt.score_from_joints) features_from_joints(feats, lengths);
    std::vector<int64_t> predicted;
    ms.intervals = score_set(evaluator, feats, lengths, labels, ref_embedding, opt.diversity_pairs, opt.dt.seed + 1,
                             &predicted);
    split_accuracy(predicted, labels, opt.intervals, evaluator.classes(), ms);
    ts.finish(ms);
    r.methods.push_back(ms);
  }
  const MethodScores& naive = r.methods[0];
  const MethodScores& dt = r.methods[2];
  r.gates = {{"peak_jerk_vs_naive", dt.peak_jerk, 0.5 * naive.peak_jerk, false},
             {"accuracy_vs_naive", dt.intervals.accuracy, naive.intervals.accuracy - 0.05, true}};
  return r;
}

PairedDifference DoubleTakeEvalResult::vs_naive(size_t i) const {
  PM_CHECK(i < methods.size(), "vs_naive: method ", i, " of ", methods.size());
  return paired_difference(methods[i].right, methods[0].right);
}

nlohmann::json DoubleTakeEvalResult::to_json() const {
  auto one = [](const MethodScores& m) {
    return nlohmann::json{{"method", m.method},
                          {"intervals", {{"count", m.intervals.count}, {"accuracy", m.intervals.accuracy},
                                         {"fid", m.intervals.fid}, {"diversity", m.intervals.diversity},
                                         {"foot_skating", m.intervals.foot_skating},
                                         {"accuracy_ends", m.accuracy_ends}, {"accuracy_middle", m.accuracy_middle}}},
                          {"transitions", {{"count", m.transitions}, {"peak_jerk", m.peak_jerk},
                                           {"area_under_jerk", m.area_under_jerk},
                                           {"foot_skating", m.transition_skating}}},
                          {"sampling_seconds", m.seconds}};
  };
  auto by_family = [](const MethodScores& m) {
    nlohmann::json f = nlohmann::json::object();
    for (const auto& [name, fs] : m.middle_by_family)
      f[name] = {{"right", fs.right()}, {"count", fs.count}, {"mistaken_for", nlohmann::json(fs.mistaken_for)}};
    return f;
  };
  nlohmann::json j = {{"settings", settings}, {"real", one(real)}, {"methods", nlohmann::json::array()},
                      {"gates", gates_json(gates)}};
  for (size_t i = 0; i < methods.size(); ++i) {
    const MethodScores& m = methods[i];
    j["methods"].push_back(one(m));
    j["methods"].back()["intervals"]["middle_by_family"] = by_family(m);
    j["methods"].back()["intervals"]["right"] = m.right;
    j["methods"].back()["intervals"]["vs_naive"] = paired_json(vs_naive(i));
  }
  return j;
}

std::string DoubleTakeEvalResult::table() const {
  std::string t = "               |                        intervals                        |            transitions\n"
                  "method         | accuracy  (ends  middle)      FID  foot skate  |  peak jerk       AUJ  foot skate\n";
  auto row = [&](const MethodScores& m) {
    char b[240];
    std::snprintf(b, sizeof b, "%-14s | %7.1f %% (%5.1f %6.1f) %8.3f %11.4f  | %10.1f %9.2f %11.4f\n", m.method.c_str(),
                  100 * m.intervals.accuracy, 100 * m.accuracy_ends, 100 * m.accuracy_middle, m.intervals.fid,
                  m.intervals.foot_skating, m.peak_jerk, m.area_under_jerk, m.transition_skating);
    t += b;
  };
  row(real);
  for (const auto& m : methods) row(m);
  char b[200];
  std::snprintf(b, sizeof b, "(%lld intervals, %lld transitions per method; jerk in m/s³, AUJ in m/s²)\n",
                static_cast<long long>(methods.empty() ? 0 : methods[0].intervals.count),
                static_cast<long long>(methods.empty() ? 0 : methods[0].transitions));
  t += b;
  std::vector<std::string> names;
  for (const auto& m : methods) names.push_back(m.method);
  t += vs_naive_line(names, [&](size_t i) { return vs_naive(i); });
  // Middle intervals by family, where any method misses one. Every method scores the same prompts,
  // so they share the families.
  std::string fam;
  if (!methods.empty())
    for (const auto& [name, first] : methods[0].middle_by_family) {
      bool missed = false;
      for (const auto& m : methods) missed |= !m.middle_by_family.at(name).mistaken_for.empty();
      if (!missed) continue;
      fam += "  " + name + ":";
      for (const auto& m : methods) {
        const MethodScores::FamilyScore& fs = m.middle_by_family.at(name);
        std::snprintf(b, sizeof b, " %lld/%lld", static_cast<long long>(fs.right()), static_cast<long long>(fs.count));
        fam += b;
      }
      // What the last method (DoubleTake) made of them.
      const MethodScores::FamilyScore& last = methods.back().middle_by_family.at(name);
      if (!last.mistaken_for.empty()) {
        fam += "  (" + methods.back().method + " mistaken for";
        for (const auto& [pred, n] : last.mistaken_for) fam += " " + pred + " " + std::to_string(n);
        fam += ")";
      }
      fam += "\n";
    }
  if (!fam.empty()) {
    t += "middle intervals right / count by family, where any method misses (";
    for (size_t i = 0; i < methods.size(); ++i) t += (i ? ", " : "") + methods[i].method;
    t += "):\n" + fam;
  }
  return t + gates_table(gates);
}

double PooledDoubleTake::Method::accuracy() const {
  int64_t n = 0;
  for (int8_t r : right) n += r;
  return right.empty() ? 0.0 : static_cast<double>(n) / static_cast<double>(right.size());
}

PairedDifference PooledDoubleTake::vs_naive(size_t i) const {
  PM_CHECK(i < methods.size(), "vs_naive: method ", i, " of ", methods.size());
  return paired_difference(methods[i].right, methods[0].right);
}

nlohmann::json PooledDoubleTake::to_json() const {
  nlohmann::json j = {{"files", files}, {"score_from_joints", score_from_joints}, {"methods", nlohmann::json::array()}};
  for (size_t i = 0; i < methods.size(); ++i)
    j["methods"].push_back({{"method", methods[i].method},
                            {"intervals", {{"count", methods[i].right.size()}, {"accuracy", methods[i].accuracy()}}},
                            {"vs_naive", paired_json(vs_naive(i))}});
  return j;
}

std::string PooledDoubleTake::table() const {
  char b[200];
  std::snprintf(b, sizeof b, "%zu files, %zu intervals per method%s\n", files.size(),
                methods.empty() ? size_t{0} : methods[0].right.size(),
                score_from_joints ? ", scored on their joints" : "");
  std::string t = b;
  std::vector<std::string> names;
  for (const auto& m : methods) {
    std::snprintf(b, sizeof b, "%-14s accuracy %5.1f %%\n", m.method.c_str(), 100 * m.accuracy());
    t += b;
    names.push_back(m.method);
  }
  return t + vs_naive_line(names, [&](size_t i) { return vs_naive(i); });
}

PooledDoubleTake pool_double_take(const std::vector<std::string>& json_files) {
  PM_CHECK(!json_files.empty(), "pool-doubletake: expected at least one eval doubletake --json file");
  PooledDoubleTake pool;
  for (const std::string& path : json_files) {
    std::ifstream f(path);
    PM_CHECK(f.good(), "pool-doubletake: cannot open ", path);
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(f);
    } catch (const std::exception& e) {
      throw Error(path + ": not valid JSON: " + e.what());
    }
    PM_CHECK(j.is_object() && j.contains("methods") && j["methods"].is_array() && !j["methods"].empty(), path,
             ": expected the \"methods\" list of `priormdm eval doubletake --json`");
    const nlohmann::json& ms = j["methods"];
    if (pool.methods.empty()) {
      for (const auto& m : ms) {
        PM_CHECK(m.contains("method") && m["method"].is_string(), path, ": a method without a name");
        pool.methods.push_back({m["method"].get<std::string>(), {}});
      }
      PM_CHECK(pool.methods[0].method == "naive", path, ": expected naive as the first method, found ",
               pool.methods[0].method);
    }
    PM_CHECK(ms.size() == pool.methods.size(), path, ": expected ", pool.methods.size(), " methods as in ",
             json_files[0], ", found ", ms.size());
    // Draws scored on their features and on their joints measure different things: refuse a mix
    // (files written before the option have no key: features).
    const bool joints = j.contains("settings") && j["settings"].is_object() &&
                        j["settings"].value("score_from_joints", false);
    if (pool.files.empty()) pool.score_from_joints = joints;
    PM_CHECK(joints == pool.score_from_joints, path, ": scored ", joints ? "on its joints (--score-from-joints)" : "on its features",
             ", but ", json_files[0], " ", pool.score_from_joints ? "on its joints (--score-from-joints)" : "on its features",
             "; pool draws scored alike");
    for (size_t i = 0; i < ms.size(); ++i) {
      const nlohmann::json& m = ms[i];
      const std::string name = m.value("method", std::string());
      PM_CHECK(name == pool.methods[i].method, path, ": expected method ", i, " to be ", pool.methods[i].method,
               " as in ", json_files[0], ", found '", name, "'");
      PM_CHECK(m.contains("intervals") && m["intervals"].contains("right") && m["intervals"]["right"].is_array(),
               path, ": method ", name, " has no per-interval \"right\" list (eval doubletake writes it since "
               "commit 67eeb29; rerun the draw)");
      const nlohmann::json& r = m["intervals"]["right"];
      PM_CHECK(r.size() == ms[0]["intervals"]["right"].size(), path, ": method ", name, " has ", r.size(),
               " intervals, naive ", ms[0]["intervals"]["right"].size());
      for (const auto& v : r) {
        PM_CHECK(v.is_number_integer() && (v.get<int>() == 0 || v.get<int>() == 1), path, ": method ", name,
                 ": expected 0 or 1 per interval, found ", v.dump());
        pool.methods[i].right.push_back(static_cast<int8_t>(v.get<int>()));
      }
    }
    pool.files.push_back(path);
  }
  return pool;
}

}  // namespace pm::train
