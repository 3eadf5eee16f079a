// See motion_classifier.h. Dimension letters: B, T frames, F features, E width, C classes.
#include "nn/motion_classifier.h"

#include <algorithm>

#include "tensor/ops.h"

namespace pm::nn {

nlohmann::json ClassifierConfig::to_json() const {
  return {{"kind", "motion_classifier"}, {"features", features}, {"width", width}, {"layers", layers},
          {"heads", heads}, {"ff", ff}, {"max_frames", max_frames}, {"dropout", dropout}, {"classes", classes}};
}

ClassifierConfig ClassifierConfig::from_json(const nlohmann::json& j) {
  PM_CHECK(j.is_object() && j.value("kind", "") == "motion_classifier",
           "classifier config: expected {\"kind\": \"motion_classifier\", ...}");
  ClassifierConfig c;
  try {
    c.features = j.at("features");
    c.width = j.at("width");
    c.layers = j.at("layers");
    c.heads = j.at("heads");
    c.ff = j.at("ff");
    c.max_frames = j.at("max_frames");
    c.dropout = j.at("dropout");
    c.classes = j.at("classes").get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string("classifier config: ") + e.what());
  }
  PM_CHECK(c.classes.size() >= 2, "classifier config: expected at least 2 classes, got ", c.classes.size());
  return c;
}

MotionClassifier::MotionClassifier(const ClassifierConfig& c, Generator& init) : config(c) {
  PM_CHECK(c.classes.size() >= 2, "MotionClassifier: expected at least 2 classes, got ", c.classes.size());
  input = &register_module("input", std::make_unique<Linear>(c.features, c.width, init));
  Tensor pos = Tensor::randn(Shape{c.max_frames, c.width}, init);
  for (int64_t i = 0; i < pos.numel(); ++i) pos.data()[i] *= 0.02f;
  positional = register_parameter("positional", pos);
  EncoderLayerOptions lo;
  lo.d = c.width, lo.heads = c.heads, lo.ff = c.ff, lo.dropout = c.dropout, lo.norm_first = true;
  encoder = &register_module("encoder", std::make_unique<TransformerEncoder>(lo, static_cast<int>(c.layers), init));
  norm = &register_module("norm", std::make_unique<LayerNorm>(c.width));
  head = &register_module("head", std::make_unique<Linear>(c.width, static_cast<int64_t>(c.classes.size()), init));
}

Tensor MotionClassifier::embed(const Tensor& x, const std::vector<int64_t>& lengths) const {
  PM_CHECK(x.ndim() == 3 && x.size(2) == config.features && x.size(1) <= config.max_frames,
           "MotionClassifier: expected (B, T <= ", config.max_frames, ", ", config.features, "), got ", x.shape());
  const int64_t B = x.size(0), T = x.size(1), E = config.width;
  PM_CHECK(static_cast<int64_t>(lengths.size()) == B, "MotionClassifier: expected ", B, " lengths, got ", lengths.size());
  Tensor pad = Tensor::zeros(Shape{B, T}), keep = Tensor::zeros(Shape{B, T, 1});
  for (int64_t b = 0; b < B; ++b) {
    const int64_t n = std::clamp<int64_t>(lengths[b], 1, T);
    for (int64_t t = 0; t < T; ++t) {
      pad.data()[b * T + t] = t < n ? 0.0f : 1.0f;
      keep.data()[b * T + t] = t < n ? 1.0f / static_cast<float>(n) : 0.0f;
    }
  }
  Tensor h = add(input->forward(x), positional.narrow(0, 0, T).reshape(Shape{1, T, E}));
  h = norm->forward(encoder->forward(h, Tensor(), pad));
  return sum(mask_mul(h, keep), {1});  // (B, E): the mean over valid frames
}

Tensor MotionClassifier::forward(const Tensor& x, const std::vector<int64_t>& lengths) const {
  return head->forward(embed(x, lengths));
}

int64_t MotionClassifier::class_index(const std::string& name) const {
  auto it = std::find(config.classes.begin(), config.classes.end(), name);
  if (it != config.classes.end()) return it - config.classes.begin();
  std::string all;
  for (const auto& c : config.classes) all += (all.empty() ? "" : ", ") + c;
  throw Error("MotionClassifier: unknown class '" + name + "' (classes: " + all + ")");
}

Tensor cross_entropy(const Tensor& logits, const std::vector<int64_t>& labels) {
  PM_CHECK(logits.ndim() == 2 && static_cast<int64_t>(labels.size()) == logits.size(0),
           "cross_entropy: expected logits (B, C) and B labels, got ", logits.shape(), " and ", labels.size());
  const int64_t B = logits.size(0), C = logits.size(1);
  for (int64_t l : labels) PM_CHECK(l >= 0 && l < C, "cross_entropy: label ", l, " is outside [0, ", C, ")");
  Tensor picked = gather(log_softmax(logits, -1), 1, IndexTensor(Shape{B, 1}, labels));  // (B, 1)
  return neg(mean(picked));
}

}  // namespace pm::nn
