// Tensor storage, views, the RNG and the tape engine itself (the ops have their own files).
#include <gtest/gtest.h>

#include <cstdint>
#include <set>

#include "support/gradcheck.h"
#include "tensor/autograd.h"
#include "tensor/parallel.h"
#include "tensor/random.h"
#include "tensor/ops.h"
#include "tensor/tensor.h"

namespace pm {
namespace {

TEST(Tensor, StorageIs64ByteAligned) {
  for (int64_t n : {1, 3, 17, 129}) {
    Tensor t = Tensor::zeros(Shape{n});
    EXPECT_EQ(reinterpret_cast<uintptr_t>(t.data()) % 64, 0u) << n;
  }
}

TEST(Tensor, ReshapeAndOuterNarrowAreViews) {
  Tensor t = Tensor::arange(24).reshape(Shape{2, 3, 4});
  Tensor r = t.reshape(Shape{6, 4});
  EXPECT_TRUE(r.shares_storage(t));
  Tensor n = t.narrow(0, 1, 1);
  EXPECT_TRUE(n.shares_storage(t));
  EXPECT_EQ(n.data()[0], 12.0f);
  Tensor inner = t.narrow(2, 1, 2);  // not contiguous in the parent: a copy
  EXPECT_FALSE(inner.shares_storage(t));
  EXPECT_EQ(inner.shape(), (Shape{2, 3, 2}));
  EXPECT_EQ(inner.data()[0], 1.0f);
  EXPECT_EQ(inner.data()[2], 5.0f);
}

TEST(Tensor, ShapeErrorsSayExpectedAndGot) {
  Tensor t = Tensor::zeros(Shape{2, 3});
  try {
    t.reshape(Shape{4, 2});
    FAIL() << "reshape should throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("[2, 3]"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("[4, 2]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(t.narrow(1, 2, 2), Error);
  EXPECT_THROW(t.narrow(2, 0, 1), Error);
  EXPECT_THROW(Tensor::from_vector(Shape{2}, {1.0f}), Error);
}

TEST(Shape, Broadcast) {
  EXPECT_EQ(broadcast_shapes(Shape{3, 1, 5}, Shape{4, 1}, "t"), (Shape{3, 4, 5}));
  EXPECT_EQ(broadcast_shapes(Shape{}, Shape{2, 2}, "t"), (Shape{2, 2}));
  EXPECT_THROW(broadcast_shapes(Shape{3}, Shape{4}, "t"), Error);
}

TEST(Random, PhiloxKnownAnswer) {
  // Random123's published known-answer vector for philox4x32-10 with counter 0 and key 0.
  auto w = philox4x32(0, 0, 0);
  EXPECT_EQ(w[0], 0x6627e8d5u);
  EXPECT_EQ(w[1], 0xe169c58du);
  EXPECT_EQ(w[2], 0xbc57ac4cu);
  EXPECT_EQ(w[3], 0x9b00dbd8u);
}

TEST(Random, DrawsAreThePhiloxWordsOfTheirCounters) {
  // The draws run 16 counters at a time with AVX-512 (and the scalar block for the rest): every
  // value must be the word of philox4x32 its index names, across a carry into the counter's
  // high 32 bits and at both ends of a range that is not a multiple of 16 counters.
  const uint64_t key = 0x0123456789abcdefull, offset = (uint64_t{1} << 32) - 21;
  const int64_t n = 4 * 97 + 3;
  for (int threads : {1, 2}) {
    set_num_threads(threads);
    Generator g(key);
    g.set_state(key, offset);
    std::vector<float> u(n), keep(n);
    g.uniform(u.data(), n);
    g.set_state(key, offset);
    g.bernoulli(keep.data(), n, 0.3f);
    for (int64_t i = 0; i < n; ++i) {
      const uint32_t w = philox4x32(offset + static_cast<uint64_t>(i / 4), 0, key)[i % 4];
      const float expected = static_cast<float>(w >> 8) * (1.0f / 16777216.0f);
      ASSERT_EQ(u[i], expected) << "value " << i << ", " << threads << " thread(s)";
      ASSERT_EQ(keep[i], expected < 0.3f ? 1.0f : 0.0f) << "value " << i;
    }
  }
}

TEST(Random, SameSeedSameBitsAnyThreadCount) {
  const int64_t n = 100003;
  std::vector<float> a(n), b(n);
  set_num_threads(1);
  Generator g1(42);
  g1.normal(a.data(), n);
  set_num_threads(2);
  Generator g2(42);
  g2.normal(b.data(), n);
  EXPECT_EQ(a, b);
  EXPECT_EQ(g1.offset(), g2.offset());
}

TEST(Random, NormalMomentsAndUniformRange) {
  const int64_t n = 200000;
  Generator g(7);
  std::vector<float> x(n);
  g.normal(x.data(), n);
  double mean = 0, var = 0;
  for (float v : x) mean += v;
  mean /= n;
  for (float v : x) var += (v - mean) * (v - mean);
  var /= n;
  // Standard errors: mean 1/sqrt(n) = 0.0022, variance sqrt(2/n) = 0.0032; allow 5 sigma.
  EXPECT_NEAR(mean, 0.0, 0.011);
  EXPECT_NEAR(var, 1.0, 0.016);
  g.uniform(x.data(), n);
  for (float v : x) ASSERT_TRUE(v >= 0.0f && v < 1.0f);
  // Successive draws differ.
  std::vector<float> y(n);
  g.uniform(y.data(), n);
  EXPECT_NE(x, y);
}

TEST(Autograd, NoGradRecordsNothing) {
  Tensor w = Tensor::ones(Shape{3}).set_requires_grad(true);
  {
    NoGradGuard guard;
    Tensor v = w.reshape(Shape{1, 3});
    EXPECT_FALSE(v.requires_grad());
    EXPECT_EQ(v.grad_fn(), nullptr);
  }
  Tensor v = w.reshape(Shape{1, 3});
  EXPECT_TRUE(v.requires_grad());
  EXPECT_NE(v.grad_fn(), nullptr);
}

TEST(Autograd, FrozenInputsGetNoEdgeAndNoGrad) {
  Tensor frozen = Tensor::ones(Shape{3});
  Tensor v = frozen.reshape(Shape{3, 1});
  EXPECT_FALSE(v.requires_grad());
  EXPECT_THROW(v.backward(Tensor::ones(Shape{3, 1})), Error);
}

TEST(Autograd, BackwardTwiceNeedsRetainGraph) {
  Tensor w = Tensor::ones(Shape{2}).set_requires_grad(true);
  Tensor y = w.clone().reshape(Shape{2, 1});
  y.backward(Tensor::ones(Shape{2, 1}), /*retain_graph=*/true);
  y.backward(Tensor::ones(Shape{2, 1}));
  EXPECT_EQ(w.grad().to_vector(), (std::vector<float>{2.0f, 2.0f}));  // accumulated
  EXPECT_THROW(y.backward(Tensor::ones(Shape{2, 1})), Error);
  w.zero_grad();
  EXPECT_EQ(w.grad().to_vector(), (std::vector<float>{0.0f, 0.0f}));
}

TEST(Autograd, GradIntoInstalledBuffer) {
  Tensor flat = Tensor::zeros(Shape{6});
  Tensor w = Tensor::ones(Shape{2, 2}).set_requires_grad(true);
  w.set_grad(flat.narrow(0, 2, 4).reshape(Shape{2, 2}));
  w.clone().backward(Tensor::full(Shape{2, 2}, 3.0f));
  EXPECT_EQ(flat.to_vector(), (std::vector<float>{0, 0, 3, 3, 3, 3}));
}

TEST(Autograd, DeepChainHasNoRecursionLimit) {
  Tensor w = Tensor::ones(Shape{1}).set_requires_grad(true);
  Tensor y = w;
  for (int i = 0; i < 200000; ++i) y = y.reshape(Shape{1});
  y.backward();
  EXPECT_EQ(w.grad().item(), 1.0f);
}

}  // namespace
}  // namespace pm

namespace pm {
namespace {

TEST(Tensor, LargeBuffersAreReusedFromTheCache) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "the cache is off under AddressSanitizer";
#endif
  release_cached_buffers();
  const float* first;
  {
    Tensor a = Tensor::zeros(Shape{1 << 20});  // 4 MiB
    first = a.data();
  }
  EXPECT_GE(cached_buffer_bytes(), size_t{4} << 20);
  Tensor b = Tensor::empty(Shape{1 << 20});
  EXPECT_EQ(b.data(), first);
  EXPECT_EQ(cached_buffer_bytes(), 0u);
  Tensor small = Tensor::zeros(Shape{100});  // small buffers bypass the cache
  EXPECT_EQ(cached_buffer_bytes(), 0u);
  release_cached_buffers();
}

}  // namespace
}  // namespace pm

namespace pm {
namespace {

TEST(CoreGrad, CloneReshapeNarrowViews) {
  for (int64_t n : {1, 3, 17, 33, 129}) {
    Tensor x = testing::rand_input(Shape{2, n}, n);
    EXPECT_TRUE(testing::gradcheck([](const std::vector<Tensor>& in) { return in[0].clone(); }, {x})) << n;
    EXPECT_TRUE(testing::gradcheck([n](const std::vector<Tensor>& in) { return in[0].reshape(Shape{n, 2}); }, {x})) << n;
    EXPECT_TRUE(testing::gradcheck([](const std::vector<Tensor>& in) { return in[0].narrow(0, 1, 1); }, {x})) << n;
    // A view used twice: both paths accumulate into the same leaf.
    EXPECT_TRUE(testing::gradcheck(
        [n](const std::vector<Tensor>& in) {
          Tensor v = in[0].reshape(Shape{2 * n});
          return concat({v, v.narrow(0, 0, n)}, 0);
        },
        {x}))
        << n;
  }
}

}  // namespace
}  // namespace pm
