// The Gaussian diffusion process of MDM (spec §2.1): the schedule (computed in double), timestep
// respacing with the original's space_timesteps semantics, q_sample, the posterior and one
// reverse step (p_sample, or DDIM). The network predicts x0. Not here: the loop over steps and
// the denoisers (sampler.h), training (train/).
// Timesteps: "t" below is an index into the (possibly respaced) process, 0..num_steps()-1; the
// model is called with model_timestep(t), the original step it stands for.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "tensor/tensor.h"

namespace pm::infer {

struct DiffusionConfig {
  int64_t steps = 1000;              // diffusion_steps
  std::string schedule = "cosine";   // noise_schedule: cosine or linear
  bool sigma_small = true;           // FIXED_SMALL (posterior variance) or FIXED_LARGE
  std::string respacing;             // "" keeps every step; "100", "50,50", "ddim50", ...
};

// The original's space_timesteps: which of num_timesteps steps to keep, sorted.
std::vector<int64_t> space_timesteps(int64_t num_timesteps, const std::string& section_counts);

class GaussianDiffusion {
 public:
  explicit GaussianDiffusion(const DiffusionConfig& c = {});

  int64_t num_steps() const { return static_cast<int64_t>(betas_.size()); }
  int64_t model_timestep(int64_t t) const { return timestep_map_[t]; }
  const DiffusionConfig& config() const { return config_; }

  // Per-step constants, in double (spec §2.1 names).
  double beta(int64_t t) const { return betas_[t]; }
  double alpha_bar(int64_t t) const { return alphas_cumprod_[t]; }
  double alpha_bar_prev(int64_t t) const { return t == 0 ? 1.0 : alphas_cumprod_[t - 1]; }
  double posterior_variance(int64_t t) const { return posterior_variance_[t]; }
  double posterior_mean_coef1(int64_t t) const { return coef1_[t]; }
  double posterior_mean_coef2(int64_t t) const { return coef2_[t]; }
  double model_log_variance(int64_t t) const { return log_variance_[t]; }

  // x_t = √ᾱ_t·x0 + √(1−ᾱ_t)·noise, with t per row of the batch (dim 0). With keep (broadcast to
  // x0, 1 = known) the noise is filtered: known features are only scaled, never noised (§2.4).
  Tensor q_sample(const Tensor& x0, const std::vector<int64_t>& t, const Tensor& noise, const Tensor& keep = Tensor()) const;
  // One ancestral step from x_t at step t given x̂0: the posterior mean plus σ_t·noise (no noise at
  // t = 0). With keep the noise is multiplied by (1 − keep).
  Tensor p_sample(const Tensor& x0_hat, const Tensor& x_t, int64_t t, const Tensor& noise, const Tensor& keep = Tensor()) const;
  // One deterministic DDIM step (eta 0) from x_t at step t to t−1 given x̂0.
  Tensor ddim_sample(const Tensor& x0_hat, const Tensor& x_t, int64_t t, const Tensor& noise, float eta = 0.0f) const;

 private:
  DiffusionConfig config_;
  std::vector<int64_t> timestep_map_;
  std::vector<double> betas_, alphas_cumprod_, posterior_variance_, coef1_, coef2_, log_variance_;
};

}  // namespace pm::infer
