// `priormdm dataset synth`: writes the procedural corpus as a HumanML3D-layout folder (spec §3.5),
// or with two_person the 3DPW-converted layout ComMDM reads (spec §5.3). The same options give the
// same files byte for byte on any machine and for any thread count.
//
// Single person (DIR/):
//   new_joints/<id>.npy (T, 22, 3)   new_joint_vecs/<id>.npy (T-1, 263)   texts/<id>.txt (3 lines,
//   `caption#tokens#0.0#0.0`)   Mean.npy, Std.npy (train split, mirrors included)   train.txt,
//   val.txt, test.txt, train_val.txt, all.txt (ids, mirrors included in every split as in
//   HumanML3D)   families.txt (`<id> <family>` per line)   labels.json (id -> family, split,
//   frames, parameters, arm overlay; mirrors map to their swapped parameters). Sequential clips
//   (train only) have the family `<first>+<second>` and their two labels and switch frame.
//   Ids are 6-digit (000000...), mirrors M000000... (joints mirrored, left/right swapped in text).
// Two person (DIR/), splits train, validation, test:
//   new_joint_vecs/<split>/<seq>_p{0,1}.npy and _p{0,1}_M.npy; new_joints/<split>/ likewise;
//   canon_data/<split>/<same names>.npy: 9 floats = 6D rotation (first two rows of R, pytorch3d)
//   + translation, such that p1 <- (R0 R1^T) p1 + (t1 - t0) on recover_from_ric outputs places
//   person 1 relative to person 0 (the world frame is person 0's initial facing frame, origin at
//   the pair's midpoint, so R0 is the identity); text/<split>/<seq>_p0.txt: 5 plain captions (the
//   test split is annotated too); labels.json; Mean.npy/Std.npy of the train features.
#pragma once

#include <cstdint>
#include <functional>
#include <string>

namespace pm::data::synth {

struct SynthOptions {
  std::string out;           // output folder (created; existing files are overwritten)
  uint64_t seed = 0;
  int64_t clips = 5000;      // single-person clips (before mirroring)
  // Two-action clips (sequential.h) added to the train split, ids S000000... (mirrors MS000000...).
  // Mean/Std stay those of the single train clips, so every other file is the same with or without.
  int64_t sequential = 0;
  // With sequential clips: each also gets two sub-clip captions (HumanML3D's "#from#to" lines), its
  // first action with the cross-fade and the start of the second, and the end of the first with the
  // cross-fade and the second, each under its own action's caption only. The clip's files are
  // otherwise the same.
  bool transitions = false;
  // Of the sequential clips, this many are locomotions joined in motion (generate_moving_join_clip),
  // ids after the others' (S<sequential − moving_joins>...); 0 keeps every clip as before.
  int64_t moving_joins = 0;
  // Between clips (sequential.h: an action between the end of another and the start of a third,
  // captioned as that action), added to the train split after the sequential clips, ids B000000...
  // (mirrors MB000000...). Every other file but the lists and labels is the same with or without.
  int64_t between = 0;
  // Seated between clips (sequential.h: sit_down or stand_up between two standing actions, or an
  // action next to a seated neighbour, the change of posture in the transition frames), after the
  // between clips, ids G000000... (mirrors MG000000...), labelled and captioned as between clips.
  // Every other file is kept, as with `between`.
  int64_t seated = 0;
  bool two_person = false;
  int64_t train_pairs = 14, val_pairs = 4, test_pairs = 4;
  int threads = 0;           // 0: the current OpenMP setting
  bool mirrors = true;
};

// Progress: called on the calling thread with (done, total) after each batch of clips.
using ProgressFn = std::function<void(int64_t done, int64_t total)>;

// Writes the corpus. Throws pm::Error on bad options or I/O failures.
void synthesize_corpus(const SynthOptions& opt, const ProgressFn& progress = {});

}  // namespace pm::data::synth
