// See eval_commdm.h. Letters: S scenes, P = 2 persons, T frames, F features.
#include "train/eval_commdm.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <numeric>

#include "data/humanml_dataset.h"
#include "data/skeleton.h"
#include "data/two_person_dataset.h"
#include "infer/generate.h"
#include "infer/two_person.h"
#include "tensor/ops.h"

namespace pm::train {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Windows of 1 + frames of every sequence (two persons), model space, stacked (2S, 1+frames, F).
struct Windows {
  Tensor z;
  std::vector<int64_t> seq;  // the sequence of each scene
};
// With at_crop each window gets the canon frames of its first frame (data::canon_frames_at), else
// the sequence's.
Windows stack_windows(const data::TwoPersonDataset& ds, const std::vector<std::pair<int64_t, int64_t>>& at,
                      int64_t frames, bool at_crop = false, bool by_side = false) {
  PM_CHECK(!at.empty(), "eval commdm: no sequence has ", frames, " frames");
  Windows w;
  const int64_t S = static_cast<int64_t>(at.size()), F = data::kFeatures;
  w.z = Tensor::empty(Shape{2 * S, 1 + frames, F});
  for (int64_t s = 0; s < S; ++s) {
    const auto [q, off] = at[static_cast<size_t>(s)];
    w.seq.push_back(q);
    std::array<Tensor, 2> canon =
        at_crop ? ds.canon_frames(q, off) : std::array<Tensor, 2>{ds.canon_frame(q, 0), ds.canon_frame(q, 1)};
    const bool swap = by_side && data::order_by_side(canon);  // in the order the block was trained in
    for (int p = 0; p < 2; ++p) {
      float* row = w.z.data() + (p * S + s) * (1 + frames) * F;
      std::memcpy(row, canon[static_cast<size_t>(p)].data(), sizeof(float) * F);
      std::memcpy(row + F, ds.motion(q, swap ? 1 - p : p).data() + off * F, sizeof(float) * frames * F);
    }
  }
  return w;
}

// Up to `crops` evenly spaced windows of every sequence.
Windows cut_windows(const data::TwoPersonDataset& ds, int64_t frames, int64_t crops, bool at_crop) {
  std::vector<std::pair<int64_t, int64_t>> at;  // (sequence, offset)
  for (int64_t q = 0; q < ds.num_sequences(); ++q) {
    const int64_t spare = ds.sequence_length(q) - frames;
    if (spare < 0) continue;
    const int64_t n = std::min<int64_t>(crops, spare + 1);
    for (int64_t k = 0; k < n; ++k) at.emplace_back(q, n == 1 ? 0 : spare * k / (n - 1));
  }
  return stack_windows(ds, at, frames, at_crop);
}

// Whether a ComMDM was trained with this flag of train commdm's on (its run's record), e.g.
// canon_at_crop (each window's own canon frames) or order_by_side.
bool trained_with(const nn::ComMdm& m, const char* flag) {
  const nlohmann::json& e = m.config.extra;
  return e.is_object() && e.contains("train_commdm") && e["train_commdm"].value(flag, false);
}
bool trained_canon_at_crop(const nn::ComMdm& m) { return trained_with(m, "canon_at_crop"); }

// Joints (S, P, T, 22, 3) -> frames [from, T).
Tensor frames_from(const Tensor& joints, int64_t from) { return narrow(joints, 2, from, joints.size(2) - from).clone(); }

std::string base_name(const std::string& seq) {
  return seq.size() > 2 && seq.compare(seq.size() - 2, 2, "_M") == 0 ? seq.substr(0, seq.size() - 2) : seq;
}

std::map<std::string, std::string> read_families(const std::string& root) {
  const fs::path path = fs::path(root) / "labels.json";
  std::ifstream f(path);
  PM_CHECK(f.good(), "eval commdm: ", path.string(), " is missing; the text evaluation needs each sequence's "
           "interaction family (the procedural corpus writes it)");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const std::exception& e) {
    throw Error(path.string() + ": not valid JSON: " + e.what());
  }
  PM_CHECK(j.contains("sequences") && j["sequences"].is_object(), path.string(), ": expected a \"sequences\" object");
  std::map<std::string, std::string> out;
  for (const auto& [name, v] : j["sequences"].items()) {
    PM_CHECK(v.is_object() && v.contains("family") && v["family"].is_string(), path.string(), ": sequence ", name,
             " has no family");
    out[name] = v["family"].get<std::string>();
  }
  return out;
}

struct SceneStats {
  std::vector<double> distance;
  double facing = 0, contact = 0, overlap = 0;
};

// Per scene of a two-person motion file (first T frames).
std::vector<SceneStats> scene_stats(const data::MotionFile& mf, double contact_m) {
  std::vector<SceneStats> out;
  for (int64_t s = 0; s < mf.num_samples(); ++s) {
    const data::InteractionStats st = data::interaction_stats(data::motion_joints(mf, s, 0), data::motion_joints(mf, s, 1));
    out.push_back({st.distance, st.facing, st.wrist_min < contact_m ? 1.0 : 0.0, st.overlap});
  }
  return out;
}

bool hands_meet(const std::string& family) { return family == "shake_hands" || family == "high_five"; }

// Family means of scene statistics; curves averaged frame by frame.
struct FamilyStats {
  std::vector<double> distance;
  double facing = 0, contact = 0, overlap = 0;
};
FamilyStats family_mean(const std::vector<SceneStats>& scenes) {
  FamilyStats f;
  const double n = static_cast<double>(scenes.size());
  f.distance.assign(scenes.front().distance.size(), 0.0);
  for (const auto& s : scenes) {
    for (size_t t = 0; t < f.distance.size(); ++t) f.distance[t] += s.distance[t] / n;
    f.facing += s.facing / n, f.contact += s.contact / n, f.overlap += s.overlap / n;
  }
  return f;
}

// See CanonRecoveryRow. ds: the corpus in the model's space (canon frames without the gain).
std::vector<CanonRecoveryRow> canon_recovery(const nn::ComMdm& model, const data::TwoPersonDataset& ds,
                                             const std::map<std::string, std::vector<int64_t>>& seqs, int64_t frames,
                                             uint64_t seed) {
  std::vector<std::pair<int64_t, int64_t>> at;
  std::vector<std::string> texts, family;
  std::map<std::string, double> scenes_of;
  for (const auto& [fam, qs] : seqs)
    for (int64_t q : qs)
      if (!ds.captions(q).empty() && ds.sequence_length(q) >= frames) {
        at.emplace_back(q, 0), texts.push_back(ds.captions(q)[0]), family.push_back(fam);
        scenes_of[fam] += 1.0;
      }
  if (at.empty()) return {};
  const int64_t S = static_cast<int64_t>(at.size()), K = nn::ComMdm::kCanon;
  const float gain = model.com_config.canon_gain;
  // (2S, 1+T, F): person 0's scenes, then person 1's, in the order the block was trained in
  Tensor z = stack_windows(ds, at, frames, false, trained_with(model, "order_by_side")).z;
  nn::scale_canon(z, gain);
  const Tensor clean[2] = {narrow(z, 0, 0, S).clone(), narrow(z, 0, S, S).clone()};
  const infer::GaussianDiffusion diffusion(infer::training_diffusion(model));
  NoGradGuard no_grad;
  const Tensor text = model.encode_text(texts), words = model.bag_of_words(texts);
  std::vector<CanonRecoveryRow> rows;
  for (const int64_t t : {0, 20, 100, 300, 500, 700, 900, 999}) {
    if (t >= diffusion.num_steps()) continue;
    Generator g(seed ^ 0xCA70ull);  // the same noise at every t
    Tensor x_t[2];
    for (int p = 0; p < 2; ++p) {
      Tensor noise = Tensor::empty(clean[p].shape());
      g.normal(noise.data(), noise.numel());
      x_t[p] = diffusion.q_sample(clean[p], std::vector<int64_t>(static_cast<size_t>(S), t), noise);
    }
    const IndexTensor tt(Shape{S}, std::vector<int64_t>(static_cast<size_t>(S), diffusion.model_timestep(t)));
    CanonRecoveryRow row;
    row.t = t;
    const double scale = 10.0 / gain, root = std::sqrt(diffusion.alpha_bar(t)), n = 2.0 * S * K;
    for (int p = 0; p < 2; ++p) {
      const std::vector<std::vector<int64_t>> roles = {std::vector<int64_t>(static_cast<size_t>(S), p == 0 ? 0 : 1),
                                                       std::vector<int64_t>(static_cast<size_t>(S), p == 0 ? 1 : 0)};
      const Tensor x0 = model.forward_persons({x_t[p], x_t[1 - p]}, tt, text, {}, {0}, roles, words)[0];
      for (int64_t s = 0; s < S; ++s)
        for (int64_t k = 0; k < K; ++k) {
          const int64_t i = s * x0.size(1) * x0.size(2) + k;
          const double truth = clean[p].data()[i];
          const double err = std::abs(x0.data()[i] - truth) * scale;
          row.block_err += err / n;
          const std::string& fam = family[static_cast<size_t>(s)];
          row.block_err_by_family[fam] += err / (2.0 * K * scenes_of[fam]);
          row.copy_err += std::abs(x_t[p].data()[i] / root - truth) * scale / n;
        }
    }
    rows.push_back(row);
  }
  return rows;
}

}  // namespace

ComMdmEvalResult evaluate_commdm(const ComMdmEvalOptions& opt) {
  PM_CHECK(!opt.prefix_models.empty() || !opt.text_model.empty(), "eval commdm: give a prefix model, a text model, or both");
  PM_CHECK(opt.prefix >= 1 && opt.prefix < opt.frames, "eval commdm: expected 1 <= prefix < frames, got ", opt.prefix,
           " and ", opt.frames);
  PM_CHECK(opt.crops >= 1 && opt.samples >= 1, "eval commdm: crops and samples must be positive");
  ComMdmEvalResult r;
  std::vector<std::unique_ptr<nn::ComMdm>> prefix_models;
  for (const auto& p : opt.prefix_models) prefix_models.push_back(nn::load_commdm(p)), prefix_models.back()->eval();
  std::unique_ptr<nn::ComMdm> text_model;
  if (!opt.text_model.empty()) {
    text_model = nn::load_commdm(opt.text_model), text_model->eval();
    nn::attach_clip(*text_model, opt.clip);
  }

  // One progress total over every sampling run.
  const nn::ComMdm& any = prefix_models.empty() ? *text_model : *prefix_models.front();
  const int64_t per_run = infer::GaussianDiffusion(infer::model_diffusion(any, opt.steps)).num_steps();
  const int64_t runs = (prefix_models.empty() ? 0 : static_cast<int64_t>(prefix_models.size()) + 1) + (text_model ? 2 : 0);
  int64_t done = 0;
  auto progress_from = [&](int64_t offset) -> ProgressFn {
    if (!opt.progress) return {};
    return [&, offset](int64_t step, int64_t, const std::string& info) { opt.progress(offset + step, runs * per_run, info); };
  };
  infer::MultiPersonOptions mo;
  mo.steps = opt.steps, mo.seed = opt.seed;

  if (!prefix_models.empty()) {
    const nn::ComMdm& m0 = *prefix_models.front();
    data::TwoPersonOptions dopt;
    dopt.mode = data::TwoPersonMode::prefix;
    dopt.prefix_frames = opt.frames;
    std::tie(dopt.mean, dopt.std) = infer::model_normalization(m0);
    const data::TwoPersonDataset ds(opt.data, {"validation"}, dopt);
    // Each method is scored against the windows placed with the canon frames it reads. Those only
    // move person 1 of a window rigidly, its known frames and its prediction alike, so MPJPE is the
    // same either way; a block reads them, so it gets the frames it was trained with.
    const Windows w = cut_windows(ds, opt.frames, opt.crops, false);
    const data::MotionFile gt = data::persons_to_motion_file(w.z, 2, ds.mean(), ds.std_dev(), {});
    data::MotionFile gt_crop;  // the windows with their own canon frames, for blocks trained so
    if (std::any_of(prefix_models.begin(), prefix_models.end(), [](const auto& m) { return trained_canon_at_crop(*m); }))
      gt_crop = data::persons_to_motion_file(cut_windows(ds, opt.frames, opt.crops, true).z, 2, ds.mean(), ds.std_dev(), {});
    r.windows = gt.num_samples();
    const Tensor gt_pred = frames_from(gt.joints, opt.prefix);
    mo.frames = opt.frames, mo.prefix = opt.prefix;

    // Zero velocity: the last known frame, held.
    {
      Tensor held = gt.joints.clone();
      const int64_t S = gt.num_samples(), T = gt.num_frames(), n = data::kJoints * 3;
      for (int64_t sp = 0; sp < S * 2; ++sp)
        for (int64_t t = opt.prefix; t < T; ++t)
          std::memcpy(held.data() + (sp * T + t) * n, held.data() + (sp * T + opt.prefix - 1) * n, sizeof(float) * n);
      r.prefix.push_back({"zero_velocity", data::mpjpe_windows(frames_from(held, opt.prefix), gt_pred), 0});
    }
    auto run = [&](const nn::ComMdm& m, bool block, const std::string& name) {
      const auto t0 = Clock::now();
      infer::MultiPersonOptions o = mo;
      o.block = block;
      o.progress = progress_from(done);
      const bool at_crop = block && trained_canon_at_crop(m);
      const data::MotionFile pred = infer::complete_prefix(m, at_crop ? gt_crop : gt, o);
      done += per_run;
      const Tensor want = at_crop ? frames_from(gt_crop.joints, opt.prefix) : gt_pred;
      r.prefix.push_back({name, data::mpjpe_windows(frames_from(pred.joints, opt.prefix), want), since(t0)});
    };
    run(m0, false, "no_block");
    for (size_t i = 0; i < prefix_models.size(); ++i)
      run(*prefix_models[i], true, "commdm " + fs::path(opt.prefix_models[i]).stem().string());
    // The gate: every ComMDM row below both baselines at 3 s.
    const double best_baseline = std::min(r.prefix[0].mpjpe.global.back(), r.prefix[1].mpjpe.global.back());
    for (size_t i = 2; i < r.prefix.size(); ++i)
      r.gates.push_back({"mpjpe_3s " + r.prefix[i].method.substr(7), r.prefix[i].mpjpe.global.back(), best_baseline, false, true});
  }

  if (text_model) {
    const std::map<std::string, std::string> family_of = read_families(opt.data);
    data::TwoPersonOptions dopt;
    dopt.mode = data::TwoPersonMode::prefix;  // any length >= text_frames, captions where present
    dopt.prefix_frames = opt.text_frames;
    std::tie(dopt.mean, dopt.std) = infer::model_normalization(*text_model);
    const data::TwoPersonDataset ds(opt.data, {"train", "validation", "test"}, dopt);
    // The corpus's scenes by family, and the family's captions (for prompts).
    std::map<std::string, std::vector<int64_t>> seqs;
    std::map<std::string, std::vector<std::string>> captions;
    for (int64_t q = 0; q < ds.num_sequences(); ++q) {
      const auto it = family_of.find(base_name(ds.sequence_name(q)));
      PM_CHECK(it != family_of.end(), "eval commdm: ", ds.sequence_name(q), " is not in labels.json");
      seqs[it->second].push_back(q);
      for (const auto& c : ds.captions(q))
        if (std::find(captions[it->second].begin(), captions[it->second].end(), c) == captions[it->second].end())
          captions[it->second].push_back(c);
    }
    std::vector<std::string> prompts, prompt_family;
    for (const auto& [fam, caps] : captions) {
      if (caps.empty()) continue;
      r.families.push_back(fam);
      for (int64_t k = 0; k < opt.samples; ++k)
        prompts.push_back(caps[static_cast<size_t>(k) % caps.size()]), prompt_family.push_back(fam);
    }
    PM_CHECK(!r.families.empty(), "eval commdm: no sequence of ", opt.data, " has captions");
    const int64_t S = static_cast<int64_t>(prompts.size());

    // The corpus reference, per family.
    std::map<std::string, FamilyStats> ref;
    for (const auto& fam : r.families) {
      std::vector<std::pair<int64_t, int64_t>> at;
      for (int64_t q : seqs[fam]) at.emplace_back(q, 0);  // the sequence's first frames
      const Windows w = stack_windows(ds, at, opt.text_frames);
      ref[fam] = family_mean(scene_stats(data::persons_to_motion_file(w.z, 2, ds.mean(), ds.std_dev(), {}), opt.contact_m));
    }
    r.canon_recovery = canon_recovery(*text_model, ds, seqs, opt.text_frames, opt.seed);
    // The no-block baseline's placement: the canon frames of a random corpus scene of the family.
    Generator pick(opt.seed ^ 0x5EEDull);
    Tensor canon = Tensor::empty(Shape{2 * S, nn::ComMdm::kCanon});
    for (int64_t s = 0; s < S; ++s) {
      const auto& pool = seqs[prompt_family[static_cast<size_t>(s)]];
      const int64_t q = pool[data::uniform_below(pick, pool.size())];
      for (int p = 0; p < 2; ++p)
        std::memcpy(canon.data() + (p * S + s) * nn::ComMdm::kCanon, ds.canon_frame(q, p).data(),
                    sizeof(float) * nn::ComMdm::kCanon);
    }
    InteractionRow corpus;
    corpus.method = "corpus";
    auto score = [&](const std::vector<SceneStats>& scenes, InteractionRow& row) {
      int64_t contact_families = 0;
      for (const auto& fam : r.families) {
        std::vector<SceneStats> mine;
        for (int64_t s = 0; s < S; ++s)
          if (prompt_family[static_cast<size_t>(s)] == fam) mine.push_back(scenes[static_cast<size_t>(s)]);
        const FamilyStats g = mine.empty() ? ref[fam] : family_mean(mine), &f = ref[fam];
        double curve = 0;
        for (size_t t = 0; t < f.distance.size(); ++t) curve += std::abs(g.distance[t] - f.distance[t]);
        const double nf = static_cast<double>(r.families.size());
        row.distance_err += curve / static_cast<double>(f.distance.size()) / nf;
        const double mean_distance = std::accumulate(g.distance.begin(), g.distance.end(), 0.0) /
                                     static_cast<double>(g.distance.size());
        row.by_family[fam] = {g.distance.front(), mean_distance, curve / static_cast<double>(f.distance.size()),
                              g.facing, hands_meet(fam) ? g.contact : 0.0, g.overlap};
        row.distance += mean_distance / nf;
        row.facing += g.facing / nf, row.facing_err += std::abs(g.facing - f.facing) / nf;
        row.overlap += g.overlap / nf, row.overlap_err += std::abs(g.overlap - f.overlap) / nf;
        if (hands_meet(fam)) {
          ++contact_families;
          row.contact += g.contact, row.contact_err += std::abs(g.contact - f.contact);
        }
      }
      if (contact_families) row.contact /= static_cast<double>(contact_families), row.contact_err /= static_cast<double>(contact_families);
    };
    {
      std::vector<SceneStats> all;
      for (const auto& fam : r.families)
        for (int64_t k = 0; k < opt.samples; ++k) all.push_back({ref[fam].distance, ref[fam].facing, ref[fam].contact, ref[fam].overlap});
      score(all, corpus);
    }
    r.text.push_back(corpus);
    auto run = [&](bool block, const std::string& name) {
      const auto t0 = Clock::now();
      infer::MultiPersonOptions o = mo;
      o.frames = opt.text_frames, o.block = block, o.progress = progress_from(done);
      if (!block) o.canon = canon;
      const data::MotionFile mf = infer::multi_person_text(*text_model, prompts, o);
      done += per_run;
      InteractionRow row;
      row.method = name;
      score(scene_stats(mf, opt.contact_m), row);
      row.seconds = since(t0);
      r.text.push_back(row);
    };
    run(true, "commdm");
    run(false, "no_block");
    const InteractionRow &c = r.text[1], &n = r.text[2];
    // The block must move each statistic towards the data: its error below the baseline's. Where
    // the baseline's error is already 0 (its placement copies the corpus's, so it may never
    // overlap), nothing can be closer and the block must tie it.
    auto gate = [&](const char* name, double mine, double baseline) {
      r.gates.push_back({name, mine, baseline, false, baseline > 0.0});
    };
    gate("distance_err", c.distance_err, n.distance_err);
    gate("facing_err", c.facing_err, n.facing_err);
    if (std::any_of(r.families.begin(), r.families.end(), hands_meet))  // only where hands meet
      gate("contact_err", c.contact_err, n.contact_err);
    gate("overlap_err", c.overlap_err, n.overlap_err);
  }
  return r;
}

nlohmann::json ComMdmEvalResult::to_json() const {
  nlohmann::json j;
  j["windows"] = windows;
  for (const auto& p : prefix)
    j["prefix"].push_back({{"method", p.method}, {"seconds", p.mpjpe.seconds}, {"global", p.mpjpe.global},
                           {"root", p.mpjpe.root}, {"no_root", p.mpjpe.no_root}, {"wall_s", p.seconds}});
  j["families"] = families;
  for (const auto& c : canon_recovery)
    j["canon_recovery"].push_back(
        {{"t", c.t}, {"block_err", c.block_err}, {"copy_err", c.copy_err}, {"block_err_by_family", c.block_err_by_family}});
  for (const auto& t : text) {
    nlohmann::json fam = nlohmann::json::object();
    for (const auto& [name, f] : t.by_family)
      fam[name] = {{"start_distance", f.start_distance}, {"distance", f.distance}, {"distance_err", f.distance_err},
                   {"facing", f.facing}, {"contact", f.contact}, {"overlap", f.overlap}};
    j["text"].push_back({{"method", t.method}, {"distance", t.distance}, {"facing", t.facing}, {"contact", t.contact},
                         {"overlap", t.overlap}, {"distance_err", t.distance_err}, {"facing_err", t.facing_err},
                         {"contact_err", t.contact_err}, {"overlap_err", t.overlap_err}, {"by_family", fam},
                         {"wall_s", t.seconds}});
  }
  j["gates"] = gates_json(gates);
  return j;
}

std::string ComMdmEvalResult::table() const {
  std::string t;
  char b[256];
  if (!prefix.empty()) {
    std::snprintf(b, sizeof b, "prefix completion: %lld validation windows, MPJPE (m) over the first 1/2/3 s\n",
                  static_cast<long long>(windows));
    t += b;
    t += "method                  global 1s  2s     3s     root 1s  2s     3s     no-root 1s 2s     3s\n";
    for (const auto& p : prefix) {
      const auto& m = p.mpjpe;
      std::snprintf(b, sizeof b, "%-22s  %.3f  %.3f  %.3f  %.3f  %.3f  %.3f  %.3f  %.3f  %.3f\n", p.method.c_str(),
                    m.global[0], m.global[1], m.global[2], m.root[0], m.root[1], m.root[2], m.no_root[0], m.no_root[1],
                    m.no_root[2]);
      t += b;
    }
  }
  if (!text.empty()) {
    std::snprintf(b, sizeof b, "text to two persons: %zu families; value (error against the corpus)\n", families.size());
    t += b;
    t += "method     distance m       facing           contact          interpenetration\n";
    for (const auto& x : text) {
      std::snprintf(b, sizeof b, "%-9s  %.3f (%.3f)    %+.3f (%.3f)    %.3f (%.3f)    %.3f (%.3f)\n", x.method.c_str(),
                    x.distance, x.distance_err, x.facing, x.facing_err, x.contact, x.contact_err, x.overlap,
                    x.overlap_err);
      t += b;
    }
    if (!canon_recovery.empty()) {
      t += "canon recovery (corpus scenes noised at step t; mean abs error of the 4 canon numbers, decoded):\n"
           "  t     block   x_t/sqrt(alpha_bar)\n";
      for (const auto& c : canon_recovery) {
        std::snprintf(b, sizeof b, "  %-4lld  %.3f   %.4g\n", static_cast<long long>(c.t), c.block_err, c.copy_err);
        t += b;
      }
      const CanonRecoveryRow& first = canon_recovery.front();
      std::snprintf(b, sizeof b, "  by family at t = %lld:", static_cast<long long>(first.t));
      t += b;
      for (const auto& [fam, err] : first.block_err_by_family) {
        std::snprintf(b, sizeof b, " %s %.3f", fam.c_str(), err);
        t += b;
      }
      t += "\n";
    }
    t += "by family: start / mean distance m (error), facing; for each method in the order above\n";
    for (const auto& fam : families) {
      std::snprintf(b, sizeof b, "  %-18s", fam.c_str());
      t += b;
      for (const auto& x : text) {
        const auto it = x.by_family.find(fam);
        if (it == x.by_family.end()) continue;
        const InteractionRow::Family& f = it->second;
        std::snprintf(b, sizeof b, "  %.2f / %.2f (%.2f) %+.2f", f.start_distance, f.distance, f.distance_err, f.facing);
        t += b;
      }
      t += "\n";
    }
  }
  return t + gates_table(gates);
}

}  // namespace pm::train
