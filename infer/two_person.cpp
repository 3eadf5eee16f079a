// See two_person.h. Letters: P persons, S samples (scenes), T frames, F features.
#include "infer/two_person.h"

#include <algorithm>
#include <array>
#include <cstring>

#include "data/motion_repr.h"
#include "data/skeleton.h"
#include "data/two_person_dataset.h"
#include "infer/generate.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"

namespace pm::infer {

namespace {

constexpr int64_t kCanon = nn::ComMdm::kCanon;

// Rows [p·S, (p+1)·S) of a stacked (P·S, ...) tensor.
Tensor person_rows(const Tensor& x, int64_t p, int64_t S) { return narrow(x, 0, p * S, S); }

template <class V>
V repeat_rows(const V& v, int64_t times) {
  V out;
  for (int64_t k = 0; k < times; ++k) out.insert(out.end(), v.begin(), v.end());
  return out;
}

// A prompt-less model (prefix mode) cannot take text.
bool trained_unconditionally(const nn::Mdm& model) {
  const auto& tc = model.config.extra.value("train_commdm", nlohmann::json::object());
  return tc.is_object() && tc.value("mode", std::string()) == "prefix";
}

Tensor run(const nn::ComMdm& model, Denoiser& denoiser, const Shape& shape, const MultiPersonOptions& opt,
           const PrefixKnown* known) {
  GaussianDiffusion diffusion(model_diffusion(model, opt.steps));
  Generator gen(opt.seed);
  SampleOptions so;
  so.gen = &gen;
  so.progress = opt.progress;
  if (!known) return sample(diffusion, denoiser, shape, so);
  InpaintedDenoiser inpainted(denoiser, known->known, known->mask);
  so.init = known->known;  // the original's init_image (gt0, gt1)
  so.noise_keep = known->mask;
  return sample(diffusion, inpainted, shape, so);
}

// The canon numbers' scale in the diffusion's space (ComMdmConfig::canon_gain); 1 for a prior.
float canon_gain(const nn::Mdm& model) {
  const auto* com = dynamic_cast<const nn::ComMdm*>(&model);
  return com ? com->com_config.canon_gain : 1.0f;
}

}  // namespace

Tensor identity_canon(int64_t rows) {
  Tensor c = Tensor::zeros(Shape{rows, kCanon});
  for (int64_t r = 0; r < rows; ++r) c.data()[r * kCanon] = 1.0f / data::kCanonScale;
  return c;
}

CoupledDenoiser::CoupledDenoiser(const nn::ComMdm& model, int64_t persons, Tensor text, std::vector<uint8_t> uncond,
                                 bool block, Tensor canon)
    : model_(model), persons_(persons), text_(std::move(text)), uncond_(std::move(uncond)), block_(block),
      canon_(std::move(canon)) {
  PM_CHECK(persons_ >= 2, "CoupledDenoiser: expected at least 2 persons, got ", persons_);
  PM_CHECK(text_.ndim() == 2, "CoupledDenoiser: expected text of shape (S, clip_dim), got ", text_.shape());
  const int64_t S = text_.size(0);
  PM_CHECK(uncond_.empty() || static_cast<int64_t>(uncond_.size()) == S, "CoupledDenoiser: expected ", S,
           " uncond flags, got ", uncond_.size());
  if (!canon_.defined()) canon_ = identity_canon(persons_ * S);
  PM_CHECK(canon_.shape() == (Shape{persons_ * S, kCanon}), "CoupledDenoiser: expected canon of shape [",
           persons_ * S, ", ", kCanon, "], got ", canon_.shape());
}

int64_t group_rows(Group group, int64_t persons, int64_t S) {
  return (group == Group::chain && persons > 2 ? 2 * persons - 2 : persons) * S;
}

Tensor CoupledDenoiser::predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) {
  const int64_t S = text_.size(0), P = persons_, F = model_.config.input_feats();
  const int64_t rows = group_rows(block_ ? group_ : Group::mean, P, S);
  PM_CHECK(x_t.ndim() == 3 && x_t.size(0) == rows && x_t.size(1) >= 2 && x_t.size(2) == F,
           "CoupledDenoiser: expected x_t of shape (", rows, ", 1+T, ", F, "), got ", x_t.shape());
  PM_CHECK(static_cast<int64_t>(t.size()) == rows, "CoupledDenoiser: expected ", rows, " timesteps, got ", t.size());
  for (int64_t r = S; r < rows; ++r)
    PM_CHECK(t[r] == t[r % S], "CoupledDenoiser: the persons of sample ", r % S, " are at different steps (", t[r % S],
             " and ", t[r], ")");
  const int64_t T = x_t.size(1) - 1;
  if (block_ && rows != P * S) return predict_chain(x_t, t);
  if (block_) {
    std::vector<Tensor> xs;
    for (int64_t p = 0; p < P; ++p) xs.push_back(person_rows(x_t, p, S));
    const IndexTensor tt(Shape{S}, std::vector<int64_t>(t.begin(), t.begin() + S));
    return concat(model_.forward_persons(xs, tt, text_, uncond_, {}, {}, words_), 0);
  }
  // The priors alone, one forward over every person's frames; the canon frame is given.
  const Tensor text = concat(std::vector<Tensor>(static_cast<size_t>(P), text_), 0);
  const Tensor frames = model_.forward(narrow(x_t, 1, 1, T), IndexTensor(Shape{P * S}, t), text, repeat_rows(uncond_, P));
  const Tensor canon_frame = reshape(pad(canon_, {0, F - kCanon}), {P * S, 1, F});
  return concat({canon_frame, frames}, 1);
}

Tensor CoupledDenoiser::predict_chain(const Tensor& x_t, const std::vector<int64_t>& t) {
  const int64_t S = text_.size(0), P = persons_, L = P - 1, T = x_t.size(1) - 1;
  auto with_canon_of = [&](const Tensor& canon_from, const Tensor& motion) {
    return concat({narrow(canon_from, 1, 0, 1), narrow(motion, 1, 1, T)}, 1);
  };
  // Link k's first person: person k−1's frames, with its own canon row for that link when k > 1.
  std::vector<Tensor> first, second;
  for (int64_t k = 1; k <= L; ++k) {
    const Tensor prev = person_rows(x_t, k - 1, S);
    first.push_back(k == 1 ? prev : with_canon_of(person_rows(x_t, P + k - 2, S), prev));
    second.push_back(person_rows(x_t, k, S));
  }
  const IndexTensor tt(Shape{L * S}, repeat_rows(std::vector<int64_t>(t.begin(), t.begin() + S), L));
  const Tensor text = concat(std::vector<Tensor>(static_cast<size_t>(L), text_), 0);
  const Tensor words = words_.defined() ? concat(std::vector<Tensor>(static_cast<size_t>(L), words_), 0) : Tensor();
  const std::vector<Tensor> out =
      model_.forward_persons({concat(first, 0), concat(second, 0)}, tt, text, repeat_rows(uncond_, L), {}, {}, words);
  auto link = [&](int side, int64_t k) { return person_rows(out[static_cast<size_t>(side)], k - 1, S); };
  std::vector<Tensor> persons(static_cast<size_t>(2 * P - 2));
  persons[0] = link(0, 1);
  persons[static_cast<size_t>(L)] = link(1, L);
  for (int64_t k = 1; k < L; ++k) {
    const Tensor motion = mul(add(link(1, k), link(0, k + 1)), 0.5f);
    persons[static_cast<size_t>(k)] = with_canon_of(link(1, k), motion);
    persons[static_cast<size_t>(P + k - 1)] = with_canon_of(link(0, k + 1), motion);
  }
  return concat(persons, 0);
}

Tensor chain_to_star(const nn::Mdm& model, const Tensor& z, int64_t P) {
  PM_CHECK(P > 2 && z.ndim() == 3 && z.size(0) % (2 * P - 2) == 0 && z.size(1) >= 2 && z.size(2) >= kCanon,
           "chain_to_star: expected a chain of P > 2 persons as (", 2 * P - 2, "·S, 1+T, F) with P = ", P, ", got ",
           z.shape());
  const int64_t S = z.size(0) / (2 * P - 2), W = z.size(1) * z.size(2);
  const float gain = canon_gain(model);
  Tensor star = narrow(z, 0, 0, P * S).clone();
  auto canon_of = [&](int64_t row) {
    Tensor c = Tensor::empty(Shape{kCanon});
    for (int64_t i = 0; i < kCanon; ++i) c.data()[i] = z.data()[row * W + i] / gain;
    return c;
  };
  for (int64_t s = 0; s < S; ++s) {
    std::vector<std::array<Tensor, 2>> links;
    for (int64_t k = 1; k < P; ++k) links.push_back({canon_of(k == 1 ? s : (P + k - 2) * S + s), canon_of(k * S + s)});
    const std::vector<Tensor> placed = data::chain_canons(links);
    for (int64_t p = 0; p < P; ++p)
      for (int64_t i = 0; i < kCanon; ++i)
        star.data()[(p * S + s) * W + i] = placed[static_cast<size_t>(p)].data()[i] * gain;
  }
  return star;
}

data::MotionFile multi_person_text(const nn::ComMdm& model, const std::vector<std::string>& texts,
                                   const MultiPersonOptions& opt, std::vector<std::string>* unknown) {
  PM_CHECK(!texts.empty(), "two-person: expected at least one prompt");
  for (const auto& t : texts)
    PM_CHECK(t.find_first_not_of(" \t\r\n") != std::string::npos, "two-person: a prompt is empty");
  PM_CHECK(opt.persons >= 2, "two-person: expected at least 2 persons, got ", opt.persons);
  PM_CHECK(opt.samples >= 1, "two-person: expected at least one sample per prompt, got ", opt.samples);
  PM_CHECK(!trained_unconditionally(model), "two-person: this ComMDM was trained in prefix mode (unconditionally), so "
           "it cannot follow text; use a text-mode block (the built-in data/models/commdm_text.h5) or --prefix");
  PM_CHECK(model.has_text_encoder(), "two-person: ", nn::clip_missing_message());
  const int64_t max_frames = model.config.extra.value("max_frames", int64_t{data::kMaxFrames});
  PM_CHECK(opt.frames >= 1 && opt.frames <= max_frames, "two-person: a length of ", opt.frames,
           " frames is outside this model's range [1, ", max_frames, "]");
  std::vector<std::string> rows;
  for (const auto& t : texts)
    for (int64_t s = 0; s < opt.samples; ++s) rows.push_back(t);
  const int64_t S = static_cast<int64_t>(rows.size()), P = opt.persons, F = model.config.input_feats();

  NoGradGuard no_grad;
  Tensor text = model.encode_text(rows, unknown);
  // The no-block placement, in the diffusion's space (ComMdmConfig::canon_gain).
  Tensor canon = opt.canon.defined() ? opt.canon.clone() : identity_canon(P * S);  // its shape: CoupledDenoiser's check
  const float gain = canon_gain(model);
  for (int64_t i = 0; i < canon.numel(); ++i) canon.data()[i] *= gain;
  CoupledDenoiser denoiser(model, P, text, {}, opt.block, canon);
  denoiser.set_words(model.bag_of_words(rows));
  const Group group = opt.block ? opt.group : Group::mean;
  denoiser.set_group(group);
  const Tensor z = run(model, denoiser, Shape{group_rows(group, P, S), 1 + opt.frames, F}, opt, nullptr);
  if (z.size(0) == P * S) return persons_to_motion_file(model, z, P, rows);
  return persons_to_motion_file(model, chain_to_star(model, z, P), P, rows);
}

int64_t trained_prefix(const nn::Mdm& model) {
  const auto& tc = model.config.extra.value("train_commdm", nlohmann::json::object());
  return tc.is_object() && tc.contains("prefix") && tc["prefix"].is_number_integer() ? tc["prefix"].get<int64_t>() : 20;
}

PrefixKnown prefix_known(const nn::Mdm& model, const data::MotionFile& in, int64_t frames, int64_t prefix) {
  data::validate_motion_file(in, "prefix completion input");
  PM_CHECK(in.multi_person() && in.num_persons() >= 2, "prefix completion: expected a motion file with at least 2 "
           "persons, got joints ", in.joints.shape());
  PM_CHECK(in.features.defined(), "prefix completion: the motion file has no /features (the persons' HumanML3D "
           "features); write it with `priormdm two-person` or `priormdm dataset pairs`");
  PM_CHECK(in.canon.defined(), "prefix completion: the motion file has no /canon (each person's initial pose); write "
           "it with `priormdm two-person` or `priormdm dataset pairs`");
  PM_CHECK(prefix >= 0 && prefix < frames, "prefix completion: expected a prefix in [0, ", frames, ") frames, got ",
           prefix);
  const int64_t S = in.num_samples(), P = in.num_persons(), Tin = in.num_frames(), F = model.config.input_feats();
  PM_CHECK(F == data::kFeatures, "prefix completion: the model has ", F, " features, the motion file ", data::kFeatures);
  for (int64_t s = 0; s < S; ++s)
    PM_CHECK(in.length(s) >= prefix, "prefix completion: sample ", s, " has ", in.length(s),
             " frames, fewer than the prefix of ", prefix);
  const auto [mean, std] = model_normalization(model);
  PrefixKnown k;
  k.known = Tensor::zeros(Shape{P * S, 1 + frames, F});
  for (int64_t p = 0; p < P; ++p)
    for (int64_t s = 0; s < S; ++s) {
      float* row = k.known.data() + (p * S + s) * (1 + frames) * F;
      std::memcpy(row, in.canon.data() + (s * P + p) * kCanon, sizeof(float) * kCanon);
      const Tensor feats = Tensor::from_vector(
          Shape{prefix, F}, std::vector<float>(in.features.data() + ((s * P + p) * Tin) * F,
                                               in.features.data() + ((s * P + p) * Tin + prefix) * F));
      const Tensor z = data::normalize(feats, mean, std);
      std::memcpy(row + F, z.data(), sizeof(float) * prefix * F);
    }
  nn::scale_canon(k.known, canon_gain(model));  // into the diffusion's space
  k.mask = Tensor::zeros(Shape{1 + frames, F});
  std::fill_n(k.mask.data(), (1 + prefix) * F, 1.0f);
  return k;
}

data::MotionFile complete_prefix(const nn::ComMdm& model, const data::MotionFile& in, const MultiPersonOptions& opt_in) {
  data::validate_motion_file(in, "prefix completion input");
  MultiPersonOptions opt = opt_in;
  if (opt.prefix < 0) opt.prefix = trained_prefix(model);
  PM_CHECK(opt.samples >= 1, "prefix completion: expected at least one sample per input, got ", opt.samples);
  const int64_t max_frames = model.config.extra.value("max_frames", int64_t{data::kMaxFrames});
  PM_CHECK(opt.frames >= 1 && opt.frames <= max_frames, "prefix completion: a length of ", opt.frames,
           " frames is outside this model's range [1, ", max_frames, "]");
  // Every input sample `samples` times, keeping the (S, P, ...) layout of the file.
  data::MotionFile rep = in;
  if (opt.samples > 1) {
    const int64_t S = in.num_samples();
    std::vector<int64_t> idx;
    for (int64_t s = 0; s < S; ++s)
      for (int64_t k = 0; k < opt.samples; ++k) idx.push_back(s);
    auto take = [&](const Tensor& t) {
      const int64_t per = t.numel() / S;
      Tensor out = Tensor::empty([&] { Shape sh = t.shape(); sh[0] = static_cast<int64_t>(idx.size()); return sh; }());
      for (size_t i = 0; i < idx.size(); ++i)
        std::memcpy(out.data() + static_cast<int64_t>(i) * per, t.data() + idx[i] * per, sizeof(float) * per);
      return out;
    };
    rep.joints = take(in.joints);
    if (in.features.defined()) rep.features = take(in.features);  // (missing ones: prefix_known says so)
    if (in.canon.defined()) rep.canon = take(in.canon);
    rep.lengths.clear();
    if (static_cast<int64_t>(in.texts.size()) == S) rep.texts.clear();
    for (int64_t s : idx) {
      rep.lengths.push_back(in.length(s));
      if (static_cast<int64_t>(in.texts.size()) == S) rep.texts.push_back(in.texts[s]);
    }
  }
  const int64_t S = rep.num_samples(), P = rep.num_persons(), F = model.config.input_feats();
  NoGradGuard no_grad;
  const PrefixKnown known = prefix_known(model, rep, opt.frames, opt.prefix);
  // Unconditional, as the original's UnconditionedModel.
  CoupledDenoiser denoiser(model, P, Tensor::zeros(Shape{S, model.config.clip_dim}), std::vector<uint8_t>(S, 1),
                           opt.block, opt.block ? Tensor() : reshape(narrow(narrow(known.known, 1, 0, 1), 2, 0, kCanon),
                                                                     {P * S, kCanon}));
  const Tensor z = run(model, denoiser, Shape{P * S, 1 + opt.frames, F}, opt, &known);
  return persons_to_motion_file(model, z, P, rep.texts);
}

data::MotionFile persons_to_motion_file(const nn::Mdm& model, const Tensor& z, int64_t persons,
                                        std::vector<std::string> texts) {
  const auto [mean, std] = model_normalization(model);
  const float gain = canon_gain(model);
  if (gain == 1.0f) return data::persons_to_motion_file(z, persons, mean, std, std::move(texts));
  Tensor y = z.clone();  // the canon numbers back from the diffusion's space
  nn::scale_canon(y, 1.0f / gain);
  return data::persons_to_motion_file(y, persons, mean, std, std::move(texts));
}

}  // namespace pm::infer
