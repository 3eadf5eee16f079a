// dropout: kernels against their references, the keep fraction and scale, seeds, identity and
// p == 1 cases, gradchecks with a re-seeded generator, thread-count determinism, and errors.
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "support/gradcheck.h"
#include "tensor/kernels/dropout.h"
#include "tensor/ops/random_ops.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

using testing::gradcheck;
using testing::rand_input;

TEST(DropoutKernel, MatchesRef) {
  for (int64_t n : {1, 3, 17, 33, 129, 197, 263, 512, 70001}) {
    std::vector<float> x(n), m(n), y(n), m_ref, y_ref(n), dx(n), dx_ref(n);
    Generator gen(n);
    gen.normal(x.data(), n);
    gen.bernoulli(m.data(), n, 0.6f);
    m_ref = m;
    kernels::dropout_forward(x.data(), m.data(), 2.5f, y.data(), n);
    kernels::dropout_forward_ref(x.data(), m_ref.data(), 2.5f, y_ref.data(), n);
    EXPECT_EQ(m, m_ref) << n;  // one rounding each, in the same order: identical bits
    EXPECT_EQ(y, y_ref) << n;
    kernels::dropout_backward(x.data(), m.data(), dx.data(), n);
    kernels::dropout_backward_ref(x.data(), m.data(), dx_ref.data(), n);
    EXPECT_EQ(dx, dx_ref) << n;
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
