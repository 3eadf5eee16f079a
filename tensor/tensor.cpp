// Tensor storage, factories, and the views that share a buffer.
#include "tensor/tensor.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <sstream>

#include "tensor/autograd.h"
#include "tensor/random.h"

namespace pm {

namespace {
// Freed buffers of 1 MiB and more are kept for reuse by the next buffer of the same size class.
// First-touching fresh pages from the kernel is slow (measured here: ~200 ms for a new 40 MB
// buffer against ~10 ms for a reused one), and a training step or a sampling loop allocates the
// same activation shapes again and again. Classes are 256 KiB multiples; at most 8 GiB is kept (a
// batch-64 training step of the full-size MDM peaks near 4.7 GB and runs 2x slower with a 1 GiB cap).
class BufferCache {
 public:
#if defined(__SANITIZE_ADDRESS__)
  static constexpr bool kEnabled = false;  // let AddressSanitizer see every use after free
#else
  static constexpr bool kEnabled = true;
#endif
  static constexpr size_t kMinBytes = size_t{1} << 20, kClass = size_t{256} << 10, kMaxCached = size_t{8} << 30;
  static size_t round(size_t bytes) {
    return bytes < kMinBytes ? (bytes + 63) / 64 * 64 : (bytes + kClass - 1) / kClass * kClass;
  }
  void* take(size_t bytes) {
    if (kEnabled && bytes >= kMinBytes) {
      std::lock_guard<std::mutex> lock(mu_);
      auto it = free_.find(bytes);
      if (it != free_.end()) {
        void* p = it->second;
        free_.erase(it);
        cached_ -= bytes;
        return p;
      }
    }
    return std::aligned_alloc(64, bytes);
  }
  void give(void* p, size_t bytes) {
    if (kEnabled && bytes >= kMinBytes) {
      std::lock_guard<std::mutex> lock(mu_);
      if (cached_ + bytes <= kMaxCached) {
        free_.emplace(bytes, p);
        cached_ += bytes;
        return;
      }
    }
    std::free(p);
  }
  void release() {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto& [bytes, p] : free_) std::free(p);
    free_.clear();
    cached_ = 0;
  }
  size_t cached() {
    std::lock_guard<std::mutex> lock(mu_);
    return cached_;
  }
  ~BufferCache() { release(); }

 private:
  std::mutex mu_;
  std::multimap<size_t, void*> free_;
  size_t cached_ = 0;
};

BufferCache& buffer_cache() {
  static BufferCache* cache = new BufferCache();  // never destroyed: tensors may outlive statics
  return *cache;
}
}  // namespace

Storage::Storage(int64_t size) : size_(size) {
  PM_CHECK(size >= 0, "Storage: negative size ", size);
  bytes_ = BufferCache::round(static_cast<size_t>(std::max<int64_t>(size, 1)) * sizeof(float));
  data_ = static_cast<float*>(buffer_cache().take(bytes_));
  PM_CHECK(data_ != nullptr, "Storage: out of memory allocating ", bytes_, " bytes");
}

Storage::~Storage() { buffer_cache().give(data_, bytes_); }

void release_cached_buffers() { buffer_cache().release(); }

size_t cached_buffer_bytes() { return buffer_cache().cached(); }

namespace {
std::shared_ptr<TensorImpl> make_impl(const Shape& shape) {
  auto impl = std::make_shared<TensorImpl>();
  impl->storage = std::make_shared<Storage>(shape.numel());
  impl->shape = shape;
  return impl;
}
}  // namespace

Tensor Tensor::empty(const Shape& shape) { return Tensor(make_impl(shape)); }

Tensor Tensor::zeros(const Shape& shape) { return full(shape, 0.0f); }

Tensor Tensor::ones(const Shape& shape) { return full(shape, 1.0f); }

Tensor Tensor::full(const Shape& shape, float value) {
  Tensor t = empty(shape);
  std::fill_n(t.data(), t.numel(), value);
  return t;
}

Tensor Tensor::from_vector(const Shape& shape, const std::vector<float>& values) {
  PM_CHECK(static_cast<int64_t>(values.size()) == shape.numel(), "Tensor::from_vector: shape ", shape,
           " needs ", shape.numel(), " values, got ", values.size());
  Tensor t = empty(shape);
  std::copy(values.begin(), values.end(), t.data());
  return t;
}

Tensor Tensor::arange(int64_t n) {
  Tensor t = empty(Shape{n});
  for (int64_t i = 0; i < n; ++i) t.data()[i] = static_cast<float>(i);
  return t;
}

Tensor Tensor::randn(const Shape& shape, Generator& gen) {
  Tensor t = empty(shape);
  gen.normal(t.data(), t.numel());
  return t;
}

Tensor Tensor::rand(const Shape& shape, Generator& gen) {
  Tensor t = empty(shape);
  gen.uniform(t.data(), t.numel());
  return t;
}

float Tensor::item() const {
  PM_CHECK(numel() == 1, "Tensor::item: expected a one-element tensor, got shape ", shape());
  return data()[0];
}

std::vector<float> Tensor::to_vector() const { return {data(), data() + numel()}; }

bool Tensor::shares_storage(const Tensor& other) const {
  return defined() && other.defined() && impl_->storage == other.impl_->storage;
}

Tensor Tensor::detach() const {
  auto impl = std::make_shared<TensorImpl>();
  impl->storage = checked().storage;
  impl->offset = impl_->offset;
  impl->shape = impl_->shape;
  return Tensor(std::move(impl));
}

Tensor Tensor::clone() const {
  Tensor out = empty(shape());
  std::memcpy(out.data(), data(), static_cast<size_t>(numel()) * sizeof(float));
  record(out, {this}, "clone", [](const Tensor& d, Grads& g) { g.set(0, d); });
  return out;
}

Tensor Tensor::reshape(const Shape& new_shape) const {
  PM_CHECK(new_shape.numel() == numel(), "reshape: cannot view shape ", shape(), " (", numel(),
           " values) as ", new_shape, " (", new_shape.numel(), " values)");
  Tensor out = detach();
  out.impl_->shape = new_shape;
  const Shape in_shape = shape();
  record(out, {this}, "reshape", [in_shape](const Tensor& d, Grads& g) { g.set(0, d.reshape(in_shape)); });
  return out;
}

namespace {
// Copies the slab [start, start+length) of `dim` from src (shape in) into dst (shape out), or the
// reverse when `scatter` is set (dst is then the larger tensor).
void copy_slab(const float* src, float* dst, const Shape& big, int dim, int64_t start, int64_t length,
               bool scatter) {
  const int64_t outer = big.prod(0, dim), inner = big.prod(dim + 1, big.ndim());
  const int64_t big_row = big[dim] * inner, small_row = length * inner;
  for (int64_t o = 0; o < outer; ++o) {
    const int64_t big_at = o * big_row + start * inner, small_at = o * small_row;
    if (scatter)
      std::memcpy(dst + big_at, src + small_at, static_cast<size_t>(small_row) * sizeof(float));
    else
      std::memcpy(dst + small_at, src + big_at, static_cast<size_t>(small_row) * sizeof(float));
  }
}
}  // namespace

Tensor Tensor::narrow(int dim, int64_t start, int64_t length) const {
  const Shape in_shape = shape();
  dim = normalize_dim(dim, in_shape.ndim(), "narrow");
  PM_CHECK(in_shape.ndim() > 0, "narrow: expected a tensor with at least 1 dim, got a scalar");
  PM_CHECK(start >= 0 && length >= 0 && start + length <= in_shape[dim], "narrow: range [", start, ", ",
           start + length, ") is outside dim ", dim, " of size ", in_shape[dim], " (shape ", in_shape, ")");
  Shape out_shape = in_shape;
  out_shape[dim] = length;
  Tensor out;
  if (in_shape.prod(0, dim) == 1) {  // the slab is contiguous: a view
    out = detach();
    out.impl_->offset += start * in_shape.prod(dim + 1, in_shape.ndim());
    out.impl_->shape = out_shape;
  } else {
    out = empty(out_shape);
    copy_slab(data(), out.data(), in_shape, dim, start, length, false);
  }
  record(out, {this}, "narrow", [in_shape, dim, start, length](const Tensor& d, Grads& g) {
    Tensor full_grad = Tensor::zeros(in_shape);
    copy_slab(d.data(), full_grad.data(), in_shape, dim, start, length, true);
    g.set(0, full_grad);
  });
  return out;
}

void Tensor::fill_(float value) {
  PM_CHECK(!(grad_enabled() && requires_grad()),
           "fill_: cannot write in place into a tensor that requires grad (use NoGradGuard)");
  std::fill_n(data(), numel(), value);
}

void Tensor::copy_(const Tensor& src) {
  PM_CHECK(!(grad_enabled() && requires_grad()),
           "copy_: cannot write in place into a tensor that requires grad (use NoGradGuard)");
  PM_CHECK(src.shape() == shape(), "copy_: expected a source of shape ", shape(), ", got ", src.shape());
  std::memmove(data(), src.data(), static_cast<size_t>(numel()) * sizeof(float));
}

Tensor& Tensor::set_requires_grad(bool on) {
  PM_CHECK(is_leaf(), "set_requires_grad: only leaf tensors can be marked trainable or frozen");
  impl_->requires_grad = on;
  return *this;
}

Tensor Tensor::grad() const {
  const auto& g = checked().grad;
  return g ? Tensor(g) : Tensor();
}

void Tensor::set_grad(const Tensor& g) {
  if (g.defined())
    PM_CHECK(g.shape() == shape(), "set_grad: expected a gradient of shape ", shape(), ", got ", g.shape());
  checked().grad = g.impl_ptr();
}

void Tensor::zero_grad() {
  if (checked().grad) std::fill_n(Tensor(impl_->grad).data(), impl_->grad->shape.numel(), 0.0f);
}

IndexTensor::IndexTensor(const Shape& s, std::vector<int64_t> v) : shape(s), values(std::move(v)) {
  PM_CHECK(static_cast<int64_t>(values.size()) == shape.numel(), "IndexTensor: shape ", shape, " needs ",
           shape.numel(), " values, got ", values.size());
}

std::string describe(const Tensor& t, int max_values) {
  if (!t.defined()) return "Tensor(undefined)";
  std::ostringstream s;
  s << "Tensor(shape=" << t.shape() << ", values=[";
  const int64_t n = std::min<int64_t>(t.numel(), max_values);
  for (int64_t i = 0; i < n; ++i) s << (i ? ", " : "") << t.data()[i];
  if (t.numel() > n) s << ", ...";
  s << "])";
  return s.str();
}

}  // namespace pm
