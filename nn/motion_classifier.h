// The evaluator's network (HumanAct12-style): a small transformer over normalised 263-d frames,
// a masked mean over the valid frames giving the embedding that FID, diversity and multimodality
// are computed in, and a linear head over the action families.
#pragma once

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nn/layers.h"

namespace pm::nn {

struct ClassifierConfig {
  int64_t features = 263, width = 128, layers = 2, heads = 4, ff = 256, max_frames = 196;
  float dropout = 0.1f;
  std::vector<std::string> classes;  // the action families, in label order
  nlohmann::json to_json() const;
  static ClassifierConfig from_json(const nlohmann::json& j);
};

class MotionClassifier : public Module {
 public:
  MotionClassifier(const ClassifierConfig& c, Generator& init);
  // x (B, T, F) normalised, lengths (B) -> the embedding (B, width).
  Tensor embed(const Tensor& x, const std::vector<int64_t>& lengths) const;
  // -> logits (B, classes).
  Tensor forward(const Tensor& x, const std::vector<int64_t>& lengths) const;
  // The index of the class named `name`; throws listing the classes when there is none.
  int64_t class_index(const std::string& name) const;

  ClassifierConfig config;
  Linear* input;
  Tensor positional;  // (max_frames, width)
  TransformerEncoder* encoder;
  LayerNorm* norm;
  Linear* head;
};

// Mean cross-entropy of logits (B, C) against integer labels (B).
Tensor cross_entropy(const Tensor& logits, const std::vector<int64_t>& labels);

}  // namespace pm::nn
