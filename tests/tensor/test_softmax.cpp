// softmax / log_softmax: kernels against their double references (last dim and strided), the
// fully masked row, known values, gradchecks over SIMD tails and dims, reuse, and errors.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "support/gradcheck.h"
#include "tensor/kernels/softmax.h"
#include "tensor/ops/loss.h"
#include "tensor/ops/softmax.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

using testing::gradcheck;
using testing::rand_input;

const int64_t kKernelSizes[] = {1, 3, 17, 33, 129, 197, 263, 512};
constexpr float kInf = std::numeric_limits<float>::infinity();

std::vector<float> rand_vec(int64_t n, uint64_t seed, float scale = 1.0f) {
  Generator gen(seed);
  std::vector<float> v(n);
  gen.normal(v.data(), n);
  for (float& x : v) x *= scale;
  return v;
}

// Max |a - b| where both are finite; requires identical infinities elsewhere.
double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  double worst = 0.0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::isinf(b[i])) {
      if (a[i] != b[i]) return kInf;
      continue;
    }
    worst = std::max(worst, std::abs(static_cast<double>(a[i]) - b[i]));
  }
  return worst;
}

// Kernel tolerances: probabilities are <= 1 and xsimd's exp is within ~2 ulp of the correctly
// rounded value, so 1e-6 absolute covers them; log-probabilities reach ~|x| + log N ~ 20, so 1e-5.
TEST(SoftmaxKernel, ForwardAndBackwardMatchRef) {
  for (int64_t N : kKernelSizes) {
    for (int64_t I : {1, 3, 17, 33}) {
      const int64_t O = 3, n = O * N * I;
      for (bool log : {false, true}) {
        auto x = rand_vec(n, 100 + N + I, 4.0f), dy = rand_vec(n, 200 + N + I);
        std::vector<float> y(n), y_ref(n), dx(n), dx_ref(n);
        kernels::softmax_forward(x.data(), y.data(), O, N, I, log);
        kernels::softmax_forward_ref(x.data(), y_ref.data(), O, N, I, log);
        // The strided path (I > 1) sums each line's N exponentials one after another in float,
        // so its error grows with N (~N/2 ulp worst case): allow 1e-6 per 64 terms.
        const double tol = (log ? 1e-5 : 1e-6) * (1.0 + static_cast<double>(N) / 64.0);
        EXPECT_LT(max_abs_diff(y, y_ref), tol) << "N=" << N << " I=" << I << " log=" << log;
        kernels::softmax_backward(y_ref.data(), dy.data(), dx.data(), O, N, I, log);
        kernels::softmax_backward_ref(y_ref.data(), dy.data(), dx_ref.data(), O, N, I, log);
        // d_x sums N terms of |d_y| ~ 1 in float: ~1e-7 · sqrt(N) relative.
        EXPECT_LT(max_abs_diff(dx, dx_ref), 2e-5) << "N=" << N << " I=" << I << " log=" << log;
      }
    }
  }
}

TEST(SoftmaxKernel, InPlaceMatchesOutOfPlace) {
  auto x = rand_vec(4 * 197, 7);
  std::vector<float> y(x.size()), z = x;
  kernels::softmax_forward(x.data(), y.data(), 4, 197, 1, false);
  kernels::softmax_forward(z.data(), z.data(), 4, 197, 1, false);
  EXPECT_EQ(y, z);
}

TEST(SoftmaxKernel, MaskedRowMatchesRef) {
  for (int64_t N : kKernelSizes) {
    auto s = rand_vec(N, 300 + N, 3.0f), a = rand_vec(N, 301 + N), b = rand_vec(N, 302 + N);
    b[N / 2] = -kInf;  // a padded key
    for (int64_t n_valid : {int64_t{1}, (N + 1) / 2, N}) {
      std::vector<float> got = s, want = s;
      kernels::masked_softmax_row(got.data(), a.data(), b.data(), n_valid, N);
      kernels::masked_softmax_row_ref(want.data(), a.data(), b.data(), n_valid, N);
      EXPECT_LT(max_abs_diff(got, want), 1e-6) << "N=" << N << " valid=" << n_valid;
    }
  }
}

TEST(Softmax, KnownValues) {
  Tensor x = Tensor::from_vector(Shape{2, 3}, {1, 2, 3, 1000, 1000, 1000});
  Tensor p = softmax(x);
  const double e1 = std::exp(1.0), e2 = std::exp(2.0), e3 = std::exp(3.0), z = e1 + e2 + e3;
  EXPECT_NEAR(p.data()[0], e1 / z, 1e-7);
  EXPECT_NEAR(p.data()[1], e2 / z, 1e-7);
  EXPECT_NEAR(p.data()[2], e3 / z, 1e-7);
  for (int i = 3; i < 6; ++i) EXPECT_NEAR(p.data()[i], 1.0 / 3.0, 1e-7);  // no overflow at 1000
  Tensor lp = log_softmax(x);
  EXPECT_NEAR(lp.data()[0], 1.0 - std::log(z), 1e-6);
  EXPECT_NEAR(lp.data()[3], -std::log(3.0), 1e-6);
  // Over dim 0: columns of 2.
  Tensor p0 = softmax(x, 0);
  EXPECT_NEAR(p0.data()[0], 0.0, 1e-7);
  EXPECT_NEAR(p0.data()[3], 1.0, 1e-7);
}

TEST(Softmax, FullyMaskedRowGivesZerosNotNaN) {
  // The second row is all -inf (every key masked): softmax 0, log_softmax -inf, gradient 0.
  for (int dim : {-1, 0}) {
    Tensor x = Tensor::from_vector(Shape{2, 3}, {0.5f, -kInf, 1.0f, -kInf, -kInf, -kInf});
    if (dim == 0) x = Tensor::from_vector(Shape{3, 2}, {0.5f, -kInf, -kInf, -kInf, 1.0f, -kInf});
    x.set_requires_grad(true);
    Tensor p = softmax(x, dim);
    Tensor seed = Tensor::from_vector(x.shape(), {1, 2, 3, 4, 5, 6});
    p.backward(seed);
    const int64_t dead[3] = {dim == 0 ? 1 : 3, dim == 0 ? 3 : 4, 5};
    for (int64_t i : dead) {
      EXPECT_EQ(p.data()[i], 0.0f) << i;
      EXPECT_EQ(x.grad().data()[i], 0.0f) << i;
    }
    for (float g : x.grad().to_vector()) EXPECT_FALSE(std::isnan(g));
    x.zero_grad();
    Tensor lp = log_softmax(x, dim);
    lp.backward(seed);
    for (int64_t i : dead) {
      EXPECT_EQ(lp.data()[i], -kInf) << i;
      EXPECT_EQ(x.grad().data()[i], 0.0f) << i;
    }
  }
}

// Gradcheck tolerances: the defaults (atol 1e-3, rtol 1e-2). One x element moves one line of N
// outputs. Probabilities are <= 1, so for softmax the float rounding left in the central difference
// is ~sqrt(N) · 6e-8 / 2e-3 ≈ 3e-4 at N = 129. Log-probabilities reach |y| ~ 10 and every one of
// them moves (through log Σ exp), which is ~3e-3 at eps 1e-3: log_softmax uses eps 1e-2 instead
// (noise ~3e-4; the O(eps²) truncation, with third derivatives <= 1, stays ~2e-5).
testing::GradcheckOptions log_softmax_opts() {
  testing::GradcheckOptions o;
  o.eps = 1e-2f;
  return o;
}
TEST(Softmax, GradcheckLastDimOverTails) {
  for (int64_t N : {1, 3, 17, 33, 129}) {
    Tensor x = rand_input(Shape{2, N}, 400 + N, true, 2.0f);
    EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return softmax(in[0]); }, {x})) << N;
    EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return log_softmax(in[0]); }, {x},
                          log_softmax_opts()))
        << N;
  }
}

TEST(Softmax, GradcheckInnerDims) {
  // dim 0 and 1 of (3, 17, 33): the strided path with full and tail column blocks.
  Tensor x = rand_input(Shape{3, 17, 33}, 500, true, 2.0f);
  for (int dim : {0, 1}) {
    EXPECT_TRUE(gradcheck([dim](const std::vector<Tensor>& in) { return softmax(in[0], dim); }, {x})) << dim;
    EXPECT_TRUE(gradcheck([dim](const std::vector<Tensor>& in) { return log_softmax(in[0], dim); }, {x},
                          log_softmax_opts()))
        << dim;
  }
}

TEST(Softmax, GradcheckNodeReuse) {
  // x feeds two softmaxes over different dims, compared by a loss: two paths into one leaf.
  auto fn = [](const std::vector<Tensor>& in) { return mse_loss(softmax(in[0], -1), log_softmax(in[0], 0)); };
  EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{17, 17}, 510)}, log_softmax_opts()));
  // The output reused: the softmax of a softmax, against itself.
  auto fn2 = [](const std::vector<Tensor>& in) {
    Tensor p = softmax(in[0]);
    return mse_loss(softmax(p), p);
  };
  EXPECT_TRUE(gradcheck(fn2, {rand_input(Shape{3, 33}, 511, true, 3.0f)}));
}

TEST(Softmax, SameBitsForOneAndTwoThreads) {
  Tensor x = rand_input(Shape{64, 197}, 520);
  Tensor seed = rand_input(Shape{64, 197}, 521, false);
  std::vector<float> y[2], g[2];
  for (int t = 0; t < 2; ++t) {
    set_num_threads(t + 1);
    x.zero_grad();
    Tensor p = softmax(x, t == 0 ? -1 : 1);
    p.backward(seed);
    y[t] = p.to_vector(), g[t] = x.grad().to_vector();
  }
  set_num_threads(2);
  EXPECT_EQ(y[0], y[1]);
  EXPECT_EQ(g[0], g[1]);
}

TEST(Softmax, DimErrorsSayExpectedAndGot) {
  Tensor x = Tensor::zeros(Shape{2, 3});
  try {
    softmax(x, 2);
    FAIL() << "expected pm::Error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("softmax"), std::string::npos) << m;
    EXPECT_NE(m.find("[-2, 1]"), std::string::npos) << m;
    EXPECT_NE(m.find("dim 2"), std::string::npos) << m;
  }
  EXPECT_THROW(log_softmax(Tensor::scalar(1.0f)), Error);
}

}  // namespace
}  // namespace pm
