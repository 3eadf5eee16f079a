// The prior's training loop (see train_prior.h).
#include "train/train_prior.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <future>
#include <sstream>

#include "data/humanml_dataset.h"
#include "data/masks.h"
#include "data/motion_repr.h"
#include "infer/generate.h"
#include "infer/joint_guidance.h"
#include "nn/commdm.h"
#include "nn/optim.h"
#include "tensor/ops.h"
#include "train/train_loop.h"

namespace pm::train {

namespace {

struct StepBatch {
  data::HumanMLDataset::Batch batch;
  std::vector<int64_t> t;
  Tensor noise;
  Tensor keep;  // the control's known features (fine-tuning), else undefined
};

StepBatch make_batch(const data::HumanMLDataset& ds, const PriorTrainOptions& opt, int64_t step, int64_t steps_T) {
  const int64_t per_epoch = ds.size() / opt.batch;
  const int64_t epoch = step / per_epoch, at = step % per_epoch;
  const std::vector<int64_t> order = ds.epoch_order(opt.seed, epoch);
  Generator data_rng = stream(opt.seed, step, kData), t_rng = stream(opt.seed, step, kTimestep),
            noise_rng = stream(opt.seed, step, kNoise);
  StepBatch b;
  b.batch = ds.sample_batch(std::span<const int64_t>(order.data() + at * opt.batch, opt.batch), data_rng);
  for (int64_t i = 0; i < opt.batch; ++i) b.t.push_back(static_cast<int64_t>(data::uniform_below(t_rng, steps_T)));
  b.noise = Tensor::randn(b.batch.motion.shape(), noise_rng);
  b.keep = control_keep_mask(opt, b.batch.lengths, b.batch.motion.size(1), step);
  return b;
}

}  // namespace

Tensor control_keep_mask(const PriorTrainOptions& opt, const std::vector<int64_t>& lengths, int64_t frames, int64_t step) {
  if (opt.masks.empty()) return Tensor();
  Tensor keep = data::inpainting_mask_batch(opt.masks, lengths, frames);
  if (opt.keyframe_prob <= 0) return keep;
  const int64_t B = static_cast<int64_t>(lengths.size()), F = keep.size(2);
  Generator rng = stream(opt.seed, step, kKeyframes);
  std::vector<float> chosen(static_cast<size_t>(frames));
  for (int64_t b = 0; b < B; ++b) {
    float u = 0;
    rng.uniform(&u, 1);
    const int64_t k = 1 + static_cast<int64_t>(data::uniform_below(rng, static_cast<uint64_t>(opt.max_keyframes)));
    if (u >= opt.keyframe_prob) continue;  // dense; both draws are taken either way
    const int64_t len = std::min(lengths[static_cast<size_t>(b)], frames);
    // k distinct frames of [0, len) by a partial Fisher–Yates shuffle.
    std::vector<int64_t> order(static_cast<size_t>(len));
    for (int64_t i = 0; i < len; ++i) order[static_cast<size_t>(i)] = i;
    std::fill(chosen.begin(), chosen.end(), 0.0f);
    for (int64_t i = 0; i < std::min(k, len); ++i) {
      const int64_t j = i + static_cast<int64_t>(data::uniform_below(rng, static_cast<uint64_t>(len - i)));
      std::swap(order[static_cast<size_t>(i)], order[static_cast<size_t>(j)]);
      chosen[static_cast<size_t>(order[static_cast<size_t>(i)])] = 1.0f;
    }
    float* row = keep.data() + b * frames * F;
    for (int64_t t = 0; t < frames; ++t)
      if (chosen[static_cast<size_t>(t)] == 0.0f) std::fill(row + t * F, row + (t + 1) * F, 0.0f);
  }
  return keep;
}

Tensor masked_l2(const Tensor& pred, const Tensor& target, const Tensor& mask) {
  PM_CHECK(pred.ndim() == 3 && pred.shape() == target.shape(), "masked_l2: expected pred and target (B, T, F) of one shape, got ",
           pred.shape(), " and ", target.shape());
  const int64_t B = pred.size(0), T = pred.size(1), F = pred.size(2);
  PM_CHECK(mask.shape() == (Shape{B, T}), "masked_l2: expected a mask of shape [", B, ", ", T, "], got ", mask.shape());
  Tensor w = Tensor::empty(Shape{B});
  for (int64_t b = 0; b < B; ++b) {
    double valid = 0;
    for (int64_t t = 0; t < T; ++t) valid += mask.data()[b * T + t];
    w.data()[b] = valid > 0 ? static_cast<float>(1.0 / (valid * static_cast<double>(F))) : 0.0f;
  }
  Tensor d = sub(pred, target);
  Tensor per_row = sum(mask_mul(mul(d, d), mask.reshape(Shape{B, T, 1})), {1, 2});  // (B)
  return mean(mask_mul(per_row, w));
}

GeometricLosses geometric_losses(const Tensor& pred, const Tensor& target, const Tensor& mask, const Tensor& mean,
                                 const Tensor& std) {
  PM_CHECK(pred.ndim() == 3 && pred.shape() == target.shape() && pred.size(2) == data::kFeatures,
           "geometric_losses: expected pred and target (B, T, ", data::kFeatures, ") of one shape, got ", pred.shape(),
           " and ", target.shape());
  const int64_t B = pred.size(0), T = pred.size(1), F = pred.size(2), J = data::kJoints;
  PM_CHECK(T >= 2, "geometric_losses: expected at least 2 frames, got ", T);
  PM_CHECK(mask.shape() == (Shape{B, T}), "geometric_losses: expected a mask of shape [", B, ", ", T, "], got ",
           mask.shape());
  PM_CHECK(mean.numel() == F && std.numel() == F, "geometric_losses: expected a mean and std of ", F, " values, got ",
           mean.numel(), " and ", std.numel());
  const Tensor m = mean.reshape(Shape{1, 1, F}), s = std.reshape(Shape{1, 1, F});
  const Tensor joints = infer::recover_from_ric_graph(add(mul(pred, s), m));  // (B, T, 22, 3)
  Tensor gt_joints;
  {
    NoGradGuard no_grad;
    gt_joints = infer::recover_from_ric_graph(add(mul(target, s), m));
  }
  // The pairs (t, t + 1) count where frame t + 1 is valid (the original's mask[..., 1:]).
  Tensor pair_mask = Tensor::empty(Shape{B, T - 1});
  for (int64_t b = 0; b < B; ++b)
    std::copy_n(mask.data() + b * T + 1, T - 1, pair_mask.data() + b * (T - 1));
  GeometricLosses g;
  g.rcxyz = masked_l2(joints.reshape(Shape{B, T, J * 3}), gt_joints.reshape(Shape{B, T, J * 3}), mask);
  auto frame_diff = [&](const Tensor& x) { return sub(narrow(x, 1, 1, T - 1), narrow(x, 1, 0, T - 1)); };
  g.vel = masked_l2(narrow(frame_diff(pred), 2, 0, F - 1), narrow(frame_diff(target), 2, 0, F - 1), pair_mask);
  const IndexTensor feet(Shape{4}, std::vector<int64_t>{7, 10, 8, 11});
  const Tensor pred_step = frame_diff(index_select(joints, 2, feet));  // (B, T - 1, 4, 3)
  Tensor contact = Tensor::zeros(Shape{B, T - 1, 4, 1});
  {
    const Tensor gt_step = frame_diff(index_select(gt_joints, 2, feet));
    const float* d = gt_step.data();
    for (int64_t i = 0; i < B * (T - 1) * 4; ++i) {
      const double n = std::sqrt(static_cast<double>(d[3 * i]) * d[3 * i] + static_cast<double>(d[3 * i + 1]) * d[3 * i + 1] +
                                 static_cast<double>(d[3 * i + 2]) * d[3 * i + 2]);
      contact.data()[i] = n <= 0.01 ? 1.0f : 0.0f;
    }
  }
  g.fc = masked_l2(mask_mul(pred_step, contact).reshape(Shape{B, T - 1, 12}), Tensor::zeros(Shape{B, T - 1, 12}),
                   pair_mask);
  return g;
}

TrainResult train_prior(const PriorTrainOptions& opt) {
  const bool finetune = !opt.init_from.empty();
  const char* what = finetune ? "train control" : "train prior";
  PM_CHECK(opt.batch > 0 && opt.steps > 0 && opt.save_every > 0, what, ": batch, steps and save_every must be positive");
  PM_CHECK(!opt.out.empty(), what, ": an output checkpoint path is required");
  PM_CHECK(opt.masks.empty() || finetune, what, ": inpainting masks are for fine-tuning a prior (train control --prior)");
  const bool continuing = !opt.continue_from.empty();
  PM_CHECK(!continuing || (!finetune && !opt.resume), what,
           ": --continue-from starts a fresh run from a prior; it does not combine with ",
           finetune ? "fine-tuning (--prior)" : "--resume (which continues --out itself)");
  PM_CHECK(!continuing || !std::filesystem::exists(opt.out) || !std::filesystem::exists(opt.continue_from) ||
               !std::filesystem::equivalent(opt.continue_from, opt.out),
           what, ": --out ", opt.out, " is the --continue-from file itself; write the continued run to another file");
  for (const auto& name : opt.masks) data::mask_feature_indices(name);  // throws, listing the valid names
  PM_CHECK(opt.keyframe_prob >= 0 && opt.keyframe_prob <= 1, what, ": --keyframes is a probability in [0, 1], got ",
           opt.keyframe_prob);
  PM_CHECK(opt.keyframe_prob == 0 || !opt.masks.empty(), what, ": --keyframes sparsifies a control mask (give --mask)");
  PM_CHECK(opt.max_keyframes >= 1, what, ": --max-keyframes must be at least 1, got ", opt.max_keyframes);
  data::HumanMLDataset ds(opt.data, opt.split);
  PM_CHECK(ds.size() >= opt.batch, what, ": ", opt.data, " has ", ds.size(), " training items, fewer than one batch of ",
           opt.batch);
  PM_CHECK(opt.diffusion.respacing.empty(), what, ": train on the full process (respacing is for sampling)");

  std::unique_ptr<nn::Mdm> model;
  nn::Checkpoint resumed;
  int64_t step = 0;
  std::vector<std::pair<int64_t, double>> log_rows;
  nlohmann::json settings = {{"batch", opt.batch},           {"lr", opt.lr},
                             {"seed", opt.seed},             {"weight_decay", opt.weight_decay},
                             {"grad_clip", opt.grad_clip}, {"split", opt.split}};
  if (finetune) settings["prior"] = opt.init_from, settings["mask"] = opt.masks;  // named as the flags
  if (opt.keyframe_prob > 0) settings["keyframes"] = opt.keyframe_prob, settings["max_keyframes"] = opt.max_keyframes;
  const Precision precision = parse_precision(opt.precision);
  const TrainPrecisionScope precision_scope(precision);  // here, so a CPU without bf16 fails before any work
  if (precision != Precision::kFp32) settings["precision"] = opt.precision;  // absent: fp32
  const bool geometric = opt.lambda_rcxyz != 0 || opt.lambda_vel != 0 || opt.lambda_fc != 0;
  PM_CHECK(opt.lambda_rcxyz >= 0 && opt.lambda_vel >= 0 && opt.lambda_fc >= 0, what, ": the geometric loss weights "
           "must be >= 0, got --lambda-rcxyz ", opt.lambda_rcxyz, " --lambda-vel ", opt.lambda_vel, " --lambda-fc ",
           opt.lambda_fc);
  if (geometric)  // absent: 0, the original's HumanML3D MDM
    settings["lambda_rcxyz"] = opt.lambda_rcxyz, settings["lambda_vel"] = opt.lambda_vel, settings["lambda_fc"] = opt.lambda_fc;
  if (opt.resume) {
    model = nn::load_mdm(opt.out, &resumed);
    nn::attach_clip(*model, opt.clip);
    ResumePoint at = resume_point(what, opt.out, resumed);
    step = at.step;
    log_rows = std::move(at.log_rows);
    nlohmann::json stored = model->config.extra.value("train", nlohmann::json::object());
    // A fine-tune's record always names its masks: resuming it as a plain prior (or the reverse) is refused.
    if (finetune || model->config.extra.contains("inpainting_mask"))
      stored["mask"] = model->config.extra.value("inpainting_mask", std::vector<std::string>{});
    nlohmann::json now = settings;
    now["mask"] = opt.masks;
    now["precision"] = opt.precision;
    if (!stored.contains("precision")) stored["precision"] = "fp32";
    // A sparse run resumed dense (or the reverse) is refused too.
    if (finetune || stored.contains("keyframes")) {
      if (!stored.contains("keyframes")) stored["keyframes"] = 0.0;
      now["keyframes"] = opt.keyframe_prob;
    }
    // The average may start on a resume (none stored); once started, it can't change or stop.
    if (stored.contains("ema")) {
      now["ema"] = opt.ema;
      settings["ema_start"] = stored.value("ema_start", int64_t{0});
    }
    if (stored.contains("continued_from")) settings["continued_from"] = stored["continued_from"];
    for (const char* k : {"lambda_rcxyz", "lambda_vel", "lambda_fc"})
      if (!stored.contains(k)) stored[k] = 0.0;
    now["lambda_rcxyz"] = opt.lambda_rcxyz, now["lambda_vel"] = opt.lambda_vel, now["lambda_fc"] = opt.lambda_fc;
    check_resume_settings(what, opt.out, stored, now);
    PM_CHECK(!opt.trans_emb || model->config.trans_emb, what, ": ", opt.out, " has no transition embedding, and a "
             "resumed run cannot add one (start the run with --trans-emb)");
  } else if (finetune) {
    const nn::Checkpoint prior = nn::load_checkpoint(opt.init_from);
    model = nn::mdm_from_checkpoint(prior, opt.init_from);
    nn::attach_clip(*model, opt.clip);
    PM_CHECK(model->has_text_encoder(), what, ": ", opt.init_from, ": ", nn::clip_missing_message());
    nlohmann::json& extra = model->config.extra;
    // A converted prior carries no normalisation: the corpus's statistics are used and recorded.
    if (!extra.contains("normalization"))
      extra["normalization"] = {{"mean", ds.mean().to_vector()}, {"std", ds.std_dev().to_vector()}};
    extra["finetuned_from"] = {{"path", opt.init_from},
                               {"step", prior.step},
                               {"fingerprint", nn::prior_fingerprint(prior.state_dict)},
                               {"train", extra.value("train", nlohmann::json())}};
    extra["inpainting_mask"] = opt.masks;
    extra["filter_noise"] = true;
  } else if (continuing) {
    const nn::Checkpoint prior = nn::load_checkpoint(opt.continue_from);
    PM_CHECK(prior.config.value("inpainting_mask", nlohmann::json::array()).empty(), what, ": ", opt.continue_from,
             " is a joint-control fine-tune (masks ", prior.config.at("inpainting_mask").dump(),
             "); --continue-from takes a prior (resume a fine-tune with train control --resume)");
    model = nn::mdm_from_checkpoint(prior, opt.continue_from);
    nn::attach_clip(*model, opt.clip);
    PM_CHECK(model->config.extra.contains("normalization"), what, ": ", opt.continue_from,
             " carries no normalisation (a converted prior): fine-tune it with train control, or train a fresh prior");
    PM_CHECK(prior.step >= 0, what, ": ", opt.continue_from, " records no training step; --continue-from needs the "
             "step it stopped at (a checkpoint written by train prior or pack)");
    if (opt.trans_emb && !model->config.trans_emb) {
      Generator init(opt.seed ^ 0x7A11E5B0C0FFEEull);
      model = nn::with_transition_embedding(*model, init);
      nn::attach_clip(*model, opt.clip);
      settings["trans_emb_added"] = true;
    }
    step = prior.step;
    PM_CHECK(step < opt.steps, what, ": ", opt.continue_from, " is already at step ", step, "; --steps (the total) is ",
             opt.steps);
    const nlohmann::json before = model->config.extra.value("train", nlohmann::json::object());
    // The run's settings are this run's; what it grew from is kept beside them.
    settings["continued_from"] = {{"path", opt.continue_from},
                                  {"step", prior.step},
                                  {"fingerprint", nn::prior_fingerprint(prior.state_dict)},
                                  {"train", before}};
  } else {
    nn::MdmConfig c = opt.model;
    c.trans_emb = c.trans_emb || opt.trans_emb;
    std::shared_ptr<const nn::Clip> clip;
    if (!opt.clip.empty()) {  // CLIP text: no built-in encoder; embeddings as wide as CLIP's
      clip = nn::load_clip(opt.clip);
      c.text_encoder = nullptr;
      c.clip_dim = clip->model->config.embed_dim;
    } else if (c.text_encoder.is_null()) {
      std::vector<std::string> captions;
      for (int64_t i = 0; i < ds.size(); ++i)
        for (const auto& line : ds.texts(i)) captions.push_back(line.caption);
      nn::BuiltinTextOptions t;
      t.vocab = nn::build_vocab(captions);
      t.output_dim = c.clip_dim;
      c.text_encoder = t.to_json();
    }
    c.extra["diffusion_steps"] = opt.diffusion.steps;
    c.extra["noise_schedule"] = opt.diffusion.schedule;
    c.extra["sigma_small"] = opt.diffusion.sigma_small;
    c.extra["dataset"] = "humanml";
    // The normalisation travels with the model, so sampling needs no dataset folder.
    c.extra["normalization"] = {{"mean", ds.mean().to_vector()}, {"std", ds.std_dev().to_vector()}};
    Generator init(opt.seed ^ 0x9E3779B97F4A7C15ull);
    model = std::make_unique<nn::Mdm>(nn::MdmConfig::from_json(c.to_json()), init);
    if (clip) model->attach_clip(clip);
  }
  PM_CHECK(model->has_text_encoder() || model->config.cond_mode != "text", what, ": ", opt.resume ? opt.out : continuing ? opt.continue_from : opt.init_from,
           ": ", nn::clip_missing_message());
  PM_CHECK(model->config.input_feats() == ds.mean().numel(), what, ": the model has ", model->config.input_feats(),
           " features, the corpus ", ds.mean().numel());
  PM_CHECK(opt.ema >= 0 && opt.ema < 1, what, ": --ema is a decay in [0, 1) (0: off), got ", opt.ema);
  const bool resumed_average = opt.resume && model->config.extra.value("train", nlohmann::json::object()).contains("ema");
  if (opt.ema > 0) {
    settings["ema"] = opt.ema;
    if (!settings.contains("ema_start")) settings["ema_start"] = step;
  }
  model->config.extra["train"] = settings;
  model->config.extra["train"]["data"] = opt.data;
  // The process the model was made with (a fine-tune keeps its prior's).
  const infer::GaussianDiffusion diffusion(infer::training_diffusion(*model));
  // The geometric losses un-normalise with the model's own statistics (a fine-tune keeps its prior's).
  Tensor norm_mean, norm_std;
  if (geometric) {
    PM_CHECK(model->config.input_feats() == data::kFeatures, what, ": the geometric losses need HumanML3D's ",
             data::kFeatures, " features, the model has ", model->config.input_feats());
    const nlohmann::json& n = model->config.extra.at("normalization");
    norm_mean = Tensor::from_vector(Shape{data::kFeatures}, n.at("mean").get<std::vector<float>>());
    norm_std = Tensor::from_vector(Shape{data::kFeatures}, n.at("std").get<std::vector<float>>());
  }
  nn::FlatParameters flat = nn::flatten_parameters(*model);
  nn::AdamWOptions ao;
  ao.lr = opt.lr;
  ao.weight_decay = opt.weight_decay;
  nn::AdamW adam(flat, ao);
  // AdamW counts its own steps (bias correction): a continued run's began at the file it grew from.
  if (opt.resume)
    adam.load_state(resumed.optimizer, step - (settings.contains("continued_from")
                                                   ? settings["continued_from"]["step"].get<int64_t>()
                                                   : int64_t{0}));
  // A resumed averaged run loaded the average as the model: it becomes the average's start, and
  // the live weights come from the optimizer group.
  std::unique_ptr<nn::WeightAverage> average;
  if (opt.ema > 0) average = std::make_unique<nn::WeightAverage>(flat, opt.ema);
  if (average && resumed_average) average->load_values(resumed.optimizer, "live.");
  Generator dropout_rng(0);
  model->set_generator(&dropout_rng);
  model->train();

  const std::string log_path = opt.out + ".loss.csv";
  write_log(log_path, log_rows, false);
  std::vector<std::pair<int64_t, double>> pending;
  auto save = [&](int64_t at) {
    nn::NamedTensors optimizer = adam.state();
    if (average)
      for (const auto& e : flat.entries) optimizer.emplace_back("live." + e.name, e.param.clone());
    // The file's model is the average: swapped in for the write, and back even if it throws.
    struct Swapped {
      nn::WeightAverage* a;
      explicit Swapped(nn::WeightAverage* a) : a(a) { if (a) a->swap(); }
      ~Swapped() { if (a) a->swap(); }
    } swapped(average.get());
    nn::save_mdm(opt.out, *model, optimizer, at);
    write_log(log_path, pending, true);
    pending.clear();
  };
  TrainResult result{step, NAN};
  if (opt.progress) opt.progress(step, opt.steps, opt.resume ? "resumed" : continuing ? "continued" : "");
  // The next batch is assembled on another thread while this step runs.
  std::future<StepBatch> next;
  if (step < opt.steps) next = std::async(std::launch::async, make_batch, std::cref(ds), std::cref(opt), step, diffusion.num_steps());
  while (step < opt.steps) {
    StepBatch b = next.get();
    if (step + 1 < opt.steps)
      next = std::async(std::launch::async, make_batch, std::cref(ds), std::cref(opt), step + 1, diffusion.num_steps());
    dropout_rng = stream(opt.seed, step, kDropout);
    flat.zero_grad();
    // Fine-tuning: the control features stay clean in x_t (√ᾱ_t·x0); the loss still covers all.
    Tensor x_t = diffusion.q_sample(b.batch.motion, b.t, b.noise, b.keep);
    Tensor text = model->encode_text(b.batch.texts);
    // The transition flags are only read by a trans_emb model.
    Tensor x0_hat = model->forward(x_t, IndexTensor(Shape{opt.batch}, b.t), text, {}, {}, b.batch.transition);
    Tensor loss = masked_l2(x0_hat, b.batch.motion, b.batch.mask);
    if (geometric) {
      const GeometricLosses g = geometric_losses(x0_hat, b.batch.motion, b.batch.mask, norm_mean, norm_std);
      loss = add(add(add(loss, mul(g.rcxyz, static_cast<float>(opt.lambda_rcxyz))),
                     mul(g.vel, static_cast<float>(opt.lambda_vel))),
                 mul(g.fc, static_cast<float>(opt.lambda_fc)));
    }
    loss.backward();
    if (opt.grad_clip > 0) nn::clip_grad_norm(flat, opt.grad_clip);
    adam.step();
    if (average) average->update();
    ++step;
    result = {step, loss.item()};
    finish_step(what, step, result.loss, opt.steps, opt.save_every, pending, opt.progress, save);
  }
  return result;
}

TrainResult train_control(const PriorTrainOptions& opt) {
  PM_CHECK(!opt.init_from.empty(), "train control: a prior to fine-tune is required (--prior)");
  PM_CHECK(!opt.masks.empty(), "train control: at least one control mask is required (--mask, e.g. left_wrist)");
  return train_prior(opt);
}

}  // namespace pm::train
