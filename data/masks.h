// Inpainting masks over the 263-d HumanML3D features by name (spec §6.1, priorMDM's
// get_inpainting_mask): which features of which frames are known (1) and kept from the input.
// Names combine as a union. Not the sampler that applies them (infer/).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/tensor.h"

namespace pm::data {

struct MaskOptions {
  int64_t prefix_length = 20;  // `prefix`: frames [0, prefix_length) known
  double prefix_end = 0.25;    // `in_between`: frames < int(prefix_end · length) known ...
  double suffix_start = 0.75;  // ... and frames >= int(suffix_start · length)
  int64_t length = -1;         // the motion's length for `in_between`; -1 means all `frames`
};

// Every accepted name: the 22 joint names, then root, root_horizontal, lower_body, upper_body,
// prefix, in_between.
std::vector<std::string> valid_mask_names();

// Features (ascending) that a frame-independent name marks known: a joint name gives its ric
// triple [4+3(j−1), 4+3j) (none for pelvis), root {0..3, 193..195}, root_horizontal {0, 1, 2},
// lower_body HML_LOWER_BODY_MASK, upper_body its complement. prefix and in_between mark every
// feature (of some frames). Throws, listing the valid names, for anything else.
std::vector<int> mask_feature_indices(std::string_view name);

// The ric features of one joint by name (the joint-name case of mask_feature_indices).
std::vector<int> joint_feature_indices(std::string_view joint_name);

// (T, 263) floats, 1 = known: the union (element-wise max) of every name's mask. An empty list
// gives all zeros.
Tensor inpainting_mask(const std::vector<std::string>& names, int64_t frames, const MaskOptions& opt = {});

// (B, T, 263): row b is inpainting_mask(names, frames) with opt.length = lengths[b] (B = lengths'
// size), for batches of motions of different lengths.
Tensor inpainting_mask_batch(const std::vector<std::string>& names, const std::vector<int64_t>& lengths, int64_t frames,
                             MaskOptions opt = {});

// Splits "left_wrist, root_horizontal" at commas, trimming spaces; each name must be valid.
std::vector<std::string> parse_mask_names(std::string_view comma_separated);

}  // namespace pm::data
