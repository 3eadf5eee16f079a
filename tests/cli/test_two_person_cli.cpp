// ComMDM from the executable, end to end on a small two-person corpus: train a text and a prefix
// block on a tiny prior (a few steps), sample two persons from text, write the corpus pairs as a
// motion file, complete their prefixes, run `eval commdm`, and the built-in blocks' defaults.
#include <gtest/gtest.h>

#include <cmath>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "data/motion_file.h"
#include "data/synth/corpus.h"
#include "nn/commdm.h"
#include "nn/mdm.h"
#include "support/run_cli.h"
#include "support/temp_dir.h"
#include "support/tiny_corpus.h"
#include "train/train_prior.h"

namespace pm {
namespace {

namespace fs = std::filesystem;

class TwoPersonCli : public testing::TempDirTest {
 protected:
  int run(const std::string& args, std::string& out) const {
    return testing::run_priormdm(args, path("log.txt"), out);
  }
};

TEST_F(TwoPersonCli, TrainSampleCompleteAndEvaluate) {
  testing::write_tiny_corpus(path("single"), 8);
  train::PriorTrainOptions o;
  o.data = path("single"), o.out = path("prior.h5");
  o.model.latent_dim = 32, o.model.layers = 2, o.model.heads = 2, o.model.ff_size = 48, o.model.clip_dim = 16;
  o.batch = 4, o.steps = 2;
  train::train_prior(o);
  data::synth::SynthOptions s;
  s.seed = 3, s.two_person = true, s.out = path("pairs");
  s.train_pairs = 3, s.val_pairs = 2, s.test_pairs = 1;
  data::synth::synthesize_corpus(s);

  std::string out;
  const std::string common = " --data " + path("pairs") + " --prior " + path("prior.h5") +
                             " --steps 2 --com-heads 2 --com-ff-size 16";
  ASSERT_EQ(run("train commdm --mode text --batch 4 --out " + path("text.h5") + common, out), 0) << out;
  ASSERT_EQ(run("train commdm --mode prefix --batch 4 --out " + path("prefix.h5") + common, out), 0) << out;

  ASSERT_EQ(run("two-person --model " + path("text.h5") + " --text \"two people shake hands\" --frames 16 --steps 4 "
                "--samples 2 --out " + path("t.h5") + " --html " + path("t.html"),
                out),
            0)
      << out;
  const data::MotionFile t = data::read_motion_file(path("t.h5"));
  EXPECT_EQ(t.joints.shape(), (Shape{2, 2, 16, 22, 3}));
  EXPECT_TRUE(t.canon.defined());
  EXPECT_GT(fs::file_size(path("t.html")), 1000u);

  ASSERT_EQ(run("dataset pairs --data " + path("pairs") + " --split validation --frames 24 --out " + path("v.h5"), out), 0) << out;
  ASSERT_EQ(run("two-person --model " + path("prefix.h5") + " --prefix " + path("v.h5") + " --frames 24 --prefix-frames 8 "
                "--steps 4 --out " + path("c.h5"),
                out),
            0)
      << out;
  const data::MotionFile v = data::read_motion_file(path("v.h5")), c = data::read_motion_file(path("c.h5"));
  EXPECT_EQ(c.joints.shape(), v.joints.shape());
  EXPECT_EQ(c.canon.to_vector(), v.canon.to_vector());

  ASSERT_EQ(run("eval commdm --data " + path("pairs") + " --prefix-model " + path("prefix.h5") + " --text-model " +
                path("text.h5") + " --steps 3 --samples 1 --crops 1 --json " + path("e.json"),
                out),
            0)
      << out;
  EXPECT_NE(out.find("zero_velocity"), std::string::npos) << out;
  EXPECT_NE(out.find("no_block"), std::string::npos) << out;
  std::ifstream ej(path("e.json"));
  const nlohmann::json j = nlohmann::json::parse(ej);
  ASSERT_EQ(j.at("prefix").size(), 3u);  // zero_velocity, no_block, the block
  ASSERT_EQ(j.at("text").size(), 3u);    // corpus, commdm, no_block
  EXPECT_EQ(j.at("gates").size(), 5u);
  // The text gates must beat the no-block baseline's error, or tie it where that error is 0.
  for (const auto& g : j.at("gates")) {
    if (g.at("name").get<std::string>().find("_err") != std::string::npos) {
      EXPECT_EQ(g.at("strict").get<bool>(), g.at("limit").get<double>() > 0.0) << g.dump();
    }
  }
  for (const auto& row : j.at("prefix")) EXPECT_GT(row.at("global").at(2).get<double>(), 0.0);
  // Each text row's family breakdown: every family, and the row's values are their means.
  for (const auto& row : j.at("text")) {
    const nlohmann::json& fam = row.at("by_family");
    ASSERT_EQ(fam.size(), j.at("families").size()) << row.dump();
    double distance = 0, distance_err = 0, facing = 0;
    for (const auto& [name, f] : fam.items()) {
      distance += f.at("distance").get<double>() / static_cast<double>(fam.size());
      distance_err += f.at("distance_err").get<double>() / static_cast<double>(fam.size());
      facing += f.at("facing").get<double>() / static_cast<double>(fam.size());
      EXPECT_GE(f.at("start_distance").get<double>(), 0.0);
    }
    EXPECT_NEAR(distance, row.at("distance").get<double>(), 1e-9);
    EXPECT_NEAR(distance_err, row.at("distance_err").get<double>(), 1e-9);
    EXPECT_NEAR(facing, row.at("facing").get<double>(), 1e-9);
  }
  EXPECT_NE(out.find("by family"), std::string::npos) << out;
  // Canon recovery: the copy estimator x_t / sqrt(alpha_bar) misses by 10 sqrt((1 - alpha_bar) / alpha_bar) |eps| per
  // number (decoded units), with the same eps at every t. So its error divided by that factor is one value at every t
  // (the cosine schedule's closed form alpha_bar_t = f((t + 1) / 1000) / f(0) holds below its cap, so up to t = 900),
  // about 10 * sqrt(2 / pi) = 8 for many numbers.
  const nlohmann::json& cr = j.at("canon_recovery");
  ASSERT_EQ(cr.size(), 8u);
  EXPECT_EQ(cr.front().at("t"), 0);
  EXPECT_EQ(cr.back().at("t"), 999);
  auto f = [](double u) { return std::pow(std::cos((u + 0.008) / 1.008 * M_PI / 2), 2); };
  auto per_eps = [&](const nlohmann::json& row) {
    const double a = f((row.at("t").get<int>() + 1) / 1000.0) / f(0);
    return row.at("copy_err").get<double>() / std::sqrt((1 - a) / a);
  };
  const double e0 = per_eps(cr.front());
  EXPECT_GT(e0, 4.0) << cr.dump();
  EXPECT_LT(e0, 12.0) << cr.dump();
  for (size_t i = 1; i < cr.size(); ++i) {
    EXPECT_GT(cr[i].at("copy_err").get<double>(), cr[i - 1].at("copy_err").get<double>()) << cr.dump();
    if (cr[i].at("t").get<int>() <= 900) {
      EXPECT_NEAR(per_eps(cr[i]) / e0, 1.0, 1e-3) << cr.dump();
    }
    EXPECT_TRUE(std::isfinite(cr[i].at("block_err").get<double>()));
  }
  EXPECT_NE(out.find("canon recovery"), std::string::npos) << out;

  // Errors: a text prompt for a prefix block, a single-person file as a prefix, a block mismatch on resume.
  EXPECT_NE(run("two-person --model " + path("prefix.h5") + " --text hi --out " + path("x.h5"), out), 0);
  EXPECT_NE(out.find("prefix mode"), std::string::npos) << out;
  EXPECT_NE(run("two-person --model " + path("prefix.h5") + " --prefix " + path("prior.h5") +
                " --out " + path("x.h5"),
                out),
            0);
  EXPECT_NE(run("train commdm --mode text --resume --batch 8 --out " + path("text.h5") + common, out), 0);
  EXPECT_NE(out.find("cannot resume"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(path("x.h5")));
}

TEST_F(TwoPersonCli, TheBuiltInBlocksRunWithTheBuiltInPrior) {
  // Both shipped blocks are block-only files that name data/models/prior.h5 and its fingerprint:
  // loading them checks that the shipped prior is the one they were trained on.
  const std::string models = std::string(PM_SOURCE_DIR) + "/data/models/";
  for (const char* mode : {"text", "prefix"}) {
    const nn::Checkpoint ck = nn::load_checkpoint(models + "commdm_" + mode + ".h5");
    EXPECT_EQ(ck.config.at("prior_file"), "prior.h5") << mode;
    EXPECT_EQ(ck.config.at("train_commdm").at("mode"), mode);
    EXPECT_EQ(nn::load_commdm(models + "commdm_" + mode + ".h5")->config.layers,
              nn::load_mdm(models + "prior.h5")->config.layers);
  }
  std::string out;
  ASSERT_EQ(run("two-person --text \"two people shake hands\" --steps 5 --out " + path("t.h5"), out), 0) << out;
  EXPECT_EQ(data::read_motion_file(path("t.h5")).joints.shape(), (Shape{1, 2, 120, 22, 3}));
  ASSERT_EQ(run("two-person --text \"three people walk side by side\" --persons 3 --seconds 2 --steps 5 --out " +
                path("t3.h5"), out), 0) << out;
  EXPECT_EQ(data::read_motion_file(path("t3.h5")).num_persons(), 3);
  // A chain of pairs is the default grouping; the mean of the others is the other one.
  for (const char* g : {"chain", "mean"})
    ASSERT_EQ(run(std::string("two-person --text \"three people walk side by side\" --persons 3 --seconds 2 --steps 5 "
                              "--group ") + g + " --out " + path(std::string("t3_") + g + ".h5"), out), 0) << out;
  const Tensor chain = data::read_motion_file(path("t3.h5")).joints;
  EXPECT_EQ(data::read_motion_file(path("t3_chain.h5")).joints.to_vector(), chain.to_vector());
  EXPECT_NE(data::read_motion_file(path("t3_mean.h5")).joints.to_vector(), chain.to_vector());
  EXPECT_NE(run("two-person --text hi --persons 3 --group ring --out " + path("x.h5"), out), 0);
  EXPECT_NE(out.find("ring"), std::string::npos) << out;
  EXPECT_NE(run("two-person --text hi --group mean --out " + path("x.h5"), out), 0);
  EXPECT_NE(out.find("--persons"), std::string::npos) << out;
}

}  // namespace
}  // namespace pm
