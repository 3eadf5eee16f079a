// Elementwise vector kernels over contiguous float arrays, each with its scalar reference.
// The vector versions run every element, tail included, through the same vector code
// (simd::map1/map2), so an element's bits never depend on where a thread's chunk starts.
#pragma once

#include <cstdint>

namespace pm::kernels {

enum class Unary {
  neg, exp, log, sqrt, rsqrt, tanh, sigmoid, silu, gelu, quick_gelu, relu,
};
const char* unary_name(Unary op);

// y[i] = op(x[i]); y may alias x.
void unary(Unary op, const float* x, float* y, int64_t n);
void unary_ref(Unary op, const float* x, float* y, int64_t n);

// d_x[i] = d_y[i] * op'(x[i]) for the activations with fused backwards (silu, gelu, quick_gelu,
// sigmoid, tanh, relu). sigmoid and tanh take their outputs y in place of x.
void unary_backward(Unary op, const float* x_or_y, const float* d_y, float* d_x, int64_t n);
void unary_backward_ref(Unary op, const float* x_or_y, const float* d_y, float* d_x, int64_t n);

enum class Binary { add, sub, mul, div };

// One broadcast row: y[i] = a[i * sa] op b[i * sb] for i < n, with sa, sb in {0, 1}.
void binary_row(Binary op, const float* a, int64_t sa, const float* b, int64_t sb, float* y, int64_t n);
void binary_row_ref(Binary op, const float* a, int64_t sa, const float* b, int64_t sb, float* y, int64_t n);

// y[i] = x[i] * s + t (scalar forms of add and mul), y[i] = pow(x[i], e), clamp to [lo, hi].
void affine(const float* x, float s, float t, float* y, int64_t n);
void affine_ref(const float* x, float s, float t, float* y, int64_t n);
void pow_scalar(const float* x, float e, float* y, int64_t n);
void pow_scalar_ref(const float* x, float e, float* y, int64_t n);
void clamp(const float* x, float lo, float hi, float* y, int64_t n);
void clamp_ref(const float* x, float lo, float hi, float* y, int64_t n);

}  // namespace pm::kernels
