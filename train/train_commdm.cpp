// The ComMDM block's training loop (see train_commdm.h).
#include "train/train_commdm.h"

#include <algorithm>
#include <cmath>
#include <future>
#include <set>
#include <sstream>
#include <tuple>

#include "data/humanml_dataset.h"
#include "data/skeleton.h"
#include "data/two_person_dataset.h"
#include "infer/generate.h"
#include "infer/joint_guidance.h"
#include "nn/optim.h"
#include "tensor/ops.h"
#include "train/train_loop.h"

namespace pm::train {

namespace {

struct StepBatch {
  data::TwoPersonDataset::Batch batch;
  std::vector<int64_t> t;
  Tensor noise, other_noise;
};

StepBatch make_batch(const data::TwoPersonDataset& ds, const ComMdmTrainOptions& opt, int64_t step, int64_t steps_T) {
  const int64_t per_epoch = std::max<int64_t>(1, ds.size() / opt.batch);
  const int64_t epoch = step / per_epoch, at = step % per_epoch;
  const std::vector<int64_t> order = ds.epoch_order(opt.seed, epoch);
  Generator data_rng = stream(opt.seed, step, kData), t_rng = stream(opt.seed, step, kTimestep),
            noise_rng = stream(opt.seed, step, kNoise), other_rng = stream(opt.seed, step, kOtherNoise);
  std::vector<int64_t> idx(static_cast<size_t>(opt.batch));
  for (int64_t i = 0; i < opt.batch; ++i) idx[static_cast<size_t>(i)] = order[static_cast<size_t>((at * opt.batch + i) % ds.size())];
  StepBatch b;
  b.batch = ds.sample_batch(idx, data_rng);
  for (int64_t i = 0; i < opt.batch; ++i) b.t.push_back(static_cast<int64_t>(data::uniform_below(t_rng, steps_T)));
  b.noise = Tensor::randn(b.batch.motion.shape(), noise_rng);
  b.other_noise = Tensor::randn(b.batch.other_motion.shape(), other_rng);
  return b;
}

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string part;
  while (std::getline(ss, part, ','))
    if (!part.empty()) out.push_back(part);
  return out;
}

// The block options that a resumed run's record and --init-block compare, as (config key, a's,
// b's), in the run record's names; block_words as whether there is a vocabulary (a_words for a,
// whose words a resumed run has not read yet). The split is compared apart (a resume may leave it 0).
std::vector<std::tuple<std::string, nlohmann::json, nlohmann::json>> block_options(const nn::ComMdmConfig& a,
                                                                                   bool a_words,
                                                                                   const nn::ComMdmConfig& b) {
  return {{"func", a.func, b.func},
          {"com_layers", a.layers, b.layers},
          {"com_heads", a.heads, b.heads},
          {"com_ff_size", a.ff_size, b.ff_size},
          {"prior_dropout", a.prior_dropout, b.prior_dropout},
          {"canon_gain", a.canon_gain, b.canon_gain},
          {"person_roles", a.person_roles, b.person_roles},
          {"canon_sigma", a.canon_sigma, b.canon_sigma},
          {"block_words", a_words, !b.block_words.empty()}};
}

// --init-block: the block of `path` (a ComMDM checkpoint, whole or block-only) copied into `model`,
// a fresh run's, after checking that both have one block shape and one prior.
void start_block_from(nn::ComMdm& model, const std::string& path, const std::string& mode, nlohmann::json& settings) {
  nn::Checkpoint ck;
  const std::unique_ptr<nn::ComMdm> from = nn::load_commdm(path, &ck);
  const nlohmann::json record = ck.config.value("train_commdm", nlohmann::json::object());
  PM_CHECK(!record.contains("mode") || record["mode"] == mode, "train commdm --init-block: ", path, "'s block was "
           "trained in ", record.value("mode", std::string()), " mode, this run is ", mode, " mode");
  const nn::ComMdmConfig &want = model.com_config, &got = from->com_config;
  auto fields = block_options(want, !want.block_words.empty(), got);
  fields.emplace_back("split", want.split, got.split);
  std::string diffs;
  for (const auto& [key, w, g] : fields) {
    if (w == g) continue;
    std::string flag = key;
    std::replace(flag.begin(), flag.end(), '_', '-');
    diffs += "\n  --" + flag + ": this run has " + w.dump() + ", the block " + g.dump();
  }
  if (diffs.empty() && want.block_words != got.block_words) {
    // The vocabulary comes from the training captions (--data, --splits, --max-train).
    size_t i = 0;
    while (i < want.block_words.size() && i < got.block_words.size() && want.block_words[i] == got.block_words[i]) ++i;
    diffs += "\n  the bag of words: this run's captions give " + std::to_string(want.block_words.size()) +
             " words, the block has " + std::to_string(got.block_words.size()) + "; word " + std::to_string(i) +
             " is '" + (i < want.block_words.size() ? want.block_words[i] : "") + "' here, '" +
             (i < got.block_words.size() ? got.block_words[i] : "") + "' in the block (pass the --data, --splits "
             "and --max-train it was trained on)";
  }
  PM_CHECK(diffs.empty(), "train commdm --init-block: ", path, "'s block is not the one this run builds:", diffs,
           "\nPass the options it was trained with.");
  const nn::NamedTensors mine = model.state_dict(), theirs = from->state_dict();
  PM_CHECK(mine.size() == theirs.size(), "train commdm --init-block: ", path, " has ", theirs.size(),
           " tensors, this run's model ", mine.size());
  nn::NamedTensors block;
  for (size_t i = 0; i < mine.size(); ++i) {
    const auto& [key, t] = mine[i];
    PM_CHECK(theirs[i].first == key && theirs[i].second.shape() == t.shape(), "train commdm --init-block: ", path,
             "'s tensor ", i, " is ", theirs[i].first, " ", theirs[i].second.shape(), ", this run's ", key, " ",
             t.shape());
    if (key.rfind("multi_person.", 0) == 0) {
      block.emplace_back(key.substr(13), theirs[i].second);
    } else {
      PM_CHECK(std::equal(t.data(), t.data() + t.numel(), theirs[i].second.data()), "train commdm --init-block: ",
               path, "'s block was trained on another prior than --prior (", key, " differs",
               ck.config.contains("prior_file") ? "; the block names " + ck.config["prior_file"].dump() : std::string(),
               ")");
    }
  }
  model.multi_person->load_state_dict(block);
  settings["init_block_step"] = ck.step;
}

}  // namespace

Tensor prefix_noise_filter(int64_t T1, int64_t F, int64_t prefix) {
  PM_CHECK(T1 >= 1 && F >= 1 && prefix >= 0, "prefix_noise_filter: expected T1, F >= 1 and prefix >= 0, got ", T1, ", ",
           F, ", ", prefix);
  Tensor keep = Tensor::zeros(Shape{1, T1, F});
  std::fill_n(keep.data(), std::min(prefix + 1, T1) * F, 1.0f);
  return keep;
}

Tensor canon_l2(const Tensor& pred, const Tensor& target) {
  PM_CHECK(pred.ndim() == 3 && pred.shape() == target.shape() && pred.size(1) >= 1 && pred.size(2) >= 4,
           "canon_l2: expected pred and target (B, 1+T, F >= 4) of one shape, got ", pred.shape(), " and ", target.shape());
  // Only the canon frame's 4 numbers: (B, 1, 4), not a mask over the whole motion.
  auto canon = [](const Tensor& x) { return narrow(narrow(x, 1, 0, 1), 2, 0, 4); };
  const Tensor d = sub(canon(pred), canon(target));
  return mean(mul(d, d));
}

PairPlacements pair_placements(const Tensor& pred, const Tensor& target, const Tensor& other, const Tensor& mask,
                               const std::vector<int64_t>& current, const Tensor& mean, const Tensor& std,
                               float canon_gain) {
  PM_CHECK(pred.ndim() == 3 && pred.shape() == target.shape() && pred.shape() == other.shape() && pred.size(1) >= 2 &&
               pred.size(2) == data::kFeatures,
           "pair_joint_l2: expected pred, target and other (B, 1+T, ", data::kFeatures, ") of one shape with T >= 1, got ",
           pred.shape(), ", ", target.shape(), " and ", other.shape());
  const int64_t B = pred.size(0), T = pred.size(1) - 1, F = pred.size(2);
  PM_CHECK(mask.shape() == (Shape{B, T + 1}), "pair_joint_l2: expected a mask of shape [", B, ", ", T + 1, "], got ",
           mask.shape());
  PM_CHECK(static_cast<int64_t>(current.size()) == B, "pair_joint_l2: expected ", B, " current persons, got ",
           current.size());
  PM_CHECK(mean.numel() == F && std.numel() == F, "pair_joint_l2: expected a mean and std of ", F, " values, got ",
           mean.numel(), " and ", std.numel());
  PM_CHECK(canon_gain > 0, "pair_joint_l2: expected a positive canon gain, got ", canon_gain);
  // Per-row constants (B, 1, 1), which formula: the original's placement moves person 1 after
  // rotating it, so person 0, seen from person 1, is moved before.
  Tensor cur0 = Tensor::empty(Shape{B, 1, 1}), cur1 = Tensor::empty(Shape{B, 1, 1});
  for (int64_t b = 0; b < B; ++b) {
    const int64_t c = current[static_cast<size_t>(b)];
    PM_CHECK(c == 0 || c == 1, "pair_joint_l2: row ", b, "'s current person must be 0 or 1, got ", c);
    cur0.data()[b] = c == 0 ? 1.0f : 0.0f, cur1.data()[b] = c == 1 ? 1.0f : 0.0f;
  }
  PairPlacements out;
  out.mask = Tensor::empty(Shape{B, T});
  for (int64_t b = 0; b < B; ++b) std::copy_n(mask.data() + b * (T + 1) + 1, T, out.mask.data() + b * T);
  const Tensor m = mean.reshape(Shape{1, 1, F}), s = std.reshape(Shape{1, 1, F});
  // A canon frame's pose: the yaw R(a, b) = [[a, 0, b], [0, 1, 0], [−b, 0, a]] that
  // rotation_6d_to_matrix makes of (c0, 0, c1 | 0, 1, 0), and the translation 10·(c2, 0, c3).
  struct Pose {
    Tensor a, b, tx, tz;  // (B, 1, 1) each
  };
  auto pose = [&](const Tensor& x) {
    auto value = [&](int k) { return mul(narrow(narrow(x, 1, 0, 1), 2, k, 1), 1.0f / canon_gain); };
    const Tensor c0 = value(0), c1 = value(1);
    const Tensor inv = rsqrt(add(add(mul(c0, c0), mul(c1, c1)), 1e-12f));
    return Pose{mul(c0, inv), mul(c1, inv), mul(value(2), data::kCanonScale), mul(value(3), data::kCanonScale)};
  };
  // With Q = R_other·R_curᵀ = R(α, β) and Δ = t_cur − t_other: Q·(j + Δ) for current 0, Q·j + Δ
  // for current 1 (the header's two formulas).
  const int64_t J = data::kJoints;
  auto placed = [&](const Tensor& x, const Pose& cur, const Pose& oth) {
    const Tensor j = infer::recover_from_ric_graph(add(mul(narrow(x, 1, 1, T), s), m)).reshape(Shape{B, T * J, 3});
    const Tensor alpha = add(mul(oth.a, cur.a), mul(oth.b, cur.b)), beta = sub(mul(oth.b, cur.a), mul(oth.a, cur.b));
    const Tensor dx = sub(cur.tx, oth.tx), dz = sub(cur.tz, oth.tz);
    const Tensor ux = add(narrow(j, 2, 0, 1), mul(dx, cur0)), uz = add(narrow(j, 2, 2, 1), mul(dz, cur0));
    const Tensor px = add(add(mul(alpha, ux), mul(beta, uz)), mul(dx, cur1));
    const Tensor pz = add(sub(mul(alpha, uz), mul(beta, ux)), mul(dz, cur1));
    return concat({px, narrow(j, 2, 1, 1), pz}, 2).reshape(Shape{B, T, J, 3});
  };
  Pose oth;
  {
    NoGradGuard no_grad;
    oth = pose(other);
    out.truth = placed(target, pose(target), oth);
  }
  out.pred = placed(pred, pose(pred), oth);
  return out;
}

Tensor PairPlacements::joint_l2(bool root_only) const {
  const int64_t B = pred.size(0), T = pred.size(1), J = root_only ? 1 : pred.size(2);
  auto coords = [&](const Tensor& x) { return (root_only ? narrow(x, 2, 0, 1) : x).reshape(Shape{B, T, J * 3}); };
  return masked_l2(coords(pred), coords(truth), mask);
}

Tensor pair_joint_l2(const Tensor& pred, const Tensor& target, const Tensor& other, const Tensor& mask,
                     const std::vector<int64_t>& current, const Tensor& mean, const Tensor& std, float canon_gain,
                     bool root_only) {
  return pair_placements(pred, target, other, mask, current, mean, std, canon_gain).joint_l2(root_only);
}

TrainResult train_commdm(const ComMdmTrainOptions& opt) {
  PM_CHECK(opt.batch > 0 && opt.steps > 0 && opt.save_every > 0, "train commdm: batch, steps and save_every must be positive");
  PM_CHECK(!opt.out.empty(), "train commdm: an output checkpoint path is required");
  PM_CHECK(opt.mode == "text" || opt.mode == "prefix", "train commdm: --mode must be text or prefix, got '", opt.mode, "'");
  PM_CHECK(opt.max_train >= 0, "train commdm: --max-train must be >= 0, got ", opt.max_train);
  PM_CHECK(opt.canon_weight >= 0, "train commdm: --canon-weight must be >= 0, got ", opt.canon_weight);
  PM_CHECK(opt.pair_joint_weight >= 0, "train commdm: --pair-joint-weight must be >= 0, got ", opt.pair_joint_weight);
  PM_CHECK(opt.mode == "text" || !opt.order_by_side, "train commdm: --order-by-side needs text mode (prefix completion "
           "reads the persons in its file's order)");
  PM_CHECK(opt.mode == "text" || !opt.text_from_start, "train commdm: --text-from-start needs text mode (prefix "
           "windows are crops of a fixed length)");
  PM_CHECK(opt.pair_root_weight >= 0, "train commdm: --pair-root-weight must be >= 0, got ", opt.pair_root_weight);
  data::TwoPersonOptions dopt;
  dopt.mode = opt.mode == "text" ? data::TwoPersonMode::text : data::TwoPersonMode::prefix;
  dopt.max_sequences = opt.max_train;
  dopt.canon_at_crop = opt.canon_at_crop;
  dopt.order_by_side = opt.order_by_side;
  dopt.mirrored = !opt.no_mirrors;
  dopt.text_from_start = opt.text_from_start;
  PM_CHECK(opt.mode == "text" || (opt.prefix >= 0 && opt.prefix < dopt.prefix_frames), "train commdm: the prefix must be in [0, ",
           dopt.prefix_frames, "), got ", opt.prefix);
  std::unique_ptr<nn::ComMdm> model;
  nn::Checkpoint resumed;
  int64_t step = 0;
  std::vector<std::pair<int64_t, double>> log_rows;
  nlohmann::json settings = {{"mode", opt.mode},   {"prefix", opt.prefix}, {"max_train", opt.max_train},
                             {"splits", opt.splits}, {"batch", opt.batch},   {"lr", opt.lr},
                             {"seed", opt.seed}};
  if (opt.canon_weight > 0) settings["canon_weight"] = opt.canon_weight;  // absent: 0, the original's loss
  if (opt.pair_joint_weight > 0) settings["pair_joint_weight"] = opt.pair_joint_weight;  // absent: 0
  if (opt.pair_root_weight > 0) settings["pair_root_weight"] = opt.pair_root_weight;     // absent: 0
  if (opt.canon_at_crop) settings["canon_at_crop"] = true;                 // absent: the sequence's frames
  if (opt.order_by_side) settings["order_by_side"] = true;                 // absent: the files' order
  if (opt.no_mirrors) settings["no_mirrors"] = true;                       // absent: the mirrors too
  if (opt.text_from_start) settings["text_from_start"] = true;             // absent: random window starts
  if (opt.zero_canon_head) settings["zero_canon_head"] = true;             // absent: PyTorch's initialisation
  if (!opt.init_block.empty()) settings["init_block"] = opt.init_block;    // absent: a fresh block
  const Precision prior_precision = parse_precision(opt.prior_precision);
  if (prior_precision != Precision::kFp32) settings["prior_precision"] = opt.prior_precision;  // absent: fp32
  const Precision precision = parse_precision(opt.precision);
  const TrainPrecisionScope precision_scope(precision);  // here, so a CPU without bf16 fails before any work
  if (precision != Precision::kFp32) settings["precision"] = opt.precision;
  nlohmann::json now, stored;  // a resumed run's settings and the run's record, checked once the data is read
  if (opt.resume) {
    model = nn::load_commdm(opt.out, &resumed);
    ResumePoint at = resume_point("train commdm", opt.out, resumed);
    step = at.step;
    log_rows = std::move(at.log_rows);
    // The block's shape comes from the file; options asking for another one are refused too.
    const nn::ComMdmConfig& have = model->com_config;
    now = settings, stored = model->config.extra.value("train_commdm", nlohmann::json::object());
    now["prior_precision"] = opt.prior_precision;
    if (!stored.contains("prior_precision")) stored["prior_precision"] = "fp32";
    now["precision"] = opt.precision;
    if (!stored.contains("precision")) stored["precision"] = "fp32";
    now["canon_weight"] = opt.canon_weight;
    if (!stored.contains("canon_weight")) stored["canon_weight"] = 0.0;
    now["pair_joint_weight"] = opt.pair_joint_weight;
    if (!stored.contains("pair_joint_weight")) stored["pair_joint_weight"] = 0.0;
    now["pair_root_weight"] = opt.pair_root_weight;
    if (!stored.contains("pair_root_weight")) stored["pair_root_weight"] = 0.0;
    now["canon_at_crop"] = opt.canon_at_crop;
    if (!stored.contains("canon_at_crop")) stored["canon_at_crop"] = false;
    now["order_by_side"] = opt.order_by_side;
    if (!stored.contains("order_by_side")) stored["order_by_side"] = false;
    now["no_mirrors"] = opt.no_mirrors;
    if (!stored.contains("no_mirrors")) stored["no_mirrors"] = false;
    now["text_from_start"] = opt.text_from_start;
    if (!stored.contains("text_from_start")) stored["text_from_start"] = false;
    now["zero_canon_head"] = opt.zero_canon_head;
    if (!stored.contains("zero_canon_head")) stored["zero_canon_head"] = false;
    now["init_block"] = opt.init_block;  // as given: repeat it with --resume, or leave it out if the run did
    if (!stored.contains("init_block")) stored["init_block"] = "";
    for (const auto& [key, want, got] : block_options(opt.block, opt.block_words, have)) now[key] = want, stored[key] = got;
    if (opt.block.split > 0) now["split"] = opt.block.split, stored["split"] = have.split;
  } else {
    PM_CHECK(!opt.prior.empty(), "train commdm: a fresh run needs --prior (a single-person checkpoint)");
    nn::ComMdmConfig block = opt.block;
    if (opt.block_words) {
      PM_CHECK(opt.mode == "text", "train commdm: --block-words needs text mode (prefix mode has no captions)");
      std::set<std::string> words;
      const data::TwoPersonDataset captions(opt.data, split_list(opt.splits), dopt);
      for (int64_t s = 0; s < captions.num_sequences(); ++s)  // --max-train applies (dopt)
        for (const auto& c : captions.captions(s))
          for (auto& w : nn::caption_words(c)) words.insert(w);
      block.block_words.assign(words.begin(), words.end());
    }
    Generator init(opt.seed ^ 0xC0FFEE1234567ull);
    model = nn::commdm_from_prior(opt.prior, block, init);
    if (!opt.init_block.empty()) {
      PM_CHECK(!opt.zero_canon_head, "train commdm: --zero-canon-head initialises a fresh block; --init-block starts "
               "from ", opt.init_block, "'s");
      start_block_from(*model, opt.init_block, opt.mode, settings);
    } else if (opt.zero_canon_head) {
      NoGradGuard no_grad;
      nn::MultiPersonBlock& mp = *model->multi_person;
      mp.canon_out->weight.fill_(0.0f), mp.canon_out->bias.fill_(0.0f);
      if (mp.words != nullptr) {
        Generator words_init(opt.seed ^ 0x3030C0DEull);
        const Tensor w = Tensor::randn(mp.words->weight.shape(), words_init);
        std::copy_n(w.data(), w.numel(), mp.words->weight.data());
      }
    }
    if (opt.mode == "prefix") model->config.cond_mask_prob = 1.0f;  // fully unconditional (§5.5)
    model->com_config.prior = model->config;
    settings["prior"] = opt.prior;
  }
  // The prior's own normalisation where it carries one (priormdm's priors do), not the folder's:
  // the block must see data normalised as the prior's training data was. Others (converted
  // checkpoints) use the folder's Mean/Std, the HumanML3D statistics for 3DPW.
  if (model->config.extra.contains("normalization")) std::tie(dopt.mean, dopt.std) = infer::model_normalization(*model);
  data::TwoPersonDataset ds(opt.data, split_list(opt.splits), dopt);
  if (!model->config.extra.contains("normalization"))  // sampling needs the statistics the block saw
    model->config.extra["normalization"] = {{"mean", ds.mean().to_vector()}, {"std", ds.std_dev().to_vector()}};

  if (!opt.resume) {
    settings["sequences"] = ds.num_sequences();
    model->config.extra["train_commdm"] = settings;
  } else {
    now["sequences"] = ds.num_sequences();
    check_resume_settings("train commdm", opt.out, stored, now);
  }
  const nn::MdmConfig& mc = model->config;
  const infer::GaussianDiffusion diffusion(infer::training_diffusion(*model));
  nn::attach_clip(*model, opt.clip);
  const bool has_text = model->has_text_encoder();
  PM_CHECK(opt.mode == "prefix" || has_text, "train commdm: text mode: ", nn::clip_missing_message());

  // AdamW over the block only: the prior's parameters get no state and no work.
  nn::FlatParameters flat = nn::flatten_parameters(*model->multi_person);
  nn::AdamWOptions ao;
  ao.lr = opt.lr;
  nn::AdamW adam(flat, ao);
  if (opt.resume) {
    nn::NamedTensors state;
    for (const auto& [k, v] : resumed.optimizer)  // saved under the model's names
      if (k.rfind("multi_person.", 0) == 0) state.emplace_back(k.substr(13), v);
    adam.load_state(state, step);
  }
  Generator dropout_rng(0);
  model->set_generator(&dropout_rng);
  model->train();

  const std::string log_path = opt.out + ".loss.csv";
  write_log(log_path, log_rows, false);
  std::vector<std::pair<int64_t, double>> pending;
  auto save = [&](int64_t at) {
    nn::Checkpoint ck;
    ck.state_dict = model->state_dict();
    nn::ComMdmConfig cc = model->com_config;
    cc.prior = model->config;
    ck.config = cc.to_json();
    for (const auto& [k, v] : adam.state()) ck.optimizer.emplace_back("multi_person." + k, v);
    ck.step = at;
    nn::save_checkpoint(opt.out, ck);
    write_log(log_path, pending, true);
    pending.clear();
  };
  TrainResult result{step, NAN};
  if (opt.progress) opt.progress(step, opt.steps, step ? "resumed" : "");
  std::future<StepBatch> next;
  auto launch = [&](int64_t at) {
    return std::async(std::launch::async, make_batch, std::cref(ds), std::cref(opt), at, diffusion.num_steps());
  };
  if (step < opt.steps) next = launch(step);
  // One scope for the whole run: the frozen weights are packed once (bf16) and never change; the
  // block's layers record a graph, so they never use the packs.
  const PrecisionScope prior_scope(prior_precision);
  while (step < opt.steps) {
    StepBatch b = next.get();
    if (step + 1 < opt.steps) next = launch(step + 1);
    dropout_rng = stream(opt.seed, step, kDropout);
    flat.zero_grad();
    data::TwoPersonDataset::Batch& d = b.batch;
    nn::scale_canon(d.motion, model->com_config.canon_gain);  // the diffusion's space (ComMdmConfig::canon_gain)
    nn::scale_canon(d.other_motion, model->com_config.canon_gain);
    const int64_t B = d.motion.size(0), T1 = d.motion.size(1);
    // Prefix mode: canon + prefix frames are noise-filtered (§5.5).
    const Tensor keep = opt.mode == "prefix" ? prefix_noise_filter(T1, d.motion.size(2), opt.prefix) : Tensor();
    const Tensor x_t = diffusion.q_sample(d.motion, b.t, b.noise, keep);
    const Tensor other_t = diffusion.q_sample(d.other_motion, b.t, b.other_noise, keep);
    Tensor text;
    std::vector<uint8_t> uncond;
    {
      NoGradGuard no_grad;  // the text encoder is part of the frozen prior
      if (has_text) text = model->encode_text(d.texts);
      else text = Tensor::zeros(Shape{B, mc.clip_dim});  // prefix mode: every row is unconditional
    }
    if (opt.mode == "prefix") uncond.assign(static_cast<size_t>(B), 1);
    const IndexTensor tt(Shape{B}, b.t);
    std::vector<std::vector<int64_t>> roles;  // person_roles: the current person's file decides (p0 owns the canon frame)
    if (model->com_config.person_roles) {
      roles.assign(2, std::vector<int64_t>(static_cast<size_t>(B)));
      for (int64_t r = 0; r < B; ++r) {
        const int64_t cur = d.person_ids[static_cast<size_t>(r)] == 0 ? 0 : 1;
        roles[0][static_cast<size_t>(r)] = cur, roles[1][static_cast<size_t>(r)] = 1 - cur;
      }
    }
    const Tensor words = has_text ? model->bag_of_words(d.texts) : Tensor();
    const Tensor x0_hat = model->forward_persons({x_t, other_t}, tt, text, uncond, {0}, roles, words)[0];
    Tensor loss = masked_l2(x0_hat, d.motion, d.mask);
    if (opt.canon_weight > 0) loss = add(loss, mul(canon_l2(x0_hat, d.motion), static_cast<float>(opt.canon_weight)));
    if (opt.pair_joint_weight > 0 || opt.pair_root_weight > 0) {  // one placement serves both terms
      const PairPlacements placed =
          pair_placements(x0_hat, d.motion, d.other_motion, d.mask, std::vector<int64_t>(d.person_ids.begin(), d.person_ids.end()),
                          ds.mean(), ds.std_dev(), model->com_config.canon_gain);
      if (opt.pair_joint_weight > 0) loss = add(loss, mul(placed.joint_l2(false), static_cast<float>(opt.pair_joint_weight)));
      if (opt.pair_root_weight > 0) loss = add(loss, mul(placed.joint_l2(true), static_cast<float>(opt.pair_root_weight)));
    }
    loss.backward();
    adam.step();
    ++step;
    result = {step, loss.item()};
    finish_step("train commdm", step, result.loss, opt.steps, opt.save_every, pending, opt.progress, save);
  }
  return result;
}

}  // namespace pm::train
