// Optimizers over a FlatParameters buffer: AdamW with PyTorch's semantics, and gradient clipping
// by global norm. Frozen parameters (requires_grad false) are skipped entirely: no state, no work.
#pragma once

#include <cstdint>

#include "nn/module.h"

namespace pm::nn {

// Doubles, like the Python floats PyTorch keeps them in: scalars are derived in double and
// rounded to float32 once, where PyTorch's kernels round them.
struct AdamWOptions {
  double lr = 1e-4;
  double beta1 = 0.9, beta2 = 0.999;
  double eps = 1e-8;
  double weight_decay = 0.0;  // decoupled: p -= lr * wd * p before the Adam update
};

class AdamW {
 public:
  AdamW(FlatParameters& params, const AdamWOptions& opt);
  // One update from the gradients in params.grads (PyTorch's torch.optim.AdamW, amsgrad off).
  void step();
  int64_t steps() const { return step_; }
  const AdamWOptions& options() const { return opt_; }
  void set_lr(double lr) { opt_.lr = lr; }

  // State for checkpoints: exp_avg and exp_avg_sq per parameter name, and the step count.
  NamedTensors state() const;
  void load_state(const NamedTensors& state, int64_t step);

 private:
  FlatParameters& params_;
  AdamWOptions opt_;
  Tensor exp_avg_, exp_avg_sq_;  // same layout as params.values
  int64_t step_ = 0;
};

// An exponential moving average of the trainable parameters (newer MDM's --use_ema, whose
// checkpoints carry it as model_avg): after each optimizer step, avg ← β·avg + (1 − β)·value,
// elementwise in float32 as avg + (1 − β)·(value − avg). It starts as a copy of
// the values it is made with. Frozen parameters never change, so their average is their value.
class WeightAverage {
 public:
  WeightAverage(FlatParameters& params, double beta);
  void update();
  double beta() const { return beta_; }
  // Exchanges the parameters' values with the averages (twice restores both, bit for bit): a
  // checkpoint of the averaged model is written between two swaps.
  void swap();
  // Sets the parameters' values (not the averages) from the tensors named prefix + name: a
  // resumed run's live weights, when its checkpoint holds the averaged model.
  void load_values(const NamedTensors& state, const std::string& prefix);

 private:
  FlatParameters& params_;
  double beta_;
  Tensor avg_;  // same layout as params.values
};

// Scales all trainable gradients so that their global L2 norm is at most max_norm (PyTorch's
// clip_grad_norm_: coefficient max_norm / (norm + 1e-6), applied only when below 1). Returns the
// norm before clipping. The norm is accumulated in double in a fixed order.
double clip_grad_norm(FlatParameters& params, double max_norm);

}  // namespace pm::nn
