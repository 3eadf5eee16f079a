// Training the ComMDM communication block on a few two-person sequences (spec §5.5): both persons
// noised with the same t and independent noise, a random person "current" (the reader's draw),
// the masked x0-MSE of the current person over all 1+T frames (the canon frame's target is zero
// beyond its 4 values), AdamW on the block's parameters only; the prior stays frozen and, unless
// prior_dropout, in eval mode (nn/commdm.h says why).
//   text mode   the caption conditions both persons; condition dropout at the prior's cond_mask_prob.
//   prefix mode unconditional (cond_mask_prob 1, as the original hard-codes), and the first
//               1 + prefix frames (canon + 20) of both persons are noise-filtered: only scaled by √ᾱ_t.
// Checkpoints (the whole ComMDM: prior and block, as the original saves) every save_every steps,
// atomically, with the optimizer state; resume is exact, as in train_prior.h.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "infer/diffusion.h"
#include "nn/commdm.h"
#include "tensor/progress.h"
#include "train/train_prior.h"

namespace pm::train {

struct ComMdmTrainOptions {
  std::string prior;  // single-person prior checkpoint (a fresh run)
  std::string clip;   // the CLIP file, for text mode on a prior whose text encoder is CLIP
  std::string data;   // two-person corpus folder (new_joint_vecs/<split>, canon_data, text)
  std::string splits = "train";  // comma-separated
  std::string mode = "text";     // text or prefix
  std::string out;    // checkpoint to write; the loss log goes to out + ".loss.csv"
  bool resume = false;
  nn::ComMdmConfig block;  // split, func, layers, heads, ff_size, prior_dropout (prior: from the file)
  // The frozen prior's linear layers (everything before the block, which records no graph):
  // "fp32" (exact, the default) or "bf16" (packed bf16 weights, fp32 accumulation, as
  // --precision bf16 sampling; AVX512-BF16 only).
  std::string prior_precision = "fp32";
  // The block's (and output_process's) linear layers in training, as train prior's --precision:
  // "fp32" (exact) or "bf16" (their products on AVX512-BF16, master weights and AdamW fp32).
  std::string precision = "fp32";
  int64_t max_train = 0;   // use only the first N sequences (0: all)
  // Fresh text-mode runs: block_words from the training captions' words (nn::ComMdmConfig).
  bool block_words = false;
  int64_t prefix = 20;     // prefix mode: known frames after the canon frame
  // Ours, not the original's (0, the default): add canon_weight × the mean squared error of the
  // canon frame's 4 numbers (in the diffusion's space, canon_gain applied) to the loss, where the
  // original's masked MSE gives them 4 of (1+T)·263 values' weight.
  double canon_weight = 0;
  // Ours, not the original's (false, the default): each window's canon frames place the pair as it
  // stands at the window's first frame (data::canon_frames_at: the relative placement taken at
  // frame k, person 0's rotation numbers and the pair's centre kept) instead of at the sequence's,
  // so the canon the block reads and predicts agrees with the motions it sees. Stored in the run's
  // record.
  bool canon_at_crop = false;
  // Ours (false, the original's): data::TwoPersonOptions::order_by_side, each window's persons
  // ordered so that person 1 stands to person 0's +x side where the order decides it (a pair side
  // by side). Stored in the run's record.
  bool order_by_side = false;
  // Ours (false, the original's, which trains on the mirrored files too): leave the mirrored
  // sequences (<seq>_p0_M, ...) out. A mirror swaps the hands and the side a pair passes or stands
  // on, so with the mirrors a handshake's placement is one of two, whose mean no handshake has.
  // Stored in the run's record.
  bool no_mirrors = false;
  // Ours (false, the original's random window start): data::TwoPersonOptions::text_from_start, every
  // text window from the sequence's first frame, where text-to-two-person sampling starts (so the
  // canon the block learns for a caption is where the interaction begins: with random starts a
  // hug's windows begin anywhere from 2.1 m apart to the embrace). Text mode only. Stored in the
  // run's record.
  bool text_from_start = false;
  // Ours (false: PyTorch's default initialisation, the original's): a fresh run starts canon_out at
  // zero (the canon prediction starts at 0, the pair's centre, instead of default-initialised
  // weights' outputs of about ±0.6 in the diffusion's space, six times the corpus's canon numbers)
  // and, with block_words, the bag-of-words weights at the scale of an embedding (N(0, 1), as
  // role_emb), not Linear's ±1/√|V|, which left the words twenty times smaller than the other
  // terms of the canon token. Stored in the run's record.
  bool zero_canon_head = false;
  // Ours, not the original's (0, the default): add pair_joint_weight × pair_joint_l2 (below), the
  // current person's joints placed relative to the other person, in metres², to the loss. The
  // original's loss is on features: the root's velocities and the 4 canon numbers, whose errors
  // only show in the pair's placement once integrated and decoded, where the interaction
  // statistics (distance, hand contact, interpenetration) are measured. Stored in the run's record.
  double pair_joint_weight = 0;
  // Ours (0, the default): the same placed error on the root (the pelvis) only, pair_joint_l2 with
  // root_only: the pair's relative trajectory, leaving the body's pose to the features' loss.
  // Stored in the run's record.
  double pair_root_weight = 0;
  // Ours: a fresh run whose block starts from this ComMDM checkpoint's (whole or block-only)
  // instead of a fresh initialisation, with a fresh optimizer at step 0: a packed block, which
  // keeps no optimizer state, trained further. Its block must have this run's shape and options
  // (func, layers, heads, ff, split, roles, canon gain and sigma, prior dropout, vocabulary) and
  // its prior this run's --prior's weights. Stored in the run's record with the file's step.
  std::string init_block;
  int64_t batch = 64;
  int64_t steps = 1000;
  double lr = 1e-4;
  int64_t save_every = 500;
  uint64_t seed = 0;
  ProgressFn progress;
};

TrainResult train_commdm(const ComMdmTrainOptions& opt);

// Prefix mode's noise filter for q_sample: (1, T1, F), ones on the canon frame and the `prefix`
// frames after it (those entries of x_t are √ᾱ_t·x0, no noise), zeros elsewhere.
Tensor prefix_noise_filter(int64_t T1, int64_t F, int64_t prefix);

// The mean squared error of the canon frame's 4 numbers, (B, T1, F) → []: Σ_b Σ_k<4 (pred −
// target)²[b, 0, k] / (4·B).
Tensor canon_l2(const Tensor& pred, const Tensor& target);

// The current person's joints placed relative to the other person, as data::place_person1 places
// person 1: pred, target and other are (B, 1+T, F) rows in the diffusion's space (canon frame
// first, divided by canon_gain to decode; frames normalised with mean and std), current[b] the
// current person (0 or 1) of row b, mask (B, 1+T) the valid frames (frame 0, the canon, is not
// used). The other person's canon is target's partner `other` (ground truth); the current person
// enters with its predicted canon and joints (recover_from_ric_graph of pred) and with its true
// ones, and the loss is masked_l2 of the two placements' (B, T, 22·3) coordinates:
//   current 1:  M̂·ĵ + d̂       against  M·j + d        (M = R0·R1ᵀ, d = t1 − t0)
//   current 0:  M̂ᵀ·(ĵ − d̂)    against  Mᵀ·(j − d)     (person 0 in person 1's placed frame)
// so every row compares the current person with the other person held where the data has it.
// Rigid in the other's frame, so an error of e metres in the placement costs e² per coordinate.
// root_only: the root joint's (B, T, 3) coordinates only.
Tensor pair_joint_l2(const Tensor& pred, const Tensor& target, const Tensor& other, const Tensor& mask,
                     const std::vector<int64_t>& current, const Tensor& mean, const Tensor& std, float canon_gain,
                     bool root_only = false);

// pair_joint_l2's two placements, computed once for both loss terms: pred and truth (B, T, 22, 3)
// (truth records no graph), mask (B, T) the valid frames.
struct PairPlacements {
  Tensor pred, truth, mask;
  Tensor joint_l2(bool root_only) const;  // pair_joint_l2 of these placements
};
PairPlacements pair_placements(const Tensor& pred, const Tensor& target, const Tensor& other, const Tensor& mask,
                               const std::vector<int64_t>& current, const Tensor& mean, const Tensor& std,
                               float canon_gain);

}  // namespace pm::train
