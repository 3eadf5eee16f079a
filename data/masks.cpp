// Inpainting masks by name (spec §6.1). The per-feature sets follow humanml_utils.py: HML_ROOT_MASK,
// HML_ROOT_HORIZONTAL_MASK, HML_LOWER_BODY_MASK and its complement, and get_joints_mask (a joint's
// ric position only, so pelvis, which has no ric entry, marks nothing).
#include "data/masks.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>

#include "data/skeleton.h"
#include "tensor/check.h"

namespace pm::data {
namespace {

constexpr std::array<std::string_view, 6> kSpecialNames = {"root",       "root_horizontal", "lower_body",
                                                           "upper_body", "prefix",          "in_between"};

std::string valid_list() {
  std::string s;
  for (const std::string& n : valid_mask_names()) {
    if (!s.empty()) s += ", ";
    s += n;
  }
  return s;
}

// HML_LOWER_BODY_MASK as a boolean row.
std::array<bool, kFeatures> lower_body_row() {
  std::array<bool, kFeatures> row{};
  std::array<bool, kJoints> lower{};
  for (int j : kLowerBody) lower[j] = true;
  for (int k = feat::kRootRotVel; k < feat::kRic; ++k) row[k] = true;
  for (int j = 1; j < kJoints; ++j)
    if (lower[j]) {
      for (int c = 0; c < 3; ++c) row[feat::ric(j) + c] = true;
      for (int c = 0; c < 6; ++c) row[feat::rot(j) + c] = true;
    }
  for (int j = 0; j < kJoints; ++j)
    if (lower[j])
      for (int c = 0; c < 3; ++c) row[feat::vel(j) + c] = true;
  for (int k = feat::kContact; k < kFeatures; ++k) row[k] = true;
  return row;
}

std::vector<int> indices_of(const std::array<bool, kFeatures>& row, bool value) {
  std::vector<int> out;
  for (int k = 0; k < kFeatures; ++k)
    if (row[k] == value) out.push_back(k);
  return out;
}

}  // namespace

std::vector<std::string> valid_mask_names() {
  std::vector<std::string> names(kJointNames.begin(), kJointNames.end());
  names.insert(names.end(), kSpecialNames.begin(), kSpecialNames.end());
  return names;
}

std::vector<int> joint_feature_indices(std::string_view joint_name) {
  const int j = joint_index(joint_name);
  PM_CHECK(j >= 0, "joint_feature_indices: expected one of the joint names ",
           [] {
             std::string s;
             for (std::string_view n : kJointNames) {
               if (!s.empty()) s += ", ";
               s += n;
             }
             return s;
           }(),
           "; got '", joint_name, "'");
  if (j == kPelvis) return {};
  return {feat::ric(j), feat::ric(j) + 1, feat::ric(j) + 2};
}

std::vector<int> mask_feature_indices(std::string_view name) {
  if (joint_index(name) >= 0) return joint_feature_indices(name);
  if (name == "root") return {0, 1, 2, 3, feat::vel(0), feat::vel(0) + 1, feat::vel(0) + 2};
  if (name == "root_horizontal") return {0, 1, 2};
  if (name == "lower_body") return indices_of(lower_body_row(), true);
  if (name == "upper_body") return indices_of(lower_body_row(), false);
  if (name == "prefix" || name == "in_between") {
    std::vector<int> all(kFeatures);
    for (int k = 0; k < kFeatures; ++k) all[k] = k;
    return all;
  }
  PM_CHECK(false, "inpainting mask: unknown name '", name, "'; expected one of: ", valid_list());
  return {};
}

Tensor inpainting_mask(const std::vector<std::string>& names, int64_t frames, const MaskOptions& opt) {
  PM_CHECK(frames >= 0, "inpainting_mask: expected a non-negative number of frames, got ", frames);
  PM_CHECK(opt.prefix_length >= 0, "inpainting_mask: expected a non-negative prefix_length, got ", opt.prefix_length);
  const int64_t length = opt.length < 0 ? frames : opt.length;
  PM_CHECK(length <= frames, "inpainting_mask: expected a length of at most ", frames, " frames, got ", length);
  PM_CHECK(opt.prefix_end >= 0 && opt.prefix_end <= 1 && opt.suffix_start >= 0 && opt.suffix_start <= 1,
           "inpainting_mask: expected prefix_end and suffix_start in [0, 1], got ", opt.prefix_end, " and ",
           opt.suffix_start);
  Tensor mask = Tensor::zeros(Shape{frames, kFeatures});  // (T, F)
  float* m = mask.data();
  auto set_frames = [&](int64_t begin, int64_t end) {
    begin = std::clamp<int64_t>(begin, 0, frames);
    end = std::clamp<int64_t>(end, 0, frames);
    std::fill(m + begin * kFeatures, m + std::max(begin, end) * kFeatures, 1.0f);
  };
  for (const std::string& name : names) {
    if (name == "prefix") {
      set_frames(0, opt.prefix_length);
    } else if (name == "in_between") {
      // int(p · len) truncates toward zero, as Python's int() does for these non-negative values.
      set_frames(0, static_cast<int64_t>(opt.prefix_end * length));
      set_frames(static_cast<int64_t>(opt.suffix_start * length), frames);
    } else {
      const std::vector<int> features = mask_feature_indices(name);
      for (int64_t t = 0; t < frames; ++t)
        for (int k : features) m[t * kFeatures + k] = 1.0f;
    }
  }
  return mask;
}

Tensor inpainting_mask_batch(const std::vector<std::string>& names, const std::vector<int64_t>& lengths, int64_t frames,
                             MaskOptions opt) {
  const int64_t B = static_cast<int64_t>(lengths.size()), n = frames * kFeatures;
  Tensor out = Tensor::empty(Shape{B, frames, kFeatures});
  for (int64_t b = 0; b < B; ++b) {
    opt.length = lengths[b];
    const Tensor row = inpainting_mask(names, frames, opt);
    std::copy(row.data(), row.data() + n, out.data() + b * n);
  }
  return out;
}

std::vector<std::string> parse_mask_names(std::string_view list) {
  std::vector<std::string> names;
  size_t start = 0;
  while (start <= list.size()) {
    size_t end = list.find(',', start);
    if (end == std::string_view::npos) end = list.size();
    std::string_view item = list.substr(start, end - start);
    while (!item.empty() && std::isspace(static_cast<unsigned char>(item.front()))) item.remove_prefix(1);
    while (!item.empty() && std::isspace(static_cast<unsigned char>(item.back()))) item.remove_suffix(1);
    PM_CHECK(!item.empty(), "parse_mask_names: expected comma-separated names, got an empty entry in '", list,
             "'; valid names: ", valid_list());
    mask_feature_indices(item);  // throws for an unknown name, listing the valid ones
    names.emplace_back(item);
    start = end + 1;
  }
  return names;
}

}  // namespace pm::data
