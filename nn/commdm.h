// ComMDM (spec §5.2): P copies of one frozen single-person MDM, cut after layer `split`, talk
// through a slim communication block that reads every person's intermediate activations and adds
// a correction to each. The block also predicts each person's 4 canon numbers (initial relative
// pose, frame 0 of the motion).
//
// Per person p, with x_t (B, 1+T, F) whose frame 0 is the canon frame:
//   emb      = time + embed_text(mask_cond(text))          one token, shared by all persons
//   mid_p    = seqTransEncoder_start(PE([emb; input_process(x_t[:, 1:])]))   (B, T+1, D)
//   in_both  x = aggregation(cat(mid_p, mean_{q≠p} mid_q))   in_other: x = mean_{q≠p} mid_q
//   c        = canon_agg(cat(canon_p, mean_{q≠p} canon_q))   canon = x_t[:, 0, :4]
//   [c'; δ]  = multi_person.model([c; x])                     2-layer post-norm transformer, no PE
//   out_cur  mid_p += δ (all T+1 positions)   out_cond: position 0 only   out_direct: nothing
//   x0_p     = [pad(canon_out(c'), F); output_process(seqTransEncoder_end(mid_p)[:, 1:])]
// (canon_sigma, ours, preconditions the canon path: see below.)
// With P = 2 the mean over the others is the other person, so this is the original exactly; with
// P > 2 the same block (trained on pairs) reads the mean of the others.
//
// Key names follow §5.4 (the prior's keys with seqTransEncoder.layers.k renamed to
// seqTransEncoder_start.layers.k for k < split, seqTransEncoder_end.layers.(k − split) otherwise,
// plus multi_person.*). Config keys follow the original's args: multi_backbone_split,
// multi_func, multi_num_layers, predict_6dof (must be true), and optionally multi_heads,
// multi_ff_size (4 and 1024 as in the original) and prior_dropout (ours, below).
//
// Dropout inside the frozen prior: off. The original turns it on by accident (TrainLoop's
// model.train() after step 0, §5.2), so its block trains on activations perturbed in a way that
// sampling never shows. We keep the frozen prior in eval mode in training, so the block learns to
// correct exactly the activations it will see when sampling, and the prior's part of the forward is
// deterministic. `prior_dropout: true` reproduces the original's behaviour.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "nn/mdm.h"

namespace pm::nn {

struct ComMdmConfig {
  MdmConfig prior;
  int64_t split = 8;                     // multi_backbone_split, 0 < split <= layers
  std::string func = "in_both_out_cur";  // multi_func: in_{both,other}_out_{cur,cond,direct}
  int64_t layers = 2;                    // multi_num_layers
  int64_t heads = 4, ff_size = 1024;     // multi_heads, multi_ff_size
  float dropout = 0.1f;                  // the block's own dropout (fixed in the original)
  bool prior_dropout = false;
  // canon_gain (ours; 1 = the original): the canon frame's 4 numbers are multiplied by this in the
  // diffusion's space, in training and sampling, and divided by it again when decoded. The
  // original's canon numbers are the 9-vector's entries / 10, about ±0.1 against the noise's
  // standard deviation of 1, so the relative pose is only decided in the last few sampling steps
  // and each person, not told whether it is person 0 or 1, predicts the same pose as the other.
  // A gain of 10 gives the canon the motion features' scale.
  float canon_gain = 1.0f;
  // person_roles (ours; false = the original): a learned role token, multi_person.role_emb (2, D),
  // added to the canon token c, saying whether the person is the canon frame's owner (role 0:
  // person 0, whose axes the corpus's canon frame is) or another (role 1). Without it the block is
  // symmetric in the persons, and with the corpus's mirror-image canons (person 0 +R, +t; person 1
  // the opposite) both persons regress to the same canon.
  bool person_roles = false;
  // canon_sigma (ours; 0 = the original): preconditions the canon path for a canon of about this
  // standard deviation in the diffusion's space (EDM's, Karras et al. 2022, in VP form). With
  // a = ᾱ_t and v = a·σ² + 1 − a (the noisy canon's variance), the block reads the canons
  // scaled by c_in = 1/√v, and predicts c_skip·canon_t + c_out·canon_out(c') with
  // c_skip = √a·σ²/v (the best linear guess of the canon from its noisy self) and
  // c_out = σ·√(1 − a)/√v (that guess's error). Without it the canon enters as 4 numbers of about
  // ±0.1 among the prior's activations and the blocks learn to ignore it (`eval commdm`'s canon
  // recovery is as bad at t = 0 as from pure noise); with it, copying the noisy canon is what the
  // block does before it learns anything, at small t. ᾱ_t comes from the config's noise_schedule
  // and diffusion_steps.
  float canon_sigma = 0.0f;
  // block_words (ours; empty = the original): a vocabulary for the block's own bag of words,
  // multi_person.words (Linear |V| -> D), added to the canon token: the fraction of each
  // vocabulary word among a caption's words, dropped wherever the condition drops the text. The frozen prior's text encoder knows only the words
  // of the corpus it was trained on (the built-in one's: single-person captions), so without this
  // the block cannot tell "shake hands" from "hug". `train commdm --block-words` takes the
  // two-person train captions' words.
  std::vector<std::string> block_words;
  bool in_both() const { return func.rfind("in_both", 0) == 0; }
  std::string out() const { return func.substr(func.find("_out_") + 5); }  // cur, cond or direct

  // Throws naming the first problem: split outside [1, layers], an unknown func, a width that
  // does not divide into the heads, a mask_frames prior. The constructor of ComMdm calls it.
  void validate() const;
  nlohmann::json to_json() const;
  static bool is_commdm(const nlohmann::json& j) { return j.is_object() && j.contains("multi_backbone_split"); }
  static ComMdmConfig from_json(const nlohmann::json& j);
};

// Multiplies the canon numbers (frame 0, the first kCanon features) of every row of x (B, 1+T, F)
// by `factor`, in place.
void scale_canon(Tensor& x, float factor);

class MultiPersonBlock : public Module {
 public:
  MultiPersonBlock(const ComMdmConfig& c, Generator& init);
  Linear* aggregation = nullptr;  // in_both only: (2D -> D)
  Linear* canon_agg;              // 8 -> D
  Linear* canon_out;              // D -> 4
  TransformerEncoder* model;
  Embedding* role_emb = nullptr;  // person_roles only: (2, D)
  Linear* words = nullptr;        // block_words only: |V| -> D
};

// The words of a caption for block_words: lower-case runs of letters and digits.
std::vector<std::string> caption_words(const std::string& text);

class ComMdm : public Mdm {
 public:
  static constexpr int64_t kCanon = 4;  // canon numbers the block reads and predicts

  ComMdm(const ComMdmConfig& c, Generator& init);

  // x_t: P >= 2 tensors (B, 1+T, F), frame 0 the canon frame; one t, text and uncond for all
  // persons (the same condition token). Returns each person's x0 (B, 1+T, F), frame 0 the canon
  // prediction zero-padded. `which` selects the persons whose output is computed (all if empty);
  // every person's activations are still read. With person_roles, `roles` gives each person's role
  // per row (0: the canon frame's owner, 1: another); empty means person 0 has role 0 and every
  // other person role 1.
  std::vector<Tensor> forward_persons(const std::vector<Tensor>& x_t, const IndexTensor& t, const Tensor& text,
                                      const std::vector<uint8_t>& uncond = {}, const std::vector<int>& which = {},
                                      const std::vector<std::vector<int64_t>>& roles = {},
                                      const Tensor& words = Tensor()) const;
  // With block_words: each text's bag of words (B, |V|), the fraction of its words that are each
  // vocabulary word (0 for words outside it); undefined without. forward_persons takes it as
  // `words` (zeros when not given).
  Tensor bag_of_words(const std::vector<std::string>& texts) const;

  // Train mode for the block; the frozen prior stays in eval mode unless prior_dropout.
  void train(bool on = true) override;

  // The prior's parameters frozen, the block's trainable (done at construction).
  void freeze_prior();

  ComMdmConfig com_config;
  MultiPersonBlock* multi_person;
};

// A ComMDM from a single-person prior checkpoint (ours or converted): the prior's weights with the
// split renames, the block freshly initialised from `init`. `c.prior` is replaced by the file's;
// c.split <= 0 means after the prior's last layer (the original's default 8 for its 8 layers).
std::unique_ptr<ComMdm> commdm_from_prior(const std::string& prior_path, ComMdmConfig c, Generator& init);
// A ComMDM checkpoint (config with multi_* keys), loaded strictly; the second form builds it from
// a checkpoint already read from `path`.
std::unique_ptr<ComMdm> load_commdm(const std::string& path, Checkpoint* ckpt_out = nullptr);
std::unique_ptr<ComMdm> commdm_from_checkpoint(const Checkpoint& ck, const std::string& path);
// The renamed state dict of a single-person prior for a ComMDM split after layer `split`.
NamedTensors split_prior_state(const NamedTensors& prior, int64_t split);

// Block-only files: a ComMDM checkpoint whose state dict holds only multi_person.* and whose config
// names its prior ("prior_file", relative to the checkpoint's folder) with the prior's fingerprint
// ("prior_fingerprint"). Loading reads the prior from that file and refuses one whose weights
// differ, so a shipped block costs its own 1.7 M parameters, not another copy of the prior.
// The fingerprint: FNV-1a (64 bit, hex) over the prior's non-regenerable keys, shapes and float bytes.
std::string prior_fingerprint(const NamedTensors& prior_state);
// `ck` (a whole ComMDM checkpoint) as a block-only one whose prior is `prior_path`; throws unless
// that file's weights are exactly the ones inside `ck`. `out_dir` is where the result will live.
Checkpoint block_only_checkpoint(const Checkpoint& ck, const std::string& prior_path, const std::string& out_dir);

}  // namespace pm::nn
