// Elementwise ops: vector kernels against their scalar references, broadcasting values, and the
// gradient check for every op over SIMD-tail sizes, broadcasts on each axis, node reuse and
// mixed frozen/trainable inputs.
#include <gtest/gtest.h>

#include <cmath>

#include "support/gradcheck.h"
#include "tensor/kernels/elementwise.h"
#include "tensor/ops.h"

namespace pm {
namespace {

using testing::gradcheck;
using testing::GradcheckOptions;
using testing::max_rel_diff;
using testing::rand_input;

const int64_t kTailSizes[] = {1, 3, 17, 33, 129};

// Inputs in (lo, hi) for ops with a restricted domain.
Tensor uniform_input(const Shape& s, uint64_t seed, float lo, float hi, bool trainable = true) {
  Generator g(seed);
  Tensor t = Tensor::rand(s, g);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = lo + (hi - lo) * t.data()[i];
  t.set_requires_grad(trainable);
  return t;
}

TEST(ElementwiseKernels, UnaryMatchesScalarReference) {
  using kernels::Unary;
  for (Unary op : {Unary::neg, Unary::exp, Unary::log, Unary::sqrt, Unary::rsqrt, Unary::tanh, Unary::sigmoid,
                   Unary::silu, Unary::gelu, Unary::quick_gelu, Unary::relu}) {
    for (int64_t n : {1, 3, 15, 16, 17, 33, 129, 1000}) {
      const bool positive = op == Unary::log || op == Unary::sqrt || op == Unary::rsqrt;
      Tensor x = positive ? uniform_input(Shape{n}, n, 0.01f, 20.0f, false) : rand_input(Shape{n}, n, false, 4.0f);
      std::vector<float> y(n), r(n);
      kernels::unary(op, x.data(), y.data(), n);
      kernels::unary_ref(op, x.data(), r.data(), n);
      // xsimd's exp/log/tanh/erf are accurate to a few ulp; 1e-5 relative (with a 1e-6 absolute
      // floor for values near zero) is ~80 ulp of headroom.
      EXPECT_LT(max_rel_diff(y.data(), r.data(), n, 1e-6), 1e-5) << kernels::unary_name(op) << " n=" << n;
    }
  }
}

TEST(ElementwiseKernels, ActivationBackwardMatchesScalarReference) {
  using kernels::Unary;
  for (Unary op : {Unary::tanh, Unary::sigmoid, Unary::silu, Unary::gelu, Unary::quick_gelu, Unary::relu}) {
    for (int64_t n : {1, 17, 129}) {
      Tensor x = rand_input(Shape{n}, 3 * n, false, 3.0f), d = rand_input(Shape{n}, 5 * n, false);
      std::vector<float> y(n), r(n);
      kernels::unary_backward(op, x.data(), d.data(), y.data(), n);
      kernels::unary_backward_ref(op, x.data(), d.data(), r.data(), n);
      EXPECT_LT(max_rel_diff(y.data(), r.data(), n, 1e-6), 1e-5) << kernels::unary_name(op);
    }
  }
}

TEST(ElementwiseKernels, BinaryRowsMatchReference) {
  using kernels::Binary;
  for (Binary op : {Binary::add, Binary::sub, Binary::mul, Binary::div})
    for (int64_t n : kTailSizes)
      for (int64_t sa : {0, 1})
        for (int64_t sb : {0, 1}) {
          Tensor a = rand_input(Shape{n}, 1, false), b = uniform_input(Shape{n}, 2, 0.5f, 2.0f, false);
          std::vector<float> y(n), r(n);
          kernels::binary_row(op, a.data(), sa, b.data(), sb, y.data(), n);
          kernels::binary_row_ref(op, a.data(), sa, b.data(), sb, r.data(), n);
          EXPECT_EQ(y, r) << "op " << static_cast<int>(op) << " n " << n;  // one IEEE op: exact
        }
}

TEST(Elementwise, BroadcastValues) {
  Tensor a = Tensor::from_vector(Shape{2, 1, 3}, {1, 2, 3, 4, 5, 6});
  Tensor b = Tensor::from_vector(Shape{4, 1}, {10, 20, 30, 40});
  Tensor c = add(a, b);
  ASSERT_EQ(c.shape(), (Shape{2, 4, 3}));
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 4; ++j)
      for (int k = 0; k < 3; ++k)
        EXPECT_EQ(c.data()[(i * 4 + j) * 3 + k], a.data()[i * 3 + k] + b.data()[j]);
  Tensor d = mul(Tensor::scalar(2.0f), a);
  EXPECT_EQ(d.to_vector(), (std::vector<float>{2, 4, 6, 8, 10, 12}));
  EXPECT_THROW(add(Tensor::zeros(Shape{3}), Tensor::zeros(Shape{4})), Error);
}

TEST(Elementwise, GeluIsExactErfForm) {
  // PyTorch's F.gelu (approximate='none') at a few points, to float precision.
  Tensor x = Tensor::from_vector(Shape{4}, {-1.0f, 0.0f, 0.5f, 2.0f});
  std::vector<float> y = gelu(x).to_vector();
  EXPECT_NEAR(y[0], -0.15865525f, 1e-6);
  EXPECT_NEAR(y[1], 0.0f, 1e-7);
  EXPECT_NEAR(y[2], 0.34573123f, 1e-6);
  EXPECT_NEAR(y[3], 1.95449974f, 1e-6);
  std::vector<float> q = quick_gelu(x).to_vector();
  EXPECT_NEAR(q[0], -1.0f / (1.0f + std::exp(1.702f)), 1e-6);
}

using BinaryFn = Tensor (*)(const Tensor&, const Tensor&);

TEST(ElementwiseGrad, BinaryOpsOverTailsAndBroadcasts) {
  const std::pair<const char*, BinaryFn> ops[] = {
      {"add", [](const Tensor& a, const Tensor& b) { return add(a, b); }},
      {"sub", [](const Tensor& a, const Tensor& b) { return sub(a, b); }},
      {"mul", [](const Tensor& a, const Tensor& b) { return mul(a, b); }},
      {"div", [](const Tensor& a, const Tensor& b) { return div(a, b); }},
  };
  // (a shape, b shape): equal shapes of tail sizes, and a broadcast on each axis of a 3-D shape.
  std::vector<std::pair<Shape, Shape>> cases;
  for (int64_t n : kTailSizes) cases.push_back({Shape{n}, Shape{n}});
  cases.push_back({Shape{3, 5, 17}, Shape{1, 5, 17}});
  cases.push_back({Shape{3, 5, 17}, Shape{3, 1, 17}});
  cases.push_back({Shape{3, 5, 17}, Shape{3, 5, 1}});
  cases.push_back({Shape{3, 5, 17}, Shape{17}});
  cases.push_back({Shape{1, 5, 1}, Shape{3, 1, 33}});
  cases.push_back({Shape{}, Shape{2, 3}});
  for (const auto& [name, fn] : ops)
    for (const auto& [sa, sb] : cases) {
      Tensor a = rand_input(sa, 11), b = uniform_input(sb, 12, 0.5f, 2.0f);  // b away from 0 for div
      EXPECT_TRUE(gradcheck([fn](const std::vector<Tensor>& in) { return fn(in[0], in[1]); }, {a, b}))
          << name << " " << sa << " x " << sb;
      // Swap the broadcasting side too.
      Tensor a2 = uniform_input(sb, 13, 0.5f, 2.0f), b2 = uniform_input(sa, 14, 0.5f, 2.0f);
      EXPECT_TRUE(gradcheck([fn](const std::vector<Tensor>& in) { return fn(in[0], in[1]); }, {a2, b2}))
          << name << " " << sb << " x " << sa;
    }
}

TEST(ElementwiseGrad, UnaryOpsOverTails) {
  struct Case {
    const char* name;
    Tensor (*fn)(const Tensor&);
    float lo, hi;  // input range: the op's domain, away from kinks
  };
  const Case cases[] = {
      {"neg", [](const Tensor& x) { return neg(x); }, -3, 3},
      {"exp", [](const Tensor& x) { return exp(x); }, -2, 2},
      {"log", [](const Tensor& x) { return log(x); }, 0.5f, 3},
      {"sqrt", [](const Tensor& x) { return sqrt(x); }, 0.5f, 3},
      {"rsqrt", [](const Tensor& x) { return rsqrt(x); }, 0.5f, 3},
      {"pow3", [](const Tensor& x) { return pow(x, 3.0f); }, -2, 2},
      {"pow1.5", [](const Tensor& x) { return pow(x, 1.5f); }, 0.5f, 2},
      {"sin", [](const Tensor& x) { return sin(x); }, -4, 4},
      {"cos", [](const Tensor& x) { return cos(x); }, -4, 4},
      {"tanh", [](const Tensor& x) { return tanh(x); }, -3, 3},
      {"sigmoid", [](const Tensor& x) { return sigmoid(x); }, -4, 4},
      {"silu", [](const Tensor& x) { return silu(x); }, -4, 4},
      {"gelu", [](const Tensor& x) { return gelu(x); }, -4, 4},
      {"quick_gelu", [](const Tensor& x) { return quick_gelu(x); }, -4, 4},
      {"add_scalar", [](const Tensor& x) { return add(x, 2.5f); }, -3, 3},
      {"mul_scalar", [](const Tensor& x) { return mul(x, -1.5f); }, -3, 3},
      {"rsub_scalar", [](const Tensor& x) { return rsub(2.0f, x); }, -3, 3},
      {"rdiv_scalar", [](const Tensor& x) { return rdiv(2.0f, x); }, 0.5f, 3},
  };
  for (const Case& c : cases)
    for (int64_t n : kTailSizes) {
      Tensor x = uniform_input(Shape{n}, 20 + n, c.lo, c.hi);
      EXPECT_TRUE(gradcheck([&c](const std::vector<Tensor>& in) { return c.fn(in[0]); }, {x})) << c.name << " n=" << n;
    }
}

// For kinked ops the inputs are kept at least 0.05 from the kink, far beyond eps = 1e-3.
Tensor away_from(const Shape& s, uint64_t seed, std::initializer_list<float> kinks) {
  Tensor x = uniform_input(s, seed, -2, 2);
  for (int64_t i = 0; i < x.numel(); ++i)
    for (float k : kinks)
      if (std::abs(x.data()[i] - k) < 0.05f) x.data()[i] = k + 0.1f;
  return x;
}

TEST(ElementwiseGrad, KinkedOps) {
  for (int64_t n : kTailSizes) {
    Tensor x = away_from(Shape{n}, 40 + n, {0.0f});
    EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return relu(in[0]); }, {x})) << n;
    Tensor y = away_from(Shape{n}, 50 + n, {-0.5f, 0.7f});
    EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return clamp(in[0], -0.5f, 0.7f); }, {y})) << n;
  }
}

TEST(ElementwiseGrad, WhereAndMaskMul) {
  Tensor cond = Tensor::empty(Shape{4, 1, 17});
  for (int64_t i = 0; i < cond.numel(); ++i) cond.data()[i] = (i % 3 == 0) ? 1.0f : 0.0f;
  Tensor a = rand_input(Shape{4, 3, 17}, 61), b = rand_input(Shape{3, 1}, 62);
  EXPECT_TRUE(gradcheck([cond](const std::vector<Tensor>& in) { return where(cond, in[0], in[1]); }, {a, b}));
  Tensor y = where(cond, a, b);
  EXPECT_EQ(y.data()[0], a.data()[0]);
  EXPECT_EQ(y.data()[1], b.data()[0]);
  Tensor mask = uniform_input(Shape{1, 3, 1}, 63, 0, 1, false);
  EXPECT_TRUE(gradcheck([mask](const std::vector<Tensor>& in) { return mask_mul(in[0], mask); }, {a}));
  // A mask that requires grad still gets none through mask_mul.
  Tensor trainable_mask = uniform_input(Shape{1, 3, 1}, 64, 0, 1, true);
  mask_mul(a, trainable_mask).backward(Tensor::ones(a.shape()));
  EXPECT_FALSE(trainable_mask.grad().defined());
}

TEST(ElementwiseGrad, NodeReuseAndResiduals) {
  for (int64_t n : kTailSizes) {
    Tensor x = rand_input(Shape{2, n}, 70 + n);
    // x * x: one node feeding both operands of the same op.
    EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return mul(in[0], in[0]); }, {x})) << n;
    // A residual used twice: h = tanh(x); y = h * sigmoid(h) + h.
    EXPECT_TRUE(gradcheck(
        [](const std::vector<Tensor>& in) {
          Tensor h = tanh(in[0]);
          return add(mul(h, sigmoid(h)), h);
        },
        {x}))
        << n;
  }
}

TEST(ElementwiseGrad, MixedFrozenAndTrainable) {
  Tensor w = rand_input(Shape{3, 17}, 80, /*trainable=*/false);
  Tensor x = rand_input(Shape{3, 17}, 81);
  Tensor b = rand_input(Shape{17}, 82);
  // gradcheck also asserts that the frozen w got no gradient.
  EXPECT_TRUE(gradcheck(
      [](const std::vector<Tensor>& in) { return gelu(add(mul(in[0], in[1]), in[2])); }, {w, x, b}));
  // Only frozen inputs: nothing is recorded.
  Tensor y = mul(w, w);
  EXPECT_FALSE(y.requires_grad());
  EXPECT_EQ(y.grad_fn(), nullptr);
}

TEST(ElementwiseGrad, BackwardOnlyComputesNeededGradients) {
  // The frozen operand of mul is never saved for a gradient it does not need: with a trainable
  // a and frozen b, the node keeps b (for d_a) but not a.
  Tensor a = rand_input(Shape{1000}, 90), b = rand_input(Shape{1000}, 91, false);
  const long before = a.impl_ptr().use_count();
  Tensor y = mul(a, b);
  EXPECT_EQ(a.impl_ptr().use_count(), before);  // a's data is not held by the node
  y.backward(Tensor::ones(y.shape()));
  EXPECT_TRUE(a.grad().defined());
  EXPECT_FALSE(b.grad().defined());
  EXPECT_EQ(a.grad().data()[5], b.data()[5]);
}

}  // namespace
}  // namespace pm
