// The diffusion process: the spec's numbers for the cosine schedule, the posterior identity,
// respacing semantics, q_sample statistics and the noise-filtered inpainting chain.
#include <gtest/gtest.h>

#include <cmath>

#include "infer/diffusion.h"
#include "support/expect.h"
#include "tensor/random.h"

namespace pm {
namespace {

using infer::DiffusionConfig;
using infer::GaussianDiffusion;

TEST(Diffusion, CosineScheduleMatchesTheSpec) {
  GaussianDiffusion d;  // 1000 steps, cosine, fixed small
  ASSERT_EQ(d.num_steps(), 1000);
  // Spec §2.1 values, quoted to 4-5 significant digits: compare at that precision.
  EXPECT_NEAR(d.beta(0), 4.128e-5, 0.001e-5);
  EXPECT_DOUBLE_EQ(d.beta(999), 0.999);  // the clipped one
  EXPECT_NEAR(d.alpha_bar(0), 0.99996, 0.000005);
  EXPECT_NEAR(d.alpha_bar(99), 0.97209, 0.000005);
  EXPECT_NEAR(d.alpha_bar(499), 0.49384, 0.000005);
  EXPECT_NEAR(d.alpha_bar(899), 0.024092, 0.0000005);
  EXPECT_NEAR(std::sqrt(d.alpha_bar(899)), 0.15522, 0.000005);
  EXPECT_NEAR(d.alpha_bar(999), 2.43e-9, 0.01e-9);
  EXPECT_NEAR(d.posterior_variance(1), 2.179e-5, 0.001e-5);
  // FIXED_SMALL clips the first log variance to β̃_1.
  EXPECT_DOUBLE_EQ(d.model_log_variance(0), std::log(d.posterior_variance(1)));
  EXPECT_DOUBLE_EQ(d.model_log_variance(5), std::log(d.posterior_variance(5)));
  DiffusionConfig large;
  large.sigma_small = false;
  GaussianDiffusion dl(large);
  EXPECT_DOUBLE_EQ(dl.model_log_variance(5), std::log(dl.beta(5)));
}

TEST(Diffusion, PosteriorIdentityHoldsAtEveryStep) {
  // c1_t + c2_t·√ᾱ_t = √ᾱ_{t−1}: why known features stay exactly on √ᾱ_t·X along the chain (§2.4).
  for (const char* schedule : {"cosine", "linear"})
    for (const char* respacing : {"", "100", "ddim50"}) {
      DiffusionConfig c;
      c.schedule = schedule;
      c.respacing = respacing;
      GaussianDiffusion d(c);
      for (int64_t t = 0; t < d.num_steps(); ++t)
        EXPECT_NEAR(d.posterior_mean_coef1(t) + d.posterior_mean_coef2(t) * std::sqrt(d.alpha_bar(t)),
                    std::sqrt(d.alpha_bar_prev(t)), 1e-12)
            << schedule << " " << respacing << " t=" << t;
    }
}

TEST(Diffusion, LinearSchedule) {
  DiffusionConfig c;
  c.schedule = "linear";
  GaussianDiffusion d(c);
  EXPECT_NEAR(d.beta(0), 1e-4, 1e-15);
  EXPECT_NEAR(d.beta(999), 0.02, 1e-15);
  EXPECT_NEAR(d.beta(500), 1e-4 + (0.02 - 1e-4) * 500 / 999.0, 1e-15);
  c.schedule = "quadratic";
  testing::expect_error([&] { GaussianDiffusion bad(c); }, {"quadratic", "cosine or linear"});
}

TEST(Diffusion, SpaceTimestepsFollowsTheOriginal) {
  std::vector<int64_t> ten = infer::space_timesteps(1000, "10");
  EXPECT_EQ(ten, (std::vector<int64_t>{0, 111, 222, 333, 444, 555, 666, 777, 888, 999}));
  std::vector<int64_t> ddim = infer::space_timesteps(1000, "ddim50");
  ASSERT_EQ(ddim.size(), 50u);
  EXPECT_EQ(ddim[1], 20);
  EXPECT_EQ(ddim.back(), 980);
  // Two sections of 50 steps each: 3 from the first, 2 from the second.
  EXPECT_EQ(infer::space_timesteps(100, "3,2"), (std::vector<int64_t>{0, 24, 49, 50, 99}));
  // Rounding is Python's (half to even): 0, 2.5 -> 2, 5.
  EXPECT_EQ(infer::space_timesteps(6, "3"), (std::vector<int64_t>{0, 2, 5}));
  EXPECT_EQ(infer::space_timesteps(1000, "1000").size(), 1000u);
  testing::expect_error([] { infer::space_timesteps(10, "20"); }, {"10", "20"});
  testing::expect_error([] { infer::space_timesteps(1000, "ddim999"); }, {"ddim999", "exactly 999"});
  testing::expect_error([] { infer::space_timesteps(1000, "ten"); }, {"ten"});
}

TEST(Diffusion, RespacedProcessKeepsTheAlphaBarsOfItsSteps) {
  GaussianDiffusion full;
  DiffusionConfig c;
  c.respacing = "100";
  GaussianDiffusion d(c);
  ASSERT_EQ(d.num_steps(), 100);
  EXPECT_EQ(d.model_timestep(0), 0);
  EXPECT_EQ(d.model_timestep(99), 999);
  for (int64_t t = 0; t < 100; ++t) EXPECT_NEAR(d.alpha_bar(t), full.alpha_bar(d.model_timestep(t)), 1e-12);
}

TEST(Diffusion, QSampleMomentsAndFiltering) {
  GaussianDiffusion d;
  const int64_t n = 200000;
  Tensor x0 = Tensor::full(Shape{2, n}, 1.0f);
  Generator g(1);
  Tensor noise = Tensor::randn(Shape{2, n}, g);
  Tensor xt = d.q_sample(x0, {0, 499}, noise);
  double mean = 0, var = 0;
  for (int64_t i = n; i < 2 * n; ++i) mean += xt.data()[i];
  mean /= n;
  for (int64_t i = n; i < 2 * n; ++i) var += (xt.data()[i] - mean) * (xt.data()[i] - mean);
  var /= n;
  EXPECT_NEAR(mean, std::sqrt(d.alpha_bar(499)), 0.01);  // 1/sqrt(n) ≈ 0.002 standard error
  EXPECT_NEAR(var, 1.0 - d.alpha_bar(499), 0.01);
  // Filtered: known entries are only scaled.
  Tensor keep = Tensor::zeros(Shape{n});
  keep.data()[7] = 1.0f;
  Tensor xf = d.q_sample(x0, {0, 499}, noise, keep);
  EXPECT_FLOAT_EQ(xf.data()[n + 7], static_cast<float>(std::sqrt(d.alpha_bar(499))));
  EXPECT_EQ(xf.data()[n + 8], xt.data()[n + 8]);
  // A mask must match x's trailing dims: (2, 1) divides x's size but would land on the wrong entries.
  EXPECT_EQ(d.q_sample(x0, {0, 499}, noise, keep.reshape(Shape{1, n})).to_vector(), xf.to_vector());
  testing::expect_error([&] { d.q_sample(x0, {0, 499}, noise, Tensor::ones(Shape{2, 1})); },
                        {"does not broadcast", "trailing dims"});
  testing::expect_error([&] { d.q_sample(x0, {0}, noise); }, {"2 timesteps"});
  testing::expect_error([&] { d.q_sample(x0, {0, 1000}, noise); }, {"1000"});
}

TEST(Diffusion, NoiseFilteredChainKeepsKnownFeaturesExact) {
  // Known features X with x̂0 replacement and filtered noise follow x_t = √ᾱ_t·X at every step and
  // land on X at t = 0.
  DiffusionConfig c;
  c.respacing = "50";
  GaussianDiffusion d(c);
  const int64_t F = 6;
  Tensor known = Tensor::from_vector(Shape{1, F}, {0.5f, -1.0f, 2.0f, 0.0f, 0.0f, 0.0f});
  Tensor keep = Tensor::from_vector(Shape{F}, {1, 1, 1, 0, 0, 0});
  Generator g(3);
  const int64_t last = d.num_steps() - 1;
  Tensor x = d.q_sample(known, {last}, Tensor::randn(Shape{1, F}, g), keep);
  for (int64_t t = last; t >= 0; --t) {
    for (int j = 0; j < 3; ++j)
      ASSERT_NEAR(x.data()[j], std::sqrt(d.alpha_bar(t)) * known.data()[j], 1e-5) << "t=" << t;
    Tensor x0_hat = Tensor::randn(Shape{1, F}, g);  // an arbitrary network output...
    for (int j = 0; j < 3; ++j) x0_hat.data()[j] = known.data()[j];  // ...with the known part replaced
    x = d.p_sample(x0_hat, x, t, Tensor::randn(Shape{1, F}, g), keep);
  }
  for (int j = 0; j < 3; ++j) EXPECT_NEAR(x.data()[j], known.data()[j], 1e-5);
}

TEST(Diffusion, FinalStepReturnsX0AndDdimIsDeterministic) {
  GaussianDiffusion d;
  Generator g(4);
  Tensor x0 = Tensor::randn(Shape{2, 5}, g), xt = Tensor::randn(Shape{2, 5}, g), z = Tensor::randn(Shape{2, 5}, g);
  Tensor out = d.p_sample(x0, xt, 0, z);
  for (int64_t i = 0; i < 10; ++i) EXPECT_NEAR(out.data()[i], x0.data()[i], 1e-6);  // c2_0 = 0, no noise
  Tensor a = d.ddim_sample(x0, xt, 500, z), b = d.ddim_sample(x0, xt, 500, Tensor::randn(Shape{2, 5}, g));
  EXPECT_EQ(a.to_vector(), b.to_vector());  // eta 0: the noise is not used
  // DDIM from x_t = q_sample(x0, ε) at eta 0 lands on q_sample(x0, ε) one step earlier.
  Tensor eps = Tensor::randn(Shape{2, 5}, g);
  Tensor x500 = d.q_sample(x0, {500, 500}, eps), x499 = d.q_sample(x0, {499, 499}, eps);
  Tensor step = d.ddim_sample(x0, x500, 500, z);
  for (int64_t i = 0; i < 10; ++i) EXPECT_NEAR(step.data()[i], x499.data()[i], 1e-5);
}

}  // namespace
}  // namespace pm
