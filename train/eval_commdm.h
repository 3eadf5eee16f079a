// `priormdm eval commdm`: evidence that the communication block works (spec §5.7 where it applies).
//
// Prefix completion, on the validation split (mirrors included): each sequence is cut into up to
// `crops` windows of 1 + 80 frames (evenly spaced offsets); the canon frame and the first 20 frames
// of both persons are known, the next 60 (3 s) predicted. Both persons are decoded to joints and
// person 1 placed relative to person 0 through the canon frames, as the original's eval_multi;
// MPJPE over the first 1, 2 and 3 s of the prediction (global 22 joints, root only, the 21
// others), averaged over both persons. Methods on the same windows and seeds:
//   zero_velocity  every predicted frame repeats the last known one;
//   no_block       the two frozen priors alone, each completing its own prefix (canon known);
//   commdm         each prefix-mode ComMDM given (one row per checkpoint, e.g. --max-train runs).
// Differences from eval_multi: canon + 20 known frames (its sampling script's mask; eval_multi uses
// canon + 19), and the validation windows are enumerated rather than 1000 random draws. A block
// trained with `--canon-at-crop` reads each window's own canon frames (data::canon_frames_at), the
// others the sequence's, as the original; MPJPE does not depend on which (they move person 1 of a
// window rigidly, its known frames and its prediction alike).
//
// Text to two persons, per interaction family of the corpus (labels.json): `samples` scenes of
// `frames` frames per family, prompted with the family's captions in turn. Statistics per scene
// (data::interaction_stats): the pelvis distance curve, facing, contact (wrist-to-wrist below
// contact_m at some frame; scored on the families where hands meet: shake_hands, high_five) and
// interpenetration (frames with the pelvises closer than 0.3 m). The corpus's own sequences of the
// family (their first `frames` frames) are the reference. Each statistic's error is the mean over
// families of |generated − corpus| (for the distance curve, the mean over frames of the difference
// of the family's mean curves). Methods: the text ComMDM, and the frozen priors without the block,
// whose persons are placed with the canon frames of random corpus sequences of the family (the
// priors cannot place anyone; without it both would stand on one spot).
// Also for the text block: how well it recovers the corpus's canon frames from noisy ones, by
// noise level (CanonRecoveryRow), and every statistic by family.
// Gates (issue 7): commdm's global MPJPE at 3 s below both baselines; the text block's error below
// the no-block one for every statistic.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data/metrics.h"
#include "nn/commdm.h"
#include "tensor/progress.h"
#include "train/eval_prior.h"

namespace pm::train {

struct ComMdmEvalOptions {
  std::string data;                      // two-person corpus folder (with labels.json for text)
  std::vector<std::string> prefix_models;  // prefix-mode ComMDM checkpoints (the first also runs no_block)
  std::string text_model;                // text-mode ComMDM checkpoint ("" skips the text part)
  std::string clip;                      // the CLIP file, for a text model whose text encoder is CLIP
  int64_t crops = 3;                     // windows per validation sequence
  int64_t prefix = 20, frames = 80;      // known and total frames (after the canon frame) of a window
  int64_t text_frames = 120;
  int64_t samples = 4;                   // text scenes per family
  double contact_m = 0.1;
  int64_t steps = 0;                     // sampling steps (0: the model's default)
  uint64_t seed = 0;
  ProgressFn progress;
};

struct PrefixRow {
  std::string method;
  data::MpjpeWindows mpjpe;
  double seconds = 0;
};

struct InteractionRow {
  std::string method;  // corpus, commdm, no_block
  // Means over families of the family means (the corpus row: the reference itself).
  double distance = 0, facing = 0, contact = 0, overlap = 0;
  // Errors against the corpus (0 for the corpus row).
  double distance_err = 0, facing_err = 0, contact_err = 0, overlap_err = 0;
  // Each family's own means (distance: over the frames; contact: where hands meet, else 0), to see
  // which interactions a method gets wrong.
  struct Family {
    double start_distance = 0, distance = 0, distance_err = 0, facing = 0, contact = 0, overlap = 0;
  };
  std::map<std::string, Family> by_family;
  double seconds = 0;
};

// How well the text block recovers the canon frame (the persons' initial relative pose) at a noise
// level: every corpus sequence of every family, its first caption, both persons noised at step t
// (the full 1000-step process, a fixed noise per sequence), each person in turn the current one
// (with person_roles, its role). Errors are mean absolute errors over the 4 canon numbers in
// their decoded units (× 10 / canon_gain: the 6D rotation's entries, metres), averaged over
// sequences and persons (the first text_frames frames of each). `copy` is the estimator
// x_t / √ᾱ_t, off by 10 √((1 − ᾱ_t) / ᾱ_t) |ε| (about 0.05 at t = 0, 0.36 at t = 20, 1.4 at
// t = 100): a block should beat it, and at small t it can only by reading its own noisy canon.
struct CanonRecoveryRow {
  int64_t t = 0;
  double block_err = 0, copy_err = 0;
  std::map<std::string, double> block_err_by_family;  // the same mean over each family's scenes
};

struct ComMdmEvalResult {
  int64_t windows = 0;
  std::vector<PrefixRow> prefix;  // zero_velocity, no_block, commdm...
  std::vector<std::string> families;
  std::vector<CanonRecoveryRow> canon_recovery;  // text block only; t ascending
  std::vector<InteractionRow> text;  // corpus, commdm, no_block
  std::vector<Gate> gates;
  nlohmann::json to_json() const;
  std::string table() const;
};

ComMdmEvalResult evaluate_commdm(const ComMdmEvalOptions& opt);

}  // namespace pm::train
