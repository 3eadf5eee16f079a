// See gemm_bf16.h. The kernel functions carry their own target (AVX512F/BW/BF16), so this file
// builds for any x86-64 target and runs them only after bf16_supported() said yes.
#include "tensor/kernels/gemm_bf16.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "tensor/check.h"
#include "tensor/kernels/transpose16.h"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define PM_BF16_X86 1
#endif

namespace pm::kernels {

namespace {

// Register tile: 6 rows × 4 vectors (64 columns), 24 accumulators; per k pair 4 B loads and 6
// broadcasts feed 24 vdpbf16ps. Measured on 394×512×1024 with 2 threads: 12×32 (the fp32 kernel's
// shape) 610–675 GFLOP/s, 8×48 715, 6×64 750–775, 24×16 360 (bench/NOTES.md).
constexpr int kNV = 4;                // 16-lane fp32 accumulators per tile row
constexpr int64_t kPanel = 16 * kNV;  // columns per packed panel
constexpr int kMR = 24 / kNV;         // rows per register tile
constexpr int64_t kRowGroup = 16 * 12, kPanelGroup = 128 / kPanel;  // one job: 192 rows × 128 columns
constexpr double kParallelFlops = 1 << 20;

int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }

void* aligned(size_t bytes) {
  void* p = std::aligned_alloc(64, (bytes + 63) / 64 * 64);
  PM_CHECK(p != nullptr, "bf16 GEMM: could not allocate ", bytes, " bytes");
  return p;
}

// A rounded to bf16, row-major in k pairs (one uint32 per pair, the lower k in the low half),
// rows padded to the tile, K to even. Grows only, so steady-state calls allocate nothing.
struct ABuffer {
  ~ABuffer() { std::free(p); }
  uint32_t* get(int64_t n) {
    if (n > cap) {
      std::free(p);
      p = static_cast<uint32_t*>(aligned(static_cast<size_t>(n) * 4));
      cap = n;
    }
    return p;
  }
  uint32_t* p = nullptr;
  int64_t cap = 0;
};
thread_local ABuffer tls_a;

#if PM_BF16_X86
#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512bf16")

// One row of A to bf16 pairs: k2 dwords from K floats (an odd K ends in a zero).
void convert_row(const float* a, int64_t K, uint32_t* out) {
  int64_t k = 0;
  for (; k + 32 <= K; k += 32) {
    const __m512bh v = _mm512_cvtne2ps_pbh(_mm512_loadu_ps(a + k + 16), _mm512_loadu_ps(a + k));
    _mm512_storeu_si512(out + k / 2, reinterpret_cast<const __m512i&>(v));
  }
  for (; k < K; k += 2) {
    const uint32_t lo = to_bf16(a[k]), hi = k + 1 < K ? to_bf16(a[k + 1]) : 0;
    out[k / 2] = lo | (hi << 16);
  }
}

// acc (MR rows × 64 columns) = Σ_kk a_i[kk] · b[kk]: a_i the rows' bf16 pairs (row stride k2
// dwords), b one packed panel. Stores `rows` rows, the first `cols` columns, beta·C added.
void tile(int64_t k2, const uint32_t* __restrict a, int64_t lda2, const uint16_t* __restrict b, float beta,
          const float* __restrict bias, float* __restrict c, int64_t ldc, int64_t rows, int64_t cols) {
  __m512 acc[kMR][kNV];
#pragma GCC unroll 12
  for (int i = 0; i < kMR; ++i)
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) acc[i][v] = _mm512_setzero_ps();
  for (int64_t kk = 0; kk < k2; ++kk) {
    __m512i bv[kNV];
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) bv[v] = _mm512_load_si512(b + kk * 2 * kPanel + 32 * v);
#pragma GCC unroll 12
    for (int i = 0; i < kMR; ++i) {
      const __m512i ai = _mm512_set1_epi32(static_cast<int>(a[i * lda2 + kk]));
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v)
        acc[i][v] = _mm512_dpbf16_ps(acc[i][v], reinterpret_cast<const __m512bh&>(ai),
                                     reinterpret_cast<const __m512bh&>(bv[v]));
    }
  }
  __mmask16 mask[kNV];
  for (int v = 0; v < kNV; ++v) {
    const int64_t left = cols - 16 * v;
    mask[v] = left >= 16 ? 0xFFFF : left <= 0 ? 0 : static_cast<__mmask16>((1u << left) - 1);
  }
  const __m512 vb = _mm512_set1_ps(beta);
  __m512 bias_v[kNV];
  for (int v = 0; v < kNV; ++v) bias_v[v] = bias ? _mm512_maskz_loadu_ps(mask[v], bias + 16 * v) : _mm512_setzero_ps();
  for (int64_t i = 0; i < rows; ++i) {
    float* ci = c + i * ldc;
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) {
      __m512 r = acc[i][v];
      if (beta != 0.0f) r = _mm512_fmadd_ps(vb, _mm512_maskz_loadu_ps(mask[v], ci + 16 * v), r);
      if (bias) r = _mm512_add_ps(r, bias_v[v]);  // after the sum: the bits of a separate bias pass
      _mm512_mask_storeu_ps(ci + 16 * v, mask[v], r);
    }
  }
}

#pragma GCC pop_options
#endif

}  // namespace

uint16_t to_bf16(float x) {
  uint32_t u;
  std::memcpy(&u, &x, 4);
  if (std::isnan(x)) return static_cast<uint16_t>((u >> 16) | 0x40);  // quiet, sign kept
  u += 0x7FFF + ((u >> 16) & 1);  // round to nearest, ties to even
  return static_cast<uint16_t>(u >> 16);
}

float from_bf16(uint16_t b) {
  const uint32_t u = static_cast<uint32_t>(b) << 16;
  float x;
  std::memcpy(&x, &u, 4);
  return x;
}

bool bf16_supported() {
#if PM_BF16_X86
  static const bool ok = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                         __builtin_cpu_supports("avx512bf16");
  return ok;
#else
  return false;
#endif
}

#if PM_BF16_X86
#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512bf16")
namespace {
// to_bf16 on 16 lanes: each lane's bf16 in its low 16 bits (the high 16 are zero).
__m512i round_bf16(__m512i u) {
  const __m512i lsb = _mm512_and_si512(_mm512_srli_epi32(u, 16), _mm512_set1_epi32(1));
  const __m512i r = _mm512_srli_epi32(_mm512_add_epi32(_mm512_add_epi32(u, _mm512_set1_epi32(0x7FFF)), lsb), 16);
  const __mmask16 nan = _mm512_cmpgt_epu32_mask(_mm512_and_si512(u, _mm512_set1_epi32(0x7FFFFFFF)),
                                                _mm512_set1_epi32(0x7F800000));
  const __m512i quiet = _mm512_and_si512(_mm512_or_si512(_mm512_srli_epi32(u, 16), _mm512_set1_epi32(0x40)),
                                         _mm512_set1_epi32(0xFFFF));
  return _mm512_mask_mov_epi32(r, nan, quiet);
}

__mmask16 lanes_below(int64_t left) {
  return left >= 16 ? static_cast<__mmask16>(0xFFFF) : left <= 0 ? 0 : static_cast<__mmask16>((1u << left) - 1);
}

// Panel p of a kKN source: pairs of rows k, k+1 interleaved, 16 columns per vector.
void pack_panel_kn(const float* S, int64_t N, int64_t K, int64_t ld, int64_t p, int64_t k2, uint32_t* d) {
  for (int64_t kk = 0; kk < k2; ++kk) {
    const float* r0 = S + 2 * kk * ld;
    const bool has1 = 2 * kk + 1 < K;
    for (int64_t v = 0; v < kPanel / 16; ++v) {
      const int64_t col = p * kPanel + 16 * v;
      const __mmask16 m = lanes_below(N - col);
      const __m512i lo = round_bf16(_mm512_maskz_loadu_epi32(m, r0 + col));
      const __m512i hi = has1 ? round_bf16(_mm512_maskz_loadu_epi32(m, r0 + ld + col)) : _mm512_setzero_si512();
      _mm512_storeu_si512(d + (p * k2 + kk) * kPanel + 16 * v, _mm512_or_si512(lo, _mm512_slli_epi32(hi, 16)));
    }
  }
}

// Panel p of a kNK source: each column's row of S, 16 values (8 pairs) per vector, the pairs
// scattered to their k rows of the panel. Columns past N stay zero.
void pack_panel_nk(const float* S, int64_t N, int64_t K, int64_t ld, int64_t p, int64_t k2, uint32_t* d) {
  alignas(32) uint32_t pairs[8];
  for (int64_t j = 0; j < kPanel && p * kPanel + j < N; ++j) {
    const float* row = S + (p * kPanel + j) * ld;
    for (int64_t k = 0; k < 2 * k2; k += 16) {
      const __m512i r = round_bf16(_mm512_maskz_loadu_epi32(lanes_below(K - k), row + k));
      // 64-bit lane t holds pair t's two values at bits 0 and 32: bring the second down to bit 16.
      const __m512i two = _mm512_or_si512(_mm512_and_si512(r, _mm512_set1_epi64(0xFFFF)),
                                          _mm512_and_si512(_mm512_srli_epi64(r, 16), _mm512_set1_epi64(0xFFFF0000)));
      _mm256_store_si256(reinterpret_cast<__m256i*>(pairs), _mm512_cvtepi64_epi32(two));
      const int64_t kk0 = k / 2;
      for (int64_t t = 0; t < 8 && kk0 + t < k2; ++t) d[(p * k2 + kk0 + t) * kPanel + j] = pairs[t];
    }
  }
}
// op(A) = Aᵀ of A stored K×M (lda ≥ M) to bf16 pairs, rows [i0, i0+16) of the row-major pair
// buffer a (row stride k2): for 16 pairs at a time, the pair dwords of 16 consecutive rows from
// two rows of A (row 2kk and 2kk+1, masked past M and K), then one 16×16 transpose into place.
// Rows from M on come out zero (the tile's padding).
void convert_cols16(const float* A, int64_t lda, int64_t M, int64_t K, int64_t k2, int64_t i0, uint32_t* a) {
  alignas(64) uint32_t tmp[16][16];
  const __mmask16 m = lanes_below(M - i0);
  for (int64_t kk0 = 0; kk0 < k2; kk0 += 16) {
    const int nt = static_cast<int>(std::min<int64_t>(16, k2 - kk0));
    for (int t = 0; t < nt; ++t) {
      const int64_t k = 2 * (kk0 + t);
      const __m512i lo = round_bf16(_mm512_maskz_loadu_epi32(m, A + k * lda + i0));
      const __m512i hi = k + 1 < K ? round_bf16(_mm512_maskz_loadu_epi32(m, A + (k + 1) * lda + i0)) : _mm512_setzero_si512();
      _mm512_store_si512(tmp[t], _mm512_or_si512(lo, _mm512_slli_epi32(hi, 16)));
    }
    if constexpr (kFastTranspose) {
      transpose16(reinterpret_cast<const float*>(&tmp[0][0]), 16, nt, reinterpret_cast<float*>(a + i0 * k2 + kk0), k2, nt);
    } else {
      for (int s = 0; s < 16; ++s)
        for (int t = 0; t < nt; ++t) a[(i0 + s) * k2 + kk0 + t] = tmp[t][s];
    }
  }
}
}  // namespace
#pragma GCC pop_options
#endif

PackedBf16::PackedBf16(const float* W, int64_t N, int64_t K, int64_t ld, Bf16Source layout)
    : n_(N), k_(K), data_(nullptr, std::free) {
  const bool nk = layout == Bf16Source::kNK;
  PM_CHECK(N > 0 && K > 0 && ld >= (nk ? K : N), "PackedBf16: expected a ", nk ? "weight N x K" : "source K x N",
           " with N, K > 0 and ld >= ", nk ? "K" : "N", ", got N=", N, " K=", K, " ld=", ld);
  const int64_t np = ceil_div(N, kPanel), k2 = ceil_div(K, 2);
  const int64_t n = np * k2 * 2 * kPanel;
  data_.reset(static_cast<uint16_t*>(aligned(static_cast<size_t>(n) * 2)));
  uint16_t* d = data_.get();
  if (!bf16_supported()) {  // the scalar layout, for a CPU that will refuse to multiply with it anyway
    for (int64_t p = 0; p < np; ++p)
      for (int64_t kk = 0; kk < k2; ++kk)
        for (int64_t j = 0; j < kPanel; ++j)
          for (int64_t h = 0; h < 2; ++h) {
            const int64_t col = p * kPanel + j, k = 2 * kk + h;
            d[((p * k2 + kk) * kPanel + j) * 2 + h] =
                col < N && k < K ? to_bf16(nk ? W[col * ld + k] : W[k * ld + col]) : 0;
          }
    return;
  }
#if PM_BF16_X86
  uint32_t* d32 = reinterpret_cast<uint32_t*>(d);
  if (nk) std::memset(d, 0, static_cast<size_t>(n) * 2);
  const bool parallel = !omp_in_parallel() && np > 1 && static_cast<double>(N) * K >= 65536;
#pragma omp parallel for num_threads(parallel ? omp_get_max_threads() : 1) schedule(static)
  for (int64_t p = 0; p < np; ++p) {
    if (nk)
      pack_panel_nk(W, N, K, ld, p, k2, d32);
    else
      pack_panel_kn(W, N, K, ld, p, k2, d32);
  }
#endif
}

int64_t PackedBf16::bytes() const { return ceil_div(n_, kPanel) * ceil_div(k_, 2) * 2 * kPanel * 2; }

namespace {
// The product from A's bf16 pairs a (rows padded to the tile, row stride k2): jobs of 192 rows ×
// 128 columns, each element a whole-K sum in a fixed order, so the bits do not depend on who runs
// a job. A long K (a weight gradient's reduction over the batch's rows) goes in blocks of
// kKBlock pairs, each block's sums added onto C in order, so a B block stays in L2 while the
// job's row tiles stream past it (whole K measured better up to K 1,024: NOTES.md, version 4).
void run_tiles(int64_t M, const uint32_t* a, const PackedBf16& W, float beta, float* C, int64_t ldc,
               const GemmEpilogue* ep, int nth) {
#if PM_BF16_X86
  constexpr int64_t kKBlock = 512;
  const int64_t N = W.N(), k2 = ceil_div(W.K(), 2), mp = ceil_div(M, kMR), np = ceil_div(N, kPanel);
  const int64_t nkb = k2 > 2 * kKBlock ? ceil_div(k2, kKBlock) : 1, kc = ceil_div(k2, nkb);
  const float* bias = ep ? ep->bias : nullptr;
  const int64_t row_groups = ceil_div(mp * kMR, kRowGroup), panel_groups = ceil_div(np, kPanelGroup);
#pragma omp parallel for num_threads(nth) schedule(dynamic, 1) collapse(2)
  for (int64_t g = 0; g < row_groups; ++g)
    for (int64_t h = 0; h < panel_groups; ++h) {
      const int64_t r_end = std::min(mp, (g + 1) * (kRowGroup / kMR)), q_end = std::min(np, (h + 1) * kPanelGroup);
      for (int64_t kb = 0; kb < nkb; ++kb) {
        const int64_t k0 = kb * kc, kl = std::min(kc, k2 - k0);
        const bool last = kb == nkb - 1;
        for (int64_t q = h * kPanelGroup; q < q_end; ++q)
          for (int64_t r = g * (kRowGroup / kMR); r < r_end; ++r) {
            float* c = C + r * kMR * ldc + q * kPanel;
            const int64_t rows = std::min<int64_t>(kMR, M - r * kMR), cols = std::min(kPanel, N - q * kPanel);
            tile(kl, a + r * kMR * k2 + k0, k2, W.data() + (q * k2 + k0) * 2 * kPanel, kb == 0 ? beta : 1.0f,
                 bias && last ? bias + q * kPanel : nullptr, c, ldc, rows, cols);
            // The bias went in with the last block's store; the activation follows on the stored tile.
            if (last && ep && ep->activate)
              for (int64_t i = 0; i < rows; ++i) unary(ep->act, c + i * ldc, c + i * ldc, cols);
          }
      }
    }
#else
  (void)M, (void)a, (void)W, (void)beta, (void)C, (void)ldc, (void)ep, (void)nth;
#endif
}

int team(int64_t M, int64_t N, int64_t K) {
  return !omp_in_parallel() && 2.0 * static_cast<double>(M) * N * K >= kParallelFlops ? omp_get_max_threads() : 1;
}
}  // namespace

void gemm_bf16(int64_t M, const float* A, int64_t lda, const PackedBf16& W, float beta, float* C, int64_t ldc,
               const GemmEpilogue* ep) {
  const int64_t N = W.N(), K = W.K();
  PM_CHECK(bf16_supported(), "gemm_bf16: this CPU has no AVX512-BF16; use the fp32 path");
  PM_CHECK(M >= 0 && lda >= K && ldc >= N, "gemm_bf16: expected M >= 0, lda >= ", K, ", ldc >= ", N, "; got M=", M,
           " lda=", lda, " ldc=", ldc);
  if (M == 0) return;
#if PM_BF16_X86
  const int64_t k2 = ceil_div(K, 2), mp = ceil_div(M, kMR);
  uint32_t* a = tls_a.get(mp * kMR * k2);
  const int nth = team(M, N, K);
#pragma omp parallel for num_threads(nth) schedule(static)
  for (int64_t i = 0; i < mp * kMR; ++i) {
    if (i < M)
      convert_row(A + i * lda, K, a + i * k2);
    else
      std::memset(a + i * k2, 0, static_cast<size_t>(k2) * 4);
  }
  run_tiles(M, a, W, beta, C, ldc, ep, nth);
#else
  (void)A, (void)beta, (void)C, (void)ep;
#endif
}

void gemm_bf16_tn(int64_t M, const float* A, int64_t lda, const PackedBf16& W, float beta, float* C, int64_t ldc) {
  const int64_t N = W.N(), K = W.K();
  PM_CHECK(bf16_supported(), "gemm_bf16_tn: this CPU has no AVX512-BF16; use the fp32 path");
  PM_CHECK(M >= 0 && lda >= M && ldc >= N, "gemm_bf16_tn: expected M >= 0, lda >= ", M, ", ldc >= ", N, "; got M=", M,
           " lda=", lda, " ldc=", ldc);
  if (M == 0) return;
#if PM_BF16_X86
  const int64_t k2 = ceil_div(K, 2), rows = ceil_div(ceil_div(M, kMR) * kMR, 16) * 16;
  uint32_t* a = tls_a.get(rows * k2);
  const int nth = team(M, N, K);
#pragma omp parallel for num_threads(nth) schedule(static)
  for (int64_t i0 = 0; i0 < rows; i0 += 16) convert_cols16(A, lda, M, K, k2, i0, a);
  run_tiles(M, a, W, beta, C, ldc, nullptr, nth);
#else
  (void)A, (void)beta, (void)C;
#endif
}

void gemm_bf16_ref(int64_t M, int64_t N, int64_t K, const float* A, int64_t lda, const float* W, int64_t ldw,
                   float beta, float* C, int64_t ldc, const float* bias) {
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) {
      double s = 0;
      for (int64_t k = 0; k < K; ++k)
        s += static_cast<double>(from_bf16(to_bf16(A[i * lda + k]))) * from_bf16(to_bf16(W[j * ldw + k]));
      float& c = C[i * ldc + j];
      c = static_cast<float>(s + (beta == 0.0f ? 0.0 : static_cast<double>(beta) * c));
      if (bias) c += bias[j];
    }
}

}  // namespace pm::kernels
