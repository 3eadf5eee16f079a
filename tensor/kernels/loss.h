// Loss kernels: the squared-difference sums behind mse_loss and masked_mse_loss, and their
// gradient. Not here: broadcasting the mask or the tape (tensor/ops/loss.cpp).
//
// Sums accumulate in double over fixed blocks of values, and the block sums are added in block
// order, so the result does not depend on the thread count.
#pragma once

#include <cstdint>

namespace pm::kernels {

// Σ w ⊙ (a − b)² over n values; w (n) may be null, meaning all ones.
double sq_diff_sum(const float* a, const float* b, const float* w, int64_t n);
double sq_diff_sum_ref(const float* a, const float* b, const float* w, int64_t n);

// Σ w over n values.
double sum_double(const float* w, int64_t n);
double sum_double_ref(const float* w, int64_t n);

// d_a = c · w ⊙ (a − b) and d_b = −d_a; w may be null (all ones), and either output may be null.
void scaled_diff(const float* a, const float* b, const float* w, float c, float* d_a, float* d_b, int64_t n);
void scaled_diff_ref(const float* a, const float* b, const float* w, float c, float* d_a, float* d_b, int64_t n);

}  // namespace pm::kernels
