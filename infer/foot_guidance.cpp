// See foot_guidance.h.
#include "infer/foot_guidance.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "data/motion_repr.h"
#include "data/quaternion.h"
#include "data/skeleton.h"
#include "tensor/ops.h"

namespace pm::infer {

namespace {

using data::Vec3;
using data::operator+;
using data::operator-;
using data::operator*;
using data::feat::ric;

Vec3 load(const float* f, int j) { return {f[ric(j)], f[ric(j) + 1], f[ric(j) + 2]}; }
void store(float* f, int j, const Vec3& v) {
  for (int k = 0; k < 3; ++k) f[ric(j) + k] = static_cast<float>(v[static_cast<size_t>(k)]);
}

constexpr int kFeet[2] = {10, 11};

}  // namespace

int64_t plant_feet(Tensor& features, const std::vector<int64_t>& lengths, const FootGuidanceOptions& opt) {
  PM_CHECK(features.defined() && features.ndim() == 3 && features.size(2) == data::kFeatures,
           "foot planting: expected features (B, T, ", data::kFeatures, "), got ",
           features.defined() ? features.shape().str() : "undefined");
  const int64_t B = features.size(0), T = features.size(1);
  PM_CHECK(static_cast<int64_t>(lengths.size()) == B, "foot planting: expected one length per row (", B, "), got ",
           lengths.size());
  PM_CHECK(opt.blend >= 0, "foot planting: expected blend >= 0 frames, got ", opt.blend);
  const Tensor before = features.clone();
  int64_t moved = 0;
  std::vector<data::Quat> rot;
  std::vector<Vec3> pos, world(static_cast<size_t>(T)), shift(static_cast<size_t>(T));
  std::vector<double> weight(static_cast<size_t>(T));
  for (int64_t b = 0; b < B; ++b) {
    const int64_t n = std::min(T, lengths[static_cast<size_t>(b)]);
    if (n < 2) continue;
    float* clip = features.data() + b * T * data::kFeatures;
    data::recover_root(clip, n, rot, pos);
    for (int foot : kFeet) {
      for (int64_t t = 0; t < n; ++t) {
        const Vec3 r = load(clip + t * data::kFeatures, foot);
        world[static_cast<size_t>(t)] = data::qrot(data::qinv(rot[static_cast<size_t>(t)]), r);
        shift[static_cast<size_t>(t)] = {0, 0, 0}, weight[static_cast<size_t>(t)] = 0;
      }
      auto low = [&](int64_t t) { return world[static_cast<size_t>(t)][1] < opt.height; };
      for (int64_t a = 0; a < n;) {
        if (!low(a)) {
          ++a;
          continue;
        }
        int64_t e = a;
        while (e + 1 < n && low(e + 1)) ++e;
        if (e > a) {  // a contact: frames a..e (world xz = rotated ric + the root's xz)
          double mx = 0, mz = 0;
          for (int64_t t = a; t <= e; ++t)
            mx += world[static_cast<size_t>(t)][0] + pos[static_cast<size_t>(t)][0],
                mz += world[static_cast<size_t>(t)][2] + pos[static_cast<size_t>(t)][2];
          mx /= static_cast<double>(e - a + 1), mz /= static_cast<double>(e - a + 1);
          auto delta = [&](int64_t t) {
            return Vec3{mx - world[static_cast<size_t>(t)][0] - pos[static_cast<size_t>(t)][0], 0,
                        mz - world[static_cast<size_t>(t)][2] - pos[static_cast<size_t>(t)][2]};
          };
          for (int64_t t = a; t <= e; ++t) shift[static_cast<size_t>(t)] = delta(t), weight[static_cast<size_t>(t)] = 2;
          const Vec3 first = delta(a), last = delta(e);
          for (int64_t d = 1; d <= opt.blend; ++d) {
            const double w = 1.0 - static_cast<double>(d) / static_cast<double>(opt.blend + 1);
            for (const auto& [t, edge] : {std::pair{a - d, first}, std::pair{e + d, last}})
              if (t >= 0 && t < n && !low(t) && w > weight[static_cast<size_t>(t)])
                shift[static_cast<size_t>(t)] = w * edge, weight[static_cast<size_t>(t)] = w;
          }
        }
        a = e + 1;
      }
      for (int64_t t = 0; t < n; ++t) {
        if (weight[static_cast<size_t>(t)] == 0) continue;
        // The shift in the facing frame: ric = R·(world − root).
        float* row = clip + t * data::kFeatures;
        store(row, foot, load(row, foot) + data::qrot(rot[static_cast<size_t>(t)], shift[static_cast<size_t>(t)]));
        ++moved;
      }
    }
  }
  follow_feet_with_legs(before, features);
  return moved;
}

void follow_feet_with_legs(const Tensor& before, Tensor& after) {
  PM_CHECK(before.defined() && after.defined() && before.shape() == after.shape() && before.ndim() == 3 &&
               before.size(2) == data::kFeatures,
           "follow_feet_with_legs: expected two feature tensors (B, T, ", data::kFeatures, ") of one shape, got ",
           before.defined() ? before.shape().str() : "undefined", " and ", after.defined() ? after.shape().str() : "undefined");
  constexpr int kLegs[2][4] = {{1, 4, 7, 10}, {2, 5, 8, 11}};  // hip, knee, ankle, foot
  constexpr double kReach = 0.98;
  const int64_t frames = before.size(0) * before.size(1);
  for (int64_t i = 0; i < frames; ++i) {
    const float* b = before.data() + i * data::kFeatures;
    float* a = after.data() + i * data::kFeatures;
    for (const auto& leg : kLegs) {
      const int foot = leg[3];
      if (std::equal(a + ric(foot), a + ric(foot) + 3, b + ric(foot))) continue;
      const Vec3 hip = load(b, leg[0]), knee = load(b, leg[1]), ankle = load(b, leg[2]), toe = load(b, foot);
      const Vec3 foot_bone = toe - ankle;
      const double lf = data::norm(foot_bone);
      const double thigh = data::norm(knee - hip), shin = data::norm(ankle - knee);
      const Vec3 toe_to = load(a, foot);
      Vec3 target = ankle + (toe_to - toe);  // the ankle moves with its foot
      Vec3 d = target - hip;
      double dist = data::norm(d);
      // The reach, never shorter than where the leg already was (a straight stance leg stays valid).
      const double was = data::norm(ankle - hip);
      const double reach = std::max(kReach * (thigh + shin), was), inner = std::min(std::abs(thigh - shin) + 1e-6, was);
      Vec3 toe_at = toe_to;
      if (dist > reach && lf > 1e-9) {
        // A heel rise: the toe stays where it was sent and the foot bone turns about it, from its
        // old direction towards the hip, just far enough for the ankle to be in reach.
        const Vec3 from = (-1.0 / lf) * foot_bone, up = (1.0 / data::norm(hip - toe_to)) * (hip - toe_to);  // toe → ankle
        auto heel = [&](double f) {
          const Vec3 v = (1 - f) * from + f * up;
          return toe_to + (lf / data::norm(v)) * v;
        };
        if (data::norm(heel(1) - hip) <= reach) {
          double lo = 0, hi = 1;  // heel(hi) is in reach
          for (int it = 0; it < 40; ++it) (data::norm(heel((lo + hi) / 2) - hip) <= reach ? hi : lo) = (lo + hi) / 2;
          target = heel(hi), d = target - hip, dist = data::norm(d);
        }
      }
      if (dist > reach || dist < inner) {  // still out of reach: the foot is drawn back along the leg
        const Vec3 dir = dist > 1e-12 ? (1.0 / dist) * d : Vec3{0, -1, 0};
        dist = std::clamp(dist, inner, reach);
        d = dist * dir;
        target = hip + d;
        toe_at = target + foot_bone;
      }
      const Vec3 u = (1.0 / dist) * d;
      // The bend: the old knee's offset from the new hip-ankle line, else forward (+z, the facing).
      Vec3 pole = (knee - hip) - data::dot(knee - hip, u) * u;
      if (data::norm(pole) < 1e-9) pole = Vec3{0, 0, 1} - u[2] * u;
      pole = (1.0 / data::norm(pole)) * pole;
      const double along = (thigh * thigh - shin * shin + dist * dist) / (2 * dist);
      const double off = std::sqrt(std::max(thigh * thigh - along * along, 0.0));
      store(a, leg[1], hip + along * u + off * pole);
      store(a, leg[2], target);
      store(a, foot, toe_at);
    }
  }
}

FootGuidedDenoiser::FootGuidedDenoiser(Denoiser& inner, const GaussianDiffusion& diffusion, Tensor mean, Tensor std,
                                       std::vector<int64_t> lengths, const FootGuidanceOptions& opt, Tensor known,
                                       Tensor mask)
    : inner_(inner), mean_(std::move(mean)), std_(std::move(std)), known_(std::move(known)), mask_(std::move(mask)),
      lengths_(std::move(lengths)), opt_(opt) {
  PM_CHECK(opt.from_step >= 1 && opt.from_step <= diffusion.num_steps(), "foot planting: from_step ", opt.from_step,
           " is outside [1, ", diffusion.num_steps(), "]");
  PM_CHECK(mean_.defined() && std_.defined() && mean_.numel() == data::kFeatures && std_.numel() == data::kFeatures,
           "foot planting: expected a mean and std of ", data::kFeatures, " features");
  last_guided_timestep_ = diffusion.model_timestep(opt.from_step - 1);
}

Tensor FootGuidedDenoiser::predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) {
  Tensor x0 = inner_.predict_x0(x_t, t);
  if (t.empty() || t.front() > last_guided_timestep_) return x0;
  const Tensor raw = add(mul(x0, std_), mean_);
  Tensor planted = raw.clone();
  if (plant_feet(planted, lengths_, opt_) == 0) return x0;
  // Only the features plant_feet moved (the knees', ankles' and feet's ric positions) are written
  // back, normalised; every other feature keeps its bits.
  x0 = x0.clone();
  const float *m = mean_.data(), *sd = std_.data();
  const int64_t frames = x0.numel() / data::kFeatures;
  for (int64_t i = 0; i < frames; ++i)
    for (int j : {4, 5, 7, 8, 10, 11})
      for (int64_t k = ric(j); k < ric(j) + 3; ++k) {
        const int64_t at = i * data::kFeatures + k;
        if (planted.data()[at] != raw.data()[at]) x0.data()[at] = (planted.data()[at] - m[k]) / sd[k];
      }
  return known_.defined() ? blend_known(x0, known_, mask_) : x0;
}

}  // namespace pm::infer
