// See commdm.h. Dimension letters: P persons, B batch, T frames, F features, D width.
#include "nn/commdm.h"

#include "nn/config_json.h"
#include "nn/noise_schedule.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <cctype>

namespace pm::nn {

namespace {
const char* kComKeys[] = {"multi_backbone_split", "multi_func", "multi_num_layers", "predict_6dof",
                          "multi_heads",          "multi_ff_size", "multi_dropout", "prior_dropout",
                          "canon_gain",           "person_roles",  "block_words",   "canon_sigma"};

template <class V>
void read(const nlohmann::json& j, const char* key, V& out) { read_config_key(j, key, out, "ComMDM config"); }

// The mean of the others' tensors (the other one itself for P = 2, so P = 2 is the original exactly).
Tensor mean_of_others(const std::vector<Tensor>& xs, size_t p) {
  Tensor acc;
  for (size_t q = 0; q < xs.size(); ++q)
    if (q != p) acc = acc.defined() ? add(acc, xs[q]) : xs[q];
  return xs.size() == 2 ? acc : mul(acc, 1.0f / static_cast<float>(xs.size() - 1));
}
}  // namespace

nlohmann::json ComMdmConfig::to_json() const {
  nlohmann::json j = prior.to_json();
  j["multi_backbone_split"] = split;
  j["multi_func"] = func;
  j["multi_num_layers"] = layers;
  j["predict_6dof"] = true;
  j["multi_heads"] = heads;
  j["multi_ff_size"] = ff_size;
  j["multi_dropout"] = dropout;
  j["prior_dropout"] = prior_dropout;
  j["canon_gain"] = canon_gain;
  if (person_roles) j["person_roles"] = true;  // absent: the original's block, as converted files have it
  if (canon_sigma > 0.0f) j["canon_sigma"] = canon_sigma;  // absent: 0, the original's
  if (!block_words.empty()) j["block_words"] = block_words;
  return j;
}

ComMdmConfig ComMdmConfig::from_json(const nlohmann::json& j) {
  PM_CHECK(j.is_object(), "ComMDM config: expected a JSON object, got ", j.type_name());
  nlohmann::json base = j;
  for (const char* k : kComKeys) base.erase(k);
  ComMdmConfig c;
  c.prior = MdmConfig::from_json(base);
  c.split = c.prior.layers;
  read(j, "multi_backbone_split", c.split);
  read(j, "multi_func", c.func);
  read(j, "multi_num_layers", c.layers);
  read(j, "multi_heads", c.heads);
  read(j, "multi_ff_size", c.ff_size);
  read(j, "multi_dropout", c.dropout);
  read(j, "prior_dropout", c.prior_dropout);
  read(j, "canon_gain", c.canon_gain);
  read(j, "person_roles", c.person_roles);
  read(j, "canon_sigma", c.canon_sigma);
  if (j.contains("block_words")) {
    PM_CHECK(j["block_words"].is_array(), "ComMDM config: block_words must be an array of words, got ",
             j["block_words"].type_name());
    for (const auto& w : j["block_words"]) {
      PM_CHECK(w.is_string() && !w.get<std::string>().empty(), "ComMDM config: block_words must hold non-empty strings, got ", w.dump());
      c.block_words.push_back(w.get<std::string>());
    }
  }
  bool six_dof = true;
  read(j, "predict_6dof", six_dof);
  PM_CHECK(six_dof, "ComMDM config: predict_6dof must be true (the original crashes without the canon head, spec §5.1)");
  c.validate();
  return c;
}

void ComMdmConfig::validate() const {
  PM_CHECK(split > 0 && split <= prior.layers, "ComMDM config: multi_backbone_split must be in [1, ",
           prior.layers, "] (the prior's layers), got ", split);
  const std::vector<std::string> funcs = {"in_both_out_cur", "in_both_out_cond", "in_both_out_direct",
                                          "in_other_out_cur", "in_other_out_cond", "in_other_out_direct"};
  PM_CHECK(std::find(funcs.begin(), funcs.end(), func) != funcs.end(), "ComMDM config: multi_func '", func,
           "' is not one of in_both_out_cur, in_both_out_cond, in_both_out_direct, in_other_out_cur, "
           "in_other_out_cond, in_other_out_direct");
  PM_CHECK(layers > 0 && heads > 0 && ff_size > 0 && prior.latent_dim % heads == 0,
           "ComMDM config: multi_num_layers, multi_heads and multi_ff_size must be positive, and latent_dim ",
           prior.latent_dim, " a multiple of multi_heads ", heads);
  PM_CHECK(dropout >= 0.0f && dropout < 1.0f, "ComMDM config: multi_dropout must be in [0, 1), got ", dropout);
  PM_CHECK(std::isfinite(canon_gain) && canon_gain > 0.0f, "ComMDM config: canon_gain must be a positive number, got ",
           canon_gain);
  PM_CHECK(std::isfinite(canon_sigma) && canon_sigma >= 0.0f, "ComMDM config: canon_sigma must be 0 (off) or a "
           "positive number, got ", canon_sigma);
  PM_CHECK(prior.input_feats() > ComMdm::kCanon, "ComMDM config: the motion needs more than ", ComMdm::kCanon,
           " features for the canon frame");
  PM_CHECK(!prior.mask_frames, "ComMDM: the prior was trained with mask_frames (a key-padding mask over padded frames); "
           "ComMDM attends over every frame as the original does, so it needs a prior trained without it");
}

MultiPersonBlock::MultiPersonBlock(const ComMdmConfig& c, Generator& init) {
  const int64_t D = c.prior.latent_dim;
  // PyTorch registers in this order: canon_agg, canon_out, aggregation, model.
  canon_agg = &register_module("canon_agg", std::make_unique<Linear>(2 * ComMdm::kCanon, D, init));
  canon_out = &register_module("canon_out", std::make_unique<Linear>(D, ComMdm::kCanon, init));
  if (c.in_both()) aggregation = &register_module("aggregation", std::make_unique<Linear>(2 * D, D, init));
  EncoderLayerOptions lo;
  lo.d = D;
  lo.heads = c.heads;
  lo.ff = c.ff_size;
  lo.dropout = c.dropout;
  lo.activation = Activation::gelu;
  model = &register_module("model", std::make_unique<TransformerEncoder>(lo, static_cast<int>(c.layers), init));
  if (c.person_roles) role_emb = &register_module("role_emb", std::make_unique<Embedding>(2, D, init));  // last: the rest inits as without
  if (!c.block_words.empty())
    words = &register_module("words", std::make_unique<Linear>(static_cast<int64_t>(c.block_words.size()), D, init));
}

ComMdm::ComMdm(const ComMdmConfig& c, Generator& init) : Mdm((c.validate(), c.prior), init, c.split), com_config(c) {
  multi_person = &register_module("multi_person", std::make_unique<MultiPersonBlock>(c, init));
  freeze_prior();
}

void ComMdm::freeze_prior() {
  set_trainable("", false);
  set_trainable("multi_person.", true);
}

void ComMdm::train(bool on) {
  Module::train(on);
  if (!on || com_config.prior_dropout) return;
  // Back to eval for everything but the block; the root keeps its flag, so the condition is still
  // dropped with cond_mask_prob (training, not the prior's dropout).
  Module::train(false);
  multi_person->train(true);
  set_training_flag(true);
}

std::vector<Tensor> ComMdm::forward_persons(const std::vector<Tensor>& x_t, const IndexTensor& t, const Tensor& text,
                                            const std::vector<uint8_t>& uncond, const std::vector<int>& which,
                                            const std::vector<std::vector<int64_t>>& roles, const Tensor& words) const {
  const int64_t F = config.input_feats(), D = config.latent_dim;
  const size_t P = x_t.size();
  PM_CHECK(P >= 2, "ComMDM: expected at least 2 persons, got ", P);
  for (size_t p = 0; p < P; ++p) {
    PM_CHECK(x_t[p].ndim() == 3 && x_t[p].size(2) == F && x_t[p].size(1) >= 2, "ComMDM: expected person ", p,
             "'s x_t of shape (B, 1+T, ", F, ") with the canon frame first, got ", x_t[p].shape());
    PM_CHECK(x_t[p].shape() == x_t[0].shape(), "ComMDM: every person needs the same shape; person 0 has ",
             x_t[0].shape(), ", person ", p, " has ", x_t[p].shape());
  }
  const int64_t B = x_t[0].size(0), T = x_t[0].size(1) - 1;
  std::vector<int> out_persons = which;
  if (out_persons.empty())
    for (size_t p = 0; p < P; ++p) out_persons.push_back(static_cast<int>(p));
  for (int p : out_persons) PM_CHECK(p >= 0 && static_cast<size_t>(p) < P, "ComMDM: no person ", p, " of ", P);
  const int64_t V = static_cast<int64_t>(com_config.block_words.size());
  PM_CHECK(!words.defined() || (V > 0 && words.shape() == (Shape{B, V})), "ComMDM: expected a bag of words of shape [",
           B, ", ", V, "] (block_words), got ", words.shape());
  Tensor keep;  // the rows whose text the condition kept: the bag of words is dropped with it
  const Tensor emb = condition(t, text, uncond, B, &keep);  // one token for every person
  const Tensor bag = multi_person->words == nullptr ? Tensor()
                     : words.defined()              ? multi_person->words->forward(mask_mul(words, keep))
                                                    : multi_person->words->forward(Tensor::zeros(Shape{B, V}));
  PM_CHECK(roles.empty() || roles.size() == P, "ComMDM: expected roles for all ", P, " persons, got ", roles.size());
  for (const auto& r : roles) {
    PM_CHECK(static_cast<int64_t>(r.size()) == B, "ComMDM: expected a role per row (", B, "), got ", r.size());
    for (int64_t v : r) PM_CHECK(v == 0 || v == 1, "ComMDM: a role is 0 (the canon frame's owner) or 1, got ", v);
  }

  // canon_sigma: the preconditioning's per-row factors (B, 1), from ᾱ at each row's t.
  Tensor c_in, c_skip, c_out;
  if (com_config.canon_sigma > 0.0f) {
    const nlohmann::json& e = config.extra;  // the process the prior was trained with (null: the original's default)
    const int64_t steps = e.is_object() ? e.value("diffusion_steps", int64_t{1000}) : 1000;
    const std::vector<double> ab =
        alphas_cumprod(e.is_object() ? e.value("noise_schedule", std::string("cosine")) : "cosine", steps);
    const double s2 = static_cast<double>(com_config.canon_sigma) * com_config.canon_sigma;
    c_in = Tensor::empty(Shape{B, 1}), c_skip = Tensor::empty(Shape{B, 1}), c_out = Tensor::empty(Shape{B, 1});
    for (int64_t b = 0; b < B; ++b) {
      const int64_t tb = t.values[static_cast<size_t>(b)];
      PM_CHECK(tb >= 0 && tb < steps, "ComMDM: timestep ", tb, " outside the process's ", steps, " steps");
      const double a = ab[static_cast<size_t>(tb)], v = a * s2 + 1.0 - a;
      c_in.data()[b] = static_cast<float>(1.0 / std::sqrt(v));
      c_skip.data()[b] = static_cast<float>(std::sqrt(a) * s2 / v);
      c_out.data()[b] = static_cast<float>(std::sqrt(s2 * (1.0 - a) / v));
    }
  }
  std::vector<Tensor> mid(P), canon(P), canon_in(P);
  for (size_t p = 0; p < P; ++p) {
    canon[p] = reshape(narrow(narrow(x_t[p], 1, 0, 1), 2, 0, kCanon), {B, kCanon});
    canon_in[p] = c_in.defined() ? mul(canon[p], c_in) : canon[p];
    mid[p] = run_layers(embed_sequence(narrow(x_t[p], 1, 1, T), emb), 0, split);  // (B, T+1, D)
  }
  const std::string out_kind = com_config.out();
  std::vector<Tensor> out;
  for (int p : out_persons) {
    const size_t pp = static_cast<size_t>(p);
    const Tensor other = mean_of_others(mid, pp);
    Tensor x = com_config.in_both() ? multi_person->aggregation->forward(concat({mid[pp], other}, 2)) : other;
    Tensor c = multi_person->canon_agg->forward(concat({canon_in[pp], mean_of_others(canon_in, pp)}, 1));
    if (multi_person->role_emb != nullptr) {
      const std::vector<int64_t> role = roles.empty() ? std::vector<int64_t>(static_cast<size_t>(B), p == 0 ? 0 : 1) : roles[pp];
      c = add(c, multi_person->role_emb->forward(IndexTensor(Shape{B}, role)));
    }
    if (bag.defined()) c = add(c, bag);
    const Tensor y = multi_person->model->forward(concat({reshape(c, {B, 1, D}), x}, 1));  // (B, T+2, D)
    Tensor canon_pred = multi_person->canon_out->forward(reshape(narrow(y, 1, 0, 1), {B, D}));  // (B, 4)
    if (c_skip.defined()) canon_pred = add(mul(canon[pp], c_skip), mul(canon_pred, c_out));
    Tensor h = mid[pp];
    if (out_kind == "cur") {
      h = add(h, narrow(y, 1, 1, T + 1));
    } else if (out_kind == "cond") {
      h = concat({add(narrow(h, 1, 0, 1), narrow(y, 1, 1, 1)), narrow(h, 1, 1, T)}, 1);
    }
    h = run_layers(h, split, config.layers);
    const Tensor canon_frame = reshape(pad(canon_pred, {0, F - kCanon}), {B, 1, F});
    out.push_back(concat({canon_frame, output(h)}, 1));  // (B, 1+T, F)
  }
  return out;
}

std::vector<std::string> caption_words(const std::string& text) {
  std::vector<std::string> out;
  std::string cur;
  for (const char ch : text) {
    const unsigned char u = static_cast<unsigned char>(ch);
    if (std::isalnum(u)) cur += static_cast<char>(std::tolower(u));
    else if (!cur.empty()) out.push_back(cur), cur.clear();
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

Tensor ComMdm::bag_of_words(const std::vector<std::string>& texts) const {
  const auto& vocab = com_config.block_words;
  if (vocab.empty()) return Tensor();
  std::map<std::string, int64_t> index;
  for (size_t k = 0; k < vocab.size(); ++k) index.emplace(vocab[k], static_cast<int64_t>(k));
  const int64_t B = static_cast<int64_t>(texts.size()), V = static_cast<int64_t>(vocab.size());
  Tensor bag = Tensor::zeros(Shape{B, V});
  for (int64_t b = 0; b < B; ++b) {
    const std::vector<std::string> w = caption_words(texts[static_cast<size_t>(b)]);
    for (const auto& word : w) {
      const auto it = index.find(word);
      if (it != index.end()) bag.data()[b * V + it->second] += 1.0f / static_cast<float>(w.size());
    }
  }
  return bag;
}

namespace {
// Splits "<prefix><k>.<name>" into k and ".<name>"; false when key does not start with prefix.
// Throws for a key that starts with it but has no layer number.
bool layer_key(const std::string& key, const std::string& prefix, int64_t& k, std::string& tail) {
  if (key.rfind(prefix, 0) != 0) return false;
  const std::string rest = key.substr(prefix.size());
  const size_t dot = rest.find('.');
  PM_CHECK(dot != std::string::npos && dot > 0 && rest.find_first_not_of("0123456789") == dot, "ComMDM: unexpected key ",
           key, " (expected ", prefix, "<k>.<name>)");
  k = std::stoll(rest.substr(0, dot));
  tail = rest.substr(dot);
  return true;
}
}  // namespace

NamedTensors split_prior_state(const NamedTensors& prior, int64_t split) {
  NamedTensors out;
  for (const auto& [key, t] : prior) {
    int64_t k = 0;
    std::string tail;
    if (!layer_key(key, "seqTransEncoder.layers.", k, tail)) {
      out.emplace_back(key, t);
      continue;
    }
    out.emplace_back(k < split ? "seqTransEncoder_start.layers." + std::to_string(k) + tail
                               : "seqTransEncoder_end.layers." + std::to_string(k - split) + tail,
                     t);
  }
  return out;
}

void scale_canon(Tensor& x, float factor) {
  PM_CHECK(x.ndim() == 3 && x.size(1) >= 1 && x.size(2) >= ComMdm::kCanon, "scale_canon: expected (B, 1+T, F) with F >= ",
           ComMdm::kCanon, ", got ", x.shape());
  if (factor == 1.0f) return;
  const int64_t per = x.size(1) * x.size(2);
  for (int64_t b = 0; b < x.size(0); ++b)
    for (int64_t k = 0; k < ComMdm::kCanon; ++k) x.data()[b * per + k] *= factor;
}

std::unique_ptr<ComMdm> commdm_from_prior(const std::string& prior_path, ComMdmConfig c, Generator& init) {
  Checkpoint ck = load_checkpoint(prior_path);
  PM_CHECK(!ComMdmConfig::is_commdm(ck.config), prior_path,
           ": is already a ComMDM checkpoint; expected a single-person prior");
  try {
    c.prior = MdmConfig::from_json(ck.config);
  } catch (const Error& e) {
    throw Error(prior_path + ": " + e.what());
  }
  if (c.split <= 0) c.split = c.prior.layers;
  PM_CHECK(c.split <= c.prior.layers, prior_path, ": the prior has ", c.prior.layers,
           " layers; cannot split after layer ", c.split);
  auto m = std::make_unique<ComMdm>(c, init);
  // Every prior weight, renamed; the block's parameters keep their fresh values.
  NamedTensors state = split_prior_state(ck.state_dict, c.split);
  for (const auto& [key, t] : m->multi_person->state_dict()) state.emplace_back("multi_person." + key, t);
  m->load_state_dict(state, Mdm::regenerable_keys(), prior_path);
  check_pe_tables(ck.state_dict, prior_path);
  m->freeze_prior();
  return m;
}

std::string prior_fingerprint(const NamedTensors& prior_state) {
  uint64_t h = 1469598103934665603ull;
  auto mix = [&](const void* p, size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  };
  std::vector<std::pair<std::string, Tensor>> sorted(prior_state.begin(), prior_state.end());
  std::sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  const auto regen = Mdm::regenerable_keys();
  for (const auto& [key, t] : sorted) {
    if (std::find(regen.begin(), regen.end(), key) != regen.end()) continue;
    mix(key.data(), key.size());
    for (int64_t d = 0; d < t.ndim(); ++d) {
      const int64_t n = t.size(d);
      mix(&n, sizeof n);
    }
    mix(t.data(), sizeof(float) * static_cast<size_t>(t.numel()));
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(h));
  return hex;
}

namespace {
// A prior's state back from its renamed ComMDM keys (the inverse of split_prior_state).
NamedTensors unsplit_prior_state(const NamedTensors& state, int64_t split) {
  NamedTensors out;
  for (const auto& [key, t] : state) {
    if (key.rfind("multi_person.", 0) == 0) continue;
    std::string k = key, tail;
    int64_t layer = 0;
    if (layer_key(key, "seqTransEncoder_start.layers.", layer, tail))
      k = "seqTransEncoder.layers." + std::to_string(layer) + tail;
    else if (layer_key(key, "seqTransEncoder_end.layers.", layer, tail))
      k = "seqTransEncoder.layers." + std::to_string(layer + split) + tail;
    out.emplace_back(k, t);
  }
  return out;
}
}  // namespace

Checkpoint block_only_checkpoint(const Checkpoint& ck, const std::string& prior_path, const std::string& out_dir) {
  PM_CHECK(ComMdmConfig::is_commdm(ck.config), "pack --prior-file: the input is not a ComMDM checkpoint");
  PM_CHECK(!ck.config.contains("prior_file"), "pack --prior-file: the input is already block-only");
  const ComMdmConfig c = ComMdmConfig::from_json(ck.config);
  const Checkpoint prior = load_checkpoint(prior_path);
  const std::string want = prior_fingerprint(prior.state_dict);
  const std::string have = prior_fingerprint(unsplit_prior_state(ck.state_dict, c.split));
  PM_CHECK(want == have, "pack --prior-file: ", prior_path, "'s weights are not the prior inside this ComMDM (fingerprint ",
           want, ", the ComMDM's prior ", have, ")");
  Checkpoint out = ck;
  out.state_dict.clear();
  for (const auto& [key, t] : ck.state_dict)
    if (key.rfind("multi_person.", 0) == 0) out.state_dict.emplace_back(key, t);
  out.config["prior_file"] = std::filesystem::relative(std::filesystem::absolute(prior_path),
                                                        std::filesystem::absolute(out_dir)).generic_string();
  out.config["prior_fingerprint"] = want;
  return out;
}

std::unique_ptr<ComMdm> commdm_from_checkpoint(const Checkpoint& ck_in, const std::string& path) {
  Checkpoint ck_prior_merged;
  const Checkpoint* use = &ck_in;
  if (ck_in.config.is_object() && ck_in.config.contains("prior_file")) {
    // Block-only: the prior's weights come from the file it names, checked by fingerprint.
    PM_CHECK(ck_in.config["prior_file"].is_string() && ck_in.config.contains("prior_fingerprint") &&
                 ck_in.config["prior_fingerprint"].is_string(),
             path,
             ": prior_file must be a path string, with prior_fingerprint beside it");
    const std::filesystem::path prior_path =
        std::filesystem::path(path).parent_path() / ck_in.config["prior_file"].get<std::string>();
    PM_CHECK(std::filesystem::exists(prior_path), path, ": its prior ", prior_path.string(), " is missing (the block "
             "is stored without the prior's weights)");
    const Checkpoint prior = load_checkpoint(prior_path.string());
    const std::string got = prior_fingerprint(prior.state_dict), want = ck_in.config["prior_fingerprint"];
    PM_CHECK(got == want, path, ": its prior ", prior_path.string(), " has other weights than the block was trained "
             "on (fingerprint ", got, ", expected ", want, "); the block needs the prior it was trained with");
    ck_prior_merged = ck_in;
    ck_prior_merged.config.erase("prior_file");
    ck_prior_merged.config.erase("prior_fingerprint");
    int64_t split = ck_in.config.value("multi_backbone_split", int64_t{0});
    NamedTensors merged = split_prior_state(prior.state_dict, split);
    merged.insert(merged.end(), ck_in.state_dict.begin(), ck_in.state_dict.end());
    ck_prior_merged.state_dict = std::move(merged);
    use = &ck_prior_merged;
  }
  const Checkpoint& ck = *use;
  PM_CHECK(ComMdmConfig::is_commdm(ck.config), path,
           ": not a ComMDM checkpoint (its config has no multi_backbone_split); for a single-person prior use "
           "`priormdm train commdm --prior ", path, "`");
  ComMdmConfig c;
  try {
    c = ComMdmConfig::from_json(ck.config);
  } catch (const Error& e) {
    throw Error(path + ": " + e.what());
  }
  Generator init(0);  // every parameter is overwritten by the load
  auto m = std::make_unique<ComMdm>(c, init);
  m->load_state_dict(ck.state_dict, Mdm::regenerable_keys(), path);
  check_pe_tables(ck.state_dict, path);
  m->freeze_prior();
  return m;
}

std::unique_ptr<ComMdm> load_commdm(const std::string& path, Checkpoint* ckpt_out) {
  Checkpoint ck = load_checkpoint(path);
  auto m = commdm_from_checkpoint(ck, path);
  if (ckpt_out) *ckpt_out = std::move(ck);
  return m;
}

}  // namespace pm::nn
