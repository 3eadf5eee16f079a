// The HumanML3D representation: joints -> features on procedural motions with hand-computed values,
// the features -> joints -> features round trip, recover_from_rot, Mean/Std, mirroring, and the
// errors. The motions are built here by forward kinematics on reference_offsets().
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <numbers>
#include <string>
#include <vector>

#include "data/motion_repr.h"
#include "data/quaternion.h"
#include "data/skeleton.h"
#include "tensor/check.h"
#include "support/expect.h"

namespace pm::data {
namespace {

// Features and joints are float32 of ~1 m magnitudes; the double computations in between lose
// nothing, so what is left is float32 rounding (~1e-7) amplified by normalising short bones and
// integrating velocities over ≤ 200 frames: 1e-4 leaves a wide margin and still catches any
// wrong rotation, frame or index.
constexpr float kTol = 1e-4f;

struct Pose {
  Vec3 root{0, kReferencePelvisHeight, 0};
  double yaw = 0;                     // body -> world rotation about +Y
  std::array<Quat, kJoints> local{};  // rotation at each joint, applied to its children's bones
};

// Forward kinematics on `offsets` for T frames of pose_at(t): (T, 22, 3).
Tensor make_motion(int64_t T, const std::function<Pose(int64_t)>& pose_at, const Tensor& offsets = reference_offsets()) {
  Tensor out = Tensor::empty(Shape{T, kJoints, 3});
  const float* o = offsets.data();
  for (int64_t t = 0; t < T; ++t) {
    const Pose pose = pose_at(t);
    std::array<Quat, kJoints> global;
    std::array<Vec3, kJoints> p;
    global[0] = qmul(quat_about_y(pose.yaw), pose.local[0]);
    p[0] = pose.root;
    for (int j = 1; j < kJoints; ++j) {
      const int q = kParents[j];
      p[j] = p[q] + qrot(global[q], Vec3{o[3 * j], o[3 * j + 1], o[3 * j + 2]});
      global[j] = qmul(global[q], pose.local[j]);
    }
    for (int j = 0; j < kJoints; ++j)
      for (int c = 0; c < 3; ++c) out.data()[(t * kJoints + j) * 3 + c] = static_cast<float>(p[j][c]);
  }
  return out;
}

// Straight walk along +Z at v m/s: legs and arms swing about X, the torso keeps facing +Z.
Pose walk_pose(int64_t t, double v) {
  Pose p;
  p.root[2] = v / kFps * t;
  const double phase = 0.4 * t;
  p.local[kLeftHip] = quat_about_x(0.4 * std::sin(phase));
  p.local[kRightHip] = quat_about_x(-0.4 * std::sin(phase));
  p.local[kLeftKnee] = quat_about_x(0.3 * (1 - std::cos(phase)));
  p.local[kRightKnee] = quat_about_x(0.3 * (1 - std::cos(phase)));
  p.local[kLeftShoulder] = quat_about_x(-0.3 * std::sin(phase));
  p.local[kRightShoulder] = quat_about_x(0.3 * std::sin(phase));
  p.local[kLeftElbow] = quat_about_x(-0.2);
  p.local[kRightElbow] = quat_about_x(-0.2);
  return p;
}

// A smooth random-looking motion: turning, wandering, bobbing, bending; frozen for its last three
// frames so that the facing does not change between the last two (see RoundTrip).
Pose wander_pose(int64_t t_raw, int64_t T) {
  const double t = static_cast<double>(std::min<int64_t>(t_raw, T - 3));
  Pose p;
  p.yaw = 0.7 + 0.6 * std::sin(0.031 * t + 0.4) + 0.3 * std::sin(0.071 * t);
  p.root = {1.3 + 0.8 * std::sin(0.02 * t), kReferencePelvisHeight - 0.05 + 0.03 * std::sin(0.3 * t),
            -0.7 + 0.02 * t + 0.3 * std::cos(0.05 * t)};
  p.local[kPelvis] = quat_about_x(0.1 * std::sin(0.13 * t));
  p.local[kSpine1] = quat_about_y(0.3 * std::sin(0.05 * t + 1.0));
  p.local[kSpine2] = quat_about_z(0.1 * std::sin(0.09 * t));
  p.local[kNeck] = quat_about_x(0.2 * std::sin(0.11 * t));
  p.local[kLeftHip] = qmul(quat_about_x(0.5 * std::sin(0.17 * t)), quat_about_z(0.1 * std::sin(0.07 * t)));
  p.local[kRightHip] = quat_about_x(-0.4 * std::sin(0.19 * t + 0.5));
  p.local[kLeftKnee] = quat_about_x(0.4 * (1 - std::cos(0.17 * t)));
  p.local[kRightKnee] = quat_about_x(0.5 * (1 - std::cos(0.21 * t)));
  p.local[kLeftAnkle] = quat_about_x(0.2 * std::sin(0.23 * t));
  p.local[kLeftCollar] = quat_about_z(0.1 * std::sin(0.1 * t));
  p.local[kLeftShoulder] = qmul(quat_about_z(0.8 + 0.3 * std::sin(0.1 * t)), quat_about_x(0.4 * std::sin(0.15 * t)));
  p.local[kRightShoulder] = quat_about_z(-0.6 - 0.4 * std::sin(0.12 * t));
  p.local[kLeftElbow] = quat_about_x(-0.5 - 0.4 * std::sin(0.2 * t));
  p.local[kRightElbow] = quat_about_y(0.6 * std::sin(0.14 * t));
  return p;
}

struct NamedMotion {
  std::string name;
  Tensor joints;
};

// The round-trip motions hold still over their last three frames (see RoundTrip).
std::vector<NamedMotion> procedural_motions() {
  const int64_t T = 120;
  auto held = [T](int64_t t) { return std::min<int64_t>(t, T - 3); };
  std::vector<NamedMotion> m;
  m.push_back({"walk", make_motion(T, [&](int64_t t) { return walk_pose(held(t), 1.2); })});
  m.push_back({"turn", make_motion(T, [&](int64_t t) {
                 Pose p;
                 p.yaw = 0.012 * held(t);
                 return p;
               })});
  m.push_back({"sideways", make_motion(T, [&](int64_t t) {
                 Pose p = walk_pose(held(t), 0.0);
                 p.root[0] = 0.8 / kFps * held(t);
                 return p;
               })});
  m.push_back({"wander", make_motion(T, [T](int64_t t) { return wander_pose(t, T); })});
  return m;
}

float max_abs_diff(const float* a, const float* b, int64_t n) {
  float m = 0;
  for (int64_t i = 0; i < n; ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

const float* row(const Tensor& f, int64_t t) { return f.data() + t * kFeatures; }

TEST(MotionRepr, ReferenceSkeletonIsSmplLike) {
  const Tensor pose = rest_pose(reference_offsets());
  const float* p = pose.data();
  auto x = [&](int j) { return p[3 * j]; };
  const float hips = x(kLeftHip) - x(kRightHip), shoulders = x(kLeftShoulder) - x(kRightShoulder);
  EXPECT_NEAR(hips, 0.18f, 1e-6f);
  EXPECT_NEAR(shoulders, 0.40f, 1e-6f);
  EXPECT_GT(shoulders, hips + 0.1f);  // the facing quirk needs them clearly different (spec §0)
  float min_y = 10;
  for (int j = 0; j < kJoints; ++j) min_y = std::min(min_y, p[3 * j + 1]);
  EXPECT_NEAR(min_y, 0.0f, 1e-6f);  // feet on the floor with the pelvis at 0.93 m
  EXPECT_NEAR(p[1], 0.93f, 1e-6f);
  EXPECT_NEAR(p[3 * kLeftFoot + 1], 0.0f, 1e-6f);
  EXPECT_GT(p[3 * kHead + 1], 1.5f);
}

TEST(MotionRepr, StraightWalkHandValues) {
  const double v = 1.2;  // m/s
  const int64_t T = 60;
  const Tensor joints = make_motion(T, [v](int64_t t) { return walk_pose(t, v); });
  Tensor canon;
  const Tensor f = joints_to_features(joints, {}, &canon);
  ASSERT_EQ(f.shape(), (Shape{T - 1, kFeatures}));
  // The swinging toes dip below the straight-leg height, so the floor is the lowest joint of all.
  float floor_y = 10;
  for (int64_t i = 0; i < joints.numel() / 3; ++i) floor_y = std::min(floor_y, joints.data()[3 * i + 1]);
  const float height = kReferencePelvisHeight - floor_y;
  // The rest-pose hip offset (0.09, -0.07, 0) from the raw direction +X: a rotation about Z.
  const double beta = std::atan2(-0.07, 0.09);
  for (int64_t t = 0; t < T - 1; ++t) {
    const float* r = row(f, t);
    EXPECT_NEAR(r[feat::kRootRotVel], 0.0f, 1e-6f) << t;
    EXPECT_NEAR(r[feat::kRootLinVel], 0.0f, 1e-6f) << t;
    EXPECT_NEAR(r[feat::kRootLinVel + 1], v / kFps, 1e-6f) << t;
    EXPECT_NEAR(r[feat::kRootY], height, 1e-6f) << t;
    // ric: root-relative x, z and absolute y of the hip, which does not move relative to the root.
    EXPECT_NEAR(r[feat::ric(kLeftHip)], 0.09f, 1e-6f);
    EXPECT_NEAR(r[feat::ric(kLeftHip) + 1], height - 0.07f, 1e-6f);
    EXPECT_NEAR(r[feat::ric(kLeftHip) + 2], 0.0f, 1e-6f);
    const float expected6d[6] = {float(std::cos(beta)), float(std::sin(beta)), 0, float(-std::sin(beta)),
                                 float(std::cos(beta)), 0};
    for (int c = 0; c < 6; ++c) EXPECT_NEAR(r[feat::rot(kLeftHip) + c], expected6d[c], 1e-6f) << c;
    EXPECT_NEAR(r[feat::vel(kPelvis) + 2], v / kFps, 1e-6f);
    // Every joint's local velocity is its canonical displacement (the facing is +Z throughout).
    for (int j = 0; j < kJoints; ++j)
      for (int c = 0; c < 3; ++c) {
        const float* a = canon.data() + (t * kJoints + j) * 3;
        EXPECT_NEAR(r[feat::vel(j) + c], a[kJoints * 3 + c] - a[c], 1e-6f);
      }
  }
}

TEST(MotionRepr, SidewaysWalkVelocityIsInTheFacingFrame) {
  const int64_t T = 40;
  const Tensor joints = make_motion(T, [](int64_t t) {
    Pose p = walk_pose(t, 0.0);
    p.root[0] = -0.8 / kFps * t;  // to the right while facing +Z
    return p;
  });
  const Tensor f = joints_to_features(joints);
  for (int64_t t = 0; t < T - 1; ++t) {
    EXPECT_NEAR(row(f, t)[feat::kRootLinVel], -0.8 / kFps, 1e-6f);
    EXPECT_NEAR(row(f, t)[feat::kRootLinVel + 1], 0.0f, 1e-6f);
    EXPECT_NEAR(row(f, t)[feat::kRootRotVel], 0.0f, 1e-6f);
  }
}

TEST(MotionRepr, PureTurnGivesHalfTheYawIncrement) {
  // Turning left (counter-clockwise seen from above, +Z towards +X) by ω per frame. r_rot takes the
  // facing back onto +Z, so its increment is −ω and feature[0] = arcsin(sin(−ω/2)) = −ω/2: half the
  // angle, negative for a left turn. Away from the Gaussian smoothing's reach of the ends (80
  // frames) the smoothed facing follows the true one exactly, by symmetry.
  const double omega = 0.01;
  const int64_t T = 240;
  const Tensor joints = make_motion(T, [omega](int64_t t) {
    Pose p;
    p.yaw = omega * t;
    return p;
  });
  const Tensor f = joints_to_features(joints);
  for (int64_t t = 81; t < T - 82; ++t) {
    EXPECT_NEAR(row(f, t)[feat::kRootRotVel], -omega / 2, 1e-6f) << t;
    EXPECT_NEAR(row(f, t)[feat::kRootLinVel], 0.0f, 1e-6f);
    EXPECT_NEAR(row(f, t)[feat::kRootLinVel + 1], 0.0f, 1e-6f);
    // In the facing frame the body does not turn: the left hip stays at +X.
    EXPECT_NEAR(row(f, t)[feat::ric(kLeftHip)], 0.09f, 1e-5f);
    EXPECT_NEAR(row(f, t)[feat::ric(kLeftHip) + 2], 0.0f, 1e-5f);
  }
  // Near the ends the 'nearest' padding lags the smoothed facing, so the rate is lower there.
  EXPECT_LT(std::abs(row(f, 1)[feat::kRootRotVel]), omega / 2 * 0.9);
  // Frame-0 quirk: r_rot[0] is the identity, so feature[0] at frame 0 is half the whole smoothed
  // facing angle of frame 1 (about ω · σ / sqrt(2π) ≈ 0.08 rad here), not half the rate.
  EXPECT_LT(row(f, 0)[feat::kRootRotVel], -omega);
  // recover_from_ric integrates the half angles back into the full turn: frame 150 faces ω·150,
  // exactly, because the identity at frame 0 matches recover_from_ric's θ[0] = 0.
  const Tensor back = recover_from_ric(f);
  const float* p = back.data() + 150 * kJoints * 3;
  const double hx = p[3 * kLeftHip] - p[0], hz = p[3 * kLeftHip + 2] - p[2];
  const double heading = std::atan2(-hz, hx);  // the +X hip direction rotated by the yaw
  EXPECT_NEAR(heading, omega * 150, 1e-4);
}

TEST(MotionRepr, RotationFeaturesCarryTheHeadingAndPositionsDoNot) {
  // The same poses, before and after a turn of the body in place by 1.2 rad: the positions in the
  // facing frame are unchanged, while the 6D rotations of the hips, knees, collars and shoulders
  // move by up to ~1 (shortest arcs measured in world axes, spec §3.1). This is what shift_heading
  // is for.
  const int64_t T = 340;
  const Tensor joints = make_motion(T, [](int64_t t) {
    Pose p = walk_pose(0, 0.0);
    p.yaw = 1.2 * std::clamp<double>((static_cast<double>(t) - 100) / 60, 0, 1);
    return p;
  });
  const Tensor f = joints_to_features(joints);
  const int64_t a = 10, b = T - 20;  // standing before and after the turn, away from the smoothing's reach
  EXPECT_LT(max_abs_diff(row(f, a) + feat::kRic, row(f, b) + feat::kRic, feat::kRot - feat::kRic), kTol);
  EXPECT_GT(max_abs_diff(row(f, a) + feat::kRot, row(f, b) + feat::kRot, feat::kVel - feat::kRot), 0.5f);
  // Shifting the later frame's heading back to the start gives the start's rotations.
  std::vector<float> later(row(f, b), row(f, b) + kFeatures);
  const std::vector<double> theta = facing_angles(f.data(), T - 1);
  shift_heading(later.data(), 1, &theta[b], theta[b] - theta[a]);
  EXPECT_LT(max_abs_diff(later.data() + feat::kRot, row(f, a) + feat::kRot, feat::kVel - feat::kRot), kTol);
}

TEST(MotionRepr, ShiftHeadingIsJointsToFeaturesInATurnedWorld) {
  // Turn a wandering motion's world by ψ about +Y and take its features without canonicalising:
  // from frame 1 on (frame 0's facing is the identity by the quirk) every rotation feature is
  // shift_heading of the original's with δ = ψ/2 (the facing half-angles drop by ψ/2); nothing
  // else changes.
  const int64_t T = 120;
  const Tensor joints = make_motion(T, [T](int64_t t) { return wander_pose(t, T); });
  FeatureOptions raw;
  raw.canonicalize = false;
  const Tensor f = joints_to_features(joints, raw);
  for (const double psi : {0.9, -2.6, 3.1}) {
    Tensor turned = joints.clone();
    const Quat q = quat_about_y(psi);
    for (int64_t k = 0; k < T * kJoints; ++k) {
      float* p = turned.data() + 3 * k;
      const Vec3 v = qrot(q, Vec3{p[0], p[1], p[2]});
      for (int c = 0; c < 3; ++c) p[c] = static_cast<float>(v[c]);
    }
    const Tensor g = joints_to_features(turned, raw);
    const std::vector<double> theta = facing_angles(f.data(), T - 1), theta_g = facing_angles(g.data(), T - 1);
    std::vector<float> shifted = f.to_vector();
    shift_heading(shifted.data() + kFeatures, T - 2, &theta[1], psi / 2);
    for (int64_t t = 1; t < T - 1; ++t) {
      // Facing angles are half-angles, defined up to π: compare them on the circle.
      EXPECT_NEAR(std::remainder(theta_g[t] - theta[t] + psi / 2, std::numbers::pi), 0.0, 1e-4) << t;
      EXPECT_LT(max_abs_diff(shifted.data() + t * kFeatures, row(g, t), kFeatures), kTol) << "psi " << psi << " frame " << t;
    }
    // And back: shifting by −ψ/2 from the turned world's angles restores the original.
    std::vector<float> back(shifted);
    std::vector<double> theta_shifted(theta.begin() + 1, theta.end());
    for (double& a : theta_shifted) a -= psi / 2;
    shift_heading(back.data() + kFeatures, T - 2, theta_shifted.data(), -psi / 2);
    EXPECT_LT(max_abs_diff(back.data() + kFeatures, f.data() + kFeatures, (T - 2) * kFeatures), kTol);
  }
}

TEST(MotionRepr, FootContactsPlantedVersusMoving) {
  // Standing on the left leg while the right leg swings forward at 0.1 rad/frame: the right ankle
  // moves 2 · 0.81 · sin(0.05) ≈ 0.081 m per frame (squared 0.0066 > 0.002), the left not at all.
  const int64_t T = 10;
  const Tensor joints = make_motion(T, [](int64_t t) {
    Pose p;
    p.local[kRightHip] = quat_about_x(-0.1 * t);
    return p;
  });
  const Tensor f = joints_to_features(joints);
  for (int64_t t = 0; t < T - 1; ++t) {
    EXPECT_EQ(row(f, t)[feat::kContact + 0], 1.0f);  // left ankle
    EXPECT_EQ(row(f, t)[feat::kContact + 1], 1.0f);  // left foot
    EXPECT_EQ(row(f, t)[feat::kContact + 2], 0.0f);  // right ankle
    EXPECT_EQ(row(f, t)[feat::kContact + 3], 0.0f);  // right foot
  }
  FeatureOptions loose;
  loose.feet_threshold = 0.01f;  // above 0.0066: the swinging ankle now counts as planted
  const Tensor g = joints_to_features(joints, loose);
  EXPECT_EQ(row(g, 3)[feat::kContact + 2], 1.0f);
}

TEST(MotionRepr, CanonicalisationPutsTheFirstFrameAtTheOriginFacingZ) {
  const int64_t T = 50;
  const Tensor joints = make_motion(T, [T](int64_t t) { return wander_pose(t, T); });
  Tensor canon;
  joints_to_features(joints, {}, &canon);
  ASSERT_EQ(canon.shape(), joints.shape());
  const float* c = canon.data();
  EXPECT_NEAR(c[0], 0.0f, 1e-6f);
  EXPECT_NEAR(c[2], 0.0f, 1e-6f);
  float min_y = 10;
  for (int64_t i = 0; i < canon.numel() / 3; ++i) min_y = std::min(min_y, c[3 * i + 1]);
  EXPECT_NEAR(min_y, 0.0f, 1e-6f);
  // process_file's across (p2 − p1) + (p17 − p16) points along −X, so +Y × across is +Z.
  const float ax = c[3 * kRightHip] - c[3 * kLeftHip] + c[3 * kRightShoulder] - c[3 * kLeftShoulder];
  const float az = c[3 * kRightHip + 2] - c[3 * kLeftHip + 2] + c[3 * kRightShoulder + 2] - c[3 * kLeftShoulder + 2];
  EXPECT_LT(ax, 0.0f);
  EXPECT_NEAR(az / ax, 0.0f, 1e-5f);
  // Bone lengths survive (a rigid motion).
  const float* j = joints.data();
  auto len = [](const float* p, int a, int b) {
    return std::hypot(p[3 * a] - p[3 * b], p[3 * a + 1] - p[3 * b + 1], p[3 * a + 2] - p[3 * b + 2]);
  };
  EXPECT_NEAR(len(c, kLeftElbow, kLeftShoulder), len(j, kLeftElbow, kLeftShoulder), 1e-6f);
}

TEST(MotionRepr, RecoverFromRicGivesTheCanonicalJoints) {
  for (const NamedMotion& m : procedural_motions()) {
    Tensor canon;
    const Tensor f = joints_to_features(m.joints, {}, &canon);
    const Tensor back = recover_from_ric(f);
    const int64_t T = f.size(0);
    ASSERT_EQ(back.shape(), (Shape{T, kJoints, 3}));
    EXPECT_LE(max_abs_diff(back.data(), canon.data(), T * kJoints * 3), kTol) << m.name;
  }
}

TEST(MotionRepr, RoundTripFeaturesJointsFeatures) {
  // features (T−1) -> joints (T−1) -> features (T−2). The second pass sees one frame less, which
  // matters only through the smoothing's 'nearest' padding at the end; the motions hold their
  // facing over their last frames, so the padding is the same and every frame must agree.
  for (const NamedMotion& m : procedural_motions()) {
    const Tensor f = joints_to_features(m.joints);
    const Tensor again = joints_to_features(recover_from_ric(f));
    const int64_t n = again.size(0);
    ASSERT_EQ(n, f.size(0) - 1);
    for (int64_t t = 0; t < n; ++t)
      EXPECT_LE(max_abs_diff(row(again, t), row(f, t), kFeatures), kTol) << m.name << " frame " << t;
  }
}

TEST(MotionRepr, RecoverFromRotReproducesJointsWithTheTrueOffsets) {
  for (const NamedMotion& m : procedural_motions()) {
    Tensor canon;
    const Tensor f = joints_to_features(m.joints, {}, &canon);
    const Tensor offsets = bone_offsets(canon.narrow(0, 0, 1).reshape(Shape{kJoints, 3}));
    const Tensor back = recover_from_rot(f, offsets);
    EXPECT_LE(max_abs_diff(back.data(), canon.data(), back.numel()), kTol) << m.name;
  }
}

TEST(MotionRepr, RecoverFromRicHandlesBatches) {
  const Tensor f = joints_to_features(procedural_motions()[3].joints);
  const int64_t T = f.size(0);
  Tensor batch = Tensor::empty(Shape{2, T, kFeatures});
  std::copy(f.data(), f.data() + f.numel(), batch.data());
  std::copy(f.data(), f.data() + f.numel(), batch.data() + f.numel());
  const Tensor one = recover_from_ric(f), two = recover_from_ric(batch);
  ASSERT_EQ(two.shape(), (Shape{2, T, kJoints, 3}));
  EXPECT_EQ(max_abs_diff(two.data() + one.numel(), one.data(), one.numel()), 0.0f);
}

TEST(MotionRepr, RetargetScalesToTheReferenceLegs) {
  // A skeleton scaled by 1.5 comes back at the reference size (and the same features, since the
  // speeds scale with it).
  Tensor big_offsets = reference_offsets();
  for (int64_t i = 0; i < big_offsets.numel(); ++i) big_offsets.data()[i] *= 1.5f;
  const int64_t T = 40;
  const Tensor small = make_motion(T, [](int64_t t) { return walk_pose(t, 1.0); });
  const Tensor big = make_motion(T, [](int64_t t) {
    Pose p = walk_pose(t, 1.5);
    p.root[1] *= 1.5;
    return p;
  }, big_offsets);
  FeatureOptions opt;
  opt.retarget = true;
  const Tensor fs = joints_to_features(small, opt), fb = joints_to_features(big, opt);
  EXPECT_LE(max_abs_diff(fs.data(), fb.data(), fs.numel()), kTol);
  EXPECT_NEAR(row(fb, 5)[feat::kRootLinVel + 1], 1.0 / kFps, 1e-5f);
}

TEST(MotionRepr, ZeroAcrossVectorIsRejected) {
  // Shoulders exactly as wide as the hips (0.09 m each side): inverse_kinematics_np's across
  // (p1 − p2) + (p17 − p16) is zero and HumanML3D would return NaN.
  Tensor offsets = reference_offsets();
  float* o = offsets.data();
  o[3 * kLeftCollar] = 0.03f;
  o[3 * kRightCollar] = -0.03f;
  o[3 * kLeftShoulder] = 0.06f;
  o[3 * kRightShoulder] = -0.06f;
  const Tensor joints = make_motion(10, [](int64_t) { return Pose{}; }, offsets);
  testing::expect_error([&] { joints_to_features(joints); },
                        {"facing direction undefined at frame 0", "expected the across vector", "got ", "shoulder"});
  // The same from a later frame on: the error names the frame.
  Tensor mixed = make_motion(10, [](int64_t) { return Pose{}; });
  std::copy(joints.data() + 6 * kJoints * 3, joints.data() + joints.numel(), mixed.data() + 6 * kJoints * 3);
  testing::expect_error([&] { joints_to_features(mixed); }, {"facing direction undefined at frame 6"});
}

TEST(MotionRepr, ShapeAndValueErrors) {
  testing::expect_error([] { joints_to_features(Tensor::zeros(Shape{5, 21, 3})); }, {"(T, 22, 3)", "[5, 21, 3]"});
  testing::expect_error([] { joints_to_features(Tensor::zeros(Shape{1, kJoints, 3})); }, {"at least 2 frames", "got 1"});
  Tensor nan_joints = make_motion(4, [](int64_t) { return Pose{}; });
  nan_joints.data()[7] = std::nanf("");
  testing::expect_error([&] { joints_to_features(nan_joints); }, {"finite", "frame 0, joint 2"});
  Tensor collapsed = make_motion(4, [](int64_t) { return Pose{}; });
  std::copy(collapsed.data() + 3 * kLeftKnee, collapsed.data() + 3 * kLeftKnee + 3, collapsed.data() + 3 * kLeftAnkle);
  testing::expect_error([&] { joints_to_features(collapsed); }, {"left_knee -> left_ankle", "zero length at frame 0"});
  testing::expect_error([] { recover_from_ric(Tensor::zeros(Shape{5, 262})); }, {"(..., T, 263)", "[5, 262]"});
  testing::expect_error([] { recover_from_rot(Tensor::zeros(Shape{5, kFeatures}), Tensor::zeros(Shape{21, 3})); },
                        {"[22, 3]", "[21, 3]"});
}

TEST(MotionRepr, MeanStdGroupAveraging) {
  // Two one-frame clips: dim 1 is ∓1 (std 1), dim 2 is ∓3 (std 3), so the [1:3] group's std is 2.
  // The ric group gets per-dim stds 0.5 · (k − 3), k = 4..66 (mean 16), everything else a constant
  // offset.
  std::vector<Tensor> clips = {Tensor::zeros(Shape{1, kFeatures}), Tensor::zeros(Shape{1, kFeatures})};
  for (int s = 0; s < 2; ++s) {
    float* d = clips[s].data();
    const float sign = s == 0 ? -1.0f : 1.0f;
    for (int k = 0; k < kFeatures; ++k) d[k] = 0.5f * k;  // mean offset, no spread
    d[1] = sign * 1.0f;
    d[2] = sign * 3.0f;
    for (int k = feat::kRic; k < feat::kRot; ++k) d[k] += sign * 0.5f * (k - 3);
    d[feat::kRot] += sign * 6.0f;  // one rot dim with std 6: the group mean is 6 / 126
  }
  const auto [mean, std] = mean_std(clips);
  ASSERT_EQ(mean.shape(), (Shape{kFeatures}));
  EXPECT_NEAR(mean.data()[1], 0.0f, 1e-6f);
  EXPECT_NEAR(mean.data()[100], 50.0f, 1e-5f);
  EXPECT_NEAR(std.data()[1], 2.0f, 1e-6f);
  EXPECT_NEAR(std.data()[2], 2.0f, 1e-6f);
  EXPECT_NEAR(std.data()[0], 0.0f, 1e-6f);
  for (int k = feat::kRic; k < feat::kRot; ++k) EXPECT_NEAR(std.data()[k], 16.0f, 1e-5f) << k;
  for (int k = feat::kRot; k < feat::kVel; ++k) EXPECT_NEAR(std.data()[k], 6.0f / 126, 1e-6f) << k;
  // The evaluator's variant divides the root groups and the contacts by feat_bias only.
  const auto [mean25, std25] = mean_std(clips, 25.0f);
  EXPECT_NEAR(std25.data()[1], 2.0f / 25, 1e-6f);
  EXPECT_NEAR(std25.data()[feat::kRic], 16.0f, 1e-5f);
  // Frames are pooled: a 3-frame clip weighs three times a 1-frame clip.
  Tensor a = Tensor::zeros(Shape{3, kFeatures}), b = Tensor::full(Shape{1, kFeatures}, 4.0f);
  EXPECT_NEAR(mean_std({a, b}).first.data()[7], 1.0f, 1e-6f);
  testing::expect_error([] { mean_std({}); }, {"at least one clip"});
  Tensor bad = Tensor::zeros(Shape{2, kFeatures});
  bad.data()[300] = std::nanf("");
  testing::expect_error([&] { mean_std({bad}); }, {"clip 0", "NaN at frame 1, feature 37"});
  testing::expect_error([] { mean_std({Tensor::zeros(Shape{2, 262})}); }, {"(T, 263)", "[2, 262]"});
}

TEST(MotionRepr, NormalizeDenormalizeRoundTrip) {
  const Tensor f = joints_to_features(procedural_motions()[3].joints);
  auto [mean, std] = mean_std({f});
  for (int k = 0; k < kFeatures; ++k)  // a constant group (e.g. contacts) has std 0
    if (std.data()[k] == 0.0f) std.data()[k] = 1.0f;
  const Tensor z = normalize(f, mean, std);
  EXPECT_NEAR(z.data()[feat::kRootY] * std.data()[feat::kRootY] + mean.data()[feat::kRootY], f.data()[feat::kRootY], 1e-6f);
  const Tensor back = denormalize(z, mean, std);
  EXPECT_LE(max_abs_diff(back.data(), f.data(), f.numel()), 1e-5f);
  testing::expect_error([&] { normalize(f, mean, Tensor::zeros(Shape{kFeatures})); }, {"non-zero std", "feature 0"});
  testing::expect_error([&] { normalize(f, Tensor::zeros(Shape{262}), std); }, {"[263]", "[262]"});
}

TEST(MotionRepr, MirrorSwapsSidesAndNegatesX) {
  const Tensor j = procedural_motions()[3].joints;
  const Tensor m = mirror_joints(j);
  EXPECT_EQ(max_abs_diff(mirror_joints(m).data(), j.data(), j.numel()), 0.0f);
  for (int64_t t : {0, 17}) {
    const float* a = j.data() + t * kJoints * 3;
    const float* b = m.data() + t * kJoints * 3;
    EXPECT_EQ(b[3 * kLeftWrist], -a[3 * kRightWrist]);
    EXPECT_EQ(b[3 * kLeftWrist + 1], a[3 * kRightWrist + 1]);
    EXPECT_EQ(b[3 * kRightHip + 2], a[3 * kLeftHip + 2]);
    EXPECT_EQ(b[3 * kHead], -a[3 * kHead]);
  }
  // The mirrored straight walk has the same root features (its facing is still +Z).
  const Tensor walk = procedural_motions()[0].joints;
  const Tensor fw = joints_to_features(walk), fm = joints_to_features(mirror_joints(walk));
  EXPECT_NEAR(row(fm, 10)[feat::kRootLinVel + 1], row(fw, 10)[feat::kRootLinVel + 1], 1e-6f);
  EXPECT_NEAR(row(fm, 10)[feat::ric(kLeftWrist)], -row(fw, 10)[feat::ric(kRightWrist)], 1e-6f);
}

}  // namespace
}  // namespace pm::data
