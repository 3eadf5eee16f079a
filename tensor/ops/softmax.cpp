// softmax and log_softmax over any dim: shape handling, the kernels, and the hand-written
// backwards directly beneath. Both save only their output (the probabilities, or log-probabilities),
// which is all the backward reads. Not here: the kernels (tensor/kernels/softmax.cpp).
//
// The input is viewed as (O, N, I) around the softmax dim: O outer, N the dim itself, I inner.
// A line of all -inf (a fully masked attention row) gives softmax 0 and log_softmax -inf, with a
// zero gradient, instead of NaN.
#include "tensor/ops/softmax.h"

#include "tensor/autograd.h"
#include "tensor/kernels/softmax.h"

namespace pm {

namespace {

Tensor softmax_impl(const Tensor& x, int dim, bool log, const char* name) {
  PM_CHECK(x.ndim() >= 1, name, ": expected a tensor with at least 1 dim, got a scalar");
  dim = normalize_dim(dim, x.ndim(), name);
  const Shape& s = x.shape();
  const int64_t O = s.prod(0, dim), N = s[dim], I = s.prod(dim + 1, s.ndim());
  Tensor y = Tensor::empty(s);
  kernels::softmax_forward(x.data(), y.data(), O, N, I, log);
  if (!needs_record(x)) return y;
  Tensor y_saved = y.detach();
  record(y, {&x}, name, [y_saved, O, N, I, log](const Tensor& d_y, Grads& g) {
    Tensor d_x = Tensor::empty(y_saved.shape());
    kernels::softmax_backward(y_saved.data(), d_y.data(), d_x.data(), O, N, I, log);
    g.set(0, d_x);
  });
  return y;
}

}  // namespace

Tensor softmax(const Tensor& x, int dim) { return softmax_impl(x, dim, false, "softmax"); }

Tensor log_softmax(const Tensor& x, int dim) { return softmax_impl(x, dim, true, "log_softmax"); }

}  // namespace pm
