// The single-person action families and the two-person interactions (see families.h). Each family
// draws its parameters, writes the channels of kinematics.h, and `realize` makes the joints. Times
// are in frames (20 fps), distances in metres, angles in radians unless a name says otherwise.
#include "data/synth/families.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "data/skeleton.h"
#include "data/synth/kinematics.h"
#include "tensor/check.h"

namespace pm::data::synth {

std::string MotionLabel::word(const std::string& key, const std::string& fallback) const {
  for (const auto& [k, v] : words)
    if (k == key) return v;
  return fallback;
}

double MotionLabel::number(const std::string& key, double fallback) const {
  for (const auto& [k, v] : numbers)
    if (k == key) return v;
  return fallback;
}

MotionLabel mirror_label(const MotionLabel& label) {
  auto swap_lr = [](const std::string& v) {
    if (v == "left") return std::string("right");
    if (v == "right") return std::string("left");
    return v;
  };
  MotionLabel m = label;
  for (auto& [k, v] : m.words) v = swap_lr(v);
  m.overlay_side = swap_lr(m.overlay_side);
  return m;
}

namespace {

constexpr float kGravity = 9.81f / (kFps * kFps);  // m / frame²
// Oscillations (waves, claps, sways) keep amplitude * omega² under this, so joint accelerations
// stay in the range of everyday motion (4 cm/frame² = 16 m/s²).
constexpr float kMaxOscAccel = 0.04f;

const char* side_name(int s) { return s == 0 ? "left" : "right"; }

float osc_amplitude(float amp, float freq_hz) {
  const float w = 2.0f * kPi * freq_hz / kFps;
  return std::min(amp, kMaxOscAccel / (w * w));
}

struct Gen {
  Rng& r;
  MotionLabel& lab;
  LocomotionOptions loco{};  // honoured by walk, jog and run only
  void word(const std::string& k, const std::string& v) { lab.words.emplace_back(k, v); }
  void num(const std::string& k, double v) { lab.numbers.emplace_back(k, v); }
};

V3 forward_of(float yaw) { return yaw_rotate(V3{0, 0, 1}, yaw); }

// Integrates a root path: speed (m/frame) along heading + rel_dir, heading += turn (rad/frame).
void integrate_path(Channels& ch, const std::vector<float>& speed, float rel_dir, const std::vector<float>& turn) {
  for (int t = 1; t < ch.T; ++t) {
    ch.heading[t] = ch.heading[t - 1] + 0.5f * (turn[t - 1] + turn[t]);
    const V3 d = forward_of(0.5f * (ch.heading[t - 1] + ch.heading[t]) + rel_dir);
    const float v = 0.5f * (speed[t - 1] + speed[t]);
    ch.root_x[t] = ch.root_x[t - 1] + v * d.x;
    ch.root_z[t] = ch.root_z[t - 1] + v * d.z;
  }
}

std::vector<float> profile(int T, float a, float b, float c, float d, float value) {
  std::vector<float> v(T);
  for (int t = 0; t < T; ++t) v[t] = value * envelope(static_cast<float>(t), a, b, c, d);
  return v;
}

// Arms swing with the opposite foot (which keeps them in phase with any gait); `bent` blends the
// relaxed hanging arm (walk) towards a bent running arm.
void arm_swing(Channels& ch, float amp, float bent) {
  const Body& b = body();
  for (int t = 0; t < ch.T; ++t) {
    const V3 root{ch.root_x[t], 0, ch.root_z[t]};
    const V3 fwd = forward_of(ch.heading[t]);
    for (int s = 0; s < 2; ++s) {
      const int o = 1 - s;
      const float rest_fwd = b.toe_rest_local[o].z;
      const float f = dot(ch.toe[o][t] - root, fwd) - rest_fwd;
      const float up = ch.toe[o][t].y - b.toe_rest_y;  // marching: knees up, arms up
      const V3 base = lerp(rest_wrist(s), side_v(s, {0.06f, -0.55f * b.arm_reach, 0.22f}), bent);
      ch.wrist[s][t] = base + V3{0, 0.25f * amp * std::fabs(f), amp * (f + 0.6f * up)};
    }
  }
}

// Arm action targets (heading frame, relative to the shoulder), for one side.
V3 wave_pose(int s) { return side_v(s, {0.26f, 0.30f, 0.14f}); }
V3 guard_pose(int s) { return side_v(s, {-0.10f, -0.16f, 0.24f}); }

// Interpolates wrist targets along an arc about the shoulder (direction and distance separately):
// a straight line between a hanging and a raised arm passes near the shoulder, where the elbow
// would have to fold and unfold in a few frames.
V3 arc(V3 a, V3 b, float k) {
  const float la = norm(a), lb = norm(b);
  if (la < 1e-4f || lb < 1e-4f) return lerp(a, b, k);
  const V3 ua = a * (1.0f / la), ub = b * (1.0f / lb);
  // A quadratic Bezier on directions through a control point pushed forward as the two ends
  // become opposite (hanging -> overhead passes in front of the body, not through the shoulder).
  const float opposite = std::max(0.0f, -dot(ua, ub));
  V3 m = ua + ub + V3{0, 0, 1.5f * opposite};
  const float lm = norm(m);
  m = lm > 1e-4f ? m * (1.0f / lm) : V3{0, 0, 1};
  const V3 d = ua * ((1 - k) * (1 - k)) + m * (2 * k * (1 - k)) + ub * (k * k);
  const float ld = norm(d);
  if (ld < 1e-4f) return lerp(a, b, k);
  return d * ((la + (lb - la) * k) / ld);
}

// Blends arm `s` towards target(t) with weight w(t).
void blend_arm(Channels& ch, int s, const std::function<V3(int)>& target, const std::function<float(int)>& w,
               V3 pole) {
  for (int t = 0; t < ch.T; ++t) {
    const float k = w(t);
    if (k <= 0) continue;
    ch.wrist[s][t] = arc(ch.wrist[s][t], target(t), k);
    ch.elbow_pole[s][t] = lerp(ch.elbow_pole[s][t], pole, k);
  }
}

// Waving with hand s over [a, d] (raise until b, lower from c).
void add_wave(Channels& ch, int s, float a, float b, float c, float d, float freq, float amp) {
  const float A = osc_amplitude(amp, freq);
  blend_arm(
      ch, s,
      [&](int t) {
        return wave_pose(s) + side_v(s, {A * std::sin(2 * kPi * freq * (t - b) / kFps), 0, 0});
      },
      [&](int t) { return envelope(static_cast<float>(t), a, b, c, d); }, side_v(s, {1.0f, -0.6f, -0.4f}));
}

void add_clap(Channels& ch, float a, float b, float c, float d, float freq) {
  const Body& bd = body();
  const float A = osc_amplitude(0.09f, freq);
  for (int s = 0; s < 2; ++s) {
    const float sx = bd.shoulder_local[0].x;
    blend_arm(
        ch, s,
        [&](int t) {
          const float ph = 2 * kPi * freq * (t - b) / kFps;
          const float half_gap = 0.035f + A * (1.0f - std::cos(ph)) * envelope(static_cast<float>(t), a, b, c, d);
          return side_v(s, {half_gap - sx, -0.16f, 0.36f});
        },
        [&](int t) { return envelope(static_cast<float>(t), a, b, c, d); }, side_v(s, {1.0f, -0.5f, -0.3f}));
  }
}

void add_raise(Channels& ch, int s, float a, float b, float c, float d, const std::string& dir) {
  const Body& bd = body();
  const float R = 0.96f * bd.arm_reach;
  V3 target = dir == "up" ? V3{0.08f, R, 0.06f} : dir == "forward" ? V3{-0.04f, 0.02f, R} : V3{R, 0.05f, 0.02f};
  V3 pole = dir == "up" ? V3{0.3f, -0.3f, -1} : dir == "forward" ? V3{0.6f, -1, 0} : V3{0, -1, -0.6f};
  blend_arm(
      ch, s, [&](int) { return side_v(s, target); }, [&](int t) { return envelope(static_cast<float>(t), a, b, c, d); },
      side_v(s, pole));
}

// ---- locomotion --------------------------------------------------------------------------------

struct LocoStyle {
  float speed;   // m/s
  float cadence; // steps/s
  float duty, lift, arm_amp, arm_bent, lean;
};

// A locomotion along heading + rel_dir at `speed`, with an optional constant turn rate (rad/s),
// starting from rest (or, with start_moving, at full speed with the gait two strides under way at
// frame 0); it ends in rest (stop=true) or keeps going to the last frame. Returns whether it stops:
// a clip too short for both ramps keeps going even when asked to stop.
bool locomotion(Channels& ch, Rng& r, const LocoStyle& st, float rel_dir, float turn_rate, bool stop,
                bool start_moving = false) {
  const int T = ch.T;
  float go = r.range(2, 10);  // drawn either way: a moving start leaves the other draws as they are
  const float ramp = std::clamp(st.speed * 8.0f, 10.0f, 24.0f);
  const float period = 2.0f * kFps / st.cadence;
  if (start_moving) go = -ramp - 1;  // the ramp-in is over before frame 0
  // Stopping needs room for both ramps and a few strides; short clips keep going instead.
  if (stop && static_cast<float>(T) - go < 2 * ramp + 3.5f * period) stop = false;
  const float end = stop ? static_cast<float>(T) - r.range(1.3f, 1.8f) * period : static_cast<float>(T) + 100;
  const float v = st.speed / kFps;
  integrate_path(ch, profile(T, go, go + ramp, end - ramp, end, v), rel_dir,
                 profile(T, go, go + ramp, end - ramp, end, turn_rate / kFps));
  ch.plant_feet_at_rest();
  GaitOptions g;
  g.start = start_moving ? -2.0f * period : go + 1;
  g.stop = end - 2, g.period = period, g.duty = st.duty, g.lift = st.lift;
  g.first_side = r.integer(0, 1);
  g.heel_off = std::min(1.0f, 0.7f + 0.08f * st.speed);
  plan_gait(ch, g);
  for (int t = 0; t < T; ++t) {
    const float e = envelope(static_cast<float>(t), go, go + ramp, end - ramp, end);
    ch.pelvis_pitch[t] = st.lean * e;
    ch.spine_bend[t] = 0.5f * st.lean * e;
  }
  arm_swing(ch, st.arm_amp, st.arm_bent);
  return stop;
}

// An arm action over a locomotion (walks forward while waving, ...), over part of the clip.
void add_overlay(Channels& ch, Gen& g) {
  const int T = ch.T;
  const float a = g.r.range(0.1f, 0.3f) * T, d = g.r.range(0.75f, 1.0f) * T;
  const float b = a + 16, c = d - 16;
  const int kind = g.r.integer(0, 2);
  if (kind == 0) {
    const int s = g.r.integer(0, 1);
    add_wave(ch, s, a, b, c, d, g.r.range(1.2f, 2.0f), g.r.range(0.06f, 0.12f));
    g.lab.overlay = "wave", g.lab.overlay_side = side_name(s);
  } else if (kind == 1) {
    const int s = g.r.integer(0, 2);
    for (int k = 0; k < 2; ++k)
      if (s == 2 || s == k) add_raise(ch, k, a, b, c, d, "up");
    g.lab.overlay = "raise_arms", g.lab.overlay_side = s == 2 ? "both" : side_name(s);
  } else {
    add_clap(ch, a, b, c, d, g.r.range(1.2f, 2.0f));
    g.lab.overlay = "clap", g.lab.overlay_side = "both";
  }
}

int length(Rng& r, float lo_s, float hi_s) {
  return std::clamp(static_cast<int>(r.range(lo_s, hi_s) * kFps), 40, kMaxFrames);
}

void maybe_overlay(Channels& ch, Gen& g, float p) {
  if (g.r.chance(p)) add_overlay(ch, g);
}

Tensor fam_walk(Gen& g, int gait) {  // 0 walk, 1 jog, 2 run
  static const char* names[] = {"walk", "jog", "run"};
  const float speed = gait == 0 ? g.r.range(0.8f, 1.6f) : gait == 1 ? g.r.range(2.0f, 2.8f) : g.r.range(3.0f, 4.0f);
  LocoStyle st{speed, 0, 0, 0, 0, 0, 0};
  if (gait == 0) st = {speed, 1.55f + 0.3f * speed, 0.62f, 0.11f, 0.35f, 0.0f, 0.03f};
  if (gait == 1) st = {speed, 2.45f + 0.12f * speed, 0.38f, 0.15f, 0.4f, 0.7f, 0.10f};
  if (gait == 2) st = {speed, 2.6f + 0.12f * speed, 0.30f, 0.22f, 0.45f, 1.0f, 0.16f};
  const int T = length(g.r, gait == 0 ? 3.0f : 2.5f, 9.8f);
  Channels ch(T);
  float turn = 0;
  std::string turn_word = "straight";
  if (g.r.chance(0.3f)) {
    turn = g.r.sign() * g.r.range(0.25f, 0.6f);
    turn_word = turn > 0 ? "left" : "right";
  }
  const bool drawn_stop = g.r.chance(0.4f);
  const bool stop = locomotion(ch, g.r, st, 0.0f, turn, drawn_stop && !g.loco.keep_going, g.loco.start_moving);
  g.lab.family = names[gait];
  g.word("curve", turn_word);
  g.word("ending", stop ? "stop" : "continue");
  g.num("speed_mps", speed);
  g.num("turn_rate_rad_s", std::fabs(turn));
  if (gait == 0) maybe_overlay(ch, g, 0.3f);
  return realize(ch);
}

Tensor fam_walk_backwards(Gen& g) {
  const float speed = g.r.range(0.5f, 1.1f);
  const int T = length(g.r, 3.0f, 9.0f);
  Channels ch(T);
  locomotion(ch, g.r, {speed, 1.5f + 0.3f * speed, 0.64f, 0.13f, 0.25f, 0.0f, -0.02f}, kPi, 0.0f, g.r.chance(0.5f));
  g.lab.family = "walk_backwards";
  g.num("speed_mps", speed);
  maybe_overlay(ch, g, 0.2f);
  return realize(ch);
}

Tensor fam_side_step(Gen& g) {
  const float speed = g.r.range(0.35f, 0.8f);
  const int s = g.r.integer(0, 1);
  const int T = length(g.r, 2.5f, 8.0f);
  Channels ch(T);
  // Moving to the left (+X) is heading + pi/2.
  locomotion(ch, g.r, {speed, 1.5f + 0.3f * speed, 0.6f, 0.13f, 0.0f, 0.0f, 0.0f}, s == 0 ? kPi / 2 : -kPi / 2, 0.0f,
             g.r.chance(0.6f));
  g.lab.family = "side_step";
  g.word("direction", side_name(s));
  g.num("speed_mps", speed);
  maybe_overlay(ch, g, 0.2f);
  return realize(ch);
}

Tensor fam_walk_circle(Gen& g) {
  const float speed = g.r.range(0.8f, 1.3f), radius = g.r.range(1.0f, 2.5f);
  const int s = g.r.integer(0, 1);
  const int T = length(g.r, 5.0f, 9.8f);
  Channels ch(T);
  const float turn = (s == 0 ? 1.0f : -1.0f) * speed / radius;
  locomotion(ch, g.r, {speed, 1.55f + 0.3f * speed, 0.62f, 0.12f, 0.3f, 0.0f, 0.02f}, 0.0f, turn, g.r.chance(0.3f));
  g.lab.family = "walk_circle";
  g.word("direction", s == 0 ? "left" : "right");  // counter-clockwise seen from above = turning left
  g.num("radius_m", radius);
  g.num("speed_mps", speed);
  maybe_overlay(ch, g, 0.2f);
  return realize(ch);
}

Tensor fam_turn(Gen& g) {
  const float angle = g.r.range(80.0f, 360.0f) * kPi / 180.0f;
  const float rate = g.r.range(70.0f, 140.0f) * kPi / 180.0f / kFps;  // rad/frame
  const int s = g.r.integer(0, 1);
  const float dur = std::max(angle / rate, 20.0f);
  const float go = g.r.range(5, 15);
  const int T = std::clamp(static_cast<int>(go + dur + g.r.range(25, 45)), 40, kMaxFrames);
  const float dur_fit = std::min(dur, static_cast<float>(T) - go - 25);
  Channels ch(T);
  const float sign = s == 0 ? 1.0f : -1.0f;
  for (int t = 0; t < T; ++t) ch.heading[t] = sign * angle * smoothstep((t - go) / dur_fit);
  ch.plant_feet_at_rest();
  GaitOptions o;
  o.start = go + 1, o.stop = go + dur_fit - 6, o.period = g.r.range(22, 28), o.duty = 0.6f, o.lift = 0.07f;
  o.first_side = s;  // lead with the foot on the turning side
  o.heel_off = 0.15f;
  o.toe_out = 0.0f;
  plan_gait(ch, o);
  g.lab.family = "turn_in_place";
  g.word("direction", side_name(s));
  g.num("angle_deg", angle * 180.0f / kPi);
  return realize(ch);
}

Tensor fam_march(Gen& g) {
  const int T = length(g.r, 3.0f, 8.0f);
  Channels ch(T);
  GaitOptions o;
  const float go = g.r.range(3, 10);
  o.start = go, o.stop = static_cast<float>(T) - g.r.range(15, 25), o.period = g.r.range(22, 32), o.duty = 0.55f;
  o.lift = g.r.range(0.16f, 0.28f), o.heel_off = 0.3f, o.toe_out = 0.0f, o.first_side = g.r.integer(0, 1);
  plan_gait(ch, o);
  arm_swing(ch, 0.8f, 0.3f);
  g.lab.family = "march_in_place";
  g.num("knee_lift_m", o.lift);
  g.num("steps_per_s", 2.0f * kFps / o.period);
  return realize(ch);
}

// ---- jumps -------------------------------------------------------------------------------------

// Jumps: a crouch, a push at constant acceleration up to the take-off speed sqrt(2 g h), a
// ballistic flight, a landing that absorbs the same speed over `absorb` metres, and a recovery, so
// the pelvis velocity is continuous throughout. Key frames of one jump:
struct JumpPlan {
  float t0, t_takeoff, t_touch, t_end;
};

Tensor fam_jump(Gen& g, bool forward) {
  const int reps = g.r.integer(1, forward ? 3 : 4);
  const float h = forward ? g.r.range(0.1f, 0.22f) : g.r.range(0.08f, 0.3f);
  const float D = forward ? g.r.range(0.3f, 1.0f) : 0.0f;
  const Body& b = body();
  const float y_stand = b.stand_root_y, y_to = y_stand - 0.015f;
  const float crouch = g.r.range(0.12f, 0.22f), absorb = g.r.range(0.1f, 0.18f);
  const float v0 = std::sqrt(2 * kGravity * h);
  const float n_prep = g.r.range(8, 12), n_push = 2 * (y_to - (y_stand - crouch)) / v0, n_fl = 2 * v0 / kGravity;
  const float n_land = 2 * absorb / v0, n_rec = g.r.range(8, 12), pause = g.r.range(2, 10);
  const float one = n_prep + n_push + n_fl + n_land + n_rec;
  const float lead = g.r.range(5, 15);
  const int T = std::clamp(static_cast<int>(lead + reps * (one + pause) + g.r.range(5, 20)), 40, kMaxFrames);
  const int fit = std::max(1, std::min(reps, static_cast<int>((T - lead - 5) / (one + pause))));
  Channels ch(T);
  const float vh = D / (0.5f * n_push + n_fl + 0.5f * n_land);
  std::vector<JumpPlan> plans;
  float z_before = 0;
  std::vector<float> z(T, 0.0f);
  for (int k = 0; k < fit; ++k) {
    const float t0 = lead + k * (one + pause);
    JumpPlan p{t0, t0 + n_prep + n_push, t0 + n_prep + n_push + n_fl, t0 + one};
    plans.push_back(p);
    const float tp = t0 + n_prep, tl = p.t_touch + n_land;
    for (int t = 0; t < T; ++t) {
      const float ft = static_cast<float>(t);
      float y = ch.root_y[t];
      float dz = 0;
      if (ft < t0 || ft > p.t_end) {
        if (ft > p.t_end) dz = D;
      } else if (ft < tp) {
        y = y_stand - crouch * smoothstep((ft - t0) / n_prep);
      } else if (ft < p.t_takeoff) {
        const float tau = ft - tp, a = v0 / n_push;
        y = y_stand - crouch + 0.5f * a * tau * tau;
        dz = 0.5f * (vh / n_push) * tau * tau;
      } else if (ft < p.t_touch) {
        const float tau = ft - p.t_takeoff;
        y = y_to + v0 * tau - 0.5f * kGravity * tau * tau;
        dz = 0.5f * vh * n_push + vh * tau;
      } else if (ft < tl) {
        const float tau = ft - p.t_touch, a = v0 / n_land;
        y = y_to - v0 * tau + 0.5f * a * tau * tau;
        dz = 0.5f * vh * n_push + vh * n_fl + vh * tau - 0.5f * (vh / n_land) * tau * tau;
      } else {
        y = y_to - absorb + (y_stand - (y_to - absorb)) * smoothstep((ft - tl) / n_rec);
        dz = D;
      }
      if (ft >= t0 && ft <= p.t_end) ch.root_y[t] = y;
      z[t] = (ft >= t0 ? z_before + dz : z[t]);
    }
    z_before += D;
  }
  for (int t = 0; t < T; ++t) ch.root_z[t] = z[t];
  ch.plant_feet_at_rest();
  // Feet: planted except in flight, where they follow the root's rise plus a tuck.
  const float tuck = g.r.range(0.03f, 0.12f);
  for (int s = 0; s < 2; ++s) {
    for (int t = 0; t < T; ++t) {
      const float ft = static_cast<float>(t);
      float hold_z = 0;
      for (const auto& p : plans) {
        const int k = static_cast<int>(&p - plans.data());
        const float z_from = k * D, z_to = (k + 1) * D;
        if (ft < p.t0) break;
        hold_z = z_to;
        if (ft < p.t_takeoff) {
          hold_z = z_from;
          const float u = (ft - (p.t_takeoff - n_push)) / n_push;
          if (u > 0) ch.foot_pitch[s][t] = 0.45f * smoothstep(u);
        } else if (ft < p.t_touch) {
          const float u = (ft - p.t_takeoff) / n_fl;
          hold_z = z_from + (z_to - z_from) * smootherstep(u);
          ch.foot_pitch[s][t] = 0.45f * (1 - smoothstep(u / 0.7f));
          ch.toe[s][t] = rest_toe_world(s, 0, hold_z, 0);
          ch.toe[s][t].y += std::max(0.0f, ch.root_y[t] - y_to) + tuck * std::sin(kPi * u);
          continue;
        }
      }
      if (ft >= plans.front().t0) {
        const float pitch = ch.foot_pitch[s][t];
        bool flying = false;
        for (const auto& p : plans) flying |= ft >= p.t_takeoff && ft < p.t_touch;
        if (!flying) {
          ch.toe[s][t] = rest_toe_world(s, 0, hold_z, 0);
          ch.foot_pitch[s][t] = pitch;
        }
      }
    }
  }
  // Arms swing back in the crouch and up through the take-off.
  for (int s = 0; s < 2; ++s)
    for (int t = 0; t < T; ++t) {
      const float rise = std::clamp((y_stand - ch.root_y[t]) / crouch, -1.0f, 1.0f);
      ch.wrist[s][t] = rest_wrist(s) + V3{0, 0.12f * std::max(0.0f, -rise), -0.15f * std::max(0.0f, rise)};
      ch.spine_bend[t] = 0.35f * std::max(0.0f, rise);
      ch.pelvis_pitch[t] = 0.2f * std::max(0.0f, rise);
    }
  g.lab.family = forward ? "jump_forward" : "jump_in_place";
  g.num("repetitions", fit);
  g.num("height_m", h);
  if (forward) g.num("distance_m", D);
  return realize(ch);
}

// ---- whole-body actions -------------------------------------------------------------------------

Tensor fam_squat(Gen& g) {
  const int reps = g.r.integer(1, 4);
  const float depth = g.r.range(0.2f, 0.42f), per = g.r.range(1.4f, 2.6f) * kFps;
  const float lead = g.r.range(5, 15);
  const int T = std::clamp(static_cast<int>(lead + reps * per + g.r.range(5, 25)), 40, kMaxFrames);
  const int fit = std::max(1, std::min(reps, static_cast<int>((T - lead - 3) / per)));
  const bool arms_forward = g.r.chance(0.6f);
  Channels ch(T);
  for (int t = 0; t < T; ++t) {
    const float u = (t - lead) / per;
    const float d = (u > 0 && u < fit) ? 0.5f * (1 - std::cos(2 * kPi * u)) : 0.0f;
    ch.root_y[t] -= depth * d;
    ch.root_z[t] = -0.12f * depth * d;
    ch.pelvis_pitch[t] = 0.9f * depth * d;
    ch.spine_bend[t] = 0.5f * depth * d;
    ch.head_pitch[t] = -0.6f * depth * d;
  }
  if (arms_forward)
    for (int s = 0; s < 2; ++s)
      add_raise(ch, s, lead - 6, lead + 8, lead + fit * per - 8, lead + fit * per + 6, "forward");
  g.lab.family = "squat";
  g.num("repetitions", fit);
  g.num("depth_m", depth);
  g.word("arms", arms_forward ? "forward" : "down");
  return realize(ch);
}

Tensor sit_motion(Gen& g, int T, float start, float dur) {
  const Body& b = body();
  const float seat = b.ankle_rest_y + b.shank * g.r.range(1.0f, 1.15f);
  const float back = b.thigh * g.r.range(0.75f, 0.95f);
  Channels ch(T);
  for (int t = 0; t < T; ++t) {
    const float u = clamp01((t - start) / dur);
    const float down = smoothstep((u - 0.15f) / 0.85f);
    ch.root_z[t] = -back * smoothstep(u / 0.9f);
    ch.root_y[t] = b.stand_root_y + (seat - b.stand_root_y) * down;
    const float lean = std::sin(kPi * u);
    ch.pelvis_pitch[t] = 0.35f * lean + 0.1f * down;
    ch.spine_bend[t] = 0.35f * lean;
    ch.head_pitch[t] = -0.2f * lean;
    for (int s = 0; s < 2; ++s) ch.wrist[s][t] = lerp(rest_wrist(s), side_v(s, {-0.02f, -0.42f, 0.34f}), down);
  }
  return realize(ch);
}

// Standing up is sitting down played backwards: a valid motion of the same skeleton, started at
// the origin like every other clip.
Tensor played_backwards(const Tensor& j) {
  const int64_t T = j.size(0), frame = kJoints * 3;
  Tensor rev = Tensor::empty(j.shape());
  for (int64_t t = 0; t < T; ++t) std::copy_n(j.data() + (T - 1 - t) * frame, frame, rev.data() + t * frame);
  const float x0 = rev.data()[0], z0 = rev.data()[2];
  for (int64_t i = 0; i < T * kJoints; ++i) rev.data()[3 * i] -= x0, rev.data()[3 * i + 2] -= z0;
  return rev;
}

Tensor fam_sit(Gen& g, bool stand_up) {
  const int T = length(g.r, 3.0f, 7.0f);
  const float dur = g.r.range(1.2f, 2.2f) * kFps;
  const float start = g.r.range(0.1f, 0.35f) * (T - dur);
  Tensor j = sit_motion(g, T, start, dur);
  g.lab.family = stand_up ? "stand_up" : "sit_down";
  g.num("duration_s", dur / kFps);
  return stand_up ? played_backwards(j) : j;
}

Tensor fam_bow(Gen& g) {
  const int reps = g.r.integer(1, 2);
  const float depth = g.r.range(0.35f, 1.0f);
  const float down = g.r.range(0.5f, 1.0f) * kFps, hold = g.r.range(0.2f, 0.8f) * kFps, up = g.r.range(0.5f, 1.0f) * kFps;
  const float per = down + hold + up + 6;
  const float lead = g.r.range(5, 15);
  const int T = std::clamp(static_cast<int>(lead + reps * per + g.r.range(5, 25)), 40, kMaxFrames);
  const int fit = std::max(1, std::min(reps, static_cast<int>((T - lead - 3) / per)));
  Channels ch(T);
  for (int k = 0; k < fit; ++k) {
    const float a = lead + k * per;
    for (int t = 0; t < T; ++t) {
      const float e = envelope(static_cast<float>(t), a, a + down, a + down + hold, a + down + hold + up);
      if (e <= 0) continue;
      ch.pelvis_pitch[t] = 0.4f * depth * e;
      ch.spine_bend[t] = 0.6f * depth * e;
      ch.head_pitch[t] = 0.15f * depth * e;
      ch.root_z[t] = -0.1f * depth * e;
    }
  }
  g.lab.family = "bow";
  g.num("repetitions", fit);
  g.num("depth_deg", depth * 180.0f / kPi);
  return realize(ch);
}

Tensor fam_stretch(Gen& g) {
  const int reps = g.r.integer(1, 3);
  const float amount = g.r.range(0.25f, 0.45f), per = g.r.range(2.0f, 3.2f) * kFps;
  const float lead = g.r.range(5, 12), rise = 20;
  const int T = std::clamp(static_cast<int>(lead + rise + reps * per + rise + g.r.range(3, 15)), 40, kMaxFrames);
  const int fit = std::max(1, std::min(reps, static_cast<int>((T - lead - 2 * rise - 2) / per)));
  const float end = lead + rise + fit * per;
  const int first = g.r.integer(0, 1);
  Channels ch(T);
  for (int s = 0; s < 2; ++s) add_raise(ch, s, lead, lead + rise, end, end + rise, "up");
  for (int t = 0; t < T; ++t) {
    const float u = (t - lead - rise) / per;
    const float side = (u > 0 && u < fit) ? std::sin(2 * kPi * u) * (first == 0 ? 1.0f : -1.0f) : 0.0f;
    ch.spine_side[t] = amount * side;
    for (int s = 0; s < 2; ++s) ch.wrist[s][t].x += 0.5f * amount * side;
  }
  g.lab.family = "stretch";
  g.num("repetitions", fit);
  g.word("first_side", side_name(first));
  g.num("bend_deg", amount * 180.0f / kPi);
  return realize(ch);
}

Tensor fam_idle(Gen& g) {
  const int T = length(g.r, 2.0f, 8.0f);
  Channels ch(T);
  const float f = g.r.range(0.15f, 0.35f), amp = g.r.range(0.015f, 0.04f), ph = g.r.range(0, 2 * kPi);
  const float look = g.r.chance(0.5f) ? g.r.range(0.2f, 0.7f) : 0.0f, fl = g.r.range(0.1f, 0.25f);
  for (int t = 0; t < T; ++t) {
    ch.root_x[t] = amp * (std::sin(2 * kPi * f * t / kFps + ph) - std::sin(ph));
    ch.pelvis_roll[t] = -1.5f * ch.root_x[t];
    ch.head_yaw[t] = look * std::sin(2 * kPi * fl * t / kFps);
    for (int s = 0; s < 2; ++s) ch.wrist[s][t].z += 0.02f * std::sin(2 * kPi * f * t / kFps + s);
  }
  // Feet stay where they started; the sway is in the hips.
  for (int s = 0; s < 2; ++s)
    for (int t = 0; t < T; ++t) ch.toe[s][t] = rest_toe_world(s, 0, 0, 0);
  g.lab.family = "idle";
  g.word("look_around", look > 0 ? "yes" : "no");
  g.num("sway_m", amp);
  return realize(ch);
}

// ---- arm actions -------------------------------------------------------------------------------

Tensor fam_wave(Gen& g) {
  const int s = g.r.integer(0, 1);
  const int cycles = g.r.integer(2, 6);
  const float freq = g.r.range(1.2f, 2.2f);
  const float lead = g.r.range(4, 15), rise = g.r.range(14, 20);
  const float dur = cycles * kFps / freq;
  const int T = std::clamp(static_cast<int>(lead + 2 * rise + dur + g.r.range(4, 25)), 40, kMaxFrames);
  const float body_end = std::min(lead + rise + dur, static_cast<float>(T) - rise - 2);
  Channels ch(T);
  add_wave(ch, s, lead, lead + rise, body_end, body_end + rise, freq, g.r.range(0.06f, 0.12f));
  for (int t = 0; t < T; ++t) ch.head_yaw[t] = (s == 0 ? 0.15f : -0.15f) * envelope(t, lead, lead + rise, body_end, body_end + rise);
  g.lab.family = "wave";
  g.word("hand", side_name(s));
  g.num("repetitions", std::floor((body_end - lead - rise) * freq / kFps));
  g.num("frequency_hz", freq);
  return realize(ch);
}

Tensor fam_raise(Gen& g) {
  static const char* dirs[] = {"up", "forward", "sideways"};
  const std::string dir = dirs[g.r.integer(0, 2)];
  const int reps = g.r.integer(1, 3);
  const float rise = g.r.range(16, 24), hold = g.r.range(6, 30), gap = g.r.range(4, 12);
  const float per = 2 * rise + hold + gap, lead = g.r.range(4, 12);
  const int T = std::clamp(static_cast<int>(lead + reps * per + g.r.range(4, 20)), 40, kMaxFrames);
  const int fit = std::max(1, std::min(reps, static_cast<int>((T - lead - 2) / per)));
  Channels ch(T);
  for (int k = 0; k < fit; ++k) {
    const float a = lead + k * per;
    for (int s = 0; s < 2; ++s) add_raise(ch, s, a, a + rise, a + rise + hold, a + 2 * rise + hold, dir);
  }
  g.lab.family = "raise_arms";
  g.word("direction", dir);
  g.num("repetitions", fit);
  return realize(ch);
}

Tensor fam_clap(Gen& g) {
  const int claps = g.r.integer(3, 10);
  const float freq = g.r.range(1.2f, 2.4f), lead = g.r.range(4, 12), rise = 12;
  const int T = std::clamp(static_cast<int>(lead + 2 * rise + claps * kFps / freq + g.r.range(4, 20)), 40, kMaxFrames);
  const float end = std::min(lead + rise + claps * kFps / freq, static_cast<float>(T) - rise - 2);
  Channels ch(T);
  add_clap(ch, lead, lead + rise, end, end + rise, freq);
  g.lab.family = "clap";
  g.num("repetitions", std::floor((end - lead - rise) * freq / kFps));
  g.num("frequency_hz", freq);
  return realize(ch);
}

// Punches: each extends over `out` frames and returns over `back`, from a guard.
Tensor fam_punch(Gen& g) {
  const int mode = g.r.integer(0, 2);  // left, right, alternating
  const int reps = g.r.integer(1, 6);
  const float out = g.r.range(5, 8), back = g.r.range(7, 10), gap = g.r.range(2, 10);
  const float per = out + back + gap, lead = g.r.range(4, 10), rise = 10;
  const int T = std::clamp(static_cast<int>(lead + 2 * rise + reps * per + g.r.range(4, 15)), 40, kMaxFrames);
  const int fit = std::max(1, std::min(reps, static_cast<int>((T - lead - 2 * rise - 2) / per)));
  const float end = lead + rise + fit * per;
  const Body& b = body();
  Channels ch(T);
  for (int t = 0; t < T; ++t) ch.root_y[t] -= 0.04f * envelope(t, lead, lead + rise, end, end + rise);
  for (int s = 0; s < 2; ++s) {
    blend_arm(
        ch, s,
        [&](int t) {
          V3 p = guard_pose(s);
          for (int k = 0; k < fit; ++k) {
            const int hand = mode == 2 ? (k % 2) : mode;
            if (hand != s) continue;
            const float a = lead + rise + k * per;
            const float e = envelope(static_cast<float>(t), a, a + out, a + out, a + out + back);
            p = lerp(p, side_v(s, {-0.12f, -0.02f, 0.95f * b.arm_reach}), e);
          }
          return p;
        },
        [&](int t) { return envelope(static_cast<float>(t), lead, lead + rise, end, end + rise); },
        side_v(s, {1.0f, -1.0f, -0.2f}));
  }
  for (int t = 0; t < T; ++t)
    for (int k = 0; k < fit; ++k) {
      const int hand = mode == 2 ? (k % 2) : mode;
      const float a = lead + rise + k * per;
      // The chest turns away from the punching side (a right punch turns it left, +yaw).
      ch.spine_twist[t] += (hand == 1 ? 0.3f : -0.3f) * envelope(t, a, a + out, a + out, a + out + back);
    }
  g.lab.family = "punch";
  g.word("hand", mode == 2 ? "both" : side_name(mode));
  g.num("repetitions", fit);
  return realize(ch);
}

Tensor fam_kick(Gen& g) {
  const int s = g.r.integer(0, 1);
  const int reps = g.r.integer(1, 3);
  const float height = g.r.range(0.25f, 0.6f), reach = g.r.range(0.3f, 0.55f);
  const float dur = g.r.range(12, 18), shift = 12, gap = g.r.range(4, 14);
  const float per = dur + gap, lead = g.r.range(4, 12);
  const int T = std::clamp(static_cast<int>(lead + 2 * shift + reps * per + g.r.range(4, 20)), 40, kMaxFrames);
  const int fit = std::max(1, std::min(reps, static_cast<int>((T - lead - 2 * shift - 2) / per)));
  const float end = lead + shift + fit * per;
  Channels ch(T);
  // Weight over the support foot, lean back a little while kicking.
  const float toward = s == 0 ? -1.0f : 1.0f;  // the support foot is on the other side
  for (int t = 0; t < T; ++t) {
    const float e = envelope(t, lead, lead + shift, end, end + shift);
    ch.root_x[t] = toward * 0.06f * e;
    ch.pelvis_roll[t] = toward * 0.05f * e;
    ch.pelvis_pitch[t] = -0.08f * e;
  }
  ch.toe[0].assign(T, rest_toe_world(0, 0, 0, 0));
  ch.toe[1].assign(T, rest_toe_world(1, 0, 0, 0));
  std::vector<Swing> sw;
  for (int k = 0; k < fit; ++k) {
    Swing w;
    w.side = s, w.t0 = lead + shift + k * per, w.t1 = w.t0 + dur;
    w.to = rest_toe_world(s, 0, 0, 0), w.lift = 0.05f, w.heel_off = 0.2f;
    w.excursion = {0, height, reach};
    sw.push_back(w);
  }
  apply_swings(ch, sw);
  for (int a = 0; a < 2; ++a)
    blend_arm(
        ch, a, [&](int) { return side_v(a, {0.12f, -0.3f, 0.2f}); },
        [&](int t) { return envelope(t, lead, lead + shift, end, end + shift); }, side_v(a, {1, -0.5f, -0.5f}));
  g.lab.family = "kick";
  g.word("leg", side_name(s));
  g.num("repetitions", fit);
  g.num("height_m", height);
  return realize(ch);
}

Tensor fam_throw(Gen& g) {
  const int s = g.r.integer(0, 1);
  const int reps = g.r.integer(1, 3);
  const float wind = g.r.range(12, 16), fling = g.r.range(7, 9), follow = g.r.range(8, 10), ret = g.r.range(12, 16);
  const float per = wind + fling + follow + ret + g.r.range(2, 10), lead = g.r.range(4, 12);
  const int T = std::clamp(static_cast<int>(lead + reps * per + g.r.range(4, 20)), 40, kMaxFrames);
  const int fit = std::max(1, std::min(reps, static_cast<int>((T - lead - 2) / per)));
  const float sign = s == 0 ? 1.0f : -1.0f;
  Channels ch(T);
  const V3 back_pose = side_v(s, {0.18f, 0.22f, -0.22f}), release = side_v(s, {-0.02f, 0.08f, 0.45f}),
           low = side_v(s, {-0.22f, -0.42f, 0.28f});
  for (int k = 0; k < fit; ++k) {
    const float a = lead + k * per, b1 = a + wind, b2 = b1 + fling, b3 = b2 + follow, b4 = b3 + ret;
    for (int t = 0; t < T; ++t) {
      const float ft = static_cast<float>(t);
      if (ft < a || ft > b4) continue;
      V3 p;
      float twist;
      if (ft < b1) p = arc(rest_wrist(s), back_pose, smoothstep((ft - a) / wind)), twist = -0.35f * smoothstep((ft - a) / wind);
      else if (ft < b2) p = arc(back_pose, release, smoothstep((ft - b1) / fling)), twist = -0.35f + 0.7f * smoothstep((ft - b1) / fling);
      else if (ft < b3) p = arc(release, low, smoothstep((ft - b2) / follow)), twist = 0.35f;
      else p = arc(low, rest_wrist(s), smoothstep((ft - b3) / ret)), twist = 0.35f * (1 - smoothstep((ft - b3) / ret));
      ch.wrist[s][t] = p;
      ch.elbow_pole[s][t] = lerp(rest_elbow_pole(s), side_v(s, {1.0f, -0.3f, -0.6f}), envelope(ft, a, a + 6, b3, b4));
      ch.spine_twist[t] = -sign * twist;  // wind up turning towards the throwing side
    }
  }
  g.lab.family = "throw";
  g.word("hand", side_name(s));
  g.num("repetitions", fit);
  return realize(ch);
}

using FamilyFn = std::function<Tensor(Gen&)>;

const std::vector<std::pair<std::string, FamilyFn>>& family_table() {
  static const std::vector<std::pair<std::string, FamilyFn>> table = {
      {"walk", [](Gen& g) { return fam_walk(g, 0); }},
      {"jog", [](Gen& g) { return fam_walk(g, 1); }},
      {"run", [](Gen& g) { return fam_walk(g, 2); }},
      {"walk_backwards", fam_walk_backwards},
      {"side_step", fam_side_step},
      {"turn_in_place", fam_turn},
      {"walk_circle", fam_walk_circle},
      {"march_in_place", fam_march},
      {"jump_in_place", [](Gen& g) { return fam_jump(g, false); }},
      {"jump_forward", [](Gen& g) { return fam_jump(g, true); }},
      {"squat", fam_squat},
      {"sit_down", [](Gen& g) { return fam_sit(g, false); }},
      {"stand_up", [](Gen& g) { return fam_sit(g, true); }},
      {"bow", fam_bow},
      {"stretch", fam_stretch},
      {"idle", fam_idle},
      {"wave", fam_wave},
      {"raise_arms", fam_raise},
      {"clap", fam_clap},
      {"punch", fam_punch},
      {"kick", fam_kick},
      {"throw", fam_throw},
  };
  return table;
}

// ---- two-person interactions ---------------------------------------------------------------

// A person placed in the shared world: its own channels (local frame: starts at the origin facing
// +Z) plus its world yaw and position.
struct Placed {
  Channels ch;
  float yaw = 0, x = 0, z = 0;
  explicit Placed(int T) : ch(T) {}
  // A world point in this person's local frame.
  V3 to_local(V3 w) const { return yaw_rotate(V3{w.x - x, w.y, w.z - z}, -yaw); }
  Tensor joints() {
    Tensor j = realize(ch);
    float* d = j.data();
    for (int64_t i = 0; i < j.numel() / 3; ++i) {
      const V3 w = yaw_rotate(V3{d[3 * i], d[3 * i + 1], d[3 * i + 2]}, yaw);
      d[3 * i] = w.x + x, d[3 * i + 1] = w.y, d[3 * i + 2] = w.z + z;
    }
    return j;
  }
};

// Walks `dist` metres along local heading + rel_dir over [a, a + dur] frames, from rest to rest.
void walk_to(Channels& ch, Rng& r, float dist, float a, float dur, float rel_dir = 0.0f, float cadence = 1.9f) {
  const V3 d = forward_of(rel_dir);
  for (int t = 0; t < ch.T; ++t) {
    const float u = smoothstep((t - a) / dur) * dist;
    ch.root_x[t] = d.x * u, ch.root_z[t] = d.z * u;
  }
  ch.plant_feet_at_rest();
  GaitOptions g;
  g.start = a + 1, g.stop = a + dur - 4, g.period = 2 * kFps / cadence, g.duty = 0.62f, g.lift = 0.1f;
  g.heel_off = 0.6f, g.first_side = r.integer(0, 1);
  plan_gait(ch, g);
}

// The wrist target (heading frame, relative to the rest shoulder) that puts hand s of `p` at the
// world point w at frame t.
V3 reach_world(const Placed& p, int s, int t, V3 w) {
  const V3 l = p.to_local(w);
  const V3 root{p.ch.root_x[t], p.ch.root_y[t], p.ch.root_z[t]};
  return yaw_rotate(l - root, -p.ch.heading[t]) - body().shoulder_local[s];
}

SynthPair pair_greeting(Gen& g, Rng& r, bool high_five) {
  const int T = std::clamp(static_cast<int>(r.range(5.0f, 9.0f) * kFps), 100, kMaxFrames);
  const float D0 = r.range(1.6f, 2.6f), Dm = high_five ? r.range(0.85f, 1.0f) : r.range(0.75f, 0.9f);
  Placed p0(T), p1(T);
  const float lateral = 2 * body().shoulder_local[0].x;  // right shoulders in line
  p1.yaw = kPi, p1.x = -lateral, p1.z = D0;
  const float walk = 0.5f * (D0 - Dm), a = r.range(3, 12), dur = std::max(25.0f, walk / (1.0f / kFps) * 1.6f);
  for (Placed* p : {&p0, &p1}) walk_to(p->ch, r, walk, a + r.range(0, 6), dur);
  const float meet = a + dur + r.range(4, 10);
  const float hold = high_five ? 4.0f : r.range(20, 36), rise = high_five ? 10.0f : 14.0f;
  const float freq = r.range(2.0f, 3.0f);
  const V3 point{-0.5f * lateral, high_five ? r.range(1.7f, 1.85f) : r.range(0.95f, 1.05f), 0.5f * D0};
  for (Placed* p : {&p0, &p1}) {
    blend_arm(
        p->ch, 1,
        [&](int t) {
          V3 w = point;
          if (!high_five) w.y += osc_amplitude(0.04f, freq) * std::sin(2 * kPi * freq * (t - meet) / kFps);
          return reach_world(*p, 1, t, w);
        },
        [&](int t) { return envelope(static_cast<float>(t), meet - rise, meet, meet + hold, meet + hold + rise); },
        side_v(1, high_five ? V3{1, 0, -0.3f} : V3{0.8f, -1, -0.2f}));
  }
  g.lab.family = high_five ? "high_five" : "shake_hands";
  g.num("start_distance_m", D0);
  SynthPair out;
  out.joints[0] = p0.joints(), out.joints[1] = p1.joints();
  return out;
}

SynthPair pair_hug(Gen& g, Rng& r) {
  const int T = std::clamp(static_cast<int>(r.range(5.5f, 9.5f) * kFps), 100, kMaxFrames);
  const float D0 = r.range(1.6f, 2.4f), Dh = r.range(0.38f, 0.46f);
  Placed p0(T), p1(T);
  p1.yaw = kPi, p1.z = D0;
  const float walk = 0.5f * (D0 - Dh), a = r.range(3, 10), dur = std::max(25.0f, walk * kFps * 1.6f);
  for (Placed* p : {&p0, &p1}) walk_to(p->ch, r, walk, a, dur);
  const float h0 = a + dur - 10, h1 = std::min(static_cast<float>(T) - 25, h0 + r.range(40, 70));
  const float sway = r.range(0.0f, 0.12f);
  int who = 0;
  for (Placed* p : {&p0, &p1}) {
    const float high = who == 0 ? 0.02f : -0.12f;  // one reaches over the shoulders, one around the waist
    for (int s = 0; s < 2; ++s)
      blend_arm(
          p->ch, s, [&](int) { return side_v(s, {-0.24f, high - 0.08f * s, Dh + 0.02f}); },
          [&](int t) { return envelope(static_cast<float>(t), h0, h0 + 14, h1, h1 + 14); }, side_v(s, {1, 0.2f, 0}));
    for (int t = 0; t < T; ++t) {
      const float e = envelope(static_cast<float>(t), h0, h0 + 14, h1, h1 + 14);
      p->ch.spine_bend[t] += 0.12f * e;
      p->ch.spine_twist[t] += sway * e * std::sin(2 * kPi * 0.5f * (t - h0) / kFps);
      p->ch.head_yaw[t] += (who == 0 ? 0.3f : -0.3f) * e;
    }
    ++who;
  }
  g.lab.family = "hug";
  SynthPair out;
  out.joints[0] = p0.joints(), out.joints[1] = p1.joints();
  return out;
}

SynthPair pair_kick_dodge(Gen& g, Rng& r) {
  const int T = std::clamp(static_cast<int>(r.range(5.0f, 8.0f) * kFps), 100, kMaxFrames);
  const float D = r.range(1.2f, 1.5f);
  Placed p0(T), p1(T);
  p1.yaw = kPi, p1.z = D;
  const int leg = r.integer(0, 1);
  const float tk = r.range(30, 50), dur = r.range(12, 16);
  // The kicker.
  {
    Channels& ch = p0.ch;
    Swing w;
    w.side = leg, w.t0 = tk, w.t1 = tk + dur, w.to = rest_toe_world(leg, 0, 0, 0), w.lift = 0.05f;
    w.excursion = {0, r.range(0.4f, 0.6f), r.range(0.45f, 0.6f)};
    apply_swings(ch, {w});
    for (int t = 0; t < T; ++t) ch.pelvis_pitch[t] = -0.08f * envelope(t, tk - 8, tk, tk + dur, tk + dur + 8);
    for (int a = 0; a < 2; ++a)
      blend_arm(
          ch, a, [&](int) { return guard_pose(a); }, [&](int t) { return envelope(t, 5, 15, T - 20, T - 8); },
          side_v(a, {1, -1, -0.2f}));
  }
  // The dodger side-steps away just before the kick lands, and may come back.
  const int dir = r.integer(0, 1);
  const float step = r.range(0.4f, 0.6f);
  {
    Channels& ch = p1.ch;
    walk_to(ch, r, step, tk - 10, 16, dir == 0 ? kPi / 2 : -kPi / 2, 2.4f);
    for (int t = 0; t < T; ++t) {
      const float e = envelope(t, tk - 10, tk, tk + dur, tk + dur + 15);
      ch.spine_side[t] = (dir == 0 ? 0.25f : -0.25f) * e;
      ch.pelvis_pitch[t] = -0.1f * e;
    }
  }
  g.lab.family = "kick_dodge";
  g.word("leg", side_name(leg));
  g.word("dodge", side_name(dir));
  SynthPair out;
  out.joints[0] = p0.joints(), out.joints[1] = p1.joints();
  return out;
}

SynthPair pair_push(Gen& g, Rng& r) {
  const int T = std::clamp(static_cast<int>(r.range(5.0f, 8.0f) * kFps), 100, kMaxFrames);
  const float D = r.range(0.9f, 1.1f);
  Placed p0(T), p1(T);
  p1.yaw = kPi, p1.z = D;
  const float tp = r.range(25, 40);
  walk_to(p0.ch, r, 0.3f, tp - 14, 18);
  for (int s = 0; s < 2; ++s)
    blend_arm(
        p0.ch, s, [&](int) { return side_v(s, {-0.1f, -0.05f, 0.9f * body().arm_reach}); },
        [&](int t) { return envelope(t, tp - 8, tp, tp + 3, tp + 15); }, side_v(s, {1, -1, 0}));
  // The pushed person stumbles back with quick, short steps, arms out for balance.
  const float back = r.range(0.6f, 1.2f);
  walk_to(p1.ch, r, back, tp, r.range(20, 30), kPi, 3.2f);
  for (int s = 0; s < 2; ++s) add_raise(p1.ch, s, tp, tp + 8, tp + 20, tp + 40, "sideways");
  for (int t = 0; t < T; ++t) p1.ch.spine_bend[t] = 0.2f * envelope(t, tp, tp + 4, tp + 15, tp + 35);
  g.lab.family = "push_stumble";
  g.num("stumble_m", back);
  SynthPair out;
  out.joints[0] = p0.joints(), out.joints[1] = p1.joints();
  return out;
}

SynthPair pair_walk(Gen& g, Rng& r, bool side_by_side) {
  const int T = std::clamp(static_cast<int>(r.range(5.0f, 9.8f) * kFps), 100, kMaxFrames);
  const float speed = r.range(0.9f, 1.5f);
  Placed p0(T), p1(T);
  if (side_by_side) {
    p1.x = r.sign() * r.range(0.6f, 1.0f), p1.z = r.range(-0.2f, 0.2f);
  } else {
    // Far enough apart that they pass in the middle of the clip.
    const float meet = r.range(0.4f, 0.6f) * T;
    p1.yaw = kPi, p1.x = r.sign() * r.range(0.6f, 0.9f), p1.z = 2 * speed / kFps * meet;
  }
  const bool stop = side_by_side && r.chance(0.4f);
  for (Placed* p : {&p0, &p1})
    locomotion(p->ch, r, {speed, 1.55f + 0.3f * speed, 0.62f, 0.11f, 0.35f, 0.0f, 0.03f}, 0.0f, 0.0f, stop);
  g.lab.family = side_by_side ? "walk_side_by_side" : "pass_each_other";
  g.num("speed_mps", speed);
  SynthPair out;
  out.joints[0] = p0.joints(), out.joints[1] = p1.joints();
  return out;
}

SynthPair pair_spar(Gen& g, Rng& r) {
  const int T = std::clamp(static_cast<int>(r.range(6.0f, 9.8f) * kFps), 100, kMaxFrames);
  const float D = r.range(1.1f, 1.4f);
  Placed p0(T), p1(T);
  p1.yaw = kPi, p1.z = D;
  const float bounce_f = r.range(1.2f, 1.8f);
  int who = 0;
  for (Placed* p : {&p0, &p1}) {
    Channels& ch = p->ch;
    for (int t = 0; t < T; ++t) {
      const float e = envelope(t, 4, 16, T - 16, T - 4);
      ch.root_y[t] -= e * (0.05f + osc_amplitude(0.02f, bounce_f) * (1 - std::cos(2 * kPi * bounce_f * t / kFps)));
    }
    std::vector<std::pair<float, int>> punches;  // (start, hand)
    for (float t = 20 + 10 * who + r.range(0, 10); t < T - 30; t += r.range(18, 34)) punches.push_back({t, r.integer(0, 1)});
    for (int s = 0; s < 2; ++s)
      blend_arm(
          ch, s,
          [&](int t) {
            V3 pose = guard_pose(s);
            for (const auto& [a, hand] : punches)
              if (hand == s)
                pose = lerp(pose, side_v(s, {-0.12f, 0.0f, 0.93f * body().arm_reach}),
                            envelope(static_cast<float>(t), a, a + 6, a + 6, a + 15));
            return pose;
          },
          [&](int t) { return envelope(static_cast<float>(t), 4, 16, T - 16, T - 4); }, side_v(s, {1, -1, -0.2f}));
    for (int t = 0; t < T; ++t)
      for (const auto& [a, hand] : punches)
        ch.spine_twist[t] += (hand == 1 ? 0.3f : -0.3f) * envelope(t, a, a + 6, a + 6, a + 15);
    ++who;
  }
  g.lab.family = "spar";
  SynthPair out;
  out.joints[0] = p0.joints(), out.joints[1] = p1.joints();
  return out;
}

using PairFn = std::function<SynthPair(Gen&, Rng&)>;

const std::vector<std::pair<std::string, PairFn>>& pair_table() {
  static const std::vector<std::pair<std::string, PairFn>> table = {
      {"shake_hands", [](Gen& g, Rng& r) { return pair_greeting(g, r, false); }},
      {"high_five", [](Gen& g, Rng& r) { return pair_greeting(g, r, true); }},
      {"hug", pair_hug},
      {"kick_dodge", pair_kick_dodge},
      {"push_stumble", pair_push},
      {"walk_side_by_side", [](Gen& g, Rng& r) { return pair_walk(g, r, true); }},
      {"pass_each_other", [](Gen& g, Rng& r) { return pair_walk(g, r, false); }},
      {"spar", pair_spar},
  };
  return table;
}

// Random streams: clip i uses stream i, pair i stream kPairStream + i (2^32 counters each).
constexpr uint64_t kPairStream = uint64_t{1} << 30;

}  // namespace

const std::vector<std::string>& family_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& [name, fn] : family_table()) n.push_back(name);
    return n;
  }();
  return names;
}

SynthClip generate_family_clip(const std::string& family, uint64_t seed, int64_t index) {
  return generate_family_clip(family, seed, index, LocomotionOptions{});
}

SynthClip generate_family_clip(const std::string& family, uint64_t seed, int64_t index, const LocomotionOptions& loco) {
  PM_CHECK((!loco.start_moving && !loco.keep_going) || family == "walk" || family == "jog" || family == "run",
           "synth: a moving start or a clip that keeps going is for walk, jog and run, got '", family, "'");
  for (const auto& [name, fn] : family_table()) {
    if (name != family) continue;
    Rng r(seed, static_cast<uint64_t>(index));
    SynthClip clip;
    Gen g{r, clip.label, loco};
    clip.joints = fn(g);
    PM_DCHECK(clip.label.family == family);
    return clip;
  }
  PM_CHECK(false, "synth: unknown family '", family, "'");
  return {};
}

Tensor seated_change(uint64_t seed, int64_t index, bool stand_up) {
  Rng r(seed, static_cast<uint64_t>(index));
  MotionLabel unused;
  Gen g{r, unused};
  const float dur = r.range(kSeatedChangeSeconds[0], kSeatedChangeSeconds[1]) * kFps;
  const int T = static_cast<int>(std::ceil(dur)) + 2 * kSeatedChangeHold;
  const Tensor j = sit_motion(g, T, static_cast<float>(kSeatedChangeHold), dur);
  return stand_up ? played_backwards(j) : j;
}

SynthClip generate_clip(uint64_t seed, int64_t index) {
  const auto& names = family_names();
  return generate_family_clip(names[static_cast<size_t>(index) % names.size()], seed, index);
}

const std::vector<std::string>& interaction_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& [name, fn] : pair_table()) n.push_back(name);
    return n;
  }();
  return names;
}

SynthPair generate_pair(uint64_t seed, int64_t index) {
  const auto& table = pair_table();
  const auto& [name, fn] = table[static_cast<size_t>(index) % table.size()];
  Rng r(seed, kPairStream + static_cast<uint64_t>(index));
  MotionLabel label;
  Gen g{r, label};
  SynthPair pair = fn(g, r);
  pair.label = label;
  PM_DCHECK(pair.label.family == name);
  PM_CHECK(pair.joints[0].shape() == pair.joints[1].shape(), "synth: the two persons of '", name, "' differ in length");
  return pair;
}

}  // namespace pm::data::synth
