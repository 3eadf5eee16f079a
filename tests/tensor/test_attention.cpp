// scaled_dot_product_attention: against a naive double-precision reference (with every mask and
// with dropout), fully masked rows, gradchecks (masks, causal, dropout, q = k = v, frozen mixes),
// 1-vs-2-thread bit equality, and shape errors.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "support/expect.h"
#include "support/gradcheck.h"
#include "tensor/ops/attention.h"
#include "tensor/parallel.h"
#include "tensor/random.h"

namespace pm {
namespace {

using testing::expect_error;

using testing::gradcheck;
using testing::GradcheckOptions;
using testing::rand_input;

constexpr float kInf = std::numeric_limits<float>::infinity();

// softmax(q kᵀ · scale + masks) (⊙ drop) v in double, one (b, h, i) row at a time. drop is the
// (B, H, Tq, Tk) keep mask already scaled by 1/(1-p), or empty.
std::vector<double> naive_attention(const Tensor& q, const Tensor& k, const Tensor& v, const AttentionOptions& o,
                                    const std::vector<float>& drop = {}) {
  const int64_t B = q.size(0), H = q.size(1), Tq = q.size(2), E = q.size(3), Tk = k.size(2), Ev = v.size(3);
  const double scale = o.scale != 0.0f ? o.scale : 1.0 / std::sqrt(static_cast<double>(E));
  std::vector<double> out(B * H * Tq * Ev, 0.0), s(Tk);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t h = 0; h < H; ++h)
      for (int64_t i = 0; i < Tq; ++i) {
        const int64_t bh = b * H + h;
        double m = -std::numeric_limits<double>::infinity();
        for (int64_t j = 0; j < Tk; ++j) {
          double acc = 0.0;
          for (int64_t e = 0; e < E; ++e) acc += static_cast<double>(q.data()[(bh * Tq + i) * E + e]) * k.data()[(bh * Tk + j) * E + e];
          acc *= scale;
          if (o.attn_mask.defined())
            acc += o.attn_mask.ndim() == 2 ? o.attn_mask.data()[i * Tk + j] : o.attn_mask.data()[(bh * Tq + i) * Tk + j];
          if (o.key_padding_mask.defined() && o.key_padding_mask.data()[b * Tk + j] != 0.0f) acc = -INFINITY;
          if (o.causal && j > i) acc = -INFINITY;
          s[j] = acc;
          m = std::max(m, acc);
        }
        if (std::isinf(m)) continue;  // fully masked: zeros
        double z = 0.0;
        for (int64_t j = 0; j < Tk; ++j) z += std::exp(s[j] - m);
        for (int64_t j = 0; j < Tk; ++j) {
          double p = std::exp(s[j] - m) / z;
          if (!drop.empty()) p *= drop[(bh * Tq + i) * Tk + j];
          for (int64_t e = 0; e < Ev; ++e) out[(bh * Tq + i) * Ev + e] += p * v.data()[(bh * Tk + j) * Ev + e];
        }
      }
  return out;
}

double max_abs_diff(const Tensor& got, const std::vector<double>& want) {
  double worst = 0.0;
  for (int64_t i = 0; i < got.numel(); ++i) worst = std::max(worst, std::abs(got.data()[i] - want[i]));
  return worst;
}

struct Dims {
  int64_t B, H, Tq, Tk, E, Ev;
};

// Tolerance against the double reference: scores sum E products in float (E <= 129, |q|,|k| ~ 1),
// then P v sums Tk products with P <= 1: ~1e-6 relative per step, so 2e-5 absolute on |O| ~ 1.
constexpr double kRefTol = 2e-5;

TEST(Attention, MatchesNaiveReferenceWithMasks) {
  const Dims shapes[] = {{1, 1, 1, 1, 1, 1}, {2, 3, 5, 17, 33, 3}, {1, 2, 33, 33, 17, 129}, {2, 1, 3, 129, 8, 5}};
  for (const Dims& d : shapes) {
    Tensor q = rand_input(Shape{d.B, d.H, d.Tq, d.E}, 1, false);
    Tensor k = rand_input(Shape{d.B, d.H, d.Tk, d.E}, 2, false);
    Tensor v = rand_input(Shape{d.B, d.H, d.Tk, d.Ev}, 3, false);
    for (int variant = 0; variant < 5; ++variant) {
      AttentionOptions o;
      if (variant == 1) o.attn_mask = rand_input(Shape{d.Tq, d.Tk}, 4, false);
      if (variant == 2) o.attn_mask = rand_input(Shape{d.B, d.H, d.Tq, d.Tk}, 5, false);
      if (variant == 3) {
        // Pad the last key of every batch but the first (never all keys: that case has its own test).
        o.key_padding_mask = Tensor::zeros(Shape{d.B, d.Tk});
        for (int64_t b = 1; b < d.B; ++b) o.key_padding_mask.data()[b * d.Tk + d.Tk - 1] = 1.0f;
        o.attn_mask = rand_input(Shape{d.Tq, d.Tk}, 6, false);
      }
      if (variant == 4) {
        o.causal = true;
        o.scale = 0.3f;
      }
      Tensor out = scaled_dot_product_attention(q, k, v, o);
      ASSERT_EQ(out.shape(), (Shape{d.B, d.H, d.Tq, d.Ev}));
      EXPECT_LT(max_abs_diff(out, naive_attention(q, k, v, o)), kRefTol) << "variant " << variant << " Tk " << d.Tk;
    }
  }
}

TEST(Attention, DropoutMatchesReferenceWithTheSameMask) {
  const Dims d{2, 2, 5, 17, 8, 3};
  Tensor q = rand_input(Shape{d.B, d.H, d.Tq, d.E}, 10, false);
  Tensor k = rand_input(Shape{d.B, d.H, d.Tk, d.E}, 11, false);
  Tensor v = rand_input(Shape{d.B, d.H, d.Tk, d.Ev}, 12, false);
  const float p = 0.25f;
  Generator gen(77);
  AttentionOptions o;
  o.dropout_p = p;
  o.gen = &gen;
  o.causal = true;
  Tensor out = scaled_dot_product_attention(q, k, v, o);
  // The op draws exactly one mask of B·H·Tq·Tk Bernoulli(1 - p) values.
  std::vector<float> drop(d.B * d.H * d.Tq * d.Tk);
  Generator replay(77);
  replay.bernoulli(drop.data(), static_cast<int64_t>(drop.size()), 1.0f - p);
  for (float& m : drop) m /= (1.0f - p);
  EXPECT_EQ(gen.offset(), replay.offset());
  EXPECT_LT(max_abs_diff(out, naive_attention(q, k, v, o, drop)), kRefTol);
}

TEST(Attention, FullyMaskedRowsGiveZerosNotNaN) {
  const Dims d{2, 2, 3, 5, 4, 3};
  Tensor q = rand_input(Shape{d.B, d.H, d.Tq, d.E}, 20);
  Tensor k = rand_input(Shape{d.B, d.H, d.Tk, d.E}, 21);
  Tensor v = rand_input(Shape{d.B, d.H, d.Tk, d.Ev}, 22);
  AttentionOptions o;
  o.key_padding_mask = Tensor::zeros(Shape{d.B, d.Tk});
  for (int64_t j = 0; j < d.Tk; ++j) o.key_padding_mask.data()[j] = 1.0f;  // batch 0: every key padded
  o.attn_mask = Tensor::zeros(Shape{d.Tq, d.Tk});
  for (int64_t j = 0; j < d.Tk; ++j) o.attn_mask.data()[1 * d.Tk + j] = -kInf;  // query 1: masked everywhere
  Tensor out = scaled_dot_product_attention(q, k, v, o);
  Tensor seed = rand_input(out.shape(), 23, false);
  out.backward(seed);
  for (int64_t b = 0; b < d.B; ++b)
    for (int64_t h = 0; h < d.H; ++h)
      for (int64_t i = 0; i < d.Tq; ++i)
        for (int64_t e = 0; e < d.Ev; ++e) {
          const float y = out.data()[((b * d.H + h) * d.Tq + i) * d.Ev + e];
          if (b == 0 || i == 1) EXPECT_EQ(y, 0.0f);
          else EXPECT_FALSE(std::isnan(y));
        }
  for (const Tensor* t : {&q, &k, &v})
    for (float g : t->grad().to_vector()) ASSERT_FALSE(std::isnan(g));
  // Batch 0 sees nothing, so none of its inputs get a gradient.
  for (int64_t i = 0; i < d.H * d.Tq * d.E; ++i) EXPECT_EQ(q.grad().data()[i], 0.0f);
  for (int64_t i = 0; i < d.H * d.Tk * d.Ev; ++i) EXPECT_EQ(v.grad().data()[i], 0.0f);
  EXPECT_LT(max_abs_diff(out, naive_attention(q, k, v, o)), kRefTol);
}

// Gradcheck tolerances: the defaults (atol 1e-3, rtol 1e-2). A k or v element moves up to Tq·Ev
// outputs of size ~1, so the float rounding in the central difference is ~sqrt(Tq·Ev) · 6e-8 / 2e-3
// ≈ 3e-4 at the largest shape here (Tq·Ev = 99); inputs are scaled by 0.5 to keep softmax away from
// saturation, where the O(eps²) truncation would grow.
const Dims kGradShapes[] = {{1, 1, 1, 1, 1, 1}, {1, 2, 3, 17, 3, 33}, {1, 1, 5, 33, 17, 3}, {1, 1, 2, 129, 4, 3}};

GradcheckOptions grad_opts() {
  GradcheckOptions o;
  o.max_checks = 400;  // evenly spaced subset per input keeps each check well under a second
  return o;
}

std::vector<Tensor> qkv(const Dims& d, uint64_t seed, bool tq = true, bool tk = true, bool tv = true) {
  return {rand_input(Shape{d.B, d.H, d.Tq, d.E}, seed, tq, 0.5f), rand_input(Shape{d.B, d.H, d.Tk, d.E}, seed + 1, tk, 0.5f),
          rand_input(Shape{d.B, d.H, d.Tk, d.Ev}, seed + 2, tv, 0.5f)};
}

TEST(Attention, GradcheckPlain) {
  for (const Dims& d : kGradShapes) {
    auto fn = [](const std::vector<Tensor>& in) { return scaled_dot_product_attention(in[0], in[1], in[2]); };
    EXPECT_TRUE(gradcheck(fn, qkv(d, 100), grad_opts())) << "Tk " << d.Tk;
  }
}

TEST(Attention, GradcheckMasksAndCausal) {
  for (const Dims& d : kGradShapes) {
    Tensor am = rand_input(Shape{d.Tq, d.Tk}, 110, false);
    Tensor am4 = rand_input(Shape{d.B, d.H, d.Tq, d.Tk}, 111, false);
    Tensor kpm = Tensor::zeros(Shape{d.B, d.Tk});
    if (d.Tk > 1) kpm.data()[d.Tk / 2] = 1.0f;
    for (int variant = 0; variant < 3; ++variant) {
      auto fn = [&, variant](const std::vector<Tensor>& in) {
        AttentionOptions o;
        o.attn_mask = variant == 1 ? am4 : am;
        if (variant != 1) o.key_padding_mask = kpm;
        o.causal = variant == 2;
        return scaled_dot_product_attention(in[0], in[1], in[2], o);
      };
      EXPECT_TRUE(gradcheck(fn, qkv(d, 120 + variant), grad_opts())) << "variant " << variant << " Tk " << d.Tk;
    }
  }
}

TEST(Attention, GradcheckDropout) {
  // A fresh generator with the same seed on every call: the same mask for the taped pass and for
  // every perturbed one, so the function is deterministic and its gradient is checkable.
  for (const Dims& d : kGradShapes) {
    auto fn = [](const std::vector<Tensor>& in) {
      Generator gen(4242);
      AttentionOptions o;
      o.dropout_p = 0.3f;
      o.gen = &gen;
      o.causal = true;
      return scaled_dot_product_attention(in[0], in[1], in[2], o);
    };
    EXPECT_TRUE(gradcheck(fn, qkv(d, 130), grad_opts())) << "Tk " << d.Tk;
  }
}

TEST(Attention, GradcheckSelfAttentionQEqualsKEqualsV) {
  for (int64_t T : {1, 3, 17, 33}) {
    Tensor x = rand_input(Shape{1, 2, T, 5}, 140 + T, true, 0.5f);
    auto fn = [](const std::vector<Tensor>& in) { return scaled_dot_product_attention(in[0], in[0], in[0]); };
    EXPECT_TRUE(gradcheck(fn, {x}, grad_opts())) << "T " << T;
  }
}

TEST(Attention, GradcheckFrozenAndTrainableMixes) {
  const Dims d{1, 2, 3, 17, 3, 33};
  auto fn = [](const std::vector<Tensor>& in) { return scaled_dot_product_attention(in[0], in[1], in[2]); };
  EXPECT_TRUE(gradcheck(fn, qkv(d, 150, true, false, false), grad_opts()));   // q only
  EXPECT_TRUE(gradcheck(fn, qkv(d, 153, false, true, false), grad_opts()));   // k only
  EXPECT_TRUE(gradcheck(fn, qkv(d, 156, false, false, true), grad_opts()));   // v only
  EXPECT_TRUE(gradcheck(fn, qkv(d, 159, false, true, true), grad_opts()));    // frozen q
}

// Inference (no graph, no dropout) runs one (batch, head) item's scores at a time per thread;
// with a graph the whole score tensor is kept for the backward. Both must give the same bits,
// with every mask, 1 and 2 threads, and an item count below the thread count (B·H = 1: the
// batched GEMM then cuts the single item among the threads).
TEST(Attention, InferenceGivesTheRecordedPathsBits) {
  const Dims shapes[] = {{1, 1, 197, 197, 64, 64}, {2, 3, 5, 17, 33, 3}, {2, 4, 67, 41, 16, 16}};
  for (const Dims& d : shapes)
    for (int variant = 0; variant < 4; ++variant)
      for (int threads : {1, 2}) {
        set_num_threads(threads);
        AttentionOptions o;
        if (variant == 1) o.attn_mask = rand_input(Shape{d.Tq, d.Tk}, 4, false);
        if (variant == 2) {
          o.key_padding_mask = Tensor::zeros(Shape{d.B, d.Tk});
          o.key_padding_mask.data()[d.Tk - 1] = 1.0f;
          o.attn_mask = rand_input(Shape{d.B, d.H, d.Tq, d.Tk}, 5, false);
        }
        if (variant == 3) o.causal = true;
        auto in = qkv(d, 170);
        const Tensor recorded = scaled_dot_product_attention(in[0], in[1], in[2], o);
        ASSERT_NE(recorded.grad_fn(), nullptr);
        NoGradGuard no_grad;
        const Tensor inferred = scaled_dot_product_attention(in[0], in[1], in[2], o);
        EXPECT_EQ(inferred.to_vector(), recorded.to_vector())
            << "B " << d.B << " H " << d.H << " Tq " << d.Tq << " variant " << variant << ", " << threads << " thread(s)";
      }
  set_num_threads(2);
}

TEST(Attention, SameBitsForOneAndTwoThreads) {
  const Dims d{2, 2, 67, 67, 33, 17};
  std::vector<float> out[2], dq[2], dk[2], dv[2];
  Tensor seed = rand_input(Shape{d.B, d.H, d.Tq, d.Ev}, 160, false);
  Tensor kpm = Tensor::zeros(Shape{d.B, d.Tk});
  kpm.data()[3] = 1.0f;
  for (int t = 0; t < 2; ++t) {
    set_num_threads(t + 1);
    auto in = qkv(d, 161);
    Generator gen(9);
    AttentionOptions o;
    o.dropout_p = 0.1f;
    o.gen = &gen;
    o.causal = true;
    o.key_padding_mask = kpm;
    Tensor y = scaled_dot_product_attention(in[0], in[1], in[2], o);
    y.backward(seed);
    out[t] = y.to_vector(), dq[t] = in[0].grad().to_vector(), dk[t] = in[1].grad().to_vector();
    dv[t] = in[2].grad().to_vector();
  }
  set_num_threads(2);
  EXPECT_EQ(out[0], out[1]);
  EXPECT_EQ(dq[0], dq[1]);
  EXPECT_EQ(dk[0], dk[1]);
  EXPECT_EQ(dv[0], dv[1]);
}


TEST(Attention, ShapeErrorsSayExpectedAndGot) {
  Tensor q = Tensor::zeros(Shape{2, 4, 5, 8}), k = Tensor::zeros(Shape{2, 4, 7, 8}), v = Tensor::zeros(Shape{2, 4, 7, 3});
  expect_error([&] { scaled_dot_product_attention(q.reshape(Shape{8, 5, 8}), k, v); }, {"q", "[B, H, Tq, E]", "[8, 5, 8]"});
  expect_error([&] { scaled_dot_product_attention(q, Tensor::zeros(Shape{2, 4, 7, 6}), v); },
                    {"k", "[2, 4, Tk, 8]", "[2, 4, 7, 6]"});
  expect_error([&] { scaled_dot_product_attention(q, k, Tensor::zeros(Shape{2, 4, 6, 3})); },
                    {"v", "[2, 4, 7, Ev]", "[2, 4, 6, 3]"});
  AttentionOptions o;
  o.attn_mask = Tensor::zeros(Shape{5, 6});
  expect_error([&] { scaled_dot_product_attention(q, k, v, o); }, {"attn_mask", "[5, 7]", "[2, 4, 5, 7]", "[5, 6]"});
  AttentionOptions o2;
  o2.key_padding_mask = Tensor::zeros(Shape{2, 5});
  expect_error([&] { scaled_dot_product_attention(q, k, v, o2); }, {"key_padding_mask", "[2, 7]", "[2, 5]"});
  AttentionOptions o3;
  o3.dropout_p = 0.1f;
  expect_error([&] { scaled_dot_product_attention(q, k, v, o3); }, {"Generator"});
  o3.dropout_p = 1.5f;
  expect_error([&] { scaled_dot_product_attention(q, k, v, o3); }, {"dropout_p", "1.5"});
}

}  // namespace
}  // namespace pm
