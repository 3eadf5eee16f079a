// Softmax kernels (see softmax.h): xsimd loops and their double-precision scalar references.
// Row loops are the vector body, then a scalar tail, with sums reduced by reduce_add.
#include "tensor/kernels/softmax.h"

// GCC 12 reports xsimd's AVX-512 exp/log (built on _mm512_undefined_* operands) as
// maybe-uninitialized once inlined: a known false positive, silenced so -Werror builds pass.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include <algorithm>
#include <cmath>
#include <limits>

#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm::kernels {

using simd::fvec;
using simd::kWidth;

namespace {

constexpr float kNegInf = -std::numeric_limits<float>::infinity();

// Enough work per chunk (~16k values) that forking a thread pays for itself.
int64_t grain_for(int64_t values_per_item) { return std::max<int64_t>(1, 16384 / std::max<int64_t>(values_per_item, 1)); }

float row_max(const float* x, int64_t N) {
  fvec mv(kNegInf);
  int64_t j = 0;
  for (; j + kWidth <= N; j += kWidth) mv = xsimd::max(mv, simd::load(x + j));
  float m = simd::reduce_max(mv);
  for (; j < N; ++j) m = x[j] > m ? x[j] : m;
  return m;
}

// One contiguous row.
void row_forward(const float* x, float* y, int64_t N, bool log) {
  const float m = row_max(x, N);
  if (m == kNegInf) {  // every key masked: probabilities 0, log-probabilities -inf, never NaN
    std::fill_n(y, N, log ? kNegInf : 0.0f);
    return;
  }
  const fvec m_v(m);
  fvec acc(0.0f);
  int64_t j = 0;
  for (; j + kWidth <= N; j += kWidth) {
    const fvec e = xsimd::exp(simd::load(x + j) - m_v);
    if (!log) simd::store(y + j, e);
    acc += e;
  }
  float s = simd::reduce_add(acc);
  for (; j < N; ++j) {
    const float e = std::exp(x[j] - m);
    if (!log) y[j] = e;
    s += e;
  }
  if (!log) {
    const float inv = 1.0f / s;
    const fvec inv_v(inv);
    j = 0;
    for (; j + kWidth <= N; j += kWidth) simd::store(y + j, simd::load(y + j) * inv_v);
    for (; j < N; ++j) y[j] *= inv;
  } else {
    // (x - m) - log s, not x - (m + log s): the sum m + log s would round at the scale of m.
    const float ls = std::log(s);
    const fvec ls_v(ls);
    j = 0;
    for (; j + kWidth <= N; j += kWidth) simd::store(y + j, (simd::load(x + j) - m_v) - ls_v);
    for (; j < N; ++j) y[j] = (x[j] - m) - ls;
  }
}

void row_backward_softmax(const float* p, const float* d_p, float* d_x, int64_t N) {
  fvec acc(0.0f);
  int64_t j = 0;
  for (; j + kWidth <= N; j += kWidth) acc = simd::fma(simd::load(d_p + j), simd::load(p + j), acc);
  float s = simd::reduce_add(acc);
  for (; j < N; ++j) s += d_p[j] * p[j];
  const fvec s_v(s);
  j = 0;
  for (; j + kWidth <= N; j += kWidth) simd::store(d_x + j, simd::load(p + j) * (simd::load(d_p + j) - s_v));
  for (; j < N; ++j) d_x[j] = p[j] * (d_p[j] - s);
}

void row_backward_log(const float* y, const float* d_y, float* d_x, int64_t N) {
  if (row_max(y, N) == kNegInf) {  // a fully masked row: its inputs do not move its output
    std::fill_n(d_x, N, 0.0f);
    return;
  }
  fvec acc(0.0f);
  int64_t j = 0;
  for (; j + kWidth <= N; j += kWidth) acc += simd::load(d_y + j);
  float s = simd::reduce_add(acc);
  for (; j < N; ++j) s += d_y[j];
  const fvec s_v(s);
  j = 0;
  for (; j + kWidth <= N; j += kWidth)
    simd::store(d_x + j, simd::load(d_y + j) - xsimd::exp(simd::load(y + j)) * s_v);
  for (; j < N; ++j) d_x[j] = d_y[j] - std::exp(y[j]) * s;
}

// A block of w <= kWidth adjacent inner columns, each a line of N values at stride I. The tail
// block (w < kWidth) runs the same vector code on padded vectors, so its lanes get the same bits.
struct Columns {
  int64_t w, I;
  fvec ld(const float* p) const { return w == kWidth ? simd::load(p) : simd::load_partial(p, w); }
  void st(float* p, const fvec& v) const {
    if (w == kWidth)
      simd::store(p, v);
    else
      simd::store_partial(p, v, w);
  }
};

void columns_forward(const float* x, float* y, int64_t N, const Columns& c, bool log) {
  fvec m(kNegInf);
  for (int64_t k = 0; k < N; ++k) m = xsimd::max(m, c.ld(x + k * c.I));
  const auto dead = m == fvec(kNegInf);  // lanes whose line is all -inf
  const fvec m_safe = xsimd::select(dead, fvec(0.0f), m);
  fvec s(0.0f);
  for (int64_t k = 0; k < N; ++k) {
    const fvec e = xsimd::exp(c.ld(x + k * c.I) - m_safe);
    if (!log) c.st(y + k * c.I, e);
    s += e;
  }
  if (!log) {
    const fvec inv = xsimd::select(dead, fvec(0.0f), fvec(1.0f) / s);
    for (int64_t k = 0; k < N; ++k) c.st(y + k * c.I, c.ld(y + k * c.I) * inv);
  } else {
    // One log per lane, in scalar: xsimd 8.1's AVX-512BW log does not compile at -O0, and this
    // runs once per N values.
    alignas(64) float lanes[kWidth];
    s.store_aligned(lanes);
    for (float& l : lanes) l = std::log(l);
    const fvec ls = fvec::load_aligned(lanes);
    for (int64_t k = 0; k < N; ++k)
      c.st(y + k * c.I, xsimd::select(dead, fvec(kNegInf), (c.ld(x + k * c.I) - m_safe) - ls));
  }
}

void columns_backward(const float* y, const float* d_y, float* d_x, int64_t N, const Columns& c, bool log) {
  if (!log) {
    fvec s(0.0f);
    for (int64_t k = 0; k < N; ++k) s = simd::fma(c.ld(d_y + k * c.I), c.ld(y + k * c.I), s);
    for (int64_t k = 0; k < N; ++k) c.st(d_x + k * c.I, c.ld(y + k * c.I) * (c.ld(d_y + k * c.I) - s));
    return;
  }
  fvec s(0.0f), m(kNegInf);
  for (int64_t k = 0; k < N; ++k) {
    s += c.ld(d_y + k * c.I);
    m = xsimd::max(m, c.ld(y + k * c.I));
  }
  const auto dead = m == fvec(kNegInf);
  for (int64_t k = 0; k < N; ++k) {
    const fvec g = c.ld(d_y + k * c.I) - xsimd::exp(c.ld(y + k * c.I)) * s;
    c.st(d_x + k * c.I, xsimd::select(dead, fvec(0.0f), g));
  }
}

// Runs f(o, column block) over every (outer row, block of kWidth inner columns).
template <class F>
void for_column_blocks(int64_t O, int64_t N, int64_t I, F&& f) {
  const int64_t blocks = (I + kWidth - 1) / kWidth;
  // Each (o, block) item owns its lines of the output: no two threads write the same value.
  parallel_for(O * blocks, grain_for(N * kWidth), [&](int64_t lo, int64_t hi) {
    for (int64_t it = lo; it < hi; ++it) {
      const int64_t o = it / blocks, c0 = (it % blocks) * kWidth;
      f(o * N * I + c0, Columns{std::min(kWidth, I - c0), I});
    }
  });
}

}  // namespace

void softmax_row(const float* x, float* p, int64_t N) { row_forward(x, p, N, false); }

void masked_softmax_row(float* s, const float* a, const float* b, int64_t n_valid, int64_t N) {
  if (a || b) {
    int64_t j = 0;
    for (; j + kWidth <= n_valid; j += kWidth) {
      fvec v = simd::load(s + j);
      if (a) v += simd::load(a + j);
      if (b) v += simd::load(b + j);
      simd::store(s + j, v);
    }
    for (; j < n_valid; ++j) s[j] = s[j] + (a ? a[j] : 0.0f) + (b ? b[j] : 0.0f);
  }
  row_forward(s, s, n_valid, false);
  std::fill(s + n_valid, s + N, 0.0f);
}

void masked_softmax_row_ref(float* s, const float* a, const float* b, int64_t n_valid, int64_t N) {
  for (int64_t j = 0; j < N; ++j)
    s[j] = j < n_valid ? s[j] + (a ? a[j] : 0.0f) + (b ? b[j] : 0.0f) : kNegInf;
  softmax_forward_ref(s, s, 1, N, 1, false);
}

void softmax_backward_row(const float* p, const float* d_p, float* d_x, int64_t N) {
  row_backward_softmax(p, d_p, d_x, N);
}

void softmax_forward(const float* x, float* y, int64_t O, int64_t N, int64_t I, bool log) {
  if (I == 1) {
    // Rows are independent: each thread writes its own rows.
    parallel_for(O, grain_for(N), [&](int64_t lo, int64_t hi) {
      for (int64_t o = lo; o < hi; ++o) row_forward(x + o * N, y + o * N, N, log);
    });
    return;
  }
  for_column_blocks(O, N, I, [&](int64_t at, const Columns& c) { columns_forward(x + at, y + at, N, c, log); });
}

void softmax_backward(const float* y, const float* d_y, float* d_x, int64_t O, int64_t N, int64_t I, bool log) {
  if (I == 1) {
    // Rows are independent: each thread writes its own rows.
    parallel_for(O, grain_for(N), [&](int64_t lo, int64_t hi) {
      for (int64_t o = lo; o < hi; ++o) {
        if (log)
          row_backward_log(y + o * N, d_y + o * N, d_x + o * N, N);
        else
          row_backward_softmax(y + o * N, d_y + o * N, d_x + o * N, N);
      }
    });
    return;
  }
  for_column_blocks(O, N, I, [&](int64_t at, const Columns& c) {
    columns_backward(y + at, d_y + at, d_x + at, N, c, log);
  });
}

void softmax_forward_ref(const float* x, float* y, int64_t O, int64_t N, int64_t I, bool log) {
  for (int64_t o = 0; o < O; ++o) {
    for (int64_t i = 0; i < I; ++i) {
      const float* xl = x + o * N * I + i;
      float* yl = y + o * N * I + i;
      double m = -std::numeric_limits<double>::infinity();
      for (int64_t k = 0; k < N; ++k) m = std::max(m, static_cast<double>(xl[k * I]));
      if (m == -std::numeric_limits<double>::infinity()) {
        for (int64_t k = 0; k < N; ++k) yl[k * I] = log ? kNegInf : 0.0f;
        continue;
      }
      double s = 0.0;
      for (int64_t k = 0; k < N; ++k) s += std::exp(xl[k * I] - m);
      for (int64_t k = 0; k < N; ++k)
        yl[k * I] = static_cast<float>(log ? xl[k * I] - m - std::log(s) : std::exp(xl[k * I] - m) / s);
    }
  }
}

void softmax_backward_ref(const float* y, const float* d_y, float* d_x, int64_t O, int64_t N, int64_t I,
                          bool log) {
  for (int64_t o = 0; o < O; ++o) {
    for (int64_t i = 0; i < I; ++i) {
      const int64_t at = o * N * I + i;
      double s = 0.0;
      bool dead = true;
      for (int64_t k = 0; k < N; ++k) {
        s += log ? static_cast<double>(d_y[at + k * I]) : static_cast<double>(d_y[at + k * I]) * y[at + k * I];
        dead = dead && y[at + k * I] == kNegInf;
      }
      for (int64_t k = 0; k < N; ++k) {
        const double yk = y[at + k * I], dk = d_y[at + k * I];
        const double g = log ? (dead ? 0.0 : dk - std::exp(yk) * s) : yk * (dk - s);
        d_x[at + k * I] = static_cast<float>(g);
      }
    }
  }
}

}  // namespace pm::kernels
