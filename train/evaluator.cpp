// See evaluator.h.
#include "train/evaluator.h"

#include <algorithm>
#include <cstring>

#include "data/motion_repr.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "train/train_classifier.h"

namespace pm::train {

Evaluator::Evaluator(const std::string& classifier_path) {
  nlohmann::json config;
  net_ = load_classifier(classifier_path, &config);
  const auto& n = config.value("normalization", nlohmann::json());
  PM_CHECK(n.is_object() && n.contains("mean") && n.contains("std"), classifier_path,
           ": the classifier's config has no normalization; train it with `priormdm train classifier`");
  const auto mean = n.at("mean").get<std::vector<float>>(), std = n.at("std").get<std::vector<float>>();
  const int64_t F = net_->config.features;
  PM_CHECK(static_cast<int64_t>(mean.size()) == F && static_cast<int64_t>(std.size()) == F, classifier_path,
           ": the classifier's normalization has ", mean.size(), " and ", std.size(), " values, expected ", F);
  mean_ = Tensor::from_vector(Shape{F}, mean);
  std_ = Tensor::from_vector(Shape{F}, std);
}

Evaluator::Output Evaluator::run(const Tensor& features, const std::vector<int64_t>& lengths) const {
  const int64_t F = net_->config.features;
  PM_CHECK(features.ndim() == 3 && features.size(2) == F, "evaluator: expected motion features (N, T, ", F, "), got ",
           features.shape());
  const int64_t N = features.size(0), T = features.size(1), W = std::min(T, net_->config.max_frames);
  PM_CHECK(static_cast<int64_t>(lengths.size()) == N, "evaluator: expected ", N, " lengths, got ", lengths.size());
  for (int64_t l : lengths) PM_CHECK(l >= 1 && l <= T, "evaluator: a length of ", l, " is outside [1, ", T, "]");
  NoGradGuard no_grad;
  Output out;
  out.embedding = Tensor::zeros(Shape{N, net_->config.width});
  constexpr int64_t kBatch = 64;
  for (int64_t at = 0; at < N; at += kBatch) {
    const int64_t n = std::min(kBatch, N - at);
    Tensor x = Tensor::zeros(Shape{n, W, F});
    std::vector<int64_t> len(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) {
      len[static_cast<size_t>(i)] = std::min(lengths[static_cast<size_t>(at + i)], W);
      std::memcpy(x.data() + i * W * F, features.data() + (at + i) * T * F,
                  static_cast<size_t>(len[static_cast<size_t>(i)] * F) * sizeof(float));
    }
    x = data::normalize(x, mean_, std_);
    // Padding frames are masked out of the attention and the mean, so their values do not matter.
    const Tensor e = net_->embed(x, len);
    std::memcpy(out.embedding.data() + at * e.size(1), e.data(), static_cast<size_t>(e.numel()) * sizeof(float));
    const IndexTensor pred = argmax(net_->head->forward(e), 1);
    out.predicted.insert(out.predicted.end(), pred.values.begin(), pred.values.end());
  }
  return out;
}

}  // namespace pm::train
