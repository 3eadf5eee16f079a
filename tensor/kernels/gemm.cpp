// The fast single-precision GEMM: packed panels, cache blocking and an xsimd register-tile
// micro-kernel, parallel over output tiles with OpenMP. See gemm.h for the contract.
// Not here: the naive oracle (gemm_ref.cpp), bias or activation epilogues (ops/matmul.cpp).
//
// Dimension letters in this file: M rows of C, N columns of C, K the reduction. MR×NR is the
// register tile, KC the K block, MC×NC the cache block of C that one packed A block and one
// packed B chunk cover.
//
// Loop nest (GotoBLAS/BLIS order), per GEMM:
//   for jc in N step NC:     pack op(B)[:, jc:jc+NC] for every K block       (all threads share it)
//     for ic in M step MC:
//       for pc in K step KC: pack op(A)[ic:ic+MC, pc:pc+KC]                 (all threads share it)
//         for jr, ir over this thread's NR×MR tiles: micro_kernel → C tile
//
// Bit-exactness: every element of C is produced by the same micro-kernel code on zero-padded
// panels (an edge tile runs the full MR×NR kernel into a scratch tile), with the k order fixed
// inside a K block and the K blocks applied to C in increasing order. The K blocking depends on K
// alone, so neither the thread count nor how tiles are dealt to threads changes a single bit.
#include "tensor/kernels/gemm.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include <immintrin.h>

#include "tensor/check.h"
#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm::kernels {

namespace {

using simd::fvec;
using simd::kWidth;

// Register tile. With AVX-512 (32 zmm): 12 rows × 2 vectors = 24 accumulators, 2 B loads and 12
// broadcasts per k, i.e. 24 FMAs per 14 load µops, which keeps both FMA pipes busy while leaving
// registers for the B vectors. 12 divides the common row counts better than 14 (394 = 33·12 − 2).
// Narrower targets get a tile that fits their 16 registers; there it only has to be correct.
constexpr int kMR = kWidth >= 16 ? 12 : 6;
constexpr int kNV = 2;  // vectors per tile row
constexpr int kNR = kNV * static_cast<int>(kWidth);

// Cache blocking. KC·NR·4 bytes of B micro-panel stay in L1 (256·32·4 = 32 KiB of 48 KiB) while
// the A block (MC·KC·4 ≤ 512 KiB) streams from L2; the packed B chunk (K·NC·4 ≤ 4 MiB) lives in L3.
constexpr int64_t kKCMax = 256;
constexpr int64_t kABlockBytes = 512 * 1024;
constexpr int64_t kBChunkBytes = 4 * 1024 * 1024;
// Below this many flops a GEMM runs on the calling thread: a parallel region costs more.
constexpr double kParallelFlops = 1 << 20;

// a·b + c with one rounding wherever the target has FMA. xsimd 8.1 has no AVX-512 fma: its generic
// `x*y + z` becomes one instruction only if the compiler contracts it, which it does at -O3 but not
// under the sanitizers, so the kernel's bits (and the scalar shadow's match) would depend on flags.
// (A template so that only the branch for the target's width is instantiated.)
template <class V>
inline V fmadd(const V& a, const V& b, const V& c) {
#if defined(__AVX512F__)
  if constexpr (V::size == 16) return _mm512_fmadd_ps(a, b, c);
#endif
#if defined(__FMA__)
  if constexpr (V::size == 8) return _mm256_fmadd_ps(a, b, c);
  if constexpr (V::size == 4) return _mm_fmadd_ps(a, b, c);
#endif
  return xsimd::fma(a, b, c);
}

int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }
int64_t round_up(int64_t a, int64_t b) { return ceil_div(a, b) * b; }

// One GEMM's operands, as the caller passed them.
struct Problem {
  bool trans_a, trans_b;
  int64_t M, N, K;
  float alpha;
  const float* A;
  int64_t lda;
  const float* B;
  int64_t ldb;
  float beta;
  float* C;
  int64_t ldc;
};

// The blocking of one GEMM. It depends on the shape alone (never on threads), and the K blocks in
// particular fix the order in which partial sums reach C.
struct Blocking {
  int64_t kc, nkb;  // K block length (the last may be shorter) and count
  int64_t mc, nc;   // rows per A block, columns per B chunk (multiples of MR and NR)
};

Blocking make_blocking(int64_t M, int64_t N, int64_t K) {
  Blocking b;
  b.nkb = std::max<int64_t>(1, ceil_div(K, kKCMax));
  b.kc = std::max<int64_t>(1, ceil_div(K, b.nkb));
  // Balanced blocks: ceil(M / MCmax) blocks of equal size instead of full blocks plus a sliver.
  const int64_t mc_max = std::max<int64_t>(kMR, kABlockBytes / (4 * b.kc) / kMR * kMR);
  b.mc = round_up(ceil_div(M, ceil_div(M, mc_max)), kMR);
  const int64_t nc_max = std::max<int64_t>(kNR, kBChunkBytes / (4 * std::max<int64_t>(K, 1)) / kNR * kNR);
  b.nc = round_up(ceil_div(N, ceil_div(N, nc_max)), kNR);
  return b;
}

// 64-byte aligned scratch that only grows, so steady-state calls allocate nothing.
class Scratch {
 public:
  ~Scratch() { std::free(p_); }
  float* get(int64_t n) {
    if (n > cap_) {
      std::free(p_);
      const size_t bytes = static_cast<size_t>(round_up(n, 16)) * sizeof(float);
      p_ = static_cast<float*>(std::aligned_alloc(64, bytes));
      PM_CHECK(p_ != nullptr, "sgemm: could not allocate ", bytes, " bytes of packing scratch");
      cap_ = n;
    }
    return p_;
  }

 private:
  float* p_ = nullptr;
  int64_t cap_ = 0;
};

// Packing buffers of one thread: a B chunk and two A blocks (double-buffered so one barrier per
// K block suffices, see run_gemm). `shared` serves a GEMM split across the team, `own` the batch
// items a thread computes alone; keeping them apart lets both live in one call.
struct ThreadScratch {
  Scratch b, a0, a1;
};
thread_local ThreadScratch tls_shared, tls_own;

// ---------------------------------------------------------------------------------------------
// Packing. A block: MR-row micro-panels, each (kl, MR) with the MR values of one k adjacent;
// rows past M are zero. B chunk: per K block, NR-column micro-panels, each (kl, NR); columns
// past N are zero. The zeros make edge tiles run the exact same arithmetic as full ones.

// dst (ceil(mc/MR), kl, MR) ← op(A)[i0:i0+mc, k0:k0+kl]
void pack_a(const Problem& p, int64_t i0, int64_t mc, int64_t k0, int64_t kl, int64_t panel_begin,
            int64_t panel_end, float* dst) {
  for (int64_t r = panel_begin; r < panel_end; ++r) {
    float* d = dst + r * kl * kMR;
    const int64_t row0 = i0 + r * kMR;
    const int64_t rows = std::min<int64_t>(kMR, mc - r * kMR);
    if (p.trans_a) {
      // op(A)(i, k) = A[k, i]: each k is a contiguous run of `rows` values.
      for (int64_t k = 0; k < kl; ++k) {
        const float* s = p.A + (k0 + k) * p.lda + row0;
        for (int64_t i = 0; i < rows; ++i) d[k * kMR + i] = s[i];
        for (int64_t i = rows; i < kMR; ++i) d[k * kMR + i] = 0.0f;
      }
    } else {
      // op(A)(i, k) = A[i, k]: read each row along k, write with stride MR.
      for (int64_t i = 0; i < rows; ++i) {
        const float* s = p.A + (row0 + i) * p.lda + k0;
        for (int64_t k = 0; k < kl; ++k) d[k * kMR + i] = s[k];
      }
      for (int64_t i = rows; i < kMR; ++i)
        for (int64_t k = 0; k < kl; ++k) d[k * kMR + i] = 0.0f;
    }
  }
}

// One micro-panel: dst (kl, NR) ← op(B)[k0:k0+kl, j0:j0+cols], zero beyond cols.
void pack_b_panel(const Problem& p, int64_t j0, int64_t cols, int64_t k0, int64_t kl, float* dst) {
  if (!p.trans_b) {
    // op(B)(k, j) = B[k, j]: each k is a contiguous run of `cols` values.
    for (int64_t k = 0; k < kl; ++k) {
      const float* s = p.B + (k0 + k) * p.ldb + j0;
      float* d = dst + k * kNR;
      if (cols == kNR) {
        for (int v = 0; v < kNV; ++v) simd::fvec::load_unaligned(s + v * kWidth).store_aligned(d + v * kWidth);
      } else {
        for (int64_t j = 0; j < cols; ++j) d[j] = s[j];
        for (int64_t j = cols; j < kNR; ++j) d[j] = 0.0f;
      }
    }
    return;
  }
  // op(B)(k, j) = B[j, k] (the linear-layer layout): a transpose. Read each row of B along k and
  // write with stride NR; rows are read once and the panel (≤ 32 KiB) stays in L1 for the writes.
  for (int64_t j = 0; j < cols; ++j) {
    const float* s = p.B + (j0 + j) * p.ldb + k0;
    for (int64_t k = 0; k < kl; ++k) dst[k * kNR + j] = s[k];
  }
  for (int64_t j = cols; j < kNR; ++j)
    for (int64_t k = 0; k < kl; ++k) dst[k * kNR + j] = 0.0f;
}

// ---------------------------------------------------------------------------------------------
// The micro-kernel: acc (MR, NR) = Σ_k a[k, :]ᵀ b[k, :] over one K block, k in increasing order,
// then C tile = alpha·acc + beta·C (beta == 0: C is not read).
//   a: (kl, MR) packed, b: (kl, NR) packed and 64-byte aligned, c: (MR, NR) with row stride ldc.
//
// Scalar reference of exactly what each lane computes (fma is fused; it is the only rounding):
//   for i < MR, j < NR:
//     acc = 0; for k < kl: acc = fma(a[k*MR + i], b[k*NR + j], acc)
//     c[i*ldc + j] = beta == 0 ? alpha*acc : fma(alpha, acc, beta*c[i*ldc + j])
// sgemm_blocked_ref (at the end of this file) is that loop over the whole GEMM; with hardware FMA
// the tests require sgemm to match it bit for bit.
void micro_kernel(int64_t kl, const float* __restrict a, const float* __restrict b, float alpha,
                  float beta, float* __restrict c, int64_t ldc) {
  fvec acc[kMR][kNV];
#pragma GCC unroll 16
  for (int i = 0; i < kMR; ++i)
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) acc[i][v] = fvec(0.0f);

#pragma GCC unroll 2
  for (int64_t k = 0; k < kl; ++k) {
    fvec bv[kNV];
#pragma GCC unroll 4
    for (int v = 0; v < kNV; ++v) bv[v] = fvec::load_aligned(b + k * kNR + v * kWidth);
#pragma GCC unroll 16
    for (int i = 0; i < kMR; ++i) {
      const fvec ai(a[k * kMR + i]);
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) acc[i][v] = fmadd(ai, bv[v], acc[i][v]);
    }
  }

  const fvec va(alpha);
  if (beta == 0.0f) {
#pragma GCC unroll 16
    for (int i = 0; i < kMR; ++i)
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) (va * acc[i][v]).store_unaligned(c + i * ldc + v * kWidth);
  } else {
    const fvec vb(beta);
#pragma GCC unroll 16
    for (int i = 0; i < kMR; ++i)
#pragma GCC unroll 4
      for (int v = 0; v < kNV; ++v) {
        float* ci = c + i * ldc + v * kWidth;
        fmadd(va, acc[i][v], vb * fvec::load_unaligned(ci)).store_unaligned(ci);
      }
  }
}

// A tile of C that may be cut by the matrix edge (rows ≤ MR, cols ≤ NR): full tiles go straight
// to C; cut ones run the same kernel into a scratch tile, so their bits match a full tile's.
void tile(int64_t kl, const float* a, const float* b, float alpha, float beta, float* c, int64_t ldc,
          int64_t rows, int64_t cols) {
  if (rows == kMR && cols == kNR) {
    micro_kernel(kl, a, b, alpha, beta, c, ldc);
    return;
  }
  alignas(64) float t[kMR * kNR];
  if (beta != 0.0f)
    for (int64_t i = 0; i < rows; ++i) std::memcpy(t + i * kNR, c + i * ldc, static_cast<size_t>(cols) * 4);
  micro_kernel(kl, a, b, alpha, beta, t, kNR);
  for (int64_t i = 0; i < rows; ++i) std::memcpy(c + i * ldc, t + i * kNR, static_cast<size_t>(cols) * 4);
}

// ---------------------------------------------------------------------------------------------
// The driver for one GEMM, run by every thread of a team (tid of nth) on shared buffers, or by
// one thread alone (nth == 1). bbuf holds K·NC floats, a0/a1 MC·KC floats each.
void barrier(int nth) {
  // Only inside our own team: with nth == 1 we may be nested in someone else's region.
  if (nth > 1) {
#pragma omp barrier
  }
}

// Splits an mp × np grid of tiles over nth threads as a tm × tn grid of rectangles, taking the
// split whose busiest thread has the fewest tiles (ties: more column splits, which share A).
void split_grid(int64_t mp, int64_t np, int nth, int& tm, int& tn) {
  int64_t best = -1;
  for (int d = 1; d <= nth; ++d) {
    if (nth % d != 0) continue;
    const int cm = nth / d, cn = d;
    const int64_t cost = ceil_div(mp, cm) * ceil_div(np, cn);
    if (best < 0 || cost <= best) best = cost, tm = cm, tn = cn;
  }
}

void run_gemm(const Problem& p, const Blocking& bk, float* bbuf, float* a0, float* a1, int tid, int nth) {
  float* abuf[2] = {a0, a1};
  int64_t step = 0;
  for (int64_t jc = 0; jc < p.N; jc += bk.nc) {
    const int64_t nc = std::min(bk.nc, p.N - jc);
    const int64_t np = ceil_div(nc, kNR);
    const int64_t ncp = np * kNR;
    // Pack the B chunk: every (K block, micro-panel) pair is one item, dealt out in even runs.
    {
      const int64_t items = bk.nkb * np;
      for (int64_t it = items * tid / nth; it < items * (tid + 1) / nth; ++it) {
        const int64_t pb = it / np, q = it % np;
        const int64_t k0 = pb * bk.kc, kl = std::min(bk.kc, p.K - k0);
        pack_b_panel(p, jc + q * kNR, std::min<int64_t>(kNR, nc - q * kNR), k0, kl,
                     bbuf + k0 * ncp + q * kl * kNR);
      }
    }
    barrier(nth);
    for (int64_t ic = 0; ic < p.M; ic += bk.mc) {
      const int64_t mc = std::min(bk.mc, p.M - ic);
      const int64_t mp = ceil_div(mc, kMR);
      int tm = 1, tn = 1;
      split_grid(mp, np, nth, tm, tn);
      const int ti = tid / tn, tj = tid % tn;
      const int64_t r0 = mp * ti / tm, r1 = mp * (ti + 1) / tm;
      const int64_t q0 = np * tj / tn, q1 = np * (tj + 1) / tn;
      for (int64_t pb = 0; pb < bk.nkb; ++pb, ++step) {
        const int64_t k0 = pb * bk.kc, kl = std::min(bk.kc, p.K - k0);
        // Alternating A buffers: a thread refills this one only after every thread has passed the
        // previous step's barrier, i.e. finished the step that last read it.
        float* ab = abuf[step % 2];
        pack_a(p, ic, mc, k0, kl, mp * tid / nth, mp * (tid + 1) / nth, ab);
        barrier(nth);
        // The first K block brings in beta·C; later ones add onto what is there.
        const float beta = pb == 0 ? p.beta : 1.0f;
        const float* bb = bbuf + k0 * ncp;
        // Column panel outer: its B micro-panel stays in L1 while the A block streams past it.
        for (int64_t q = q0; q < q1; ++q) {
          const int64_t cols = std::min<int64_t>(kNR, nc - q * kNR);
          for (int64_t r = r0; r < r1; ++r) {
            const int64_t rows = std::min<int64_t>(kMR, mc - r * kMR);
            tile(kl, ab + r * kl * kMR, bb + q * kl * kNR, p.alpha, beta,
                 p.C + (ic + r * kMR) * p.ldc + jc + q * kNR, p.ldc, rows, cols);
          }
        }
      }
    }
    // The next chunk overwrites bbuf: wait until nobody reads it.
    if (jc + bk.nc < p.N) barrier(nth);
  }
}

// C = beta·C, for the cases with nothing to multiply (K == 0 or alpha == 0).
void scale_c(const Problem& p) {
  for (int64_t i = 0; i < p.M; ++i) {
    float* c = p.C + i * p.ldc;
    if (p.beta == 0.0f)
      std::fill(c, c + p.N, 0.0f);
    else
      for (int64_t j = 0; j < p.N; ++j) c[j] *= p.beta;
  }
}

void check_args(const char* who, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, int64_t lda,
                int64_t ldb, int64_t ldc) {
  PM_CHECK(M >= 0 && N >= 0 && K >= 0, who, ": expected non-negative sizes, got M=", M, " N=", N, " K=", K);
  PM_CHECK(lda >= (trans_a ? M : K), who, ": expected lda >= ", trans_a ? M : K, ", got ", lda);
  PM_CHECK(ldb >= (trans_b ? K : N), who, ": expected ldb >= ", trans_b ? K : N, ", got ", ldb);
  PM_CHECK(ldc >= N, who, ": expected ldc >= ", N, ", got ", ldc);
}

int team_size(double flops) {
  if (omp_in_parallel() || flops < kParallelFlops) return 1;
  return omp_get_max_threads();
}

}  // namespace

int64_t sgemm_k_block(int64_t K) { return make_blocking(1, 1, K).kc; }

void sgemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
           int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  sgemm_batched(1, trans_a, trans_b, M, N, K, alpha, A, lda, 0, B, ldb, 0, beta, C, ldc, 0);
}

void sgemm_batched(int64_t batch, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                   const float* A, int64_t lda, int64_t stride_a, const float* B, int64_t ldb, int64_t stride_b,
                   float beta, float* C, int64_t ldc, int64_t stride_c) {
  check_args("sgemm", trans_a, trans_b, M, N, K, lda, ldb, ldc);
  PM_CHECK(batch >= 0, "sgemm_batched: expected batch >= 0, got ", batch);
  if (batch == 0 || M == 0 || N == 0) return;
  auto problem = [&](int64_t b) {
    return Problem{trans_a, trans_b, M,     N, K, alpha, A + b * stride_a, lda, B + b * stride_b, ldb,
                   beta,    C + b * stride_c, ldc};
  };
  if (K == 0 || alpha == 0.0f) {
    for (int64_t b = 0; b < batch; ++b) scale_c(problem(b));
    return;
  }
  const Blocking bk = make_blocking(M, N, K);
  const int64_t b_floats = K * bk.nc, a_floats = bk.mc * bk.kc;
  const int nth = team_size(2.0 * static_cast<double>(M) * N * K * batch);

  // Whole batch items go to single threads while there are enough to go round (no barriers, no
  // shared packing); the remainder is split across the team one GEMM at a time.
  const int64_t own_items = nth > 1 ? batch / nth * nth : 0;
  float* sb = tls_shared.b.get(b_floats);
  float* sa0 = tls_shared.a0.get(a_floats);
  float* sa1 = tls_shared.a1.get(a_floats);
  if (nth == 1) {
    for (int64_t b = 0; b < batch; ++b) run_gemm(problem(b), bk, sb, sa0, sa1, 0, 1);
    return;
  }
  // Each thread writes only its own tiles or batch items of C, so no atomics are needed; each tile's
  // arithmetic is fixed by the blocking, so the split decides who computes it, never its bits.
#pragma omp parallel num_threads(nth)
  {
    const int tid = omp_get_thread_num(), team = omp_get_num_threads();
    if (own_items > 0) {
      float* ob = tls_own.b.get(b_floats);
      float* oa0 = tls_own.a0.get(a_floats);
      float* oa1 = tls_own.a1.get(a_floats);
      for (int64_t b = own_items * tid / team; b < own_items * (tid + 1) / team; ++b)
        run_gemm(problem(b), bk, ob, oa0, oa1, 0, 1);
    }
    for (int64_t b = own_items; b < batch; ++b) {
      // Keep the shared buffers free of the previous item's readers.
      if (b > own_items) barrier(team);
      run_gemm(problem(b), bk, sb, sa0, sa1, tid, team);
    }
  }
}

void sgemm_blocked_ref(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                       int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (K == 0 || alpha == 0.0f) {
    scale_c(Problem{trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc});
    return;
  }
  const int64_t kc = sgemm_k_block(K);
  for (int64_t k0 = 0; k0 < K; k0 += kc) {
    const float beta_k = k0 == 0 ? beta : 1.0f;
    for (int64_t i = 0; i < M; ++i)
      for (int64_t j = 0; j < N; ++j) {
        float acc = 0.0f;
        for (int64_t k = k0; k < std::min(K, k0 + kc); ++k) {
          const float a = trans_a ? A[k * lda + i] : A[i * lda + k];
          const float b = trans_b ? B[j * ldb + k] : B[k * ldb + j];
          acc = std::fma(a, b, acc);
        }
        float& c = C[i * ldc + j];
        c = beta_k == 0.0f ? alpha * acc : std::fma(alpha, acc, beta_k * c);
      }
  }
}

}  // namespace pm::kernels
