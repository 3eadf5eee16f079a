// Text encoders: a batch of strings in, (B, clip_dim) out. The built-in encoder is trained jointly
// with a prior on the procedural corpus: a word vocabulary (saved in the checkpoint config), token
// embeddings with learned positions, one pre-norm transformer layer, a masked mean over the
// tokens and a projection to clip_dim. CLIP ViT-B/32 (for official checkpoints) arrives with step 9
// behind the same interface.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nn/layers.h"

namespace pm::nn {

// Lower-cases and splits a caption into words (letters and digits; everything else separates).
std::vector<std::string> tokenize_words(const std::string& text);

class TextEncoder : public Module {
 public:
  // (B) strings -> (B, clip_dim). Words outside the vocabulary are encoded as <unk> and, when
  // `unknown` is given, appended to it (each once), so callers can report them by name.
  virtual Tensor encode(const std::vector<std::string>& texts, std::vector<std::string>* unknown = nullptr) const = 0;
  virtual int64_t output_dim() const = 0;
};

struct BuiltinTextOptions {
  std::vector<std::string> vocab;  // sorted, unique words; <unk> and <pad> are added in front
  int64_t width = 128, heads = 4, ff = 256, max_words = 32, output_dim = 256;
  nlohmann::json to_json() const;
  static BuiltinTextOptions from_json(const nlohmann::json& j);
};

// The vocabulary of a corpus: every word of every caption, sorted.
std::vector<std::string> build_vocab(const std::vector<std::string>& captions);

class BuiltinTextEncoder : public TextEncoder {
 public:
  BuiltinTextEncoder(const BuiltinTextOptions& o, Generator& init);
  Tensor encode(const std::vector<std::string>& texts, std::vector<std::string>* unknown = nullptr) const override;
  int64_t output_dim() const override { return opt.output_dim; }
  // Word ids (B, max_words) with <pad> = 0 after the words, and lengths (≥ 1: an empty caption
  // is one <unk>). Exposed for tests.
  IndexTensor ids(const std::vector<std::string>& texts, std::vector<int64_t>& lengths,
                  std::vector<std::string>* unknown) const;

  BuiltinTextOptions opt;
  Embedding* token_embedding;   // (V + 2, width)
  Tensor positional_embedding;  // (max_words, width)
  TransformerEncoderLayer* block;
  LayerNorm* ln_final;
  Linear* projection;           // width -> output_dim

 private:
  std::vector<std::string> words_;  // vocab with <pad>, <unk> first
};

}  // namespace pm::nn
