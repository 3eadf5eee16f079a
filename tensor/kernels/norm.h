// Layer-norm kernels over rows of width D: the forward, which also returns each row's mean and
// rstd, and the fused backward (d_x and the column reductions d_weight, d_bias in one pass).
// Not here: shape checks and the tape (tensor/ops/norm.cpp).
//
// Dimension letters: R rows (every dim but the last, flattened), D the normalised width.
#pragma once

#include <cstdint>

namespace pm::kernels {

// x (R, D) -> y (R, D), mean (R), rstd (R), with rstd = 1 / sqrt(biased var + eps).
// weight, bias (D) may be null, meaning 1 and 0.
void layer_norm_forward(const float* x, const float* weight, const float* bias, float* y, float* mean,
                        float* rstd, int64_t R, int64_t D, float eps);
void layer_norm_forward_ref(const float* x, const float* weight, const float* bias, float* y, float* mean,
                            float* rstd, int64_t R, int64_t D, float eps);

// d_y, x (R, D); mean, rstd (R) from the forward; weight (D) or null.
// Writes d_x (R, D), d_weight (D), d_bias (D); a null output is not computed.
// d_weight and d_bias are summed over fixed blocks of rows, then over blocks in block order, so
// their bits do not depend on the thread count.
void layer_norm_backward(const float* d_y, const float* x, const float* mean, const float* rstd,
                         const float* weight, float* d_x, float* d_weight, float* d_bias, int64_t R, int64_t D);
void layer_norm_backward_ref(const float* d_y, const float* x, const float* mean, const float* rstd,
                             const float* weight, float* d_x, float* d_weight, float* d_bias, int64_t R,
                             int64_t D);

}  // namespace pm::kernels
