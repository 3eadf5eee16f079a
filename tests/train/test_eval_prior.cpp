// `eval prior` end to end on a small procedural corpus with a briefly trained evaluator and a
// barely trained prior: the real row is the ceiling (its FID against itself is zero, its accuracy is
// the evaluator's), an untrained prior scores clearly worse, the gates use the real row, and the
// whole evaluation is deterministic.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "data/humanml_dataset.h"
#include "data/motion_file.h"
#include "data/motion_repr.h"
#include "data/synth/corpus.h"
#include "nn/mdm.h"
#include "support/expect.h"
#include "support/temp_dir.h"
#include "train/eval_double_take.h"
#include "train/eval_prior.h"
#include "train/train_classifier.h"
#include "train/train_prior.h"

namespace pm {
namespace {

// One corpus, evaluator and prior for every test here (they take a few seconds to make).
class EvalPrior : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new testing::TempDir();
    data::synth::SynthOptions so;
    so.out = dir_->file("corpus");
    so.clips = 220;  // 10 per family; the test split holds about 15 % of them, with mirrors
    data::synth::synthesize_corpus(so);
    train::ClassifierTrainOptions c;
    c.data = so.out;
    c.out = dir_->file("clf.h5");
    c.model.width = 32, c.model.layers = 1, c.model.heads = 2, c.model.ff = 48;
    c.batch = 24, c.steps = 60, c.lr = 2e-3;
    train::train_classifier(c);
    train::PriorTrainOptions p;
    p.data = so.out;
    p.out = dir_->file("prior.h5");
    p.model.latent_dim = 32, p.model.layers = 1, p.model.heads = 2, p.model.ff_size = 48, p.model.clip_dim = 16;
    p.batch = 8, p.steps = 2, p.save_every = 2;
    train::train_prior(p);
  }
  static void TearDownTestSuite() { delete dir_; }

  static train::PriorEvalOptions options() {
    train::PriorEvalOptions o;
    o.data = dir_->file("corpus");
    o.prompts = 12;
    o.mm_prompts = 2, o.mm_repeats = 3, o.mm_pairs = 4;
    o.diversity_pairs = 50;
    o.steps = 4;
    o.batch = 5;  // several sampling batches, the last one partial
    o.seed = 3;
    return o;
  }
  static testing::TempDir* dir_;
};
testing::TempDir* EvalPrior::dir_ = nullptr;

TEST_F(EvalPrior, RealMotionsAgainstThemselvesHaveZeroFidAndTheEvaluatorsAccuracy) {
  const train::Evaluator ev(dir_->file("clf.h5"));
  data::HumanMLDataset test(dir_->file("corpus"), "test");
  const auto fam = train::read_families(dir_->file("corpus") + "/families.txt");
  Generator rng(1);
  std::vector<int64_t> idx;
  for (int64_t i = 0; i < test.size(); ++i) idx.push_back(i);
  const auto b = test.sample_batch(idx, rng);
  const Tensor raw = data::denormalize(b.motion, test.mean(), test.std_dev());
  std::vector<int64_t> labels;
  for (const auto& n : b.names) labels.push_back(ev.class_index(train::family_of(fam, n, "families.txt")));
  const Tensor emb = ev.run(raw, b.lengths).embedding;
  std::vector<int64_t> predicted;
  const train::SetScores s = train::score_set(ev, raw, b.lengths, labels, emb, 100, 0, &predicted);
  EXPECT_EQ(s.count, test.size());
  // The same set twice: Fréchet distance zero up to the double-precision square root (|Σ| ~ 1).
  EXPECT_NEAR(s.fid, 0.0, 1e-6);
  // The accuracy is the classifier's top-1 on these motions, counted directly.
  const auto pred = ev.run(raw, b.lengths).predicted;
  int64_t correct = 0;
  for (size_t i = 0; i < labels.size(); ++i) correct += pred[i] == labels[i];
  EXPECT_EQ(predicted, pred);
  EXPECT_DOUBLE_EQ(s.accuracy, static_cast<double>(correct) / static_cast<double>(labels.size()));
  EXPECT_GT(s.accuracy, 3.0 / 22);  // a briefly trained evaluator still beats chance (1/22) clearly
  EXPECT_GT(s.diversity, 0.0);
  EXPECT_GE(s.foot_skating, 0.0);
  EXPECT_LE(s.foot_skating, 1.0);
}

TEST_F(EvalPrior, AnUntrainedPriorScoresBelowTheRealCeilingAndTheGatesUseTheRealRow) {
  const auto model = nn::load_mdm(dir_->file("prior.h5"));
  model->eval();
  const train::Evaluator ev(dir_->file("clf.h5"));
  int64_t last_done = -1, last_total = 0;
  train::PriorEvalOptions o = options();
  o.progress = [&](int64_t done, int64_t total, const std::string&) {
    EXPECT_GE(done, last_done);
    last_done = done, last_total = total;
  };
  const train::PriorEvalResult r = train::evaluate_prior(*model, ev, o);
  EXPECT_EQ(last_done, last_total);
  EXPECT_EQ(r.real.count, 12);
  EXPECT_EQ(r.generated.count, 12);
  EXPECT_EQ(r.steps, 4);
  EXPECT_EQ(r.real.multimodality, -1.0);
  EXPECT_GT(r.generated.multimodality, 0.0);
  // Two training steps give noise, far from every real motion in the evaluator's space.
  EXPECT_GT(r.generated.fid, 2.0 * r.real.fid);
  ASSERT_EQ(r.gates.size(), 3u);
  EXPECT_EQ(r.gates[0].name, "accuracy");
  EXPECT_DOUBLE_EQ(r.gates[0].limit, 0.8);
  EXPECT_DOUBLE_EQ(r.gates[1].limit, 5.0 * r.real.fid);
  EXPECT_FALSE(r.gates[1].passed());
  EXPECT_DOUBLE_EQ(r.gates[2].limit, 1.5 * r.real.foot_skating);
  const nlohmann::json j = r.to_json();
  EXPECT_EQ(j["generated"]["count"], 12);
  EXPECT_TRUE(j["real"]["multimodality"].is_null());
  EXPECT_EQ(j["gates"].size(), 3u);
  EXPECT_NE(r.table().find("generated"), std::string::npos);

  // The same seed gives the same scores.
  o.progress = nullptr;
  const train::PriorEvalResult again = train::evaluate_prior(*model, ev, o);
  nlohmann::json a = r.to_json(), b = again.to_json();
  a.erase("sampling_seconds"), b.erase("sampling_seconds");
  EXPECT_EQ(a.dump(), b.dump());
}

TEST_F(EvalPrior, DoubleTakeEvaluationComparesThreeMethodsOnTheSamePrompts) {
  const auto model = nn::load_mdm(dir_->file("prior.h5"));
  model->eval();
  const train::Evaluator ev(dir_->file("clf.h5"));
  train::DoubleTakeEvalOptions o;
  o.data = dir_->file("corpus");
  o.sequences = 2, o.intervals = 3;
  o.diversity_pairs = 20;
  o.dt.steps = 4;
  o.dt.seed = 2;
  // One progress total over the three methods: 2 sequences × (4 naive + 4 first take + 4 + 4 second
  // take) steps, the second take's skip of 100/1000 rounding to 0 of 4 steps; never decreasing.
  int64_t last_done = -1, last_total = -1;
  bool monotone = true;
  o.progress = [&](int64_t done, int64_t total, const std::string&) {
    monotone = monotone && done >= last_done && (last_total < 0 || total == last_total);
    last_done = done, last_total = total;
  };
  const train::DoubleTakeEvalResult r = train::evaluate_double_take(*model, ev, o);
  EXPECT_TRUE(monotone);
  EXPECT_EQ(last_total, 32);
  EXPECT_EQ(last_done, 32);
  ASSERT_EQ(r.methods.size(), 3u);
  EXPECT_EQ(r.methods[0].method, "naive");
  EXPECT_EQ(r.methods[2].method, "double_take");
  for (const auto& m : r.methods) {
    EXPECT_EQ(m.intervals.count, 6);
    EXPECT_EQ(m.transitions, 4);  // 2 per sequence of 3 intervals
    EXPECT_GT(m.peak_jerk, 0.0);
    EXPECT_GT(m.area_under_jerk, 0.0);
    // 4 end intervals (one handshake) and 2 middle ones (two) make up the overall accuracy.
    EXPECT_NEAR(m.intervals.accuracy, (4 * m.accuracy_ends + 2 * m.accuracy_middle) / 6, 1e-12) << m.method;
    // The middle intervals by family add up to the 2 middle intervals and their accuracy.
    int64_t right = 0, count = 0;
    for (const auto& [name, fs] : m.middle_by_family) {
      EXPECT_NO_THROW(ev.class_index(name)) << name;
      for (const auto& [pred, n] : fs.mistaken_for) {
        EXPECT_NE(name, pred);
        EXPECT_NO_THROW(ev.class_index(pred)) << pred;
      }
      EXPECT_GE(fs.right(), 0);
      right += fs.right(), count += fs.count;
    }
    EXPECT_EQ(count, 2) << m.method;
    EXPECT_NEAR(static_cast<double>(right) / 2, m.accuracy_middle, 1e-12) << m.method;
  }
  // Per-interval agreement, paired against naive: the difference is the accuracies' difference.
  EXPECT_EQ(r.vs_naive(0).difference, 0.0);
  EXPECT_EQ(r.vs_naive(0).half_width_95, 0.0);
  for (size_t i = 0; i < 3; ++i) {
    const auto& m = r.methods[i];
    ASSERT_EQ(m.right.size(), 6u);
    int64_t right = 0;
    for (int8_t v : m.right) right += v;
    EXPECT_NEAR(static_cast<double>(right) / 6, m.intervals.accuracy, 1e-12) << m.method;
    EXPECT_EQ(r.vs_naive(i).count, 6);
    EXPECT_NEAR(r.vs_naive(i).difference, m.intervals.accuracy - r.methods[0].intervals.accuracy, 1e-12);
    EXPECT_EQ(r.to_json()["methods"][i]["intervals"]["right"].size(), 6u);
    EXPECT_EQ(r.to_json()["methods"][i]["intervals"]["vs_naive"]["difference"], r.vs_naive(i).difference);
  }
  EXPECT_NE(r.table().find("paired by interval"), std::string::npos);
  EXPECT_NEAR(r.real.intervals.accuracy, (4 * r.real.accuracy_ends + 2 * r.real.accuracy_middle) / 6, 1e-12);
  EXPECT_EQ(r.real.intervals.count, 6);
  EXPECT_GT(r.real.transitions, 0);
  // The methods differ only in the blending, so their samples differ.
  EXPECT_NE(r.methods[0].peak_jerk, r.methods[1].peak_jerk);
  ASSERT_EQ(r.gates.size(), 2u);
  EXPECT_DOUBLE_EQ(r.gates[0].limit, 0.5 * r.methods[0].peak_jerk);
  EXPECT_DOUBLE_EQ(r.gates[1].limit, r.methods[0].intervals.accuracy - 0.05);
  EXPECT_EQ(r.to_json()["methods"].size(), 3u);
  EXPECT_TRUE(r.to_json()["methods"][2]["intervals"]["middle_by_family"].is_object());
  EXPECT_NE(r.table().find("first_take"), std::string::npos);
  EXPECT_EQ(r.to_json()["settings"]["soft_mask"], "code");
  EXPECT_EQ(r.to_json()["settings"]["intervals"], 3);
  // The paper's soft mask changes the second take only: naive and the first take keep their bits.
  o.dt.mask = infer::SoftMask::kPaper;
  o.progress = nullptr;
  // --dump writes each method's sequences as motion files: 3 intervals of the prompts in order.
  std::filesystem::create_directories(dir_->file("dump"));
  o.dump = dir_->file("dump");
  const train::DoubleTakeEvalResult p = train::evaluate_double_take(*model, ev, o);
  for (const char* m : {"naive", "first_take", "double_take"})
    for (int s = 0; s < 2; ++s) {
      const data::MotionFile mf = data::read_motion_file(dir_->file("dump/" + std::string(m) + "_" + std::to_string(s) + ".h5"));
      EXPECT_EQ(mf.texts.size(), 3u) << m;
      EXPECT_EQ(*std::max_element(mf.segment.begin(), mf.segment.end()), 2) << m;
    }
  EXPECT_EQ(p.to_json()["settings"]["soft_mask"], "paper");
  EXPECT_EQ(p.methods[0].peak_jerk, r.methods[0].peak_jerk);
  EXPECT_EQ(p.methods[1].peak_jerk, r.methods[1].peak_jerk);
  EXPECT_NE(p.methods[2].peak_jerk, r.methods[2].peak_jerk);
  // Scored on the joints: the same samples (transitions are measured on joints either way), other
  // interval features for every set, the real and reference ones included, and the setting recorded.
  o.dt.mask = infer::SoftMask::kCode, o.dump.clear(), o.score_from_joints = true;
  const train::DoubleTakeEvalResult q = train::evaluate_double_take(*model, ev, o);
  EXPECT_EQ(r.to_json()["settings"]["score_from_joints"], false);
  EXPECT_EQ(q.to_json()["settings"]["score_from_joints"], true);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(q.methods[i].peak_jerk, r.methods[i].peak_jerk) << i;
    EXPECT_EQ(q.methods[i].transition_skating, r.methods[i].transition_skating) << i;
    EXPECT_NE(q.methods[i].intervals.fid, r.methods[i].intervals.fid) << i;
  }
  EXPECT_NE(q.real.intervals.fid, r.real.intervals.fid);
  EXPECT_EQ(q.real.peak_jerk, r.real.peak_jerk);
  o.intervals = 1;
  testing::expect_error([&] { train::evaluate_double_take(*model, ev, o); }, {"at least 2 intervals"});
}

TEST_F(EvalPrior, ScoringFromJointsIgnoresTheRotationsAndKeepsThePositions) {
  // Test items (raw features, random crops) re-derived from their joints: the rotation features a
  // sampler carried in over a handshake (here: every row's turned by 2 rad, a facing half-angle of
  // 1, as a turn in place leaves them) change nothing, bit for bit, since recover_from_ric reads no
  // rotation (a guard on that contract, which this option relies on); the positions in the facing
  // frame come back as they were; each row loses its last frame.
  data::HumanMLDataset test(dir_->file("corpus"), "test");
  Generator rng(5);
  const train::RealSet set = train::real_set(test, {0, 1, 2, 3}, rng);
  const int64_t T = set.features.size(1), F = data::kFeatures;
  Tensor turned = set.features.clone();
  for (int64_t i = 0; i < 4; ++i) {
    const int64_t n = set.lengths[static_cast<size_t>(i)];
    float* rows = turned.data() + i * T * F;
    const std::vector<double> theta = data::facing_angles(rows, n);
    data::shift_heading(rows, n, theta.data(), 1.0);
  }
  const Tensor saved = set.features.clone();
  Tensor a = set.features, b = turned;  // a shares set.features's storage until the call rebinds it
  std::vector<int64_t> na = set.lengths, nb = set.lengths;
  train::features_from_joints(a, na);
  train::features_from_joints(b, nb);
  EXPECT_EQ(set.features.to_vector(), saved.to_vector());  // the input is only read
  float moved = 0;  // the shift did turn the rotations
  for (int64_t k = 0; k < turned.numel(); ++k) moved = std::max(moved, std::abs(turned.data()[k] - set.features.data()[k]));
  EXPECT_GT(moved, 0.5f);
  ASSERT_EQ(a.shape(), set.features.shape());
  EXPECT_EQ(a.to_vector(), b.to_vector());
  for (int64_t i = 0; i < 4; ++i) {
    const int64_t n = set.lengths[static_cast<size_t>(i)];
    ASSERT_EQ(na[static_cast<size_t>(i)], n - 1);
    // Root-relative joint positions in the facing frame (x, z) and heights: the corpus made these
    // clips from joints the same way, so they agree to float rounding (1.5e-8 on two items) but for
    // the floor, the lowest joint over the clip's frames, which dropping the last frame can raise
    // (0.28 mm on the other two; 1 mm allowed).
    double worst = 0;
    for (int64_t t = 0; t < n - 1; ++t)
      for (int c = data::feat::kRic; c < data::feat::kRot; ++c)
        worst = std::max(worst, static_cast<double>(std::abs(a.data()[(i * T + t) * F + c] -
                                                            set.features.data()[(i * T + t) * F + c])));
    EXPECT_LT(worst, 1e-3) << "item " << i;
    for (int64_t t = n - 1; t < T; ++t)
      for (int64_t c = 0; c < F; ++c) ASSERT_EQ(a.data()[(i * T + t) * F + c], 0.0f);
  }
  Tensor small = Tensor::zeros(Shape{1, 4, 100});
  std::vector<int64_t> four = {4};
  testing::expect_error([&] { train::features_from_joints(small, four); }, {"expected HumanML3D's 263 features per row", "got 100"});
  Tensor one = Tensor::zeros(Shape{1, 4, F});
  std::vector<int64_t> five = {5};
  testing::expect_error([&] { train::features_from_joints(one, five); }, {"lengths in [2, 4]", "got 5"});
  std::vector<int64_t> single = {1};
  testing::expect_error([&] { train::features_from_joints(one, single); }, {"lengths in [2, 4]", "got 1"});
}

TEST(PairedDifference, MeanAndNormalIntervalOfThePerIntervalDifferences) {
  // Differences 0, 1, 0, 1: mean 0.5, sample variance 1/3, standard error sqrt(1/3 / 4).
  const train::PairedDifference p = train::paired_difference({1, 1, 0, 1}, {1, 0, 0, 0});
  EXPECT_EQ(p.count, 4);
  EXPECT_DOUBLE_EQ(p.difference, 0.5);
  EXPECT_NEAR(p.half_width_95, 1.96 * std::sqrt(1.0 / 12.0), 1e-12);
  // Identical results: no difference and no spread.
  const train::PairedDifference same = train::paired_difference({1, 0, 1}, {1, 0, 1});
  EXPECT_EQ(same.difference, 0.0);
  EXPECT_EQ(same.half_width_95, 0.0);
  // A method losing where the baseline is right counts negative.
  EXPECT_DOUBLE_EQ(train::paired_difference({0, 0}, {1, 0}).difference, -0.5);
  testing::expect_error([] { train::paired_difference({1, 0}, {1}); }, {"two equal, non-empty", "2 and 1"});
  testing::expect_error([] { train::paired_difference({}, {}); }, {"0 and 0"});
}

TEST(PoolDoubleTake, ConcatenatesTheDrawsIntervalsAndPairsThemWithNaives) {
  testing::TempDir dir;
  auto draw = [&](const std::string& name, const std::vector<std::vector<int>>& right) {
    nlohmann::json j = {{"methods", nlohmann::json::array()}};
    const char* names[] = {"naive", "first_take", "double_take"};
    for (size_t i = 0; i < right.size(); ++i)
      j["methods"].push_back({{"method", names[i]}, {"intervals", {{"right", right[i]}}}});
    std::ofstream(dir.file(name)) << j.dump();
    return dir.file(name);
  };
  const std::string a = draw("a.json", {{1, 1, 0}, {1, 0, 0}, {0, 1, 0}});
  const std::string b = draw("b.json", {{1, 0}, {1, 1}, {0, 0}});
  const train::PooledDoubleTake p = train::pool_double_take({a, b});
  ASSERT_EQ(p.methods.size(), 3u);
  EXPECT_EQ(p.methods[2].right, (std::vector<int8_t>{0, 1, 0, 0, 0}));
  EXPECT_DOUBLE_EQ(p.methods[0].accuracy(), 0.6);
  EXPECT_DOUBLE_EQ(p.methods[1].accuracy(), 0.6);
  // double_take - naive per interval: -1, 0, 0, -1, 0: mean -0.4, sample variance 0.3.
  const train::PairedDifference d = p.vs_naive(2);
  EXPECT_EQ(d.count, 5);
  EXPECT_DOUBLE_EQ(d.difference, -0.4);
  EXPECT_NEAR(d.half_width_95, 1.96 * std::sqrt(0.3 / 5), 1e-12);
  EXPECT_NE(p.table().find("double_take -40.0 ± 48.0 points"), std::string::npos) << p.table();
  EXPECT_DOUBLE_EQ(p.to_json()["methods"][2]["vs_naive"]["difference"].get<double>(), -0.4);
  // One file pools to itself.
  EXPECT_EQ(train::pool_double_take({a}).methods[1].right, (std::vector<int8_t>{1, 0, 0}));

  // Files that cannot be pooled say which and why.
  const std::string two = draw("two.json", {{1}, {0}});
  testing::expect_error([&] { train::pool_double_take({a, two}); }, {"two.json", "expected 3 methods", "found 2"});
  nlohmann::json old = {{"methods", {{{"method", "naive"}, {"intervals", {{"accuracy", 0.5}}}}}}};
  std::ofstream(dir.file("old.json")) << old.dump();
  testing::expect_error([&] { train::pool_double_take({dir.file("old.json")}); },
                        {"old.json", "naive has no per-interval \"right\" list", "rerun"});
  std::ofstream(dir.file("bad.json")) << "{\"methods\": [";
  testing::expect_error([&] { train::pool_double_take({dir.file("bad.json")}); }, {"bad.json", "not valid JSON"});
  const std::string wrong = draw("wrong.json", {{1, 2}, {0, 0}, {0, 0}});
  testing::expect_error([&] { train::pool_double_take({wrong}); }, {"expected 0 or 1 per interval, found 2"});
  testing::expect_error([&] { train::pool_double_take({dir.file("none.json")}); }, {"cannot open", "none.json"});
  testing::expect_error([] { train::pool_double_take({}); }, {"at least one"});
}

TEST_F(EvalPrior, BadOptionsFailClearly) {
  const auto model = nn::load_mdm(dir_->file("prior.h5"));
  const train::Evaluator ev(dir_->file("clf.h5"));
  train::PriorEvalOptions o = options();
  o.prompts = 100000;
  testing::expect_error([&] { train::evaluate_prior(*model, ev, o); }, {"test items", "100000 prompts need at least"});
  o = options();
  o.mm_repeats = 1;
  testing::expect_error([&] { train::evaluate_prior(*model, ev, o); }, {"at least 2 repeats"});
  testing::expect_error([&] { train::Evaluator bad(dir_->file("prior.h5")); }, {"classifier config: expected"});
}

}  // namespace
}  // namespace pm
