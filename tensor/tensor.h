// Tensor: a float32 N-d array, row-major and always contiguous, with shared ownership and the
// autograd hooks of the reverse-mode tape (autograd.h). Views that cost nothing (reshape, narrow on
// dim 0) share storage; every other layout change materialises a new tensor.
// Not here: ops (tensor/ops/*.h, all included by tensor/ops.h) and kernels (tensor/kernels/).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tensor/check.h"
#include "tensor/shape.h"

namespace pm {

class Node;
class Generator;

// 64-byte-aligned float buffer. Capacity is rounded up to whole cache lines, so vector kernels may
// read (never write) up to the next 64-byte boundary.
class Storage {
 public:
  explicit Storage(int64_t size);
  ~Storage();
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;
  float* data() { return data_; }
  int64_t size() const { return size_; }

 private:
  float* data_ = nullptr;
  int64_t size_ = 0;
  size_t bytes_ = 0;  // capacity, a size class of the buffer cache
};

// Large freed buffers are cached for reuse (see tensor.cpp). These return the cache to the system
// and report its size.
void release_cached_buffers();
size_t cached_buffer_bytes();

struct TensorImpl {
  std::shared_ptr<Storage> storage;
  int64_t offset = 0;  // in floats
  Shape shape;
  // Autograd: a tensor requires grad if it is a trainable leaf or was computed from one.
  bool requires_grad = false;
  std::shared_ptr<Node> grad_fn;            // the node that produced it; null for leaves
  std::weak_ptr<Node> grad_accumulator;     // leaves only: the node that adds into `grad`
  std::shared_ptr<TensorImpl> grad;         // leaves only; may be a view into a flat buffer
};

class Tensor {
 public:
  Tensor() = default;
  explicit Tensor(std::shared_ptr<TensorImpl> impl) : impl_(std::move(impl)) {}

  // Factories. empty() leaves the values uninitialised.
  static Tensor empty(const Shape& shape);
  static Tensor zeros(const Shape& shape);
  static Tensor ones(const Shape& shape);
  static Tensor full(const Shape& shape, float value);
  static Tensor scalar(float value) { return full(Shape{}, value); }
  static Tensor from_vector(const Shape& shape, const std::vector<float>& values);
  static Tensor arange(int64_t n);  // 0, 1, ..., n-1 as floats, shape [n]
  // Standard normal / uniform [0, 1) draws from a counter-based generator (random.h).
  static Tensor randn(const Shape& shape, Generator& gen);
  static Tensor rand(const Shape& shape, Generator& gen);

  bool defined() const { return impl_ != nullptr; }
  const Shape& shape() const { return checked().shape; }
  int ndim() const { return shape().ndim(); }
  int64_t numel() const { return shape().numel(); }
  int64_t size(int d) const { return shape().size(d); }
  float* data() { return checked().storage->data() + impl_->offset; }
  const float* data() const { return checked().storage->data() + impl_->offset; }
  float item() const;  // the single value of a one-element tensor
  std::vector<float> to_vector() const;
  // True when both share a buffer (views, detach).
  bool shares_storage(const Tensor& other) const;

  // A tensor sharing this one's values, outside the graph.
  Tensor detach() const;
  // A deep copy; it is recorded on the tape like any op (gradient passes through).
  Tensor clone() const;
  // Cheap views, recorded on the tape.
  Tensor reshape(const Shape& shape) const;  // one dim may be -1 via reshape(x, dims) in ops
  Tensor narrow(int dim, int64_t start, int64_t length) const;  // view if dim is the outer dim

  // Writes that bypass the tape: allowed on tensors that do not require grad, or under no_grad
  // (optimizer updates). They throw when they would corrupt a recorded graph.
  void fill_(float value);
  void copy_(const Tensor& src);

  // Autograd.
  bool requires_grad() const { return checked().requires_grad; }
  // Marks a leaf as trainable (true) or frozen (false). Only leaves may be changed.
  Tensor& set_requires_grad(bool on);
  bool is_leaf() const { return checked().grad_fn == nullptr; }
  const std::shared_ptr<Node>& grad_fn() const { return checked().grad_fn; }
  // The accumulated gradient of a leaf; undefined until a backward reaches it.
  Tensor grad() const;
  // Installs the buffer that gradients accumulate into (for flat parameter buffers).
  void set_grad(const Tensor& g);
  // Zeroes the gradient in place (keeps its buffer).
  void zero_grad();
  // Reverse-mode pass from this tensor. A scalar uses seed 1; otherwise pass a seed gradient of
  // the same shape. Saved tensors are freed as the pass runs unless retain_graph is set.
  void backward(const Tensor& seed = Tensor(), bool retain_graph = false) const;

  TensorImpl* impl() const { return impl_.get(); }
  const std::shared_ptr<TensorImpl>& impl_ptr() const { return impl_; }

 private:
  TensorImpl& checked() const {
    PM_CHECK(impl_ != nullptr, "use of an undefined tensor");
    return *impl_;
  }
  std::shared_ptr<TensorImpl> impl_;
};

// Integer index tensor (for embedding lookups, gather, index_select). Row-major int64 values.
struct IndexTensor {
  Shape shape;
  std::vector<int64_t> values;

  IndexTensor() = default;
  IndexTensor(const Shape& s, std::vector<int64_t> v);
  int64_t numel() const { return static_cast<int64_t>(values.size()); }
};

// Human-readable summary: shape and the first values.
std::string describe(const Tensor& t, int max_values = 8);

}  // namespace pm
