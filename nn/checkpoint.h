// Checkpoints: a model's state dict, its config, and optionally the optimizer state, in one HDF5
// file; the one strict loader every model uses. Not here: mapping keys onto modules (each model
// lists its own parameters) or validating what the config's fields mean (the model constructors do).
//
// File layout (h5py-readable, so a PyTorch converter can write it):
//   /state_dict/<pytorch key>   float32 dataset per key, shape as in PyTorch; keys keep their dots
//                               ("seqTransEncoder.layers.0.self_attn.in_proj_weight" is one name,
//                               not nested groups).
//   / attribute "config"        JSON object as a UTF-8 string: the keys of MDM's args.json plus
//                               heads, ff_size, dropout, activation, njoints, nfeats, data_rep,
//                               cond_mode, clip_dim.
//   /optimizer/<name>           optional, float32 datasets (e.g. Adam moments), same naming rule.
//   / attribute "step"          optional int64 training step.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "tensor/shape.h"
#include "tensor/tensor.h"

namespace pm::nn {

struct Checkpoint {
  // Vectors of (key, tensor) rather than maps: the caller's order (PyTorch's parameter order) is what
  // gets written. HDF5 lists names alphabetically, so a loaded checkpoint comes back sorted by key.
  std::vector<std::pair<std::string, Tensor>> state_dict;
  nlohmann::json config = nlohmann::json::object();
  std::vector<std::pair<std::string, Tensor>> optimizer;  // empty: no /optimizer group is written
  int64_t step = -1;                                      // -1: no step attribute is written
  int deflate = 0;  // writing only: 1..9 stores the float datasets deflate-compressed (0: plain)
};

// Atomic: writes `path + ".tmp.<pid>"` beside `path`, flushes, fsyncs, then renames it over `path`.
// On any failure the temporary file is removed, an existing `path` is left untouched, and a
// pm::Error says what failed. Keys must be non-empty, without '/', and unique.
void save_checkpoint(const std::string& path, const Checkpoint& ckpt);

// Reads everything. Throws when the file is not a readable checkpoint: no /state_dict group, a
// non-float dataset, a missing config, or a config that is not a JSON object (quoting the parser).
Checkpoint load_checkpoint(const std::string& path);

// Strict comparison against the parameters a model expects. Collects every missing key, unexpected
// key and shape mismatch into one pm::Error (each list capped at 20 with "and N more"); `path` only
// labels the message. `optional_keys` are keys of `expected` that the checkpoint may lack (the `pe`
// buffers, which newer MDM checkpoints drop); when present they must still have the expected shape.
void check_state_dict(const std::vector<std::pair<std::string, Shape>>& expected, const Checkpoint& ckpt,
                      const std::string& path, const std::vector<std::string>& optional_keys = {});

}  // namespace pm::nn
