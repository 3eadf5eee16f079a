// Trajectory CSVs and their features: a root path and joint tracks survive features ->
// recover_from_ric -> placement exactly, the heading follows the path's tangent, and every kind of
// bad file gets a message naming the line and what was expected.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <numbers>

#include "data/motion_repr.h"
#include "data/skeleton.h"
#include "data/trajectory.h"
#include "support/expect.h"
#include "support/temp_dir.h"

namespace pm {
namespace {

constexpr int kLeftWrist = 20;

// A walk: 3 s along an arc of radius 2 m starting at (1, -2) heading 40°, then 1 s standing still.
struct Walk {
  Tensor root, wrist;
  std::vector<double> heading;
};
Walk walk(const std::array<double, 3>& local_wrist) {
  const int64_t T = 80;
  Walk w{Tensor::empty(Shape{T, 3}), Tensor::empty(Shape{T, 3}), {}};
  const double r = 2.0, h0 = 40 * std::numbers::pi / 180;
  for (int64_t t = 0; t < T; ++t) {
    const double s = std::min<double>(t, 59) * 0.04;  // 0.8 m/s, then still
    const double h = h0 + s / r;                      // heading turns with the arc
    // Centre of the arc to the left of the start; +X is left when facing +Z.
    const double cx = 1 + r * std::cos(h0), cz = -2 - r * std::sin(h0);
    const double x = cx - r * std::cos(h), z = cz + r * std::sin(h);
    w.root.data()[3 * t] = static_cast<float>(x), w.root.data()[3 * t + 1] = NAN, w.root.data()[3 * t + 2] = static_cast<float>(z);
    w.heading.push_back(h);
    const double lx = local_wrist[0], lz = local_wrist[2];
    w.wrist.data()[3 * t] = static_cast<float>(x + std::cos(h) * lx + std::sin(h) * lz);
    w.wrist.data()[3 * t + 1] = static_cast<float>(local_wrist[1]);
    w.wrist.data()[3 * t + 2] = static_cast<float>(z - std::sin(h) * lx + std::cos(h) * lz);
  }
  return w;
}

TEST(Trajectory, RootPathAndWristComeBackFromTheFeatures) {
  const Walk w = walk({0.3, 1.2, 0.4});
  const data::TrajectoryFeatures tf = data::trajectory_features(w.root, {{"left_wrist", w.wrist}});
  EXPECT_EQ(tf.masks, (std::vector<std::string>{"root_horizontal", "left_wrist"}));
  EXPECT_NEAR(tf.placement.x, 1.0, 1e-6);
  EXPECT_NEAR(tf.placement.z, -2.0, 1e-6);
  EXPECT_NEAR(tf.placement.yaw, w.heading[0], 0.012);  // the first chord turns 0.01 rad
  const Tensor joints = data::place_joints(data::recover_from_ric(tf.features), tf.placement);
  const int64_t T = w.root.size(0);
  double worst_root = 0, worst_wrist = 0;
  for (int64_t t = 0; t < T; ++t) {
    const float* j = joints.data() + t * data::kJoints * 3;
    worst_root = std::max({worst_root, std::abs(static_cast<double>(j[0]) - w.root.data()[3 * t]),
                           std::abs(static_cast<double>(j[2]) - w.root.data()[3 * t + 2])});
    for (int c = 0; c < 3; ++c)
      worst_wrist = std::max(worst_wrist, std::abs(static_cast<double>(j[3 * kLeftWrist + c]) - w.wrist.data()[3 * t + c]));
  }
  // Float features integrated over 80 frames: well under a millimetre.
  EXPECT_LT(worst_root, 2e-4);
  EXPECT_LT(worst_wrist, 2e-4);
  // The heading follows the tangent, so the wrist's body-frame offset is the one it was made with
  // (left 0.3, forward 0.4), including the still second, where the last heading holds.
  for (int64_t t = 0; t < T; ++t) {
    const float* ric = tf.features.data() + t * data::kFeatures + data::feat::ric(kLeftWrist);
    EXPECT_NEAR(ric[0], 0.3, 7e-3) << t;
    EXPECT_NEAR(ric[1], 1.2, 1e-6) << t;
    EXPECT_NEAR(ric[2], 0.4, 7e-3) << t;
  }
  for (int64_t t = 0; t < T; ++t) EXPECT_FLOAT_EQ(tf.features.data()[t * data::kFeatures + data::feat::kRootY], 0.93f);
}

TEST(Trajectory, WithoutARootTheBodyStandsAtTheOrigin) {
  const Walk w = walk({0.3, 1.2, 0.4});
  const data::TrajectoryFeatures tf = data::trajectory_features(Tensor(), {{"right_foot", w.wrist}});
  EXPECT_EQ(tf.masks, (std::vector<std::string>{"right_foot"}));
  EXPECT_EQ(tf.placement.x, 0);
  EXPECT_EQ(tf.placement.yaw, 0);
  const Tensor joints = data::recover_from_ric(tf.features);
  for (int64_t t = 0; t < w.wrist.size(0); ++t)
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(joints.data()[(t * data::kJoints + 11) * 3 + c], w.wrist.data()[3 * t + c], 1e-5);
}

TEST(Trajectory, BadTrajectoriesAreRefused) {
  const Walk w = walk({0.3, 1.2, 0.4});
  testing::expect_error([&] { data::trajectory_features(Tensor(), {}); }, {"root path or at least one joint"});
  testing::expect_error([&] { data::trajectory_features(w.root, {{"left_wirst", w.wrist}}); }, {"left_wirst", "left_wrist"});
  testing::expect_error([&] { data::trajectory_features(w.root, {{"pelvis", w.wrist}}); }, {"root path"});
  testing::expect_error([&] { data::trajectory_features(w.root, {{"left_wrist", w.wrist.narrow(0, 0, 20)}}); },
                        {"20 frames", "80"});
}

class TrajectoryCsv : public testing::TempDirTest {
 protected:
  std::string write(const std::string& name, const std::string& text) {
    std::ofstream(path(name)) << text;
    return path(name);
  }
  static std::string rows(int n, const char* fmt = "%d,%.2f,1.0,%.2f\n") {
    std::string s;
    char b[64];
    for (int i = 0; i < n; ++i) std::snprintf(b, sizeof b, fmt, i, 0.02 * i, -0.01 * i), s += b;
    return s;
  }
};

TEST_F(TrajectoryCsv, ReadsColumnsInAnyOrderAndRoundTrips) {
  // frame, x, y, z with the columns shuffled: z,frame,x,y.
  std::string text = "z, frame, x, y\n";
  for (int i = 0; i < 12; ++i) text += std::to_string(-0.01 * i) + "," + std::to_string(i) + "," + std::to_string(0.02 * i) + ",1.1\n";
  const Tensor p = data::read_trajectory_csv(write("a.csv", text), false, 196);
  ASSERT_EQ(p.shape(), (Shape{12, 3}));
  EXPECT_NEAR(p.data()[3 * 5 + 0], 0.10, 1e-6);
  EXPECT_NEAR(p.data()[3 * 5 + 1], 1.1, 1e-6);
  EXPECT_NEAR(p.data()[3 * 5 + 2], -0.05, 1e-6);
  const Tensor root = data::read_trajectory_csv(path("a.csv"), true, 196);
  EXPECT_TRUE(std::isnan(root.data()[1]));
  data::write_trajectory_csv(path("b.csv"), p, false);
  const Tensor back = data::read_trajectory_csv(path("b.csv"), false, 196);
  for (int64_t i = 0; i < p.numel(); ++i) EXPECT_NEAR(back.data()[i], p.data()[i], 1e-5);
}

TEST_F(TrajectoryCsv, BadFilesSayWhatIsWrong) {
  using testing::expect_error;
  expect_error([&] { data::read_trajectory_csv(path("none.csv"), false, 196); }, {"none.csv", "cannot open"});
  expect_error([&] { data::read_trajectory_csv(write("e.csv", "\n\n"), false, 196); }, {"empty", "header"});
  expect_error([&] { data::read_trajectory_csv(write("n.csv", "0.1,0.2,0.3\n"), false, 196); },
               {"line 1", "holds numbers", "x,y,z"});
  expect_error([&] { data::read_trajectory_csv(write("m.csv", "frame,x,z\n" + rows(12, "%d,%.2f,%.2f\n")), false, 196); },
               {"no column 'y'", "found frame, x, z"});
  expect_error([&] { data::read_trajectory_csv(write("nan.csv", "x,y,z\n0,1,0\n0.01,nan,0\n"), false, 196); },
               {"line 3", "column y", "'nan' is not a finite number"});
  expect_error([&] { data::read_trajectory_csv(write("s.csv", "x,y,z\n0,1,0\n0.01,1\n"), false, 196); },
               {"line 3 has 2 fields", "header has 3"});
  expect_error([&] { data::read_trajectory_csv(write("f.csv", "frame,x,y,z\n" + rows(5)), false, 196); },
               {"5 frames", "at least 10"});
  expect_error([&] { data::read_trajectory_csv(write("l.csv", "frame,x,y,z\n" + rows(30)), false, 20); },
               {"30 frames", "at most 20"});
  expect_error([&] { data::read_trajectory_csv(write("j.csv", "x,y,z\n0,1,0\n0.02,1,0\n0.9,1,0\n"), false, 196); },
               {"line 4 moves 0.88", "no human moves more than 0.5 m in a frame"});
  // The root path ignores y: a jump in y is no jump of the path.
  std::string ok = "x,y,z\n";
  for (int i = 0; i < 12; ++i) ok += std::to_string(0.02 * i) + "," + (i % 2 ? "5" : "0") + ",0\n";
  EXPECT_NO_THROW(data::read_trajectory_csv(write("r.csv", ok), true, 196));
}

TEST(Trajectory, HelloPathsAreHumanAndBesideTheBody) {
  const data::HelloPaths h = data::hello_paths(196);
  ASSERT_EQ(h.root.shape(), (Shape{196, 3}));
  ASSERT_EQ(h.left_wrist.shape(), (Shape{196, 3}));
  for (int64_t t = 0; t < 196; ++t) {
    const float* r = h.root.data() + 3 * t;
    const float* w = h.left_wrist.data() + 3 * t;
    // Within an arm's reach of the pelvis, on its left, at chest height.
    EXPECT_LT(std::hypot(w[0] - r[0], w[1] - 1.35, w[2] - r[2]), 0.65) << t;
    EXPECT_FLOAT_EQ(w[0] - r[0], 0.42f);
    EXPECT_GE(w[1], 1.04f);
    EXPECT_LE(w[1], 1.34f);
    if (t > 0) EXPECT_LT(std::hypot(w[0] - w[-3], w[1] - w[-2], w[2] - w[-1]), 0.05) << t;
  }
  // The root walks the word's length, 1.2 m, straight along +Z.
  EXPECT_NEAR(h.root.data()[3 * 195 + 2], 1.2, 1e-5);
}

}  // namespace
}  // namespace pm
