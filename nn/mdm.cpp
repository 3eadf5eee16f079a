// MDM's forward pass (spec §1.2). Dimension letters: B, T frames, F features, D width.
#include "nn/mdm.h"

#include "nn/config_json.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>

namespace pm::nn {

namespace {
template <class V>
void read(const nlohmann::json& j, const char* key, V& out) { read_config_key(j, key, out, "MDM config"); }
const char* kKnownKeys[] = {"arch", "latent_dim", "layers", "heads", "ff_size", "dropout", "activation", "njoints",
                            "nfeats", "data_rep", "cond_mode", "dataset", "clip_dim", "cond_mask_prob",
                            "mask_frames", "norm_first", "text_encoder", "trans_emb"};
}  // namespace

nlohmann::json MdmConfig::to_json() const {
  nlohmann::json j = extra.is_object() ? extra : nlohmann::json::object();
  j["arch"] = arch;
  j["latent_dim"] = latent_dim;
  j["layers"] = layers;
  j["heads"] = heads;
  j["ff_size"] = ff_size;
  j["dropout"] = dropout;
  j["activation"] = activation;
  j["njoints"] = njoints;
  j["nfeats"] = nfeats;
  j["data_rep"] = data_rep;
  j["cond_mode"] = cond_mode;
  j["dataset"] = dataset;
  j["clip_dim"] = clip_dim;
  j["cond_mask_prob"] = cond_mask_prob;
  j["mask_frames"] = mask_frames;
  j["norm_first"] = norm_first;
  if (trans_emb) j["trans_emb"] = true;  // absent: false, so files without it keep their bytes
  j["text_encoder"] = text_encoder;
  return j;
}

MdmConfig MdmConfig::from_json(const nlohmann::json& j) {
  PM_CHECK(j.is_object(), "MDM config: expected a JSON object, got ", j.type_name());
  MdmConfig c;
  read(j, "arch", c.arch);
  read(j, "latent_dim", c.latent_dim);
  read(j, "layers", c.layers);
  read(j, "heads", c.heads);
  read(j, "ff_size", c.ff_size);
  read(j, "dropout", c.dropout);
  read(j, "activation", c.activation);
  read(j, "njoints", c.njoints);
  read(j, "nfeats", c.nfeats);
  read(j, "data_rep", c.data_rep);
  read(j, "cond_mode", c.cond_mode);
  read(j, "dataset", c.dataset);
  read(j, "clip_dim", c.clip_dim);
  read(j, "cond_mask_prob", c.cond_mask_prob);
  read(j, "mask_frames", c.mask_frames);
  read(j, "norm_first", c.norm_first);
  read(j, "trans_emb", c.trans_emb);
  if (j.contains("text_encoder")) c.text_encoder = j.at("text_encoder");
  c.extra = j;
  for (const char* k : kKnownKeys) c.extra.erase(k);
  PM_CHECK(c.arch == "trans_enc", "MDM config: arch '", c.arch, "' is not supported (expected trans_enc)");
  PM_CHECK(c.latent_dim > 0 && c.heads > 0 && c.latent_dim % c.heads == 0, "MDM config: latent_dim ", c.latent_dim,
           " must be a positive multiple of heads ", c.heads);
  PM_CHECK(c.layers > 0 && c.ff_size > 0 && c.njoints > 0 && c.nfeats > 0 && c.clip_dim > 0,
           "MDM config: layers, ff_size, njoints, nfeats and clip_dim must be positive");
  PM_CHECK(c.dropout >= 0.0f && c.dropout < 1.0f, "MDM config: dropout must be in [0, 1), got ", c.dropout);
  PM_CHECK(c.cond_mask_prob >= 0.0f && c.cond_mask_prob <= 1.0f, "MDM config: cond_mask_prob must be in [0, 1], got ",
           c.cond_mask_prob);
  PM_CHECK(c.cond_mode == "text" || c.cond_mode == "no_cond", "MDM config: cond_mode '", c.cond_mode,
           "' is not supported (expected text or no_cond)");
  parse_activation(c.activation);
  if (!c.text_encoder.is_null()) {
    const BuiltinTextOptions t = BuiltinTextOptions::from_json(c.text_encoder);
    PM_CHECK(t.output_dim == c.clip_dim, "MDM config: the built-in text encoder's output_dim ", t.output_dim,
             " must equal clip_dim ", c.clip_dim);
  }
  return c;
}

Mdm::Mdm(const MdmConfig& c, Generator& init, int64_t split_at) : config(c), split(split_at) {
  PM_CHECK(split_at <= c.layers, "MDM: cannot split ", c.layers, " layers after layer ", split_at);
  const int64_t D = c.latent_dim;
  auto& input_process = register_module("input_process", std::make_unique<ModuleList>());
  const int64_t in = c.input_feats() + (c.trans_emb ? MdmConfig::kTransEmbDim : 0);
  pose_embedding = &input_process.add_named("poseEmbedding", std::make_unique<Linear>(in, D, init));
  sequence_pos_encoder = &register_module("sequence_pos_encoder", std::make_unique<PositionalEncoding>(D, c.dropout));
  EncoderLayerOptions lo;
  lo.d = D;
  lo.heads = c.heads;
  lo.ff = c.ff_size;
  lo.dropout = c.dropout;
  lo.activation = parse_activation(c.activation);
  lo.norm_first = c.norm_first;
  if (split < 0) {
    encoder = &register_module("seqTransEncoder", std::make_unique<TransformerEncoder>(lo, static_cast<int>(c.layers), init));
  } else {
    encoder_start = &register_module("seqTransEncoder_start",
                                     std::make_unique<TransformerEncoder>(lo, static_cast<int>(split), init));
    encoder_end = &register_module("seqTransEncoder_end",
                                   std::make_unique<TransformerEncoder>(lo, static_cast<int>(c.layers - split), init));
  }
  embed_timestep = &register_module("embed_timestep", std::make_unique<TimestepEmbedder>(D, *sequence_pos_encoder, init));
  embed_text = c.cond_mode == "text" ? &register_module("embed_text", std::make_unique<Linear>(c.clip_dim, D, init)) : nullptr;
  auto& output_process = register_module("output_process", std::make_unique<ModuleList>());
  pose_final = &output_process.add_named("poseFinal", std::make_unique<Linear>(D, c.input_feats(), init));
  if (c.trans_emb)
    emb_trans = &register_module("emb_trans_or_not", std::make_unique<Embedding>(2, MdmConfig::kTransEmbDim, init));
  if (!c.text_encoder.is_null())
    text_encoder_ = &register_module(
        "text_encoder", std::make_unique<BuiltinTextEncoder>(BuiltinTextOptions::from_json(c.text_encoder), init));
}

Tensor Mdm::encode_text(const std::vector<std::string>& texts, std::vector<std::string>* unknown) const {
  if (text_encoder_) return text_encoder_->encode(texts, unknown);
  PM_CHECK(config.cond_mode == "text", "MDM: this model takes no text (cond_mode ", config.cond_mode, ")");
  PM_CHECK(clip_encoder_ != nullptr, "MDM: ", clip_missing_message());
  return clip_encoder_->encode(texts, unknown);
}

void Mdm::attach_clip(std::shared_ptr<const Clip> clip) {
  if (!uses_clip()) return;
  PM_CHECK(clip != nullptr, "MDM: ", clip_missing_message());
  PM_CHECK(clip->model->config.embed_dim == config.clip_dim, "MDM: the model expects ", config.clip_dim,
           "-wide text embeddings, but ", clip->path, " gives ", clip->model->config.embed_dim);
  clip_encoder_ = std::make_shared<ClipTextEncoder>(std::move(clip), clip_max_text_len(config.dataset));
}

void attach_clip(Mdm& m, const std::string& clip_path) {
  if (clip_path.empty() || !m.uses_clip()) return;
  static std::mutex mu;
  static std::map<std::string, std::shared_ptr<const Clip>> cache;
  std::shared_ptr<const Clip> clip;
  {
    std::lock_guard<std::mutex> lock(mu);
    auto& slot = cache[std::filesystem::absolute(clip_path).lexically_normal().string()];
    if (!slot) slot = load_clip(clip_path);
    clip = slot;
  }
  m.attach_clip(std::move(clip));
}

Tensor Mdm::condition(const IndexTensor& t, const Tensor& text, const std::vector<uint8_t>& uncond, int64_t B,
                      Tensor* keep_out) const {
  PM_CHECK(t.shape == Shape{B}, "MDM: expected timesteps of shape [", B, "], got ", t.shape);
  Tensor emb = embed_timestep->forward(t);  // (B, D)
  if (keep_out) *keep_out = Tensor::zeros(Shape{B, 1});
  if (!embed_text) return emb;
  PM_CHECK(text.defined() && text.shape() == (Shape{B, config.clip_dim}), "MDM: expected a text embedding of shape [",
           B, ", ", config.clip_dim, "], got ", text.defined() ? text.shape().str() : "none");
  PM_CHECK(uncond.empty() || static_cast<int64_t>(uncond.size()) == B, "MDM: expected ", B, " uncond flags, got ",
           uncond.size());
  // mask_cond: a row keeps its condition unless forced unconditional or, in training, dropped
  // with probability cond_mask_prob.
  Tensor keep = Tensor::ones(Shape{B, 1});
  if (training() && config.cond_mask_prob > 0.0f) generator().bernoulli(keep.data(), B, 1.0f - config.cond_mask_prob);
  for (int64_t b = 0; b < static_cast<int64_t>(uncond.size()); ++b)
    if (uncond[b]) keep.data()[b] = 0.0f;
  if (keep_out) *keep_out = keep.clone();
  return add(emb, embed_text->forward(mask_mul(text, keep)));
}

Tensor Mdm::embed_sequence(const Tensor& x_t, const Tensor& emb, const Tensor& transition) const {
  const int64_t F = config.input_feats(), D = config.latent_dim;
  PM_CHECK(x_t.ndim() == 3 && x_t.size(2) == F, "MDM: expected x_t of shape (B, T, ", F, "), got ", x_t.shape());
  const int64_t B = x_t.size(0), T = x_t.size(1);
  PM_CHECK(T + 1 <= sequence_pos_encoder->pe.size(0), "MDM: ", T, " frames exceed the positional table");
  PM_CHECK(emb.shape() == (Shape{B, D}), "MDM: expected a condition token of shape [", B, ", ", D, "], got ", emb.shape());
  Tensor x;
  if (emb_trans) {
    PM_CHECK(!transition.defined() || transition.shape() == (Shape{B, T}), "MDM: expected transition flags of shape [",
             B, ", ", T, "], got ", transition.defined() ? transition.shape().str() : "none");
    std::vector<int64_t> flags(static_cast<size_t>(B * T), 0);
    for (int64_t i = 0; transition.defined() && i < B * T; ++i) {
      const float v = transition.data()[i];
      PM_CHECK(v == 0.0f || v == 1.0f, "MDM: transition flags must be 0 or 1, got ", v, " at row ", i / T, ", frame ", i % T);
      flags[static_cast<size_t>(i)] = v == 1.0f;
    }
    const Tensor flag_emb = emb_trans->forward(IndexTensor(Shape{B, T}, std::move(flags)));  // (B, T, 4)
    x = pose_embedding->forward(concat({x_t, flag_emb}, 2));                                // (B, T, D)
  } else {
    x = pose_embedding->forward(x_t);  // (B, T, D)
  }
  return sequence_pos_encoder->forward(concat({emb.reshape(Shape{B, 1, D}), x}, 1));  // (B, T+1, D)
}

Tensor Mdm::run_layers(const Tensor& seq, int64_t begin, int64_t end, const Tensor& kpm) const {
  PM_CHECK(0 <= begin && begin <= end && end <= config.layers, "MDM: layer range [", begin, ", ", end,
           ") is outside the ", config.layers, " layers");
  if (encoder) return encoder->forward_range(seq, static_cast<int>(begin), static_cast<int>(end), Tensor(), kpm);
  Tensor h = seq;
  if (begin < split)
    h = encoder_start->forward_range(h, static_cast<int>(begin), static_cast<int>(std::min(end, split)), Tensor(), kpm);
  if (end > split)
    h = encoder_end->forward_range(h, static_cast<int>(std::max(begin, split) - split), static_cast<int>(end - split),
                                   Tensor(), kpm);
  return h;
}

Tensor Mdm::output(const Tensor& h) const { return pose_final->forward(narrow(h, 1, 1, h.size(1) - 1)); }

Tensor Mdm::forward(const Tensor& x_t, const IndexTensor& t, const Tensor& text, const std::vector<uint8_t>& uncond,
                    const std::vector<int64_t>& lengths, const Tensor& transition) const {
  const int64_t F = config.input_feats();
  PM_CHECK(x_t.ndim() == 3 && x_t.size(2) == F, "MDM: expected x_t of shape (B, T, ", F, "), got ", x_t.shape());
  const int64_t B = x_t.size(0), T = x_t.size(1);
  const Tensor seq = embed_sequence(x_t, condition(t, text, uncond, B), transition);
  Tensor kpm;
  if (config.mask_frames) {
    PM_CHECK(static_cast<int64_t>(lengths.size()) == B, "MDM: mask_frames needs ", B, " lengths, got ", lengths.size());
    kpm = Tensor::zeros(Shape{B, T + 1});  // the condition token (position 0) is never masked
    for (int64_t b = 0; b < B; ++b)
      for (int64_t f = lengths[b]; f < T; ++f) kpm.data()[b * (T + 1) + 1 + f] = 1.0f;
  }
  return output(run_layers(seq, 0, config.layers, kpm));  // (B, T, F)
}

namespace {
void check_pe_table(const Tensor& stored, const std::string& key, const std::string& path) {
  const Tensor want = PositionalEncoding::make_table(stored.size(0), stored.size(2));
  double worst = 0.0;
  int64_t at = 0;
  for (int64_t i = 0; i < stored.numel(); ++i) {
    const double d = std::abs(static_cast<double>(stored.data()[i]) - want.data()[i]);
    if (d > worst) worst = d, at = i;
  }
  PM_CHECK(worst <= 1e-3, path, ": ", key, " is not MDM's sinusoidal table (differs by ", worst, " at position ",
           at / stored.size(2), ", channel ", at % stored.size(2), "; expected at most 1e-3)");
}
}  // namespace

void check_pe_tables(const NamedTensors& state, const std::string& path) {
  for (const auto& [key, t] : state)
    for (const auto& pe_key : Mdm::regenerable_keys())
      if (key == pe_key) check_pe_table(t, key, path);
}

int64_t drop_regenerable_tables(Checkpoint& ck) {
  Generator init(0);
  const Mdm fresh(MdmConfig::from_json(ck.config), init);  // its tables are what a load of a file without them keeps
  const NamedTensors buffers = fresh.state_dict();
  int64_t dropped = 0;
  for (const auto& key : Mdm::regenerable_keys()) {
    const auto made = std::find_if(buffers.begin(), buffers.end(), [&](const auto& kv) { return kv.first == key; });
    const auto stored = std::find_if(ck.state_dict.begin(), ck.state_dict.end(), [&](const auto& kv) { return kv.first == key; });
    if (made == buffers.end() || stored == ck.state_dict.end()) continue;
    if (made->second.shape() != stored->second.shape() || made->second.to_vector() != stored->second.to_vector()) continue;
    ck.state_dict.erase(stored);
    ++dropped;
  }
  return dropped;
}

std::unique_ptr<Mdm> mdm_from_checkpoint(const Checkpoint& ck, const std::string& path) {
  PM_CHECK(!(ck.config.is_object() && ck.config.contains("multi_backbone_split")), path,
           ": is a ComMDM (two-person) checkpoint; this command needs a single-person prior (`priormdm two-person` "
           "samples ComMDM checkpoints)");
  MdmConfig cfg;
  try {
    cfg = MdmConfig::from_json(ck.config);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  Generator init(0);  // every parameter is overwritten by the load
  auto m = std::make_unique<Mdm>(cfg, init);
  m->load_state_dict(ck.state_dict, Mdm::regenerable_keys(), path);
  check_pe_tables(ck.state_dict, path);
  // Both names refer to one table; a file holding both keeps the last one read.
  return m;
}

std::unique_ptr<Mdm> load_mdm(const std::string& path, Checkpoint* ckpt_out) {
  Checkpoint ck = load_checkpoint(path);
  auto m = mdm_from_checkpoint(ck, path);
  if (ckpt_out) *ckpt_out = std::move(ck);
  return m;
}

std::unique_ptr<Mdm> with_transition_embedding(const Mdm& source, Generator& init) {
  PM_CHECK(!source.config.trans_emb, "MDM: the model already has a transition embedding (trans_emb)");
  MdmConfig c = source.config;
  c.trans_emb = true;
  auto m = std::make_unique<Mdm>(c, init, source.split);
  NamedTensors state = source.state_dict();
  const int64_t F = c.input_feats(), W = F + MdmConfig::kTransEmbDim;
  for (auto& [key, value] : state) {
    if (key != "input_process.poseEmbedding.weight") continue;
    const int64_t D = value.size(0);
    Tensor wide = Tensor::zeros(Shape{D, W});
    for (int64_t r = 0; r < D; ++r) std::copy_n(value.data() + r * F, F, wide.data() + r * W);
    value = wide;
  }
  for (const auto& [key, value] : m->state_dict())
    if (key == "emb_trans_or_not.weight") state.emplace_back(key, value.clone());
  m->load_state_dict(state, {}, "with_transition_embedding");
  return m;
}

void save_mdm(const std::string& path, const Mdm& m, const NamedTensors& optimizer, int64_t step) {
  Checkpoint ck;
  ck.state_dict = m.state_dict();
  ck.config = m.config.to_json();
  ck.optimizer = optimizer;
  ck.step = step;
  save_checkpoint(path, ck);
}

}  // namespace pm::nn
