// MDM's editing by inpainting (spec §2.4, variant 1): keep part of an input motion and let the
// prior generate the rest. Modes: in_between (keep the first 25 % and the last 25 %), upper_body
// (keep the lower body, generate the upper), prefix (keep the first frames, complete the rest), or
// any mask names (data/masks.h). Optional text conditions the generated part.
#pragma once

#include <string>
#include <vector>

#include "data/masks.h"
#include "data/motion_file.h"
#include "nn/mdm.h"
#include "tensor/progress.h"

namespace pm::infer {

struct EditOptions {
  std::string mode = "in_between";  // in_between, upper_body, prefix, or comma-separated mask names
  data::MaskOptions mask;           // prefix length, in-between fractions
  std::string text;                 // "" edits unconditionally
  float guidance = 2.5f;
  int64_t steps = 0;                // respaced steps; 0: the full process
  int64_t samples = 1;              // per input motion
  uint64_t seed = 0;
  ProgressFn progress;
};

// The mask names a mode stands for (upper_body keeps lower_body).
std::vector<std::string> edit_mask_names(const std::string& mode);

// Edits every motion of `input` (which needs /features, un-normalised). Returns the edited motions
// (samples per input), with the kept frames and features equal to the input's.
data::MotionFile edit(const nn::Mdm& model, const data::MotionFile& input, const EditOptions& opt);

}  // namespace pm::infer
