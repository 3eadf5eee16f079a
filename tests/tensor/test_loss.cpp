// mse_loss and masked_mse_loss: kernels against their references, known values, the all-zero
// mask, broadcast masks, gradchecks (pred and target trainable, frozen mixes, reuse), the mask
// never getting a gradient, thread-count determinism, and shape errors.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "support/expect.h"
#include "support/gradcheck.h"
#include "tensor/kernels/loss.h"
#include "tensor/ops/loss.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

using testing::expect_error;

using testing::gradcheck;
using testing::rand_input;

std::vector<float> rand_vec(int64_t n, uint64_t seed) {
  Generator gen(seed);
  std::vector<float> v(n);
  gen.normal(v.data(), n);
  return v;
}

TEST(LossKernel, SumsAndGradientMatchRef) {
  // 100003 crosses several fixed 16384-value blocks with a ragged last one.
  for (int64_t n : {1, 3, 17, 33, 129, 197, 263, 512, 100003}) {
    auto a = rand_vec(n, n), b = rand_vec(n, n + 1), w = rand_vec(n, n + 2);
    for (float& x : w) x = x > 0.0f ? 1.0f : 0.25f;
    // The kernel squares in float before adding in double; the reference squares in double:
    // ~1 ulp (6e-8) relative per term, which averages out well below 1e-6 of the sum.
    for (const float* wp : {static_cast<const float*>(nullptr), static_cast<const float*>(w.data())}) {
      const double got = kernels::sq_diff_sum(a.data(), b.data(), wp, n);
      const double want = kernels::sq_diff_sum_ref(a.data(), b.data(), wp, n);
      EXPECT_NEAR(got, want, 1e-6 * want) << n;
    }
    EXPECT_NEAR(kernels::sum_double(w.data(), n), kernels::sum_double_ref(w.data(), n), 1e-9 * n) << n;
    std::vector<float> da(n), db(n), da_ref(n), db_ref(n);
    kernels::scaled_diff(a.data(), b.data(), w.data(), 0.37f, da.data(), db.data(), n);
    kernels::scaled_diff_ref(a.data(), b.data(), w.data(), 0.37f, da_ref.data(), db_ref.data(), n);
    // Three float roundings against one: a few ulps of values ~1.
    EXPECT_LT(testing::max_rel_diff(da.data(), da_ref.data(), n, 1e-6), 1e-6) << n;
    EXPECT_LT(testing::max_rel_diff(db.data(), db_ref.data(), n, 1e-6), 1e-6) << n;
  }
}

TEST(MseLoss, KnownValues) {
  Tensor p = Tensor::from_vector(Shape{2, 2}, {1, 2, 3, 4});
  Tensor t = Tensor::from_vector(Shape{2, 2}, {0, 2, 5, 3});
  Tensor l = mse_loss(p, t);
  EXPECT_EQ(l.shape(), Shape{});
  EXPECT_FLOAT_EQ(l.item(), (1.0f + 0.0f + 4.0f + 1.0f) / 4.0f);
  // A mask over the last dim (broadcast over rows): only column 0 counts.
  Tensor m = Tensor::from_vector(Shape{2}, {1, 0});
  EXPECT_FLOAT_EQ(masked_mse_loss(p, t, m).item(), (1.0f + 4.0f) / 2.0f);
  // A per-row mask (2, 1): only row 1 counts, and it counts both of its columns.
  Tensor m2 = Tensor::from_vector(Shape{2, 1}, {0, 1});
  EXPECT_FLOAT_EQ(masked_mse_loss(p, t, m2).item(), (4.0f + 1.0f) / 2.0f);
}

TEST(MaskedMseLoss, AllZeroMaskGivesZeroAndZeroGradient) {
  Tensor p = rand_input(Shape{3, 5}, 1), t = rand_input(Shape{3, 5}, 2);
  Tensor l = masked_mse_loss(p, t, Tensor::zeros(Shape{3, 1}));
  EXPECT_EQ(l.item(), 0.0f);
  l.backward();
  for (float g : p.grad().to_vector()) EXPECT_EQ(g, 0.0f);
  for (float g : t.grad().to_vector()) EXPECT_EQ(g, 0.0f);
}

TEST(MaskedMseLoss, MaskNeverGetsAGradient) {
  Tensor p = rand_input(Shape{2, 3, 4}, 3), t = rand_input(Shape{2, 3, 4}, 4);
  Tensor m = Tensor::ones(Shape{2, 3, 1});
  m.set_requires_grad(true);
  masked_mse_loss(p, t, m).backward();
  EXPECT_TRUE(p.grad().defined());
  EXPECT_FALSE(m.grad().defined());
}

// Gradcheck tolerances: the defaults. The loss is one double-accumulated scalar, so the only float
// rounding in the central difference is of the final value (~6e-8 · |L| / 2e-3 ≈ 1e-4 at most).
TEST(MseLoss, GradcheckOverTails) {
  for (int64_t F : {1, 3, 17, 33, 129}) {
    auto fn = [](const std::vector<Tensor>& in) { return mse_loss(in[0], in[1]); };
    EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{2, F}, 10 + F), rand_input(Shape{2, F}, 20 + F)})) << F;
    // Frozen target (the usual case), and frozen prediction.
    EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{2, F}, 30 + F), rand_input(Shape{2, F}, 40 + F, false)})) << F;
    EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{2, F}, 50 + F, false), rand_input(Shape{2, F}, 60 + F)})) << F;
  }
}

TEST(MaskedMseLoss, GradcheckBroadcastMasks) {
  for (int64_t F : {1, 3, 17, 33, 129}) {
    // Masks of (B, T, F), (B, T, 1) (a frame mask over features), and (T, 1).
    for (Shape ms : {Shape{2, 3, F}, Shape{2, 3, 1}, Shape{3, 1}}) {
      Tensor mask = Tensor::empty(ms);
      for (int64_t i = 0; i < mask.numel(); ++i) mask.data()[i] = (i * 7 % 3) == 0 ? 0.0f : 1.0f;
      auto fn = [mask](const std::vector<Tensor>& in) { return masked_mse_loss(in[0], in[1], mask); };
      EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{2, 3, F}, 70 + F), rand_input(Shape{2, 3, F}, 80 + F)}))
          << F << " mask " << ms;
      EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{2, 3, F}, 90 + F), rand_input(Shape{2, 3, F}, 95 + F, false)}))
          << F << " mask " << ms;
    }
  }
}

TEST(MseLoss, GradcheckNodeReuse) {
  // The same tensor as pred and target: the loss is 0 and the two gradients cancel exactly.
  auto fn = [](const std::vector<Tensor>& in) { return mse_loss(in[0], in[0]); };
  Tensor x = rand_input(Shape{3, 17}, 100);
  EXPECT_TRUE(gradcheck(fn, {x}));
  for (float g : x.grad().to_vector()) EXPECT_EQ(g, 0.0f);
  // The masked loss of a tensor against itself cancels the same way.
  Tensor m = Tensor::full(Shape{2, 5}, 1.0f);
  Tensor y = rand_input(Shape{2, 5}, 101);
  EXPECT_TRUE(gradcheck([m](const std::vector<Tensor>& in) { return masked_mse_loss(in[0], in[0], m); }, {y}));
}

TEST(MseLoss, SameBitsForOneAndTwoThreads) {
  Tensor p = rand_input(Shape{100003}, 110), t = rand_input(Shape{100003}, 111, false);
  Tensor m = rand_input(Shape{100003}, 112, false);
  float l[2], lm[2];
  std::vector<float> g[2];
  for (int th = 0; th < 2; ++th) {
    set_num_threads(th + 1);
    p.zero_grad();
    Tensor loss = mse_loss(p, t);
    loss.backward();
    l[th] = loss.item(), lm[th] = masked_mse_loss(p, t, m).item(), g[th] = p.grad().to_vector();
  }
  set_num_threads(2);
  EXPECT_EQ(l[0], l[1]);
  EXPECT_EQ(lm[0], lm[1]);
  EXPECT_EQ(g[0], g[1]);
}


TEST(MseLoss, ShapeErrorsSayExpectedAndGot) {
  Tensor p = Tensor::zeros(Shape{2, 3});
  expect_error([&] { mse_loss(p, Tensor::zeros(Shape{3, 2})); }, {"target", "[2, 3]", "[3, 2]"});
  expect_error([&] { masked_mse_loss(p, p, Tensor::zeros(Shape{2, 2})); }, {"mask", "[2, 3]", "[2, 2]"});
  expect_error([&] { masked_mse_loss(p, p, Tensor::zeros(Shape{1, 2, 3})); }, {"mask", "[2, 3]", "[1, 2, 3]"});
}

}  // namespace
}  // namespace pm
