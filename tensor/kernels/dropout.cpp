// Dropout kernels (see dropout.h): xsimd loops and their scalar references.
#include "tensor/kernels/dropout.h"

#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm::kernels {

using simd::fvec;
using simd::kWidth;

namespace {
// ~32k values per chunk: a memory-bound product needs that much to pay for a thread.
constexpr int64_t kGrain = 32768;
}  // namespace

void dropout_forward(const float* x, float* mask, float scale, float* y, int64_t n) {
  const fvec s(scale);
  // Elements are independent: each thread writes its own range of mask and y.
  parallel_for(n, kGrain, [&](int64_t lo, int64_t hi) {
    int64_t i = lo;
    for (; i + kWidth <= hi; i += kWidth) {
      const fvec m = simd::load(mask + i) * s;
      simd::store(mask + i, m);
      simd::store(y + i, simd::load(x + i) * m);
    }
    for (; i < hi; ++i) {
      mask[i] *= scale;
      y[i] = x[i] * mask[i];
    }
  });
}

void dropout_forward_ref(const float* x, float* mask, float scale, float* y, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    mask[i] *= scale;
    y[i] = x[i] * mask[i];
  }
}

void dropout_backward(const float* d_y, const float* mask, float* d_x, int64_t n) {
  // Elements are independent: each thread writes its own range of d_x.
  parallel_for(n, kGrain, [&](int64_t lo, int64_t hi) {
    int64_t i = lo;
    for (; i + kWidth <= hi; i += kWidth) simd::store(d_x + i, simd::load(d_y + i) * simd::load(mask + i));
    for (; i < hi; ++i) d_x[i] = d_y[i] * mask[i];
  });
}

void dropout_backward_ref(const float* d_y, const float* mask, float* d_x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) d_x[i] = d_y[i] * mask[i];
}

}  // namespace pm::kernels
