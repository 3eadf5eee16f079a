// The action families of the procedural corpus: which motions exist, their continuous parameters,
// and the generator that turns (seed, clip index) into joints plus a label. Single-person families
// are chosen round-robin by clip index (so any 22 consecutive clips cover all of them); parameters
// are drawn from the clip's own random stream. Not here: captions (captions.h) or files (corpus.h).
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "tensor/tensor.h"

namespace pm::data::synth {

// What a clip shows, for captions, labels.json and the action classifier. Words hold categorical
// parameters (side: left/right, direction, ...); numbers hold continuous ones in SI units.
struct MotionLabel {
  std::string family;
  std::vector<std::pair<std::string, std::string>> words;
  std::vector<std::pair<std::string, double>> numbers;
  std::string overlay;       // an arm action combined with a locomotion ("" when none)
  std::string overlay_side;  // "left", "right" or "both"

  std::string word(const std::string& key, const std::string& fallback = "") const;
  double number(const std::string& key, double fallback = 0) const;
};

// The label of the left/right mirror of a clip: "left" and "right" swapped in every word.
MotionLabel mirror_label(const MotionLabel& label);

struct SynthClip {
  Tensor joints;  // (T, 22, 3), metres, y up, on the floor, starting at the origin facing +Z
  MotionLabel label;
};

// The single-person families, in round-robin order.
const std::vector<std::string>& family_names();
// Clip `index` of the corpus with `seed`. Lengths are 40..196 frames at 20 fps.
SynthClip generate_clip(uint64_t seed, int64_t index);
// Clip `index` forced to `family` (tests, previews). Throws for an unknown family.
SynthClip generate_family_clip(const std::string& family, uint64_t seed, int64_t index);

// A walk, jog or run that does not start or end at rest, for the two-action clips that join two
// locomotions in motion (sequential.h). With both false the clip is generate_family_clip's. The
// speed, length and curve are drawn as there either way (a clip that keeps going draws no stopping
// time, so its later draws, such as the first foot or an arm overlay, may differ).
struct LocomotionOptions {
  bool start_moving = false;  // at full speed from frame 0, the gait two strides under way
  bool keep_going = false;    // never stops: still moving on the last frame
};
// Throws for a family other than walk, jog and run with either option set.
SynthClip generate_family_clip(const std::string& family, uint64_t seed, int64_t index, const LocomotionOptions& loco);

// A quick change between standing and sitting, held only kSeatedChangeHold frames at rest at each
// end, the move itself kSeatedChangeSeconds long (faster than a sit_down clip's 1.2 to 2.2 s): the
// transition that lets a seated action lead into a standing one, or a standing one into stand_up
// (sequential.h's seated between clips). (T, 22, 3) from the origin facing +Z, as a clip's joints;
// sitting down unless `stand_up`. Its own stream (seed, index).
constexpr float kSeatedChangeSeconds[2] = {0.9f, 1.3f};
constexpr int kSeatedChangeHold = 2;
Tensor seated_change(uint64_t seed, int64_t index, bool stand_up);

// Two-person interactions: both persons in one world frame, same length (80..196 frames).
const std::vector<std::string>& interaction_names();
struct SynthPair {
  Tensor joints[2];  // (T, 22, 3) each, in the shared world frame
  MotionLabel label;
};
SynthPair generate_pair(uint64_t seed, int64_t index);

}  // namespace pm::data::synth
