// CLIP's text tower and the CLIP text encoder (see clip.h).
#include "nn/clip.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "nn/checkpoint.h"
#include "tensor/hdf5.h"
#include "tensor/ops.h"

namespace pm::nn {
namespace {

// CLIP's `transformer` (a Transformer holding the `resblocks` list); only its names matter here.
struct ClipTransformer : Module {
  ClipTransformer() { resblocks = &register_module("resblocks", std::make_unique<ModuleList>()); }
  ModuleList* resblocks;
};

uint32_t code_point(const std::string& s, const std::string& path) {
  size_t used = 0;
  unsigned long v = 0;
  try {
    v = std::stoul(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  PM_CHECK(used == s.size() && !s.empty() && v <= 0x10FFFF, path, ": /bpe: expected a code point number, got '", s, "'");
  return static_cast<uint32_t>(v);
}

}  // namespace

nlohmann::json ClipTextConfig::to_json() const {
  return {{"type", "clip"},   {"vocab_size", vocab_size}, {"context_length", context_length}, {"width", width},
          {"heads", heads},   {"layers", layers},         {"embed_dim", embed_dim}};
}

ClipTextConfig ClipTextConfig::from_json(const nlohmann::json& j) {
  PM_CHECK(j.is_object() && j.value("type", "") == "clip",
           "CLIP config: expected {\"type\": \"clip\", ...}, got ", j.dump().substr(0, 200));
  ClipTextConfig c;
  auto read = [&](const char* key, int64_t& v) {
    PM_CHECK(j.contains(key) && j[key].is_number_integer() && j[key].get<int64_t>() > 0, "CLIP config: '", key,
             "' must be a positive integer, got ", j.contains(key) ? j[key].dump() : "nothing");
    v = j[key].get<int64_t>();
  };
  read("vocab_size", c.vocab_size);
  read("context_length", c.context_length);
  read("width", c.width);
  read("heads", c.heads);
  read("layers", c.layers);
  read("embed_dim", c.embed_dim);
  PM_CHECK(c.width % c.heads == 0, "CLIP config: width ", c.width, " is not divisible by ", c.heads, " heads");
  return c;
}

ClipMlp::ClipMlp(int64_t width, Generator& init) {
  c_fc = &register_module("c_fc", std::make_unique<Linear>(width, 4 * width, init));
  c_proj = &register_module("c_proj", std::make_unique<Linear>(4 * width, width, init));
}

ClipResidualBlock::ClipResidualBlock(int64_t width, int64_t heads, Generator& init) {
  attn = &register_module("attn", std::make_unique<MultiheadAttention>(width, heads, 0.0f, init));
  ln_1 = &register_module("ln_1", std::make_unique<LayerNorm>(width));
  mlp = &register_module("mlp", std::make_unique<ClipMlp>(width, init));
  ln_2 = &register_module("ln_2", std::make_unique<LayerNorm>(width));
}

Tensor ClipResidualBlock::forward(const Tensor& x) const {
  Tensor h = add(x, attn->forward(ln_1->forward(x), Tensor(), Tensor(), /*causal=*/true));
  return add(h, mlp->c_proj->forward(linear_activate(*mlp->c_fc, Activation::quick_gelu, ln_2->forward(h))));
}

ClipTextModel::ClipTextModel(const ClipTextConfig& c, Generator& init) : config(c) {
  const int64_t W = c.width;
  token_embedding = &register_module("token_embedding", std::make_unique<Embedding>(c.vocab_size, W, init));
  {  // CLIP's initialisation: N(0, 0.02) tokens, N(0, 0.01) positions, N(0, W^-1/2) projection
    NoGradGuard no_grad;
    token_embedding->weight.copy_(mul(token_embedding->weight, 0.02f));
  }
  positional_embedding = register_parameter("positional_embedding", mul(Tensor::randn(Shape{c.context_length, W}, init), 0.01f));
  auto& transformer = register_module("transformer", std::make_unique<ClipTransformer>());
  for (int64_t i = 0; i < c.layers; ++i)
    blocks.push_back(&transformer.resblocks->add(std::make_unique<ClipResidualBlock>(W, c.heads, init)));
  ln_final = &register_module("ln_final", std::make_unique<LayerNorm>(W));
  text_projection = register_parameter(
      "text_projection", mul(Tensor::randn(Shape{W, c.embed_dim}, init), 1.0f / std::sqrt(static_cast<float>(W))));
}

Tensor ClipTextModel::forward(const IndexTensor& ids) const {
  PM_CHECK(ids.shape.ndim() == 2 && ids.shape[0] >= 1 && ids.shape[1] >= 1 && ids.shape[1] <= config.context_length,
           "CLIP: expected token ids (B, L) with 1 <= L <= ", config.context_length, ", got ", ids.shape.str());
  const int64_t B = ids.shape[0], L = ids.shape[1], W = config.width;
  std::vector<int64_t> rows(B);
  for (int64_t b = 0; b < B; ++b) {
    const int64_t* r = ids.values.data() + b * L;
    for (int64_t l = 0; l < L; ++l)
      PM_CHECK(r[l] >= 0 && r[l] < config.vocab_size, "CLIP: token id ", r[l], " (row ", b, ", position ", l,
               ") outside the vocabulary [0, ", config.vocab_size, ")");
    rows[b] = b * L + (std::max_element(r, r + L) - r);  // the first maximal id: EOT
  }
  Tensor x = add(token_embedding->forward(ids), narrow(positional_embedding, 0, 0, L).reshape(Shape{1, L, W}));
  for (const ClipResidualBlock* blk : blocks) x = blk->forward(x);  // (B, L, W)
  x = ln_final->forward(x);
  Tensor eot = index_select(x.reshape(Shape{B * L, W}), 0, IndexTensor(Shape{B}, rows));  // (B, W)
  return matmul(eot, text_projection);                                                    // (B, E)
}

ClipTextEncoder::ClipTextEncoder(std::shared_ptr<const Clip> clip, int64_t max_text_len)
    : clip_(std::move(clip)), max_text_len_(max_text_len) {
  PM_CHECK(clip_ && clip_->model, "CLIP text encoder: no CLIP model");
  PM_CHECK(max_text_len_ < 0 || max_text_len_ + 2 <= clip_->model->config.context_length,
           "CLIP text encoder: max_text_len ", max_text_len_, " + SOT + EOT exceeds the context ",
           clip_->model->config.context_length);
}

IndexTensor ClipTextEncoder::token_ids(const std::vector<std::string>& texts) const {
  const int64_t C = clip_->model->config.context_length, B = static_cast<int64_t>(texts.size());
  const int64_t ctx = max_text_len_ < 0 ? C : max_text_len_ + 2;
  IndexTensor out(Shape{B, C}, std::vector<int64_t>(B * C, 0));
  for (int64_t b = 0; b < B; ++b) {
    const std::vector<int64_t> t = clip_->tokenizer.tokenize(texts[b], ctx, C);
    std::copy(t.begin(), t.end(), out.values.begin() + b * C);
  }
  return out;
}

Tensor ClipTextEncoder::encode(const std::vector<std::string>& texts, std::vector<std::string>*) const {
  PM_CHECK(!texts.empty(), "CLIP text encoder: expected at least one text");
  NoGradGuard no_grad;  // CLIP is frozen
  const IndexTensor ids = token_ids(texts);
  const int64_t B = ids.shape[0], C = ids.shape[1];
  int64_t used = 1;  // the longest row up to its EOT (see clip.h: the causal mask makes the rest irrelevant)
  for (int64_t b = 0; b < B; ++b) {
    const int64_t* r = ids.values.data() + b * C;
    used = std::max<int64_t>(used, (std::max_element(r, r + C) - r) + 1);
  }
  IndexTensor cut(Shape{B, used}, std::vector<int64_t>(B * used));
  for (int64_t b = 0; b < B; ++b)
    std::copy_n(ids.values.begin() + b * C, used, cut.values.begin() + b * used);
  return clip_->model->forward(cut);
}

int64_t clip_max_text_len(const std::string& dataset) { return dataset == "humanml" || dataset == "kit" ? 20 : -1; }

std::string clip_missing_message() {
  return "this model encodes text with CLIP ViT-B/32, which is not part of its checkpoint: pass --clip CLIP.h5. "
         "Make CLIP.h5 once from OpenAI's ViT-B-32.pt and the tokenizer's bpe_simple_vocab_16e6.txt.gz with "
         "`python3 tools/convert_checkpoint.py clip ViT-B-32.pt --bpe bpe_simple_vocab_16e6.txt.gz --out CLIP.h5` "
         "(see the README, 'Official checkpoints')";
}

std::shared_ptr<const Clip> load_clip(const std::string& path) {
  PM_CHECK(std::filesystem::exists(path), "CLIP: no file at ", path, " (", clip_missing_message(), ")");
  Checkpoint ck = load_checkpoint(path);
  PM_CHECK(ck.config.value("type", "") == "clip", path, ": not a CLIP file (its config has no \"type\": \"clip\"; ",
           "an MDM checkpoint given as --clip?)");
  ClipTextConfig c = ClipTextConfig::from_json(ck.config);
  const h5::File f = h5::File::open(path);
  PM_CHECK(f.is_dataset("/bpe/merges"), path, ": no /bpe/merges (convert CLIP with tools/convert_checkpoint.py "
           "clip, which adds the tokenizer)");
  const h5::ByteArray bytes = f.read_uint8("/bpe/merges");
  std::vector<std::string> merges;
  for (size_t i = 0; i < bytes.values.size();) {
    size_t j = i;
    while (j < bytes.values.size() && bytes.values[j] != '\n') ++j;
    merges.emplace_back(reinterpret_cast<const char*>(bytes.values.data()) + i, j - i);
    i = j + 1;
  }
  PM_CHECK(static_cast<int64_t>(merges.size()) + 512 + 2 == c.vocab_size, path, ": ", merges.size(),
           " BPE merges give a vocabulary of ", merges.size() + 514, " entries, but the token embedding has ",
           c.vocab_size, " rows");
  HtmlEntities e = HtmlEntities::basic();
  if (f.has_attr("/bpe", "html")) {
    try {
      const nlohmann::json h = nlohmann::json::parse(f.get_attr<std::string>("/bpe", "html"));
      e.named = h.at("html5").get<std::map<std::string, std::string>>();
      for (const auto& [code, text] : h.at("invalid_charrefs").items())
        e.invalid_charrefs[code_point(code, path)] = text.get<std::string>();
      e.invalid_codepoints = h.at("invalid_codepoints").get<std::vector<uint32_t>>();
    } catch (const nlohmann::json::exception& ex) {
      throw Error(path + ": /bpe's html tables are not what the converter writes: " + ex.what());
    }
    std::sort(e.invalid_codepoints.begin(), e.invalid_codepoints.end());
  }
  auto clip = std::make_shared<Clip>(Clip{ClipTokenizer(merges, std::move(e)), nullptr, path});
  Generator init(0);
  clip->model = std::make_unique<ClipTextModel>(c, init);
  clip->model->load_state_dict(ck.state_dict, {}, path);
  clip->model->eval();
  return clip;
}

}  // namespace pm::nn
