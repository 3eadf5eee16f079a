// Shape helpers and the one out-of-line piece of check.h.
#include "tensor/shape.h"

#include <algorithm>

#include "tensor/check.h"

namespace pm {

namespace detail {
void throw_dcheck(const char* cond, const char* file, int line) {
  throw Error(concat("internal check failed: ", cond, " at ", file, ":", line));
}
}  // namespace detail

Shape::Shape(std::initializer_list<int64_t> dims) : Shape(std::span<const int64_t>(dims.begin(), dims.size())) {}

Shape::Shape(std::span<const int64_t> dims) {
  PM_CHECK(dims.size() <= static_cast<size_t>(kMaxDims), "Shape: at most ", kMaxDims, " dims, got ",
           dims.size());
  for (int64_t d : dims) {
    PM_CHECK(d >= 0, "Shape: dims must be non-negative, got ", d);
    d_[n_++] = d;
  }
}

int64_t Shape::size(int d) const { return d_[normalize_dim(d, n_, "Shape::size")]; }

int64_t Shape::numel() const { return prod(0, n_); }

int64_t Shape::prod(int begin, int end) const {
  int64_t p = 1;
  for (int i = begin; i < end; ++i) p *= d_[i];
  return p;
}

void Shape::push_back(int64_t d) {
  PM_CHECK(n_ < kMaxDims, "Shape: at most ", kMaxDims, " dims");
  PM_CHECK(d >= 0, "Shape: dims must be non-negative, got ", d);
  d_[n_++] = d;
}

std::string Shape::str() const {
  std::string s = "[";
  for (int i = 0; i < n_; ++i) {
    if (i) s += ", ";
    s += std::to_string(d_[i]);
  }
  return s + "]";
}

bool operator==(const Shape& a, const Shape& b) {
  return a.n_ == b.n_ && std::equal(a.begin(), a.end(), b.begin());
}

std::ostream& operator<<(std::ostream& os, const Shape& s) { return os << s.str(); }

int normalize_dim(int dim, int ndim, const char* op) {
  const int lo = ndim == 0 ? -1 : -ndim, hi = ndim == 0 ? 0 : ndim - 1;
  PM_CHECK(dim >= lo && dim <= hi, op, ": dim ", dim, " is out of range for a tensor with ", ndim,
           " dims (expected a dim in [", lo, ", ", hi, "])");
  return dim < 0 ? dim + std::max(ndim, 1) : dim;
}

Shape broadcast_shapes(const Shape& a, const Shape& b, const char* op) {
  const int n = std::max(a.ndim(), b.ndim());
  std::vector<int64_t> out(n);
  for (int i = 0; i < n; ++i) {
    const int ia = a.ndim() - n + i, ib = b.ndim() - n + i;
    const int64_t da = ia >= 0 ? a[ia] : 1, db = ib >= 0 ? b[ib] : 1;
    PM_CHECK(da == db || da == 1 || db == 1, op, ": shapes ", a, " and ", b,
             " cannot be broadcast (dim ", i, " is ", da, " versus ", db, ")");
    out[i] = da == 1 ? db : da;
  }
  return Shape(out);
}

}  // namespace pm
