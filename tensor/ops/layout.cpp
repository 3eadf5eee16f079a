// Layout ops: reshapes (views), permute, concat/split, slicing, padding, and the index lookups
// (index_select, embedding, gather), each backward directly under its forward.
// Not here: arithmetic of any kind. These ops only move values; their backwards move gradients back
// (index lookups add them, since one source element may be read many times).
//
// Dims are generic in this file (any op takes any rank); comments use B batch, T frames, H heads,
// E head width for the shapes the models actually send through, and N rows, D width for tables.
// All checks run before any parallel region: an exception must never leave an OpenMP region.
#include "tensor/ops/layout.h"

#include <algorithm>
#include <cstring>
#include <numeric>

#include "tensor/autograd.h"
#include "tensor/parallel.h"
#include "tensor/simd.h"

namespace pm {

namespace {

constexpr int kMaxDims = Shape::kMaxDims;

// Grain sizes for parallel_for, in floats moved per chunk: below this, threads cost more than they save.
constexpr int64_t kCopyGrainFloats = 1 << 15;

// Row-major strides of a shape, in floats.
void row_major_strides(const Shape& s, int64_t* strides) {
  int64_t st = 1;
  for (int d = s.ndim() - 1; d >= 0; --d) {
    strides[d] = st;
    st *= s[d];
  }
}

// Walks a multi-index over `n` dims in row-major order and keeps the matching offset into a
// strided buffer, so the inner loops of permute and pad never divide.
struct Odometer {
  int n = 0;
  int64_t size[kMaxDims] = {};
  int64_t stride[kMaxDims] = {};
  int64_t idx[kMaxDims] = {};
  int64_t offset = 0;

  // Positions the odometer at row-major position `flat`.
  void seek(int64_t flat) {
    offset = 0;
    for (int d = n - 1; d >= 0; --d) {
      idx[d] = flat % size[d];
      flat /= size[d];
      offset += idx[d] * stride[d];
    }
  }
  void next() {
    for (int d = n - 1; d >= 0; --d) {
      offset += stride[d];
      if (++idx[d] < size[d]) return;
      offset -= idx[d] * stride[d];
      idx[d] = 0;
    }
  }
};

// dst[0..n) += src[0..n). One add per element, so it has the bits of the scalar loop; the serial
// scatter written out in the tests is its oracle.
inline void add_row(float* dst, const float* src, int64_t n) {
  simd::map2(dst, src, dst, n, [](simd::fvec a, simd::fvec b) { return a + b; });
}

// The parallel_for grain, in items, for items of `floats_per_item` floats each.
inline int64_t copy_grain(int64_t floats_per_item) {
  return std::max<int64_t>(1, kCopyGrainFloats / std::max<int64_t>(floats_per_item, 1));
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Reshapes: views through Tensor::reshape, which records their (reshape-back) backward.

Tensor reshape(const Tensor& x, const std::vector<int64_t>& dims) {
  int infer_at = -1;
  int64_t known = 1;
  for (size_t i = 0; i < dims.size(); ++i) {
    if (dims[i] == -1) {
      PM_CHECK(infer_at < 0, "reshape: expected at most one -1 dim, got -1 at positions ", infer_at, " and ", i);
      infer_at = static_cast<int>(i);
    } else {
      PM_CHECK(dims[i] >= 0, "reshape: expected dims >= 0 or one -1, got ", dims[i], " at position ", i);
      known *= dims[i];
    }
  }
  std::vector<int64_t> out = dims;
  if (infer_at >= 0) {
    PM_CHECK(known != 0 && x.numel() % known == 0, "reshape: cannot infer the -1 dim: shape ", x.shape(), " has ",
             x.numel(), " values, expected a multiple of ", known, " (the product of the other dims)");
    out[infer_at] = x.numel() / known;
  }
  return x.reshape(Shape(out));
}

Tensor unsqueeze(const Tensor& x, int dim) {
  const int n = x.ndim();
  PM_CHECK(dim >= -(n + 1) && dim <= n, "unsqueeze: expected a dim in [", -(n + 1), ", ", n, "] for shape ",
           x.shape(), ", got ", dim);
  if (dim < 0) dim += n + 1;
  std::vector<int64_t> out = x.shape().vec();
  out.insert(out.begin() + dim, 1);
  return x.reshape(Shape(out));
}

Tensor squeeze(const Tensor& x, int dim) {
  dim = normalize_dim(dim, x.ndim(), "squeeze");
  PM_CHECK(x.ndim() > 0, "squeeze: expected a tensor with at least 1 dim, got a scalar");
  PM_CHECK(x.size(dim) == 1, "squeeze: expected dim ", dim, " of size 1, got ", x.size(dim), " (shape ", x.shape(),
           ")");
  std::vector<int64_t> out = x.shape().vec();
  out.erase(out.begin() + dim);
  return x.reshape(Shape(out));
}

Tensor flatten(const Tensor& x, int start_dim, int end_dim) {
  if (x.ndim() == 0) return x.reshape(Shape{1});  // as torch.flatten: a scalar becomes [1]
  const int s = normalize_dim(start_dim, x.ndim(), "flatten"), e = normalize_dim(end_dim, x.ndim(), "flatten");
  PM_CHECK(s <= e, "flatten: expected start_dim <= end_dim, got ", start_dim, " and ", end_dim, " (shape ",
           x.shape(), ")");
  std::vector<int64_t> out;
  for (int d = 0; d < s; ++d) out.push_back(x.size(d));
  out.push_back(x.shape().prod(s, e + 1));
  for (int d = e + 1; d < x.ndim(); ++d) out.push_back(x.size(d));
  return x.reshape(Shape(out));
}

// ---------------------------------------------------------------------------------------------
// permute: out dim i is in dim order[i].
//
// The plan first drops size-1 dims and merges output dims that are also adjacent (and in order) in
// the input, so e.g. (B,T,H,E)->(B,H,T,E) becomes a 4-d walk with contiguous E rows, and a
// transpose of (B,T,D) over the last two dims becomes a batch of 2-d transposes. Then:
//   - if the innermost output dim is contiguous in the input: memcpy of rows;
//   - otherwise: tiled 2-d transposes between the output dim that is contiguous in the input (J) and
//     the innermost output dim (L), so both reads and writes stay within a few cache lines.

namespace {

struct PermutePlan {
  int n = 0;
  int64_t size[kMaxDims] = {};       // per output dim
  int64_t in_stride[kMaxDims] = {};  // the input stride of that output dim
};

PermutePlan plan_permute(const Shape& in, const std::vector<int>& order) {
  int64_t in_strides[kMaxDims];
  row_major_strides(in, in_strides);
  PermutePlan p;
  for (int src : order) {
    if (in[src] == 1) continue;  // a size-1 dim never moves memory
    if (p.n > 0 && p.in_stride[p.n - 1] == in_strides[src] * in[src]) {
      // src follows the previous output dim in the input too: one dim of the product size.
      p.size[p.n - 1] *= in[src];
      p.in_stride[p.n - 1] = in_strides[src];
    } else {
      p.size[p.n] = in[src];
      p.in_stride[p.n] = in_strides[src];
      ++p.n;
    }
  }
  if (p.n == 0) {  // every dim had size 1 (or there were none)
    p.n = 1;
    p.size[0] = 1;
    p.in_stride[0] = 1;
  }
  return p;
}

// Copies the permuted `src` into contiguous `dst` by the plan. Parallel over output rows / tiles:
// each chunk writes its own part of dst.
void permute_copy(const float* src, float* dst, const PermutePlan& p) {
  const int n = p.n;
  const int64_t row = p.size[n - 1];
  if (p.in_stride[n - 1] == 1) {
    // Contiguous inner rows.
    const int64_t rows = std::accumulate(p.size, p.size + n - 1, int64_t{1}, std::multiplies<>());
    parallel_for(rows, copy_grain(row), [&](int64_t r0, int64_t r1) {
      Odometer odo;
      odo.n = n - 1;
      std::copy(p.size, p.size + n - 1, odo.size);
      std::copy(p.in_stride, p.in_stride + n - 1, odo.stride);
      odo.seek(r0);
      for (int64_t r = r0; r < r1; ++r, odo.next())
        std::memcpy(dst + r * row, src + odo.offset, static_cast<size_t>(row) * sizeof(float));
    });
    return;
  }
  // Tiled transposes between J (contiguous in the input) and L = n - 1 (contiguous in the output).
  // One always exists: the input's innermost non-unit dim is some output dim with stride 1.
  int J = 0;
  while (p.in_stride[J] != 1) ++J;
  const int L = n - 1;
  int64_t out_strides[kMaxDims];
  {
    int64_t st = 1;
    for (int d = n - 1; d >= 0; --d) out_strides[d] = st, st *= p.size[d];
  }
  // The other dims, walked by an odometer over (input offset) and a second over (output offset).
  Odometer rest_in, rest_out;
  for (int d = 0; d < L; ++d) {
    if (d == J) continue;
    rest_in.size[rest_in.n] = p.size[d], rest_in.stride[rest_in.n++] = p.in_stride[d];
    rest_out.size[rest_out.n] = p.size[d], rest_out.stride[rest_out.n++] = out_strides[d];
  }
  const int64_t rest = std::accumulate(rest_in.size, rest_in.size + rest_in.n, int64_t{1}, std::multiplies<>());
  constexpr int64_t kTile = 16;
  const int64_t A = p.size[J], Bn = p.size[L];
  const int64_t a_tiles = (A + kTile - 1) / kTile;
  const int64_t in_b = p.in_stride[L], out_a = out_strides[J];
  parallel_for(rest * a_tiles, copy_grain(kTile * Bn), [&](int64_t w0, int64_t w1) {
    Odometer oi = rest_in, oo = rest_out;
    for (int64_t w = w0; w < w1; ++w) {
      const int64_t r = w / a_tiles, a0 = (w % a_tiles) * kTile, a1 = std::min(A, a0 + kTile);
      oi.seek(r);
      oo.seek(r);
      const float* s = src + oi.offset;
      float* t = dst + oo.offset;
      for (int64_t b0 = 0; b0 < Bn; b0 += kTile) {
        const int64_t b1 = std::min(Bn, b0 + kTile);
        for (int64_t a = a0; a < a1; ++a)
          for (int64_t b = b0; b < b1; ++b) t[a * out_a + b] = s[a + b * in_b];
      }
    }
  });
}

// Permutes x (no recording): the forward and the backward share it.
Tensor permuted(const Tensor& x, const std::vector<int>& order) {
  Shape out_shape;
  for (int src : order) out_shape.push_back(x.size(src));
  Tensor out = Tensor::empty(out_shape);
  if (out.numel() > 0) permute_copy(x.data(), out.data(), plan_permute(x.shape(), order));
  return out;
}

}  // namespace

Tensor permute(const Tensor& x, const std::vector<int>& order) {
  const int n = x.ndim();
  PM_CHECK(static_cast<int>(order.size()) == n, "permute: expected an order of ", n, " dims for shape ", x.shape(),
           ", got ", order.size());
  std::vector<int> norm(n);
  std::vector<bool> seen(n, false);
  for (int i = 0; i < n; ++i) {
    norm[i] = normalize_dim(order[i], n, "permute");
    PM_CHECK(!seen[norm[i]], "permute: expected each dim once, got dim ", norm[i], " twice");
    seen[norm[i]] = true;
  }
  Tensor out = permuted(x, norm);
  std::vector<int> inverse(n);
  for (int i = 0; i < n; ++i) inverse[norm[i]] = i;
  record(out, {&x}, "permute", [inverse](const Tensor& d, Grads& g) { g.set(0, permuted(d, inverse)); });
  return out;
}

Tensor transpose(const Tensor& x, int dim0, int dim1) {
  const int n = x.ndim();
  dim0 = normalize_dim(dim0, n, "transpose");
  dim1 = normalize_dim(dim1, n, "transpose");
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::swap(order[dim0], order[dim1]);
  return permute(x, order);
}

// ---------------------------------------------------------------------------------------------
// concat / split / narrow

namespace {

Tensor concat_node(const std::vector<Tensor>& xs, int dim) {
  const Shape& first = xs[0].shape();
  Shape out_shape = first;
  std::vector<int64_t> starts(xs.size()), lengths(xs.size());
  int64_t total = 0;
  for (size_t i = 0; i < xs.size(); ++i) {
    starts[i] = total;
    lengths[i] = xs[i].size(dim);
    total += lengths[i];
  }
  out_shape[dim] = total;
  Tensor out = Tensor::empty(out_shape);
  const int64_t outer = out_shape.prod(0, dim), inner = out_shape.prod(dim + 1, out_shape.ndim());
  const int64_t out_row = total * inner;
  if (out.numel() > 0) {
    // Parallel over outer slabs: each writes its own row of the output.
    parallel_for(outer, copy_grain(out_row), [&](int64_t o0, int64_t o1) {
      for (int64_t o = o0; o < o1; ++o)
        for (size_t i = 0; i < xs.size(); ++i) {
          const int64_t len = lengths[i] * inner;
          std::memcpy(out.data() + o * out_row + starts[i] * inner, xs[i].data() + o * len,
                      static_cast<size_t>(len) * sizeof(float));
        }
    });
  }
  std::vector<const Tensor*> inputs;
  for (const Tensor& x : xs) inputs.push_back(&x);
  record(out, inputs, "concat", [dim, starts, lengths](const Tensor& d, Grads& g) {
    for (size_t i = 0; i < starts.size(); ++i)
      if (g.needs(static_cast<int>(i))) g.set(static_cast<int>(i), d.narrow(dim, starts[i], lengths[i]));
  });
  return out;
}

}  // namespace

Tensor concat(const std::vector<Tensor>& xs, int dim) {
  PM_CHECK(!xs.empty(), "concat: expected at least one tensor, got none");
  const Shape& first = xs[0].shape();
  PM_CHECK(first.ndim() > 0, "concat: expected tensors with at least 1 dim, got a scalar");
  dim = normalize_dim(dim, first.ndim(), "concat");
  for (size_t i = 1; i < xs.size(); ++i) {
    const Shape& s = xs[i].shape();
    bool ok = s.ndim() == first.ndim();
    for (int d = 0; ok && d < s.ndim(); ++d) ok = d == dim || s[d] == first[d];
    PM_CHECK(ok, "concat: expected tensor ", i, " to match tensor 0 (shape ", first, ") in every dim but ", dim,
             ", got shape ", s);
  }
  return concat_node(xs, dim);
}

std::vector<Tensor> split(const Tensor& x, const std::vector<int64_t>& sizes, int dim) {
  PM_CHECK(x.ndim() > 0, "split: expected a tensor with at least 1 dim, got a scalar");
  dim = normalize_dim(dim, x.ndim(), "split");
  int64_t total = 0;
  for (int64_t s : sizes) {
    PM_CHECK(s >= 0, "split: expected non-negative sizes, got ", s);
    total += s;
  }
  PM_CHECK(total == x.size(dim), "split: expected sizes summing to dim ", dim, " of size ", x.size(dim),
           " (shape ", x.shape(), "), got a sum of ", total);
  std::vector<Tensor> out;
  int64_t start = 0;
  for (int64_t s : sizes) {
    out.push_back(x.narrow(dim, start, s));
    start += s;
  }
  return out;
}

Tensor narrow(const Tensor& x, int dim, int64_t start, int64_t length) { return x.narrow(dim, start, length); }

// ---------------------------------------------------------------------------------------------
// slice: x[..., start:end:step, ...]. Steps of 1 are a narrow; other steps copy every step-th slab.

namespace {
// Copies the slabs start, start+step, ... of `dim` between the big tensor (shape `big`) and the
// small one (the sliced shape), in the direction `scatter` says. Slabs never overlap (step > 0).
void copy_strided_slabs(const float* src, float* dst, const Shape& big, int dim, int64_t start, int64_t step,
                        int64_t count, bool scatter) {
  const int64_t outer = big.prod(0, dim), inner = big.prod(dim + 1, big.ndim());
  parallel_for(outer, copy_grain(count * inner), [&](int64_t o0, int64_t o1) {
    for (int64_t o = o0; o < o1; ++o)
      for (int64_t k = 0; k < count; ++k) {
        const int64_t big_at = (o * big[dim] + start + k * step) * inner, small_at = (o * count + k) * inner;
        if (scatter)
          std::memcpy(dst + big_at, src + small_at, static_cast<size_t>(inner) * sizeof(float));
        else
          std::memcpy(dst + small_at, src + big_at, static_cast<size_t>(inner) * sizeof(float));
      }
  });
}
}  // namespace

Tensor slice(const Tensor& x, int dim, int64_t start, int64_t end, int64_t step) {
  PM_CHECK(x.ndim() > 0, "slice: expected a tensor with at least 1 dim, got a scalar");
  dim = normalize_dim(dim, x.ndim(), "slice");
  PM_CHECK(step > 0, "slice: expected a positive step, got ", step);
  const int64_t size = x.size(dim);
  // Python's rules: negative bounds count from the end, then both clamp to [0, size].
  if (start < 0) start += size;
  if (end < 0) end += size;
  start = std::clamp<int64_t>(start, 0, size);
  end = std::clamp<int64_t>(end, 0, size);
  const int64_t count = end > start ? (end - start + step - 1) / step : 0;
  if (step == 1 || count <= 1) return x.narrow(dim, start, count);
  const Shape in_shape = x.shape();
  Shape out_shape = in_shape;
  out_shape[dim] = count;
  Tensor out = Tensor::empty(out_shape);
  copy_strided_slabs(x.data(), out.data(), in_shape, dim, start, step, count, false);
  record(out, {&x}, "slice", [in_shape, dim, start, step, count](const Tensor& d, Grads& g) {
    Tensor d_x = Tensor::zeros(in_shape);
    copy_strided_slabs(d.data(), d_x.data(), in_shape, dim, start, step, count, true);
    g.set(0, d_x);
  });
  return out;
}

// ---------------------------------------------------------------------------------------------
// pad: F.pad with a constant. The input sits as a box inside the output; backward cuts the box out.

namespace {
// Copies the box of shape `small` at offsets `before` inside a tensor of shape `big`, from the small
// tensor into the big one (`into_big`) or back. Parallel over the box's rows: disjoint writes.
void copy_box(const float* src, float* dst, const Shape& small, const Shape& big, const int64_t* before,
              bool into_big) {
  const int n = small.ndim();
  if (small.numel() == 0) return;
  if (n == 0) {
    *dst = *src;
    return;
  }
  int64_t big_strides[kMaxDims];
  row_major_strides(big, big_strides);
  int64_t base = 0;
  for (int d = 0; d < n; ++d) base += before[d] * big_strides[d];
  Odometer rows;
  rows.n = n - 1;
  for (int d = 0; d < n - 1; ++d) rows.size[d] = small[d], rows.stride[d] = big_strides[d];
  const int64_t row = small[n - 1], n_rows = small.numel() / row;
  parallel_for(n_rows, copy_grain(row), [&](int64_t r0, int64_t r1) {
    Odometer odo = rows;
    odo.seek(r0);
    for (int64_t r = r0; r < r1; ++r, odo.next()) {
      const int64_t big_at = base + odo.offset, small_at = r * row;
      std::memcpy(dst + (into_big ? big_at : small_at), src + (into_big ? small_at : big_at),
                  static_cast<size_t>(row) * sizeof(float));
    }
  });
}
}  // namespace

Tensor pad(const Tensor& x, const std::vector<int64_t>& pads, float value) {
  const int n = x.ndim();
  PM_CHECK(pads.size() % 2 == 0 && pads.size() <= 2 * static_cast<size_t>(n),
           "pad: expected an even number of pads, at most 2 per dim (", 2 * n, " for shape ", x.shape(), "), got ",
           pads.size());
  Shape out_shape = x.shape();
  int64_t before[kMaxDims] = {};
  for (size_t i = 0; i < pads.size(); ++i) {
    PM_CHECK(pads[i] >= 0, "pad: expected non-negative pads, got ", pads[i], " at position ", i);
    const int d = n - 1 - static_cast<int>(i / 2);
    if (i % 2 == 0) before[d] = pads[i];
    out_shape[d] += pads[i];
  }
  const Shape in_shape = x.shape();
  Tensor out = Tensor::full(out_shape, value);
  copy_box(x.data(), out.data(), in_shape, out_shape, before, true);
  std::vector<int64_t> offsets(before, before + n);
  record(out, {&x}, "pad", [in_shape, out_shape, offsets](const Tensor& d, Grads& g) {
    Tensor d_x = Tensor::empty(in_shape);
    copy_box(d.data(), d_x.data(), in_shape, out_shape, offsets.data(), false);
    g.set(0, d_x);
  });
  return out;
}

// ---------------------------------------------------------------------------------------------
// Index lookups. Their backwards add into a zero tensor, because an index may repeat. To stay
// deterministic without atomics, each worker owns a set of destination elements and visits the
// indices that reach them in index order; no two workers ever write the same element.

namespace {

// Rows of a (outer, size, inner) tensor at `idx` along the middle dim, or (backward) the sum of
// the gradient rows back into them.
void select_rows(const float* src, float* dst, int64_t outer, int64_t size, int64_t inner,
                 const std::vector<int64_t>& idx) {
  const int64_t n = static_cast<int64_t>(idx.size());
  parallel_for(outer * n, copy_grain(inner), [&](int64_t w0, int64_t w1) {
    for (int64_t w = w0; w < w1; ++w) {
      const int64_t o = w / n, j = w % n;
      std::memcpy(dst + w * inner, src + (o * size + idx[j]) * inner, static_cast<size_t>(inner) * sizeof(float));
    }
  });
}

void scatter_add_rows(const float* d_out, float* d_x, int64_t outer, int64_t size, int64_t inner,
                      const std::vector<int64_t>& idx) {
  const int64_t n = static_cast<int64_t>(idx.size());
  if (outer >= 2 * num_threads() || inner < 2 * simd::kWidth) {
    // Parallel over outer slabs: slab o of d_x is written only from slab o of d_out, in index order.
    parallel_for(outer, copy_grain(n * inner), [&](int64_t o0, int64_t o1) {
      for (int64_t o = o0; o < o1; ++o)
        for (int64_t j = 0; j < n; ++j)
          add_row(d_x + (o * size + idx[j]) * inner, d_out + (o * n + j) * inner, inner);
    });
  } else {
    // Few slabs (dim 0, the embedding case): parallel over column ranges of the rows instead; each
    // column range sees every index, in index order.
    parallel_for(inner, std::max<int64_t>(simd::kWidth, copy_grain(outer * n)), [&](int64_t c0, int64_t c1) {
      for (int64_t o = 0; o < outer; ++o)
        for (int64_t j = 0; j < n; ++j)
          add_row(d_x + (o * size + idx[j]) * inner + c0, d_out + (o * n + j) * inner + c0, c1 - c0);
    });
  }
}

}  // namespace

Tensor index_select(const Tensor& x, int dim, const IndexTensor& index) {
  PM_CHECK(x.ndim() > 0, "index_select: expected a tensor with at least 1 dim, got a scalar");
  dim = normalize_dim(dim, x.ndim(), "index_select");
  PM_CHECK(index.shape.ndim() == 1, "index_select: expected a 1-d index, got shape ", index.shape);
  const Shape in_shape = x.shape();
  const int64_t size = in_shape[dim];
  for (int64_t v : index.values)
    PM_CHECK(v >= 0 && v < size, "index_select: index ", v, " out of range for dim ", dim, " of size ", size,
             " (shape ", in_shape, ")");
  Shape out_shape = in_shape;
  out_shape[dim] = index.numel();
  Tensor out = Tensor::empty(out_shape);
  const int64_t outer = in_shape.prod(0, dim), inner = in_shape.prod(dim + 1, in_shape.ndim());
  if (out.numel() > 0) select_rows(x.data(), out.data(), outer, size, inner, index.values);
  record(out, {&x}, "index_select", [in_shape, outer, size, inner, idx = index.values](const Tensor& d, Grads& g) {
    Tensor d_x = Tensor::zeros(in_shape);
    if (d.numel() > 0) scatter_add_rows(d.data(), d_x.data(), outer, size, inner, idx);
    g.set(0, d_x);
  });
  return out;
}

// Composed: index_select of rows, then a reshape to index.shape + (D).
Tensor embedding(const Tensor& weight, const IndexTensor& index) {
  PM_CHECK(weight.ndim() == 2, "embedding: expected a (N, D) table, got shape ", weight.shape());
  PM_CHECK(index.shape.ndim() < Shape::kMaxDims, "embedding: expected an index with at most ", Shape::kMaxDims - 1,
           " dims, got shape ", index.shape);
  const int64_t rows = weight.size(0);
  for (int64_t v : index.values)
    PM_CHECK(v >= 0 && v < rows, "embedding: index ", v, " out of range for a table of ", rows, " rows");
  std::vector<int64_t> out_dims = index.shape.vec();
  out_dims.push_back(weight.size(1));
  const IndexTensor flat(Shape{index.numel()}, index.values);
  return index_select(weight, 0, flat).reshape(Shape(out_dims));
}

// gather: out[..., j, ...] = x[..., index[..., j, ...], ...] along `dim`.
// Work is split into lines: a line fixes every coordinate but `dim` (the index's outer coords
// before dim, inner coords after it) and runs over j. Lines read and write disjoint elements of
// out, and in backward of d_x, so lines can run in parallel and each adds in j order.
namespace {

struct GatherPlan {
  int64_t outer = 1, J = 1, Q = 1;  // index as (outer, J, Q)
  int64_t x_dim_stride = 1;         // stride of `dim` in x
  Odometer outer_x, inner_x;        // x offsets of the outer / inner coordinates
};

GatherPlan plan_gather(const Shape& x, const Shape& index, int dim) {
  int64_t xs[kMaxDims];
  row_major_strides(x, xs);
  GatherPlan p;
  p.outer = index.prod(0, dim);
  p.J = index[dim];
  p.Q = index.prod(dim + 1, index.ndim());
  p.x_dim_stride = xs[dim];
  for (int d = 0; d < dim; ++d) p.outer_x.size[p.outer_x.n] = index[d], p.outer_x.stride[p.outer_x.n++] = xs[d];
  for (int d = dim + 1; d < index.ndim(); ++d)
    p.inner_x.size[p.inner_x.n] = index[d], p.inner_x.stride[p.inner_x.n++] = xs[d];
  return p;
}

// Runs f(x_line, line) for every line, where x_line is the x offset of the line's j = 0 element
// without the dim term, and line = o * Q + q (the index offset of j = 0 is o * J * Q + q).
template <class F>
void for_each_gather_line(const GatherPlan& p, F&& f) {
  const int64_t lines = p.outer * p.Q;
  parallel_for(lines, copy_grain(p.J), [&](int64_t l0, int64_t l1) {
    Odometer oo = p.outer_x, oq = p.inner_x;
    oo.seek(l0 / p.Q);
    oq.seek(l0 % p.Q);
    for (int64_t l = l0, q = l0 % p.Q; l < l1; ++l) {
      f(oo.offset + oq.offset, l);
      oq.next();  // wraps to offset 0 after the last inner coordinate
      if (++q == p.Q) q = 0, oo.next();
    }
  });
}

}  // namespace

Tensor gather(const Tensor& x, int dim, const IndexTensor& index) {
  PM_CHECK(x.ndim() > 0, "gather: expected a tensor with at least 1 dim, got a scalar");
  dim = normalize_dim(dim, x.ndim(), "gather");
  PM_CHECK(index.shape.ndim() == x.ndim(), "gather: expected an index with ", x.ndim(), " dims (as x, shape ",
           x.shape(), "), got shape ", index.shape);
  for (int d = 0; d < x.ndim(); ++d)
    PM_CHECK(d == dim || index.shape[d] <= x.size(d), "gather: expected index.size(", d, ") <= ", x.size(d),
             " (x shape ", x.shape(), "), got index shape ", index.shape);
  const int64_t size = x.size(dim);
  for (int64_t v : index.values)
    PM_CHECK(v >= 0 && v < size, "gather: index ", v, " out of range for dim ", dim, " of size ", size, " (shape ",
             x.shape(), ")");
  const Shape in_shape = x.shape();
  const GatherPlan plan = plan_gather(in_shape, index.shape, dim);
  Tensor out = Tensor::empty(index.shape);
  if (out.numel() > 0) {
    const float* xd = x.data();
    float* od = out.data();
    const int64_t* idx = index.values.data();
    for_each_gather_line(plan, [&](int64_t x_line, int64_t l) {
      const int64_t at = (l / plan.Q) * plan.J * plan.Q + l % plan.Q;
      for (int64_t j = 0; j < plan.J; ++j) od[at + j * plan.Q] = xd[x_line + idx[at + j * plan.Q] * plan.x_dim_stride];
    });
  }
  record(out, {&x}, "gather", [in_shape, plan, idx_values = index.values](const Tensor& d, Grads& g) {
    Tensor d_x = Tensor::zeros(in_shape);
    if (d.numel() > 0) {
      const float* dd = d.data();
      float* dx = d_x.data();
      const int64_t* idx = idx_values.data();
      for_each_gather_line(plan, [&](int64_t x_line, int64_t l) {
        const int64_t at = (l / plan.Q) * plan.J * plan.Q + l % plan.Q;
        for (int64_t j = 0; j < plan.J; ++j) dx[x_line + idx[at + j * plan.Q] * plan.x_dim_stride] += dd[at + j * plan.Q];
      });
    }
    g.set(0, d_x);
  });
  return out;
}

}  // namespace pm
