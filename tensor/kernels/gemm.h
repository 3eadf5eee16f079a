// Single-precision GEMM, row-major: C = alpha · op(A) · op(B) + beta · C.
//   op(A) is M×K: A itself (row stride lda ≥ K) or, with trans_a, the transpose of a K×M matrix
//   (lda ≥ M). op(B) is K×N: B (ldb ≥ N) or, with trans_b, the transpose of an N×K matrix (ldb ≥ K).
//   C is M×N with row stride ldc ≥ N. With beta == 0, C is written without being read.
// sgemm is the packed, blocked kernel with an xsimd register-tile micro-kernel, parallel over output
// blocks with OpenMP. No reduction over K is split across threads, so the bits of C do not depend on
// the thread count. sgemm_ref is the naive triple loop that tests compare against.
// The pre-packed product (sgemm_packed, inference) can also apply a linear layer's bias and
// activation to each finished tile while it is in L1 (GemmEpilogue).
#pragma once

#include <cstdint>
#include <memory>

#include "tensor/kernels/elementwise.h"

namespace pm::kernels {

// What a linear layer applies to its product: + bias[j] on every row, then the activation. Fused,
// each finished tile of C gets these while it is still in L1, as the same operations in the same
// order as the separate passes (add_bias, then unary over the rows), so the bits are theirs.
struct GemmEpilogue {
  const float* bias = nullptr;  // (N), or none
  bool activate = false;
  Unary act = Unary::gelu;
};
// `ep` on rows × cols of C at c (row stride ldc), whose first column is column col0 of the product.
void apply_epilogue(const GemmEpilogue& ep, float* c, int64_t ldc, int64_t col0, int64_t rows, int64_t cols);

void sgemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
           int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);

// `batch` independent GEMMs; matrix i starts at A + i*stride_a, B + i*stride_b, C + i*stride_c.
// Parallel over the batch and the output blocks together, with the same bit-exactness guarantee.
void sgemm_batched(int64_t batch, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                   const float* A, int64_t lda, int64_t stride_a, const float* B, int64_t ldb, int64_t stride_b,
                   float beta, float* C, int64_t ldc, int64_t stride_c);

// A weight W (N×K, row stride ldw ≥ K, the linear-layer layout) packed once into sgemm's B
// micro-panels, so that products with it skip the per-call packing (inference: the samplers pack
// each weight once per run). sgemm_packed(M, A, lda, W, beta, C, ldc) computes C = A·Wᵀ + beta·C
// with exactly the bits of sgemm(false, true, M, N, K, 1, A, lda, W, ldw, beta, C, ldc), then
// applies `ep` (if given) with the bits of apply_epilogue on the whole of C afterwards.
class PackedWeight {
 public:
  PackedWeight(const float* W, int64_t N, int64_t K, int64_t ldw);
  int64_t N() const { return n_; }
  int64_t K() const { return k_; }
  const float* data() const { return data_.get(); }

 private:
  int64_t n_, k_;
  std::unique_ptr<float[], void (*)(void*)> data_;
};
void sgemm_packed(int64_t M, const float* A, int64_t lda, const PackedWeight& W, float beta, float* C, int64_t ldc,
                  const GemmEpilogue* ep = nullptr);

// Reference: the naive triple loop, accumulating in double. The oracle for tests.
void sgemm_ref(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
               int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);

// Scalar shadow of sgemm: the same operations in the same order for every element (an fma per k
// inside each K block of sgemm_k_block(K) terms, the blocks added onto C in order), so with
// hardware FMA sgemm matches it bit for bit. Slow; for tests only.
void sgemm_blocked_ref(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                       int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc);
// The K block length sgemm uses for a reduction over K.
int64_t sgemm_k_block(int64_t K);

}  // namespace pm::kernels
