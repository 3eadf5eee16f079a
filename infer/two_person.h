// Parallel composition (spec §5.6): P persons sampled together through a ComMDM, each chain seeing
// the others' current x_t through the communication block. Text to P persons, prefix completion
// from a multi-person motion file, and the decoding that places every person in one scene through
// the canon frames. The "no block" variants run the frozen priors alone (each person denoised by
// itself), the baseline the block is measured against.
//
// Layout: the P persons are stacked along the batch, x (P·S, 1+T, F) with rows [p·S, (p+1)·S)
// person p's, frame 0 the canon frame. One reverse-diffusion loop over the stack is §5.6's
// p_sample_multi: every person's x̂0 is computed from the pre-step tensors of all persons, then each
// row takes its own posterior sample with its own noise.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "data/motion_file.h"
#include "infer/sampler.h"
#include "nn/commdm.h"
#include "tensor/progress.h"

namespace pm::infer {

// How P > 2 persons read each other through a block trained on pairs (ours; with P = 2 both are
// the pair, the original exactly).
//  - mean: every person reads the mean of the others' activations and canon (ComMdm's in_both
//    with P inputs); every person other than 0 has role 1, so with the shipped block persons 1 and
//    2 take one placement.
//  - chain: a chain of pairs. Link k = 1..P−1 runs the block on the pair (person k−1 in role 0,
//    person k in role 1) as it was trained. Person 0's x̂0 is link 1's first person's, person P−1's
//    link P−1's second person's; a middle person k takes the mean of its two links' motion
//    predictions. Each link has its own two canon frames, so a middle person carries two: rows
//    [0, P·S) are the persons with their canon in the link where they are second (person 0: first
//    in link 1), and rows [P·S, (2P−2)·S) hold, for k = 1..P−2, person k's canon as the first of link
//    k+1 (their motion frames follow person k's and are not read). The scene is placed link by
//    link (data::chain_canons).
enum class Group { mean, chain };

// Rows of the sampled stack for P persons and S scenes: P·S, or (2P−2)·S for a chain of P > 2.
int64_t group_rows(Group group, int64_t persons, int64_t S);

class CoupledDenoiser : public Denoiser {
 public:
  // text (S, clip_dim) and uncond (S flags, or empty) are shared by the persons. block = false:
  // the frozen priors alone, each person's frames from its own prior; the canon frame (which the
  // priors cannot predict) is `canon` (P·S, 4) or, undefined, the identity pose for everyone.
  CoupledDenoiser(const nn::ComMdm& model, int64_t persons, Tensor text, std::vector<uint8_t> uncond = {},
                  bool block = true, Tensor canon = Tensor());
  // x_t (P·S, 1+T, F) -> x̂0 (P·S, 1+T, F); t must be equal across the persons of a sample.
  Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) override;
  // A block with block_words reads the prompts' bag of words (S, |V|) (ComMdm::bag_of_words);
  // without, zeros.
  void set_words(Tensor words) { words_ = std::move(words); }
  // Group::chain (block, P > 2): x_t holds group_rows(chain, P, S) rows; see Group.
  void set_group(Group group) { group_ = group; }

 private:
  const nn::ComMdm& model_;
  int64_t persons_;
  Tensor text_;
  std::vector<uint8_t> uncond_;
  bool block_;
  Tensor canon_;
  Tensor words_;
  Group group_ = Group::mean;

  Tensor predict_chain(const Tensor& x_t, const std::vector<int64_t>& t);
};

// The canon numbers of the identity pose (no rotation, at the origin): (c0, c1, c2, c3) = (0.1, 0, 0, 0).
Tensor identity_canon(int64_t rows);

struct MultiPersonOptions {
  int64_t persons = 2;
  int64_t frames = 120;  // text mode: frames per person after the canon frame (the original's 120)
  int64_t samples = 1;   // per prompt (text) or per input sample (prefix)
  int64_t prefix = -1;   // prefix mode: known frames after the canon frame; < 0: the block's training
                         // prefix (train_commdm.prefix, 20 as §5.6 when absent)
  int64_t steps = 0;     // respaced sampling steps; 0: the model's default
  uint64_t seed = 0;
  bool block = true;     // false: the frozen priors without the block (the baseline)
  Tensor canon;          // block = false, text mode: (P·S, 4) canon numbers to use (default identity)
  Group group = Group::chain;  // P > 2 with the block, text mode: see Group (prefix completion reads
                               // the mean: its file's canon frames are a star around person 0)
  ProgressFn progress;
};

// A sampled chain ((2P−2)·S rows, Group::chain, P > 2) -> the P persons' rows (P·S, 1+T, F), their
// canon frames replaced by the star frames of data::chain_canons (in the diffusion's space), so
// that persons_to_motion_file places the scene link by link.
Tensor chain_to_star(const nn::Mdm& model, const Tensor& z, int64_t persons);

// Text to P persons: every prompt gives `samples` scenes; one prompt conditions every person.
// Guidance 1 as the original (no classifier-free guidance). Throws for an empty prompt, a model
// trained in prefix mode (it never saw text), lengths outside the model's range, P < 2.
data::MotionFile multi_person_text(const nn::ComMdm& model, const std::vector<std::string>& texts,
                                   const MultiPersonOptions& opt, std::vector<std::string>* unknown = nullptr);

// Prefix completion: `in` holds P persons with /features and /canon (as multi_person_text writes,
// or `priormdm dataset pairs`); each person's canon frame and first opt.prefix frames are known
// (inpainted, their noise filtered), the rest up to opt.frames is generated, unconditionally.
// P is the file's. Throws when features or canon are missing or a sample is shorter than the prefix.
data::MotionFile complete_prefix(const nn::ComMdm& model, const data::MotionFile& in, const MultiPersonOptions& opt);

// The prefix a block was trained with (config train_commdm.prefix), 20 when it does not say.
int64_t trained_prefix(const nn::Mdm& model);

// The known part of a prefix completion as model-space tensors: (P·S, 1+T, F) with the canon frame
// and the first `prefix` frames of each person (normalised), zeros after; `mask` (1+T, F) ones on
// those frames.
struct PrefixKnown {
  Tensor known, mask;
};
PrefixKnown prefix_known(const nn::Mdm& model, const data::MotionFile& in, int64_t frames, int64_t prefix);

// Model-space persons (P·S, 1+T, F), canon frame first -> a motion file with P persons: features
// denormalised, joints by recover_from_ric, every person p > 0 placed relative to person 0 through
// the decoded canon frames (data::place_person1), /canon the model's 4 numbers per person.
data::MotionFile persons_to_motion_file(const nn::Mdm& model, const Tensor& z, int64_t persons,
                                        std::vector<std::string> texts);

}  // namespace pm::infer
