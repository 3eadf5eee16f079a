// Inpainting masks by name: the feature sets of spec §6.1, unions, the frame masks and the errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <string>
#include <vector>

#include "data/masks.h"
#include "data/skeleton.h"
#include "tensor/check.h"
#include "support/expect.h"

namespace pm::data {
namespace {

std::vector<int> range(int begin, int end) {
  std::vector<int> r;
  for (int k = begin; k < end; ++k) r.push_back(k);
  return r;
}

// The features set on frame t of a (T, 263) mask.
std::vector<int> known(const Tensor& mask, int64_t t) {
  std::vector<int> r;
  for (int k = 0; k < kFeatures; ++k) {
    const float v = mask.data()[t * kFeatures + k];
    EXPECT_TRUE(v == 0.0f || v == 1.0f) << v;
    if (v == 1.0f) r.push_back(k);
  }
  return r;
}

TEST(Masks, JointNamesGiveTheirRicTriple) {
  // The spec's examples (0-based, inclusive): left_wrist is joint 20, so 4 + 3·19 = 61 to 63.
  EXPECT_EQ(joint_feature_indices("left_wrist"), (std::vector<int>{61, 62, 63}));
  EXPECT_EQ(joint_feature_indices("right_wrist"), (std::vector<int>{64, 65, 66}));
  EXPECT_EQ(joint_feature_indices("left_foot"), (std::vector<int>{31, 32, 33}));
  EXPECT_EQ(joint_feature_indices("right_foot"), (std::vector<int>{34, 35, 36}));
  EXPECT_EQ(joint_feature_indices("head"), (std::vector<int>{46, 47, 48}));
  EXPECT_TRUE(joint_feature_indices("pelvis").empty());  // ric has no root entry
  const Tensor m = inpainting_mask({"pelvis"}, 5);
  for (int64_t t = 0; t < 5; ++t) EXPECT_TRUE(known(m, t).empty());
  const Tensor w = inpainting_mask({"left_wrist"}, 7);
  ASSERT_EQ(w.shape(), (Shape{7, kFeatures}));
  for (int64_t t = 0; t < 7; ++t) EXPECT_EQ(known(w, t), (std::vector<int>{61, 62, 63}));
}

TEST(Masks, RootSets) {
  EXPECT_EQ(mask_feature_indices("root"), (std::vector<int>{0, 1, 2, 3, 193, 194, 195}));
  EXPECT_EQ(mask_feature_indices("root_horizontal"), (std::vector<int>{0, 1, 2}));
}

TEST(Masks, LowerAndUpperBodyAreComplementary) {
  const std::vector<int> lower = mask_feature_indices("lower_body");
  const std::vector<int> upper = mask_feature_indices("upper_body");
  EXPECT_EQ(lower.size() + upper.size(), size_t(kFeatures));
  std::vector<int> both = lower;
  both.insert(both.end(), upper.begin(), upper.end());
  std::sort(both.begin(), both.end());
  EXPECT_EQ(both, range(0, kFeatures));
  // 4 root + 8 joints × (3 ric + 6 rot) + 9 joints × 3 vel + 4 contacts.
  EXPECT_EQ(lower.size(), size_t(4 + 8 * 9 + 9 * 3 + 4));
  auto has = [&](int k) { return std::binary_search(lower.begin(), lower.end(), k); };
  for (int k = 0; k < 4; ++k) EXPECT_TRUE(has(k));
  for (int k = feat::kContact; k < kFeatures; ++k) EXPECT_TRUE(has(k));
  EXPECT_TRUE(has(feat::ric(kLeftKnee)) && has(feat::rot(kRightFoot) + 5) && has(feat::vel(kPelvis)));
  EXPECT_FALSE(has(feat::ric(kSpine1)) || has(feat::rot(kLeftWrist)) || has(feat::vel(kHead) + 2));
  EXPECT_FALSE(has(61));  // left wrist ric
}

TEST(Masks, UnionOfNames) {
  const Tensor m = inpainting_mask(parse_mask_names("left_wrist, root_horizontal"), 4);
  EXPECT_EQ(known(m, 2), (std::vector<int>{0, 1, 2, 61, 62, 63}));
  // Overlapping names: the union stays 0/1.
  const Tensor r = inpainting_mask({"root", "root_horizontal", "root"}, 2);
  EXPECT_EQ(known(r, 1), (std::vector<int>{0, 1, 2, 3, 193, 194, 195}));
  const Tensor all = inpainting_mask({"upper_body", "lower_body"}, 3);
  EXPECT_EQ(known(all, 0), range(0, kFeatures));
  EXPECT_TRUE(known(inpainting_mask({}, 3), 1).empty());
}

TEST(Masks, PrefixAndInBetweenFrames) {
  const Tensor p = inpainting_mask({"prefix"}, 30);
  for (int64_t t = 0; t < 30; ++t) EXPECT_EQ(known(p, t).size(), size_t(t < 20 ? kFeatures : 0)) << t;
  MaskOptions short_prefix;
  short_prefix.prefix_length = 5;
  const Tensor q = inpainting_mask({"prefix"}, 8, short_prefix);
  EXPECT_EQ(known(q, 4).size(), size_t(kFeatures));
  EXPECT_TRUE(known(q, 5).empty());
  EXPECT_EQ(known(inpainting_mask({"prefix"}, 10), 9).size(), size_t(kFeatures));  // shorter than 20

  // 30 frames: known where t < int(0.25·30) = 7 or t >= int(0.75·30) = 22.
  const Tensor b = inpainting_mask({"in_between"}, 30);
  for (int64_t t = 0; t < 30; ++t) EXPECT_EQ(known(b, t).size(), size_t(t < 7 || t >= 22 ? kFeatures : 0)) << t;
  // A motion of length 20 padded to 30 frames: t < 5 or t >= 15 (the padding counts as known).
  MaskOptions len20;
  len20.length = 20;
  const Tensor c = inpainting_mask({"in_between"}, 30, len20);
  for (int64_t t = 0; t < 30; ++t) EXPECT_EQ(known(c, t).size(), size_t(t < 5 || t >= 15 ? kFeatures : 0)) << t;
  // Combined with a joint: the middle frames keep the wrist only.
  const Tensor d = inpainting_mask({"in_between", "left_wrist"}, 30);
  EXPECT_EQ(known(d, 10), (std::vector<int>{61, 62, 63}));
  EXPECT_EQ(known(d, 25).size(), size_t(kFeatures));
}

TEST(Masks, UnknownNameListsTheValidOnes) {
  const std::string msg = testing::error_of([] { inpainting_mask({"left_wrist", "left_hand"}, 10); });
  EXPECT_TRUE(testing::contains(msg, "unknown name 'left_hand'")) << msg;
  for (const std::string& n : valid_mask_names()) EXPECT_TRUE(testing::contains(msg, n)) << n;
  testing::expect_error([] { parse_mask_names("root,,prefix"); }, {"empty entry", "root,,prefix", "in_between"});
  testing::expect_error([] { parse_mask_names("Root"); }, {"'Root'"});  // names are case-sensitive
  EXPECT_EQ(parse_mask_names("prefix"), (std::vector<std::string>{"prefix"}));
  EXPECT_EQ(valid_mask_names().size(), size_t(kJoints + 6));
  MaskOptions too_long;
  too_long.length = 40;
  testing::expect_error([&] { inpainting_mask({"in_between"}, 30, too_long); }, {"at most 30", "got 40"});
}

}  // namespace
}  // namespace pm::data
