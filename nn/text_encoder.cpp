// The built-in text encoder (see text_encoder.h). Dimension letters: B batch, W words, E width.
#include "nn/text_encoder.h"

#include <algorithm>
#include <cctype>
#include <set>

#include "tensor/ops.h"

namespace pm::nn {

std::vector<std::string> tokenize_words(const std::string& text) {
  std::vector<std::string> words;
  std::string cur;
  for (char ch : text) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (std::isalnum(c)) {
      cur += static_cast<char>(std::tolower(c));
    } else if (!cur.empty()) {
      words.push_back(cur);
      cur.clear();
    }
  }
  if (!cur.empty()) words.push_back(cur);
  return words;
}

std::vector<std::string> build_vocab(const std::vector<std::string>& captions) {
  std::set<std::string> all;
  for (const auto& c : captions)
    for (auto& w : tokenize_words(c)) all.insert(w);
  return {all.begin(), all.end()};
}

nlohmann::json BuiltinTextOptions::to_json() const {
  return {{"type", "builtin"}, {"vocab", vocab},       {"width", width},          {"heads", heads},
          {"ff", ff},          {"max_words", max_words}, {"output_dim", output_dim}};
}

BuiltinTextOptions BuiltinTextOptions::from_json(const nlohmann::json& j) {
  PM_CHECK(j.is_object() && j.value("type", "") == "builtin", "text encoder config: expected {\"type\": \"builtin\", ...}");
  BuiltinTextOptions o;
  try {
    o.vocab = j.at("vocab").get<std::vector<std::string>>();
    o.width = j.value("width", o.width);
    o.heads = j.value("heads", o.heads);
    o.ff = j.value("ff", o.ff);
    o.max_words = j.value("max_words", o.max_words);
    o.output_dim = j.value("output_dim", o.output_dim);
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("text encoder config: ") + e.what());
  }
  PM_CHECK(!o.vocab.empty(), "text encoder config: the vocabulary is empty");
  PM_CHECK(std::is_sorted(o.vocab.begin(), o.vocab.end()) &&
               std::adjacent_find(o.vocab.begin(), o.vocab.end()) == o.vocab.end(),
           "text encoder config: the vocabulary must be sorted and unique");
  return o;
}

BuiltinTextEncoder::BuiltinTextEncoder(const BuiltinTextOptions& o, Generator& init) : opt(o) {
  words_ = {"<pad>", "<unk>"};
  words_.insert(words_.end(), o.vocab.begin(), o.vocab.end());
  token_embedding = &register_module("token_embedding",
                                     std::make_unique<Embedding>(static_cast<int64_t>(words_.size()), o.width, init));
  {
    NoGradGuard no_grad;  // N(0, 1) rows are too large next to the positions: scale as CLIP does (0.02)
    token_embedding->weight.copy_(mul(token_embedding->weight, 0.02f));
  }
  Tensor pos = Tensor::randn(Shape{o.max_words, o.width}, init);
  for (int64_t i = 0; i < pos.numel(); ++i) pos.data()[i] *= 0.01f;
  positional_embedding = register_parameter("positional_embedding", pos);
  EncoderLayerOptions lo;
  lo.d = o.width, lo.heads = o.heads, lo.ff = o.ff, lo.dropout = 0.0f, lo.norm_first = true;
  block = &register_module("block", std::make_unique<TransformerEncoderLayer>(lo, init));
  ln_final = &register_module("ln_final", std::make_unique<LayerNorm>(o.width));
  projection = &register_module("projection", std::make_unique<Linear>(o.width, o.output_dim, init));
}

IndexTensor BuiltinTextEncoder::ids(const std::vector<std::string>& texts, std::vector<int64_t>& lengths,
                                    std::vector<std::string>* unknown) const {
  const int64_t B = static_cast<int64_t>(texts.size()), W = opt.max_words;
  IndexTensor out(Shape{B, W}, std::vector<int64_t>(B * W, 0));
  lengths.assign(B, 1);
  for (int64_t b = 0; b < B; ++b) {
    std::vector<std::string> words = tokenize_words(texts[b]);
    if (static_cast<int64_t>(words.size()) > W) words.resize(W);  // truncated, like CLIP's context
    if (words.empty()) {
      out.values[b * W] = 1;  // <unk>
      continue;
    }
    lengths[b] = static_cast<int64_t>(words.size());
    for (size_t i = 0; i < words.size(); ++i) {
      auto it = std::lower_bound(opt.vocab.begin(), opt.vocab.end(), words[i]);
      if (it != opt.vocab.end() && *it == words[i]) {
        out.values[b * W + static_cast<int64_t>(i)] = 2 + (it - opt.vocab.begin());
      } else {
        out.values[b * W + static_cast<int64_t>(i)] = 1;
        if (unknown && std::find(unknown->begin(), unknown->end(), words[i]) == unknown->end())
          unknown->push_back(words[i]);
      }
    }
  }
  return out;
}

Tensor BuiltinTextEncoder::encode(const std::vector<std::string>& texts, std::vector<std::string>* unknown) const {
  PM_CHECK(!texts.empty(), "text encoder: expected at least one text");
  std::vector<int64_t> lengths;
  const IndexTensor idx = ids(texts, lengths, unknown);
  const int64_t B = static_cast<int64_t>(texts.size()), W = opt.max_words;
  Tensor x = add(token_embedding->forward(idx), positional_embedding.reshape(Shape{1, W, opt.width}));  // (B, W, E)
  Tensor pad = Tensor::zeros(Shape{B, W}), keep = Tensor::zeros(Shape{B, W, 1});
  for (int64_t b = 0; b < B; ++b)
    for (int64_t w = 0; w < W; ++w) {
      const bool valid = w < lengths[b];
      pad.data()[b * W + w] = valid ? 0.0f : 1.0f;
      keep.data()[b * W + w] = valid ? 1.0f / static_cast<float>(lengths[b]) : 0.0f;
    }
  Tensor h = ln_final->forward(block->forward(x, Tensor(), pad));  // (B, W, E)
  Tensor pooled = sum(mask_mul(h, keep), {1});                     // (B, E): the mean over the words
  return projection->forward(pooled);                              // (B, output_dim)
}

}  // namespace pm::nn
