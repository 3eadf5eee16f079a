// Module: the tree that holds parameters, buffers and child modules under PyTorch's dotted names,
// so that state_dict() keys are exactly those of the original models. Train/eval mode, freezing
// by name prefix, parameter counting, and the random generator used by dropout live here too.
// Not here: any specific layer (layers.h), optimizers (optim.h), files (checkpoint.h).
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm::nn {

using NamedTensors = std::vector<std::pair<std::string, Tensor>>;

class Module {
 public:
  Module() = default;
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  // Train (dropout and condition masking on) or eval mode, for this module and all below it.
  virtual void train(bool on = true);
  void eval() { train(false); }
  bool training() const { return training_; }

  // Parameters in PyTorch's order (own, then each child's, depth first), each once even when
  // shared. Buffers likewise. state_dict() lists parameters and buffers under every name they are
  // reachable by, as PyTorch does (so a shared buffer appears twice).
  NamedTensors named_parameters() const;
  NamedTensors named_buffers() const;
  NamedTensors state_dict() const;
  // Copies values from `state` into this module's tensors. Strict (nn::check_state_dict): every
  // key must match a parameter or buffer of the same shape and every one must be present;
  // `optional` keys (buffers that can be regenerated) may be missing. One error, labelled with
  // `source` (a file name), lists every problem.
  void load_state_dict(const NamedTensors& state, const std::vector<std::string>& optional = {},
                       const std::string& source = "state dict");

  // Marks every parameter whose name starts with `prefix` trainable (true) or frozen (false).
  // Returns how many parameters matched; an empty prefix matches all.
  int set_trainable(const std::string& prefix, bool on);
  int64_t num_parameters(bool trainable_only = false) const;
  void zero_grad();

  // The generator dropout and condition masking draw from in training mode (for the whole tree).
  void set_generator(Generator* gen);
  Generator& generator() const;

 protected:
  Tensor& register_parameter(const std::string& name, Tensor value);
  Tensor& register_buffer(const std::string& name, Tensor value);
  template <class M>
  M& register_module(const std::string& name, std::unique_ptr<M> m) {
    M& ref = *m;
    owned_.push_back(std::move(m));
    children_.emplace_back(name, &ref);
    return ref;
  }
  // This module's own flag only (not its children's).
  void set_training_flag(bool on) { training_ = on; }
  // A child owned elsewhere in the tree (PyTorch modules that hold a reference to a sibling).
  void register_shared_module(const std::string& name, Module& m) { children_.emplace_back(name, &m); }

 private:
  void collect(const std::string& prefix, bool params, bool buffers, bool dedup, NamedTensors& out,
               std::vector<const TensorImpl*>& seen) const;
  NamedTensors params_, buffers_;
  std::vector<std::pair<std::string, Module*>> children_;
  std::vector<std::unique_ptr<Module>> owned_;
  bool training_ = true;
  Generator* gen_ = nullptr;
};

// A container whose children are named by position ("0", "1", ...) or explicitly, like
// nn.ModuleList / nn.Sequential (only the names matter here; callers run the children).
class ModuleList : public Module {
 public:
  template <class M>
  M& add(std::unique_ptr<M> m) {
    return register_module(std::to_string(count_++), std::move(m));
  }
  template <class M>
  M& add_named(const std::string& name, std::unique_ptr<M> m) {
    ++count_;
    return register_module(name, std::move(m));
  }

 private:
  int count_ = 0;
};

// Moves every parameter of `m` into one flat value buffer and gives each a gradient view into
// one flat gradient buffer of the same layout (each parameter starts on a 64-byte boundary).
// Zeroing all gradients is then one fill, and optimizers run over contiguous ranges.
struct FlatParameters {
  struct Entry {
    std::string name;
    Tensor param;
    int64_t offset = 0;  // in floats, into values and grads
  };
  Tensor values;  // (total)
  Tensor grads;   // (total)
  std::vector<Entry> entries;
  void zero_grad();
};
FlatParameters flatten_parameters(Module& m);

}  // namespace pm::nn
