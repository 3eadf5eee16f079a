// Spatial guidance for joint control (beyond the original; issue 8): the controlled joints' world
// positions are recovered from x̂0 by a graph of runtime ops, and x̂0 takes gradient steps on their
// squared error to the targets, at the last sampling steps. Also the recovery graph itself.
#pragma once

#include <cstdint>
#include <vector>

#include "infer/diffusion.h"
#include "infer/sampler.h"
#include "tensor/tensor.h"

namespace pm::infer {

// data::recover_from_ric as runtime ops, so a loss on joint positions has a gradient with respect
// to the features: (B, T, 263) un-normalised -> (B, T, 22, 3). Equal to recover_from_ric within
// float rounding (the yaw is summed in float here, in double there).
Tensor recover_from_ric_graph(const Tensor& features);

struct JointGuidanceOptions {
  int64_t from_step = 0;  // guide the last `from_step` steps of the (respaced) process
  int64_t iters = 4;      // gradient steps per guided prediction
  float lr = 0.5f;        // the Polyak step's fraction: α = lr · L / ‖∇L‖² per row
};

// Wraps a denoiser: on the guided steps, x̂0 (normalised) takes `iters` gradient steps on each row's
// L = Σ ‖joint − target‖² / n over its targets that are not NaN: a Polyak step α = lr·L/‖∇L‖²,
// halved until L falls (a row whose L never falls is left as it was), with the known features put
// back after each step (blend_known with known, mask).
class JointGuidedDenoiser : public Denoiser {
 public:
  // targets (B, T, K, 3) canonical-frame metres, NaN where a joint has no target; joints: the K
  // skeleton indices.
  JointGuidedDenoiser(Denoiser& inner, const GaussianDiffusion& diffusion, Tensor mean, Tensor std, Tensor targets,
                      std::vector<int> joints, Tensor known, Tensor mask, const JointGuidanceOptions& opt);
  Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) override;

 private:
  Denoiser& inner_;
  int64_t last_guided_timestep_;  // model timesteps at or below this are guided
  Tensor mean_, std_, target_, weight_, known_, mask_;
  IndexTensor joints_;
  JointGuidanceOptions opt_;
};

}  // namespace pm::infer
