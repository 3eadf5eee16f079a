// Denoiser wrappers and the sampling loop on a tiny random MDM: CFG algebra and batching,
// inpainting exactness, editing from a noised motion, determinism across thread counts.
#include <gtest/gtest.h>

#include "infer/sampler.h"
#include "support/gradcheck.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

struct Tiny {
  Tiny() : init(1), model(config(), init) { model.eval(); }
  static nn::MdmConfig config() {
    nn::MdmConfig c;
    c.latent_dim = 16, c.layers = 2, c.heads = 2, c.ff_size = 24, c.njoints = 7, c.clip_dim = 5;
    return c;
  }
  Generator init;
  nn::Mdm model;
};

Tensor randn(const Shape& s, uint64_t seed) {
  Generator g(seed);
  return Tensor::randn(s, g);
}

TEST(GuidedDenoiser, IsTheCfgCombinationOfOneBatchedForward) {
  Tiny m;
  Tensor text = randn(Shape{3, 5}, 1), x = randn(Shape{3, 6, 7}, 2);
  std::vector<int64_t> t = {5, 500, 999};
  infer::MdmDenoiser cond(m.model, text), uncond(m.model, text, {1, 1, 1});
  Tensor c = cond.predict_x0(x, t), u = uncond.predict_x0(x, t);
  infer::GuidedDenoiser g(m.model, text, {2.5f, 1.0f, 0.0f});
  Tensor y = g.predict_x0(x, t);
  const int64_t n = 6 * 7;
  for (int64_t i = 0; i < n; ++i) {
    EXPECT_NEAR(y.data()[i], u.data()[i] + 2.5f * (c.data()[i] - u.data()[i]), 1e-5);
    EXPECT_NEAR(y.data()[n + i], c.data()[n + i], 1e-5);          // s = 1: the conditional model
    EXPECT_NEAR(y.data()[2 * n + i], u.data()[2 * n + i], 1e-5);  // s = 0: the unconditional one
  }
  EXPECT_THROW(infer::GuidedDenoiser(m.model, text, {1.0f}), Error);
}

TEST(Sampler, SameSeedSameBitsWithOneOrTwoThreads) {
  Tiny m;
  infer::DiffusionConfig dc;
  dc.respacing = "20";
  infer::GaussianDiffusion d(dc);
  infer::GuidedDenoiser g(m.model, randn(Shape{2, 5}, 1), {2.5f, 2.5f});
  auto run = [&](int threads, uint64_t seed) {
    set_num_threads(threads);
    Generator gen(seed);
    infer::SampleOptions o;
    o.gen = &gen;
    return infer::sample(d, g, Shape{2, 8, 7}, o).to_vector();
  };
  const auto a = run(1, 7), b = run(2, 7), c = run(2, 8);
  set_num_threads(2);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
}

TEST(Sampler, HardInpaintingKeepsKnownFeaturesExactly) {
  Tiny m;
  infer::DiffusionConfig dc;
  dc.respacing = "25";
  infer::GaussianDiffusion d(dc);
  Tensor known = randn(Shape{1, 8, 7}, 3);
  Tensor mask = Tensor::zeros(Shape{8, 7});
  for (int64_t f = 0; f < 3; ++f)  // the first 3 frames, all features: a prefix
    for (int64_t j = 0; j < 7; ++j) mask.data()[f * 7 + j] = 1.0f;
  infer::MdmDenoiser base(m.model, randn(Shape{1, 5}, 4));
  infer::InpaintedDenoiser inp(base, known, mask);
  Generator gen(5);
  infer::SampleOptions o;
  o.gen = &gen;
  int64_t steps = 0;
  o.after_step = [&](int64_t, Tensor&) { ++steps; };
  Tensor x = infer::sample(d, inp, Shape{1, 8, 7}, o);
  EXPECT_EQ(steps, 25);
  for (int64_t i = 0; i < 3 * 7; ++i) EXPECT_NEAR(x.data()[i], known.data()[i], 1e-6);  // x̂0 at t = 0 is the output
  EXPECT_GT(std::abs(x.data()[5 * 7] - known.data()[5 * 7]), 1e-3);  // the rest is generated
  // Noise filtering (the fine-tuned control models' process) also ends on the known values.
  infer::SampleOptions f = o;
  f.noise_keep = mask;
  f.init = known;
  Tensor y = infer::sample(d, inp, Shape{1, 8, 7}, f);
  for (int64_t i = 0; i < 3 * 7; ++i) EXPECT_NEAR(y.data()[i], known.data()[i], 1e-6);
}

// A per-frame mask (B, T, 1) gives the bits of the same mask spelled out over the features, and a
// mask that is neither a suffix shape nor per-frame is refused.
TEST(Sampler, BlendKnownTakesAPerFrameMask) {
  const Tensor x0 = randn(Shape{2, 5, 3}, 8), known = randn(Shape{2, 5, 3}, 9);
  Tensor frame_mask = Tensor::empty(Shape{2, 5, 1}), full = Tensor::empty(Shape{2, 5, 3});
  for (int64_t i = 0; i < 10; ++i) {
    frame_mask.data()[i] = 0.1f * static_cast<float>(i);
    for (int64_t j = 0; j < 3; ++j) full.data()[i * 3 + j] = 0.1f * static_cast<float>(i);
  }
  const Tensor a = infer::blend_known(x0, known, frame_mask), b = infer::blend_known(x0, known, full);
  EXPECT_EQ(a.to_vector(), b.to_vector());
  EXPECT_EQ(a.data()[0], x0.data()[0]);  // mask 0: the prediction
  EXPECT_NE(a.data()[3 * 5], x0.data()[3 * 5]);
  EXPECT_THROW(infer::blend_known(x0, known, Tensor::zeros(Shape{2, 4, 1})), Error);
}

TEST(Sampler, SkipStepsStartFromTheNoisedInit) {
  Tiny m;
  infer::DiffusionConfig dc;
  dc.respacing = "20";
  infer::GaussianDiffusion d(dc);
  infer::MdmDenoiser den(m.model, randn(Shape{1, 5}, 1));
  Tensor init = randn(Shape{1, 4, 7}, 2);
  Generator gen(3);
  infer::SampleOptions o;
  o.gen = &gen;
  o.init = init;
  o.skip_steps = 15;
  int64_t first = -1, count = 0;
  o.progress = [&](int64_t done, int64_t total, const std::string&) {
    EXPECT_EQ(total, 5);
    first = first < 0 ? done : first;
    ++count;
  };
  infer::sample(d, den, Shape{1, 4, 7}, o);
  EXPECT_EQ(first, 1);
  EXPECT_EQ(count, 5);  // steps 4..0
  o.skip_steps = 20;
  EXPECT_THROW(infer::sample(d, den, Shape{1, 4, 7}, o), Error);
  o.skip_steps = 0;
  o.init = Tensor::zeros(Shape{2, 4, 7});
  EXPECT_THROW(infer::sample(d, den, Shape{1, 4, 7}, o), Error);
}

}  // namespace
}  // namespace pm
