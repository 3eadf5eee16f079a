// Elementwise ops with NumPy/PyTorch broadcasting, each with its backward (elementwise.cpp).
// Binary ops broadcast their operands; their backward sums the gradient back to each input's shape.
#pragma once

#include "tensor/tensor.h"

namespace pm {

Tensor add(const Tensor& a, const Tensor& b);
Tensor sub(const Tensor& a, const Tensor& b);
Tensor mul(const Tensor& a, const Tensor& b);
Tensor div(const Tensor& a, const Tensor& b);
// Scalar forms.
Tensor add(const Tensor& a, float s);
Tensor mul(const Tensor& a, float s);
Tensor rsub(float s, const Tensor& a);  // s - a
Tensor rdiv(float s, const Tensor& a);  // s / a

Tensor neg(const Tensor& x);
Tensor exp(const Tensor& x);
Tensor log(const Tensor& x);
Tensor sqrt(const Tensor& x);
Tensor rsqrt(const Tensor& x);
Tensor pow(const Tensor& x, float exponent);
Tensor sin(const Tensor& x);  // scalar loops: for small geometric graphs (joint recovery), not hot paths
Tensor cos(const Tensor& x);
Tensor tanh(const Tensor& x);
Tensor sigmoid(const Tensor& x);
Tensor silu(const Tensor& x);        // x * sigmoid(x)
Tensor gelu(const Tensor& x);        // exact: 0.5 x (1 + erf(x / sqrt 2)), PyTorch's default
Tensor quick_gelu(const Tensor& x);  // x * sigmoid(1.702 x), CLIP's activation
Tensor relu(const Tensor& x);
Tensor clamp(const Tensor& x, float lo, float hi);  // gradient 1 inside [lo, hi], 0 outside

// where(cond, a, b): a where cond != 0, else b; all three broadcast. cond gets no gradient.
Tensor where(const Tensor& cond, const Tensor& a, const Tensor& b);
// x * mask for a mask that never receives a gradient (inpainting masks, padding masks).
Tensor mask_mul(const Tensor& x, const Tensor& mask);

inline Tensor operator+(const Tensor& a, const Tensor& b) { return add(a, b); }
inline Tensor operator-(const Tensor& a, const Tensor& b) { return sub(a, b); }
inline Tensor operator*(const Tensor& a, const Tensor& b) { return mul(a, b); }
inline Tensor operator/(const Tensor& a, const Tensor& b) { return div(a, b); }
inline Tensor operator-(const Tensor& a) { return neg(a); }
inline Tensor operator+(const Tensor& a, float s) { return add(a, s); }
inline Tensor operator-(const Tensor& a, float s) { return add(a, -s); }
inline Tensor operator*(const Tensor& a, float s) { return mul(a, s); }
inline Tensor operator/(const Tensor& a, float s) { return mul(a, 1.0f / s); }
inline Tensor operator*(float s, const Tensor& a) { return mul(a, s); }
inline Tensor operator+(float s, const Tensor& a) { return add(a, s); }
inline Tensor operator-(float s, const Tensor& a) { return rsub(s, a); }

}  // namespace pm
