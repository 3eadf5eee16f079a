// The procedural corpus' kinematic layer: small vector/quaternion maths, the body's dimensions taken
// from reference_offsets(), the per-frame motion channels a family fills in, the footstep planner,
// and `realize`, which turns channels into joints (T, 22, 3) by forward kinematics of the trunk and
// two-bone IK of the limbs. Not here: which motions exist (families.h) or any file I/O (corpus.h).
//
// Frame: y up, the body faces +Z at heading 0, its left is +X. Side index 0 = left, 1 = right.
// Bone lengths are constant by construction: the trunk is rigid FK on the reference offsets and the
// limbs are exact two-bone IK solutions (a clamped target shortens the reach, never a bone).
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm::data::synth {

constexpr float kPi = 3.14159265358979323846f;

struct V3 {
  float x = 0, y = 0, z = 0;
};
inline V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 operator*(V3 a, float s) { return {a.x * s, a.y * s, a.z * s}; }
inline V3 operator*(float s, V3 a) { return a * s; }
inline float dot(V3 a, V3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline V3 cross(V3 a, V3 b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
inline float norm(V3 a) { return std::sqrt(dot(a, a)); }
inline V3 lerp(V3 a, V3 b, float u) { return a + (b - a) * u; }
// Rotation about +Y by `yaw` (heading 0 faces +Z; positive yaw turns towards +X, i.e. to the left).
inline V3 yaw_rotate(V3 v, float yaw) {
  const float c = std::cos(yaw), s = std::sin(yaw);
  return {c * v.x + s * v.z, v.y, -s * v.x + c * v.z};
}

// Unit quaternion (w, x, y, z).
struct Quat {
  float w = 1, x = 0, y = 0, z = 0;
};
Quat operator*(Quat a, Quat b);
V3 rotate(Quat q, V3 v);
Quat axis_angle(V3 unit_axis, float angle);
inline Quat rot_x(float a) { return axis_angle({1, 0, 0}, a); }
inline Quat rot_y(float a) { return axis_angle({0, 1, 0}, a); }
inline Quat rot_z(float a) { return axis_angle({0, 0, 1}, a); }

// Time profiles on u in [0, 1].
inline float clamp01(float u) { return u < 0 ? 0 : (u > 1 ? 1 : u); }
inline float smoothstep(float u) { u = clamp01(u); return u * u * (3 - 2 * u); }
inline float smootherstep(float u) { u = clamp01(u); return u * u * u * (u * (6 * u - 15) + 10); }
// 0 outside [a, d], 1 inside [b, c], smooth ramps between: an action's envelope.
float envelope(float t, float a, float b, float c, float d);

// Draws for one clip, from a pm::Generator stream (counter-based, so a clip's numbers depend only
// on (seed, stream) and never on threads).
class Rng {
 public:
  Rng(uint64_t seed, uint64_t stream) : gen_(seed) { gen_.set_state(seed, stream << 32); }
  float uniform();
  float range(float lo, float hi) { return lo + (hi - lo) * uniform(); }
  int integer(int lo, int hi);  // inclusive
  bool chance(float p) { return uniform() < p; }
  float sign() { return chance(0.5f) ? 1.0f : -1.0f; }

 private:
  Generator gen_;
  float buf_[16];
  int next_ = 16;
};

// Body dimensions derived from reference_offsets() (22, 3).
struct Body {
  std::array<V3, 22> offset;           // rest offsets from the parent
  float thigh = 0, shank = 0, foot = 0;  // leg bone lengths
  float upper_arm = 0, forearm = 0;
  float toe_rest_y = 0;     // toe (foot joint) height when standing flat
  float ankle_rest_y = 0;   // ankle height when standing flat
  float stand_root_y = 0;   // pelvis height when standing
  float leg_reach = 0;      // thigh + shank
  float arm_reach = 0;
  std::array<V3, 2> hip_local;       // hips relative to the pelvis, rest, body frame
  std::array<V3, 2> shoulder_local;  // shoulders relative to the pelvis, rest
  std::array<V3, 2> toe_rest_local;  // standing toe positions relative to the root xz, body frame
};
const Body& body();

// Per-frame channels of one person; families write them, `realize` reads them.
struct Channels {
  int T = 0;
  std::vector<float> heading, root_x, root_z, root_y;  // root_y: wanted pelvis height
  std::vector<float> pelvis_pitch, pelvis_roll;          // forward tilt, sideways tilt (rad)
  std::vector<float> spine_bend, spine_twist, spine_side, head_pitch, head_yaw;
  std::array<std::vector<V3>, 2> toe;           // world toe (foot joint) targets
  std::array<std::vector<float>, 2> foot_yaw;   // world yaw of each foot
  std::array<std::vector<float>, 2> foot_pitch; // + = heel up (pivot about the toe)
  // Wrist targets relative to the shoulder, in the heading frame (yaw only, so hanging arms stay
  // vertical when the trunk bends), and the elbow's pole direction in the same frame.
  std::array<std::vector<V3>, 2> wrist;
  std::array<std::vector<V3>, 2> elbow_pole;

  explicit Channels(int frames);
  // Feet planted at the standing pose of frame t's root, for all frames.
  void plant_feet_at_rest();
  void arms_at_rest();
};

// Wrist target of a relaxed hanging arm, relative to the shoulder (heading frame).
V3 rest_wrist(int side);
V3 rest_elbow_pole(int side);
// Where the toe of `side` stands when the root is at (x, z) with heading `yaw`.
V3 rest_toe_world(int side, float x, float z, float yaw);

// The footstep planner: a gait over the root path already in `ch` (root xz, heading).
struct GaitOptions {
  float start = 0;           // first lift (frame)
  float stop = 1e9f;         // no lift at or after this frame, except each foot's final step to rest
  float period = 22;         // frames per stride (two steps)
  float duty = 0.6f;         // fraction of the stride a foot is planted
  float lift = 0.12f;        // swing toe clearance (m)
  float heel_off = 0.35f;    // heel-off pitch at toe-off (rad)
  float toe_out = 0.08f;     // outward yaw of the feet (rad)
  int first_side = 0;
  bool final_rest = true;    // end with both feet back at the standing pose
};
void plan_gait(Channels& ch, const GaitOptions& opt);

// One swing of one foot from its current plant to `to`, between frames [t0, t1], with `lift`
// clearance and an optional forward/upward excursion (kicks); the foot stays planted at `to` after.
struct Swing {
  int side = 0;
  float t0 = 0, t1 = 10;
  V3 to;
  float to_yaw = 0;
  float lift = 0.1f;
  V3 excursion;          // heading-frame offset added with a sin(pi u) bump (kicks)
  float excursion_yaw = 0;
  float heel_off = 0.2f;
};
void apply_swings(Channels& ch, std::vector<Swing> swings);

// Channels -> joints (T, 22, 3). Lowers the pelvis where a planted foot would be out of reach and
// raises it where a knee would bend past its limit, then solves the limbs.
Tensor realize(Channels ch);

// Helpers for arm motions in the heading frame.
V3 side_v(int side, V3 v);  // mirrors x for the right side (v is written for the left side)

}  // namespace pm::data::synth
