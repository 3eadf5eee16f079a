// The motion file: round trips of every field (one and two persons), defaults, atomic writes, and
// errors that say what was expected (wrong shapes, missing datasets, inconsistent lengths).
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>

#include "data/motion_file.h"
#include "data/skeleton.h"
#include "support/expect.h"
#include "support/temp_dir.h"
#include "support/synthetic_motion.h"
#include "tensor/hdf5.h"

namespace pm::data {
namespace {

namespace fs = std::filesystem;
using pm::testing::expect_error;

class MotionFileTest : public testing::TempDirTest {
 protected:
};

bool same(const Tensor& a, const Tensor& b) {
  if (a.shape() != b.shape()) return false;
  for (int64_t i = 0; i < a.numel(); ++i) {
    const float x = a.data()[i], y = b.data()[i];
    if (!(x == y || (std::isnan(x) && std::isnan(y)))) return false;
  }
  return true;
}

// Two samples of T frames: the synthetic walk and a copy shifted by 1 m in x.
MotionFile two_samples(int64_t T) {
  const Tensor a = pm::testing::synthetic_motion(T);
  MotionFile mf;
  mf.joints = Tensor::empty(Shape{2, T, kJoints, 3});
  for (int64_t i = 0; i < a.numel(); ++i) {
    mf.joints.data()[i] = a.data()[i];
    mf.joints.data()[a.numel() + i] = a.data()[i] + (i % 3 == 0 ? 1.0f : 0.0f);
  }
  mf.lengths = {T, T - 5};
  mf.texts = {"a person walks forward", "a person waves"};
  return mf;
}

TEST_F(MotionFileTest, EveryFieldRoundTrips) {
  const int64_t T = 24;
  MotionFile mf = two_samples(T);
  mf.features = Tensor::full(Shape{2, T, kFeatures}, 0.25f);
  mf.fps = 30;
  mf.texts = {"walk", "turn", "sit down"};  // per segment
  mf.segment.assign(T, 0);
  mf.frame_kind.assign(T, kFrameInterval);
  for (int64_t t = 8; t < 16; ++t) mf.segment[t] = 1, mf.frame_kind[t] = t < 12 ? kFrameHandshake : kFrameBlend;
  for (int64_t t = 16; t < T; ++t) mf.segment[t] = 2;
  mf.targets = Tensor::full(Shape{2, T, 1, 3}, NAN);
  mf.targets.data()[3] = 0.5f;
  mf.target_joints = {"left_wrist"};
  write_motion_file(path("m.h5"), mf);

  const MotionFile back = read_motion_file(path("m.h5"));
  EXPECT_TRUE(same(back.joints, mf.joints));
  EXPECT_TRUE(same(back.features, mf.features));
  EXPECT_TRUE(same(back.targets, mf.targets));
  EXPECT_EQ(back.lengths, mf.lengths);
  EXPECT_EQ(back.texts, mf.texts);
  EXPECT_EQ(back.fps, 30);
  EXPECT_EQ(back.frame_kind, mf.frame_kind);
  EXPECT_EQ(back.segment, mf.segment);
  EXPECT_EQ(back.target_joints, mf.target_joints);
  EXPECT_EQ(back.num_samples(), 2);
  EXPECT_EQ(back.num_persons(), 1);
  EXPECT_EQ(back.num_frames(), T);

  // The layout other tools (h5py) see.
  h5::File f = h5::File::open(path("m.h5"));
  EXPECT_EQ(f.dtype("/joints"), "float32");
  EXPECT_EQ(f.dtype("/lengths"), "int64");
  EXPECT_EQ(f.get_attr<std::string>("/", "format"), "priormdm.motion");
  EXPECT_EQ(f.get_attr<int64_t>("/", "version"), 1);
}

TEST_F(MotionFileTest, TwoPersonsAndDefaultLengths) {
  const Tensor a = pm::testing::synthetic_motion(10);
  MotionFile mf;
  mf.joints = Tensor::empty(Shape{1, 2, 10, kJoints, 3});
  for (int64_t i = 0; i < a.numel(); ++i) {
    mf.joints.data()[i] = a.data()[i];
    mf.joints.data()[a.numel() + i] = a.data()[i] + 2.0f;
  }
  mf.texts = {"two people shake hands"};
  write_motion_file(path("two.h5"), mf);
  const MotionFile back = read_motion_file(path("two.h5"));
  EXPECT_TRUE(back.multi_person());
  EXPECT_EQ(back.num_persons(), 2);
  EXPECT_EQ(back.lengths, (std::vector<int64_t>{10}));
  EXPECT_TRUE(same(motion_joints(back, 0, 1), motion_joints(mf, 0, 1)));
  EXPECT_FLOAT_EQ(motion_joints(back, 0, 1).data()[0], a.data()[0] + 2.0f);

  mf.texts.clear();  // captions are optional
  write_motion_file(path("untitled.h5"), mf);
  EXPECT_TRUE(read_motion_file(path("untitled.h5")).texts.empty());
}

TEST_F(MotionFileTest, WritesAtomicallyAndKeepsTheOldFileOnError) {
  MotionFile good = two_samples(12);
  write_motion_file(path("m.h5"), good);
  MotionFile bad = good;
  bad.lengths = {12, 13};
  expect_error([&] { write_motion_file(path("m.h5"), bad); }, {"lengths in [1, 12]", "lengths[1] = 13"});
  EXPECT_EQ(read_motion_file(path("m.h5")).lengths, good.lengths);
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir())) files += e.is_regular_file();
  EXPECT_EQ(files, 1) << "no temporary file may be left behind";
}

TEST_F(MotionFileTest, ValidationErrorsSayExpectedAndGot) {
  MotionFile mf = two_samples(12);
  {
    MotionFile m = mf;
    m.joints = Tensor::zeros(Shape{2, 12, 21, 3});
    expect_error([&] { validate_motion_file(m); }, {"(S, T, 22, 3)", "[2, 12, 21, 3]"});
  }
  {
    MotionFile m = mf;
    m.lengths = {12};
    expect_error([&] { validate_motion_file(m); }, {"expected 2 lengths", "got 1"});
  }
  {
    MotionFile m = mf;
    m.features = Tensor::zeros(Shape{2, 11, kFeatures});
    expect_error([&] { validate_motion_file(m); }, {"features of shape [2, 12, 263]", "got [2, 11, 263]"});
  }
  {
    MotionFile m = mf;
    m.frame_kind.assign(12, 0);
    m.frame_kind[4] = 3;
    expect_error([&] { validate_motion_file(m); }, {"2 (handshake)", "frame_kind[4] = 3"});
  }
  {
    MotionFile m = mf;
    m.texts = {"a", "b", "c"};
    expect_error([&] { validate_motion_file(m); }, {"0, 1 or S = 2", "got 3"});
  }
  {
    MotionFile m = mf;
    m.segment.assign(12, 0);
    m.segment[11] = 2;
    expect_error([&] { validate_motion_file(m); }, {"at least 3 texts", "got 2"});
  }
  {
    MotionFile m = mf;
    m.targets = Tensor::zeros(Shape{2, 12, 1, 3});
    m.target_joints = {"left_hand"};
    expect_error([&] { validate_motion_file(m); }, {"unknown target joint \"left_hand\""});
  }
  {
    MotionFile m = mf;
    m.joints.data()[7] = NAN;
    expect_error([&] { validate_motion_file(m); }, {"NaN"});
  }
}

TEST_F(MotionFileTest, ReadErrorsNameTheFileAndWhatIsMissing) {
  {
    h5::File f = h5::File::create(path("nojoints.h5"));
    f.write_int64("/lengths", {3}, Shape{1});
  }
  expect_error([&] { read_motion_file(path("nojoints.h5")); }, {"nojoints.h5", "missing dataset /joints"});
  {
    h5::File f = h5::File::create(path("nolengths.h5"));
    f.write("/joints", Tensor::zeros(Shape{1, 3, kJoints, 3}));
  }
  expect_error([&] { read_motion_file(path("nolengths.h5")); }, {"missing dataset /lengths"});
  {
    h5::File f = h5::File::create(path("inconsistent.h5"));
    f.write("/joints", Tensor::zeros(Shape{2, 3, kJoints, 3}));
    f.write_int64("/lengths", {3, 3, 3}, Shape{3});
  }
  expect_error([&] { read_motion_file(path("inconsistent.h5")); }, {"inconsistent.h5", "expected 2 lengths", "got 3"});
  {
    h5::File f = h5::File::create(path("ckpt.h5"));
    f.set_attr("/", "format", "priormdm.checkpoint");
  }
  expect_error([&] { read_motion_file(path("ckpt.h5")); }, {"format \"priormdm.motion\"", "priormdm.checkpoint"});
  expect_error([&] { read_motion_file(path("absent.h5")); }, {"absent.h5"});
}

}  // namespace
}  // namespace pm::data
