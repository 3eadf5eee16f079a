// Reductions: kernels against references, values, keepdim, and gradient checks.
#include <gtest/gtest.h>

#include "support/gradcheck.h"
#include "tensor/kernels/reduce.h"
#include "tensor/ops.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

using testing::gradcheck;
using testing::max_rel_diff;
using testing::rand_input;

// A trainable tensor holding a shuffled 0.01 * (0, 1, ..., n-1) - offset: no two values closer than 0.01.
Tensor distinct_values(const Shape& s, uint64_t seed) {
  const int64_t n = s.numel();
  std::vector<float> v(n);
  for (int64_t i = 0; i < n; ++i) v[i] = 0.01f * static_cast<float>(i) - 0.005f * static_cast<float>(n);
  Generator g(seed);
  for (int64_t i = n - 1; i > 0; --i) std::swap(v[i], v[g.next_u64() % static_cast<uint64_t>(i + 1)]);
  return Tensor::from_vector(s, v).set_requires_grad(true);
}

TEST(ReduceKernels, SumAxisMatchesReference) {
  for (int64_t outer : {1, 3}) {
    for (int64_t r : {1, 3, 17, 33, 129, 1000}) {
      for (int64_t inner : {1, 3, 17, 33}) {
        Tensor x = rand_input(Shape{outer, r, inner}, r * inner + outer, false);
        std::vector<float> y(outer * inner), ref(outer * inner);
        kernels::sum_axis(x.data(), y.data(), outer, r, inner);
        kernels::sum_axis_ref(x.data(), ref.data(), outer, r, inner);
        // float accumulation of r terms of unit size against a double reference: error grows like
        // sqrt(r)·eps·sqrt(r) relative to the sum's typical size sqrt(r); 1e-5 absolute per sqrt(r).
        for (int64_t i = 0; i < outer * inner; ++i)
          EXPECT_NEAR(y[i], ref[i], 1e-5 * std::sqrt(static_cast<double>(r)) + 1e-6) << outer << " " << r << " " << inner;
      }
    }
  }
}

TEST(ReduceKernels, SumIsThreadCountIndependent) {
  Tensor x = rand_input(Shape{64, 197, 263}, 5, false);
  set_num_threads(1);
  Tensor a = sum(x, {1}), c = sum(x, {2}), e = sum(x);
  set_num_threads(2);
  Tensor b = sum(x, {1}), d = sum(x, {2}), f = sum(x);
  EXPECT_EQ(a.to_vector(), b.to_vector());
  EXPECT_EQ(c.to_vector(), d.to_vector());
  EXPECT_EQ(e.item(), f.item());
}

TEST(Reduce, ValuesAndShapes) {
  Tensor x = Tensor::arange(24).reshape(Shape{2, 3, 4});
  EXPECT_EQ(sum(x).item(), 276.0f);
  EXPECT_EQ(sum(x).shape(), Shape{});
  Tensor s1 = sum(x, {1});
  EXPECT_EQ(s1.shape(), (Shape{2, 4}));
  EXPECT_EQ(s1.data()[0], 0.0f + 4 + 8);
  Tensor s02 = sum(x, {0, -1}, true);
  EXPECT_EQ(s02.shape(), (Shape{1, 3, 1}));
  EXPECT_EQ(s02.data()[1], (4 + 5 + 6 + 7) + (16 + 17 + 18 + 19.0f));
  EXPECT_FLOAT_EQ(mean(x).item(), 11.5f);
  EXPECT_FLOAT_EQ(mean(x, {2}).data()[0], 1.5f);
  Tensor m = max(x, 1);
  EXPECT_EQ(m.shape(), (Shape{2, 4}));
  EXPECT_EQ(m.data()[0], 8.0f);
  IndexTensor am = argmax(x, 1, true);
  EXPECT_EQ(am.shape, (Shape{2, 1, 4}));
  EXPECT_EQ(am.values[0], 2);
  EXPECT_THROW(sum(x, {3}), Error);
  EXPECT_THROW(sum(x, {1, 1}), Error);
}

TEST(Reduce, MaxTiesGoToFirst) {
  Tensor x = Tensor::from_vector(Shape{1, 4}, {1, 3, 3, 2}).set_requires_grad(true);
  Tensor m = max(x, 1);
  m.backward(Tensor::ones(m.shape()));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<float>{0, 1, 0, 0}));
}

TEST(ReduceGrad, SumMeanMaxOverTailsAndDims) {
  for (int64_t n : {1, 3, 17, 33, 129}) {
    Tensor x = rand_input(Shape{3, n, 5}, n);
    for (std::vector<int> dims : {std::vector<int>{}, {0}, {1}, {2}, {0, 2}, {1, 2}}) {
      for (bool keep : {false, true}) {
        EXPECT_TRUE(gradcheck([dims, keep](const std::vector<Tensor>& in) { return sum(in[0], dims, keep); }, {x}))
            << n << " keep " << keep;
        EXPECT_TRUE(gradcheck([dims, keep](const std::vector<Tensor>& in) { return mean(in[0], dims, keep); }, {x}))
            << n << " keep " << keep;
      }
    }
    // max: distinct values 0.01 apart (10 eps), shuffled, so no perturbation changes the argmax.
    Tensor xs = distinct_values(Shape{3, n, 5}, n);
    for (int dim : {0, 1, 2})
      EXPECT_TRUE(gradcheck([dim](const std::vector<Tensor>& in) { return max(in[0], dim, true); }, {xs})) << n;
  }
}

TEST(ReduceGrad, SumToAndBroadcastTo) {
  Tensor g = rand_input(Shape{4, 3, 17}, 1);
  for (Shape target : {Shape{3, 17}, Shape{3, 1}, Shape{1, 17}, Shape{4, 1, 17}, Shape{}, Shape{4, 3, 17}}) {
    EXPECT_TRUE(gradcheck([target](const std::vector<Tensor>& in) { return sum_to(in[0], target); }, {g})) << target;
  }
  Tensor x = rand_input(Shape{3, 1}, 2);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return broadcast_to(in[0], Shape{2, 3, 5}); }, {x}));
  EXPECT_THROW(sum_to(g, Shape{2, 17}), Error);
  EXPECT_THROW(broadcast_to(x, Shape{4, 2}), Error);
}

TEST(ReduceGrad, NodeReuse) {
  Tensor x = rand_input(Shape{5, 17}, 3);
  // (x - mean(x))^2 summed: x feeds two paths that meet again.
  EXPECT_TRUE(gradcheck(
      [](const std::vector<Tensor>& in) {
        Tensor c = sub(in[0], mean(in[0], {1}, true));
        return sum(mul(c, c), {1});
      },
      {x}));
}

}  // namespace
}  // namespace pm
