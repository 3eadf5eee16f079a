// dropout: kernels against their references, the keep fraction and scale, seeds, identity and
// p == 1 cases, gradchecks with a re-seeded generator, thread-count determinism, and errors.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "support/gradcheck.h"
#include "tensor/kernels/dropout.h"
#include "tensor/ops/random_ops.h"
#include "tensor/parallel.h"
#include "tensor/random.h"

namespace pm {
namespace {

using testing::gradcheck;
using testing::rand_input;

// The recomputed mask against the scalar reference and against the stored mask it replaced
// (Generator::bernoulli on the same counters, scaled, then the product): the same bits, in place
// too, for lengths around the 64-value blocks, with non-finite and signed-zero inputs.
TEST(DropoutKernel, RecomputedMaskMatchesTheReferenceAndTheDrawnMask) {
  for (int64_t n : {1, 3, 17, 33, 63, 64, 65, 129, 197, 263, 512, 70001}) {
    std::vector<float> x(n), y(n), y_ref(n), drawn(n);
    Generator gen(n);
    gen.normal(x.data(), n);
    x[0] = -x[0];
    if (n > 10) x[5] = INFINITY, x[6] = -0.0f, x[7] = NAN;
    const uint64_t first = gen.reserve(n);
    const kernels::DropoutMask m{gen.seed(), first, 0.6f, 2.5f};
    kernels::apply_dropout(m, x.data(), y.data(), n);
    kernels::apply_dropout_ref(m, x.data(), y_ref.data(), n);
    gen.set_state(gen.seed(), first);
    gen.bernoulli(drawn.data(), n, 0.6f);
    for (int64_t i = 0; i < n; ++i) {
      const float want = x[i] * (drawn[i] * 2.5f);
      ASSERT_EQ(std::memcmp(&y[i], &y_ref[i], 4), 0) << "n " << n << " value " << i;
      ASSERT_EQ(std::memcmp(&y[i], &want, 4), 0) << "n " << n << " value " << i;
    }
    std::vector<float> inplace = x;
    kernels::apply_dropout(m, inplace.data(), inplace.data(), n);
    EXPECT_EQ(std::memcmp(inplace.data(), y.data(), 4 * n), 0) << n;
  }
}

TEST(Dropout, KeepsAboutOneMinusPAndScales) {
  const int64_t n = 200000;
  const float p = 0.3f;
  Tensor x = Tensor::full(Shape{n}, 2.0f);
  Generator gen(5);
  Tensor y = dropout(x, p, true, gen);
  int64_t kept = 0;
  for (float v : y.to_vector()) {
    if (v != 0.0f) {
      ++kept;
      EXPECT_EQ(v, 2.0f * (1.0f / (1.0f - p)));
    }
  }
  // Binomial(n, 0.7): standard deviation ~0.001 of the fraction; 0.005 is five of them.
  EXPECT_NEAR(static_cast<double>(kept) / n, 1.0 - p, 0.005);
}

TEST(Dropout, SameSeedSameMaskAndTheGeneratorAdvances) {
  Tensor x = rand_input(Shape{1000}, 1, false);
  Generator a(9), b(9);
  const auto first = dropout(x, 0.5f, true, a).to_vector();
  EXPECT_EQ(first, dropout(x, 0.5f, true, b).to_vector());
  // The next draw from the same generator is a different mask; another seed too.
  EXPECT_NE(first, dropout(x, 0.5f, true, a).to_vector());
  Generator c(10);
  EXPECT_NE(first, dropout(x, 0.5f, true, c).to_vector());
}

TEST(Dropout, IdentityWhenEvalOrPZeroAndZerosWhenPOne) {
  Tensor x = rand_input(Shape{4, 17}, 2);
  Generator gen(3);
  EXPECT_TRUE(dropout(x, 0.5f, false, gen).shares_storage(x));
  EXPECT_TRUE(dropout(x, 0.0f, true, gen).shares_storage(x));
  EXPECT_EQ(gen.offset(), 0u);  // the identity draws nothing
  Tensor y = dropout(x, 1.0f, true, gen);
  for (float v : y.to_vector()) EXPECT_EQ(v, 0.0f);
  y.backward(Tensor::ones(y.shape()));
  for (float g : x.grad().to_vector()) EXPECT_EQ(g, 0.0f);
}

// Gradcheck tolerances: the defaults. Dropout is elementwise, so each perturbation moves one output
// by ~eps/(1-p) exactly and the central difference is exact up to one float rounding.
TEST(Dropout, GradcheckWithAReseededGenerator) {
  for (int64_t n : {1, 3, 17, 33, 129}) {
    for (float p : {0.1f, 0.5f}) {
      auto fn = [p](const std::vector<Tensor>& in) {
        Generator gen(31);  // the same mask on every call
        return dropout(in[0], p, true, gen);
      };
      EXPECT_TRUE(gradcheck(fn, {rand_input(Shape{3, n}, 40 + n)})) << n << " p " << p;
    }
  }
  // Node reuse: two dropouts of one tensor with independent masks.
  auto fn2 = [](const std::vector<Tensor>& in) {
    Generator gen(32);
    Tensor a = dropout(in[0], 0.3f, true, gen);
    return dropout(a, 0.3f, true, gen);
  };
  EXPECT_TRUE(gradcheck(fn2, {rand_input(Shape{2, 33}, 50)}));
}

TEST(Dropout, SameBitsForOneAndTwoThreads) {
  Tensor x = rand_input(Shape{300, 257}, 60);
  std::vector<float> y[2], g[2];
  for (int t = 0; t < 2; ++t) {
    set_num_threads(t + 1);
    x.zero_grad();
    Generator gen(61);
    Tensor out = dropout(x, 0.2f, true, gen);
    out.backward(Tensor::full(out.shape(), 0.5f));
    y[t] = out.to_vector(), g[t] = x.grad().to_vector();
  }
  set_num_threads(2);
  EXPECT_EQ(y[0], y[1]);
  EXPECT_EQ(g[0], g[1]);
}

TEST(Dropout, RejectsProbabilitiesOutsideZeroOne) {
  Tensor x = Tensor::zeros(Shape{3});
  Generator gen(1);
  try {
    dropout(x, 1.5f, true, gen);
    FAIL() << "expected pm::Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("[0, 1]"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("1.5"), std::string::npos) << e.what();
  }
  EXPECT_THROW(dropout(x, -0.1f, true, gen), Error);
}

}  // namespace
}  // namespace pm
