// The fast single-precision GEMM: packed panels, cache blocking and an xsimd register-tile
// micro-kernel, parallel over output tiles with OpenMP. See gemm.h for the contract.
// Not here: the naive oracle (gemm_ref.cpp). The pre-packed product (sgemm_packed) can also run a
// bias and activation epilogue on each finished tile (GemmEpilogue, gemm.h).
//
// Dimension letters in this file: M rows of C, N columns of C, K the reduction. MR×NR is the
// register tile, KC the K block, MC×NC the cache block of C that one packed A block and one
// packed B chunk cover.
//
// Loop nest (GotoBLAS/BLIS order), per job:
//   for jc in N step NC:
//     for pc in K step KC:   pack op(B)[pc:pc+KC, jc:jc+NC]              (L3)
//       for ic in M step MC: pack op(A)[ic:ic+MC, pc:pc+KC]              (L2)
//         for jr, ir over the NR×MR tiles: micro_kernel → C tile         (B micro-panel in L1)
// A job is one GEMM of a batch, or one rectangle of a GEMM cut for the threads (on tile
// boundaries, across M or N, never across K). Each job packs what it reads into its thread's
// scratch, so jobs share nothing: no barriers, and a preempted thread's jobs go to the other one.
//
// Bit-exactness: every element of C gets the same arithmetic wherever it sits: an fma per k, in
// order, inside each K block, from zero-padded panels (edge tiles run kernels of the same lanes
// into a scratch tile), then alpha·acc + beta·C with the K blocks reaching C in increasing order.
// The K blocking depends on K alone, so neither the thread count nor the split of M and N among
// jobs changes a single bit (tests/tensor/test_gemm.cpp checks both, and a scalar shadow).
#include "tensor/kernels/gemm.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include <immintrin.h>

#include "tensor/check.h"
#include "tensor/parallel.h"
#include "tensor/simd.h"
#include "tensor/kernels/transpose16.h"

namespace pm::kernels {

namespace {

using simd::fvec;
using simd::kWidth;

// Register tile. With AVX-512 (32 zmm): 12 rows × 2 vectors = 24 accumulators, 2 B loads and 12
// broadcasts per k, i.e. 24 FMAs per 14 load µops, which keeps both FMA pipes busy while leaving
// registers for the B vectors. 12 divides the common row counts better than 14 (394 = 33·12 − 2).
// (Measured on one Zen 5 core: 12×32, 14×32, 10×32, 8×48 and 6×64 all run within 1% of each other,
// ~92% of FMA peak on 394×512×1024; what is left is packing and edges, not the kernel.)
// Narrower targets get a tile that fits their 16 registers; there it only has to be correct.
constexpr int kMR = kWidth >= 16 ? 12 : 6;
constexpr int kNV = 2;  // vectors per tile row
constexpr int kNR = kNV * static_cast<int>(kWidth);

// Cache blocking. KC·NR·4 bytes of B micro-panel stay in L1 (256·32·4 = 32 KiB of 48 KiB) while
// the A block (MC·KC·4 ≤ 512 KiB) streams from L2; the packed B block (KC·NC·4 ≤ 4 MiB) lives in L3.
// (KC from 256 to 512 measured the same; 128 and 192 lost 3-5%.)
constexpr int64_t kKCMax = 256;
constexpr int64_t kABlockBytes = 512 * 1024;
constexpr int64_t kBChunkBytes = 4 * 1024 * 1024;
// Below this many flops a GEMM runs on the calling thread: a parallel region costs more.
constexpr double kParallelFlops = 1 << 20;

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
  // op(B) already packed (PackedWeight): panel q's K block at k0 is packed_b + q·K·NR + k0·NR.
  const float* packed_b = nullptr;
  // Applied to each tile after its last K block; C's column 0 is column col0 of the whole product.
  const GemmEpilogue* ep = nullptr;
  int64_t col0 = 0;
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
  const int64_t nc_max = std::max<int64_t>(kNR, kBChunkBytes / (4 * b.kc) / kNR * kNR);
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

// Packing buffers of one thread: a B chunk and an A block, kept across calls.
struct ThreadScratch {
  Scratch b, a;
};
thread_local ThreadScratch tls_scratch;

// ---------------------------------------------------------------------------------------------
// Packing. A block: MR-row micro-panels, each (kl, MR) with the MR values of one k adjacent;
// rows past M are zero. B chunk: per K block, NR-column micro-panels, each (kl, NR); columns
// past N are zero. The zeros make edge tiles run the exact same arithmetic as full ones.


// dst (ceil(mc/MR), kl, MR) ← op(A)[i0:i0+mc, k0:k0+kl]
void pack_a(const Problem& p, int64_t i0, int64_t mc, int64_t k0, int64_t kl, int64_t panel_begin,
            int64_t panel_end, float* dst) {
  if (p.trans_a) {
    // op(A)(i, k) = A[k, i]: each k is a contiguous run of MR values per panel. In chunks of 8 k
    // across all panels, so the 8 rows of A being read stay in L1 and each panel gets 8·MR
    // contiguous values (one panel over all of K instead read lda-strided lines that L1 could not keep).
    constexpr int64_t kChunk = 8;
    for (int64_t kb = 0; kb < kl; kb += kChunk) {
      const int64_t kn = std::min(kChunk, kl - kb);
      for (int64_t r = panel_begin; r < panel_end; ++r) {
        const int64_t rows = std::min<int64_t>(kMR, mc - r * kMR);
        const float* s = p.A + (k0 + kb) * p.lda + i0 + r * kMR;
        float* d = dst + r * kl * kMR + kb * kMR;
        for (int64_t k = 0; k < kn; ++k) {
          if (rows == kMR) {
            std::memcpy(d + k * kMR, s + k * p.lda, sizeof(float) * kMR);
          } else {
            for (int64_t i = 0; i < rows; ++i) d[k * kMR + i] = s[k * p.lda + i];
            for (int64_t i = rows; i < kMR; ++i) d[k * kMR + i] = 0.0f;
          }
        }
      }
    }
    return;
  }
  for (int64_t r = panel_begin; r < panel_end; ++r) {
    float* d = dst + r * kl * kMR;
    const int64_t row0 = i0 + r * kMR;
    const int64_t rows = std::min<int64_t>(kMR, mc - r * kMR);
    // op(A)(i, k) = A[i, k]: a transpose, 16 k at a time while MR ≤ 16, then row by row.
    int64_t k = 0;
    if (kFastTranspose && kMR <= 16)
      for (; k + 16 <= kl; k += 16)
        transpose16(p.A + row0 * p.lda + k0 + k, p.lda, static_cast<int>(rows), d + k * kMR, kMR, kMR);
    if (k == kl) continue;
    for (int64_t i = 0; i < rows; ++i) {
      const float* s = p.A + (row0 + i) * p.lda + k0;
      for (int64_t kk = k; kk < kl; ++kk) d[kk * kMR + i] = s[kk];
    }
    for (int64_t i = rows; i < kMR; ++i)
      for (int64_t kk = k; kk < kl; ++kk) d[kk * kMR + i] = 0.0f;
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
  // op(B)(k, j) = B[j, k] (the linear-layer layout): a transpose, in 16×16 blocks where they fit
  // (a cut block reads its missing rows of B as zero), then column by column for the k tail.
  int64_t k = 0;
  if (kFastTranspose && kNR % 16 == 0)
    for (; k + 16 <= kl; k += 16)
      for (int64_t j = 0; j < kNR; j += 16)
        transpose16(p.B + (j0 + j) * p.ldb + k0 + k, p.ldb, static_cast<int>(std::clamp<int64_t>(cols - j, 0, 16)),
                    dst + k * kNR + j, kNR, 16);
  if (k == kl) return;
  for (int64_t j = 0; j < cols; ++j) {
    const float* s = p.B + (j0 + j) * p.ldb + k0;
    for (int64_t kk = k; kk < kl; ++kk) dst[kk * kNR + j] = s[kk];
  }
  for (int64_t j = cols; j < kNR; ++j)
    for (int64_t kk = k; kk < kl; ++kk) dst[kk * kNR + j] = 0.0f;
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
// R ≤ MR rows and V ≤ NV vectors of the tile: the full kernel is R = MR, V = NV; the smaller ones
// serve the matrix edges. They read the same packed panels (row stride MR of a, NR of b) and do
// the same per-lane arithmetic, so which one computes an element never changes its bits.
template <int R, int V>
void micro_kernel(int64_t kl, const float* __restrict a, const float* __restrict b, float alpha,
                  float beta, float* __restrict c, int64_t ldc) {
  fvec acc[R][V];
#pragma GCC unroll 16
  for (int i = 0; i < R; ++i)
#pragma GCC unroll 4
    for (int v = 0; v < V; ++v) acc[i][v] = fvec(0.0f);

#pragma GCC unroll 2
  for (int64_t k = 0; k < kl; ++k) {
    fvec bv[V];
#pragma GCC unroll 4
    for (int v = 0; v < V; ++v) bv[v] = fvec::load_aligned(b + k * kNR + v * kWidth);
#pragma GCC unroll 16
    for (int i = 0; i < R; ++i) {
      const fvec ai(a[k * kMR + i]);
#pragma GCC unroll 4
      for (int v = 0; v < V; ++v) acc[i][v] = simd::fma(ai, bv[v], acc[i][v]);
    }
  }

  const fvec va(alpha);
  if (beta == 0.0f) {
#pragma GCC unroll 16
    for (int i = 0; i < R; ++i)
#pragma GCC unroll 4
      for (int v = 0; v < V; ++v) (va * acc[i][v]).store_unaligned(c + i * ldc + v * kWidth);
  } else {
    const fvec vb(beta);
#pragma GCC unroll 16
    for (int i = 0; i < R; ++i)
#pragma GCC unroll 4
      for (int v = 0; v < V; ++v) {
        float* ci = c + i * ldc + v * kWidth;
        simd::fma(va, acc[i][v], vb * fvec::load_unaligned(ci)).store_unaligned(ci);
      }
  }
}

// The kernel for a tile cut by the matrix edge: a third, two thirds or all of MR rows, one or NV
// vectors. (Attention's 197 = 16·12 + 5 rows and 6·32 + 5 columns waste a third less this way.)
using KernelFn = void (*)(int64_t, const float*, const float*, float, float, float*, int64_t);
constexpr int kR1 = kMR / 3, kR2 = 2 * kMR / 3;
KernelFn pick_kernel(int64_t rows, int64_t cols, int& r, int& v) {
  const bool one = cols <= kWidth;
  v = one ? 1 : kNV;
  r = rows <= kR1 ? kR1 : rows <= kR2 ? kR2 : kMR;
  if (r == kR1) return one ? micro_kernel<kR1, 1> : micro_kernel<kR1, kNV>;
  if (r == kR2) return one ? micro_kernel<kR2, 1> : micro_kernel<kR2, kNV>;
  return one ? micro_kernel<kMR, 1> : micro_kernel<kMR, kNV>;
}

// One tile of C, rows ≤ MR by cols ≤ NR. Tiles that a kernel covers exactly go straight to C; cut
// ones run into a scratch tile that is copied back, so their bits match a full tile's.
void tile(int64_t kl, const float* a, const float* b, float alpha, float beta, float* c, int64_t ldc,
          int64_t rows, int64_t cols) {
  if (rows == kMR && cols == kNR) {
    micro_kernel<kMR, kNV>(kl, a, b, alpha, beta, c, ldc);
    return;
  }
  int r = 0, v = 0;
  const KernelFn kernel = pick_kernel(rows, cols, r, v);
  if (rows == r && cols == v * kWidth) {
    kernel(kl, a, b, alpha, beta, c, ldc);
    return;
  }
  alignas(64) float t[kMR * kNR];
  if (beta != 0.0f)
    for (int64_t i = 0; i < rows; ++i) std::memcpy(t + i * kNR, c + i * ldc, static_cast<size_t>(cols) * 4);
  kernel(kl, a, b, alpha, beta, t, kNR);
  for (int64_t i = 0; i < rows; ++i) std::memcpy(c + i * ldc, t + i * kNR, static_cast<size_t>(cols) * 4);
}

// ---------------------------------------------------------------------------------------------
// One GEMM (or one rectangle of one) on the calling thread. bbuf holds KC·NC floats, abuf MC·KC.
// BLIS order: a K block of B is packed once per column chunk, and each A block once per K block
// and column chunk. (An earlier order packed all of K for a chunk of B first, which cut NC to
// 4 MiB / (4·K): 64 columns for a weight gradient's K of 12,608 rows, so op(A) was packed 8 to 16
// times over and its packing took 8 % of a training step.)
void run_gemm(const Problem& p, const Blocking& bk, float* bbuf, float* abuf) {
  for (int64_t jc = 0; jc < p.N; jc += bk.nc) {
    const int64_t nc = std::min(bk.nc, p.N - jc);
    const int64_t np = ceil_div(nc, kNR);
    for (int64_t pb = 0; pb < bk.nkb; ++pb) {
      const int64_t k0 = pb * bk.kc, kl = std::min(bk.kc, p.K - k0);
      if (!p.packed_b)
        for (int64_t q = 0; q < np; ++q)
          pack_b_panel(p, jc + q * kNR, std::min<int64_t>(kNR, nc - q * kNR), k0, kl, bbuf + q * kl * kNR);
      // The first K block brings in beta·C; later ones add onto what is there, in order.
      const float beta = pb == 0 ? p.beta : 1.0f;
      for (int64_t ic = 0; ic < p.M; ic += bk.mc) {
        const int64_t mc = std::min(bk.mc, p.M - ic);
        const int64_t mp = ceil_div(mc, kMR);
        pack_a(p, ic, mc, k0, kl, 0, mp, abuf);
        // Column panel outer: its B micro-panel stays in L1 while the A block streams past it.
        for (int64_t q = 0; q < np; ++q) {
          const int64_t cols = std::min<int64_t>(kNR, nc - q * kNR);
          const float* bq = p.packed_b ? p.packed_b + (jc / kNR + q) * p.K * kNR + k0 * kNR : bbuf + q * kl * kNR;
          for (int64_t r = 0; r < mp; ++r) {
            const int64_t rows = std::min<int64_t>(kMR, mc - r * kMR);
            float* c = p.C + (ic + r * kMR) * p.ldc + jc + q * kNR;
            tile(kl, abuf + r * kl * kMR, bq, p.alpha, beta, c, p.ldc, rows, cols);
            if (p.ep && pb == bk.nkb - 1) apply_epilogue(*p.ep, c, p.ldc, p.col0 + jc + q * kNR, rows, cols);
          }
        }
      }
    }
  }
}

// The rectangle rows [i0, i0+m) × columns [j0, j0+n) of a GEMM, as a GEMM of its own.
Problem sub_problem(const Problem& p, int64_t i0, int64_t m, int64_t j0, int64_t n) {
  Problem s = p;
  s.M = m, s.N = n;
  s.A = p.trans_a ? p.A + i0 : p.A + i0 * p.lda;
  if (p.B) s.B = p.trans_b ? p.B + j0 * p.ldb : p.B + j0;
  s.C = p.C + i0 * p.ldc + j0;
  s.col0 = p.col0 + j0;
  if (p.packed_b) s.packed_b = p.packed_b + j0 / kNR * p.K * kNR;  // j0 is on a panel boundary
  return s;
}

// How to cut one GEMM into `parts` rectangles (a tm × tn grid on tile boundaries): the grid whose
// busiest part costs least, counting its multiply-adds and its packing (each part packs the A rows
// and B columns it reads, so splitting N repacks A and splitting M repacks B).
void split_grid(int64_t M, int64_t N, int64_t K, int parts, int& tm, int& tn) {
  // A packed element costs about as much as 6 multiply-adds (a transposing copy versus 1/32 cycle).
  constexpr double kPackCost = 6.0;
  const int64_t mp = ceil_div(M, kMR), np = ceil_div(N, kNR);
  double best = -1.0;
  for (int cn = 1; cn <= parts; ++cn) {
    if (parts % cn != 0) continue;
    const int cm = parts / cn;
    const double rows = static_cast<double>(ceil_div(mp, cm) * kMR), cols = static_cast<double>(ceil_div(np, cn) * kNR);
    const double cost = rows * cols * K + kPackCost * (rows + cols) * K;
    if (best < 0 || cost < best) best = cost, tm = cm, tn = cn;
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

void run_batch(int64_t batch, const Problem& base, int64_t stride_a, int64_t stride_b, int64_t stride_c);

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
  run_batch(batch, Problem{trans_a, trans_b, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc}, stride_a, stride_b, stride_c);
}

PackedWeight::PackedWeight(const float* W, int64_t N, int64_t K, int64_t ldw) : n_(N), k_(K), data_(nullptr, std::free) {
  PM_CHECK(N > 0 && K > 0 && ldw >= K, "PackedWeight: expected a weight N x K with N, K > 0 and ldw >= K, got N=", N,
           " K=", K, " ldw=", ldw);
  const int64_t np = ceil_div(N, kNR), kc = make_blocking(1, 1, K).kc;
  const size_t bytes = static_cast<size_t>(round_up(np * K * kNR, 16)) * sizeof(float);
  data_.reset(static_cast<float*>(std::aligned_alloc(64, bytes)));
  PM_CHECK(data_ != nullptr, "PackedWeight: could not allocate ", bytes, " bytes");
  const Problem p{false, true, 1, N, K, 1.0f, nullptr, K, W, ldw, 0.0f, nullptr, N};
  for (int64_t q = 0; q < np; ++q)
    for (int64_t k0 = 0; k0 < K; k0 += kc)
      pack_b_panel(p, q * kNR, std::min<int64_t>(kNR, N - q * kNR), k0, std::min(kc, K - k0),
                   data_.get() + q * K * kNR + k0 * kNR);
}

void apply_epilogue(const GemmEpilogue& ep, float* c, int64_t ldc, int64_t col0, int64_t rows, int64_t cols) {
  for (int64_t i = 0; i < rows; ++i) {
    float* ci = c + i * ldc;
    if (ep.bias) simd::map2(ci, ep.bias + col0, ci, cols, [](simd::fvec a, simd::fvec b) { return a + b; });
    if (ep.activate) unary(ep.act, ci, ci, cols);
  }
}

void sgemm_packed(int64_t M, const float* A, int64_t lda, const PackedWeight& W, float beta, float* C, int64_t ldc,
                  const GemmEpilogue* ep) {
  const int64_t N = W.N(), K = W.K();
  check_args("sgemm_packed", false, true, M, N, K, lda, K, ldc);
  if (M == 0) return;
  Problem p{false, true, M, N, K, 1.0f, A, lda, nullptr, K, beta, C, ldc};
  p.packed_b = W.data();
  if (ep && (ep->bias || ep->activate)) p.ep = ep;
  run_batch(1, p, 0, 0, 0);
}

namespace {

// The jobs of `batch` GEMMs like `base`, item b's operands offset by b·stride.
void run_batch(int64_t batch, const Problem& base, int64_t stride_a, int64_t stride_b, int64_t stride_c) {
  const int64_t M = base.M, N = base.N, K = base.K;
  auto problem = [&](int64_t b) {
    Problem p = base;
    p.A += b * stride_a, p.C += b * stride_c;
    if (p.B) p.B += b * stride_b;
    return p;
  };
  if (K == 0 || base.alpha == 0.0f) {
    for (int64_t b = 0; b < batch; ++b) scale_c(problem(b));
    return;
  }
  const int nth = team_size(2.0 * static_cast<double>(M) * N * K * batch);
  // Jobs: whole batch items while there are enough to go round, else each item cut into a grid of
  // rectangles. A job packs what it reads itself, so jobs share nothing and need no barrier.
  // A batch that does not divide among the threads is cut in halves, so that its jobs do.
  int tm = 1, tn = 1;
  if (batch < nth)
    split_grid(M, N, K, static_cast<int>(ceil_div(nth, batch)), tm, tn);
  else if (batch % nth != 0 && batch < 8 * nth)
    split_grid(M, N, K, 2, tm, tn);
  const int64_t mp = ceil_div(M, kMR), np = ceil_div(N, kNR);
  tm = static_cast<int>(std::min<int64_t>(tm, mp)), tn = static_cast<int>(std::min<int64_t>(tn, np));
  const int64_t per_item = int64_t{tm} * tn, jobs = batch * per_item;
  auto run_job = [&](int64_t job) {
    const int64_t b = job / per_item, ti = job % per_item / tn, tj = job % tn;
    // Rectangles on tile boundaries, so that each keeps whole MR×NR tiles.
    const int64_t i0 = mp * ti / tm * kMR, i1 = std::min(M, mp * (ti + 1) / tm * kMR);
    const int64_t j0 = np * tj / tn * kNR, j1 = std::min(N, np * (tj + 1) / tn * kNR);
    const Problem s = sub_problem(problem(b), i0, i1 - i0, j0, j1 - j0);
    const Blocking bk = make_blocking(s.M, s.N, s.K);
    run_gemm(s, bk, tls_scratch.b.get(bk.kc * bk.nc), tls_scratch.a.get(bk.mc * bk.kc));
  };
  if (nth == 1 || jobs == 1) {
    for (int64_t job = 0; job < jobs; ++job) run_job(job);
    return;
  }
  // Each job writes its own rectangle of C, so no atomics; the K blocking depends on K alone, so
  // who runs a job never changes its bits. Dynamic: a thread the OS preempts hands its jobs over.
#pragma omp parallel for num_threads(nth) schedule(dynamic, 1)
  for (int64_t job = 0; job < jobs; ++job) run_job(job);
}

}  // namespace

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
