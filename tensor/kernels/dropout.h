// Dropout kernels: applying a drawn keep-mask to values, forward and backward. The mask itself
// comes from Generator::bernoulli (tensor/random.h). Not here: the tape (tensor/ops/random_ops.cpp).
#pragma once

#include <cstdint>

namespace pm::kernels {

// mask (n) holds 1 (keep) or 0 (drop) on entry and keep · scale on exit; y = x ⊙ mask.
// Scaling the mask once lets the backward be a single product.
void dropout_forward(const float* x, float* mask, float scale, float* y, int64_t n);
void dropout_forward_ref(const float* x, float* mask, float scale, float* y, int64_t n);

// d_x = d_y ⊙ mask, with the mask as dropout_forward left it.
void dropout_backward(const float* d_y, const float* mask, float* d_x, int64_t n);
void dropout_backward_ref(const float* d_y, const float* mask, float* d_x, int64_t n);

}  // namespace pm::kernels
