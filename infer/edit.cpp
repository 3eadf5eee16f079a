// See edit.h.
#include "infer/edit.h"

#include <algorithm>

#include "data/motion_repr.h"
#include "data/skeleton.h"
#include "infer/generate.h"
#include "infer/sampler.h"
#include "tensor/autograd.h"

namespace pm::infer {

std::vector<std::string> edit_mask_names(const std::string& mode) {
  if (mode == "in_between") return {"in_between"};
  if (mode == "upper_body") return {"lower_body"};  // keep the legs and root: generate the upper body
  if (mode == "prefix") return {"prefix"};
  return data::parse_mask_names(mode);  // throws, listing the valid names, for unknown ones
}

data::MotionFile edit(const nn::Mdm& model, const data::MotionFile& input, const EditOptions& opt) {
  PM_CHECK(input.features.defined(), "edit: the input motion file has no /features (un-normalised 263-d features)");
  const int64_t S = input.features.size(0), T = input.features.size(1), F = model.config.input_feats();
  PM_CHECK(input.features.ndim() == 3 && input.features.size(2) == F, "edit: expected input features [S, T, ", F,
           "], got ", input.features.shape());
  PM_CHECK(opt.samples >= 1, "edit: expected at least one sample per input, got ", opt.samples);
  const int64_t max_frames = model.config.extra.value("max_frames", int64_t{data::kMaxFrames});
  PM_CHECK(T <= max_frames, "edit: the input has ", T, " frames; this model handles at most ", max_frames);
  const std::vector<std::string> names = edit_mask_names(opt.mode);
  const auto [mean, std] = model_normalization(model);

  const int64_t B = S * opt.samples;
  Tensor known = Tensor::empty(Shape{B, T, F}), mask = Tensor::empty(Shape{B, T, F});
  std::vector<int64_t> lengths(B);
  Tensor z = data::normalize(input.features, mean, std);  // (S, T, F)
  for (int64_t s = 0; s < S; ++s) {
    data::MaskOptions mo = opt.mask;
    mo.length = input.length(s);
    const Tensor m = data::inpainting_mask(names, T, mo);  // (T, F)
    for (int64_t k = 0; k < opt.samples; ++k) {
      const int64_t b = s * opt.samples + k;
      std::copy(z.data() + s * T * F, z.data() + (s + 1) * T * F, known.data() + b * T * F);
      std::copy(m.data(), m.data() + T * F, mask.data() + b * T * F);
      lengths[b] = input.length(s);
    }
  }

  NoGradGuard no_grad;
  const std::vector<std::string> texts(B, opt.text);
  Tensor text = model.encode_text(texts);
  GaussianDiffusion diffusion(model_diffusion(model, opt.steps));
  // Without text the edit is unconditional: guidance 0 is the unconditional model alone.
  GuidedDenoiser guided(model, text, std::vector<float>(B, opt.text.empty() ? 0.0f : opt.guidance), lengths);
  InpaintedDenoiser inpainted(guided, known, mask);
  Generator gen(opt.seed);
  SampleOptions so;
  so.gen = &gen;
  so.progress = opt.progress;
  Tensor out = sample(diffusion, inpainted, Shape{B, T, F}, so);

  data::MotionFile mf;
  mf.features = data::denormalize(out, mean, std);
  mf.joints = data::recover_from_ric(mf.features);
  mf.lengths = lengths;
  mf.texts = texts;
  mf.fps = input.fps;
  return mf;
}

}  // namespace pm::infer
