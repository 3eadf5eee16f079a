// Kinematics of the procedural corpus (see kinematics.h): FK of the trunk, two-bone IK of the limbs,
// the footstep planner and the pelvis-height correction that keeps planted feet reachable.
#include "data/synth/kinematics.h"

#include <algorithm>

#include "data/motion_repr.h"
#include "data/skeleton.h"

namespace pm::data::synth {

Quat operator*(Quat a, Quat b) {
  return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
          a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

V3 rotate(Quat q, V3 v) {
  // v' = v + 2w (u x v) + 2 u x (u x v), u the vector part.
  const V3 u{q.x, q.y, q.z};
  const V3 t = cross(u, v) * 2.0f;
  return v + t * q.w + cross(u, t);
}

Quat axis_angle(V3 a, float angle) {
  const float s = std::sin(0.5f * angle);
  return {std::cos(0.5f * angle), a.x * s, a.y * s, a.z * s};
}

float envelope(float t, float a, float b, float c, float d) {
  if (t <= a || t >= d) return 0.0f;
  if (t < b) return smoothstep((t - a) / std::max(b - a, 1e-3f));
  if (t <= c) return 1.0f;
  return 1.0f - smoothstep((t - c) / std::max(d - c, 1e-3f));
}

float Rng::uniform() {
  if (next_ == 16) {
    gen_.uniform(buf_, 16);
    next_ = 0;
  }
  return buf_[next_++];
}

int Rng::integer(int lo, int hi) {
  const int v = lo + static_cast<int>(uniform() * static_cast<float>(hi - lo + 1));
  return std::min(v, hi);
}

namespace {

// Knee flexion never exceeds this (the corpus tests check 150 degrees), nor goes below a few
// degrees: a straight knee makes the IK's bending direction ill-defined.
constexpr float kKneeMaxFlex = 145.0f * kPi / 180.0f;
constexpr float kReachFraction = 0.999f;
// Planted feet keep the hip within kLegPlanted * reach of the ankle (the pelvis is lowered to make
// it so), which keeps the knee bent by at least ~16 degrees, out of the IK's fast region; the soft
// zone only acts on swing targets beyond it. Arms have no such correction, so theirs is wider.
constexpr float kLegPlanted = 0.99f;
constexpr float kLegSoft = 0.99f;
constexpr float kArmSoft = 0.9f;

Body make_body() {
  Body b;
  const Tensor off = reference_offsets();
  PM_CHECK(off.shape() == (Shape{kJoints, 3}), "synth: reference_offsets() must be (22, 3), got ", off.shape());
  for (int j = 0; j < kJoints; ++j) b.offset[j] = {off.data()[3 * j], off.data()[3 * j + 1], off.data()[3 * j + 2]};
  b.thigh = norm(b.offset[kLeftKnee]);
  b.shank = norm(b.offset[kLeftAnkle]);
  b.foot = norm(b.offset[kLeftFoot]);
  b.upper_arm = norm(b.offset[kLeftElbow]);
  b.forearm = norm(b.offset[kLeftWrist]);
  PM_CHECK(b.thigh > 0.1f && b.shank > 0.1f && b.upper_arm > 0.1f && b.forearm > 0.1f,
           "synth: reference_offsets() has implausible limb lengths (thigh ", b.thigh, ", shank ", b.shank,
           ", upper arm ", b.upper_arm, ", forearm ", b.forearm, " m)");
  b.leg_reach = b.thigh + b.shank;
  b.arm_reach = b.upper_arm + b.forearm;
  b.ankle_rest_y = std::max(0.0f, -b.offset[kLeftFoot].y);
  b.toe_rest_y = b.ankle_rest_y + b.offset[kLeftFoot].y;
  b.hip_local = {b.offset[kLeftHip], b.offset[kRightHip]};
  b.stand_root_y = b.ankle_rest_y + (kLegPlanted - 0.002f) * b.leg_reach - b.offset[kLeftHip].y;
  const V3 chest = b.offset[kSpine1] + b.offset[kSpine2] + b.offset[kSpine3];
  b.shoulder_local = {chest + b.offset[kLeftCollar] + b.offset[kLeftShoulder],
                      chest + b.offset[kRightCollar] + b.offset[kRightShoulder]};
  for (int s = 0; s < 2; ++s) {
    const V3 foot = s == 0 ? b.offset[kLeftFoot] : b.offset[kRightFoot];
    b.toe_rest_local[s] = V3{b.hip_local[s].x, b.ankle_rest_y, b.hip_local[s].z} + foot;
  }
  return b;
}

// Two-bone IK: from `a`, bones l1 then l2 towards `target`, bending towards `pole`. Writes the
// middle and end joints. Both bones keep their lengths exactly; only the end may fall short of the
// target: the distance is clamped below at d_min and, beyond soft * reach, eased towards
// reach * kReachFraction. The easing matters because near full extension the middle joint moves
// many times faster than the end (d(height)/d(dist) grows like 1/sqrt(reach - dist)), which shows
// up as knee and elbow "pops".
void two_bone(V3 a, V3 target, float l1, float l2, V3 pole, float d_min, float soft, V3* mid, V3* end) {
  V3 d = target - a;
  float dist = norm(d);
  const V3 u = dist > 1e-6f ? d * (1.0f / dist) : V3{0, -1, 0};
  const float ds = soft * (l1 + l2), dm = kReachFraction * (l1 + l2);
  if (dist > ds && dm > ds) dist = ds + (dm - ds) * (1.0f - std::exp(-(dist - ds) / (dm - ds)));
  dist = std::max(dist, d_min);
  V3 p = pole - u * dot(u, pole);
  float pn = norm(p);
  if (pn < 1e-4f) {  // pole along the limb: any perpendicular will do
    p = cross(u, V3{1, 0, 0});
    pn = norm(p);
  }
  p = p * (1.0f / pn);
  const float x = (l1 * l1 - l2 * l2 + dist * dist) / (2.0f * dist);
  const float h = std::sqrt(std::max(0.0f, l1 * l1 - x * x));
  *mid = a + u * x + p * h;
  *end = a + u * dist;
}

Quat root_quat(const Channels& ch, int t) {
  return rot_y(ch.heading[t]) * rot_x(ch.pelvis_pitch[t]) * rot_z(-ch.pelvis_roll[t]);
}

Quat foot_quat(const Channels& ch, int s, int t) { return rot_y(ch.foot_yaw[s][t]) * rot_x(ch.foot_pitch[s][t]); }

// A running maximum over +-r frames, then a triangular blur of radius r: the result is >= the
// input everywhere (each blurred value averages maxima that cover the frame) and smooth.
std::vector<float> smooth_upper(const std::vector<float>& v, int r) {
  const int n = static_cast<int>(v.size());
  std::vector<float> m(n), out(n);
  for (int i = 0; i < n; ++i) {
    float best = 0;
    for (int k = std::max(0, i - r); k <= std::min(n - 1, i + r); ++k) best = std::max(best, v[k]);
    m[i] = best;
  }
  for (int i = 0; i < n; ++i) {
    float acc = 0, wsum = 0;
    for (int k = -r; k <= r; ++k) {
      const int j = std::clamp(i + k, 0, n - 1);
      const float w = static_cast<float>(r + 1 - std::abs(k));
      acc += w * m[j];
      wsum += w;
    }
    out[i] = acc / wsum;
  }
  return out;
}

}  // namespace

const Body& body() {
  static const Body b = make_body();
  return b;
}

V3 side_v(int side, V3 v) { return side == 0 ? v : V3{-v.x, v.y, v.z}; }

V3 rest_wrist(int side) {
  const Body& b = body();
  return side_v(side, {0.05f, -0.975f * b.arm_reach, 0.05f});
}

V3 rest_elbow_pole(int side) { return side_v(side, {0.3f, 0.0f, -1.0f}); }

V3 rest_toe_world(int side, float x, float z, float yaw) {
  return V3{x, 0, z} + yaw_rotate(body().toe_rest_local[side], yaw);
}

Channels::Channels(int frames) : T(frames) {
  for (auto* v : {&heading, &root_x, &root_z, &pelvis_pitch, &pelvis_roll, &spine_bend, &spine_twist, &spine_side,
                  &head_pitch, &head_yaw})
    v->assign(frames, 0.0f);
  root_y.assign(frames, body().stand_root_y);
  for (int s = 0; s < 2; ++s) {
    toe[s].assign(frames, V3{});
    foot_yaw[s].assign(frames, 0.0f);
    foot_pitch[s].assign(frames, 0.0f);
    wrist[s].assign(frames, rest_wrist(s));
    elbow_pole[s].assign(frames, rest_elbow_pole(s));
  }
  plant_feet_at_rest();
}

void Channels::plant_feet_at_rest() {
  for (int s = 0; s < 2; ++s)
    for (int t = 0; t < T; ++t) {
      toe[s][t] = rest_toe_world(s, root_x[t], root_z[t], heading[t]);
      foot_yaw[s][t] = heading[t];
      foot_pitch[s][t] = 0.0f;
    }
}

void Channels::arms_at_rest() {
  for (int s = 0; s < 2; ++s)
    for (int t = 0; t < T; ++t) wrist[s][t] = rest_wrist(s), elbow_pole[s][t] = rest_elbow_pole(s);
}

void apply_swings(Channels& ch, std::vector<Swing> swings) {
  std::sort(swings.begin(), swings.end(), [](const Swing& a, const Swing& b) { return a.t0 < b.t0; });
  for (int s = 0; s < 2; ++s) {
    V3 plant = ch.toe[s][0];
    float plant_yaw = ch.foot_yaw[s][0];
    std::vector<const Swing*> mine;
    for (const Swing& w : swings)
      if (w.side == s) mine.push_back(&w);
    size_t k = 0;
    float last_land = -1e9f;
    for (int t = 0; t < ch.T; ++t) {
      const float ft = static_cast<float>(t);
      while (k < mine.size() && ft > mine[k]->t1) {  // swing k finished: its target is the plant
        last_land = mine[k]->t1;
        plant = mine[k]->to, plant_yaw = mine[k]->to_yaw;
        ++k;
      }
      const Swing* w = k < mine.size() ? mine[k] : nullptr;
      if (w && ft >= w->t0) {
        const float u = (ft - w->t0) / (w->t1 - w->t0);
        // The toe leaves and lands nearly vertically (horizontal travel waits for clearance, so a
        // low toe never moves fast: no skating), on a cubic: its peak acceleration, 6 D / N² for a
        // stride D over N frames, is the lowest of the usual smooth profiles.
        const float h = smoothstep((u - 0.04f) / 0.92f);
        const float bump = std::sin(kPi * clamp01(u));
        V3 p = lerp(plant, w->to, h);
        p.y += w->lift * std::pow(bump, 0.7f);
        p = p + yaw_rotate(w->excursion, w->excursion_yaw) * (bump * bump);
        ch.toe[s][t] = p;
        float dyaw = std::remainder(w->to_yaw - plant_yaw, 2.0f * kPi);
        ch.foot_yaw[s][t] = plant_yaw + dyaw * smoothstep(u);
        ch.foot_pitch[s][t] = w->heel_off * (1.0f - smoothstep(u / 0.6f));
      } else {
        ch.toe[s][t] = plant;
        ch.foot_yaw[s][t] = plant_yaw;
        // Heel-off over the last frames of stance before the next swing.
        float pitch = 0.0f;
        if (w) {
          const float ramp = std::clamp(0.5f * (w->t0 - last_land), 1.0f, 10.0f);
          if (ft > w->t0 - ramp) pitch = w->heel_off * smoothstep((ft - (w->t0 - ramp)) / ramp);
        }
        ch.foot_pitch[s][t] = pitch;
      }
    }
  }
}

void plan_gait(Channels& ch, const GaitOptions& opt) {
  const float last = static_cast<float>(ch.T - 1);
  const float swing_len = (1.0f - opt.duty) * opt.period;
  // Path value at fractional frame t; past the last frame the path continues at its final
  // velocity, so the steps that end a clip land where the body is going, not behind it, and before
  // the first frame it comes at its first velocity (a gait already under way at frame 0).
  auto at = [&](const std::vector<float>& v, float t) {
    if (t > last && ch.T >= 2) return v[ch.T - 1] + (v[ch.T - 1] - v[ch.T - 2]) * (t - last);
    if (t < 0 && ch.T >= 2) return v[0] + (v[1] - v[0]) * t;
    const float c = std::clamp(t, 0.0f, last);
    const int i = static_cast<int>(c);
    const int j = std::min(i + 1, ch.T - 1);
    return v[i] + (v[j] - v[i]) * (c - static_cast<float>(i));
  };
  std::vector<Swing> swings;
  for (int s = 0; s < 2; ++s) {
    const float phase = s == opt.first_side ? 0.0f : 0.5f;
    const float side_out = s == 0 ? opt.toe_out : -opt.toe_out;
    V3 hold = ch.toe[s][0];
    float k = 0;
    float s0 = opt.start + phase * opt.period;
    for (;; k += 1) {
      const float lift_t = s0 + k * opt.period;
      const float land_t = lift_t + swing_len;
      if (land_t > last + swing_len) break;
      // Planted where the hip will be 40% into the stance: the foot spends more of its stance
      // behind the hip, where heel-off lengthens the leg, than ahead of it.
      const float mid = land_t + 0.4f * opt.duty * opt.period;
      const bool regular = lift_t < opt.stop;
      const float when = regular ? mid : last;
      Swing w;
      w.side = s, w.t0 = lift_t, w.t1 = land_t, w.lift = opt.lift, w.heel_off = opt.heel_off;
      w.to = rest_toe_world(s, at(ch.root_x, when), at(ch.root_z, when), at(ch.heading, when));
      w.to_yaw = at(ch.heading, when) + (regular ? side_out : 0.0f);
      if (!regular) {
        // One closing step to the standing pose, only when the foot is not already there.
        if (!opt.final_rest || norm(w.to - hold) < 0.03f || land_t > last) break;
      }
      swings.push_back(w);
      hold = w.to;
      if (!regular) break;
    }
  }
  apply_swings(ch, swings);
}

Tensor realize(Channels ch) {
  const Body& b = body();
  const int T = ch.T;
  const float d_min = std::sqrt(b.thigh * b.thigh + b.shank * b.shank +
                                2.0f * b.thigh * b.shank * std::cos(kKneeMaxFlex)) + 0.005f;
  const float d_max = b.leg_reach * kLegPlanted - 0.001f;

  // Pelvis height: lower it where a foot would be out of reach, raise it where a knee would fold
  // past its limit; both corrections are smoothed upper envelopes, so velocities stay continuous.
  std::vector<float> lower(T, 0.0f), raise(T, 0.0f);
  for (int t = 0; t < T; ++t) {
    const Quat q0 = root_quat(ch, t);
    for (int s = 0; s < 2; ++s) {
      const V3 ankle = ch.toe[s][t] - rotate(foot_quat(ch, s, t), b.offset[s == 0 ? kLeftFoot : kRightFoot]);
      const V3 hip_rel = rotate(q0, b.hip_local[s]);
      const float dx = ch.root_x[t] + hip_rel.x - ankle.x, dz = ch.root_z[t] + hip_rel.z - ankle.z;
      const float dxz2 = dx * dx + dz * dz;
      const float y_max = ankle.y - hip_rel.y + std::sqrt(std::max(d_max * d_max - dxz2, 0.0f));
      const float y_min = ankle.y - hip_rel.y + std::sqrt(std::max(d_min * d_min - dxz2, 0.0f));
      lower[t] = std::max(lower[t], ch.root_y[t] - y_max);
      raise[t] = std::max(raise[t], y_min - ch.root_y[t]);
    }
  }
  lower = smooth_upper(lower, 4);
  raise = smooth_upper(raise, 4);
  for (int t = 0; t < T; ++t) ch.root_y[t] += raise[t] - lower[t];

  Tensor out = Tensor::empty(Shape{T, kJoints, 3});
  for (int t = 0; t < T; ++t) {
    std::array<V3, kJoints> p;
    std::array<Quat, kJoints> g;
    std::array<Quat, kJoints> local;
    local.fill(Quat{});
    local[kPelvis] = root_quat(ch, t);
    const Quat spine = rot_y(ch.spine_twist[t] / 3) * rot_x(ch.spine_bend[t] / 3) * rot_z(-ch.spine_side[t] / 3);
    local[kSpine1] = local[kSpine2] = local[kSpine3] = spine;
    local[kNeck] = rot_y(ch.head_yaw[t]) * rot_x(ch.head_pitch[t]);
    p[kPelvis] = {ch.root_x[t], ch.root_y[t], ch.root_z[t]};
    g[kPelvis] = local[kPelvis];
    for (int j = 1; j < kJoints; ++j) {
      const int par = kParents[j];
      p[j] = p[par] + rotate(g[par], b.offset[j]);
      g[j] = g[par] * local[j];
    }
    // Legs: IK from the hip to the ankle under the toe target; the knee bends towards the foot's
    // forward direction, so it never hyperextends.
    for (int s = 0; s < 2; ++s) {
      const int hip = s == 0 ? kLeftHip : kRightHip, knee = s == 0 ? kLeftKnee : kRightKnee;
      const int ankle = s == 0 ? kLeftAnkle : kRightAnkle, toe = s == 0 ? kLeftFoot : kRightFoot;
      const Quat fq = foot_quat(ch, s, t);
      const V3 ankle_target = ch.toe[s][t] - rotate(fq, b.offset[toe]);
      const V3 pole = yaw_rotate(V3{0, 0.15f, 1}, ch.foot_yaw[s][t]);
      two_bone(p[hip], ankle_target, b.thigh, b.shank, pole, d_min, kLegSoft, &p[knee], &p[ankle]);
      p[toe] = p[ankle] + rotate(fq, b.offset[toe]);
    }
    // Arms: IK from the shoulder to the wrist target (heading frame).
    for (int s = 0; s < 2; ++s) {
      const int sh = s == 0 ? kLeftShoulder : kRightShoulder, el = s == 0 ? kLeftElbow : kRightElbow;
      const int wr = s == 0 ? kLeftWrist : kRightWrist;
      const V3 target = p[sh] + yaw_rotate(ch.wrist[s][t], ch.heading[t]);
      const V3 pole = yaw_rotate(ch.elbow_pole[s][t], ch.heading[t]);
      two_bone(p[sh], target, b.upper_arm, b.forearm, pole, 0.35f * b.arm_reach, kArmSoft, &p[el], &p[wr]);
    }
    float* o = out.data() + static_cast<int64_t>(t) * kJoints * 3;
    for (int j = 0; j < kJoints; ++j) o[3 * j] = p[j].x, o[3 * j + 1] = p[j].y, o[3 * j + 2] = p[j].z;
  }
  return out;
}

}  // namespace pm::data::synth
