// linear and matmul (tensor/ops/matmul.h): values against naive loops in double on odd shapes, all
// four transpose combinations, gradients through the one gradcheck helper (with frozen inputs and
// aliasing), the bias kernels against their scalar references, and the errors users see.
//
// Gradcheck tolerance: both ops are linear in each input, so central differences have no
// truncation error at any eps. We use eps = 0.05 instead of 1e-3: the only error left is float32
// rounding of the outputs, divided by 2·eps, and a larger eps shrinks it 50x. atol/rtol stay at
// their defaults.
#include <gtest/gtest.h>

#include <cmath>

#include "support/expect.h"
#include "support/gradcheck.h"
#include "tensor/autograd.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/ops/elementwise.h"
#include "tensor/ops/matmul.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

using testing::expect_error;

using testing::gradcheck;
using testing::GradcheckOptions;
using testing::rand_input;

GradcheckOptions bilinear_opts() {
  GradcheckOptions o;
  o.eps = 0.05f;  // see the banner: exact differences for bilinear ops
  return o;
}


// Checks got against a double-precision reference, with a bound from the float32 error of a K-term
// dot product: |got - ref| <= 4 K u · sum|a_k b_k| (+ a floor), u = 2^-24.
struct NaiveResult {
  std::vector<double> value, magnitude;
};

void expect_close(const Tensor& got, const NaiveResult& ref, int64_t K, const std::string& what) {
  ASSERT_EQ(got.numel(), static_cast<int64_t>(ref.value.size())) << what;
  const double u = std::ldexp(1.0, -24);
  int bad = 0;
  for (int64_t i = 0; i < got.numel(); ++i) {
    const double tol = 4.0 * static_cast<double>(std::max<int64_t>(K, 1)) * u * ref.magnitude[i] + 1e-30;
    if (!(std::abs(got.data()[i] - ref.value[i]) <= tol) && bad++ < 5)
      ADD_FAILURE() << what << " element " << i << ": got " << got.data()[i] << ", expected " << ref.value[i];
  }
}

// y[n, o] = sum_i x[n, i] w[o, i] + b[o]
NaiveResult linear_naive(const Tensor& x, const Tensor& w, const Tensor& b) {
  const int64_t O = w.size(0), I = w.size(1), N = x.numel() / std::max<int64_t>(I, 1);
  NaiveResult r{std::vector<double>(N * O), std::vector<double>(N * O)};
  for (int64_t n = 0; n < N; ++n)
    for (int64_t o = 0; o < O; ++o) {
      double acc = b.defined() ? b.data()[o] : 0.0, mag = b.defined() ? std::abs(b.data()[o]) : 0.0;
      for (int64_t i = 0; i < I; ++i) {
        const double p = static_cast<double>(x.data()[n * I + i]) * w.data()[o * I + i];
        acc += p;
        mag += std::abs(p);
      }
      r.value[n * O + o] = acc;
      r.magnitude[n * O + o] = mag;
    }
  return r;
}

// c[z, m, n] = sum_k op(a)[z, m, k] op(b)[z, n, k]; b 2-D is shared by every z.
NaiveResult matmul_naive(const Tensor& a, const Tensor& b, bool ta, bool tb, int64_t batch, int64_t M, int64_t N,
                         int64_t K) {
  const bool shared = b.ndim() == 2 && a.ndim() > 2;
  NaiveResult r{std::vector<double>(batch * M * N), std::vector<double>(batch * M * N)};
  for (int64_t z = 0; z < batch; ++z) {
    const float* A = a.data() + z * M * K;
    const float* B = b.data() + (shared ? 0 : z * K * N);
    for (int64_t m = 0; m < M; ++m)
      for (int64_t n = 0; n < N; ++n) {
        double acc = 0.0, mag = 0.0;
        for (int64_t k = 0; k < K; ++k) {
          const double p = static_cast<double>(ta ? A[k * M + m] : A[m * K + k]) * (tb ? B[n * K + k] : B[k * N + n]);
          acc += p;
          mag += std::abs(p);
        }
        r.value[(z * M + m) * N + n] = acc;
        r.magnitude[(z * M + m) * N + n] = mag;
      }
  }
  return r;
}

// ---------------------------------------------------------------------------------------------
// The bias kernels

TEST(MatmulKernels, AddBiasAndColumnSumsMatchReferencesBitForBit) {
  Generator gen(1);
  for (int64_t rows : {1, 3, 17, 129})
    for (int64_t cols : {1, 3, 17, 33, 129}) {
      Tensor x = Tensor::randn(Shape{rows, cols}, gen), bias = Tensor::randn(Shape{cols}, gen);
      Tensor y1 = x.detach().clone(), y2 = x.detach().clone();
      kernels::add_bias(y1.data(), bias.data(), rows, cols);
      kernels::add_bias_ref(y2.data(), bias.data(), rows, cols);
      EXPECT_EQ(y1.to_vector(), y2.to_vector()) << rows << "x" << cols;
      std::vector<float> s1(cols), s2(cols);
      kernels::column_sums(x.data(), rows, cols, s1.data());
      kernels::column_sums_ref(x.data(), rows, cols, s2.data());
      EXPECT_EQ(s1, s2) << rows << "x" << cols;
      // And the reference is what it says: the sum of every row.
      double col0 = 0.0;
      for (int64_t r = 0; r < rows; ++r) col0 += x.data()[r * cols];
      EXPECT_NEAR(s2[0], col0, 1e-5 * rows);
    }
}

TEST(MatmulKernels, ColumnSumsSameBitsAnyThreadCount) {
  Generator gen(2);
  const int64_t rows = 4099, cols = 515;
  Tensor x = Tensor::randn(Shape{rows, cols}, gen);
  std::vector<float> ref(cols);
  kernels::column_sums_ref(x.data(), rows, cols, ref.data());
  const int restore = num_threads();
  for (int threads : {1, 2, 3}) {
    set_num_threads(threads);
    std::vector<float> got(cols);
    kernels::column_sums(x.data(), rows, cols, got.data());
    EXPECT_EQ(got, ref) << threads;
  }
  set_num_threads(restore);
}

// ---------------------------------------------------------------------------------------------
// linear

TEST(Linear, MatchesNaiveLoopOnOddShapes) {
  const int64_t sizes[] = {1, 3, 17, 33, 129};
  uint64_t seed = 10;
  for (int64_t N : sizes)
    for (int64_t I : sizes)
      for (int64_t O : {int64_t{1}, int64_t{17}, int64_t{129}}) {
        Tensor x = rand_input(Shape{N, I}, seed++, false), w = rand_input(Shape{O, I}, seed++, false);
        Tensor b = rand_input(Shape{O}, seed++, false);
        const std::string what = "N=" + std::to_string(N) + " I=" + std::to_string(I) + " O=" + std::to_string(O);
        expect_close(linear(x, w, b), linear_naive(x, w, b), I + 1, what + " with bias");
        expect_close(linear(x, w), linear_naive(x, w, Tensor()), I, what);
      }
}

TEST(Linear, LeadingDimsFlatten) {
  Tensor x = rand_input(Shape{2, 3, 17}, 20, false), w = rand_input(Shape{5, 17}, 21, false);
  Tensor b = rand_input(Shape{5}, 22, false);
  Tensor y = linear(x, w, b);
  EXPECT_EQ(y.shape(), (Shape{2, 3, 5}));
  expect_close(y, linear_naive(x, w, b), 18, "3-d input");
  // A hand-computed case: w = [[1, 2], [3, 4], [0, -1]], b = [1, 0, 0.5].
  Tensor x2 = Tensor::from_vector(Shape{2}, {1, -1});
  Tensor w2 = Tensor::from_vector(Shape{3, 2}, {1, 2, 3, 4, 0, -1});
  Tensor b2 = Tensor::from_vector(Shape{3}, {1, 0, 0.5f});
  EXPECT_EQ(linear(x2, w2, b2).to_vector(), (std::vector<float>{0, -1, 1.5f}));
}

TEST(Linear, EmptyShapes) {
  Tensor w = rand_input(Shape{4, 0}, 23, false), b = Tensor::from_vector(Shape{4}, {1, 2, 3, 4});
  EXPECT_EQ(linear(Tensor::zeros(Shape{2, 0}), w, b).to_vector(), (std::vector<float>{1, 2, 3, 4, 1, 2, 3, 4}));
  EXPECT_EQ(linear(Tensor::zeros(Shape{0, 3}), Tensor::zeros(Shape{4, 3})).shape(), (Shape{0, 4}));
  // Gradients of an empty batch are zeros, not garbage.
  Tensor w2 = rand_input(Shape{4, 3}, 24), b2 = rand_input(Shape{4}, 25);
  linear(Tensor::zeros(Shape{0, 3}), w2, b2).backward(Tensor::zeros(Shape{0, 4}));
  EXPECT_EQ(w2.grad().to_vector(), std::vector<float>(12, 0.0f));
  EXPECT_EQ(b2.grad().to_vector(), std::vector<float>(4, 0.0f));
}

TEST(Linear, GradcheckAllTrainable) {
  Tensor x = rand_input(Shape{3, 5, 17}, 30), w = rand_input(Shape{33, 17}, 31), b = rand_input(Shape{33}, 32);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return linear(in[0], in[1], in[2]); }, {x, w, b},
                        bilinear_opts()));
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return linear(in[0], in[1]); }, {x, w}, bilinear_opts()));
}

TEST(Linear, GradcheckFrozenWeightTrainableInput) {
  Tensor x = rand_input(Shape{17, 3}, 33), w = rand_input(Shape{129, 3}, 34, false), b = rand_input(Shape{129}, 35, false);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return linear(in[0], in[1], in[2]); }, {x, w, b},
                        bilinear_opts()));
}

TEST(Linear, GradcheckFrozenInputTrainableWeight) {
  Tensor x = rand_input(Shape{33, 17}, 36, false), w = rand_input(Shape{3, 17}, 37), b = rand_input(Shape{3}, 38);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return linear(in[0], in[1], in[2]); }, {x, w, b},
                        bilinear_opts()));
  // Only the bias trains.
  Tensor w_frozen = rand_input(Shape{3, 17}, 39, false);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return linear(in[0], in[1], in[2]); }, {x, w_frozen, b},
                        bilinear_opts()));
}

TEST(Linear, GradcheckInputIsAlsoTheWeight) {
  // linear(x, x) = x · xᵀ: both gradient paths land on one leaf.
  Tensor x = rand_input(Shape{17, 17}, 40);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return linear(in[0], in[0]); }, {x}, bilinear_opts()));
}

TEST(Linear, BiasGradientIsTheColumnSum) {
  Tensor x = Tensor::ones(Shape{4, 2}), w = Tensor::ones(Shape{3, 2});
  Tensor b = Tensor::zeros(Shape{3}).set_requires_grad(true);
  linear(x, w, b).backward(Tensor::arange(12).reshape(Shape{4, 3}));
  EXPECT_EQ(b.grad().to_vector(), (std::vector<float>{0 + 3 + 6 + 9, 1 + 4 + 7 + 10, 2 + 5 + 8 + 11}));
}

// linear with an activation: inside a PrecisionScope (pre-packed weights) and without autograd the
// activation runs in the GEMM's epilogue, with the bits of the two ops in the same scope; outside
// a scope, and with autograd, it is the two ops (gradients checked like any composition).
TEST(Linear, FusedActivationGivesTheTwoOpsBits) {
  const Tensor x = rand_input(Shape{3, 67, 129}, 50, false), w = rand_input(Shape{263, 129}, 51, false),
               b = rand_input(Shape{263}, 52, false);
  const std::vector<std::pair<LinearActivation, Tensor (*)(const Tensor&)>> acts = {
      {LinearActivation::gelu, gelu}, {LinearActivation::quick_gelu, quick_gelu}, {LinearActivation::relu, relu}};
  std::vector<Precision> precisions = {Precision::kFp32};
  if (kernels::bf16_supported()) precisions.push_back(Precision::kBf16);
  for (const auto& [act, op] : acts) {
    for (const Precision p : precisions) {
      const PrecisionScope scope(p);
      EXPECT_EQ(linear(x, w, b, act).to_vector(), op(linear(x, w, b)).to_vector()) << precision_name(p);
      EXPECT_EQ(linear(x, w, Tensor(), act).to_vector(), op(linear(x, w)).to_vector()) << precision_name(p) << ", no bias";
    }
  }
  // bf16 really ran in the bf16 scope (else the comparison above says nothing about its epilogue).
  if (kernels::bf16_supported()) {
    const Tensor fp32 = linear(x, w, b, LinearActivation::gelu);
    const PrecisionScope scope(Precision::kBf16);
    EXPECT_NE(linear(x, w, b, LinearActivation::gelu).to_vector(), fp32.to_vector());
  }
}

// bf16 training (TrainPrecisionScope): the forward, d_x and d_w on the bf16 kernel, against the
// reference that rounds the same operands and sums in double (tolerance as in test_gemm_bf16.cpp:
// fp32 accumulation over K terms, 1e-5 of Σ|a·b| plus |bias|); d_b the fp32 bits.
TEST(Linear, Bf16TrainingRunsTheForwardAndBothGradientProductsInBf16) {
  if (!kernels::bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  const int64_t R = 3 * 67, I = 129, O = 263;
  Tensor x = rand_input(Shape{3, 67, I}, 60), w = rand_input(Shape{O, I}, 61), b = rand_input(Shape{O}, 62);
  const Tensor r = rand_input(Shape{3, 67, O}, 63, false);
  auto run = [&](Precision p) {
    const TrainPrecisionScope scope(p);
    EXPECT_EQ(train_precision(), p);
    x.zero_grad(), w.zero_grad(), b.zero_grad();
    const Tensor y = linear(x, w, b);
    y.backward(r);
    return std::vector<std::vector<float>>{y.to_vector(), x.grad().to_vector(), w.grad().to_vector(),
                                           b.grad().to_vector()};
  };
  const auto f32 = run(Precision::kFp32), b16 = run(Precision::kBf16);
  EXPECT_EQ(train_precision(), Precision::kFp32);  // the scope restored the default
  auto rnd = [](float v) { return static_cast<double>(kernels::from_bf16(kernels::to_bf16(v))); };
  const float *xs = x.data(), *ws = w.data(), *bs = b.data(), *rs = r.data();
  for (int64_t i = 0; i < R; ++i)
    for (int64_t o = 0; o < O; ++o) {
      double s = 0, mag = std::abs(bs[o]);
      for (int64_t k = 0; k < I; ++k) s += rnd(xs[i * I + k]) * rnd(ws[o * I + k]), mag += std::abs(xs[i * I + k] * ws[o * I + k]);
      ASSERT_NEAR(b16[0][i * O + o], s + bs[o], 1e-5 * mag) << "y row " << i << " col " << o;
    }
  for (int64_t i = 0; i < R; ++i)
    for (int64_t k = 0; k < I; ++k) {
      double s = 0, mag = 0;
      for (int64_t o = 0; o < O; ++o) s += rnd(rs[i * O + o]) * rnd(ws[o * I + k]), mag += std::abs(rs[i * O + o] * ws[o * I + k]);
      ASSERT_NEAR(b16[1][i * I + k], s, 1e-5 * mag) << "d_x row " << i << " col " << k;
    }
  for (int64_t o = 0; o < O; ++o)
    for (int64_t k = 0; k < I; ++k) {
      double s = 0, mag = 0;
      for (int64_t i = 0; i < R; ++i) s += rnd(rs[i * O + o]) * rnd(xs[i * I + k]), mag += std::abs(rs[i * O + o] * xs[i * I + k]);
      ASSERT_NEAR(b16[2][o * I + k], s, 1e-5 * mag) << "d_w row " << o << " col " << k;
    }
  EXPECT_NE(b16[0], f32[0]);  // bf16 really ran
  EXPECT_NE(b16[1], f32[1]);
  EXPECT_NE(b16[2], f32[2]);
  EXPECT_EQ(b16[3], f32[3]);  // d_b: fp32 column sums, the same bits
  // A weight under 16 wide stays fp32 (the canon head), and so does a forward without a graph.
  const Tensor w_small = rand_input(Shape{4, I}, 64);
  const TrainPrecisionScope scope(Precision::kBf16);
  EXPECT_EQ(linear(x, w_small).to_vector(), [&] {
    const TrainPrecisionScope fp32(Precision::kFp32);
    return linear(x, w_small).to_vector();
  }());
  NoGradGuard no_grad;
  const Tensor y_eval = linear(x, w, b);
  const TrainPrecisionScope fp32(Precision::kFp32);
  EXPECT_EQ(y_eval.to_vector(), linear(x, w, b).to_vector());
}

TEST(Linear, GradcheckWithActivation) {
  Tensor x = rand_input(Shape{3, 5, 17}, 53), w = rand_input(Shape{33, 17}, 54), b = rand_input(Shape{33}, 55);
  for (const LinearActivation act : {LinearActivation::gelu, LinearActivation::quick_gelu, LinearActivation::relu})
    EXPECT_TRUE(gradcheck([act](const std::vector<Tensor>& in) { return linear(in[0], in[1], in[2], act); }, {x, w, b}));
  // Inside a scope autograd still takes the two ops (a scope's packs assume fixed weights, so a
  // gradcheck, which perturbs them, can't run there): the gradients are the two ops' bits.
  const PrecisionScope scope;
  auto grads = [&](bool fused) {
    x.zero_grad(), w.zero_grad(), b.zero_grad();
    (fused ? linear(x, w, b, LinearActivation::gelu) : gelu(linear(x, w, b))).backward(Tensor::ones(Shape{3, 5, 33}));
    return std::vector<std::vector<float>>{x.grad().to_vector(), w.grad().to_vector(), b.grad().to_vector()};
  };
  EXPECT_EQ(grads(true), grads(false));
}

TEST(Linear, Errors) {
  Tensor x = Tensor::zeros(Shape{2, 3});
  expect_error([&] { linear(x, Tensor::zeros(Shape{4, 5})); }, {"(..., 5)", "got [2, 3]"});
  expect_error([&] { linear(x, Tensor::zeros(Shape{3})); }, {"(out, in)", "got shape [3]"});
  expect_error([&] { linear(x, Tensor::zeros(Shape{4, 3}), Tensor::zeros(Shape{3})); }, {"bias of shape [4]", "got [3]"});
}

// ---------------------------------------------------------------------------------------------
// matmul

// a and b shapes for op(a) (M, K) and op(b) (K, N) under the transposes.
Shape a_shape_for(std::vector<int64_t> batch, int64_t M, int64_t K, bool ta) {
  batch.push_back(ta ? K : M);
  batch.push_back(ta ? M : K);
  return Shape(batch);
}
Shape b_shape_for(std::vector<int64_t> batch, int64_t K, int64_t N, bool tb) {
  batch.push_back(tb ? N : K);
  batch.push_back(tb ? K : N);
  return Shape(batch);
}

TEST(Matmul, MatchesNaiveLoopAllTransposes) {
  const int64_t sizes[] = {1, 3, 17, 33, 129};
  uint64_t seed = 50;
  for (bool ta : {false, true})
    for (bool tb : {false, true})
      for (int64_t M : sizes)
        for (int64_t K : {int64_t{1}, int64_t{17}, int64_t{129}})
          for (int64_t N : {int64_t{3}, int64_t{33}}) {
            const std::string what = std::string("ta=") + (ta ? "1" : "0") + " tb=" + (tb ? "1" : "0") +
                                     " M=" + std::to_string(M) + " K=" + std::to_string(K) + " N=" + std::to_string(N);
            // 2-d, batched with equal batch dims, and batched with a shared 2-d b.
            Tensor a2 = rand_input(a_shape_for({}, M, K, ta), seed++, false);
            Tensor b2 = rand_input(b_shape_for({}, K, N, tb), seed++, false);
            expect_close(matmul(a2, b2, ta, tb), matmul_naive(a2, b2, ta, tb, 1, M, N, K), K, what + " 2-d");
            Tensor a3 = rand_input(a_shape_for({2, 3}, M, K, ta), seed++, false);
            Tensor b3 = rand_input(b_shape_for({2, 3}, K, N, tb), seed++, false);
            Tensor c3 = matmul(a3, b3, ta, tb);
            EXPECT_EQ(c3.shape(), (Shape{2, 3, M, N}));
            expect_close(c3, matmul_naive(a3, b3, ta, tb, 6, M, N, K), K, what + " batched");
            expect_close(matmul(a3, b2, ta, tb), matmul_naive(a3, b2, ta, tb, 6, M, N, K), K, what + " shared b");
          }
}

TEST(Matmul, HandComputed) {
  Tensor a = Tensor::from_vector(Shape{2, 3}, {1, 2, 3, 4, 5, 6});
  Tensor b = Tensor::from_vector(Shape{3, 2}, {1, 0, 0, 1, 1, 1});
  EXPECT_EQ(matmul(a, b).to_vector(), (std::vector<float>{4, 5, 10, 11}));
  // aᵀ · a (3, 3) and a · aᵀ (2, 2)
  EXPECT_EQ(matmul(a, a, true, false).to_vector(), (std::vector<float>{17, 22, 27, 22, 29, 36, 27, 36, 45}));
  EXPECT_EQ(matmul(a, a, false, true).to_vector(), (std::vector<float>{14, 32, 32, 77}));
  // K = 0: an empty sum.
  EXPECT_EQ(matmul(Tensor::zeros(Shape{2, 0}), Tensor::zeros(Shape{0, 3})).to_vector(), std::vector<float>(6, 0.0f));
}

struct MatmulCase {
  std::vector<int64_t> a_batch, b_batch;  // b_batch empty: b is 2-d
  int64_t M, K, N;
};

TEST(Matmul, GradcheckAllTransposes) {
  const std::vector<MatmulCase> cases = {
      {{}, {}, 3, 17, 5},             // 2-d
      {{2}, {2}, 3, 5, 17},           // batched
      {{2, 3}, {}, 5, 3, 17},         // shared b, batch folded (or looped under trans_a)
      {{3}, {}, 1, 17, 3},
  };
  uint64_t seed = 60;
  for (const MatmulCase& c : cases)
    for (bool ta : {false, true})
      for (bool tb : {false, true}) {
        Tensor a = rand_input(a_shape_for(c.a_batch, c.M, c.K, ta), seed++);
        Tensor b = rand_input(b_shape_for(c.b_batch, c.K, c.N, tb), seed++);
        EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return matmul(in[0], in[1], ta, tb); }, {a, b},
                              bilinear_opts()))
            << "ta=" << ta << " tb=" << tb << " a " << a.shape() << " b " << b.shape();
      }
}

TEST(Matmul, GradcheckFrozenSides) {
  for (bool ta : {false, true})
    for (bool tb : {false, true}) {
      Tensor a = rand_input(a_shape_for({2}, 3, 17, ta), 70, /*trainable=*/true);
      Tensor b = rand_input(b_shape_for({}, 17, 5, tb), 71, /*trainable=*/false);
      EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return matmul(in[0], in[1], ta, tb); }, {a, b},
                            bilinear_opts()));
      Tensor a2 = rand_input(a_shape_for({2}, 3, 17, ta), 72, false);
      Tensor b2 = rand_input(b_shape_for({}, 17, 5, tb), 73, true);
      EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return matmul(in[0], in[1], ta, tb); }, {a2, b2},
                            bilinear_opts()));
    }
}

TEST(Matmul, GradcheckSelfProduct) {
  // matmul(x, x) under every transpose: one leaf on both sides.
  Tensor x = rand_input(Shape{2, 17, 17}, 80);
  for (bool ta : {false, true})
    for (bool tb : {false, true})
      EXPECT_TRUE(gradcheck([&](const std::vector<Tensor>& in) { return matmul(in[0], in[0], ta, tb); }, {x},
                            bilinear_opts()))
          << "ta=" << ta << " tb=" << tb;
  // A reused result: (x · x) · x.
  Tensor y = rand_input(Shape{3, 3}, 81);
  EXPECT_TRUE(gradcheck([](const std::vector<Tensor>& in) { return matmul(matmul(in[0], in[0]), in[0]); }, {y},
                        bilinear_opts()));
}

TEST(Matmul, Errors) {
  Tensor a = Tensor::zeros(Shape{2, 3, 4});
  expect_error([&] { matmul(a, Tensor::zeros(Shape{5, 6})); }, {"K = 4", "got b [5, 6]", "K = 5"});
  expect_error([&] { matmul(a, Tensor::zeros(Shape{3, 4, 6})); }, {"batch dims", "[2, 3, 4]", "got [3, 4, 6]"});
  expect_error([&] { matmul(Tensor::zeros(Shape{3, 4}), Tensor::zeros(Shape{2, 4, 6})); }, {"batch dims", "got [2, 4, 6]"});
  expect_error([&] { matmul(Tensor::zeros(Shape{4}), Tensor::zeros(Shape{4, 6})); }, {"at least 2 dims", "got shape [4]"});
  // The transposed K is checked too: aᵀ is (4, 3), so b needs 3 rows.
  expect_error([&] { matmul(a, Tensor::zeros(Shape{4, 6}), true, false); }, {"K = 3", "K = 4"});
}

}  // namespace
}  // namespace pm
