// Text-to-motion sampling with a prior that carries its built-in text encoder and normalisation:
// prompts and lengths in, a motion file (joints, features, lengths, texts) out. One batched,
// classifier-free-guided sampling loop over every (prompt, sample) row.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "data/motion_file.h"
#include "infer/diffusion.h"
#include "infer/foot_guidance.h"
#include "nn/mdm.h"
#include "tensor/progress.h"

namespace pm::infer {

struct GenerateOptions {
  std::vector<std::string> texts;
  std::vector<int64_t> frames;  // one per text, or one for all
  int64_t samples = 1;          // per text
  float guidance = 2.5f;        // 1: the conditional model alone; 0: unconditional
  int64_t steps = 0;            // respaced sampling steps; 0: the model's default (model_diffusion)
  uint64_t seed = 0;
  FootGuidanceOptions foot;     // foot planting (infer/foot_guidance.h); from_step 0: off
  ProgressFn progress;
};

// The diffusion process a model was trained with (its config's diffusion_steps, noise_schedule,
// sigma_small), respaced to `steps` for sampling. `steps` 0 takes the config's "sampling_steps"
// (the built-in prior ships with 100) and, without one, the full process (as the original samples).
DiffusionConfig model_diffusion(const nn::Mdm& model, int64_t steps);

// The full process a model was trained with (no respacing): what training draws timesteps from.
DiffusionConfig training_diffusion(const nn::Mdm& model);

// The model's normalisation (config "normalization": {"mean": [F], "std": [F]}).
std::pair<Tensor, Tensor> model_normalization(const nn::Mdm& model);

// Throws for empty text, lengths outside [1, max_frames] and models without a built-in encoder.
// Unknown words are appended to `unknown` (each once).
data::MotionFile generate(const nn::Mdm& model, const GenerateOptions& opt, std::vector<std::string>* unknown = nullptr);

}  // namespace pm::infer
