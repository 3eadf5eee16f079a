// Metrics on hand-made motions whose answers are known in closed form.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "data/metrics.h"
#include "data/skeleton.h"
#include "support/expect.h"
#include "support/synthetic_motion.h"

namespace pm::data {
namespace {

using pm::testing::expect_error;

// T frames of the rest pose, then `f(t, joint, xyz)` may move things.
template <class F>
Tensor motion(int64_t T, F&& f) {
  Tensor m = pm::testing::synthetic_motion(T, 20, /*animate=*/false);
  for (int64_t t = 0; t < T; ++t)
    for (int j = 0; j < kJoints; ++j) f(t, j, m.data() + (t * kJoints + j) * 3);
  return m;
}

// Feet at height h; the left foot slides along x at `speed` m/s (20 fps) during frames [a, b).
Tensor sliding(int64_t T, double h, double speed, int64_t a = 0, int64_t b = 1 << 30) {
  return motion(T, [&](int64_t t, int j, float* p) {
    if (j == kLeftFoot || j == kRightFoot) p[1] = static_cast<float>(h);
    if (j == kLeftFoot) p[0] += static_cast<float>(speed * (std::clamp(t, a, b) - a) / 20.0);
  });
}

TEST(Metrics, FootSkatingOfASlidingFootOnTheGroundIsOne) {
  EXPECT_DOUBLE_EQ(foot_skating_ratio(sliding(40, 0.0, 1.0)), 1.0);
}

TEST(Metrics, FootSkatingIsZeroForAStationaryLiftedOrSlowFoot) {
  EXPECT_DOUBLE_EQ(foot_skating_ratio(sliding(40, 0.0, 0.0)), 0.0);
  EXPECT_DOUBLE_EQ(foot_skating_ratio(sliding(40, 0.10, 1.0)), 0.0);  // above 5 cm: no contact
  EXPECT_DOUBLE_EQ(foot_skating_ratio(sliding(40, 0.0, 0.4)), 0.0);   // below 0.5 m/s
}

TEST(Metrics, FootSkatingCountsTheMovingAverageWithZeroPadding) {
  // 1 m/s in steps 10..19 (frames 10..20) of 40 frames (39 steps). The 5-step average of steps
  // 10 and 19 is 3/5 m/s (> 0.5), of 9 and 20 it is 2/5 (and their own speed is 0 anyway): 10 steps.
  EXPECT_NEAR(foot_skating_ratio(sliding(40, 0.0, 1.0, 10, 20)), 10.0 / 39.0, 1e-12);
  // At 0.8 m/s the edge steps average 0.48 < 0.5, so steps 10 and 19 drop out: 8 of 39.
  EXPECT_NEAR(foot_skating_ratio(sliding(40, 0.0, 0.8, 10, 20)), 8.0 / 39.0, 1e-12);
  // The zero padding lowers the average of the first and last steps to 3/5 of the speed.
  EXPECT_NEAR(foot_skating_ratio(sliding(10, 0.0, 0.8)), 7.0 / 9.0, 1e-12);
}

TEST(Metrics, JerkIsZeroAtConstantVelocityAndSixAForACubic) {
  const Tensor linear = motion(20, [](int64_t t, int, float* p) { p[0] += 0.05f * t; });
  const Tensor j0 = jerk(linear, 20);
  EXPECT_EQ(j0.shape(), (Shape{17, kJoints}));
  for (int64_t i = 0; i < j0.numel(); ++i) EXPECT_NEAR(j0.data()[i], 0.0, 1e-2);
  // x = a s³ with s in seconds: jerk 6a everywhere (the third difference of a cubic is exact).
  const double a = 0.5;
  const Tensor cubic = motion(20, [&](int64_t t, int j, float* p) {
    const double s = t / 20.0;
    if (j == kLeftWrist) p[2] = static_cast<float>(a * s * s * s);
  });
  const JerkStats st = jerk_stats(cubic, 2, 18, 20);
  ASSERT_EQ(st.profile.size(), 13u);
  for (double v : st.profile) EXPECT_NEAR(v, 6 * a, 0.02);
  EXPECT_NEAR(st.peak, 6 * a, 0.02);
  EXPECT_NEAR(st.area, 6 * a * 13 / 20.0, 0.01);
}

TEST(Metrics, JerkPeaksAtAStep) {
  // A 1 cm jump between frames 9 and 10: the third differences are 0.01, -0.02, 0.01 (stencils
  // starting at 7, 8, 9) times fps³.
  const Tensor step = motion(20, [](int64_t t, int j, float* p) {
    if (j == kHead && t >= 10) p[1] += 0.01f;
  });
  const JerkStats st = jerk_stats(step, 0, 20, 20);
  EXPECT_NEAR(st.peak, 0.02 * 8000, 0.5);
  EXPECT_NEAR(st.area, (0.01 + 0.02 + 0.01) * 8000 / 20.0, 0.1);
}

TEST(Metrics, ControlErrors) {
  // Two sequences, 4 frames, one controlled joint per frame. Sequence 0 is 0.1 m off everywhere;
  // sequence 1 is 0.3 m off in two frames and 0.6 m in one.
  const int64_t N = 2, T = 4;
  Tensor pred = Tensor::zeros(Shape{N, T, kJoints, 3}), target = Tensor::full(Shape{N, T, kJoints, 3}, NAN);
  Tensor mask = Tensor::zeros(Shape{N, T, kJoints});
  const float off1[T] = {0.3f, 0.3f, 0.6f, 0.0f};
  for (int64_t t = 0; t < T; ++t) {
    mask.data()[(0 * T + t) * kJoints + kPelvis] = 1;
    float* g0 = target.data() + ((0 * T + t) * kJoints + kPelvis) * 3;
    g0[0] = 0.1f, g0[1] = 0, g0[2] = 0;
    mask.data()[(1 * T + t) * kJoints + kLeftWrist] = 1;
    float* g1 = target.data() + ((1 * T + t) * kJoints + kLeftWrist) * 3;
    g1[0] = 0, g1[1] = off1[t], g1[2] = 0;
  }
  const ControlErrors e = control_errors(pred, target, mask);
  EXPECT_EQ(e.sequences, 2);
  EXPECT_DOUBLE_EQ(e.traj_err_20cm, 0.5);
  EXPECT_DOUBLE_EQ(e.traj_err_50cm, 0.5);
  EXPECT_NEAR(e.loc_err_20cm, (0 + 3.0 / 4) / 2, 1e-12);
  EXPECT_NEAR(e.loc_err_50cm, (0 + 1.0 / 4) / 2, 1e-12);
  EXPECT_NEAR(e.avg_err, (0.1 + 1.2 / 4) / 2, 1e-6);
  expect_error([&] { control_errors(pred, target, Tensor::zeros(Shape{N, T, kJoints})); },
               {"at least one controlled location"});
  expect_error([&] { control_errors(pred, target, Tensor::zeros(Shape{N, T, 21})); }, {"[2, 4, 22]", "[2, 4, 21]"});
}

TEST(Metrics, MpjpeOfAConstantOffsetIsTheOffset) {
  const Tensor gt = pm::testing::synthetic_motion(60);
  Tensor pred = gt.clone();
  // Persons in a (2, 60, 22, 3) batch would average; one sequence: root off by 0.3 m, others 0.1 m.
  for (int64_t t = 0; t < 60; ++t)
    for (int j = 0; j < kJoints; ++j) pred.data()[(t * kJoints + j) * 3 + 1] += j == 0 ? 0.3f : 0.1f;
  const MpjpeWindows w = mpjpe_windows(pred, gt, 20);
  ASSERT_EQ(w.global.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(w.root[k], 0.3, 1e-5);
    EXPECT_NEAR(w.no_root[k], 0.1, 1e-5);
    EXPECT_NEAR(w.global[k], (0.3 + 21 * 0.1) / 22, 1e-5);
  }
  // Cumulative windows: an error only in the third second shows up in 3 s at a third of its size.
  Tensor late = gt.clone();
  for (int64_t t = 40; t < 60; ++t)
    for (int j = 0; j < kJoints; ++j) late.data()[(t * kJoints + j) * 3] += 0.3f;
  const MpjpeWindows v = mpjpe_windows(late, gt, 20);
  EXPECT_NEAR(v.global[0], 0.0, 1e-6);
  EXPECT_NEAR(v.global[1], 0.0, 1e-6);
  EXPECT_NEAR(v.global[2], 0.1, 1e-5);
  expect_error([&] { mpjpe_windows(gt.narrow(0, 0, 50), gt.narrow(0, 0, 50), 20); }, {"3 s window needs 60", "T = 50"});
}

TEST(Metrics, TwoPersonsAtAKnownDistance) {
  // Every joint of a person collapsed onto one point: the distance is that of the points.
  Tensor a = Tensor::zeros(Shape{3, kJoints, 3}), b = Tensor::zeros(Shape{3, kJoints, 3});
  const float bx[3] = {0.8f, 0.3f, 0.8f}, bz[3] = {0.6f, 0.4f, 0.6f};
  for (int64_t t = 0; t < 3; ++t)
    for (int j = 0; j < kJoints; ++j) {
      b.data()[(t * kJoints + j) * 3] = bx[t];
      b.data()[(t * kJoints + j) * 3 + 2] = bz[t];
    }
  const PersonDistance d = min_person_distance(a, b);
  ASSERT_EQ(d.per_frame.size(), 3u);
  EXPECT_NEAR(d.per_frame[0], 1.0, 1e-6);
  EXPECT_NEAR(d.per_frame[1], 0.5, 1e-6);
  EXPECT_NEAR(d.min, 0.5, 1e-6);
  EXPECT_EQ(d.frame, 1);
  // Two standing bodies 2 m apart along z: the nearest joints are a little closer than 2 m, by
  // at most the body's depth (under 0.2 m).
  const Tensor p = pm::testing::synthetic_motion(2, 20, false);
  Tensor q = p.clone();
  for (int64_t i = 2; i < q.numel(); i += 3) q.data()[i] += 2.0f;
  const PersonDistance e = min_person_distance(p, q);
  EXPECT_LE(e.min, 2.0 + 1e-6);
  EXPECT_GT(e.min, 1.8);
  expect_error([&] { min_person_distance(p, q.narrow(0, 0, 1)); }, {"same frames", "2 and 1"});
}

// Person b: a's pose turned by `turn` (radians about y, around a's pelvis), then moved by (dx, dz).
Tensor placed(const Tensor& a, double turn, double dx, double dz) {
  Tensor b = a.clone();
  const float c = static_cast<float>(std::cos(turn)), s = static_cast<float>(std::sin(turn));
  for (int64_t t = 0; t < a.size(0); ++t) {
    const float px = a.data()[t * kJoints * 3], pz = a.data()[t * kJoints * 3 + 2];
    for (int j = 0; j < kJoints; ++j) {
      float* q = b.data() + (t * kJoints + j) * 3;
      const float x = q[0] - px, z = q[2] - pz;
      q[0] = px + c * x + s * z + static_cast<float>(dx);
      q[2] = pz - s * x + c * z + static_cast<float>(dz);
    }
  }
  return b;
}

TEST(Metrics, InteractionStatsOfPlacedBodies) {
  const Tensor a = pm::testing::synthetic_motion(4, 20, false);
  // a's forward direction in the ground plane, from the formula's definition: up × across.
  const float* j = a.data();
  const double ax = (j[2 * 3] - j[1 * 3]) + (j[17 * 3] - j[16 * 3]), az = (j[2 * 3 + 2] - j[1 * 3 + 2]) + (j[17 * 3 + 2] - j[16 * 3 + 2]);
  const double n = std::hypot(az, ax), fx = az / n, fz = -ax / n;
  // Face to face, 2 m apart: b stands 2 m ahead of a, turned around.
  InteractionStats s = interaction_stats(a, placed(a, M_PI, 2 * fx, 2 * fz));
  ASSERT_EQ(s.distance.size(), 4u);
  EXPECT_NEAR(s.distance[0], 2.0, 1e-5);
  EXPECT_NEAR(s.facing, 1.0, 1e-5);
  EXPECT_EQ(s.overlap, 0.0);
  // Back to back: b 2 m behind a, turned around.
  EXPECT_NEAR(interaction_stats(a, placed(a, M_PI, -2 * fx, -2 * fz)).facing, -1.0, 1e-5);
  // Side by side, facing the same way: 0.
  EXPECT_NEAR(interaction_stats(a, placed(a, 0, -fz, fx)).facing, 0.0, 1e-5);
  // b moved so its right wrist is on a's left wrist: contact at distance 0.
  const float* lw = a.data() + 20 * 3;
  const float* rw = a.data() + 21 * 3;
  s = interaction_stats(a, placed(a, 0, lw[0] - rw[0], lw[2] - rw[2]));
  EXPECT_NEAR(s.wrist_min, std::abs(lw[1] - rw[1]), 1e-5);  // the wrists' heights may differ
  // Pelvises 0.2 m apart: overlapping with the default 0.3 m radius, not with 0.1 m.
  EXPECT_EQ(interaction_stats(a, placed(a, 0, 0.2, 0)).overlap, 1.0);
  EXPECT_EQ(interaction_stats(a, placed(a, 0, 0.2, 0), 0.1).overlap, 0.0);
  expect_error([&] { interaction_stats(a, a.narrow(0, 0, 2)); }, {"same frames", "4 and 2"});
}

TEST(Metrics, GroundPenetrationOfAMotion2cmBelowTheFloor) {
  const Tensor standing = pm::testing::synthetic_motion(10, 20, false);
  float lowest = 1e9f;
  for (int j = 0; j < kJoints; ++j) lowest = std::min(lowest, standing.data()[j * 3 + 1]);
  // Shift so the lowest joint is 2 cm below y = 0 in frames 0..4 and on the floor after.
  const Tensor m = motion(10, [&](int64_t t, int, float* p) { p[1] += -lowest - (t < 5 ? 0.02f : 0.0f); });
  const GroundPenetration g = ground_penetration(m);
  EXPECT_NEAR(g.max, 0.02, 1e-6);
  EXPECT_NEAR(g.mean, 0.01, 1e-6);
  EXPECT_NEAR(g.fraction, 0.5, 1e-12);
}

TEST(Metrics, BoneLengthVariationIsZeroForARigidSkeleton) {
  const BoneLengthStats rigid = bone_length_variation(pm::testing::synthetic_motion(50));
  EXPECT_LT(rigid.mean_std, 1e-6);
  EXPECT_LT(rigid.max_dev_all, 1e-6);
  EXPECT_NEAR(rigid.mean[kLeftKnee], 0.38, 1e-6);
  // The left forearm alternates between 0.25 m and 0.27 m: std 0.01, max deviation 0.01.
  const Tensor stretched = motion(10, [](int64_t t, int j, float* p) {
    if (j == kLeftWrist && t % 2) p[1] -= 0.02f;
  });
  const BoneLengthStats s = bone_length_variation(stretched);
  EXPECT_NEAR(s.stddev[kLeftWrist], 0.01, 1e-6);
  EXPECT_NEAR(s.max_dev[kLeftWrist], 0.01, 1e-6);
  EXPECT_NEAR(s.max_dev_all, 0.01, 1e-6);
  EXPECT_NEAR(s.mean_std, 0.01 / 21, 1e-7);
}

}  // namespace
}  // namespace pm::data
