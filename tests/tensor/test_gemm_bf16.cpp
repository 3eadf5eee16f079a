// The bf16 GEMM (tensor/kernels/gemm_bf16.cpp): bf16 rounding against its definition, and the
// kernel against the scalar reference that rounds the same operands and sums in double. Both
// compute exact bf16 products; they differ only by fp32 versus double accumulation, so the
// tolerance is K·2⁻²⁴·Σ|a·w| per element (bounded here by 1e-5 relative to the row's Σ|a·w|), plus
// the same share of |beta·c| and, where a bias is passed, of |bias[j]|: both add one fp32 rounding.
// Also: every edge (M, N not multiples of the tile, odd K, strides, beta), 1 vs 2 threads bit for
// bit, and the error of bf16 against fp32 (what the inference path gives away).
#include <gtest/gtest.h>

#include <cmath>
#include <iterator>
#include <tuple>
#include <vector>

#include "tensor/kernels/gemm.h"
#include "tensor/check.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/parallel.h"
#include "tensor/random.h"

namespace pm::kernels {
namespace {

std::vector<float> randn(int64_t n, uint64_t seed) {
  std::vector<float> v(static_cast<size_t>(n));
  Generator g(seed);
  g.normal(v.data(), n);
  return v;
}

TEST(Bf16, RoundsToNearestEven) {
  EXPECT_EQ(to_bf16(1.0f), 0x3F80);
  EXPECT_EQ(from_bf16(to_bf16(1.0f)), 1.0f);
  // 1 + 2⁻⁸ is halfway between 1 and 1 + 2⁻⁷: ties go to the even mantissa (1).
  EXPECT_EQ(from_bf16(to_bf16(1.0f + 0x1p-8f)), 1.0f);
  // 1 + 3·2⁻⁸ is halfway between 1 + 2⁻⁷ and 1 + 2⁻⁶: to the even one, 1 + 2⁻⁶.
  EXPECT_EQ(from_bf16(to_bf16(1.0f + 3 * 0x1p-8f)), 1.0f + 0x1p-6f);
  EXPECT_EQ(from_bf16(to_bf16(1.0f + 0x1p-8f + 0x1p-20f)), 1.0f + 0x1p-7f);  // above halfway: up
  EXPECT_EQ(from_bf16(to_bf16(-2.5f)), -2.5f);
  EXPECT_TRUE(std::isnan(from_bf16(to_bf16(NAN))));
  EXPECT_EQ(from_bf16(to_bf16(INFINITY)), INFINITY);
  // 8 significant bits: the rounding error is at most half a unit in the last place, 2⁻⁸ relative.
  for (float x : randn(1000, 1)) EXPECT_LE(std::abs(from_bf16(to_bf16(x)) - x), std::abs(x) * 0x1p-8f);
}

// The packed layout by its definition (gemm_bf16.h): panel p, pair kk, column j, half h.
std::vector<uint16_t> pack_ref(const std::vector<float>& S, int64_t N, int64_t K, int64_t ld, bool kn) {
  const int64_t np = (N + 63) / 64, k2 = (K + 1) / 2;
  std::vector<uint16_t> d(static_cast<size_t>(np * k2 * 128));
  for (int64_t p = 0; p < np; ++p)
    for (int64_t kk = 0; kk < k2; ++kk)
      for (int64_t j = 0; j < 64; ++j)
        for (int64_t h = 0; h < 2; ++h) {
          const int64_t col = p * 64 + j, k = 2 * kk + h;
          d[((p * k2 + kk) * 64 + j) * 2 + h] = col < N && k < K ? to_bf16(kn ? S[k * ld + col] : S[col * ld + k]) : 0;
        }
  return d;
}

TEST(GemmBf16, PacksBothLayoutsByteForByte) {
  // The vectorised packs (a weight N×K, and a K×N source: a linear layer's d_x = d_y·W) against
  // the definition: odd K, N across a cut panel, a row stride, and the values whose rounding is
  // special: ties both ways, a carry into the exponent, denormals (kept, as to_bf16 keeps them),
  // ±0, ±inf and NaN (quiet, sign kept).
  const float special[] = {1.0f + 0x1p-8f, 1.0f + 3 * 0x1p-8f, 0x1.fffffep127f, 0x1p-140f, -0x1p-133f, 0.0f, -0.0f,
                           INFINITY, -INFINITY, NAN, -NAN, 1.0f - 0x1p-25f};
  for (const auto& [N, K, pad] : {std::tuple<int64_t, int64_t, int64_t>{70, 33, 5}, {64, 2, 0}, {1, 1, 0}, {130, 512, 3}}) {
    for (const bool kn : {false, true}) {
      const int64_t ld = (kn ? N : K) + pad;
      std::vector<float> S = randn((kn ? K : N) * ld, 20);
      for (size_t i = 0; i < S.size(); i += 7) S[i] = special[(i / 7) % std::size(special)];
      for (int threads : {1, 2}) {
        set_num_threads(threads);
        const PackedBf16 pw(S.data(), N, K, ld, kn ? Bf16Source::kKN : Bf16Source::kNK);
        const std::vector<uint16_t> want = pack_ref(S, N, K, ld, kn);
        ASSERT_EQ(pw.bytes(), static_cast<int64_t>(want.size() * 2));
        for (size_t i = 0; i < want.size(); ++i)
          ASSERT_EQ(pw.data()[i], want[i]) << "N=" << N << " K=" << K << (kn ? " K×N" : " N×K") << " element " << i
                                           << ", " << threads << " thread(s)";
      }
    }
  }
}

struct Shape3 {
  int64_t M, N, K, pad;
  float beta;
};

TEST(GemmBf16, MatchesTheReferenceOnEveryEdge) {
  if (!bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  for (const Shape3 s : {Shape3{1, 1, 1, 0, 0}, Shape3{12, 32, 2, 0, 0}, Shape3{13, 33, 3, 0, 0},
                         Shape3{5, 263, 512, 3, 0}, Shape3{394, 1024, 512, 0, 0}, Shape3{25, 70, 31, 7, 0.5f},
                         Shape3{200, 48, 1024, 1, 1.0f}, Shape3{193, 130, 65, 0, -2.0f}}) {
    const int64_t lda = s.K + s.pad, ldc = s.N + s.pad;
    const std::vector<float> A = randn(s.M * lda, 2), W = randn(s.N * s.K, 3), C0 = randn(s.M * ldc, 4);
    std::vector<float> got = C0, want = C0;
    const PackedBf16 pw(W.data(), s.N, s.K, s.K);
    // Every other shape with a fused bias (the linear layers' epilogue).
    const std::vector<float> bias = randn(s.N, 10);
    const float* b = s.M % 2 ? bias.data() : nullptr;
    const GemmEpilogue ep{b};
    gemm_bf16(s.M, A.data(), lda, pw, s.beta, got.data(), ldc, &ep);
    gemm_bf16_ref(s.M, s.N, s.K, A.data(), lda, W.data(), s.K, s.beta, want.data(), ldc, b);
    for (int64_t i = 0; i < s.M; ++i) {
      double scale = 0;  // Σ|a·w| over the row's products, the size of the accumulated rounding
      for (int64_t k = 0; k < s.K; ++k) scale += std::abs(A[i * lda + k]) * 3.0;  // |w| ≲ 3 (normal draws)
      for (int64_t j = 0; j < ldc; ++j) {
        const float c0 = C0[i * ldc + j];
        if (j >= s.N) {
          ASSERT_EQ(got[i * ldc + j], c0) << "the padding of C is not written";
          continue;
        }
        const double slack = scale + std::abs(s.beta * c0) + (b ? std::abs(b[j]) : 0.0);
        ASSERT_NEAR(got[i * ldc + j], want[i * ldc + j], 1e-5 * slack + 1e-30)
            << "M=" << s.M << " N=" << s.N << " K=" << s.K << " at " << i << "," << j;
      }
    }
  }
}

// gemm_bf16_tn (a weight gradient d_w = d_yᵀ·x: A stored K×M, B a kKN pack) against the
// reference on the explicit transpose, and gemm_bf16 beside it, on shapes whose K runs in blocks
// (K > 2,048) and ones whose does not, with edges in M, N and K, a row stride, beta, and the same
// bits with 1 or 2 threads. Tolerance as above (fp32 accumulation, per block and across blocks).
TEST(GemmBf16, TransposedAAndLongKMatchTheReference) {
  if (!bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  for (const Shape3 s : {Shape3{70, 130, 2101, 3, 0}, Shape3{13, 64, 4100, 0, 0.5f}, Shape3{193, 33, 31, 5, -1.0f},
                         Shape3{1, 1, 1, 0, 0}}) {
    const int64_t lda = s.M + s.pad, ldc = s.N + s.pad;
    const std::vector<float> At = randn(s.K * lda, 30), X = randn(s.K * s.N, 31), C0 = randn(s.M * ldc, 32);
    std::vector<float> A(static_cast<size_t>(s.M * s.K)), Wt(static_cast<size_t>(s.N * s.K));  // the explicit transposes
    for (int64_t k = 0; k < s.K; ++k) {
      for (int64_t i = 0; i < s.M; ++i) A[i * s.K + k] = At[k * lda + i];
      for (int64_t j = 0; j < s.N; ++j) Wt[j * s.K + k] = X[k * s.N + j];
    }
    std::vector<float> want = C0;
    gemm_bf16_ref(s.M, s.N, s.K, A.data(), s.K, Wt.data(), s.K, s.beta, want.data(), ldc);
    const PackedBf16 px(X.data(), s.N, s.K, s.N, Bf16Source::kKN);
    std::vector<float> got[2];
    for (int threads : {1, 2}) {
      set_num_threads(threads);
      got[threads - 1] = C0;
      gemm_bf16_tn(s.M, At.data(), lda, px, s.beta, got[threads - 1].data(), ldc);
    }
    EXPECT_EQ(got[0], got[1]) << "M=" << s.M << " K=" << s.K;
    std::vector<float> plain = C0;  // gemm_bf16 on A itself: the same products
    gemm_bf16(s.M, A.data(), s.K, px, s.beta, plain.data(), ldc);
    for (int64_t i = 0; i < s.M; ++i) {
      double scale = 0;
      for (int64_t k = 0; k < s.K; ++k) scale += std::abs(A[i * s.K + k]) * 3.0;
      for (int64_t j = 0; j < ldc; ++j) {
        const float c0 = C0[i * ldc + j];
        if (j >= s.N) {
          ASSERT_EQ(got[1][i * ldc + j], c0) << "the padding of C is not written";
          continue;
        }
        const double tol = 1e-5 * (scale + std::abs(s.beta * c0)) + 1e-30;
        ASSERT_NEAR(got[1][i * ldc + j], want[i * ldc + j], tol) << "M=" << s.M << " K=" << s.K << " at " << i << "," << j;
        ASSERT_NEAR(plain[i * ldc + j], want[i * ldc + j], tol) << "gemm_bf16, M=" << s.M << " K=" << s.K;
      }
    }
  }
}

TEST(GemmBf16, SameBitsWithOneOrTwoThreads) {
  if (!bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  const int64_t M = 394, N = 1024, K = 512;
  const std::vector<float> A = randn(M * K, 5), W = randn(N * K, 6);
  const PackedBf16 pw(W.data(), N, K, K);
  std::vector<float> one(static_cast<size_t>(M * N)), two(one.size());
  const int saved = num_threads();
  set_num_threads(1);
  gemm_bf16(M, A.data(), K, pw, 0.0f, one.data(), N);
  set_num_threads(2);
  gemm_bf16(M, A.data(), K, pw, 0.0f, two.data(), N);
  set_num_threads(saved);
  EXPECT_EQ(one, two);
}

// The activation epilogue gives the bits of the bias-fused product followed by unary over C (the
// separate pass), on edge shapes, with 1 or 2 threads.
TEST(GemmBf16, ActivationEpilogueGivesTheSeparatePassBits) {
  if (!bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  const int saved = num_threads();
  for (const Shape3 s : {Shape3{394, 1024, 512, 0, 0}, Shape3{13, 33, 3, 2, 0}, Shape3{197, 70, 65, 5, 0.5f}}) {
    const int64_t lda = s.K + s.pad, ldc = s.N + s.pad;
    const std::vector<float> A = randn(s.M * lda, 7), W = randn(s.N * s.K, 8), C0 = randn(s.M * ldc, 9),
                             bias = randn(s.N, 11);
    const PackedBf16 pw(W.data(), s.N, s.K, s.K);
    for (const Unary act : {Unary::gelu, Unary::quick_gelu, Unary::relu}) {
      std::vector<float> want = C0;
      const GemmEpilogue with_bias{bias.data()};
      gemm_bf16(s.M, A.data(), lda, pw, s.beta, want.data(), ldc, &with_bias);
      for (int64_t i = 0; i < s.M; ++i) unary(act, want.data() + i * ldc, want.data() + i * ldc, s.N);
      const GemmEpilogue ep{bias.data(), true, act};
      for (int threads : {1, 2}) {
        set_num_threads(threads);
        std::vector<float> got = C0;
        gemm_bf16(s.M, A.data(), lda, pw, s.beta, got.data(), ldc, &ep);
        EXPECT_EQ(got, want) << "M=" << s.M << " N=" << s.N << " " << unary_name(act) << " threads " << threads;
      }
    }
  }
  set_num_threads(saved);
}

TEST(GemmBf16, ErrorAgainstFp32IsThatOfBf16Operands) {
  // What the inference path gives away: each operand carries a relative error up to 2⁻⁸ (uniform
  // in effect, RMS 2⁻⁸/√3), so each product about √2 times that, in random directions: normwise
  // about 0.3 % on random data (checked here below 1 % and above 0.01 %).
  if (!bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  const int64_t M = 64, N = 256, K = 512;
  const std::vector<float> A = randn(M * K, 7), W = randn(N * K, 8);
  std::vector<float> fp32(static_cast<size_t>(M * N)), bf(fp32.size());
  sgemm(false, true, M, N, K, 1.0f, A.data(), K, W.data(), K, 0.0f, fp32.data(), N);
  gemm_bf16(M, A.data(), K, PackedBf16(W.data(), N, K, K), 0.0f, bf.data(), N);
  double err = 0, ref = 0;
  for (size_t i = 0; i < fp32.size(); ++i) err += (bf[i] - fp32[i]) * (bf[i] - fp32[i]), ref += fp32[i] * fp32[i];
  EXPECT_LT(std::sqrt(err / ref), 1e-2);
  EXPECT_GT(std::sqrt(err / ref), 1e-4) << "bf16 rounding must show: the kernel is not secretly fp32";
}

TEST(GemmBf16, BadArgumentsFailClearly) {
  EXPECT_THROW(PackedBf16(nullptr, 0, 4, 4), Error);
  const std::vector<float> W = randn(8 * 4, 9);
  const PackedBf16 pw(W.data(), 8, 4, 4);
  std::vector<float> A(4 * 4), C(4 * 8);
  if (bf16_supported()) {
    EXPECT_THROW(gemm_bf16(4, A.data(), 3, pw, 0.0f, C.data(), 8), Error);
  }
}

}  // namespace
}  // namespace pm::kernels
