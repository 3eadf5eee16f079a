// Matrix products on the GEMM kernel (matmul.cpp), with hand-written backwards.
#pragma once

#include "tensor/tensor.h"

namespace pm {

// x (..., in) · wᵀ + b with PyTorch's weight layout w (out, in), b (out) or undefined.
Tensor linear(const Tensor& x, const Tensor& w, const Tensor& b = Tensor());
// Batched op(a) · op(b): a (..., M, K) (or (..., K, M) with trans_a), b (..., K, N) (or (..., N, K)
// with trans_b). Batch dims must be equal, or b may be 2-D and is then shared by every batch.
Tensor matmul(const Tensor& a, const Tensor& b, bool trans_a = false, bool trans_b = false);

}  // namespace pm
