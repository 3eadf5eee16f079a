// Loss kernels (see loss.h): xsimd loops and their scalar references.
#include "tensor/kernels/loss.h"

#include <algorithm>
#include <vector>

#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm::kernels {

using simd::fvec;
using simd::kWidth;

namespace {

// Values per block of a sum. Fixed, so the order of additions never depends on the thread count.
constexpr int64_t kBlock = 16384;

// The vector body squares in float and adds each lane into its own double accumulator; the tail
// goes straight into double. The lanes are then added in lane order.
template <bool kWeighted, bool kDiff>
double block_sum(const float* a, const float* b, const float* w, int64_t n) {
  alignas(64) float sq[kWidth];
  double lanes[kWidth] = {};
  int64_t i = 0;
  for (; i + kWidth <= n; i += kWidth) {
    fvec v = simd::load(a + i);
    if constexpr (kDiff) {
      v -= simd::load(b + i);
      v *= v;
    }
    if constexpr (kWeighted) v *= simd::load(w + i);
    v.store_aligned(sq);
    for (int64_t l = 0; l < kWidth; ++l) lanes[l] += sq[l];
  }
  double s = 0.0;
  for (int64_t l = 0; l < kWidth; ++l) s += lanes[l];
  for (; i < n; ++i) {
    float v = a[i];
    if constexpr (kDiff) v = (a[i] - b[i]) * (a[i] - b[i]);
    if constexpr (kWeighted) v *= w[i];
    s += v;
  }
  return s;
}

template <bool kWeighted, bool kDiff>
double blocked_sum(const float* a, const float* b, const float* w, int64_t n) {
  const int64_t blocks = (n + kBlock - 1) / kBlock;
  std::vector<double> part(blocks);
  // Each block's sum is computed by one thread into its own slot; the slots are added in order.
  parallel_for(blocks, 4, [&](int64_t lo, int64_t hi) {
    for (int64_t k = lo; k < hi; ++k) {
      const int64_t at = k * kBlock, len = std::min(kBlock, n - at);
      part[k] = block_sum<kWeighted, kDiff>(a + at, b ? b + at : nullptr, w ? w + at : nullptr, len);
    }
  });
  double s = 0.0;
  for (double p : part) s += p;
  return s;
}

}  // namespace

double sq_diff_sum(const float* a, const float* b, const float* w, int64_t n) {
  return w ? blocked_sum<true, true>(a, b, w, n) : blocked_sum<false, true>(a, b, nullptr, n);
}

double sq_diff_sum_ref(const float* a, const float* b, const float* w, int64_t n) {
  double s = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    const double d = static_cast<double>(a[i]) - b[i];
    s += (w ? w[i] : 1.0) * d * d;
  }
  return s;
}

double sum_double(const float* w, int64_t n) { return blocked_sum<false, false>(w, nullptr, nullptr, n); }

double sum_double_ref(const float* w, int64_t n) {
  double s = 0.0;
  for (int64_t i = 0; i < n; ++i) s += w[i];
  return s;
}

void scaled_diff(const float* a, const float* b, const float* w, float c, float* d_a, float* d_b, int64_t n) {
  const fvec c_v(c);
  // Elements are independent: each thread writes its own range of d_a and d_b.
  parallel_for(n, 32768, [&](int64_t lo, int64_t hi) {
    int64_t i = lo;
    for (; i + kWidth <= hi; i += kWidth) {
      fvec g = c_v * (simd::load(a + i) - simd::load(b + i));
      if (w) g *= simd::load(w + i);
      if (d_a) simd::store(d_a + i, g);
      if (d_b) simd::store(d_b + i, -g);
    }
    for (; i < hi; ++i) {
      float g = c * (a[i] - b[i]);
      if (w) g *= w[i];
      if (d_a) d_a[i] = g;
      if (d_b) d_b[i] = -g;
    }
  });
}

void scaled_diff_ref(const float* a, const float* b, const float* w, float c, float* d_a, float* d_b, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    const double g = static_cast<double>(c) * (static_cast<double>(a[i]) - b[i]) * (w ? w[i] : 1.0);
    if (d_a) d_a[i] = static_cast<float>(g);
    if (d_b) d_b[i] = static_cast<float>(-g);
  }
}

}  // namespace pm::kernels
