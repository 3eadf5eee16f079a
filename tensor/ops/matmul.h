// Matrix products on the GEMM kernel (matmul.cpp), with hand-written backwards.
#pragma once

#include <cstdint>

#include "tensor/tensor.h"

namespace pm {

// x (..., in) · wᵀ + b with PyTorch's weight layout w (out, in), b (out) or undefined.
Tensor linear(const Tensor& x, const Tensor& w, const Tensor& b = Tensor());
// Batched op(a) · op(b): a (..., M, K) (or (..., K, M) with trans_a), b (..., K, N) (or (..., N, K)
// with trans_b). Batch dims must be equal, or b may be 2-D and is then shared by every batch.
Tensor matmul(const Tensor& a, const Tensor& b, bool trans_a = false, bool trans_b = false);

// The two small kernels around linear's GEMMs, defined in matmul.cpp beside their scalar
// references and declared here for their tests. Both are bit-identical to their references.
namespace kernels {
// y (rows, cols) += bias (cols) on every row.
void add_bias(float* y, const float* bias, int64_t rows, int64_t cols);
void add_bias_ref(float* y, const float* bias, int64_t rows, int64_t cols);
// out (cols) = the sum of the rows of x (rows, cols), each column summed in row order.
void column_sums(const float* x, int64_t rows, int64_t cols, float* out);
void column_sums_ref(const float* x, int64_t rows, int64_t cols, float* out);
}  // namespace kernels

}  // namespace pm
