// See generate.h.
#include "infer/generate.h"

#include <algorithm>
#include <memory>

#include "data/motion_repr.h"
#include "data/skeleton.h"
#include "infer/sampler.h"
#include "tensor/autograd.h"

namespace pm::infer {

DiffusionConfig model_diffusion(const nn::Mdm& model, int64_t steps) {
  DiffusionConfig dc;
  dc.steps = model.config.extra.value("diffusion_steps", int64_t{1000});
  dc.schedule = model.config.extra.value("noise_schedule", std::string("cosine"));
  dc.sigma_small = model.config.extra.value("sigma_small", true);
  if (steps == 0) steps = model.config.extra.value("sampling_steps", int64_t{0});
  PM_CHECK(steps >= 0 && steps <= dc.steps, "sampling: ", steps, " steps requested, but the model's process has ",
           dc.steps);
  if (steps > 0 && steps != dc.steps) dc.respacing = std::to_string(steps);
  return dc;
}

DiffusionConfig training_diffusion(const nn::Mdm& model) {
  return model_diffusion(model, model.config.extra.value("diffusion_steps", int64_t{1000}));
}

std::pair<Tensor, Tensor> model_normalization(const nn::Mdm& model) {
  const auto& n = model.config.extra.value("normalization", nlohmann::json());
  PM_CHECK(n.is_object() && n.contains("mean") && n.contains("std"),
           "generate: the model's config has no normalization (mean and std); it was not trained by priormdm");
  const auto mean = n.at("mean").get<std::vector<float>>(), std = n.at("std").get<std::vector<float>>();
  const int64_t F = model.config.input_feats();
  PM_CHECK(static_cast<int64_t>(mean.size()) == F && static_cast<int64_t>(std.size()) == F,
           "generate: the model's normalization has ", mean.size(), " and ", std.size(), " values, expected ", F);
  return {Tensor::from_vector(Shape{F}, mean), Tensor::from_vector(Shape{F}, std)};
}

data::MotionFile generate(const nn::Mdm& model, const GenerateOptions& opt, std::vector<std::string>* unknown) {
  PM_CHECK(!opt.texts.empty(), "generate: expected at least one prompt");
  for (const auto& t : opt.texts)
    PM_CHECK(t.find_first_not_of(" \t\r\n") != std::string::npos, "generate: a prompt is empty");
  PM_CHECK(opt.frames.size() == 1 || opt.frames.size() == opt.texts.size(), "generate: expected one length or one per "
           "prompt (", opt.texts.size(), "), got ", opt.frames.size());
  PM_CHECK(opt.samples >= 1, "generate: expected at least one sample per prompt, got ", opt.samples);
  const int64_t max_frames = model.config.extra.value("max_frames", int64_t{data::kMaxFrames});
  for (int64_t f : opt.frames)
    PM_CHECK(f >= 1 && f <= max_frames, "generate: a length of ", f, " frames is outside this model's range [1, ",
             max_frames, "] (", static_cast<double>(max_frames) / data::kFps, " s at ", data::kFps, " fps)");
  const auto [mean, std] = model_normalization(model);

  std::vector<std::string> row_texts;
  std::vector<int64_t> lengths;
  for (size_t i = 0; i < opt.texts.size(); ++i)
    for (int64_t s = 0; s < opt.samples; ++s) {
      row_texts.push_back(opt.texts[i]);
      lengths.push_back(opt.frames.size() == 1 ? opt.frames[0] : opt.frames[i]);
    }
  const int64_t B = static_cast<int64_t>(row_texts.size()), T = *std::max_element(lengths.begin(), lengths.end());
  const int64_t F = model.config.input_feats();

  NoGradGuard no_grad;
  Tensor text = model.encode_text(row_texts, unknown);  // once per prompt, not per step
  GaussianDiffusion diffusion(model_diffusion(model, opt.steps));
  GuidedDenoiser denoiser(model, text, std::vector<float>(B, opt.guidance), lengths);
  std::unique_ptr<FootGuidedDenoiser> foot;
  if (opt.foot.from_step > 0) {  // at most every step: --plant-feet 10 with --steps 5 plants in all five
    FootGuidanceOptions fo = opt.foot;
    fo.from_step = std::min(fo.from_step, diffusion.num_steps());
    foot = std::make_unique<FootGuidedDenoiser>(denoiser, diffusion, mean, std, lengths, fo);
  }
  Generator gen(opt.seed);
  SampleOptions so;
  so.gen = &gen;
  so.progress = opt.progress;
  Tensor z = sample(diffusion, foot ? static_cast<Denoiser&>(*foot) : denoiser, Shape{B, T, F}, so);  // (B, T, F), normalised

  data::MotionFile mf;
  mf.features = data::denormalize(z, mean, std);
  mf.joints = data::recover_from_ric(mf.features);  // (B, T, 22, 3)
  mf.lengths = lengths;
  mf.texts = row_texts;
  mf.fps = data::kFps;
  return mf;
}

}  // namespace pm::infer
