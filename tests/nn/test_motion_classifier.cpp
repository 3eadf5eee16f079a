// The evaluator's network: cross-entropy against its definition, padding independence,
// gradients, and that it learns to separate two synthetic classes.
#include <gtest/gtest.h>

#include <cmath>

#include "nn/motion_classifier.h"
#include "nn/optim.h"
#include "support/expect.h"
#include "support/gradcheck.h"
#include "tensor/ops.h"

namespace pm {
namespace {

nn::ClassifierConfig tiny() {
  nn::ClassifierConfig c;
  c.features = 5, c.width = 8, c.layers = 1, c.heads = 2, c.ff = 12, c.max_frames = 10, c.dropout = 0.0f;
  c.classes = {"walk", "run", "wave"};
  return c;
}

TEST(CrossEntropy, MatchesTheDefinitionAndItsGradient) {
  Tensor logits = Tensor::from_vector(Shape{2, 3}, {1, 2, 3, 0, 0, 0});
  const double l0 = -std::log(std::exp(3.0) / (std::exp(1.0) + std::exp(2.0) + std::exp(3.0))), l1 = std::log(3.0);
  EXPECT_NEAR(nn::cross_entropy(logits, {2, 0}).item(), (l0 + l1) / 2, 1e-6);
  Tensor x = testing::rand_input(Shape{4, 3}, 1);
  EXPECT_TRUE(testing::gradcheck([](const std::vector<Tensor>& in) { return nn::cross_entropy(in[0], {0, 2, 1, 1}); }, {x}));
  testing::expect_error([&] { nn::cross_entropy(logits, {3, 0}); }, {"label 3"});
}

TEST(MotionClassifier, PaddingDoesNotChangeTheEmbedding) {
  Generator init(1);
  nn::MotionClassifier m(tiny(), init);
  m.eval();
  Tensor x = testing::rand_input(Shape{1, 10, 5}, 2, false);
  Tensor a = m.embed(x, {6});
  Tensor y = x.clone();
  for (int64_t i = 6 * 5; i < 50; ++i) y.data()[i] = 100.0f;
  Tensor b = m.embed(y, {6});
  for (int64_t i = 0; i < 8; ++i) EXPECT_NEAR(a.data()[i], b.data()[i], 1e-5);
  EXPECT_EQ(m.class_index("wave"), 2);
  testing::expect_error([&] { m.class_index("jog"); }, {"jog", "walk, run, wave"});
  EXPECT_EQ(nn::ClassifierConfig::from_json(tiny().to_json()).classes, tiny().classes);
}

TEST(MotionClassifier, LearnsToSeparateTwoClasses) {
  nn::ClassifierConfig c = tiny();
  c.classes = {"slow", "fast"};
  Generator init(1), data(2);
  nn::MotionClassifier m(c, init);
  m.eval();
  nn::FlatParameters flat = nn::flatten_parameters(m);
  nn::AdamWOptions ao;
  ao.lr = 1e-2;
  nn::AdamW opt(flat, ao);
  // Class 0: slow sinusoids; class 1: fast ones (plus noise).
  auto batch = [&](std::vector<int64_t>& labels) {
    Tensor x = Tensor::randn(Shape{16, 10, 5}, data);
    labels.assign(16, 0);
    for (int64_t b = 0; b < 16; ++b) {
      labels[b] = b % 2;
      for (int64_t t = 0; t < 10; ++t)
        for (int64_t f = 0; f < 5; ++f)
          x.data()[(b * 10 + t) * 5 + f] = 0.3f * x.data()[(b * 10 + t) * 5 + f] + std::sin((labels[b] ? 2.0f : 0.3f) * t + f);
    }
    return x;
  };
  std::vector<int64_t> labels;
  for (int step = 0; step < 60; ++step) {
    Tensor x = batch(labels);
    flat.zero_grad();
    nn::cross_entropy(m.forward(x, std::vector<int64_t>(16, 10)), labels).backward();
    opt.step();
  }
  Tensor x = batch(labels);
  Tensor logits = m.forward(x, std::vector<int64_t>(16, 10));
  int correct = 0;
  for (int64_t b = 0; b < 16; ++b) correct += (logits.data()[b * 2 + 1] > logits.data()[b * 2]) == (labels[b] == 1);
  EXPECT_GE(correct, 15);
}

}  // namespace
}  // namespace pm
