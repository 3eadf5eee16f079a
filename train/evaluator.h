// The HumanAct12-style evaluator every `priormdm eval` command uses: the trained motion classifier
// (train_classifier.h) applied to un-normalised 263-d motion, giving each motion's embedding (the
// feature space of FID, diversity and multimodality) and its predicted action family.
//
// Letters: N motions, T frames, F = 263 features, E the classifier's width.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "nn/motion_classifier.h"
#include "tensor/tensor.h"

namespace pm::train {

class Evaluator {
 public:
  // Loads a classifier checkpoint from `priormdm train classifier`; it must carry the normalisation
  // it was trained with (config "normalization").
  explicit Evaluator(const std::string& classifier_path);

  struct Output {
    Tensor embedding;                 // (N, E)
    std::vector<int64_t> predicted;   // (N) class index of the largest logit
  };
  // features (N, T, F), un-normalised; lengths (N), each in [1, T]. T may exceed the classifier's
  // window (196 frames): motions are then cut to their first 196 frames. Runs in batches of 64.
  Output run(const Tensor& features, const std::vector<int64_t>& lengths) const;

  // The class index of a family name; throws listing the classes for an unknown one.
  int64_t class_index(const std::string& family) const { return net_->class_index(family); }
  const std::vector<std::string>& classes() const { return net_->config.classes; }
  int64_t max_frames() const { return net_->config.max_frames; }

 private:
  std::unique_ptr<nn::MotionClassifier> net_;
  Tensor mean_, std_;  // (F)
};

}  // namespace pm::train
