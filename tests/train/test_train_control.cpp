// Fine-tuning for joint control (train control): the run starts from the prior's weights, records
// its masks, prior and fingerprint, resumes exactly, refuses other settings on resume, and bad
// input fails clearly. And `eval control` end to end on a tiny corpus, evaluator and fine-tune.
#include <gtest/gtest.h>

#include <cmath>
#include <set>

#include "data/masks.h"
#include "data/synth/corpus.h"
#include "nn/commdm.h"
#include "nn/mdm.h"
#include "support/expect.h"
#include "support/temp_dir.h"
#include "support/tiny_corpus.h"
#include "train/eval_control.h"
#include "train/train_classifier.h"
#include "train/train_prior.h"

namespace pm {
namespace {

class TrainControl : public testing::TempDirTest {
 protected:
  void SetUp() override {
    testing::write_tiny_corpus(path("data"), 12);
    train::PriorTrainOptions p = base("prior.h5", 4);
    p.model.latent_dim = 32, p.model.layers = 2, p.model.heads = 2, p.model.ff_size = 48, p.model.clip_dim = 16;
    train::train_prior(p);
  }
  train::PriorTrainOptions base(const std::string& name, int64_t steps) const {
    train::PriorTrainOptions o;
    o.data = path("data");
    o.out = path(name);
    o.batch = 4, o.steps = steps, o.save_every = 3, o.lr = 1e-3, o.seed = 5;
    return o;
  }
  train::PriorTrainOptions finetune(const std::string& name, int64_t steps) const {
    train::PriorTrainOptions o = base(name, steps);
    o.init_from = path("prior.h5");
    o.masks = {"left_wrist"};
    return o;
  }
};

TEST_F(TrainControl, StartsFromThePriorAndRecordsWhatItControls) {
  train::PriorTrainOptions o = finetune("ft.h5", 1);
  o.lr = 1e-9;  // one step this small leaves every weight within 1e-8 of the prior's
  train::train_control(o);
  nn::Checkpoint prior = nn::load_checkpoint(path("prior.h5")), ft = nn::load_checkpoint(o.out);
  ASSERT_EQ(prior.state_dict.size(), ft.state_dict.size());
  for (size_t i = 0; i < prior.state_dict.size(); ++i) {
    const auto a = prior.state_dict[i].second.to_vector(), b = ft.state_dict[i].second.to_vector();
    ASSERT_EQ(a.size(), b.size()) << prior.state_dict[i].first;
    for (size_t k = 0; k < a.size(); ++k) ASSERT_NEAR(a[k], b[k], 1e-6) << prior.state_dict[i].first;
  }
  EXPECT_EQ(ft.step, 1);  // the fine-tune counts its own steps
  EXPECT_EQ(ft.config["inpainting_mask"], nlohmann::json::array({"left_wrist"}));
  EXPECT_EQ(ft.config["filter_noise"], true);
  EXPECT_EQ(ft.config["finetuned_from"]["path"], path("prior.h5"));
  EXPECT_EQ(ft.config["finetuned_from"]["step"], 4);
  EXPECT_EQ(ft.config["finetuned_from"]["fingerprint"], nn::prior_fingerprint(prior.state_dict));
  EXPECT_EQ(ft.config["normalization"], prior.config["normalization"]);
  EXPECT_EQ(ft.config["text_encoder"], prior.config["text_encoder"]);
}

TEST_F(TrainControl, TheMaskChangesTraining) {
  // The same seed with and without the control features kept clean gives other weights (a plain
  // fine-tune from the prior, no mask, is train_prior with init_from alone).
  train::PriorTrainOptions a = finetune("a.h5", 2), b = finetune("b.h5", 2);
  b.masks.clear();
  train::train_control(a);
  train::train_prior(b);
  EXPECT_NE(nn::load_checkpoint(a.out).state_dict[0].second.to_vector(),
            nn::load_checkpoint(b.out).state_dict[0].second.to_vector());
}

TEST_F(TrainControl, ResumeIsExactAndRefusesOtherMasks) {
  train::PriorTrainOptions straight = finetune("s.h5", 6);
  train::train_control(straight);
  train::PriorTrainOptions half = finetune("r.h5", 3);
  train::train_control(half);
  half.steps = 6, half.resume = true;
  train::PriorTrainOptions other = half;
  other.masks = {"right_wrist"};
  testing::expect_error([&] { train::train_control(other); }, {"--mask: the run used [\"left_wrist\"]"});
  train::PriorTrainOptions plain = half;
  plain.init_from.clear(), plain.masks.clear();
  testing::expect_error([&] { train::train_prior(plain); }, {"--mask"});
  train::train_control(half);
  const nn::Checkpoint a = nn::load_checkpoint(straight.out), b = nn::load_checkpoint(half.out);
  EXPECT_EQ(b.step, 6);
  for (size_t i = 0; i < a.state_dict.size(); ++i)
    EXPECT_EQ(a.state_dict[i].second.to_vector(), b.state_dict[i].second.to_vector()) << a.state_dict[i].first;
}

TEST(ControlKeepMask, KeyframesRestrictRowsToOneToMaxFramesOfTheMotion) {
  train::PriorTrainOptions o;
  o.masks = {"left_wrist"};
  o.seed = 3;
  const std::vector<int64_t> lengths = {40, 3, 60, 60, 25, 60, 60, 60};
  const int64_t T = 60, F = 263;
  const Tensor dense = data::inpainting_mask_batch(o.masks, lengths, T);
  EXPECT_EQ(train::control_keep_mask(o, lengths, T, 7).to_vector(), dense.to_vector());  // keyframe_prob 0: dense
  o.keyframe_prob = 1.0, o.max_keyframes = 4;
  const std::vector<int> wrist = data::mask_feature_indices("left_wrist");
  std::set<int64_t> counts;
  for (int64_t step = 0; step < 20; ++step) {
    const Tensor m = train::control_keep_mask(o, lengths, T, step);
    ASSERT_EQ(m.shape(), (Shape{8, T, F}));
    EXPECT_EQ(m.to_vector(), train::control_keep_mask(o, lengths, T, step).to_vector()) << "a function of (seed, step)";
    for (int64_t b = 0; b < 8; ++b) {
      int64_t frames = 0;
      for (int64_t t = 0; t < T; ++t) {
        const float* row = m.data() + (b * T + t) * F;
        const float* full = dense.data() + (b * T + t) * F;
        const bool on = row[wrist[0]] != 0;
        for (int f = 0; f < F; ++f) ASSERT_EQ(row[f], on ? full[f] : 0.0f) << "a kept frame keeps the whole mask";
        if (on) {
          ASSERT_LT(t, lengths[static_cast<size_t>(b)]) << "keyframes lie inside the motion";
        }
        frames += on;
      }
      ASSERT_GE(frames, 1);
      ASSERT_LE(frames, std::min<int64_t>(4, lengths[static_cast<size_t>(b)]));
      counts.insert(frames);
    }
  }
  EXPECT_EQ(counts, (std::set<int64_t>{1, 2, 3, 4})) << "k is uniform in [1, max_keyframes]";
  EXPECT_NE(train::control_keep_mask(o, lengths, T, 0).to_vector(), train::control_keep_mask(o, lengths, T, 1).to_vector());
  // With probability 1/2, about half the rows stay dense: 7 rows per step are longer than 4 frames
  // (where dense and sparse differ), 140 over 20 steps, so 70 ± 4σ = 70 ± 24.
  o.keyframe_prob = 0.5;
  int dense_rows = 0;
  for (int64_t step = 0; step < 20; ++step) {
    const Tensor m = train::control_keep_mask(o, lengths, T, step);
    for (int64_t b = 0; b < 8; ++b) {
      int64_t frames = 0;
      for (int64_t t = 0; t < T; ++t) frames += m.data()[(b * T + t) * F + wrist[0]] != 0;
      dense_rows += frames == lengths[static_cast<size_t>(b)] && frames > 4;
    }
  }
  EXPECT_NEAR(dense_rows, 70, 24);
}

TEST_F(TrainControl, SparseKeyframesTrainDifferentlyResumeExactlyAndAreRecorded) {
  train::PriorTrainOptions straight = finetune("ks.h5", 6);
  straight.keyframe_prob = 0.5, straight.max_keyframes = 3;
  train::train_control(straight);
  const nn::Checkpoint a = nn::load_checkpoint(straight.out);
  EXPECT_EQ(a.config["train"]["keyframes"], 0.5);
  EXPECT_EQ(a.config["train"]["max_keyframes"], 3);
  train::PriorTrainOptions dense = finetune("kd.h5", 6);
  train::train_control(dense);
  EXPECT_NE(a.state_dict[0].second.to_vector(), nn::load_checkpoint(dense.out).state_dict[0].second.to_vector());

  train::PriorTrainOptions half = straight;
  half.out = path("kr.h5"), half.steps = 3;
  train::train_control(half);
  half.steps = 6, half.resume = true;
  train::PriorTrainOptions as_dense = half;
  as_dense.keyframe_prob = 0;
  testing::expect_error([&] { train::train_control(as_dense); }, {"--keyframes: the run used 0.5"});
  train::train_control(half);
  const nn::Checkpoint b = nn::load_checkpoint(half.out);
  for (size_t i = 0; i < a.state_dict.size(); ++i)
    EXPECT_EQ(a.state_dict[i].second.to_vector(), b.state_dict[i].second.to_vector()) << a.state_dict[i].first;
  // A dense run resumed sparse is refused as well.
  dense.resume = true, dense.steps = 8, dense.keyframe_prob = 0.25;
  testing::expect_error([&] { train::train_control(dense); }, {"--keyframes: the run used 0.0, this run asks for 0.25"});
}

TEST_F(TrainControl, BadInputFailsClearly) {
  using testing::expect_error;
  train::PriorTrainOptions o = finetune("x.h5", 2);
  o.masks.clear();
  expect_error([&] { train::train_control(o); }, {"at least one control mask"});
  o = finetune("x.h5", 2);
  o.init_from.clear();
  expect_error([&] { train::train_control(o); }, {"a prior to fine-tune is required"});
  o = finetune("x.h5", 2);
  o.masks = {"left_wirst"};
  expect_error([&] { train::train_control(o); }, {"unknown name 'left_wirst'", "left_wrist"});
  o = finetune("x.h5", 2);
  o.init_from = path("missing.h5");
  expect_error([&] { train::train_control(o); }, {"missing.h5"});
  train::PriorTrainOptions p = base("y.h5", 2);
  p.masks = {"left_wrist"};
  expect_error([&] { train::train_prior(p); }, {"masks are for fine-tuning"});
  o = finetune("x.h5", 2);
  o.keyframe_prob = 1.5;
  expect_error([&] { train::train_control(o); }, {"--keyframes is a probability in [0, 1], got 1.5"});
  o.keyframe_prob = 0.5, o.max_keyframes = 0;
  expect_error([&] { train::train_control(o); }, {"--max-keyframes must be at least 1, got 0"});
}

// eval control on a small procedural corpus: rows for every method and density, root control is
// exact on dense frames, keyframes are the controlled positions, and the gates compare what they say.
TEST(EvalControl, RowsGatesAndExactDenseRoot) {
  testing::TempDir dir;
  data::synth::SynthOptions so;
  so.out = dir.file("corpus");
  so.clips = 220;
  data::synth::synthesize_corpus(so);
  train::ClassifierTrainOptions c;
  c.data = so.out, c.out = dir.file("clf.h5");
  c.model.width = 32, c.model.layers = 1, c.model.heads = 2, c.model.ff = 48;
  c.batch = 24, c.steps = 10;
  train::train_classifier(c);
  train::PriorTrainOptions p;
  p.data = so.out, p.out = dir.file("prior.h5");
  p.model.latent_dim = 32, p.model.layers = 1, p.model.heads = 2, p.model.ff_size = 48, p.model.clip_dim = 16;
  p.batch = 8, p.steps = 2;
  train::train_prior(p);
  train::PriorTrainOptions f = p;
  f.model = {};
  f.init_from = p.out, f.out = dir.file("root.h5"), f.masks = {"root_horizontal"};
  train::train_control(f);
  f.out = dir.file("wrist.h5"), f.masks = {"left_wrist"};
  train::train_control(f);
  auto prior = nn::load_mdm(p.out), root = nn::load_mdm(dir.file("root.h5")), wrist = nn::load_mdm(dir.file("wrist.h5"));
  prior->eval(), root->eval(), wrist->eval();
  const train::Evaluator ev(c.out);
  train::ControlEvalOptions o;
  o.data = so.out, o.motions = 4, o.densities = {0, 2}, o.steps = 3, o.guidance_steps = 2;
  const train::ControlEvalResult r =
      train::evaluate_control(*prior, {{"root", root.get()}, {"wrist", wrist.get()}}, {{0, 1}}, ev, o);
  // (inpaint, finetuned, guided) × 2 singles + 1 blend, per density.
  ASSERT_EQ(r.rows.size(), 14u);
  for (const auto& row : r.rows) {
    EXPECT_TRUE(std::isfinite(row.scores.avg_err)) << row.method;
    EXPECT_GE(row.scores.traj_err_50, row.scores.loc_err_50 > 0 ? 1e-9 : 0.0);
    EXPECT_LE(row.scores.traj_err_50, row.scores.traj_err_20);
    // FID and diversity against the test motions themselves (OmniControl's table): scored, not dropped.
    EXPECT_TRUE(std::isfinite(row.scores.fid) && row.scores.fid > 0) << row.method << ": FID " << row.scores.fid;
    EXPECT_GT(row.scores.diversity, 0) << row.method;
    if (row.density == 0 && row.masks == std::vector<std::string>{"root_horizontal"}) {
      EXPECT_LT(row.scores.avg_err, 1e-4) << row.method << ": dense root velocities give the path exactly (xz)";
    }
  }
  // Gates: each single against inpainting, and the blend's two joints against their singles.
  ASSERT_EQ(r.gates.size(), 4u);
  EXPECT_EQ(r.gates[0].name, "finetuned_beats_inpainting_root_horizontal");
  EXPECT_EQ(r.gates[2].name, "blend_root_horizontal+left_wrist_pelvis");
  EXPECT_EQ(r.gates[3].name, "blend_root_horizontal+left_wrist_left_wrist");
  EXPECT_NE(r.table().find("finetuned+guidance"), std::string::npos);
  EXPECT_EQ(r.to_json()["rows"].size(), 14u);
  EXPECT_EQ(r.to_json()["rows"][0]["fid"], r.rows[0].scores.fid);
  using testing::expect_error;
  expect_error([&] { train::evaluate_control(*prior, {{"prior", prior.get()}}, {}, ev, o); }, {"not fine-tuned for control"});
  expect_error([&] { train::evaluate_control(*prior, {{"root", root.get()}}, {{0}}, ev, o); }, {"at least two models"});
}

}  // namespace
}  // namespace pm
