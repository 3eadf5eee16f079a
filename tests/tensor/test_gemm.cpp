// The packed GEMM (tensor/kernels/gemm.cpp) against its oracles: the double-accumulating naive
// loop (sgemm_ref) for accuracy, the scalar shadow (sgemm_blocked_ref) for exact bits, and itself
// at 1 vs 2 threads for determinism. Not here: the matmul/linear ops built on it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <vector>

#include "tensor/check.h"
#include "tensor/kernels/gemm.h"
#include "tensor/parallel.h"
#include "tensor/random.h"

namespace pm::kernels {
namespace {

// One GEMM case with its operands stored at the given leading dimensions.
struct Case {
  bool ta, tb;
  int64_t M, N, K;
  int64_t pad_a = 0, pad_b = 0, pad_c = 0;  // extra elements per row beyond the minimal stride
  float alpha = 1.0f, beta = 0.0f;

  int64_t lda() const { return (ta ? M : K) + pad_a; }
  int64_t ldb() const { return (tb ? K : N) + pad_b; }
  int64_t ldc() const { return N + pad_c; }
  int64_t a_rows() const { return ta ? K : M; }
  int64_t b_rows() const { return tb ? N : K; }
  std::string name() const {
    return "ta=" + std::to_string(ta) + " tb=" + std::to_string(tb) + " M=" + std::to_string(M) +
           " N=" + std::to_string(N) + " K=" + std::to_string(K) + " lda=" + std::to_string(lda()) +
           " ldb=" + std::to_string(ldb()) + " ldc=" + std::to_string(ldc()) + " alpha=" + std::to_string(alpha) +
           " beta=" + std::to_string(beta);
  }
};

struct Operands {
  std::vector<float> a, b, c;
};

Operands make_operands(const Case& t, uint64_t seed) {
  Operands o;
  o.a.resize(static_cast<size_t>(std::max<int64_t>(1, t.a_rows() * t.lda())));
  o.b.resize(static_cast<size_t>(std::max<int64_t>(1, t.b_rows() * t.ldb())));
  o.c.resize(static_cast<size_t>(std::max<int64_t>(1, t.M * t.ldc())));
  Generator g(seed);
  g.normal(o.a.data(), static_cast<int64_t>(o.a.size()));
  g.normal(o.b.data(), static_cast<int64_t>(o.b.size()));
  g.normal(o.c.data(), static_cast<int64_t>(o.c.size()));
  // beta == 0 promises C is never read: poison it so a read would show up as NaN.
  if (t.beta == 0.0f) std::fill(o.c.begin(), o.c.end(), std::numeric_limits<float>::quiet_NaN());
  return o;
}

// Checks got against the double-accumulated reference, element by element.
// Tolerance: a float32 dot product of K terms, accumulated by fma in order within K blocks and
// the blocks then summed onto C, has a worst-case error ≤ ~K·eps·Σ|a||b| (eps = 2^-24 ≈ 6e-8);
// with random-sign terms the errors behave like a random walk, ~sqrt(K)·eps·Σ|a||b|. We allow
// 4·sqrt(K+1)·eps relative to |alpha|·Σ|a_ik||b_kj| + |beta·c| (the scale the rounding acts on),
// plus a few ulps of that scale for the final alpha/beta roundings: far below any real bug (a
// wrong or missing term is O(|a||b|) ≈ 1/sqrt(K) of the scale, not O(eps)) yet loose enough for
// any summation order.
void expect_close_to_ref(const Case& t, const Operands& in, const std::vector<float>& got) {
  std::vector<float> want = in.c;
  sgemm_ref(t.ta, t.tb, t.M, t.N, t.K, t.alpha, in.a.data(), t.lda(), in.b.data(), t.ldb(), t.beta, want.data(),
            t.ldc());
  const double eps = std::numeric_limits<float>::epsilon() / 2;
  int64_t bad = 0;
  for (int64_t i = 0; i < t.M; ++i) {
    for (int64_t j = 0; j < t.N; ++j) {
      double scale = 0.0;
      for (int64_t k = 0; k < t.K; ++k) {
        const float a = t.ta ? in.a[k * t.lda() + i] : in.a[i * t.lda() + k];
        const float b = t.tb ? in.b[j * t.ldb() + k] : in.b[k * t.ldb() + j];
        scale += std::abs(static_cast<double>(a) * b);
      }
      scale = std::abs(t.alpha) * scale + (t.beta == 0.0f ? 0.0 : std::abs(t.beta * in.c[i * t.ldc() + j]));
      const double tol = (4.0 * std::sqrt(static_cast<double>(t.K + 1)) + 4.0) * eps * scale + 1e-30;
      const double g = got[i * t.ldc() + j], w = want[i * t.ldc() + j];
      if (!(std::abs(g - w) <= tol)) {
        if (++bad <= 5)
          ADD_FAILURE() << t.name() << ": C[" << i << "," << j << "] = " << g << ", want " << w << " (tol " << tol
                        << ")";
      }
    }
  }
  EXPECT_EQ(bad, 0) << t.name();
  // The padding between rows of C is not C: it must come back untouched.
  for (int64_t i = 0; i < t.M; ++i)
    for (int64_t j = t.N; j < t.ldc(); ++j)
      ASSERT_TRUE(std::memcmp(&got[i * t.ldc() + j], &in.c[i * t.ldc() + j], 4) == 0) << t.name() << " pad";
}

std::vector<float> run_sgemm(const Case& t, const Operands& in) {
  std::vector<float> c = in.c;
  sgemm(t.ta, t.tb, t.M, t.N, t.K, t.alpha, in.a.data(), t.lda(), in.b.data(), t.ldb(), t.beta, c.data(), t.ldc());
  return c;
}

bool same_bits(const std::vector<float>& x, const std::vector<float>& y) {
  return x.size() == y.size() && std::memcmp(x.data(), y.data(), x.size() * sizeof(float)) == 0;
}

class GemmTest : public ::testing::Test {
 protected:
  void SetUp() override { saved_threads_ = num_threads(); }
  void TearDown() override { set_num_threads(saved_threads_); }
  int saved_threads_ = 1;
};

TEST_F(GemmTest, SimdTailShapesAllTransposes) {
  // Sizes around the SIMD width and the register tile (MR ∈ {6, 12}, NR ∈ {8, 32}) and its edges.
  const int64_t sizes[] = {1, 3, 17, 33, 129};
  for (bool ta : {false, true})
    for (bool tb : {false, true})
      for (int64_t m : sizes)
        for (int64_t n : sizes)
          for (int64_t k : {int64_t{1}, int64_t{17}, int64_t{129}}) {
            const Case t{ta, tb, m, n, k};
            const Operands in = make_operands(t, 1000 + m * 7 + n * 13 + k);
            expect_close_to_ref(t, in, run_sgemm(t, in));
          }
}

TEST_F(GemmTest, RandomShapesStridesAlphaBeta) {
  Generator g(77);
  auto pick = [&](int64_t lo, int64_t hi) { return lo + static_cast<int64_t>(g.next_u64() % (hi - lo + 1)); };
  const float alphas[] = {1.0f, -0.5f, 2.0f, 0.75f};
  const float betas[] = {0.0f, 1.0f, -1.5f, 0.25f};
  for (int rep = 0; rep < 120; ++rep) {
    Case t{(g.next_u64() & 1) != 0, (g.next_u64() & 1) != 0, pick(1, 150), pick(1, 150), pick(1, 600)};
    t.pad_a = pick(0, 9) == 0 ? 0 : pick(1, 20);
    t.pad_b = pick(0, 9) == 0 ? 0 : pick(1, 20);
    t.pad_c = pick(0, 9) == 0 ? 0 : pick(1, 20);
    t.alpha = alphas[g.next_u64() % 4];
    t.beta = betas[g.next_u64() % 4];
    const Operands in = make_operands(t, 5000 + rep);
    expect_close_to_ref(t, in, run_sgemm(t, in));
  }
}

TEST_F(GemmTest, LargeShapesCrossEveryBlock) {
  // K > KC (several K blocks reach C in turn), M > MC, and N wide enough to split across threads.
  for (const Case& t : {Case{false, true, 394, 300, 700, 0, 0, 0, 1.0f, 0.0f},
                        Case{false, false, 700, 97, 515, 3, 5, 7, 0.5f, 1.0f},
                        Case{true, true, 130, 1100, 257, 0, 0, 0, 1.0f, -1.0f},
                        Case{true, false, 1301, 41, 64, 1, 1, 1, 1.0f, 0.0f}}) {
    const Operands in = make_operands(t, 9);
    expect_close_to_ref(t, in, run_sgemm(t, in));
  }
}

TEST_F(GemmTest, BetaZeroNeverReadsC) {
  // C full of NaN (make_operands poisons it) must come out finite and right.
  const Case t{false, true, 37, 45, 29, 0, 0, 3, 1.0f, 0.0f};
  const Operands in = make_operands(t, 3);
  const std::vector<float> got = run_sgemm(t, in);
  for (int64_t i = 0; i < t.M; ++i)
    for (int64_t j = 0; j < t.N; ++j) ASSERT_TRUE(std::isfinite(got[i * t.ldc() + j])) << i << "," << j;
  expect_close_to_ref(t, in, got);
}

TEST_F(GemmTest, EmptyDimensions) {
  // M or N == 0: nothing to write. K == 0: C = beta·C (an empty sum), and beta == 0 clears NaN.
  std::vector<float> a(16, 1.0f), b(16, 1.0f);
  std::vector<float> c(16, 3.0f);
  sgemm(false, false, 0, 4, 4, 1.0f, a.data(), 4, b.data(), 4, 0.0f, c.data(), 4);
  sgemm(false, false, 4, 0, 4, 1.0f, a.data(), 4, b.data(), 1, 0.0f, c.data(), 1);
  for (float v : c) EXPECT_EQ(v, 3.0f);
  sgemm(false, false, 4, 4, 0, 1.0f, a.data(), 1, b.data(), 4, 0.5f, c.data(), 4);
  for (float v : c) EXPECT_EQ(v, 1.5f);
  std::fill(c.begin(), c.end(), std::numeric_limits<float>::quiet_NaN());
  sgemm(true, true, 4, 4, 0, 1.0f, a.data(), 4, b.data(), 1, 0.0f, c.data(), 4);
  for (float v : c) EXPECT_EQ(v, 0.0f);
  // alpha == 0 also means no product: C = beta·C.
  std::fill(c.begin(), c.end(), 2.0f);
  sgemm(false, true, 4, 4, 4, 0.0f, a.data(), 4, b.data(), 4, -1.0f, c.data(), 4);
  for (float v : c) EXPECT_EQ(v, -2.0f);
}

TEST_F(GemmTest, OneByOne) {
  const float a = 3.0f, b = -2.0f;
  float c = 10.0f;
  sgemm(false, false, 1, 1, 1, 0.5f, &a, 1, &b, 1, 2.0f, &c, 1);
  EXPECT_EQ(c, 17.0f);  // 0.5·3·(−2) + 2·10
}

#if defined(__FMA__) || defined(__AVX512F__)
TEST_F(GemmTest, MatchesScalarShadowBitForBit) {
  // With hardware FMA the vector kernel and its scalar shadow do the same roundings.
  for (const Case& t : {Case{false, true, 29, 70, 600, 0, 0, 0, 1.0f, 0.0f},
                        Case{true, false, 13, 33, 257, 2, 0, 1, -0.5f, 0.25f},
                        Case{false, false, 100, 65, 3, 0, 0, 0, 2.0f, 1.0f}}) {
    const Operands in = make_operands(t, 21);
    std::vector<float> want = in.c;
    sgemm_blocked_ref(t.ta, t.tb, t.M, t.N, t.K, t.alpha, in.a.data(), t.lda(), in.b.data(), t.ldb(), t.beta,
                      want.data(), t.ldc());
    EXPECT_TRUE(same_bits(run_sgemm(t, in), want)) << t.name();
  }
}
#endif

TEST_F(GemmTest, SameBitsForOneAndTwoThreads) {
  for (const Case& t : {Case{false, true, 394, 1024, 512}, Case{false, false, 394, 1536, 512},
                        Case{false, true, 2053, 777, 300, 0, 0, 0, 1.0f, 0.0f},
                        Case{true, true, 33, 1029, 1025, 0, 0, 0, 0.5f, 1.0f},
                        Case{true, false, 197, 197, 128, 1, 2, 3, 1.0f, -0.5f},
                        Case{true, false, 1500, 40, 64, 0, 0, 0, 1.0f, 0.0f}}) {
    const Operands in = make_operands(t, 11);
    set_num_threads(1);
    const std::vector<float> one = run_sgemm(t, in);
    set_num_threads(2);
    const std::vector<float> two = run_sgemm(t, in);
    EXPECT_TRUE(same_bits(one, two)) << t.name();
    // And they are right, checked on the first rows (the full double reference is slow here).
    Case head = t;
    head.M = std::min<int64_t>(t.M, 40);
    if (t.ta) head.pad_a = t.lda() - head.M;  // same storage, fewer of its columns
    Operands part = in;
    part.c.resize(static_cast<size_t>(head.M * t.ldc()));
    const std::vector<float> got(two.begin(), two.begin() + head.M * t.ldc());
    expect_close_to_ref(head, part, got);
  }
}

// A weight packed once (PackedWeight) gives sgemm's bits exactly, on every edge, with 1 or 2
// threads, and products with it can be repeated (the pack is read, never consumed).
TEST_F(GemmTest, PackedWeightGivesSgemmsBits) {
  for (const Case& t : {Case{false, true, 394, 1024, 512}, Case{false, true, 1, 1, 1}, Case{false, true, 13, 33, 257},
                        Case{false, true, 197, 263, 512, 3, 0, 5, 1.0f, 0.0f}, Case{false, true, 2053, 777, 300},
                        Case{false, true, 40, 70, 31, 1, 0, 2, 1.0f, 1.0f}, Case{false, true, 25, 48, 1025, 0, 0, 0, 1.0f, -0.5f}}) {
    const Operands in = make_operands(t, 21);
    const std::vector<float> want = run_sgemm(t, in);
    const PackedWeight w(in.b.data(), t.N, t.K, t.ldb());
    for (int threads : {1, 2}) {
      set_num_threads(threads);
      for (int rep = 0; rep < 2; ++rep) {
        std::vector<float> got = in.c;
        sgemm_packed(t.M, in.a.data(), t.lda(), w, t.beta, got.data(), t.ldc());
        EXPECT_TRUE(same_bits(got, want)) << t.name() << " threads " << threads;
      }
    }
  }
  EXPECT_THROW(PackedWeight(nullptr, 0, 3, 3), Error);
}

// The fused epilogue (+ bias, then an activation) gives the bits of sgemm_packed followed by the
// separate passes (add_bias, unary) over C, on every edge (C's padding untouched), with K in one
// or several blocks, and with 1 or 2 threads.
TEST_F(GemmTest, FusedEpilogueGivesTheSeparatePassesBits) {
  for (const Case& t : {Case{false, true, 394, 1024, 512}, Case{false, true, 13, 33, 257},
                        Case{false, true, 197, 263, 512, 3, 0, 5, 1.0f, 0.0f}, Case{false, true, 2053, 777, 600},
                        Case{false, true, 25, 48, 1025, 0, 0, 3, 1.0f, -0.5f},
                        Case{false, true, 30, 700, 2048}}) {  // N in several column chunks (jc > 0)
    const Operands in = make_operands(t, 31);
    std::vector<float> bias(static_cast<size_t>(t.N));
    Generator g(5);
    g.normal(bias.data(), t.N);
    const PackedWeight w(in.b.data(), t.N, t.K, t.ldb());
    std::vector<float> plain = in.c;
    sgemm_packed(t.M, in.a.data(), t.lda(), w, t.beta, plain.data(), t.ldc());
    for (const GemmEpilogue ep : {GemmEpilogue{bias.data(), false}, GemmEpilogue{nullptr, true, Unary::gelu},
                                  GemmEpilogue{bias.data(), true, Unary::gelu}, GemmEpilogue{bias.data(), true, Unary::relu},
                                  GemmEpilogue{bias.data(), true, Unary::quick_gelu}}) {
      std::vector<float> want = plain;
      for (int64_t i = 0; i < t.M; ++i) {
        float* row = want.data() + i * t.ldc();
        if (ep.bias)
          for (int64_t j = 0; j < t.N; ++j) row[j] += bias[static_cast<size_t>(j)];
        if (ep.activate) unary(ep.act, row, row, t.N);
      }
      for (int threads : {1, 2}) {
        set_num_threads(threads);
        std::vector<float> got = in.c;
        sgemm_packed(t.M, in.a.data(), t.lda(), w, t.beta, got.data(), t.ldc(), &ep);
        EXPECT_TRUE(same_bits(got, want)) << t.name() << " threads " << threads << " bias " << (ep.bias != nullptr)
                                          << " activation " << (ep.activate ? unary_name(ep.act) : "none");
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Batched.

struct BatchCase {
  int64_t batch;
  Case t;
};

void check_batched(const BatchCase& bc, int threads) {
  const Case& t = bc.t;
  // Per-item strides larger than the matrices, so item boundaries are not contiguous.
  const int64_t sa = t.a_rows() * t.lda() + 5, sb = t.b_rows() * t.ldb() + 3, sc = t.M * t.ldc() + 7;
  std::vector<float> a(static_cast<size_t>(bc.batch * sa)), b(static_cast<size_t>(bc.batch * sb)),
      c(static_cast<size_t>(bc.batch * sc));
  Generator g(bc.batch * 31 + t.M);
  g.normal(a.data(), static_cast<int64_t>(a.size()));
  g.normal(b.data(), static_cast<int64_t>(b.size()));
  g.normal(c.data(), static_cast<int64_t>(c.size()));
  if (t.beta == 0.0f) std::fill(c.begin(), c.end(), std::numeric_limits<float>::quiet_NaN());
  std::vector<float> got = c;
  set_num_threads(threads);
  sgemm_batched(bc.batch, t.ta, t.tb, t.M, t.N, t.K, t.alpha, a.data(), t.lda(), sa, b.data(), t.ldb(), sb, t.beta,
                got.data(), t.ldc(), sc);
  std::vector<float> serial;
  for (int64_t i = 0; i < bc.batch; ++i) {
    Operands in;
    in.a.assign(a.begin() + i * sa, a.begin() + (i + 1) * sa);
    in.b.assign(b.begin() + i * sb, b.begin() + (i + 1) * sb);
    in.c.assign(c.begin() + i * sc, c.begin() + i * sc + t.M * t.ldc());
    const std::vector<float> item(got.begin() + i * sc, got.begin() + i * sc + t.M * t.ldc());
    expect_close_to_ref(t, in, item);
    // Batched and one-at-a-time sgemm give the same bits.
    EXPECT_TRUE(same_bits(item, run_sgemm(t, in))) << "batch item " << i << " " << t.name();
    // Nothing between items was touched.
    for (int64_t j = t.M * t.ldc(); j < sc; ++j)
      ASSERT_TRUE(std::memcmp(&got[i * sc + j], &c[i * sc + j], 4) == 0) << "gap after item " << i;
  }
}

TEST_F(GemmTest, BatchedMatchesReference) {
  for (int threads : {1, 2})
    for (const BatchCase& bc : {BatchCase{1, Case{false, true, 33, 40, 17}},
                                BatchCase{3, Case{false, true, 97, 97, 64, 0, 0, 0, 0.125f, 0.0f}},
                                BatchCase{8, Case{false, true, 197, 197, 128, 0, 0, 0, 0.088f, 0.0f}},
                                BatchCase{5, Case{false, false, 197, 128, 197, 0, 0, 1, 1.0f, 1.0f}},
                                BatchCase{4, Case{true, false, 17, 129, 33, 2, 1, 0, 1.0f, 0.0f}},
                                BatchCase{0, Case{false, false, 5, 5, 5}}})
      check_batched(bc, threads);
}

TEST_F(GemmTest, BatchedSameBitsForOneAndTwoThreads) {
  // Attention-shaped: batch·heads small GEMMs, including a batch that does not divide by 2.
  for (int64_t batch : {1, 7, 16}) {
    const int64_t M = 197, N = 197, K = 128;
    std::vector<float> q(static_cast<size_t>(batch * M * K)), k(static_cast<size_t>(batch * N * K));
    Generator g(batch);
    g.normal(q.data(), static_cast<int64_t>(q.size()));
    g.normal(k.data(), static_cast<int64_t>(k.size()));
    std::vector<float> one(static_cast<size_t>(batch * M * N)), two(one.size());
    set_num_threads(1);
    sgemm_batched(batch, false, true, M, N, K, 0.088f, q.data(), K, M * K, k.data(), K, N * K, 0.0f, one.data(), N,
                  M * N);
    set_num_threads(2);
    sgemm_batched(batch, false, true, M, N, K, 0.088f, q.data(), K, M * K, k.data(), K, N * K, 0.0f, two.data(), N,
                  M * N);
    EXPECT_TRUE(same_bits(one, two)) << "batch " << batch;
  }
}

TEST_F(GemmTest, RejectsBadLeadingDimensions) {
  std::vector<float> x(64);
  EXPECT_THROW(sgemm(false, false, 4, 4, 4, 1.0f, x.data(), 3, x.data(), 4, 0.0f, x.data(), 4), std::exception);
  EXPECT_THROW(sgemm(false, true, 4, 4, 4, 1.0f, x.data(), 4, x.data(), 3, 0.0f, x.data(), 4), std::exception);
  EXPECT_THROW(sgemm(false, false, 4, 4, 4, 1.0f, x.data(), 4, x.data(), 4, 0.0f, x.data(), 2), std::exception);
}

}  // namespace
}  // namespace pm::kernels
