// See joint_guidance.h.
#include "infer/joint_guidance.h"

#include <algorithm>
#include <cmath>

#include "data/skeleton.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"

namespace pm::infer {

namespace {

// (T, T) ones where k < t (strict) or k <= t: a row vector (.., 1, T) times it is a cumulative sum.
Tensor prefix_sum_matrix(int64_t T, bool inclusive) {
  Tensor m = Tensor::zeros(Shape{T, T});
  for (int64_t k = 0; k < T; ++k)
    for (int64_t t = inclusive ? k : k + 1; t < T; ++t) m.data()[k * T + t] = 1.0f;
  return m;
}

// x (B, T, 1) -> its cumulative sum over T, (B, T, 1).
Tensor cumsum_frames(const Tensor& x, const Tensor& sum_matrix) {
  const int64_t B = x.size(0), T = x.size(1);
  return matmul(x.reshape(Shape{B, 1, T}), sum_matrix).reshape(Shape{B, T, 1});
}

}  // namespace

Tensor recover_from_ric_graph(const Tensor& f) {
  PM_CHECK(f.defined() && f.ndim() == 3 && f.size(2) == data::kFeatures, "recover_from_ric_graph: expected features (B, T, ",
           data::kFeatures, "), got ", f.defined() ? f.shape().str() : "undefined");
  const int64_t B = f.size(0), T = f.size(1);
  // Yaw: θ_t = Σ_{k<t} f[k, 0]; the root rotation (cos θ, 0, sin θ, 0) turns by φ = 2θ about +y.
  const Tensor phi = mul(cumsum_frames(narrow(f, 2, 0, 1), prefix_sum_matrix(T, false)), 2.0f);  // (B, T, 1)
  const Tensor c = cos(phi), s = sin(phi);
  // Root: pos_t = Σ_{k≤t} R(−φ_k)·v_{k−1}, with v the facing-frame velocity of the frame before.
  const Tensor v = narrow(f, 2, 1, 2);
  const Tensor v_prev = concat({Tensor::zeros(Shape{B, 1, 2}), narrow(v, 1, 0, T - 1)}, 1);
  const Tensor vx = narrow(v_prev, 2, 0, 1), vz = narrow(v_prev, 2, 1, 1);
  const Tensor sum_incl = prefix_sum_matrix(T, true);
  const Tensor px = cumsum_frames(sub(mul(vx, c), mul(vz, s)), sum_incl);
  const Tensor pz = cumsum_frames(add(mul(vx, s), mul(vz, c)), sum_incl);
  const Tensor root = concat({px, narrow(f, 2, 3, 1), pz}, 2).reshape(Shape{B, T, 1, 3});
  // Joints 1..21: the ric positions turned back by φ, plus the root's xz.
  const Tensor ric = narrow(f, 2, 4, 3 * (data::kJoints - 1)).reshape(Shape{B, T, data::kJoints - 1, 3});
  const Tensor rx = narrow(ric, 3, 0, 1), ry = narrow(ric, 3, 1, 1), rz = narrow(ric, 3, 2, 1);
  const Tensor c4 = c.reshape(Shape{B, T, 1, 1}), s4 = s.reshape(Shape{B, T, 1, 1});
  const Tensor wx = add(sub(mul(rx, c4), mul(rz, s4)), px.reshape(Shape{B, T, 1, 1}));
  const Tensor wz = add(add(mul(rx, s4), mul(rz, c4)), pz.reshape(Shape{B, T, 1, 1}));
  return concat({root, concat({wx, ry, wz}, 3)}, 2);
}

JointGuidedDenoiser::JointGuidedDenoiser(Denoiser& inner, const GaussianDiffusion& diffusion, Tensor mean, Tensor std,
                                         Tensor targets, std::vector<int> joints, Tensor known, Tensor mask,
                                         const JointGuidanceOptions& opt)
    : inner_(inner), mean_(std::move(mean)), std_(std::move(std)), known_(std::move(known)), mask_(std::move(mask)), opt_(opt) {
  PM_CHECK(targets.defined() && targets.ndim() == 4 && targets.size(2) == static_cast<int64_t>(joints.size()) &&
               targets.size(3) == 3,
           "joint guidance: expected targets (B, T, ", joints.size(), ", 3), got ", targets.shape());
  PM_CHECK(opt.from_step >= 1 && opt.from_step <= diffusion.num_steps(), "joint guidance: from_step ", opt.from_step,
           " is outside [1, ", diffusion.num_steps(), "]");
  last_guided_timestep_ = diffusion.model_timestep(opt.from_step - 1);
  // NaN targets get weight 0 (and target 0, so no NaN enters the graph); each row's squared errors
  // are averaged over its targets, so dense and sparse control take steps of one scale.
  target_ = targets.clone();
  weight_ = Tensor::zeros(targets.shape());
  const int64_t B = targets.size(0), per_row = targets.numel() / std::max<int64_t>(B, 1);
  for (int64_t b = 0; b < B; ++b) {
    int64_t n = 0;
    for (int64_t i = b * per_row; i < (b + 1) * per_row; ++i) n += std::isnan(target_.data()[i]) ? 0 : 1;
    const float w = n > 0 ? 1.0f / std::sqrt(static_cast<float>(n) / 3.0f) : 0.0f;
    for (int64_t i = b * per_row; i < (b + 1) * per_row; ++i) {
      const bool missing = std::isnan(target_.data()[i]);
      if (missing) target_.data()[i] = 0;
      weight_.data()[i] = missing ? 0.0f : w;
    }
  }
  std::vector<int64_t> idx(joints.begin(), joints.end());
  joints_ = IndexTensor(Shape{static_cast<int64_t>(idx.size())}, idx);
}

Tensor JointGuidedDenoiser::predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) {
  Tensor x0 = inner_.predict_x0(x_t, t);
  if (t.empty() || t.front() > last_guided_timestep_) return x0;
  const int64_t B = x0.size(0), n = x0.numel() / B;
  // Each row's loss: the mean squared distance to its targets (the weights carry the 1/count).
  auto row_losses = [&](const Tensor& x) {
    const Tensor d = mul(sub(index_select(recover_from_ric_graph(add(mul(x, std_), mean_)), 2, joints_), target_), weight_);
    const Tensor sq = mul(d, d);
    std::vector<double> out(static_cast<size_t>(B), 0.0);
    const int64_t per = sq.numel() / B;
    for (int64_t b = 0; b < B; ++b)
      for (int64_t i = 0; i < per; ++i) out[static_cast<size_t>(b)] += sq.data()[b * per + i];
    return std::make_pair(out, sq);
  };
  for (int64_t it = 0; it < opt_.iters; ++it) {
    Tensor g;
    std::vector<double> loss;
    {
      EnableGradGuard grad;
      Tensor v = x0.detach().clone();
      v.set_requires_grad(true);
      auto [l, sq] = row_losses(v);
      loss = l;
      sum(sq).backward();
      g = v.grad();
    }
    // A Polyak step per row, α = lr · L / ‖∇L‖² (scale-free: the root's velocity features and a
    // joint's position features differ by orders of magnitude), halved until the loss falls.
    std::vector<double> alpha(static_cast<size_t>(B), 0.0);
    for (int64_t b = 0; b < B; ++b) {
      double g2 = 0;
      for (int64_t i = 0; i < n; ++i) g2 += static_cast<double>(g.data()[b * n + i]) * g.data()[b * n + i];
      alpha[static_cast<size_t>(b)] = g2 > 0 ? opt_.lr * loss[static_cast<size_t>(b)] / g2 : 0.0;
    }
    Tensor next = x0.clone();
    std::vector<bool> settled(static_cast<size_t>(B), false);
    for (int tries = 0; tries < 8; ++tries) {
      for (int64_t b = 0; b < B; ++b)
        if (!settled[static_cast<size_t>(b)])
          for (int64_t i = 0; i < n; ++i)
            next.data()[b * n + i] = x0.data()[b * n + i] - static_cast<float>(alpha[static_cast<size_t>(b)]) * g.data()[b * n + i];
      next = blend_known(next, known_, mask_);
      const std::vector<double> after = row_losses(next).first;
      bool all = true;
      for (int64_t b = 0; b < B; ++b) {
        if (settled[static_cast<size_t>(b)]) continue;
        if (after[static_cast<size_t>(b)] <= loss[static_cast<size_t>(b)]) settled[static_cast<size_t>(b)] = true;
        else alpha[static_cast<size_t>(b)] *= 0.5, all = false;
      }
      if (all) break;
    }
    for (int64_t b = 0; b < B; ++b)  // a row whose loss never fell keeps its prediction
      if (!settled[static_cast<size_t>(b)]) std::copy(x0.data() + b * n, x0.data() + (b + 1) * n, next.data() + b * n);
    x0 = next;
  }
  return x0;
}

}  // namespace pm::infer
