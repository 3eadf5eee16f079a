// Reduction kernels over a (outer, R, inner) view of a contiguous array, with scalar references.
// Every output element sums its R inputs in index order (vector lanes hold independent outputs, or,
// for inner == 1, fixed lane-strided partial sums combined by one fixed tree), so results do not
// depend on threads.
#pragma once

#include <cstdint>

namespace pm::kernels {

// y[o, i] = sum_r x[o, r, i]
void sum_axis(const float* x, float* y, int64_t outer, int64_t r, int64_t inner);
void sum_axis_ref(const float* x, float* y, int64_t outer, int64_t r, int64_t inner);
// y[o, i] = max_r x[o, r, i], idx[o, i] = the first r attaining it (NaN counts as maximal).
void max_axis(const float* x, float* y, int64_t* idx, int64_t outer, int64_t r, int64_t inner);

}  // namespace pm::kernels
