// AdamW and gradient clipping (see optim.h).
#include "nn/optim.h"

#include <cmath>
#include <cstring>
#include <map>

#include "tensor/parallel.h"

namespace pm::nn {

AdamW::AdamW(FlatParameters& params, const AdamWOptions& opt) : params_(params), opt_(opt) {
  PM_CHECK(opt.lr >= 0.0, "AdamW: lr must be non-negative, got ", opt.lr);
  PM_CHECK(opt.beta1 >= 0.0 && opt.beta1 < 1.0 && opt.beta2 >= 0.0 && opt.beta2 < 1.0,
           "AdamW: betas must be in [0, 1), got ", opt.beta1, ", ", opt.beta2);
  exp_avg_ = Tensor::zeros(params.values.shape());
  exp_avg_sq_ = Tensor::zeros(params.values.shape());
}

void AdamW::step() {
  ++step_;
  // PyTorch 1.13's _single_tensor_adamw, term for term: the bias corrections and step size are
  // Python floats (double), rounded to float32 as scalar operands of the float32 kernels.
  const double bias_c1 = 1.0 - std::pow(opt_.beta1, static_cast<double>(step_));
  const double bias_c2 = 1.0 - std::pow(opt_.beta2, static_cast<double>(step_));
  const float step_size = static_cast<float>(opt_.lr / bias_c1);
  const float bias_c2_sqrt = static_cast<float>(std::sqrt(bias_c2));
  const float b1 = static_cast<float>(opt_.beta1), one_minus_b1 = static_cast<float>(1.0 - opt_.beta1);
  const float b2 = static_cast<float>(opt_.beta2), one_minus_b2 = static_cast<float>(1.0 - opt_.beta2);
  const float eps = static_cast<float>(opt_.eps);
  const float decay = static_cast<float>(1.0 - opt_.lr * opt_.weight_decay);
  float* p = params_.values.data();
  const float* g = params_.grads.data();
  float* m = exp_avg_.data();
  float* v = exp_avg_sq_.data();
  for (const auto& e : params_.entries) {
    if (!e.param.requires_grad()) continue;
    const int64_t at = e.offset, n = e.param.numel();
    // Elementwise and independent: any split of the range gives the same bits.
    parallel_for(n, 16384, [&](int64_t lo, int64_t hi) {
      for (int64_t i = at + lo; i < at + hi; ++i) {
        if (opt_.weight_decay != 0.0) p[i] *= decay;
        m[i] = m[i] * b1 + one_minus_b1 * g[i];          // exp_avg.mul_(b1).add_(grad, alpha=1-b1)
        v[i] = v[i] * b2 + one_minus_b2 * g[i] * g[i];   // exp_avg_sq.mul_(b2).addcmul_(g, g, 1-b2)
        const float denom = std::sqrt(v[i]) / bias_c2_sqrt + eps;
        p[i] += -step_size * (m[i] / denom);
      }
    });
  }
}

NamedTensors AdamW::state() const {
  NamedTensors out;
  for (const auto& e : params_.entries) {
    if (!e.param.requires_grad()) continue;
    const int64_t n = e.param.numel();
    out.emplace_back(e.name + ".exp_avg", exp_avg_.narrow(0, e.offset, n).reshape(e.param.shape()).clone());
    out.emplace_back(e.name + ".exp_avg_sq", exp_avg_sq_.narrow(0, e.offset, n).reshape(e.param.shape()).clone());
  }
  return out;
}

void AdamW::load_state(const NamedTensors& state, int64_t step) {
  std::map<std::string, const Tensor*> by_name;
  for (const auto& [name, t] : state) by_name[name] = &t;
  for (const auto& e : params_.entries) {
    if (!e.param.requires_grad()) continue;
    for (auto [suffix, dst] : {std::pair{".exp_avg", &exp_avg_}, std::pair{".exp_avg_sq", &exp_avg_sq_}}) {
      auto it = by_name.find(e.name + suffix);
      PM_CHECK(it != by_name.end(), "AdamW: optimizer state has no '", e.name, suffix, "'");
      PM_CHECK(it->second->shape() == e.param.shape(), "AdamW: state '", e.name, suffix, "' has shape ",
               it->second->shape(), ", expected ", e.param.shape());
      std::memcpy(dst->data() + e.offset, it->second->data(), static_cast<size_t>(e.param.numel()) * sizeof(float));
    }
  }
  PM_CHECK(step >= 0, "AdamW: negative step count ", step);
  step_ = step;
}

WeightAverage::WeightAverage(FlatParameters& params, double beta) : params_(params), beta_(beta) {
  PM_CHECK(beta > 0.0 && beta < 1.0, "weight average: the decay must be in (0, 1), got ", beta);
  avg_ = params.values.clone();
}

void WeightAverage::update() {
  const float w = static_cast<float>(1.0 - beta_);
  const float* p = params_.values.data();
  float* a = avg_.data();
  for (const auto& e : params_.entries) {
    if (!e.param.requires_grad()) continue;
    const int64_t at = e.offset;
    parallel_for(e.param.numel(), 16384, [&](int64_t lo, int64_t hi) {
      for (int64_t i = at + lo; i < at + hi; ++i) a[i] += w * (p[i] - a[i]);
    });
  }
}

void WeightAverage::swap() {
  float* p = params_.values.data();
  float* a = avg_.data();
  for (int64_t i = 0; i < avg_.numel(); ++i) std::swap(p[i], a[i]);
}

void WeightAverage::load_values(const NamedTensors& state, const std::string& prefix) {
  std::map<std::string, const Tensor*> by_name;
  for (const auto& [name, t] : state) by_name[name] = &t;
  float* dst = params_.values.data();
  for (const auto& e : params_.entries) {
    auto it = by_name.find(prefix + e.name);
    PM_CHECK(it != by_name.end(), "weight average: the checkpoint has no '", prefix, e.name, "'");
    PM_CHECK(it->second->shape() == e.param.shape(), "weight average: '", prefix, e.name, "' has shape ",
             it->second->shape(), ", expected ", e.param.shape());
    std::memcpy(dst + e.offset, it->second->data(), static_cast<size_t>(e.param.numel()) * sizeof(float));
  }
}

double clip_grad_norm(FlatParameters& params, double max_norm) {
  double sq = 0.0;
  for (const auto& e : params.entries) {
    if (!e.param.requires_grad()) continue;
    const float* g = params.grads.data() + e.offset;
    for (int64_t i = 0; i < e.param.numel(); ++i) sq += static_cast<double>(g[i]) * g[i];
  }
  const double norm = std::sqrt(sq);
  const double coef = max_norm / (norm + 1e-6);
  if (coef < 1.0) {
    for (const auto& e : params.entries) {
      if (!e.param.requires_grad()) continue;
      float* g = params.grads.data() + e.offset;
      for (int64_t i = 0; i < e.param.numel(); ++i) g[i] = static_cast<float>(g[i] * coef);
    }
  }
  return norm;
}

}  // namespace pm::nn
