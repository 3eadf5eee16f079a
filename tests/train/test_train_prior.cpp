// Training the prior end to end on a tiny corpus: the loss falls, a resumed run is bit-identical
// to a straight one, the checkpoint and the loss log hold what they should, and bad input fails
// with a clear message.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "support/expect.h"
#include "support/temp_dir.h"
#include "support/tiny_corpus.h"
#include "train/train_prior.h"

namespace pm {
namespace {

namespace fs = std::filesystem;

class TrainPrior : public testing::TempDirTest {
 protected:
  void SetUp() override { testing::write_tiny_corpus(path("data"), 12); }
  train::PriorTrainOptions options(const std::string& name, int64_t steps) const {
    train::PriorTrainOptions o;
    o.data = path("data");
    o.out = path(name);
    o.model.latent_dim = 32, o.model.layers = 2, o.model.heads = 2, o.model.ff_size = 48, o.model.clip_dim = 16;
    o.batch = 4;
    o.steps = steps;
    o.save_every = 5;
    o.lr = 1e-3;
    o.seed = 11;
    return o;
  }
};

TEST_F(TrainPrior, LossFalls) {
  train::PriorTrainOptions o = options("m.h5", 60);
  std::vector<double> losses;
  o.progress = [&](int64_t, int64_t, const std::string& info) {
    if (info.rfind("loss ", 0) == 0) losses.push_back(std::stod(info.substr(5)));
  };
  train::train_prior(o);
  ASSERT_EQ(losses.size(), 60u);
  double first = 0, last = 0;
  for (int i = 0; i < 10; ++i) first += losses[i], last += losses[50 + i];
  EXPECT_LT(last, 0.7 * first) << "first 10 steps " << first / 10 << ", last 10 " << last / 10;
}

TEST_F(TrainPrior, ResumeIsExact) {
  train::PriorTrainOptions straight = options("straight.h5", 20);
  train::train_prior(straight);
  train::PriorTrainOptions half = options("resumed.h5", 10);
  train::train_prior(half);
  half.steps = 20;
  half.resume = true;
  train::PriorTrainOptions other = half;
  other.lr *= 2;
  testing::expect_error([&] { train::train_prior(other); }, {"cannot resume", "--lr: the run used"});
  train::train_prior(half);
  nn::Checkpoint a = nn::load_checkpoint(straight.out), b = nn::load_checkpoint(half.out);
  EXPECT_EQ(a.step, 20);
  EXPECT_EQ(b.step, 20);
  ASSERT_EQ(a.state_dict.size(), b.state_dict.size());
  for (size_t i = 0; i < a.state_dict.size(); ++i) {
    ASSERT_EQ(a.state_dict[i].first, b.state_dict[i].first);
    EXPECT_EQ(a.state_dict[i].second.to_vector(), b.state_dict[i].second.to_vector()) << a.state_dict[i].first;
  }
  for (size_t i = 0; i < a.optimizer.size(); ++i)
    EXPECT_EQ(a.optimizer[i].second.to_vector(), b.optimizer[i].second.to_vector()) << a.optimizer[i].first;
  // The loss logs agree too: 20 rows each, and the same values.
  auto rows = [](const std::string& p) {
    std::ifstream f(p + ".loss.csv");
    std::vector<std::string> r;
    for (std::string line; std::getline(f, line);) r.push_back(line);
    return r;
  };
  EXPECT_EQ(rows(straight.out).size(), 21u);
  EXPECT_EQ(rows(straight.out), rows(half.out));
}

TEST_F(TrainPrior, CheckpointHoldsConfigVocabularyAndOptimizer) {
  train::PriorTrainOptions o = options("m.h5", 5);
  train::train_prior(o);
  nn::Checkpoint ck;
  auto m = nn::load_mdm(o.out, &ck);
  EXPECT_EQ(ck.step, 5);
  EXPECT_FALSE(ck.optimizer.empty());
  EXPECT_EQ(ck.config["diffusion_steps"], 1000);
  EXPECT_EQ(ck.config["noise_schedule"], "cosine");
  EXPECT_TRUE(m->has_builtin_text_encoder());
  std::vector<std::string> unknown;
  m->encode_text({"a person juggles"}, &unknown);
  EXPECT_EQ(unknown, (std::vector<std::string>{"juggles"}));
}

TEST_F(TrainPrior, BadInputFailsClearly) {
  train::PriorTrainOptions o = options("m.h5", 5);
  o.data = path("nowhere");
  testing::expect_error([&] { train::train_prior(o); }, {"nowhere"});
  o = options("m.h5", 5);
  o.batch = 100;
  testing::expect_error([&] { train::train_prior(o); }, {"fewer than one batch"});
  o = options("none.h5", 5);
  o.resume = true;
  testing::expect_error([&] { train::train_prior(o); }, {"none.h5"});
}

}  // namespace
}  // namespace pm
