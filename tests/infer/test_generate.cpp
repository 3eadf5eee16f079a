// Text to motion end to end with a tiny prior trained for a few steps: shapes, lengths, texts,
// determinism, unknown words, and clear errors for bad requests.
#include <gtest/gtest.h>

#include <filesystem>
#include <unistd.h>

#include "infer/edit.h"
#include "infer/generate.h"
#include "support/expect.h"
#include "support/tiny_prior.h"

namespace pm {
namespace {

namespace fs = std::filesystem;

class Generate : public testing::TinyPriorSuite {};

TEST_F(Generate, WritesJointsFeaturesLengthsAndTexts) {
  infer::GenerateOptions o;
  o.texts = {"a person walks", "someone jumps around"};
  o.frames = {30, 12};
  o.samples = 2;
  o.steps = 10;
  int64_t last = 0;
  o.progress = [&](int64_t done, int64_t total, const std::string&) {
    EXPECT_EQ(total, 10);
    last = done;
  };
  data::MotionFile mf = infer::generate(*model_, o);
  EXPECT_EQ(last, 10);
  EXPECT_EQ(mf.joints.shape(), (Shape{4, 30, 22, 3}));
  EXPECT_EQ(mf.features.shape(), (Shape{4, 30, 263}));
  EXPECT_EQ(mf.lengths, (std::vector<int64_t>{30, 30, 12, 12}));
  EXPECT_EQ(mf.texts[2], "someone jumps around");
  for (int64_t i = 0; i < mf.joints.numel(); ++i) ASSERT_TRUE(std::isfinite(mf.joints.data()[i]));
  // The same seed gives the same motion; another seed another one.
  EXPECT_EQ(infer::generate(*model_, o).joints.to_vector(), mf.joints.to_vector());
  o.seed = 1;
  EXPECT_NE(infer::generate(*model_, o).joints.to_vector(), mf.joints.to_vector());
}

TEST_F(Generate, ReportsUnknownWordsAndRejectsBadRequests) {
  infer::GenerateOptions o;
  o.texts = {"a person moonwalks"};
  o.frames = {20};
  o.steps = 2;
  std::vector<std::string> unknown;
  infer::generate(*model_, o, &unknown);
  EXPECT_EQ(unknown, (std::vector<std::string>{"moonwalks"}));
  o.texts = {"  "};
  testing::expect_error([&] { infer::generate(*model_, o); }, {"empty"});
  o.texts = {"a person walks"};
  o.frames = {197};
  testing::expect_error([&] { infer::generate(*model_, o); }, {"197 frames", "[1, 196]"});
  o.frames = {0};
  testing::expect_error([&] { infer::generate(*model_, o); }, {"0 frames"});
  o.frames = {20, 20};
  testing::expect_error([&] { infer::generate(*model_, o); }, {"one length or one per prompt"});
}

TEST_F(Generate, EditKeepsTheKeptPartExactly) {
  infer::GenerateOptions g;
  g.texts = {"a person walks"};
  g.frames = {40};
  g.steps = 5;
  data::MotionFile src = infer::generate(*model_, g);
  for (const char* mode : {"in_between", "prefix", "upper_body"}) {
    infer::EditOptions o;
    o.mode = mode;
    o.steps = 5;
    o.samples = 2;
    o.text = mode == std::string("prefix") ? "someone runs" : "";
    data::MotionFile out = infer::edit(*model_, src, o);
    ASSERT_EQ(out.features.shape(), (Shape{2, 40, 263})) << mode;
    const Tensor keep = data::inpainting_mask(infer::edit_mask_names(mode), 40);
    int64_t kept = 0, changed = 0;
    for (int64_t s = 0; s < 2; ++s)
      for (int64_t i = 0; i < 40 * 263; ++i) {
        const float a = out.features.data()[s * 40 * 263 + i], b = src.features.data()[i];
        if (keep.data()[i] == 1.0f) {
          // Kept features go through normalise, x̂0 replacement and denormalise: float rounding only.
          ASSERT_NEAR(a, b, 1e-4 * (1 + std::abs(b))) << mode << " " << i;
          ++kept;
        } else {
          changed += std::abs(a - b) > 1e-3;
        }
      }
    EXPECT_GT(kept, 0) << mode;
    EXPECT_GT(changed, 0) << mode;
  }
  infer::EditOptions bad;
  bad.mode = "left_elbow,tail";
  testing::expect_error([&] { infer::edit(*model_, src, bad); }, {"tail", "left_wrist"});
  data::MotionFile no_features = src;
  no_features.features = Tensor();
  testing::expect_error([&] { infer::edit(*model_, no_features, {}); }, {"/features"});
}

}  // namespace
}  // namespace pm
