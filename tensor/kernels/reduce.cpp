// Reduction kernels (see reduce.h). Dimension letters: O outer, R reduced, I inner.
#include "tensor/kernels/reduce.h"

#include <algorithm>
#include <cmath>

#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm::kernels {

using simd::fvec;
using simd::kWidth;

namespace {
// Sum of a contiguous row with 4 vector accumulators (lane j of accumulator a sums elements
// i = 4·kWidth·m + a·kWidth + j), combined in a fixed order.
float row_sum(const float* x, int64_t n) {
  fvec acc[4] = {fvec(0.0f), fvec(0.0f), fvec(0.0f), fvec(0.0f)};
  int64_t i = 0;
  for (; i + 4 * kWidth <= n; i += 4 * kWidth)
    for (int a = 0; a < 4; ++a) acc[a] += simd::load(x + i + a * kWidth);
  for (; i + kWidth <= n; i += kWidth) acc[0] += simd::load(x + i);
  if (i < n) acc[1] += simd::load_partial(x + i, n - i);
  return simd::reduce_add((acc[0] + acc[1]) + (acc[2] + acc[3]));
}
}  // namespace

void sum_axis(const float* x, float* y, int64_t outer, int64_t r, int64_t inner) {
  if (inner == 1) {
    // Parallel over outputs: each row is summed whole by one thread.
    parallel_for(outer, std::max<int64_t>(1, 16384 / std::max<int64_t>(r, 1)), [&](int64_t lo, int64_t hi) {
      for (int64_t o = lo; o < hi; ++o) y[o] = row_sum(x + o * r, r);
    });
    return;
  }
  // Parallel over (outer, inner-chunk) outputs; each output accumulates its R inputs in order.
  constexpr int64_t kCols = 1024;
  const int64_t chunks = (inner + kCols - 1) / kCols;
  parallel_for(outer * chunks, std::max<int64_t>(1, 16384 / std::max<int64_t>(r * std::min(inner, kCols), 1)),
               [&](int64_t lo, int64_t hi) {
                 for (int64_t item = lo; item < hi; ++item) {
                   const int64_t o = item / chunks, c0 = (item % chunks) * kCols, n = std::min(kCols, inner - c0);
                   float* dst = y + o * inner + c0;
                   const float* src = x + o * r * inner + c0;
                   std::copy(src, src + n, dst);
                   for (int64_t k = 1; k < r; ++k)
                     simd::map2(dst, src + k * inner, dst, n, [](fvec a, fvec b) { return a + b; });
                 }
               });
}

void sum_axis_ref(const float* x, float* y, int64_t outer, int64_t r, int64_t inner) {
  for (int64_t o = 0; o < outer; ++o)
    for (int64_t i = 0; i < inner; ++i) {
      double acc = 0.0;
      for (int64_t k = 0; k < r; ++k) acc += x[(o * r + k) * inner + i];
      y[o * inner + i] = static_cast<float>(acc);
    }
}

void max_axis(const float* x, float* y, int64_t* idx, int64_t outer, int64_t r, int64_t inner) {
  parallel_for(outer, std::max<int64_t>(1, 16384 / std::max<int64_t>(r * inner, 1)), [&](int64_t lo, int64_t hi) {
    for (int64_t o = lo; o < hi; ++o)
      for (int64_t i = 0; i < inner; ++i) {
        const float* p = x + o * r * inner + i;
        float best = p[0];
        int64_t at = 0;
        for (int64_t k = 1; k < r && !std::isnan(best); ++k) {
          const float v = p[k * inner];
          if (v > best || std::isnan(v)) best = v, at = k;
        }
        y[o * inner + i] = best;
        idx[o * inner + i] = at;
      }
  });
}

}  // namespace pm::kernels
