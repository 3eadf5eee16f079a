// Joint control and DiffusionBlending (spec §6.3): one or more models fine-tuned for joint control
// (train/train_prior.h's train_control), each behind its own classifier-free guidance, blended at
// every step as x̂0 = Σ w_i·G_i(x_t, t); the union of their masks is then replaced with the control
// signal, and with noise filtering (the fine-tunes' default, InpaintingGaussianDiffusion) the known
// features are never noised. The plain prior with explicit masks is MDM's inpainting (§2.4 variant 1).
// Dimension letters: S control signals, B = S · samples rows, T frames, F features.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "data/motion_file.h"
#include "data/trajectory.h"
#include "infer/sampler.h"
#include "nn/mdm.h"
#include "tensor/progress.h"

namespace pm::infer {

// x̂0 = Σ w_i · parts_i(x_t, t): ModelBlender with any weights (the original's are 1/n).
class BlendedDenoiser : public Denoiser {
 public:
  BlendedDenoiser(std::vector<std::unique_ptr<Denoiser>> parts, std::vector<float> weights);
  Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) override;

 private:
  std::vector<std::unique_ptr<Denoiser>> parts_;
  std::vector<float> weights_;
};

struct ControlSignal {
  Tensor features;               // (S, T, 263) un-normalised; only the masked features are read
  std::vector<int64_t> lengths;  // (S) valid frames; empty: T for every signal
  Tensor frames;                 // (S, T) 1 on controlled frames (sparse keyframes); undefined: every frame
  std::vector<std::string> texts;  // one per signal, one for all, or none (unconditional)
  data::Placement placement;     // where the output goes (canonical -> world), for trajectory signals
};

struct ControlOptions {
  std::vector<float> weights;      // one per model, any finite values; empty: equal weights 1/n
  std::vector<std::string> masks;  // empty: the union of the models' "inpainting_mask"
  float guidance = 2.5f;           // each model's CFG scale (0 with no text: unconditional)
  int64_t samples = 1;             // per signal
  int64_t steps = 0;               // respaced steps; 0: the first model's default
  uint64_t seed = 0;
  int filter_noise = -1;           // 1 / 0; -1: the first model's "filter_noise" (fine-tunes 1, a prior 0)
  // Spatial guidance (beyond the original): at the last guidance_steps sampling steps, x̂0 takes
  // guidance_iters gradient steps on the controlled joints' squared world-position error, taken
  // through the features-to-joints recovery with the runtime's autograd.
  int64_t guidance_steps = 0;
  int64_t guidance_iters = 4;
  float guidance_lr = 0.5f;  // the Polyak step's fraction (infer/joint_guidance.h)
  ProgressFn progress;
};

// A model's control masks (its config's "inpainting_mask"; none for a plain prior).
std::vector<std::string> model_masks(const nn::Mdm& model);

// What a sampling run controls: `override` when given, else the union of the models' masks (in order).
std::vector<std::string> control_masks(const std::vector<const nn::Mdm*>& models, const std::vector<std::string>& override);

// The skeleton joints a set of masks controls: root and root_horizontal control the pelvis, a
// joint name its joint; other names (lower_body, prefix, ...) control no single joint.
std::vector<std::string> controlled_joints(const std::vector<std::string>& masks);

// Samples controlled motion: B = S · samples rows, the rows of signal s consecutive. The output has
// the features, joints (placed by signal.placement), lengths, texts and /targets: the signal's
// world positions of the controlled joints on controlled frames (NaN elsewhere). Throws for models
// that disagree (features, normalisation, diffusion), a weight list of another length, no mask at
// all, signals longer than the models' max_frames. Unknown words are appended to `unknown`.
data::MotionFile control(const std::vector<const nn::Mdm*>& models, const ControlSignal& signal,
                         const ControlOptions& opt, std::vector<std::string>* unknown = nullptr);

}  // namespace pm::infer
