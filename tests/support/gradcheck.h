// The one gradient check used by every op test: central differences against the tape.
//
// For f(inputs) -> out, it draws a fixed random cotangent R (shape of out) and compares, for every
// element x_i of every input that requires grad, the analytic d/dx_i sum(out * R) from backward()
// with (L(x_i + eps) - L(x_i - eps)) / (2 eps), where L is accumulated in double. Elements whose
// perturbation leaves an output unchanged cancel exactly (the kernels are deterministic), so the
// float32 rounding left in the difference comes only from the outputs x_i touches.
// It also checks that inputs which do not require grad (frozen) received no gradient at all.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <sstream>
#include <vector>

#include "tensor/autograd.h"
#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm::testing {

struct GradcheckOptions {
  float eps = 1e-3f;      // perturbation
  double atol = 1e-3;     // pass if |analytic - numeric| <= atol + rtol * |numeric|
  double rtol = 1e-2;
  int64_t max_checks = 1500;  // per input; larger inputs are checked on an evenly spaced subset
  uint64_t seed = 1234;
};

using OpFn = std::function<Tensor(const std::vector<Tensor>&)>;

inline double weighted_sum(const Tensor& out, const Tensor& r) {
  double acc = 0.0;
  for (int64_t i = 0; i < out.numel(); ++i) acc += static_cast<double>(out.data()[i]) * r.data()[i];
  return acc;
}

inline ::testing::AssertionResult gradcheck(const OpFn& fn, std::vector<Tensor> inputs,
                                            const GradcheckOptions& opt = {}) {
  for (Tensor& t : inputs)
    if (t.defined() && t.requires_grad()) t.zero_grad();
  Tensor out = fn(inputs);
  Generator gen(opt.seed);
  Tensor r = Tensor::randn(out.shape(), gen);
  if (!out.requires_grad()) return ::testing::AssertionFailure() << "output does not require grad";
  out.backward(r);

  std::ostringstream failures;
  int n_fail = 0;
  for (size_t k = 0; k < inputs.size(); ++k) {
    Tensor& x = inputs[k];
    if (!x.defined()) continue;
    if (!x.requires_grad()) {
      if (x.grad().defined())
        return ::testing::AssertionFailure() << "input " << k << " is frozen but received a gradient";
      continue;
    }
    Tensor g = x.grad();
    if (!g.defined()) {
      // No path from this input to the output: the analytic gradient is zero.
      g = Tensor::zeros(x.shape());
    }
    const int64_t n = x.numel();
    const int64_t step = n > opt.max_checks ? (n + opt.max_checks - 1) / opt.max_checks : 1;
    NoGradGuard no_grad;
    for (int64_t i = 0; i < n; i += step) {
      float* p = x.data() + i;
      const float orig = *p;
      *p = orig + opt.eps;
      const double lp = weighted_sum(fn(inputs), r);
      *p = orig - opt.eps;
      const double lm = weighted_sum(fn(inputs), r);
      *p = orig;
      const double numeric = (lp - lm) / (2.0 * static_cast<double>(opt.eps));
      const double analytic = g.data()[i];
      if (!(std::abs(analytic - numeric) <= opt.atol + opt.rtol * std::abs(numeric))) {
        if (n_fail < 8)
          failures << "\n  input " << k << " " << x.shape() << " element " << i << ": analytic " << analytic
                   << " vs numeric " << numeric;
        ++n_fail;
      }
    }
  }
  if (n_fail) return ::testing::AssertionFailure() << n_fail << " gradient mismatches:" << failures.str();
  return ::testing::AssertionSuccess();
}

// A random input of the given shape; trainable unless told otherwise.
inline Tensor rand_input(const Shape& shape, uint64_t seed, bool trainable = true, float scale = 1.0f) {
  Generator gen(seed);
  Tensor t = Tensor::randn(shape, gen);
  if (scale != 1.0f)
    for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] *= scale;
  t.set_requires_grad(trainable);
  return t;
}

// Maximum of |a - b| / (atol_floor + |b|) over all elements: used to compare kernels with their
// scalar references.
inline double max_rel_diff(const float* a, const float* b, int64_t n, double floor = 1e-6) {
  double worst = 0.0;
  for (int64_t i = 0; i < n; ++i)
    worst = std::max(worst, std::abs(static_cast<double>(a[i]) - b[i]) / (floor + std::abs(static_cast<double>(b[i]))));
  return worst;
}

}  // namespace pm::testing
