// layer_norm: the kernels against their double references, known values, gradchecks over SIMD
// tails, frozen/trainable mixes and node reuse, thread-count determinism, and shape errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>
#include <vector>

#include "support/expect.h"
#include "support/gradcheck.h"
#include "tensor/autograd.h"
#include "tensor/kernels/norm.h"
#include "tensor/ops/attention.h"
#include "tensor/ops/norm.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

using testing::expect_error;

using testing::gradcheck;
using testing::GradcheckOptions;
using testing::rand_input;

const int64_t kKernelSizes[] = {1, 3, 17, 33, 129, 197, 263, 512};

double max_abs_diff(const float* a, const float* b, int64_t n) {
  double worst = 0.0;
  for (int64_t i = 0; i < n; ++i) worst = std::max(worst, std::abs(static_cast<double>(a[i]) - b[i]));
  return worst;
}

// Random values with a nonzero mean and a spread of 3, so the two-pass variance matters.
std::vector<float> rand_vec(int64_t n, uint64_t seed, float scale = 1.0f, float shift = 0.0f) {
  Generator gen(seed);
  std::vector<float> v(n);
  gen.normal(v.data(), n);
  for (float& x : v) x = x * scale + shift;
  return v;
}

TEST(LayerNormKernel, ForwardMatchesRef) {
  const int64_t R = 7;
  for (int64_t D : kKernelSizes) {
    for (bool affine : {false, true}) {
      auto x = rand_vec(R * D, 1 + D, 3.0f, 2.0f), w = rand_vec(D, 2 + D), b = rand_vec(D, 3 + D);
      std::vector<float> y(R * D), y_ref(R * D), mu(R), mu_ref(R), rs(R), rs_ref(R);
      const float* wp = affine ? w.data() : nullptr;
      const float* bp = affine ? b.data() : nullptr;
      kernels::layer_norm_forward(x.data(), wp, bp, y.data(), mu.data(), rs.data(), R, D, 1e-5f);
      kernels::layer_norm_forward_ref(x.data(), wp, bp, y_ref.data(), mu_ref.data(), rs_ref.data(), R, D, 1e-5f);
      // float sums over D <= 512 in 16 lanes against double: a few ulps of values of size ~3-10.
      EXPECT_LT(max_abs_diff(y.data(), y_ref.data(), R * D), 2e-5) << "D=" << D;
      EXPECT_LT(max_abs_diff(mu.data(), mu_ref.data(), R), 1e-5) << "D=" << D;
      EXPECT_LT(testing::max_rel_diff(rs.data(), rs_ref.data(), R), 1e-5) << "D=" << D;
    }
  }
}

TEST(LayerNormKernel, BackwardMatchesRef) {
  const int64_t R = 150;  // more than two 64-row blocks of column partials
  for (int64_t D : kKernelSizes) {
    for (bool affine : {false, true}) {
      auto x = rand_vec(R * D, 10 + D, 2.0f, -1.0f), w = rand_vec(D, 11 + D), dy = rand_vec(R * D, 12 + D);
      std::vector<float> y(R * D), mu(R), rs(R);
      kernels::layer_norm_forward_ref(x.data(), nullptr, nullptr, y.data(), mu.data(), rs.data(), R, D, 1e-5f);
      const float* wp = affine ? w.data() : nullptr;
      std::vector<float> dx(R * D), dx_ref(R * D), dw(D), dw_ref(D), db(D), db_ref(D);
      kernels::layer_norm_backward(dy.data(), x.data(), mu.data(), rs.data(), wp, dx.data(), dw.data(), db.data(), R, D);
      kernels::layer_norm_backward_ref(dy.data(), x.data(), mu.data(), rs.data(), wp, dx_ref.data(), dw_ref.data(),
                                       db_ref.data(), R, D);
      // d_x is O(|w| · |d_y|) ~ 1-3; the column sums add 150 terms of size ~1 (so ~12): float
      // against double leaves ~1e-6 relative.
      // d_x = rstd · (g − mean(g) − x̂ · mean(g x̂)): rounding in the bracket is scaled by rstd,
      // which is 1/sqrt(eps) ≈ 316 for D = 1 (zero variance), and ~0.5 otherwise.
      const double r_max = *std::max_element(rs.begin(), rs.end());
      EXPECT_LT(max_abs_diff(dx.data(), dx_ref.data(), R * D), 5e-5 * std::max(1.0, r_max)) << "D=" << D;
      EXPECT_LT(max_abs_diff(dw.data(), dw_ref.data(), D), 1e-4) << "D=" << D;
      EXPECT_LT(max_abs_diff(db.data(), db_ref.data(), D), 1e-4) << "D=" << D;
      // Each output alone: skipping the others must not change it.
      std::vector<float> dw_only(D);
      kernels::layer_norm_backward(dy.data(), x.data(), mu.data(), rs.data(), wp, nullptr, dw_only.data(), nullptr,
                                   R, D);
      EXPECT_EQ(dw_only, dw) << "D=" << D;
    }
  }
}

TEST(LayerNorm, KnownValues) {
  // x = [1, 2, 3, 4]: mean 2.5, biased variance 1.25.
  Tensor x = Tensor::from_vector(Shape{1, 4}, {1, 2, 3, 4});
  Tensor w = Tensor::from_vector(Shape{4}, {1, 2, 1, 1});
  Tensor b = Tensor::from_vector(Shape{4}, {0, 0, 0, 10});
  Tensor y = layer_norm(x, w, b);
  const double r = 1.0 / std::sqrt(1.25 + 1e-5);
  const double want[] = {-1.5 * r, -0.5 * r * 2, 0.5 * r, 1.5 * r + 10};
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(y.data()[i], want[i], 1e-5) << i;
}

TEST(LayerNorm, MatchesDoubleReference) {
  // An independent double-precision layer norm, over a shape with leading dims and a tail width.
  const int64_t D = 33;
  Tensor x = rand_input(Shape{2, 3, D}, 5, false, 4.0f);
  Tensor w = rand_input(Shape{D}, 6, false);
  Tensor b = rand_input(Shape{D}, 7, false);
  Tensor y = layer_norm(x, w, b, 1e-3f);
  ASSERT_EQ(y.shape(), x.shape());
  for (int64_t r = 0; r < 6; ++r) {
    const float* xr = x.data() + r * D;
    double mu = 0.0, var = 0.0;
    for (int64_t j = 0; j < D; ++j) mu += xr[j];
    mu /= D;
    for (int64_t j = 0; j < D; ++j) var += (xr[j] - mu) * (xr[j] - mu);
    var /= D;
    for (int64_t j = 0; j < D; ++j) {
      const double want = (xr[j] - mu) / std::sqrt(var + 1e-3) * w.data()[j] + b.data()[j];
      EXPECT_NEAR(y.data()[r * D + j], want, 2e-5) << r << "," << j;
    }
  }
}

// Gradcheck tolerance: the default atol 1e-3 + rtol 1e-2, at eps 1e-2 instead of 1e-3. Each x
// element moves its whole row (through mean and rstd), so the float32 rounding of up to 129
// outputs of size |y| ~ |w| · 3 + |b| ~ 5 enters the central difference: ~sqrt(129) · 3e-7 / 2e-3
// ≈ 2e-3 at eps 1e-3 (seen to fail in Debug builds), ~2e-4 at eps 1e-2. The O(eps²) truncation
// error, with third derivatives ~rstd³ ~ 1 here, stays ~1e-4.
GradcheckOptions ln_opts() {
  GradcheckOptions o;
  o.eps = 1e-2f;
  return o;
}

TEST(LayerNorm, GradcheckOverTails) {
  for (int64_t D : {1, 3, 17, 33, 129}) {
    Tensor x = rand_input(Shape{3, D}, 20 + D);
    Tensor w = rand_input(Shape{D}, 21 + D);
    Tensor b = rand_input(Shape{D}, 22 + D);
    EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return layer_norm(in[0], in[1], in[2]); }, {x, w, b},
                          ln_opts()))
        << "D=" << D;
    // Without affine parameters.
    EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return layer_norm(in[0], Tensor(), Tensor()); }, {x},
                          ln_opts()))
        << "D=" << D;
  }
}

TEST(LayerNorm, GradcheckFrozenAndTrainableMixes) {
  const int64_t D = 17;
  auto fn = [](const std::vector<Tensor>& in) { return layer_norm(in[0], in[1], in[2]); };
  // Frozen weight and bias, trainable x (a frozen pretrained LayerNorm).
  EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{2, 3, D}, 30), rand_input(Shape{D}, 31, false),
                             rand_input(Shape{D}, 32, false)}, ln_opts()));
  // Frozen x, trainable weight and bias.
  EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{2, 3, D}, 33, false), rand_input(Shape{D}, 34),
                             rand_input(Shape{D}, 35)}, ln_opts()));
  // Only the bias trains.
  EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{4, D}, 36, false), rand_input(Shape{D}, 37, false),
                             rand_input(Shape{D}, 38)}, ln_opts()));
  // Only the weight trains.
  EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{4, D}, 39, false), rand_input(Shape{D}, 40),
                             rand_input(Shape{D}, 41, false)}, ln_opts()));
}

TEST(LayerNorm, GradcheckNodeReuse) {
  // The output of one layer norm used three times by the next: as its input, weight and bias.
  const int64_t D = 33;
  auto fn = [](const std::vector<Tensor>& in) {
    Tensor y = layer_norm(in[0], in[1], in[2]);  // (1, D)
    Tensor row = y.reshape(Shape{D});
    return layer_norm(y, row, row);
  };
  // Same tolerance reasoning as a single layer norm (ln_opts), with outputs |y|² + |y| ~ 10.
  EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{1, D}, 50), rand_input(Shape{D}, 51), rand_input(Shape{D}, 52)},
                        ln_opts()));
  // And as q = k = v of an attention.
  auto fn2 = [](const std::vector<Tensor>& in) {
    Tensor y = layer_norm(in[0], in[1], Tensor()).reshape(Shape{1, 1, 3, 17});
    return scaled_dot_product_attention(y, y, y);
  };
  EXPECT_TRUE(gradcheck(fn2, {rand_input(Shape{3, 17}, 53), rand_input(Shape{17}, 54)}, ln_opts()));
}

TEST(LayerNorm, SameBitsForOneAndTwoThreads) {
  const int64_t D = 197;
  Tensor x = rand_input(Shape{300, D}, 60);
  Tensor w = rand_input(Shape{D}, 61);
  Tensor b = rand_input(Shape{D}, 62);
  Tensor seed = rand_input(Shape{300, D}, 63, false);
  std::vector<float> y[2], dx[2], dw[2], db[2];
  for (int t = 0; t < 2; ++t) {
    set_num_threads(t + 1);
    x.zero_grad(), w.zero_grad(), b.zero_grad();
    Tensor out = layer_norm(x, w, b);
    out.backward(seed);
    y[t] = out.to_vector(), dx[t] = x.grad().to_vector(), dw[t] = w.grad().to_vector(), db[t] = b.grad().to_vector();
  }
  set_num_threads(2);
  EXPECT_EQ(y[0], y[1]);
  EXPECT_EQ(dx[0], dx[1]);
  EXPECT_EQ(dw[0], dw[1]);
  EXPECT_EQ(db[0], db[1]);
}

TEST(LayerNorm, NoGradRecordsNothing) {
  Tensor x = rand_input(Shape{2, 5}, 70);
  NoGradGuard guard;
  EXPECT_FALSE(layer_norm(x, Tensor(), Tensor()).requires_grad());
}


TEST(LayerNorm, ShapeErrorsSayExpectedAndGot) {
  Tensor x = Tensor::zeros(Shape{2, 5});
  expect_error([&] { layer_norm(x, Tensor::ones(Shape{4}), Tensor()); }, {"weight", "[5]", "[4]"});
  expect_error([&] { layer_norm(x, Tensor(), Tensor::ones(Shape{5, 1})); }, {"bias", "[5]", "[5, 1]"});
  expect_error([&] { layer_norm(Tensor::scalar(1.0f), Tensor(), Tensor()); }, {"scalar"});
}

}  // namespace
}  // namespace pm
