// The evaluator's training on a small procedural corpus: families are read, the classifier
// trains, saves and loads, and does better than chance on held-out clips.
#include <gtest/gtest.h>

#include <fstream>

#include "data/synth/corpus.h"
#include "support/expect.h"
#include "support/temp_dir.h"
#include "tensor/ops.h"
#include "train/train_classifier.h"

namespace pm {
namespace {

class TrainClassifier : public testing::TempDirTest {};

TEST_F(TrainClassifier, LearnsTheFamiliesOfASmallCorpus) {
  data::synth::SynthOptions so;
  so.out = path("corpus");
  so.clips = 220;  // 10 clips of each of the 22 families
  data::synth::synthesize_corpus(so);
  const auto fam = train::read_families(path("corpus") + "/families.txt");
  EXPECT_EQ(fam.size(), 440u);  // with mirrors
  train::ClassifierTrainOptions o;
  o.data = path("corpus");
  o.out = path("clf.h5");
  o.model.width = 32, o.model.layers = 1, o.model.heads = 2, o.model.ff = 48;
  o.batch = 24;
  o.steps = 30;
  o.lr = 2e-3;
  const train::ClassifierResult r = train::train_classifier(o);
  EXPECT_TRUE(std::isfinite(r.loss));
  EXPECT_GT(r.val_accuracy, 3.0 / 22);  // chance is 1/22; 30 tiny steps only have to beat it clearly
  auto m = train::load_classifier(o.out);
  EXPECT_EQ(m->config.classes.size(), 22u);
}

TEST_F(TrainClassifier, FamiliesFileErrorsNameTheLine) {
  std::ofstream(path("families.txt")) << "000000 walk\n000001\n";
  testing::expect_error([&] { train::read_families(path("families.txt")); }, {"families.txt:2", "<clip id> <family>"});
  testing::expect_error([&] { train::read_families(path("none.txt")); }, {"none.txt"});
}

}  // namespace
}  // namespace pm
