// BVH export: the written file parses, has the skeleton's hierarchy, and its forward kinematics
// lands on the input joints (within 1 cm; in practice print precision) for every frame and joint.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>

#include "data/bvh.h"
#include "data/export_bvh.h"
#include "data/motion_file.h"
#include "data/skeleton.h"
#include "support/expect.h"
#include "support/synthetic_motion.h"

namespace pm::data {
namespace {

namespace fs = std::filesystem;
using pm::testing::expect_error;

// Max distance (m) between the BVH's FK and the joints, matching joints by name.
double max_fk_error(const Bvh& bvh, const Tensor& joints, double units_per_metre) {
  const Tensor fk = bvh_positions(bvh);  // (T, J, 3), file units
  EXPECT_EQ(fk.size(0), joints.size(0));
  double worst = 0;
  for (size_t b = 0; b < bvh.joints.size(); ++b) {
    const auto it = std::find(kJointNames.begin(), kJointNames.end(), bvh.joints[b].name);
    EXPECT_NE(it, kJointNames.end()) << bvh.joints[b].name;
    const int j = static_cast<int>(it - kJointNames.begin());
    for (int64_t t = 0; t < joints.size(0); ++t) {
      double sq = 0;
      for (int i = 0; i < 3; ++i) {
        const double d = fk.data()[(t * fk.size(1) + b) * 3 + i] / units_per_metre - joints.data()[(t * kJoints + j) * 3 + i];
        sq += d * d;
      }
      worst = std::max(worst, std::sqrt(sq));
    }
  }
  return worst;
}

TEST(Bvh, RoundTripThroughFkLandsWithin1cmOfTheJoints) {
  const Tensor joints = pm::testing::synthetic_motion(80);
  const std::string text = joints_to_bvh(joints, 20.0);
  const Bvh bvh = parse_bvh(text, "synthetic.bvh");
  ASSERT_EQ(bvh.joints.size(), static_cast<size_t>(kJoints));
  EXPECT_EQ(bvh.frames, 80);
  EXPECT_NEAR(bvh.frame_time, 0.05, 1e-9);
  EXPECT_EQ(bvh.channels, 6 + 3 * (kJoints - 1));
  EXPECT_EQ(bvh.joints[0].name, "pelvis");
  EXPECT_EQ(bvh.joints[0].channels.size(), 6u);
  int end_sites = 0;
  for (const auto& j : bvh.joints) {
    end_sites += j.has_end_site;
    if (j.parent >= 0) {
      EXPECT_EQ(j.channels, (std::vector<std::string>{"Zrotation", "Xrotation", "Yrotation"})) << j.name;
      // The parent in the file is the skeleton's parent.
      const auto idx = [&](const std::string& n) {
        return static_cast<int>(std::find(kJointNames.begin(), kJointNames.end(), n) - kJointNames.begin());
      };
      EXPECT_EQ(kParents[idx(j.name)], idx(bvh.joints[j.parent].name)) << j.name;
    }
  }
  EXPECT_EQ(end_sites, 5);  // two feet, head, two wrists
  const double err = max_fk_error(bvh, joints, 100.0);
  EXPECT_LT(err, 0.01);
  EXPECT_LT(err, 1e-4) << "rigid input should round-trip to print precision";
}

TEST(Bvh, OffsetsAreMeasuredBoneLengthsInCentimetresAlongTheRawDirections) {
  const Tensor joints = pm::testing::synthetic_motion(40);
  const Bvh bvh = parse_bvh(joints_to_bvh(joints, 20.0));
  const auto off = pm::testing::synthetic_offsets();
  for (const auto& j : bvh.joints) {
    const int k = static_cast<int>(std::find(kJointNames.begin(), kJointNames.end(), j.name) - kJointNames.begin());
    if (k == 0) continue;
    const double len = std::hypot(off[k][0], off[k][1], off[k][2]) * 100.0;
    EXPECT_NEAR(std::hypot(j.offset[0], j.offset[1], j.offset[2]), len, 1e-3) << j.name;
    const int par = kParents[k];
    if (par != kPelvis && par != kSpine3) {  // single-child parents: along kRawOffsets
      for (int i = 0; i < 3; ++i) EXPECT_NEAR(j.offset[i], kRawOffsets[k][i] * len, 1e-3) << j.name;
    }
  }
}

TEST(Bvh, MetresOptionAndAStandingPose) {
  const Tensor joints = pm::testing::synthetic_motion(3, 20, /*animate=*/false);
  const Bvh bvh = parse_bvh(joints_to_bvh(joints, 30.0, BvhOptions{1.0}));
  EXPECT_NEAR(bvh.frame_time, 1.0 / 30, 1e-7);
  EXPECT_LT(max_fk_error(bvh, joints, 1.0), 1e-4);
}

TEST(Bvh, ExportWritesOneFilePerSampleAndPersonCutToItsLength) {
  const fs::path dir = fs::temp_directory_path() / ("pm_bvh_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  MotionFile mf;
  const Tensor a = pm::testing::synthetic_motion(30);
  mf.joints = Tensor::empty(Shape{2, 30, kJoints, 3});
  std::copy(a.data(), a.data() + a.numel(), mf.joints.data());
  std::copy(a.data(), a.data() + a.numel(), mf.joints.data() + a.numel());
  mf.lengths = {30, 17};
  const auto paths = export_bvh(mf, (dir / "walk.bvh").string());
  ASSERT_EQ(paths.size(), 2u);
  EXPECT_EQ(fs::path(paths[0]).filename(), "walk_s00.bvh");
  EXPECT_EQ(fs::path(paths[1]).filename(), "walk_s01.bvh");
  const Bvh second = read_bvh(paths[1]);
  EXPECT_EQ(second.frames, 17);
  EXPECT_LT(max_fk_error(second, a.narrow(0, 0, 17), 100.0), 1e-4);
  fs::remove_all(dir);
}

TEST(Bvh, BadInputsSayWhatWasExpected) {
  expect_error([] { joints_to_bvh(Tensor::zeros(Shape{4, 21, 3}), 20); }, {"(T, 22, 3)", "[4, 21, 3]"});
  Tensor nan = pm::testing::synthetic_motion(4);
  nan.data()[5] = NAN;
  expect_error([&] { joints_to_bvh(nan, 20); }, {"NaN"});
  expect_error([] { joints_to_bvh(pm::testing::synthetic_motion(4), 0); }, {"positive fps"});
  expect_error([] { parse_bvh("HIERARCHY\nROOT a\n{\n  OFSET 0 0 0\n}", "x.bvh"); },
               {"x.bvh: line 4", "expected \"OFFSET\"", "OFSET"});
  expect_error([] { parse_bvh("HIERARCHY ROOT a { OFFSET 0 0 0 CHANNELS 1 Wrotation } MOTION", "y.bvh"); },
               {"y.bvh", "channel name", "Wrotation"});
  expect_error([] { parse_bvh("HIERARCHY ROOT a { OFFSET 0 0 0 CHANNELS 1 Xrotation } MOTION Frames: 2 Frame Time: 0.1 5"); },
               {"end of the file"});
}

}  // namespace
}  // namespace pm::data
