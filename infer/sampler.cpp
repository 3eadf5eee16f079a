// Denoiser wrappers and the sampling loop (see sampler.h).
#include "infer/sampler.h"

#include <cstring>

#include "tensor/ops.h"

namespace pm::infer {

MdmDenoiser::MdmDenoiser(const nn::Mdm& model, Tensor text, std::vector<uint8_t> uncond, std::vector<int64_t> lengths,
                         Tensor transition)
    : model_(model), text_(std::move(text)), uncond_(std::move(uncond)), lengths_(std::move(lengths)),
      transition_(std::move(transition)) {}

Tensor MdmDenoiser::predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) {
  return model_.forward(x_t, IndexTensor(Shape{x_t.size(0)}, t), text_, uncond_, lengths_, transition_);
}

GuidedDenoiser::GuidedDenoiser(const nn::Mdm& model, Tensor text, std::vector<float> scale, std::vector<int64_t> lengths,
                               Tensor transition)
    : model_(model), scale_(std::move(scale)) {
  const int64_t B = text.size(0);
  PM_CHECK(static_cast<int64_t>(scale_.size()) == B, "GuidedDenoiser: expected ", B, " guidance scales, got ",
           scale_.size());
  NoGradGuard no_grad;
  text2_ = concat({text, text}, 0);
  uncond2_.assign(2 * B, 0);
  for (int64_t b = B; b < 2 * B; ++b) uncond2_[b] = 1;
  if (!lengths.empty()) {
    lengths2_ = lengths;
    lengths2_.insert(lengths2_.end(), lengths.begin(), lengths.end());
  }
  if (transition.defined()) transition2_ = concat({transition, transition}, 0);
}

Tensor GuidedDenoiser::predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) {
  const int64_t B = x_t.size(0);
  PM_CHECK(B == static_cast<int64_t>(scale_.size()), "GuidedDenoiser: built for ", scale_.size(), " rows, got ", B);
  std::vector<int64_t> t2 = t;
  t2.insert(t2.end(), t.begin(), t.end());
  Tensor both = model_.forward(concat({x_t, x_t}, 0), IndexTensor(Shape{2 * B}, t2), text2_, uncond2_, lengths2_,
                               transition2_);
  const int64_t n = x_t.numel() / B;
  Tensor out = Tensor::empty(x_t.shape());
  for (int64_t b = 0; b < B; ++b) {
    const float s = scale_[b];
    const float* c = both.data() + b * n;
    const float* u = both.data() + (B + b) * n;
    float* o = out.data() + b * n;
    for (int64_t i = 0; i < n; ++i) o[i] = u[i] + s * (c[i] - u[i]);
  }
  return out;
}

Tensor blend_known(const Tensor& x0_hat, const Tensor& known, const Tensor& mask) {
  PM_CHECK(known.shape() == x0_hat.shape(), "inpainting: expected known values of shape ", x0_hat.shape(), ", got ",
           known.shape());
  const int64_t n = x0_hat.numel(), k = mask.numel(), d = x0_hat.ndim();
  // A per-frame mask (B, T, 1): one value for all of a frame's features.
  bool per_frame = d >= 2 && mask.ndim() == d && mask.size(static_cast<int>(d - 1)) == 1;
  for (int64_t i = 0; per_frame && i + 1 < d; ++i)
    per_frame = mask.size(static_cast<int>(i)) == x0_hat.size(static_cast<int>(i));
  PM_CHECK(k > 0 && (per_frame || n % k == 0), "inpainting: a mask of shape ", mask.shape(), " does not broadcast to ",
           x0_hat.shape());
  const int64_t F = per_frame ? x0_hat.size(static_cast<int>(d - 1)) : 1;
  Tensor out = Tensor::empty(x0_hat.shape());
  for (int64_t i = 0; i < n; ++i) {
    const float m = per_frame ? mask.data()[i / F] : mask.data()[i % k];
    out.data()[i] = x0_hat.data()[i] * (1.0f - m) + known.data()[i] * m;
  }
  return out;
}

InpaintedDenoiser::InpaintedDenoiser(Denoiser& inner, Tensor known, Tensor mask)
    : inner_(inner), known_(std::move(known)), mask_(std::move(mask)) {}

Tensor InpaintedDenoiser::predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) {
  return blend_known(inner_.predict_x0(x_t, t), known_, mask_);
}

ChunkedDenoiser::ChunkedDenoiser(std::vector<std::unique_ptr<Denoiser>> parts, std::vector<int64_t> starts)
    : parts_(std::move(parts)), starts_(std::move(starts)) {
  PM_CHECK(!parts_.empty() && starts_.size() == parts_.size() + 1 && starts_[0] == 0,
           "ChunkedDenoiser: expected one start per part plus the batch size, from 0");
  for (size_t k = 0; k + 1 < starts_.size(); ++k)
    PM_CHECK(starts_[k] < starts_[k + 1], "ChunkedDenoiser: row starts must increase, got ", starts_[k], " then ",
             starts_[k + 1]);
}

Tensor ChunkedDenoiser::predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) {
  const int64_t B = x_t.size(0);
  PM_CHECK(B == starts_.back(), "ChunkedDenoiser: expected ", starts_.back(), " rows, got ", B);
  if (parts_.size() == 1) return parts_[0]->predict_x0(x_t, t);
  Tensor out = Tensor::zeros(x_t.shape());
  const int64_t row = x_t.numel() / B;
  for (size_t k = 0; k < parts_.size(); ++k) {
    const int64_t a = starts_[k], n = starts_[k + 1] - a;
    const Tensor part = parts_[k]->predict_x0(x_t.narrow(0, a, n), std::vector<int64_t>(t.begin() + a, t.begin() + a + n));
    std::memcpy(out.data() + a * row, part.data(), static_cast<size_t>(n * row) * sizeof(float));
  }
  return out;
}

Tensor sample(const GaussianDiffusion& diffusion, Denoiser& denoiser, const Shape& shape, const SampleOptions& opt) {
  PM_CHECK(opt.gen != nullptr, "sample: a random generator is required");
  PM_CHECK(shape.ndim() >= 1 && shape[0] > 0, "sample: expected a shape (B, ...), got ", shape);
  PM_CHECK(opt.skip_steps >= 0 && opt.skip_steps < diffusion.num_steps(), "sample: skip_steps ", opt.skip_steps,
           " is outside [0, ", diffusion.num_steps(), ")");
  if (opt.init.defined())
    PM_CHECK(opt.init.shape() == shape, "sample: expected an initial motion of shape ", shape, ", got ", opt.init.shape());
  NoGradGuard no_grad;
  const PrecisionScope precision;  // bf16 linear layers, weights packed once, if the user chose them
  const int64_t B = shape[0], first = diffusion.num_steps() - 1 - opt.skip_steps;
  Tensor x = Tensor::randn(shape, *opt.gen);
  if (opt.init.defined() || opt.skip_steps > 0) {
    const Tensor init = opt.init.defined() ? opt.init : Tensor::zeros(shape);
    x = diffusion.q_sample(init, std::vector<int64_t>(B, first), x, opt.noise_keep);
  }
  const int64_t total = first + 1;
  for (int64_t t = first; t >= 0; --t) {
    const Tensor x0 = denoiser.predict_x0(x, std::vector<int64_t>(B, diffusion.model_timestep(t)));
    const Tensor noise = Tensor::randn(shape, *opt.gen);  // drawn at every step, as the original
    x = opt.ddim ? diffusion.ddim_sample(x0, x, t, noise) : diffusion.p_sample(x0, x, t, noise, opt.noise_keep);
    if (opt.after_step) opt.after_step(t, x);
    if (opt.progress) opt.progress(total - t, total, "");
  }
  return x;
}

}  // namespace pm::infer
