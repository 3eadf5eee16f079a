// PLACEHOLDER until the blocked kernel lands: forwards to a simple loop-order GEMM.
#include "tensor/kernels/gemm.h"

#include <vector>

namespace pm::kernels {

void sgemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
           int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  std::vector<float> row(N);
  for (int64_t i = 0; i < M; ++i) {
    for (int64_t j = 0; j < N; ++j) row[j] = 0.0f;
    for (int64_t k = 0; k < K; ++k) {
      const float a = trans_a ? A[k * lda + i] : A[i * lda + k];
      for (int64_t j = 0; j < N; ++j) row[j] += a * (trans_b ? B[j * ldb + k] : B[k * ldb + j]);
    }
    for (int64_t j = 0; j < N; ++j) C[i * ldc + j] = alpha * row[j] + (beta == 0.0f ? 0.0f : beta * C[i * ldc + j]);
  }
}

void sgemm_batched(int64_t batch, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                   const float* A, int64_t lda, int64_t stride_a, const float* B, int64_t ldb, int64_t stride_b,
                   float beta, float* C, int64_t ldc, int64_t stride_c) {
  for (int64_t b = 0; b < batch; ++b)
    sgemm(trans_a, trans_b, M, N, K, alpha, A + b * stride_a, lda, B + b * stride_b, ldb, beta, C + b * stride_c, ldc);
}

}  // namespace pm::kernels
