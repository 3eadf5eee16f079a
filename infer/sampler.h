// Sampling: the one interface a sampler needs from a model (predict x0 from x_t and t) with its
// wrappers, and the reverse-diffusion loop with hooks (design.md). Everything runs under
// NoGradGuard: nothing is recorded and no activation outlives its step.
// Dimension letters: B batch, T frames, F features.
#pragma once

#include <functional>
#include <memory>
#include <vector>

#include "infer/diffusion.h"
#include "nn/mdm.h"
#include "tensor/progress.h"
#include "tensor/random.h"

namespace pm::infer {

class Denoiser {
 public:
  virtual ~Denoiser() = default;
  // x_t (B, T, F) and the model timestep of each row -> x̂0 (B, T, F).
  virtual Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) = 0;
};

// The network with a cached text embedding (B, clip_dim) and per-row uncond flags. `transition`
// (B, T), for a trans_emb model: each frame's flag (nn::Mdm::forward); undefined: all 0.
class MdmDenoiser : public Denoiser {
 public:
  MdmDenoiser(const nn::Mdm& model, Tensor text, std::vector<uint8_t> uncond = {}, std::vector<int64_t> lengths = {},
              Tensor transition = Tensor());
  Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) override;

 private:
  const nn::Mdm& model_;
  Tensor text_;
  std::vector<uint8_t> uncond_;
  std::vector<int64_t> lengths_;
  Tensor transition_;
};

// Classifier-free guidance on x̂0: G(∅) + s·(G(c) − G(∅)) with a per-row scale s. The conditional
// and unconditional rows go through one forward of 2B rows.
class GuidedDenoiser : public Denoiser {
 public:
  GuidedDenoiser(const nn::Mdm& model, Tensor text, std::vector<float> scale, std::vector<int64_t> lengths = {},
                 Tensor transition = Tensor());
  Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) override;

 private:
  const nn::Mdm& model_;
  Tensor text2_;  // (2B, clip_dim): the text twice
  std::vector<float> scale_;
  std::vector<uint8_t> uncond2_;
  std::vector<int64_t> lengths2_;
  Tensor transition2_;  // (2B, T) or undefined
};

// Inpainting by x̂0 replacement: x̂0 ← x̂0·(1 − M) + known·M, with M hard (0/1) or soft (fractional),
// broadcast from (T, F) or (B, T, F).
class InpaintedDenoiser : public Denoiser {
 public:
  InpaintedDenoiser(Denoiser& inner, Tensor known, Tensor mask);
  Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) override;

 private:
  Denoiser& inner_;
  Tensor known_, mask_;
};

// Row chunks: parts[k] denoises rows [starts[k], starts[k + 1]) of the batch, one forward each, so a
// large batch runs in bounded memory. Each row's result depends on that row alone, so the output is
// the same as one forward over the whole batch.
class ChunkedDenoiser : public Denoiser {
 public:
  ChunkedDenoiser(std::vector<std::unique_ptr<Denoiser>> parts, std::vector<int64_t> starts);
  Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) override;

 private:
  std::vector<std::unique_ptr<Denoiser>> parts_;
  std::vector<int64_t> starts_;  // parts + 1 entries, the last the batch size
};

// x̂0·(1 − M) + known·M, with M broadcast from a suffix shape of x̂0's, or one value per frame
// (M of shape (B, T, 1) for x̂0 (B, T, F)).
Tensor blend_known(const Tensor& x0_hat, const Tensor& known, const Tensor& mask);

struct SampleOptions {
  Generator* gen = nullptr;   // required: the initial noise and every step's noise
  Tensor init;                // start from q_sample(init) instead of pure noise (editing, second take)
  int64_t skip_steps = 0;     // begin at step num_steps − 1 − skip_steps (needs init, else zeros)
  Tensor noise_keep;          // noise filtering (§2.4 variant 2): noise · (1 − keep) in q_sample and p_sample
  bool ddim = false;          // DDIM (eta 0) steps instead of ancestral ones
  // Called after each step with the step index just taken and the new x_{t−1} (may modify it).
  std::function<void(int64_t t, Tensor& x)> after_step;
  ProgressFn progress;
};

// The reverse-diffusion loop: x_T → x_0 of the given shape (B, T, F).
Tensor sample(const GaussianDiffusion& diffusion, Denoiser& denoiser, const Shape& shape, const SampleOptions& opt);

}  // namespace pm::infer
