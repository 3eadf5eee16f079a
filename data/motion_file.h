// The motion file: what every sampler writes and every exporter (BVH, NPY, HTML) reads. One HDF5
// file per run, through pm::h5. Not here: how motions are made, or how they are drawn.
//
// Letters: S samples, P persons, T frames (the longest sample; shorter ones are padded), K target
// joints.
//
// On-disk layout (format "priormdm.motion", version 1):
//   /joints      float32 (S, T, 22, 3), or (S, P, T, 22, 3) for P persons. Metres, y up, the
//                skeleton's joint order (data/skeleton.h). Required; finite values only.
//   /features    float32 (S, T, 263) or (S, P, T, 263): un-normalised HumanML3D features. Optional.
//   /lengths     int64 (S): valid frames per sample, 1..T (frames past it are padding). Required.
//   /frame_kind  int64 (T): per frame, what produced it (FrameKind below). Optional; shared by
//                every sample, since DoubleTake lays all repetitions out alike.
//   /segment     int64 (T): per frame, the index of the prompt (into `texts`) it was generated from.
//                Optional; present for long (multi-prompt) motions.
//   /targets     float32 (S, T, K, 3): control targets in world metres, NaN where a joint has no
//                target in that frame. Optional; its attribute `joints` names the K joints
//                (skeleton names, e.g. "left_wrist").
//   /canon       float32 (S, P, 4): each person's canon numbers (spec §5.3: the initial pose
//                relative to the scene, the model-space values c0..c3 of its frame 0). Optional;
//                multi-person files only. Two-person samplers write it, prefix completion reads it.
//   attributes on "/": `format` = "priormdm.motion", `version` = 1, `fps` (double),
//                `texts` (string list): one caption per sample (S entries), one shared caption
//                (1), none (0), or, with /segment, one prompt per segment (> max segment).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "tensor/tensor.h"

namespace pm::data {

// The per-frame codes of /frame_kind, as the original videos colour them.
enum FrameKind : int64_t {
  kFrameInterval = 0,   // generated inside one prompt's interval (orange)
  kFrameBlend = 1,      // DoubleTake's blended transition (blue)
  kFrameHandshake = 2,  // the handshake shared by two neighbouring intervals (purple)
};

constexpr const char* kMotionFormat = "priormdm.motion";
constexpr int64_t kMotionFormatVersion = 1;

struct MotionFile {
  Tensor joints;    // (S, T, 22, 3) or (S, P, T, 22, 3), metres, y up
  Tensor features;  // (S, T, 263) or (S, P, T, 263); optional (undefined when absent)
  std::vector<int64_t> lengths;  // (S); empty means "all T" when writing
  std::vector<std::string> texts;
  double fps = 20;
  std::vector<int64_t> frame_kind;  // (T) FrameKind codes; optional
  std::vector<int64_t> segment;     // (T) prompt index per frame; optional
  Tensor targets;                   // (S, T, K, 3), NaN = no target; optional
  std::vector<std::string> target_joints;  // (K) skeleton joint names
  Tensor canon;                     // (S, P, 4) canon numbers; optional, multi-person only

  // Shape helpers; valid after validate_motion_file.
  bool multi_person() const { return joints.defined() && joints.ndim() == 5; }
  int64_t num_samples() const { return joints.size(0); }
  int64_t num_persons() const { return multi_person() ? joints.size(1) : 1; }
  int64_t num_frames() const { return joints.size(multi_person() ? 2 : 1); }
  // The length of sample s (T when `lengths` is empty).
  int64_t length(int64_t s) const;
};

// Throws a pm::Error naming `what` (a path or "motion") and what was expected versus found:
// wrong ranks or dims, non-finite joints, lengths out of 1..T, unknown frame kinds, texts that
// fit neither per-sample nor per-segment use, unknown target joint names.
void validate_motion_file(const MotionFile& mf, const std::string& what = "motion");

// Validates, then writes atomically: a temporary file beside `path`, renamed over it once complete,
// so a reader never sees half a file. Empty `lengths` are written as T for every sample.
void write_motion_file(const std::string& path, const MotionFile& mf);

// Reads and validates. Missing /joints or /lengths, or a file of another format, is an error.
MotionFile read_motion_file(const std::string& path);

// The joints of sample s, person p: (T, 22, 3), a copy.
Tensor motion_joints(const MotionFile& mf, int64_t s, int64_t p = 0);

}  // namespace pm::data
