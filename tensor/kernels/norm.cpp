// Layer-norm kernels (see norm.h): xsimd row kernels and their double-precision scalar references.
// Each vector loop is the vector body, then a scalar tail, with sums reduced by reduce_add.
#include "tensor/kernels/norm.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm::kernels {

using simd::fvec;
using simd::kWidth;

namespace {

// Rows per block of the d_weight / d_bias partial sums. Fixed (not derived from the thread count),
// so the summation order, and with it every bit of the result, is the same on any machine setup.
constexpr int64_t kRowBlock = 64;

// Enough rows per chunk that a thread gets ~16k values: below that the fork costs more than the work.
int64_t row_grain(int64_t D) { return std::max<int64_t>(1, 16384 / std::max<int64_t>(D, 1)); }

// Mean and rstd of one row x (D). Two passes (mean, then squared deviations): the one-pass
// E[x²] - E[x]² loses all precision when |mean| >> std.
void row_stats(const float* x, int64_t D, float eps, float& mean_out, float& rstd_out) {
  fvec acc(0.0f);
  int64_t j = 0;
  for (; j + kWidth <= D; j += kWidth) acc += simd::load(x + j);
  float s = simd::reduce_add(acc);
  for (; j < D; ++j) s += x[j];
  const float mu = s / static_cast<float>(D);

  const fvec mu_v(mu);
  fvec acc2(0.0f);
  j = 0;
  for (; j + kWidth <= D; j += kWidth) {
    const fvec d = simd::load(x + j) - mu_v;
    acc2 = simd::fma(d, d, acc2);
  }
  float ss = simd::reduce_add(acc2);
  for (; j < D; ++j) ss += (x[j] - mu) * (x[j] - mu);
  mean_out = mu;
  rstd_out = 1.0f / std::sqrt(ss / static_cast<float>(D) + eps);
}

// y = (x - mu) * rstd * w + b over one row; w, b may be null.
void row_normalize(const float* x, const float* w, const float* b, float* y, int64_t D, float mu, float r) {
  const fvec mu_v(mu), r_v(r);
  int64_t j = 0;
  for (; j + kWidth <= D; j += kWidth) {
    fvec v = (simd::load(x + j) - mu_v) * r_v;
    if (w) v *= simd::load(w + j);
    if (b) v += simd::load(b + j);
    simd::store(y + j, v);
  }
  for (; j < D; ++j) {
    float v = (x[j] - mu) * r;
    if (w) v *= w[j];
    if (b) v += b[j];
    y[j] = v;
  }
}

// One row of the backward. With xhat = (x - mu) * r and g = d_y * w:
//   d_x = r * (g - mean(g) - xhat * mean(g * xhat))
// and, when col_w / col_b are given, adds d_y * xhat and d_y into them (this block's partials).
void row_backward(const float* dy, const float* x, const float* w, float mu, float r, float* dx, float* col_w,
                  float* col_b, int64_t D) {
  const fvec mu_v(mu), r_v(r);
  fvec acc_g(0.0f), acc_gx(0.0f);
  int64_t j = 0;
  for (; j + kWidth <= D; j += kWidth) {
    const fvec d = simd::load(dy + j);
    const fvec xh = (simd::load(x + j) - mu_v) * r_v;
    const fvec g = w ? d * simd::load(w + j) : d;
    acc_g += g;
    acc_gx = simd::fma(g, xh, acc_gx);
    if (col_w) simd::store(col_w + j, simd::fma(d, xh, simd::load(col_w + j)));
    if (col_b) simd::store(col_b + j, simd::load(col_b + j) + d);
  }
  float sg = simd::reduce_add(acc_g), sgx = simd::reduce_add(acc_gx);
  for (; j < D; ++j) {
    const float xh = (x[j] - mu) * r;
    const float g = w ? dy[j] * w[j] : dy[j];
    sg += g;
    sgx += g * xh;
    if (col_w) col_w[j] += dy[j] * xh;
    if (col_b) col_b[j] += dy[j];
  }
  if (!dx) return;
  const float inv_d = 1.0f / static_cast<float>(D);
  const float a = sg * inv_d, c = sgx * inv_d;
  const fvec a_v(a), c_v(c);
  j = 0;
  for (; j + kWidth <= D; j += kWidth) {
    const fvec xh = (simd::load(x + j) - mu_v) * r_v;
    const fvec g = w ? simd::load(dy + j) * simd::load(w + j) : simd::load(dy + j);
    simd::store(dx + j, r_v * (g - a_v - xh * c_v));
  }
  for (; j < D; ++j) {
    const float xh = (x[j] - mu) * r;
    const float g = w ? dy[j] * w[j] : dy[j];
    dx[j] = r * (g - a - xh * c);
  }
}

}  // namespace

void layer_norm_forward(const float* x, const float* weight, const float* bias, float* y, float* mean,
                        float* rstd, int64_t R, int64_t D, float eps) {
  // Rows are independent: each thread writes its own rows of y, mean, rstd.
  parallel_for(R, row_grain(D), [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) {
      row_stats(x + i * D, D, eps, mean[i], rstd[i]);
      row_normalize(x + i * D, weight, bias, y + i * D, D, mean[i], rstd[i]);
    }
  });
}

void layer_norm_forward_ref(const float* x, const float* weight, const float* bias, float* y, float* mean,
                            float* rstd, int64_t R, int64_t D, float eps) {
  for (int64_t i = 0; i < R; ++i) {
    const float* xi = x + i * D;
    double s = 0.0;
    for (int64_t j = 0; j < D; ++j) s += xi[j];
    const double mu = s / static_cast<double>(D);
    double ss = 0.0;
    for (int64_t j = 0; j < D; ++j) ss += (xi[j] - mu) * (xi[j] - mu);
    const double r = 1.0 / std::sqrt(ss / static_cast<double>(D) + eps);
    for (int64_t j = 0; j < D; ++j) {
      double v = (xi[j] - mu) * r;
      if (weight) v *= weight[j];
      if (bias) v += bias[j];
      y[i * D + j] = static_cast<float>(v);
    }
    mean[i] = static_cast<float>(mu);
    rstd[i] = static_cast<float>(r);
  }
}

void layer_norm_backward(const float* d_y, const float* x, const float* mean, const float* rstd,
                         const float* weight, float* d_x, float* d_weight, float* d_bias, int64_t R, int64_t D) {
  const bool cols = d_weight || d_bias;
  if (!cols) {
    // Only d_x: rows are independent, each thread writes its own rows.
    parallel_for(R, row_grain(D), [&](int64_t lo, int64_t hi) {
      for (int64_t i = lo; i < hi; ++i)
        row_backward(d_y + i * D, x + i * D, weight, mean[i], rstd[i], d_x + i * D, nullptr, nullptr, D);
    });
    return;
  }
  // d_x rows plus per-block column partials (blocks x D each), one pass over d_y and x.
  const int64_t blocks = (R + kRowBlock - 1) / kRowBlock;
  std::vector<float> part_w(d_weight ? blocks * D : 0, 0.0f), part_b(d_bias ? blocks * D : 0, 0.0f);
  // Each block is owned by one thread, which sums its rows in row order into its own partial row.
  parallel_for(blocks, std::max<int64_t>(1, row_grain(D) / kRowBlock), [&](int64_t lo, int64_t hi) {
    for (int64_t blk = lo; blk < hi; ++blk) {
      float* pw = d_weight ? part_w.data() + blk * D : nullptr;
      float* pb = d_bias ? part_b.data() + blk * D : nullptr;
      const int64_t end = std::min(R, (blk + 1) * kRowBlock);
      for (int64_t i = blk * kRowBlock; i < end; ++i)
        row_backward(d_y + i * D, x + i * D, weight, mean[i], rstd[i], d_x ? d_x + i * D : nullptr, pw, pb, D);
    }
  });
  // Combine the partials in block order; threads split the columns, so no sum is shared.
  auto combine = [&](const std::vector<float>& part, float* out) {
    parallel_for(D, 4096, [&](int64_t lo, int64_t hi) {
      std::copy(part.begin() + lo, part.begin() + hi, out + lo);
      for (int64_t blk = 1; blk < blocks; ++blk) {
        const float* p = part.data() + blk * D;
        int64_t j = lo;
        for (; j + kWidth <= hi; j += kWidth) simd::store(out + j, simd::load(out + j) + simd::load(p + j));
        for (; j < hi; ++j) out[j] += p[j];
      }
    });
  };
  if (d_weight) combine(part_w, d_weight);
  if (d_bias) combine(part_b, d_bias);
}

void layer_norm_backward_ref(const float* d_y, const float* x, const float* mean, const float* rstd,
                             const float* weight, float* d_x, float* d_weight, float* d_bias, int64_t R,
                             int64_t D) {
  std::vector<double> acc_w(D, 0.0), acc_b(D, 0.0);
  for (int64_t i = 0; i < R; ++i) {
    const float* dy = d_y + i * D;
    const float* xi = x + i * D;
    const double mu = mean[i], r = rstd[i];
    double sg = 0.0, sgx = 0.0;
    for (int64_t j = 0; j < D; ++j) {
      const double xh = (xi[j] - mu) * r;
      const double g = weight ? static_cast<double>(dy[j]) * weight[j] : dy[j];
      sg += g;
      sgx += g * xh;
      acc_w[j] += dy[j] * xh;
      acc_b[j] += dy[j];
    }
    if (!d_x) continue;
    const double a = sg / static_cast<double>(D), c = sgx / static_cast<double>(D);
    for (int64_t j = 0; j < D; ++j) {
      const double xh = (xi[j] - mu) * r;
      const double g = weight ? static_cast<double>(dy[j]) * weight[j] : dy[j];
      d_x[i * D + j] = static_cast<float>(r * (g - a - xh * c));
    }
  }
  for (int64_t j = 0; j < D; ++j) {
    if (d_weight) d_weight[j] = static_cast<float>(acc_w[j]);
    if (d_bias) d_bias[j] = static_cast<float>(acc_b[j]);
  }
}

}  // namespace pm::kernels
