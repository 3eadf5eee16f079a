// CLIP's text tower (OpenAI CLIP, ViT-B/32 for MDM) and the TextEncoder that MDM models whose
// config says CLIP use (spec §1.3). Parameter names are CLIP's own, so a converted OpenAI state dict
// loads as it is: token_embedding.weight, positional_embedding, transformer.resblocks.<i>.{attn,
// ln_1, mlp.c_fc, mlp.c_proj, ln_2}.*, ln_final.*, text_projection.
// Not here: the tokenizer (clip_tokenizer.h), or the image tower (MDM never uses it).
//
// Forward, for token ids (B, L): x = token_embedding[ids] + positional_embedding[:L]; per block
// x += attn(ln_1(x), causal); x += c_proj(QuickGELU(c_fc(ln_2(x)))); ln_final; the feature at each
// row's first maximal id (EOT) times text_projection (width, embed_dim). No L2 normalisation.
// Because of the causal mask nothing after a row's EOT reaches its feature, so encode() runs the
// tower over the longest row's tokens up to its EOT, not the full context (the same function, less work).
//
// Precision: OpenAI's checkpoint stores the weights in fp16 and MDM runs CLIP in fp16 on the GPU.
// We load those fp16 weights exactly (widened to fp32) and compute in fp32, so our embeddings are the
// exact-arithmetic value of the same weights; the original's fp16 arithmetic differs from it by about
// 1e-3 of the embedding's scale (emulated on ViT-B/32's geometry by tests/parity/make_converter_fixtures.py;
// see the README).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nn/clip_tokenizer.h"
#include "nn/layers.h"
#include "nn/text_encoder.h"

namespace pm::nn {

// Dimension letters: B batch, L tokens, W width, E embed_dim.
struct ClipTextConfig {
  int64_t vocab_size = 49408, context_length = 77, width = 512, heads = 8, layers = 12, embed_dim = 512;
  nlohmann::json to_json() const;
  // Throws naming the key for a missing or non-positive value, or a width the heads do not divide.
  static ClipTextConfig from_json(const nlohmann::json& j);
};

class ClipMlp : public Module {
 public:
  ClipMlp(int64_t width, Generator& init);
  Linear *c_fc, *c_proj;  // W -> 4W -> W
};

// CLIP's ResidualAttentionBlock: pre-LN, causal self-attention, QuickGELU MLP.
class ClipResidualBlock : public Module {
 public:
  ClipResidualBlock(int64_t width, int64_t heads, Generator& init);
  Tensor forward(const Tensor& x) const;  // (B, L, W) -> (B, L, W)
  MultiheadAttention* attn;
  LayerNorm *ln_1, *ln_2;
  ClipMlp* mlp;
};

class ClipTextModel : public Module {
 public:
  ClipTextModel(const ClipTextConfig& c, Generator& init);
  // ids (B, L), 1 <= L <= context_length, values in [0, vocab_size) -> (B, E), each row's feature
  // at its first maximal id.
  Tensor forward(const IndexTensor& ids) const;

  ClipTextConfig config;
  Embedding* token_embedding;  // (V, W)
  Tensor positional_embedding;  // (context_length, W)
  std::vector<ClipResidualBlock*> blocks;  // transformer.resblocks
  LayerNorm* ln_final;
  Tensor text_projection;  // (W, E)
};

// A tokenizer and a text tower, as one file holds them (see load_clip).
struct Clip {
  ClipTokenizer tokenizer;
  std::unique_ptr<ClipTextModel> model;
  std::string path;  // the file it came from, for messages
};

// MDM's encode_text: clip.tokenize with context max_text_len + 2 (truncated, EOT last), zero-padded
// to the model's context, then the text tower. max_text_len < 0: the full context (BABEL).
class ClipTextEncoder : public TextEncoder {
 public:
  ClipTextEncoder(std::shared_ptr<const Clip> clip, int64_t max_text_len);
  // Never reports unknown words (byte-level BPE has none). Runs without recording a graph.
  Tensor encode(const std::vector<std::string>& texts, std::vector<std::string>* unknown = nullptr) const override;
  int64_t output_dim() const override { return clip_->model->config.embed_dim; }
  // The padded token ids MDM feeds CLIP, (B, context_length).
  IndexTensor token_ids(const std::vector<std::string>& texts) const;
  const Clip& clip() const { return *clip_; }
  int64_t max_text_len() const { return max_text_len_; }

 private:
  std::shared_ptr<const Clip> clip_;
  int64_t max_text_len_;
};

// MDM's max_text_len for a config's dataset: 20 for humanml and kit, otherwise the full context.
int64_t clip_max_text_len(const std::string& dataset);

// A CLIP file (tools/convert_checkpoint.py clip): nn/checkpoint.h's layout with the text tower's
// state dict (fp16 or fp32 datasets), config {"type": "clip", vocab_size, context_length, width,
// heads, layers, embed_dim}, /bpe/merges (uint8: the merges' UTF-8 lines joined by '\n') and, on
// /bpe, the attribute "html": JSON {"html5": {name: text}, "invalid_charrefs": {code: text},
// "invalid_codepoints": [code, ...]} from Python's html module. Throws naming the file for
// anything missing, or a vocabulary size that is not the merges' (512 + merges + 2).
std::shared_ptr<const Clip> load_clip(const std::string& path);
// What a CLIP model without --clip is told (how to make the file).
std::string clip_missing_message();

}  // namespace pm::nn
