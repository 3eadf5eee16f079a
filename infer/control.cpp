// See control.h.
#include "infer/control.h"

#include <algorithm>
#include <cmath>

#include "data/masks.h"
#include "data/motion_repr.h"
#include "data/skeleton.h"
#include "infer/generate.h"
#include "infer/joint_guidance.h"
#include "tensor/autograd.h"

namespace pm::infer {

BlendedDenoiser::BlendedDenoiser(std::vector<std::unique_ptr<Denoiser>> parts, std::vector<float> weights)
    : parts_(std::move(parts)), weights_(std::move(weights)) {
  PM_CHECK(!parts_.empty() && parts_.size() == weights_.size(), "BlendedDenoiser: expected one weight per model, got ",
           weights_.size(), " weights for ", parts_.size(), " models");
}

Tensor BlendedDenoiser::predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) {
  Tensor out = Tensor::zeros(x_t.shape());
  for (size_t i = 0; i < parts_.size(); ++i) {
    const Tensor x0 = parts_[i]->predict_x0(x_t, t);
    const float w = weights_[i];
    for (int64_t k = 0; k < out.numel(); ++k) out.data()[k] += w * x0.data()[k];
  }
  return out;
}

std::vector<std::string> model_masks(const nn::Mdm& model) {
  const auto& m = model.config.extra.value("inpainting_mask", nlohmann::json::array());
  if (m.is_string()) return data::parse_mask_names(m.get<std::string>());  // the original's comma list
  PM_CHECK(m.is_array(), "control: the model's inpainting_mask is neither a list nor a string");
  return m.get<std::vector<std::string>>();
}

std::vector<std::string> control_masks(const std::vector<const nn::Mdm*>& models, const std::vector<std::string>& override) {
  if (!override.empty()) return override;
  std::vector<std::string> masks;
  for (const nn::Mdm* m : models)
    for (const auto& name : model_masks(*m))
      if (std::find(masks.begin(), masks.end(), name) == masks.end()) masks.push_back(name);
  return masks;
}

std::vector<std::string> controlled_joints(const std::vector<std::string>& masks) {
  std::vector<std::string> out;
  auto add = [&](const std::string& j) {
    if (std::find(out.begin(), out.end(), j) == out.end()) out.push_back(j);
  };
  for (const auto& m : masks) {
    if (m == "root" || m == "root_horizontal") add("pelvis");
    for (const auto& name : data::kJointNames)
      if (m == name && m != "pelvis") add(m);
  }
  return out;
}

namespace {

void check_models(const std::vector<const nn::Mdm*>& models) {
  PM_CHECK(!models.empty(), "control: expected at least one model");
  const nn::Mdm& first = *models.front();
  const auto [mean0, std0] = model_normalization(first);
  const DiffusionConfig d0 = training_diffusion(first);
  for (size_t i = 1; i < models.size(); ++i) {
    const nn::Mdm& m = *models[i];
    PM_CHECK(m.config.input_feats() == first.config.input_feats(), "control: model ", i + 1, " has ",
             m.config.input_feats(), " features, model 1 ", first.config.input_feats());
    const auto [mean, std] = model_normalization(m);
    PM_CHECK(mean.to_vector() == mean0.to_vector() && std.to_vector() == std0.to_vector(), "control: model ", i + 1,
             " was trained on another normalisation than model 1; blended models must share their prior's");
    const DiffusionConfig d = training_diffusion(m);
    PM_CHECK(d.steps == d0.steps && d.schedule == d0.schedule && d.sigma_small == d0.sigma_small, "control: model ", i + 1,
             "'s diffusion (", d.steps, " ", d.schedule, " steps) differs from model 1's (", d0.steps, " ", d0.schedule, ")");
  }
}

}  // namespace

data::MotionFile control(const std::vector<const nn::Mdm*>& models, const ControlSignal& signal,
                         const ControlOptions& opt, std::vector<std::string>* unknown) {
  check_models(models);
  const nn::Mdm& first = *models.front();
  const int64_t F = first.config.input_feats();
  PM_CHECK(signal.features.defined() && signal.features.ndim() == 3 && signal.features.size(2) == F,
           "control: expected signal features (S, T, ", F, "), got ",
           signal.features.defined() ? signal.features.shape().str() : "undefined");
  const int64_t S = signal.features.size(0), T = signal.features.size(1);
  PM_CHECK(S >= 1 && T >= 2, "control: expected at least one signal of at least 2 frames, got ", signal.features.shape());
  const int64_t max_frames = first.config.extra.value("max_frames", int64_t{data::kMaxFrames});
  PM_CHECK(T <= max_frames, "control: the signal has ", T, " frames; the models handle at most ", max_frames);
  PM_CHECK(signal.lengths.empty() || static_cast<int64_t>(signal.lengths.size()) == S, "control: expected ", S,
           " lengths, got ", signal.lengths.size());
  for (int64_t len : signal.lengths) PM_CHECK(len >= 2 && len <= T, "control: a length of ", len, " is outside [2, ", T, "]");
  if (signal.frames.defined())
    PM_CHECK(signal.frames.shape() == (Shape{S, T}), "control: expected controlled frames (", S, ", ", T, "), got ",
             signal.frames.shape());
  PM_CHECK(signal.texts.size() <= 1 || static_cast<int64_t>(signal.texts.size()) == S, "control: expected one text or ",
           S, ", got ", signal.texts.size());
  PM_CHECK(opt.samples >= 1, "control: expected at least one sample per signal, got ", opt.samples);
  PM_CHECK(opt.weights.empty() || opt.weights.size() == models.size(), "control: ", opt.weights.size(),
           " weights for ", models.size(), " models; give one weight per --model");
  for (float w : opt.weights) PM_CHECK(std::isfinite(w), "control: a blending weight is not a finite number");
  PM_CHECK(std::isfinite(opt.guidance), "control: the guidance scale is not a finite number");
  PM_CHECK(opt.guidance_steps >= 0 && opt.guidance_iters >= 1 && opt.guidance_lr > 0 && opt.guidance_lr <= 1,
           "control: expected guidance steps >= 0, iterations >= 1 and a step fraction in (0, 1], got ", opt.guidance_steps,
           ", ", opt.guidance_iters, " and ", opt.guidance_lr);

  const std::vector<std::string> masks = control_masks(models, opt.masks);
  PM_CHECK(!masks.empty(), "control: no control mask: the models are not fine-tuned for control; name the "
                           "features to inpaint (--mask left_wrist, ...)");
  const bool filter = opt.filter_noise < 0 ? first.config.extra.value("filter_noise", false) : opt.filter_noise != 0;

  // Rows b = s·samples + k. known: the signal normalised; mask: the features × controlled frames.
  const int64_t B = S * opt.samples, TF = T * F;
  const auto [mean, std] = model_normalization(first);
  const Tensor z = data::normalize(signal.features, mean, std);
  std::vector<int64_t> lengths(static_cast<size_t>(B));
  std::vector<std::string> texts(static_cast<size_t>(B));
  Tensor known = Tensor::empty(Shape{B, T, F}), mask = Tensor::empty(Shape{B, T, F});
  for (int64_t s = 0; s < S; ++s) {
    data::MaskOptions mo;
    mo.length = signal.lengths.empty() ? T : signal.lengths[static_cast<size_t>(s)];
    Tensor m = data::inpainting_mask(masks, T, mo);
    if (signal.frames.defined())
      for (int64_t t = 0; t < T; ++t)
        for (int64_t f = 0; f < F; ++f) m.data()[t * F + f] *= signal.frames.data()[s * T + t] != 0 ? 1.0f : 0.0f;
    for (int64_t k = 0; k < opt.samples; ++k) {
      const int64_t b = s * opt.samples + k;
      std::copy(z.data() + s * TF, z.data() + (s + 1) * TF, known.data() + b * TF);
      std::copy(m.data(), m.data() + TF, mask.data() + b * TF);
      lengths[static_cast<size_t>(b)] = mo.length;
      texts[static_cast<size_t>(b)] = signal.texts.empty() ? "" : signal.texts[signal.texts.size() == 1 ? 0 : s];
    }
  }

  NoGradGuard no_grad;
  std::vector<std::unique_ptr<Denoiser>> parts;
  std::vector<float> scale(static_cast<size_t>(B));
  for (int64_t b = 0; b < B; ++b) scale[static_cast<size_t>(b)] = texts[static_cast<size_t>(b)].empty() ? 0.0f : opt.guidance;
  for (const nn::Mdm* m : models)
    parts.push_back(std::make_unique<GuidedDenoiser>(*m, m->encode_text(texts, unknown), scale, lengths));
  std::vector<float> weights = opt.weights;
  if (weights.empty()) weights.assign(models.size(), 1.0f / static_cast<float>(models.size()));
  BlendedDenoiser blended(std::move(parts), weights);
  InpaintedDenoiser inpainted(blended, known, mask);

  // World targets of the controlled joints, from the signal itself (canonical frame).
  const std::vector<std::string> joints = controlled_joints(masks);
  const Tensor signal_joints = data::recover_from_ric(signal.features);  // (S, T, 22, 3)
  const int64_t K = static_cast<int64_t>(joints.size());
  Tensor targets = Tensor::full(Shape{B, T, std::max<int64_t>(K, 1), 3}, NAN);
  for (int64_t b = 0; b < B; ++b) {
    const int64_t s = b / opt.samples;
    for (int64_t t = 0; t < lengths[static_cast<size_t>(b)]; ++t) {
      if (signal.frames.defined() && signal.frames.data()[s * T + t] == 0) continue;
      for (int64_t k = 0; k < K; ++k) {
        const int j = data::joint_index(joints[static_cast<size_t>(k)]);
        for (int c = 0; c < 3; ++c)
          targets.data()[((b * T + t) * K + k) * 3 + c] = signal_joints.data()[((s * T + t) * data::kJoints + j) * 3 + c];
      }
    }
  }

  GaussianDiffusion diffusion(model_diffusion(first, opt.steps));
  std::unique_ptr<JointGuidedDenoiser> guided;
  Denoiser* top = &inpainted;
  if (opt.guidance_steps > 0 && K > 0) {
    JointGuidanceOptions g;
    g.from_step = std::min(opt.guidance_steps, diffusion.num_steps());
    g.iters = opt.guidance_iters;
    g.lr = opt.guidance_lr;
    std::vector<int> idx;
    for (const auto& j : joints) idx.push_back(data::joint_index(j));
    guided = std::make_unique<JointGuidedDenoiser>(inpainted, diffusion, mean, std, targets, idx, known, mask, g);
    top = guided.get();
  }
  Generator gen(opt.seed);
  SampleOptions so;
  so.gen = &gen;
  so.progress = opt.progress;
  if (filter) so.init = known, so.noise_keep = mask;
  Tensor out = sample(diffusion, *top, Shape{B, T, F}, so);

  data::MotionFile mf;
  mf.features = data::denormalize(out, mean, std);
  mf.joints = data::place_joints(data::recover_from_ric(mf.features), signal.placement);
  mf.lengths = lengths;
  mf.texts = texts;
  if (K > 0) {
    mf.targets = data::place_joints(targets, signal.placement);
    mf.target_joints = joints;
  }
  return mf;
}

}  // namespace pm::infer
