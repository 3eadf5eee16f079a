// dropout: the mask's counters, the forward, and its hand-written backward directly beneath.
// Not here: the random numbers themselves (tensor/random.cpp) or the Dropout module (nn/).
#include "tensor/ops/random_ops.h"

#include "tensor/autograd.h"
#include "tensor/kernels/dropout.h"

namespace pm {

Tensor dropout(const Tensor& x, float p, bool training, Generator& gen) {
  PM_CHECK(p >= 0.0f && p <= 1.0f, "dropout: expected a probability p in [0, 1], got ", p);
  if (!training || p == 0.0f) return x;  // the identity: no copy, no node
  // p == 1 keeps nothing; scale 0 (not 1/0) makes the output and its gradient exact zeros. The
  // mask is still drawn so the generator advances the same way for every p.
  const float scale = p < 1.0f ? 1.0f / (1.0f - p) : 0.0f;
  // The mask is never stored: its counters are reserved (the generator advances as a draw of
  // x.numel() values would) and the forward and the backward recompute it.
  const kernels::DropoutMask mask{gen.seed(), gen.reserve(x.numel()), 1.0f - p, scale};
  Tensor y = Tensor::empty(x.shape());
  kernels::apply_dropout(mask, x.data(), y.data(), x.numel());
  const Shape shape = x.shape();
  record(y, {&x}, "dropout", [mask, shape](const Tensor& d_y, Grads& g) {
    Tensor d_x = Tensor::empty(shape);
    kernels::apply_dropout(mask, d_y.data(), d_x.data(), d_x.numel());
    g.set(0, d_x);
  });
  return y;
}

}  // namespace pm
