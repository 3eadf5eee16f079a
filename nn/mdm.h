// MDM (trans_enc), the motion diffusion denoiser of spec §1: it predicts x0 from (x_t, t, text).
// The text condition (already encoded, clip_dim wide) is added to the timestep token; there is no
// cross-attention. Inputs and outputs are frames-major, (B, T, F).
// Not here: the text encoder (the caller passes embeddings), diffusion (infer/), files (checkpoint.h).
#pragma once

#include <nlohmann/json.hpp>

#include <cstdint>
#include <string>
#include <vector>

#include "nn/checkpoint.h"
#include "nn/clip.h"
#include "nn/layers.h"
#include "nn/text_encoder.h"

namespace pm::nn {

// The model half of args.json, with the fields it leaves implicit made explicit.
struct MdmConfig {
  std::string arch = "trans_enc";
  int64_t latent_dim = 512, layers = 8, heads = 4, ff_size = 1024;
  float dropout = 0.1f;
  std::string activation = "gelu";
  int64_t njoints = 263, nfeats = 1;
  std::string data_rep = "hml_vec", cond_mode = "text", dataset = "humanml";
  int64_t clip_dim = 512;
  float cond_mask_prob = 0.1f;
  bool mask_frames = false;  // key-padding mask over padded frames (not in the original checkpoints)
  bool norm_first = false;
  // DoubleTake's BABEL model (doubleTake_MDM, spec §4.3): a per-frame flag, 1 on the frames that
  // belong to a neighbouring action (the handshakes), looked up in emb_trans_or_not (2 × 4) and
  // appended to each frame's features, so input_process.poseEmbedding takes F + 4.
  bool trans_emb = false;
  // The text encoder the model was trained with: null for CLIP (kept outside the checkpoint, as the
  // original does), or the built-in encoder's options ({"type": "builtin", "vocab": [...], ...}),
  // whose weights are then part of the state dict under text_encoder.*.
  nlohmann::json text_encoder;
  nlohmann::json extra;      // every other args.json key, kept so a round trip loses nothing

  int64_t input_feats() const { return njoints * nfeats; }
  static constexpr int64_t kTransEmbDim = 4;  // the flag's embedding width (nn.Embedding(2, 4))
  nlohmann::json to_json() const;
  // Throws a pm::Error naming the key for a missing, mistyped or unsupported value.
  static MdmConfig from_json(const nlohmann::json& j);
};

class Mdm : public Module {
 public:
  // split < 0: one encoder, `seqTransEncoder`. 0 <= split <= layers: the encoder is cut into
  // `seqTransEncoder_start` (layers [0, split)) and `seqTransEncoder_end` (the rest), as ComMDM
  // does (spec §5.2); the forward is the same either way.
  Mdm(const MdmConfig& c, Generator& init, int64_t split = -1);

  // x_t (B, T, F); t (B) in [0, 5000); text (B, clip_dim), or undefined for cond_mode "no_cond";
  // uncond (B) 1 = drop the condition for that row (CFG's unconditional half); lengths (B) are
  // only read with mask_frames; transition (B, T), 0 or 1 per frame, is only read with trans_emb
  // (undefined: all 0). Returns x0 (B, T, F). In training mode each row's condition is also dropped
  // with probability cond_mask_prob.
  Tensor forward(const Tensor& x_t, const IndexTensor& t, const Tensor& text, const std::vector<uint8_t>& uncond = {},
                 const std::vector<int64_t>& lengths = {}, const Tensor& transition = Tensor()) const;

  // The forward's stages, for models that act between them (ComMDM):
  // the condition token emb (B, D): timestep embedding plus the masked text embedding;
  // keep_out, when given, receives (B, 1): 1 where a row kept its text, 0 where it was dropped.
  Tensor condition(const IndexTensor& t, const Tensor& text, const std::vector<uint8_t>& uncond, int64_t B,
                   Tensor* keep_out = nullptr) const;
  // [emb; input_process(x_t)] with the positional encoding, (B, T+1, D) (with trans_emb, each
  // frame's features first get its transition flag's embedding, as forward's);
  Tensor embed_sequence(const Tensor& x_t, const Tensor& emb, const Tensor& transition = Tensor()) const;
  // encoder layers [begin, end) of all `layers` (split or not);
  Tensor run_layers(const Tensor& seq, int64_t begin, int64_t end, const Tensor& key_padding_mask = Tensor()) const;
  // output_process of the frames (the condition token dropped), (B, T, F).
  Tensor output(const Tensor& h) const;

  // Encodes captions with the built-in encoder (recorded on the tape in training) or, for a CLIP
  // model, with the CLIP encoder attached by attach_clip (frozen, no graph). A CLIP model without one
  // throws clip_missing_message(). Unknown words (built-in encoder only) are appended to `unknown`.
  Tensor encode_text(const std::vector<std::string>& texts, std::vector<std::string>* unknown = nullptr) const;
  bool has_builtin_text_encoder() const { return text_encoder_ != nullptr; }
  // True for text models whose config names no built-in encoder: they were trained with CLIP.
  bool uses_clip() const { return config.cond_mode == "text" && config.text_encoder.is_null(); }
  // Gives a CLIP model its text encoder: `clip` with MDM's max_text_len for the config's dataset
  // (20 tokens for humanml and kit). Not saved with the model. A null `clip` is refused for a CLIP
  // model (with clip_missing_message()); for other models the call does nothing.
  void attach_clip(std::shared_ptr<const Clip> clip);
  bool has_text_encoder() const { return text_encoder_ != nullptr || clip_encoder_ != nullptr; }

  // The state-dict names whose absence a loader may repair (the two pe tables).
  static std::vector<std::string> regenerable_keys() {
    return {"sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe"};
  }

  MdmConfig config;
  Linear* pose_embedding;   // input_process.poseEmbedding
  PositionalEncoding* sequence_pos_encoder;
  TransformerEncoder* encoder = nullptr;  // seqTransEncoder (unsplit)
  TransformerEncoder *encoder_start = nullptr, *encoder_end = nullptr;  // split
  int64_t split = -1;
  TimestepEmbedder* embed_timestep;
  Linear* embed_text;
  Linear* pose_final;       // output_process.poseFinal
  Embedding* emb_trans = nullptr;  // emb_trans_or_not (trans_emb only)

 private:
  BuiltinTextEncoder* text_encoder_ = nullptr;
  std::shared_ptr<const ClipTextEncoder> clip_encoder_;
};

// MDM checkpoints (nn/checkpoint.h's format). load_mdm builds the model from the file's config,
// loads the state dict strictly, and checks each stored pe table against the formula (allowing
// the float32-versus-double differences of spec §0, up to 1e-3) or regenerates it when absent.
std::unique_ptr<Mdm> load_mdm(const std::string& path, Checkpoint* ckpt_out = nullptr);
// The same from a checkpoint already read from `path` (named in errors).
std::unique_ptr<Mdm> mdm_from_checkpoint(const Checkpoint& ck, const std::string& path);
// Throws unless every positional-encoding table in `state` is MDM's sinusoidal table (within 1e-3).
void check_pe_tables(const NamedTensors& state, const std::string& path);
// Removes from `ck` the positional-encoding tables that a load would rebuild bit for bit (those
// equal to a fresh model's), so a shipped file need not carry 2 × 5000 × D floats. Returns how many.
int64_t drop_regenerable_tables(Checkpoint& ck);

// A trans_emb copy of a model without one (train prior --continue-from --trans-emb): every
// parameter copied, poseEmbedding widened by kTransEmbDim zero columns, so the copy's output equals
// the source's whatever the flags, and emb_trans_or_not drawn from `init` as nn.Embedding's N(0, 1).
std::unique_ptr<Mdm> with_transition_embedding(const Mdm& source, Generator& init);

// Attaches the CLIP file at `clip_path` to a CLIP model (nothing for "" or a model with the built-in
// encoder). Files are read once per process and shared between models (blends, ComMDM persons).
void attach_clip(Mdm& m, const std::string& clip_path);

// Writes the model's state dict and config (plus any extra config keys, optimizer state, step).
void save_mdm(const std::string& path, const Mdm& m, const NamedTensors& optimizer = {}, int64_t step = -1);

}  // namespace pm::nn
