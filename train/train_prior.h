// Training the MDM prior (spec §2.2–2.3): masked x0-MSE on normalised features, AdamW, uniform
// timesteps, condition dropout; with the built-in text encoder trained jointly. The same loop
// fine-tunes a prior for joint control (spec §6.2): start from its weights, keep the masked
// features of x_t clean (noise-filtered inpainting), and take the loss over all features. Checkpoints are
// written atomically every save_every steps and at the end, and a run resumes exactly: every
// random draw of step k (batch order, crops, captions, timesteps, noise, dropout) comes from
// counters derived from (seed, k) alone, so k steps + resume + n steps = k + n straight steps.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "infer/diffusion.h"
#include "nn/mdm.h"
#include "tensor/progress.h"

namespace pm::train {

struct PriorTrainOptions {
  std::string data;     // a HumanML3D-layout folder (new_joint_vecs, texts, Mean/Std, splits)
  std::string split = "train";
  std::string out;      // the checkpoint to write (atomically); the loss log goes to out + ".loss.csv"
  bool resume = false;  // continue from `out` (its weights, optimizer state and step)
  // Fine-tuning (a fresh run): start from this prior checkpoint's weights, config, text encoder,
  // normalisation and diffusion process; `model` and `diffusion` are then ignored. The optimizer
  // starts fresh and the step counter at 0, so `steps` counts fine-tuning steps.
  std::string init_from;
  // Continuing a prior (`train prior --continue-from`, a fresh run): start from a prior checkpoint
  // that holds no optimizer state (a packed, shipped prior) with its weights, config, text encoder,
  // normalisation, diffusion process and step; AdamW's moments start at zero and `steps` stays the
  // total, so step k's draws are the ones an unbroken run would have made at k. Not a fine-tune:
  // no mask, no noise filtering; recorded as "continued_from" (path, step, fingerprint).
  std::string continue_from;
  // A transition embedding (nn::MdmConfig::trans_emb, DoubleTake's BABEL model): a fresh run builds
  // the model with one; --continue-from adds one to a prior without it (nn::with_transition_embedding:
  // its output is unchanged until training moves the new weights). Each item's frames in its
  // caption's transition ranges (data::TextLine) are flagged 1.
  bool trans_emb = false;
  // The CLIP file (nn/clip.h) for models whose text encoder is CLIP: a converted prior to fine-tune
  // or resume, or a fresh prior trained on CLIP text embeddings instead of the built-in encoder.
  std::string clip;
  // Inpainting mask names (data/masks.h): these features of x_t are √ᾱ_t·x0, never noised, in
  // every training step (InpaintingGaussianDiffusion). Stored in the config as "inpainting_mask".
  std::vector<std::string> masks;
  // Sparse control (beyond the original, which fine-tunes on dense masks only): with this
  // probability a training sample's control is restricted to k random frames of its motion, k
  // uniform in [1, max_keyframes], so the fine-tune also learns the keyframe densities it is
  // sampled and evaluated with (the other frames' control features are noised as usual).
  double keyframe_prob = 0.0;
  int64_t max_keyframes = 10;
  nn::MdmConfig model;  // a fresh run fills model.text_encoder with the corpus vocabulary
  infer::DiffusionConfig diffusion;
  int64_t batch = 64;
  int64_t steps = 1000;     // total steps to reach (a resumed run continues up to it)
  double lr = 1e-4, weight_decay = 0.0, grad_clip = 0.0;  // grad_clip 0: off (the original clips nothing)
  int64_t save_every = 500;
  uint64_t seed = 0;
  // Exponential moving average of the weights (newer MDM's --use_ema), 0: off. With it the
  // checkpoint's state dict is the averaged model (what sampling, packing and fine-tuning read)
  // and the live weights travel in the optimizer group as "live.<name>". A resumed run may switch
  // it on (the average starts from that step's weights, recorded as ema_start), not change or drop it.
  double ema = 0.0;
  // The original's geometric losses (spec §2.2; its BABEL DoubleTake model used 1 for each,
  // HumanML3D's MDM 0), added with these weights to the masked x0-MSE: geometric_losses below.
  // Recorded when any is non-zero; resuming with others is refused.
  double lambda_rcxyz = 0.0, lambda_vel = 0.0, lambda_fc = 0.0;
  // The linear layers' products (forward, input and weight gradients): "fp32" (exact, the default)
  // or "bf16" (AVX512-BF16, fp32 accumulation; master weights and AdamW stay fp32:
  // TrainPrecisionScope, tensor/ops/matmul.h). Recorded when bf16; resuming with the other is refused.
  std::string precision = "fp32";
  ProgressFn progress;
};

struct TrainResult {
  int64_t step = 0;
  double loss = 0.0;  // the last step's loss
};

TrainResult train_prior(const PriorTrainOptions& opt);

// `priormdm train control`: train_prior with init_from and at least one mask required.
TrainResult train_control(const PriorTrainOptions& opt);

// The known-feature mask of training step `step` (B, T, F): inpainting_mask_batch of opt.masks,
// each row restricted to random keyframes with probability opt.keyframe_prob. A function of
// (opt.seed, step) alone, like every other draw of the step. Undefined when opt.masks is empty.
Tensor control_keep_mask(const PriorTrainOptions& opt, const std::vector<int64_t>& lengths, int64_t frames, int64_t step);

// The per-sample masked L2 of the original (masked_l2): Σ(x̂0 − x0)²·mask / (Σmask · F) for each
// row, then the batch mean. pred, target (B, T, F); mask (B, T), 1 on valid frames.
Tensor masked_l2(const Tensor& pred, const Tensor& target, const Tensor& mask);

// The original's geometric losses (spec §2.2), each a masked_l2 and so a batch mean of per-row means:
//   rcxyz  the 22 joints' positions recovered from the un-normalised x̂0 and x0
//          (infer::recover_from_ric_graph), over valid frames;
//   vel    frame-to-frame differences of the normalised features, the last feature dropped (as the
//          original's [:, :-1]), over frames whose predecessor is valid too (mask[:, 1:]);
//   fc     the ankles' and feet's (joints 7, 10, 8, 11) predicted displacement from frame t to t + 1
//          where x0's moves at most 0.01 m, towards zero, over mask[:, 1:].
// pred, target (B, T, 263) normalised; mask (B, T); mean, std (263) the normalisation. Only pred
// gets gradients.
struct GeometricLosses {
  Tensor rcxyz, vel, fc;  // scalars
};
GeometricLosses geometric_losses(const Tensor& pred, const Tensor& target, const Tensor& mask, const Tensor& mean,
                                 const Tensor& std);

}  // namespace pm::train
