// Shape: the dimensions of a row-major tensor, PyTorch's dim order, up to kMaxDims dims.
// A fixed-capacity value type (no heap), so ops can build shapes freely. Not a stride descriptor:
// priormdm tensors are always contiguous.
#pragma once

#include <cstdint>
#include <initializer_list>
#include <ostream>
#include <span>
#include <string>
#include <vector>

namespace pm {

class Shape {
 public:
  static constexpr int kMaxDims = 8;

  Shape() = default;
  Shape(std::initializer_list<int64_t> dims);
  explicit Shape(std::span<const int64_t> dims);
  explicit Shape(const std::vector<int64_t>& dims) : Shape(std::span<const int64_t>(dims)) {}

  int ndim() const { return n_; }
  int64_t operator[](int i) const { return d_[i]; }
  int64_t& operator[](int i) { return d_[i]; }
  // Dimension d, where a negative d counts from the end (PyTorch's convention).
  int64_t size(int d) const;
  int64_t numel() const;
  // Product of dims [begin, end).
  int64_t prod(int begin, int end) const;
  const int64_t* begin() const { return d_; }
  const int64_t* end() const { return d_ + n_; }
  void push_back(int64_t d);
  std::vector<int64_t> vec() const { return {begin(), end()}; }
  std::string str() const;

  friend bool operator==(const Shape& a, const Shape& b);
  friend bool operator!=(const Shape& a, const Shape& b) { return !(a == b); }

 private:
  int64_t d_[kMaxDims] = {};
  int n_ = 0;
};

std::ostream& operator<<(std::ostream& os, const Shape& s);

// Maps a possibly negative dim into [0, ndim); throws with the op's name if out of range.
int normalize_dim(int dim, int ndim, const char* op);

// The broadcast of two shapes under NumPy/PyTorch rules; throws naming the op if incompatible.
Shape broadcast_shapes(const Shape& a, const Shape& b, const char* op);

}  // namespace pm
