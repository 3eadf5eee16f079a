// dropout: the mask draw, the forward, and its hand-written backward directly beneath.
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
  Tensor mask = Tensor::empty(x.shape());  // 1 / 0, then keep · scale
  gen.bernoulli(mask.data(), mask.numel(), 1.0f - p);
  Tensor y = Tensor::empty(x.shape());
  kernels::dropout_forward(x.data(), mask.data(), scale, y.data(), x.numel());
  record(y, {&x}, "dropout", [mask](const Tensor& d_y, Grads& g) {
    Tensor d_x = Tensor::empty(mask.shape());
    kernels::dropout_backward(d_y.data(), mask.data(), d_x.data(), mask.numel());
    g.set(0, d_x);
  });
  return y;
}

}  // namespace pm
