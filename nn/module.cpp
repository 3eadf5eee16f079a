// Module tree bookkeeping and the flat parameter buffer.
#include "nn/module.h"

#include <algorithm>
#include <cstring>
#include <functional>
#include <map>

#include "nn/checkpoint.h"
#include "tensor/check.h"

namespace pm::nn {

void Module::train(bool on) {
  training_ = on;
  for (auto& [name, child] : children_) child->train(on);
}

Tensor& Module::register_parameter(const std::string& name, Tensor value) {
  PM_CHECK(value.defined() && value.is_leaf(), "register_parameter: '", name, "' must be a defined leaf tensor");
  value.set_requires_grad(true);
  params_.emplace_back(name, std::move(value));
  return params_.back().second;
}

Tensor& Module::register_buffer(const std::string& name, Tensor value) {
  buffers_.emplace_back(name, std::move(value));
  return buffers_.back().second;
}

void Module::collect(const std::string& prefix, bool params, bool buffers, bool dedup, NamedTensors& out,
                     std::vector<const TensorImpl*>& seen) const {
  auto add = [&](const NamedTensors& list) {
    for (const auto& [name, t] : list) {
      if (dedup) {
        if (std::find(seen.begin(), seen.end(), t.impl()) != seen.end()) continue;
        seen.push_back(t.impl());
      }
      out.emplace_back(prefix + name, t);
    }
  };
  if (params) add(params_);
  if (buffers) add(buffers_);
  for (const auto& [name, child] : children_) child->collect(prefix + name + ".", params, buffers, dedup, out, seen);
}

NamedTensors Module::named_parameters() const {
  NamedTensors out;
  std::vector<const TensorImpl*> seen;
  collect("", true, false, true, out, seen);
  return out;
}

NamedTensors Module::named_buffers() const {
  NamedTensors out;
  std::vector<const TensorImpl*> seen;
  collect("", false, true, true, out, seen);
  return out;
}

NamedTensors Module::state_dict() const {
  // PyTorch's order: a module's parameters, its buffers, then its children.
  NamedTensors out;
  std::vector<const TensorImpl*> seen;
  std::function<void(const Module&, const std::string&)> walk = [&](const Module& m, const std::string& prefix) {
    for (const auto& [name, t] : m.params_) out.emplace_back(prefix + name, t);
    for (const auto& [name, t] : m.buffers_) out.emplace_back(prefix + name, t);
    for (const auto& [name, child] : m.children_) walk(*child, prefix + name + ".");
  };
  walk(*this, "");
  return out;
}

void Module::load_state_dict(const NamedTensors& state, const std::vector<std::string>& optional,
                             const std::string& source) {
  NamedTensors mine = state_dict();
  std::vector<std::pair<std::string, Shape>> expected;
  for (const auto& [name, t] : mine) expected.emplace_back(name, t.shape());
  Checkpoint given;
  given.state_dict = state;
  check_state_dict(expected, given, source, optional);  // one error listing every problem
  std::map<std::string, const Tensor*> by_name;
  for (const auto& [name, t] : state) by_name[name] = &t;
  for (auto& [name, t] : mine) {
    auto it = by_name.find(name);
    if (it == by_name.end()) continue;  // an optional key left as constructed
    std::memcpy(t.data(), it->second->data(), static_cast<size_t>(t.numel()) * sizeof(float));
  }
}

int Module::set_trainable(const std::string& prefix, bool on) {
  int n = 0;
  for (auto& [name, t] : named_parameters())
    if (name.rfind(prefix, 0) == 0) {
      Tensor p = t;
      p.set_requires_grad(on);
      ++n;
    }
  return n;
}

int64_t Module::num_parameters(bool trainable_only) const {
  int64_t n = 0;
  for (const auto& [name, t] : named_parameters())
    if (!trainable_only || t.requires_grad()) n += t.numel();
  return n;
}

void Module::zero_grad() {
  for (auto& [name, t] : named_parameters()) {
    Tensor p = t;
    p.zero_grad();
  }
}

void Module::set_generator(Generator* gen) {
  gen_ = gen;
  for (auto& [name, child] : children_) child->set_generator(gen);
}

Generator& Module::generator() const {
  PM_CHECK(gen_ != nullptr, "Module: training mode draws random numbers, but no generator was set "
                            "(call set_generator on the model)");
  return *gen_;
}

void FlatParameters::zero_grad() { grads.fill_(0.0f); }

FlatParameters flatten_parameters(Module& m) {
  FlatParameters flat;
  int64_t total = 0;
  const NamedTensors params = m.named_parameters();
  for (const auto& [name, t] : params) {
    flat.entries.push_back({name, t, total});
    total += (t.numel() + 15) / 16 * 16;  // 64-byte aligned starts
  }
  flat.values = Tensor::zeros(Shape{total});
  flat.grads = Tensor::zeros(Shape{total});
  for (auto& e : flat.entries) {
    TensorImpl* impl = e.param.impl();
    const int64_t n = e.param.numel();
    std::memcpy(flat.values.data() + e.offset, e.param.data(), static_cast<size_t>(n) * sizeof(float));
    impl->storage = flat.values.impl()->storage;
    impl->offset = e.offset;
    e.param.set_grad(flat.grads.narrow(0, e.offset, n).reshape(e.param.shape()));
  }
  return flat;
}

}  // namespace pm::nn
