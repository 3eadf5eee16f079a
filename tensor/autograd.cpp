// The tape engine: recording, leaf accumulators, and the backward pass.
#include "tensor/autograd.h"

#include <unordered_map>

#include "tensor/simd.h"

namespace pm {

namespace {
thread_local bool g_grad_enabled = true;

// dst += src, elementwise (same shape).
void accumulate(Tensor& dst, const Tensor& src) {
  PM_DCHECK(dst.shape() == src.shape());
  simd::map2(dst.data(), src.data(), dst.data(), dst.numel(),
             [](simd::fvec a, simd::fvec b) { return a + b; });
}

// a + b into a new tensor.
Tensor added(const Tensor& a, const Tensor& b) {
  PM_CHECK(a.shape() == b.shape(), "backward: gradient contributions of shapes ", a.shape(), " and ",
           b.shape(), " for one tensor");
  Tensor out = Tensor::empty(a.shape());
  simd::map2(a.data(), b.data(), out.data(), a.numel(), [](simd::fvec x, simd::fvec y) { return x + y; });
  return out;
}

// Adds into a leaf's .grad, allocating it on first use.
class AccumulateGrad final : public Node {
 public:
  explicit AccumulateGrad(std::weak_ptr<TensorImpl> leaf) : Node("AccumulateGrad", {}, nullptr), leaf_(leaf) {}
  void apply(const Tensor& d_out, Grads&) override {
    auto leaf = leaf_.lock();
    if (!leaf) return;  // the leaf died; its gradient has no reader
    PM_CHECK(d_out.shape() == leaf->shape, "backward: gradient of shape ", d_out.shape(),
             " for a leaf of shape ", leaf->shape);
    if (!leaf->grad) {
      leaf->grad = d_out.detach().clone().impl_ptr();
    } else {
      Tensor g(leaf->grad);
      accumulate(g, d_out);
    }
  }
  void release() override {}

 private:
  std::weak_ptr<TensorImpl> leaf_;
};

std::shared_ptr<Node> edge_for(const Tensor& t) {
  if (!t.defined() || !t.requires_grad()) return nullptr;
  if (t.grad_fn()) return t.grad_fn();
  return grad_accumulator(t);
}
}  // namespace

bool grad_enabled() { return g_grad_enabled; }

NoGradGuard::NoGradGuard() : prev_(g_grad_enabled) { g_grad_enabled = false; }
NoGradGuard::~NoGradGuard() { g_grad_enabled = prev_; }
EnableGradGuard::EnableGradGuard() : prev_(g_grad_enabled) { g_grad_enabled = true; }
EnableGradGuard::~EnableGradGuard() { g_grad_enabled = prev_; }

void Grads::set(int i, Tensor g) {
  PM_DCHECK(i >= 0 && i < static_cast<int>(g_.size()));
  if (needs_[i]) g_[i] = std::move(g);
}

Node::~Node() {
  std::vector<std::shared_ptr<Node>> stack = std::move(next_);
  while (!stack.empty()) {
    std::shared_ptr<Node> n = std::move(stack.back());
    stack.pop_back();
    if (n && n.use_count() == 1) {  // we hold the last reference: adopt its edges before it dies
      for (auto& c : n->next_) stack.push_back(std::move(c));
      n->next_.clear();
    }
  }
}

void Node::apply(const Tensor& d_out, Grads& d_in) {
  PM_CHECK(fn_ != nullptr, "backward: node '", name_,
           "' was already run and its saved tensors freed; pass retain_graph=true to backward twice");
  fn_(d_out, d_in);
}

bool needs_record(std::span<const Tensor* const> inputs) {
  if (!g_grad_enabled) return false;
  for (const Tensor* t : inputs)
    if (t && t->defined() && t->requires_grad()) return true;
  return false;
}

void record(Tensor& out, std::span<const Tensor* const> inputs, const char* name, BackwardFn fn) {
  if (!needs_record(inputs)) return;
  std::vector<std::shared_ptr<Node>> next;
  next.reserve(inputs.size());
  for (const Tensor* t : inputs) next.push_back(t ? edge_for(*t) : nullptr);
  TensorImpl* impl = out.impl();
  impl->grad_fn = std::make_shared<Node>(name, std::move(next), std::move(fn));
  impl->requires_grad = true;
}

std::shared_ptr<Node> grad_accumulator(const Tensor& leaf) {
  TensorImpl* impl = leaf.impl();
  if (auto acc = impl->grad_accumulator.lock()) return acc;
  auto acc = std::make_shared<AccumulateGrad>(leaf.impl_ptr());
  impl->grad_accumulator = acc;
  return acc;
}

void Tensor::backward(const Tensor& seed, bool retain_graph) const {
  PM_CHECK(requires_grad(), "backward: the tensor does not require grad (no input was trainable, or it was "
                            "computed under NoGradGuard)");
  Tensor d_root = seed;
  if (!d_root.defined()) {
    PM_CHECK(numel() == 1, "backward: a seed gradient is needed for a non-scalar tensor of shape ", shape());
    d_root = Tensor::ones(shape());
  }
  PM_CHECK(d_root.shape() == shape(), "backward: expected a seed gradient of shape ", shape(), ", got ",
           d_root.shape());
  NoGradGuard no_grad;  // backward functions compose ops; they must not record
  std::shared_ptr<Node> root = edge_for(*this);

  // Count, for every node reachable from the root, how many edges point at it (iterative DFS).
  std::unordered_map<Node*, int> pending_edges;
  std::vector<Node*> stack{root.get()};
  pending_edges[root.get()] = 0;
  while (!stack.empty()) {
    Node* n = stack.back();
    stack.pop_back();
    for (const auto& next : n->next()) {
      if (!next) continue;
      auto [it, first_visit] = pending_edges.try_emplace(next.get(), 0);
      ++it->second;
      if (first_visit) stack.push_back(next.get());
    }
  }

  // Run each node once all its consumers have contributed to its gradient (Kahn's order).
  // The order depends only on the graph, so the summation order of every gradient is fixed.
  std::unordered_map<Node*, Tensor> grads;
  grads[root.get()] = d_root;
  std::vector<Node*> ready{root.get()};
  while (!ready.empty()) {
    Node* n = ready.back();
    ready.pop_back();
    Tensor d_out = std::move(grads[n]);
    grads.erase(n);
    std::vector<bool> needs;
    for (const auto& next : n->next()) needs.push_back(next != nullptr);
    Grads d_in(std::move(needs));
    if (d_out.defined()) n->apply(d_out, d_in);
    if (!retain_graph) n->release();
    for (size_t i = 0; i < n->next().size(); ++i) {
      Node* next = n->next()[i].get();
      if (!next) continue;
      Tensor& g = d_in.at(static_cast<int>(i));
      if (g.defined()) {
        auto [it, fresh] = grads.try_emplace(next, g);
        if (!fresh) it->second = added(it->second, g);  // out of place: contributions may alias
      }
      if (--pending_edges[next] == 0) ready.push_back(next);
    }
  }
}

}  // namespace pm
