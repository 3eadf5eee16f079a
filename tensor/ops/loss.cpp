// mse_loss and masked_mse_loss: shape checks, the sums, and the hand-written backwards directly
// beneath. Both return shape [] and accumulate in double (tensor/kernels/loss.cpp). The mask never
// gets a gradient; pred and target both may.
#include "tensor/ops/loss.h"

#include <vector>

#include "tensor/autograd.h"
#include "tensor/kernels/loss.h"

namespace pm {

namespace {

// The mask broadcast to `shape`, materialised (a mask of that shape already is returned as is).
Tensor expand_mask(const Tensor& mask, const Shape& shape) {
  if (mask.shape() == shape) return mask.detach();
  const int nd = shape.ndim(), off = nd - mask.ndim();
  // Stride of the mask along each output dim; 0 where the mask broadcasts.
  std::vector<int64_t> stride(nd, 0);
  for (int d = mask.ndim() - 1, s = 1; d >= 0; --d) {
    stride[d + off] = mask.shape()[d] == 1 ? 0 : s;
    s *= static_cast<int>(mask.shape()[d]);
  }
  Tensor out = Tensor::empty(shape);
  const float* src = mask.data();
  float* dst = out.data();
  std::vector<int64_t> idx(nd, 0);
  int64_t at = 0;  // the mask offset of idx
  for (int64_t i = 0, n = shape.numel(); i < n; ++i) {
    dst[i] = src[at];
    for (int d = nd - 1; d >= 0; --d) {  // odometer step, keeping `at` in sync
      at += stride[d];
      if (++idx[d] < shape[d]) break;
      at -= stride[d] * shape[d];
      idx[d] = 0;
    }
  }
  return out;
}

// Records the backward shared by both losses: d_pred = c · w ⊙ (pred − target) · d_out, and
// d_target = −d_pred, with c = 2 / denominator. w (the expanded mask) may be undefined.
void record_sq_diff(Tensor& out, const Tensor& pred, const Tensor& target, const Tensor& w, double denom,
                    const char* name) {
  if (!needs_record(pred, target)) return;
  Tensor p = pred.detach(), t = target.detach();
  record(out, {&pred, &target}, name, [p, t, w, denom](const Tensor& d_out, Grads& g) {
    const float c = denom != 0.0 ? static_cast<float>(2.0 * d_out.item() / denom) : 0.0f;
    Tensor d_p = g.needs(0) ? Tensor::empty(p.shape()) : Tensor();
    Tensor d_t = g.needs(1) ? Tensor::empty(p.shape()) : Tensor();
    kernels::scaled_diff(p.data(), t.data(), w.defined() ? w.data() : nullptr, c,
                         d_p.defined() ? d_p.data() : nullptr, d_t.defined() ? d_t.data() : nullptr, p.numel());
    if (d_p.defined()) g.set(0, d_p);
    if (d_t.defined()) g.set(1, d_t);
  });
}

}  // namespace

Tensor mse_loss(const Tensor& pred, const Tensor& target) {
  PM_CHECK(pred.shape() == target.shape(), "mse_loss: expected target of shape ", pred.shape(),
           " (the shape of pred), got ", target.shape());
  PM_CHECK(pred.numel() > 0, "mse_loss: expected non-empty inputs, got shape ", pred.shape());
  const double n = static_cast<double>(pred.numel());
  const double s = kernels::sq_diff_sum(pred.data(), target.data(), nullptr, pred.numel());
  Tensor out = Tensor::scalar(static_cast<float>(s / n));
  record_sq_diff(out, pred, target, Tensor(), n, "mse_loss");
  return out;
}

Tensor masked_mse_loss(const Tensor& pred, const Tensor& target, const Tensor& mask) {
  PM_CHECK(pred.shape() == target.shape(), "masked_mse_loss: expected target of shape ", pred.shape(),
           " (the shape of pred), got ", target.shape());
  bool fits = mask.ndim() <= pred.ndim();
  for (int d = 1; fits && d <= mask.ndim(); ++d)
    fits = mask.size(-d) == 1 || mask.size(-d) == pred.size(-d);
  PM_CHECK(fits, "masked_mse_loss: expected a mask broadcastable to pred's shape ", pred.shape(), ", got ",
           mask.shape());
  Tensor w = expand_mask(mask, pred.shape());  // (pred's shape), constant
  const double denom = kernels::sum_double(w.data(), w.numel());
  const double s = kernels::sq_diff_sum(pred.data(), target.data(), w.data(), pred.numel());
  // An all-zero mask selects nothing: the loss is 0 (not 0/0), and so is its gradient.
  Tensor out = Tensor::scalar(denom != 0.0 ? static_cast<float>(s / denom) : 0.0f);
  record_sq_diff(out, pred, target, w, denom, "masked_mse_loss");
  return out;
}

}  // namespace pm
