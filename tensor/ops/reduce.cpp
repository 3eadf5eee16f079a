// Reductions with their backwards. Several reduced dims are handled as successive single-run
// reductions over (outer, R, inner) views, innermost run first.
#include "tensor/ops/reduce.h"

#include <algorithm>

#include "tensor/autograd.h"
#include "tensor/kernels/reduce.h"
#include "tensor/ops/elementwise.h"

namespace pm {

namespace {

// Sorted, de-duplicated, non-negative dims; empty input means all dims.
std::vector<int> normalize_dims(const std::vector<int>& dims, int ndim, const char* op) {
  std::vector<int> out;
  if (dims.empty()) {
    for (int i = 0; i < ndim; ++i) out.push_back(i);
    return out;
  }
  for (int d : dims) out.push_back(normalize_dim(d, ndim, op));
  std::sort(out.begin(), out.end());
  PM_CHECK(std::adjacent_find(out.begin(), out.end()) == out.end(), op, ": dim listed twice");
  return out;
}

Shape reduced_shape(const Shape& in, const std::vector<int>& dims, bool keepdim) {
  Shape out;
  for (int i = 0; i < in.ndim(); ++i) {
    const bool reduced = std::binary_search(dims.begin(), dims.end(), i);
    if (!reduced)
      out.push_back(in[i]);
    else if (keepdim)
      out.push_back(1);
  }
  return out;
}

// Sum over dims (sorted) without recording; the result keeps the reduced dims as size 1.
Tensor sum_keepdim_raw(const Tensor& x, const std::vector<int>& dims) {
  Tensor cur = x;
  Shape shape = x.shape();
  // Walk contiguous runs of reduced dims from the innermost.
  int i = static_cast<int>(dims.size()) - 1;
  while (i >= 0) {
    int hi = dims[i], lo = hi;
    while (i > 0 && dims[i - 1] == lo - 1) lo = dims[--i];
    --i;
    const int64_t outer = shape.prod(0, lo), r = shape.prod(lo, hi + 1), inner = shape.prod(hi + 1, shape.ndim());
    Shape next = shape;
    for (int d = lo; d <= hi; ++d) next[d] = 1;
    Tensor out = Tensor::empty(next);
    if (r == 1)
      std::copy(cur.data(), cur.data() + cur.numel(), out.data());
    else
      kernels::sum_axis(cur.data(), out.data(), outer, r, inner);
    cur = out;
    shape = next;
  }
  if (cur.impl() == x.impl()) cur = x.detach();
  return cur;
}

Tensor sum_impl(const Tensor& x, const std::vector<int>& dims_in, bool keepdim, float scale, const char* name) {
  const std::vector<int> dims = normalize_dims(dims_in, x.ndim(), name);
  Tensor kept = sum_keepdim_raw(x, dims);
  if (scale != 1.0f)
    for (int64_t i = 0; i < kept.numel(); ++i) kept.data()[i] *= scale;
  const Shape out_shape = reduced_shape(x.shape(), dims, keepdim);
  Tensor out = kept.shares_storage(x) ? kept.clone() : kept;
  out = out.detach().reshape(out_shape);
  if (needs_record(x)) {
    const Shape in_shape = x.shape(), kept_shape = kept.shape();
    record(out, {&x}, name, [in_shape, kept_shape, scale](const Tensor& d, Grads& g) {
      Tensor b = broadcast_to(d.reshape(kept_shape), in_shape);
      g.set(0, scale != 1.0f ? mul(b, scale) : b);
    });
  }
  return out;
}

}  // namespace

Tensor sum(const Tensor& x, const std::vector<int>& dims, bool keepdim) {
  return sum_impl(x, dims, keepdim, 1.0f, "sum");
}

Tensor sum(const Tensor& x) { return sum(x, {}, false); }

Tensor mean(const Tensor& x, const std::vector<int>& dims, bool keepdim) {
  const std::vector<int> nd = normalize_dims(dims, x.ndim(), "mean");
  int64_t count = 1;
  for (int d : nd) count *= x.shape()[d];
  PM_CHECK(count > 0, "mean: cannot average over an empty dim (shape ", x.shape(), ")");
  return sum_impl(x, nd, keepdim, 1.0f / static_cast<float>(count), "mean");
}

Tensor mean(const Tensor& x) { return mean(x, {}, false); }

namespace {
struct MaxResult {
  Tensor values;
  IndexTensor index;
  Shape kept_shape;
};
MaxResult max_raw(const Tensor& x, int dim, const char* op) {
  PM_CHECK(x.ndim() > 0, op, ": expected a tensor with at least 1 dim, got a scalar");
  dim = normalize_dim(dim, x.ndim(), op);
  const Shape& s = x.shape();
  PM_CHECK(s[dim] > 0, op, ": cannot reduce an empty dim (shape ", s, ")");
  Shape kept = s;
  kept[dim] = 1;
  MaxResult r{Tensor::empty(kept), IndexTensor(kept, std::vector<int64_t>(kept.numel())), kept};
  kernels::max_axis(x.data(), r.values.data(), r.index.values.data(), s.prod(0, dim), s[dim], s.prod(dim + 1, s.ndim()));
  return r;
}
}  // namespace

Tensor max(const Tensor& x, int dim, bool keepdim) {
  MaxResult r = max_raw(x, dim, "max");
  const int d = normalize_dim(dim, x.ndim(), "max");
  Tensor out = r.values.reshape(reduced_shape(x.shape(), {d}, keepdim));
  if (needs_record(x)) {
    const Shape in_shape = x.shape();
    record(out, {&x}, "max", [in_shape, d, index = std::move(r.index)](const Tensor& dy, Grads& g) {
      // Scatter each output's gradient to the position of its first maximum.
      Tensor dx = Tensor::zeros(in_shape);
      const int64_t rr = in_shape[d], inner = in_shape.prod(d + 1, in_shape.ndim());
      for (int64_t k = 0; k < index.numel(); ++k) {
        const int64_t o = k / inner, i = k % inner;
        dx.data()[(o * rr + index.values[k]) * inner + i] = dy.data()[k];
      }
      g.set(0, dx);
    });
  }
  return out;
}

IndexTensor argmax(const Tensor& x, int dim, bool keepdim) {
  MaxResult r = max_raw(x, dim, "argmax");
  const int d = normalize_dim(dim, x.ndim(), "argmax");
  r.index.shape = reduced_shape(x.shape(), {d}, keepdim);
  return r.index;
}

Tensor sum_to(const Tensor& g, const Shape& shape) {
  if (g.shape() == shape) return g;
  const Shape& gs = g.shape();
  PM_CHECK(gs.ndim() >= shape.ndim(), "sum_to: cannot reduce shape ", gs, " to ", shape);
  const int lead = gs.ndim() - shape.ndim();
  std::vector<int> dims;
  for (int i = 0; i < gs.ndim(); ++i) {
    if (i < lead) {
      dims.push_back(i);
      continue;
    }
    const int64_t want = shape[i - lead];
    PM_CHECK(want == gs[i] || want == 1, "sum_to: cannot reduce shape ", gs, " to ", shape);
    if (want == 1 && gs[i] != 1) dims.push_back(i);
  }
  Tensor s = dims.empty() ? g : sum(g, dims, /*keepdim=*/true);
  return s.reshape(shape);
}

Tensor broadcast_to(const Tensor& x, const Shape& shape) {
  PM_CHECK(broadcast_shapes(x.shape(), shape, "broadcast_to") == shape, "broadcast_to: cannot broadcast shape ",
           x.shape(), " to ", shape);
  if (x.shape() == shape) return x;
  Tensor out;
  {
    NoGradGuard no_grad;
    out = add(x, Tensor::zeros(shape));
  }
  record(out, {&x}, "broadcast_to", [xs = x.shape()](const Tensor& d, Grads& g) { g.set(0, sum_to(d, xs)); });
  return out;
}

}  // namespace pm
