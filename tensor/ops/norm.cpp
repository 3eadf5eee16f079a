// layer_norm: shape checks, the forward kernel, and its hand-written backward directly beneath.
// Not here: the vector kernels (tensor/kernels/norm.cpp) or the LayerNorm module (nn/).
//
// Dimension letters: R rows (all dims but the last, flattened), D the normalised width.
#include "tensor/ops/norm.h"

#include "tensor/autograd.h"
#include "tensor/kernels/norm.h"

namespace pm {

Tensor layer_norm(const Tensor& x, const Tensor& weight, const Tensor& bias, float eps) {
  PM_CHECK(x.ndim() >= 1, "layer_norm: expected x with at least 1 dim (..., D), got a scalar");
  const int64_t D = x.size(-1);
  PM_CHECK(D > 0, "layer_norm: expected a non-empty last dim, got x of shape ", x.shape());
  const int64_t R = x.numel() / D;
  if (weight.defined())
    PM_CHECK(weight.shape() == Shape{D}, "layer_norm: expected weight of shape ", Shape{D}, ", got ",
             weight.shape(), " (x is ", x.shape(), ")");
  if (bias.defined())
    PM_CHECK(bias.shape() == Shape{D}, "layer_norm: expected bias of shape ", Shape{D}, ", got ", bias.shape(),
             " (x is ", x.shape(), ")");
  PM_CHECK(eps >= 0.0f, "layer_norm: expected eps >= 0, got ", eps);

  Tensor y = Tensor::empty(x.shape());          // (..., D)
  Tensor mean = Tensor::empty(Shape{R});        // (R)
  Tensor rstd = Tensor::empty(Shape{R});        // (R)
  kernels::layer_norm_forward(x.data(), weight.defined() ? weight.data() : nullptr,
                              bias.defined() ? bias.data() : nullptr, y.data(), mean.data(), rstd.data(), R, D,
                              eps);

  // Backward. Inputs: 0 x, 1 weight, 2 bias. d_bias needs only d_y; d_x and d_weight need x and
  // the row statistics; only d_x needs the weight itself.
  const bool need_x = x.defined() && x.requires_grad();
  const bool need_w = weight.defined() && weight.requires_grad();
  if (!needs_record({&x, &weight, &bias})) return y;
  Tensor x_saved = (need_x || need_w) ? x.detach() : Tensor();
  Tensor w_saved = (need_x && weight.defined()) ? weight.detach() : Tensor();
  record(y, {&x, &weight, &bias}, "layer_norm",
         [x_saved, w_saved, mean, rstd, R, D](const Tensor& d_y, Grads& g) {
           Tensor d_x = g.needs(0) ? Tensor::empty(x_saved.shape()) : Tensor();
           Tensor d_w = g.needs(1) ? Tensor::empty(Shape{D}) : Tensor();
           Tensor d_b = g.needs(2) ? Tensor::empty(Shape{D}) : Tensor();
           const bool stats = d_x.defined() || d_w.defined();
           if (stats) {
             kernels::layer_norm_backward(d_y.data(), x_saved.data(), mean.data(), rstd.data(),
                                          w_saved.defined() ? w_saved.data() : nullptr,
                                          d_x.defined() ? d_x.data() : nullptr, d_w.defined() ? d_w.data() : nullptr,
                                          d_b.defined() ? d_b.data() : nullptr, R, D);
           } else {
             // Only d_bias: the column sums of d_y, without touching x (which was not saved).
             kernels::layer_norm_backward(d_y.data(), d_y.data(), mean.data(), rstd.data(), nullptr, nullptr,
                                          nullptr, d_b.data(), R, D);
           }
           if (d_x.defined()) g.set(0, d_x);
           if (d_w.defined()) g.set(1, d_w);
           if (d_b.defined()) g.set(2, d_b);
         });
  return y;
}

}  // namespace pm
