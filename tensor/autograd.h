// The reverse-mode tape. Each op that has an input requiring grad records one Node holding
// {edges to its inputs' nodes, a backward function, the tensors it saved}. backward() sorts the
// nodes iteratively (no recursion), runs them once each in reverse order, and frees each node's
// saved tensors as soon as it has run. Inputs that do not require grad get no edge, and their
// gradients are never computed: a graph over frozen weights only reaches what is trainable.
// Under NoGradGuard nothing is recorded at all.
//
// Which ops have hand-written backwards and which are composed is listed in tensor/OPS.md.
#pragma once

#include <functional>
#include <initializer_list>
#include <memory>
#include <span>
#include <vector>

#include "tensor/tensor.h"

namespace pm {

// Whether ops record onto the tape on this thread.
bool grad_enabled();

class NoGradGuard {
 public:
  NoGradGuard();
  ~NoGradGuard();
  NoGradGuard(const NoGradGuard&) = delete;
  NoGradGuard& operator=(const NoGradGuard&) = delete;

 private:
  bool prev_;
};

// Records again inside a NoGradGuard (a sampler's guidance step that needs one gradient).
class EnableGradGuard {
 public:
  EnableGradGuard();
  ~EnableGradGuard();
  EnableGradGuard(const EnableGradGuard&) = delete;
  EnableGradGuard& operator=(const EnableGradGuard&) = delete;

 private:
  bool prev_;
};

// Gradients an op's backward hands back, one slot per recorded input.
class Grads {
 public:
  explicit Grads(std::vector<bool> needs) : needs_(std::move(needs)), g_(needs_.size()) {}
  // Whether input i needs its gradient. Backward functions skip the work for the others.
  bool needs(int i) const { return needs_[i]; }
  void set(int i, Tensor g);
  Tensor& at(int i) { return g_[i]; }
  size_t size() const { return g_.size(); }

 private:
  std::vector<bool> needs_;
  std::vector<Tensor> g_;
};

using BackwardFn = std::function<void(const Tensor& d_out, Grads& d_in)>;

class Node {
 public:
  Node(const char* name, std::vector<std::shared_ptr<Node>> next, BackwardFn fn)
      : name_(name), next_(std::move(next)), fn_(std::move(fn)) {}
  // Frees the chain behind it iteratively: a long graph must not overflow the stack on the way out.
  virtual ~Node();
  const char* name() const { return name_; }
  const std::vector<std::shared_ptr<Node>>& next() const { return next_; }
  // Runs the backward. Leaf accumulators override it.
  virtual void apply(const Tensor& d_out, Grads& d_in);
  // Drops the saved tensors (the backward function and its captures).
  virtual void release() { fn_ = nullptr; }
  bool released() const { return !fn_; }

 private:
  const char* name_;
  std::vector<std::shared_ptr<Node>> next_;  // one per input; null where the input needs no grad
  BackwardFn fn_;
};

// True when grad mode is on and some input requires grad: the op must record.
bool needs_record(std::span<const Tensor* const> inputs);
inline bool needs_record(std::initializer_list<const Tensor*> inputs) {
  return needs_record(std::span<const Tensor* const>(inputs.begin(), inputs.size()));
}
inline bool needs_record(const Tensor& a) { return needs_record({&a}); }
inline bool needs_record(const Tensor& a, const Tensor& b) { return needs_record({&a, &b}); }

// Records `out` as produced by an op over `inputs` (undefined inputs are allowed and get no edge).
// The backward function must capture saved tensors by value, detached (Tensor::detach), so a node
// never owns its own output's graph. Does nothing when needs_record is false.
void record(Tensor& out, std::span<const Tensor* const> inputs, const char* name, BackwardFn fn);
inline void record(Tensor& out, std::initializer_list<const Tensor*> inputs, const char* name, BackwardFn fn) {
  record(out, std::span<const Tensor* const>(inputs.begin(), inputs.size()), name, std::move(fn));
}

// The node that adds into a leaf's gradient (created once per leaf, shared by all its uses).
std::shared_ptr<Node> grad_accumulator(const Tensor& leaf);

}  // namespace pm
