// Training with CLIP text (step 9): fine-tuning a converted official prior for joint control, a
// fresh prior on CLIP embeddings, and ComMDM's text mode on a converted prior, each with the CLIP
// file given and refused (with the conversion hint) without it. Resuming a CLIP fine-tune is exact.
#include <gtest/gtest.h>

#include "data/synth/corpus.h"
#include "nn/checkpoint.h"
#include "nn/commdm.h"
#include "nn/mdm.h"
#include "support/expect.h"
#include "support/temp_dir.h"
#include "support/tiny_corpus.h"
#include "train/train_commdm.h"
#include "train/train_prior.h"

namespace pm {
namespace {

std::string fixture(const std::string& rel) { return std::string(PM_SOURCE_DIR) + "/tests/parity/converter/" + rel; }

class TrainWithClip : public testing::TempDirTest {
 protected:
  void SetUp() override { testing::write_tiny_corpus(path("data"), 8); }
  train::PriorTrainOptions finetune(const std::string& name, int64_t steps) const {
    train::PriorTrainOptions o;
    o.data = path("data");
    o.out = path(name);
    o.batch = 4, o.steps = steps, o.save_every = 2, o.lr = 1e-3, o.seed = 3;
    o.init_from = fixture("converted/mdm.h5");
    o.masks = {"root_horizontal"};
    o.clip = fixture("converted/clip.h5");
    return o;
  }
};

TEST_F(TrainWithClip, FineTunesAConvertedPriorAndResumesExactly) {
  train::PriorTrainOptions no_clip = finetune("x.h5", 1);
  no_clip.clip.clear();
  testing::expect_error([&] { train::train_prior(no_clip); }, {"mdm.h5", "--clip CLIP.h5"});

  const train::PriorTrainOptions straight = finetune("straight.h5", 4);
  const train::TrainResult r = train::train_prior(straight);
  EXPECT_TRUE(std::isfinite(r.loss));
  train::PriorTrainOptions half = finetune("resumed.h5", 2);
  train::train_prior(half);
  half.steps = 4, half.resume = true;
  train::train_prior(half);
  const nn::Checkpoint a = nn::load_checkpoint(straight.out), b = nn::load_checkpoint(half.out);
  ASSERT_EQ(a.state_dict.size(), b.state_dict.size());
  for (size_t i = 0; i < a.state_dict.size(); ++i)
    ASSERT_EQ(a.state_dict[i].second.to_vector(), b.state_dict[i].second.to_vector()) << a.state_dict[i].first;

  const auto m = nn::load_mdm(straight.out);
  EXPECT_TRUE(m->uses_clip());  // still a CLIP model: the file holds no text encoder
  EXPECT_EQ(m->config.extra.at("inpainting_mask"), nlohmann::json({"root_horizontal"}));
  const auto prior = nn::load_checkpoint(fixture("converted/mdm.h5"));
  bool moved = false;
  for (const auto& [k, t] : prior.state_dict)
    for (const auto& [k2, t2] : a.state_dict)
      if (k == k2 && k.find("linear1.weight") != std::string::npos) moved = moved || t.to_vector() != t2.to_vector();
  EXPECT_TRUE(moved);
}

TEST_F(TrainWithClip, AFreshPriorOnClipEmbeddings) {
  train::PriorTrainOptions o;
  o.data = path("data");
  o.out = path("fresh.h5");
  o.batch = 4, o.steps = 2, o.save_every = 2, o.seed = 1;
  o.model.latent_dim = 16, o.model.layers = 1, o.model.heads = 2, o.model.ff_size = 24, o.model.clip_dim = 8;
  o.clip = fixture("converted/clip.h5");
  train::train_prior(o);
  const auto m = nn::load_mdm(o.out);
  EXPECT_TRUE(m->uses_clip());
  EXPECT_EQ(m->config.clip_dim, 512);  // CLIP's width, whatever was asked
  EXPECT_TRUE(m->config.text_encoder.is_null());
}

TEST_F(TrainWithClip, ComMdmTextModeOnAConvertedPrior) {
  data::synth::SynthOptions s;
  s.seed = 3, s.two_person = true, s.out = path("pairs");
  s.train_pairs = 3, s.val_pairs = 1, s.test_pairs = 1;
  data::synth::synthesize_corpus(s);
  train::ComMdmTrainOptions o;
  o.prior = fixture("converted/mdm.h5");
  o.data = path("pairs");
  o.out = path("com.h5");
  o.block.split = 1, o.block.heads = 2, o.block.ff_size = 20;
  o.batch = 2, o.steps = 2, o.save_every = 2, o.seed = 2;
  testing::expect_error([&] { train::train_commdm(o); }, {"text mode", "--clip CLIP.h5"});
  o.clip = fixture("converted/clip.h5");
  const train::TrainResult r = train::train_commdm(o);
  EXPECT_TRUE(std::isfinite(r.loss));
  EXPECT_TRUE(nn::load_commdm(o.out)->uses_clip());
}

}  // namespace
}  // namespace pm
