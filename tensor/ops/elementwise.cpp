// Elementwise ops with broadcasting, each backward directly under its forward.
// The broadcast loop collapses the output into rows of contiguous elements; along a row each
// operand either advances (stride 1) or repeats one value (stride 0), so every row is one vector
// kernel call (kernels/elementwise.h).
#include "tensor/ops/elementwise.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "tensor/autograd.h"
#include "tensor/kernels/elementwise.h"
#include "tensor/ops/reduce.h"
#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm {

namespace {

constexpr int64_t kChunk = 16384;  // elements per parallel work item (a multiple of any vector width)

// Rows of `inner` output elements; row r reads a at a_off[r] and b at b_off[r].
struct BroadcastPlan {
  Shape out;
  int64_t inner = 1, sa = 1, sb = 1;
  std::vector<int64_t> a_off, b_off;
};

BroadcastPlan plan_broadcast(const Shape& a, const Shape& b, const char* op) {
  BroadcastPlan p;
  p.out = broadcast_shapes(a, b, op);
  const int n = p.out.ndim();
  // Strides of a and b indexed by output dim; 0 where the operand is broadcast.
  std::vector<int64_t> dims, st_a, st_b;
  auto strides_of = [n](const Shape& s, const Shape& out) {
    std::vector<int64_t> st(n, 0);
    int64_t acc = 1;
    for (int i = n - 1; i >= 0; --i) {
      const int j = s.ndim() - n + i;
      if (j < 0) break;
      st[i] = (s[j] == 1 && out[i] != 1) ? 0 : acc;
      acc *= s[j];
    }
    return st;
  };
  const auto full_a = strides_of(a, p.out), full_b = strides_of(b, p.out);
  for (int i = 0; i < n; ++i) {
    if (p.out[i] == 1) continue;  // size-1 dims carry no iteration
    if (!dims.empty() && st_a.back() == full_a[i] * p.out[i] && st_b.back() == full_b[i] * p.out[i]) {
      dims.back() *= p.out[i];  // merge with the previous dim: both operands stay contiguous across
      st_a.back() = full_a[i];
      st_b.back() = full_b[i];
      continue;
    }
    dims.push_back(p.out[i]);
    st_a.push_back(full_a[i]);
    st_b.push_back(full_b[i]);
  }
  if (dims.empty()) {  // one element
    p.a_off = {0};
    p.b_off = {0};
    return p;
  }
  p.inner = dims.back();
  p.sa = st_a.back();
  p.sb = st_b.back();
  PM_DCHECK((p.sa == 0 || p.sa == 1) && (p.sb == 0 || p.sb == 1));
  const int outer_dims = static_cast<int>(dims.size()) - 1;
  int64_t rows = 1;
  for (int i = 0; i < outer_dims; ++i) rows *= dims[i];
  p.a_off.resize(rows);
  p.b_off.resize(rows);
  std::vector<int64_t> idx(outer_dims, 0);
  int64_t oa = 0, ob = 0;
  for (int64_t r = 0; r < rows; ++r) {
    p.a_off[r] = oa;
    p.b_off[r] = ob;
    for (int i = outer_dims - 1; i >= 0; --i) {  // odometer increment
      oa += st_a[i];
      ob += st_b[i];
      if (++idx[i] < dims[i]) break;
      oa -= st_a[i] * dims[i];
      ob -= st_b[i] * dims[i];
      idx[i] = 0;
    }
  }
  return p;
}

// Runs row_fn(a_ptr, b_ptr, out_ptr, n) over the plan, in parallel over (row, chunk) items.
template <class RowFn>
void run_plan(const BroadcastPlan& p, const float* a, const float* b, float* out, RowFn&& row_fn) {
  const int64_t rows = static_cast<int64_t>(p.a_off.size());
  const int64_t chunks = (p.inner + kChunk - 1) / kChunk;
  const int64_t per_item = std::min(p.inner, kChunk);
  parallel_for(rows * chunks, std::max<int64_t>(1, 4 * kChunk / std::max<int64_t>(per_item, 1)),
               [&](int64_t lo, int64_t hi) {
                 for (int64_t item = lo; item < hi; ++item) {
                   const int64_t r = item / chunks, c0 = (item % chunks) * kChunk;
                   const int64_t n = std::min(kChunk, p.inner - c0);
                   row_fn(a + p.a_off[r] + c0 * p.sa, b + p.b_off[r] + c0 * p.sb, out + r * p.inner + c0, n);
                 }
               });
}

Tensor binary_forward(kernels::Binary op, const Tensor& a, const Tensor& b, const char* name) {
  const BroadcastPlan p = plan_broadcast(a.shape(), b.shape(), name);
  Tensor out = Tensor::empty(p.out);
  run_plan(p, a.data(), b.data(), out.data(), [&](const float* pa, const float* pb, float* po, int64_t n) {
    kernels::binary_row(op, pa, p.sa, pb, p.sb, po, n);
  });
  return out;
}

// Unary map over contiguous data, parallel over chunks.
template <class F>
Tensor map_unary(const Tensor& x, F&& f) {
  Tensor out = Tensor::empty(x.shape());
  const float* px = x.data();
  float* po = out.data();
  const int64_t n = x.numel();
  parallel_for((n + kChunk - 1) / kChunk, 4, [&](int64_t lo, int64_t hi) {
    for (int64_t c = lo; c < hi; ++c) {
      const int64_t at = c * kChunk;
      f(px + at, po + at, std::min(kChunk, n - at));
    }
  });
  return out;
}

Tensor unary_forward(kernels::Unary op, const Tensor& x) {
  return map_unary(x, [op](const float* px, float* py, int64_t n) { kernels::unary(op, px, py, n); });
}

// d_x = d_y * op'(saved) with the fused backward kernel; saved is x, or y for sigmoid/tanh.
Tensor unary_backward(kernels::Unary op, const Tensor& saved, const Tensor& d_y) {
  Tensor d_x = Tensor::empty(saved.shape());
  const int64_t n = saved.numel();
  parallel_for((n + kChunk - 1) / kChunk, 4, [&](int64_t lo, int64_t hi) {
    for (int64_t c = lo; c < hi; ++c) {
      const int64_t at = c * kChunk;
      kernels::unary_backward(op, saved.data() + at, d_y.data() + at, d_x.data() + at, std::min(kChunk, n - at));
    }
  });
  return d_x;
}

// Records an activation whose backward is a fused kernel over its input (or output).
Tensor activation(kernels::Unary op, const Tensor& x, bool saves_output) {
  Tensor y = unary_forward(op, x);
  if (needs_record(x)) {
    Tensor saved = saves_output ? y.detach() : x.detach();
    record(y, {&x}, kernels::unary_name(op),
           [op, saved](const Tensor& d, Grads& g) { g.set(0, unary_backward(op, saved, d)); });
  }
  return y;
}

}  // namespace

Tensor add(const Tensor& a, const Tensor& b) {
  Tensor out = binary_forward(kernels::Binary::add, a, b, "add");
  record(out, {&a, &b}, "add", [sa = a.shape(), sb = b.shape()](const Tensor& d, Grads& g) {
    if (g.needs(0)) g.set(0, sum_to(d, sa));
    if (g.needs(1)) g.set(1, sum_to(d, sb));
  });
  return out;
}

Tensor sub(const Tensor& a, const Tensor& b) {
  Tensor out = binary_forward(kernels::Binary::sub, a, b, "sub");
  record(out, {&a, &b}, "sub", [sa = a.shape(), sb = b.shape()](const Tensor& d, Grads& g) {
    if (g.needs(0)) g.set(0, sum_to(d, sa));
    if (g.needs(1)) g.set(1, sum_to(neg(d), sb));
  });
  return out;
}

Tensor mul(const Tensor& a, const Tensor& b) {
  Tensor out = binary_forward(kernels::Binary::mul, a, b, "mul");
  if (needs_record(a, b)) {
    // Each input's gradient reads the other input: save only what a needed gradient reads.
    Tensor saved_a = b.requires_grad() ? a.detach() : Tensor();
    Tensor saved_b = a.requires_grad() ? b.detach() : Tensor();
    record(out, {&a, &b}, "mul", [saved_a, saved_b, sa = a.shape(), sb = b.shape()](const Tensor& d, Grads& g) {
      if (g.needs(0)) g.set(0, sum_to(mul(d, saved_b), sa));
      if (g.needs(1)) g.set(1, sum_to(mul(d, saved_a), sb));
    });
  }
  return out;
}

Tensor div(const Tensor& a, const Tensor& b) {
  Tensor out = binary_forward(kernels::Binary::div, a, b, "div");
  if (needs_record(a, b)) {
    Tensor saved_b = b.detach(), saved_out = b.requires_grad() ? out.detach() : Tensor();
    record(out, {&a, &b}, "div", [sa = a.shape(), saved_b, saved_out](const Tensor& d, Grads& g) {
      if (g.needs(0)) g.set(0, sum_to(div(d, saved_b), sa));
      // d(a/b)/db = -(a/b)/b = -out/b
      if (g.needs(1)) g.set(1, sum_to(neg(div(mul(d, saved_out), saved_b)), saved_b.shape()));
    });
  }
  return out;
}

Tensor add(const Tensor& a, float s) {
  Tensor out = map_unary(a, [s](const float* x, float* y, int64_t n) { kernels::affine(x, 1.0f, s, y, n); });
  record(out, {&a}, "add_scalar", [](const Tensor& d, Grads& g) { g.set(0, d); });
  return out;
}

Tensor mul(const Tensor& a, float s) {
  Tensor out = map_unary(a, [s](const float* x, float* y, int64_t n) { kernels::affine(x, s, 0.0f, y, n); });
  record(out, {&a}, "mul_scalar", [s](const Tensor& d, Grads& g) { g.set(0, mul(d, s)); });
  return out;
}

Tensor rsub(float s, const Tensor& a) {
  Tensor out = map_unary(a, [s](const float* x, float* y, int64_t n) { kernels::affine(x, -1.0f, s, y, n); });
  record(out, {&a}, "rsub_scalar", [](const Tensor& d, Grads& g) { g.set(0, neg(d)); });
  return out;
}

Tensor rdiv(float s, const Tensor& a) {
  Tensor out = div(Tensor::scalar(s), a.detach());
  if (needs_record(a)) {
    // d(s/a)/da = -(s/a)/a
    record(out, {&a}, "rdiv_scalar", [saved_a = a.detach(), saved_out = out.detach()](const Tensor& d, Grads& g) {
      g.set(0, neg(div(mul(d, saved_out), saved_a)));
    });
  }
  return out;
}

Tensor neg(const Tensor& x) {
  Tensor out = unary_forward(kernels::Unary::neg, x);
  record(out, {&x}, "neg", [](const Tensor& d, Grads& g) { g.set(0, neg(d)); });
  return out;
}

Tensor exp(const Tensor& x) {
  Tensor out = unary_forward(kernels::Unary::exp, x);
  if (needs_record(x))
    record(out, {&x}, "exp", [y = out.detach()](const Tensor& d, Grads& g) { g.set(0, mul(d, y)); });
  return out;
}

Tensor log(const Tensor& x) {
  Tensor out = unary_forward(kernels::Unary::log, x);
  if (needs_record(x))
    record(out, {&x}, "log", [sx = x.detach()](const Tensor& d, Grads& g) { g.set(0, div(d, sx)); });
  return out;
}

Tensor sin(const Tensor& x) {
  Tensor out = map_unary(x, [](const float* px, float* py, int64_t n) {
    for (int64_t i = 0; i < n; ++i) py[i] = std::sin(px[i]);
  });
  if (needs_record(x))
    record(out, {&x}, "sin", [sx = x.detach()](const Tensor& d, Grads& g) { g.set(0, mul(d, cos(sx))); });
  return out;
}

Tensor cos(const Tensor& x) {
  Tensor out = map_unary(x, [](const float* px, float* py, int64_t n) {
    for (int64_t i = 0; i < n; ++i) py[i] = std::cos(px[i]);
  });
  if (needs_record(x))
    record(out, {&x}, "cos", [sx = x.detach()](const Tensor& d, Grads& g) { g.set(0, neg(mul(d, sin(sx)))); });
  return out;
}

Tensor sqrt(const Tensor& x) {
  Tensor out = unary_forward(kernels::Unary::sqrt, x);
  if (needs_record(x))  // d sqrt(x) = 0.5 / sqrt(x)
    record(out, {&x}, "sqrt", [y = out.detach()](const Tensor& d, Grads& g) { g.set(0, mul(div(d, y), 0.5f)); });
  return out;
}

Tensor rsqrt(const Tensor& x) {
  Tensor out = unary_forward(kernels::Unary::rsqrt, x);
  if (needs_record(x))  // d x^-1/2 = -0.5 x^-1/2 / x
    record(out, {&x}, "rsqrt", [y = out.detach(), sx = x.detach()](const Tensor& d, Grads& g) {
      g.set(0, mul(div(mul(d, y), sx), -0.5f));
    });
  return out;
}

Tensor pow(const Tensor& x, float e) {
  Tensor out = map_unary(x, [e](const float* px, float* py, int64_t n) { kernels::pow_scalar(px, e, py, n); });
  if (needs_record(x))  // d x^e = e x^(e-1)
    record(out, {&x}, "pow", [sx = x.detach(), e](const Tensor& d, Grads& g) { g.set(0, mul(mul(d, pow(sx, e - 1.0f)), e)); });
  return out;
}

Tensor tanh(const Tensor& x) { return activation(kernels::Unary::tanh, x, true); }
Tensor sigmoid(const Tensor& x) { return activation(kernels::Unary::sigmoid, x, true); }
Tensor silu(const Tensor& x) { return activation(kernels::Unary::silu, x, false); }
Tensor gelu(const Tensor& x) { return activation(kernels::Unary::gelu, x, false); }
Tensor quick_gelu(const Tensor& x) { return activation(kernels::Unary::quick_gelu, x, false); }
Tensor relu(const Tensor& x) { return activation(kernels::Unary::relu, x, false); }

Tensor clamp(const Tensor& x, float lo, float hi) {
  PM_CHECK(lo <= hi, "clamp: expected lo <= hi, got lo ", lo, " and hi ", hi);
  Tensor out = map_unary(x, [lo, hi](const float* px, float* py, int64_t n) { kernels::clamp(px, lo, hi, py, n); });
  if (needs_record(x)) {
    record(out, {&x}, "clamp", [sx = x.detach(), lo, hi](const Tensor& d, Grads& g) {
      Tensor inside = Tensor::empty(sx.shape());
      for (int64_t i = 0; i < sx.numel(); ++i)
        inside.data()[i] = (sx.data()[i] >= lo && sx.data()[i] <= hi) ? 1.0f : 0.0f;
      g.set(0, mul(d, inside));
    });
  }
  return out;
}

Tensor where(const Tensor& cond, const Tensor& a, const Tensor& b) {
  // Composed: cond' = (cond != 0) as 0/1; out = cond' * a + (1 - cond') * b computed exactly as a
  // select, so infinities in the unselected operand do not leak into the result.
  Tensor sel = Tensor::empty(cond.shape());
  for (int64_t i = 0; i < cond.numel(); ++i) sel.data()[i] = cond.data()[i] != 0.0f ? 1.0f : 0.0f;
  const Shape out_shape = broadcast_shapes(broadcast_shapes(cond.shape(), a.shape(), "where"), b.shape(), "where");
  Tensor sel_full, a_full, b_full;
  {
    NoGradGuard no_grad;
    sel_full = broadcast_to(sel, out_shape);
    a_full = broadcast_to(a, out_shape);
    b_full = broadcast_to(b, out_shape);
  }
  Tensor out = Tensor::empty(out_shape);
  for (int64_t i = 0; i < out.numel(); ++i)
    out.data()[i] = sel_full.data()[i] != 0.0f ? a_full.data()[i] : b_full.data()[i];
  record(out, {&a, &b}, "where", [sel_full, sa = a.shape(), sb = b.shape()](const Tensor& d, Grads& g) {
    if (g.needs(0)) g.set(0, sum_to(mul(d, sel_full), sa));
    if (g.needs(1)) g.set(1, sum_to(mul(d, rsub(1.0f, sel_full)), sb));
  });
  return out;
}

Tensor mask_mul(const Tensor& x, const Tensor& mask) { return mul(x, mask.detach()); }

}  // namespace pm
