// Elementwise kernels (see elementwise.h). Dimension letters: n elements.
#include "tensor/kernels/elementwise.h"

#include <cmath>

#include "tensor/simd.h"

namespace pm::kernels {

using simd::fvec;

namespace {
constexpr float kInvSqrt2 = 0.70710678118654752440f;
constexpr float kInvSqrt2Pi = 0.39894228040143267794f;
constexpr float kQuickGeluAlpha = 1.702f;

inline fvec sigmoid_v(fvec x) { return fvec(1.0f) / (fvec(1.0f) + xsimd::exp(-x)); }
inline float sigmoid_s(float x) { return 1.0f / (1.0f + std::exp(-x)); }

template <class F>
void run_unary(const float* x, float* y, int64_t n, F&& f) {
  simd::map1(x, y, n, f);
}
}  // namespace

const char* unary_name(Unary op) {
  switch (op) {
    case Unary::neg: return "neg";
    case Unary::exp: return "exp";
    case Unary::log: return "log";
    case Unary::sqrt: return "sqrt";
    case Unary::rsqrt: return "rsqrt";
    case Unary::tanh: return "tanh";
    case Unary::sigmoid: return "sigmoid";
    case Unary::silu: return "silu";
    case Unary::gelu: return "gelu";
    case Unary::quick_gelu: return "quick_gelu";
    case Unary::relu: return "relu";
  }
  return "?";
}

void unary(Unary op, const float* x, float* y, int64_t n) {
  switch (op) {
    case Unary::neg: return run_unary(x, y, n, [](fvec v) { return -v; });
    case Unary::exp: return run_unary(x, y, n, [](fvec v) { return xsimd::exp(v); });
    case Unary::log: return run_unary(x, y, n, [](fvec v) { return xsimd::log(v); });
    case Unary::sqrt: return run_unary(x, y, n, [](fvec v) { return xsimd::sqrt(v); });
    // 1 / sqrt, not the approximate rsqrt instruction: results must match the reference closely.
    case Unary::rsqrt: return run_unary(x, y, n, [](fvec v) { return fvec(1.0f) / xsimd::sqrt(v); });
    case Unary::tanh: return run_unary(x, y, n, [](fvec v) { return xsimd::tanh(v); });
    case Unary::sigmoid: return run_unary(x, y, n, [](fvec v) { return sigmoid_v(v); });
    case Unary::silu: return run_unary(x, y, n, [](fvec v) { return v * sigmoid_v(v); });
    case Unary::gelu:
      return run_unary(x, y, n, [](fvec v) { return fvec(0.5f) * v * (fvec(1.0f) + xsimd::erf(v * fvec(kInvSqrt2))); });
    case Unary::quick_gelu:
      return run_unary(x, y, n, [](fvec v) { return v * sigmoid_v(v * fvec(kQuickGeluAlpha)); });
    case Unary::relu: return run_unary(x, y, n, [](fvec v) { return xsimd::max(v, fvec(0.0f)); });
  }
}

void unary_ref(Unary op, const float* x, float* y, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    const float v = x[i];
    float r = 0.0f;
    switch (op) {
      case Unary::neg: r = -v; break;
      case Unary::exp: r = std::exp(v); break;
      case Unary::log: r = std::log(v); break;
      case Unary::sqrt: r = std::sqrt(v); break;
      case Unary::rsqrt: r = 1.0f / std::sqrt(v); break;
      case Unary::tanh: r = std::tanh(v); break;
      case Unary::sigmoid: r = sigmoid_s(v); break;
      case Unary::silu: r = v * sigmoid_s(v); break;
      case Unary::gelu: r = 0.5f * v * (1.0f + std::erf(v * kInvSqrt2)); break;
      case Unary::quick_gelu: r = v * sigmoid_s(kQuickGeluAlpha * v); break;
      case Unary::relu: r = v > 0.0f ? v : 0.0f; break;
    }
    y[i] = r;
  }
}

void unary_backward(Unary op, const float* xy, const float* d_y, float* d_x, int64_t n) {
  auto run = [&](auto f) { simd::map2(xy, d_y, d_x, n, f); };
  switch (op) {
    case Unary::tanh: return run([](fvec y, fvec d) { return d * (fvec(1.0f) - y * y); });
    case Unary::sigmoid: return run([](fvec y, fvec d) { return d * y * (fvec(1.0f) - y); });
    case Unary::silu:
      return run([](fvec x, fvec d) {
        const fvec s = sigmoid_v(x);
        return d * (s + x * s * (fvec(1.0f) - s));
      });
    case Unary::gelu:
      return run([](fvec x, fvec d) {
        const fvec cdf = fvec(0.5f) * (fvec(1.0f) + xsimd::erf(x * fvec(kInvSqrt2)));
        const fvec pdf = fvec(kInvSqrt2Pi) * xsimd::exp(fvec(-0.5f) * x * x);
        return d * (cdf + x * pdf);
      });
    case Unary::quick_gelu:
      return run([](fvec x, fvec d) {
        const fvec s = sigmoid_v(x * fvec(kQuickGeluAlpha));
        return d * (s + fvec(kQuickGeluAlpha) * x * s * (fvec(1.0f) - s));
      });
    case Unary::relu: return run([](fvec x, fvec d) { return xsimd::select(x > fvec(0.0f), d, fvec(0.0f)); });
    default: unary_backward_ref(op, xy, d_y, d_x, n);
  }
}

void unary_backward_ref(Unary op, const float* xy, const float* d_y, float* d_x, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    const float v = xy[i], d = d_y[i];
    float r = 0.0f;
    switch (op) {
      case Unary::tanh: r = d * (1.0f - v * v); break;
      case Unary::sigmoid: r = d * v * (1.0f - v); break;
      case Unary::silu: {
        const float s = sigmoid_s(v);
        r = d * (s + v * s * (1.0f - s));
        break;
      }
      case Unary::gelu: {
        const float cdf = 0.5f * (1.0f + std::erf(v * kInvSqrt2));
        r = d * (cdf + v * kInvSqrt2Pi * std::exp(-0.5f * v * v));
        break;
      }
      case Unary::quick_gelu: {
        const float s = sigmoid_s(kQuickGeluAlpha * v);
        r = d * (s + kQuickGeluAlpha * v * s * (1.0f - s));
        break;
      }
      case Unary::relu: r = v > 0.0f ? d : 0.0f; break;
      default: r = 0.0f;  // the others are composed in ops/elementwise.cpp
    }
    d_x[i] = r;
  }
}

namespace {
template <class F>
void row_apply(const float* a, int64_t sa, const float* b, int64_t sb, float* y, int64_t n, F f) {
  if (sa && sb) return simd::map2(a, b, y, n, f);
  if (sa && !sb) {
    const fvec bv(*b);
    return simd::map1(a, y, n, [&](fvec v) { return f(v, bv); });
  }
  if (!sa && sb) {
    const fvec av(*a);
    return simd::map1(b, y, n, [&](fvec v) { return f(av, v); });
  }
  alignas(64) float tmp[simd::kWidth];  // both operands broadcast: one value for the whole row
  f(fvec(*a), fvec(*b)).store_aligned(tmp);
  for (int64_t i = 0; i < n; ++i) y[i] = tmp[0];
}
}  // namespace

void binary_row(Binary op, const float* a, int64_t sa, const float* b, int64_t sb, float* y, int64_t n) {
  switch (op) {
    case Binary::add: return row_apply(a, sa, b, sb, y, n, [](fvec u, fvec v) { return u + v; });
    case Binary::sub: return row_apply(a, sa, b, sb, y, n, [](fvec u, fvec v) { return u - v; });
    case Binary::mul: return row_apply(a, sa, b, sb, y, n, [](fvec u, fvec v) { return u * v; });
    case Binary::div: return row_apply(a, sa, b, sb, y, n, [](fvec u, fvec v) { return u / v; });
  }
}

void binary_row_ref(Binary op, const float* a, int64_t sa, const float* b, int64_t sb, float* y, int64_t n) {
  for (int64_t i = 0; i < n; ++i) {
    const float u = a[i * sa], v = b[i * sb];
    switch (op) {
      case Binary::add: y[i] = u + v; break;
      case Binary::sub: y[i] = u - v; break;
      case Binary::mul: y[i] = u * v; break;
      case Binary::div: y[i] = u / v; break;
    }
  }
}

void affine(const float* x, float s, float t, float* y, int64_t n) {
  const fvec sv(s), tv(t);
  simd::map1(x, y, n, [&](fvec v) { return simd::fma(v, sv, tv); });
}
void affine_ref(const float* x, float s, float t, float* y, int64_t n) {
  for (int64_t i = 0; i < n; ++i) y[i] = std::fma(x[i], s, t);
}

void pow_scalar(const float* x, float e, float* y, int64_t n) {
  if (e == 2.0f) return simd::map1(x, y, n, [](fvec v) { return v * v; });
  if (e == 1.0f) return simd::map1(x, y, n, [](fvec v) { return v; });
  const fvec ev(e);
  simd::map1(x, y, n, [&](fvec v) { return xsimd::pow(v, ev); });
}
void pow_scalar_ref(const float* x, float e, float* y, int64_t n) {
  for (int64_t i = 0; i < n; ++i) y[i] = std::pow(x[i], e);
}

void clamp(const float* x, float lo, float hi, float* y, int64_t n) {
  const fvec l(lo), h(hi);
  simd::map1(x, y, n, [&](fvec v) { return xsimd::min(xsimd::max(v, l), h); });
}
void clamp_ref(const float* x, float lo, float hi, float* y, int64_t n) {
  for (int64_t i = 0; i < n; ++i) y[i] = x[i] < lo ? lo : (x[i] > hi ? hi : x[i]);
}

}  // namespace pm::kernels
