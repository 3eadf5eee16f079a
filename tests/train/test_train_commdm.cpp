// Training ComMDM's block end to end on a tiny two-person corpus and a tiny prior: the checkpoint
// holds the prior bit for bit (renamed) and a changed block, a resumed run equals a straight one,
// --max-train keeps N sequences with their mirrors, prefix mode trains too, and bad input fails
// with a clear message.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "data/motion_repr.h"
#include "data/synth/corpus.h"
#include "data/two_person_dataset.h"
#include "nn/commdm.h"
#include "support/expect.h"
#include "support/gradcheck.h"
#include "support/temp_dir.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/ops.h"
#include "train/train_commdm.h"

namespace pm {
namespace {

class TrainComMdm : public testing::TempDirTest {
 protected:
  void SetUp() override {
    data::synth::SynthOptions s;
    s.seed = 3, s.two_person = true, s.out = path("pairs");
    s.train_pairs = 4, s.val_pairs = 1, s.test_pairs = 1;
    data::synth::synthesize_corpus(s);
    nn::MdmConfig c;
    c.latent_dim = 16, c.layers = 2, c.heads = 2, c.ff_size = 24, c.clip_dim = 8;
    nn::BuiltinTextOptions t;
    t.vocab = {"a", "and", "other", "people", "person", "the", "two"};
    t.output_dim = 8;
    c.text_encoder = t.to_json();
    Generator init(1);
    prior_ = std::make_unique<nn::Mdm>(c, init);
    nn::save_mdm(path("prior.h5"), *prior_);
  }
  train::ComMdmTrainOptions options(const std::string& name, int64_t steps) const {
    train::ComMdmTrainOptions o;
    o.prior = path("prior.h5");
    o.data = path("pairs");
    o.out = path(name);
    o.block.split = 1, o.block.heads = 2, o.block.ff_size = 20;
    o.batch = 3, o.steps = steps, o.save_every = 4, o.lr = 1e-3, o.seed = 9;
    return o;
  }
  // A loss term's weight option (key: its name in the run's record, --key with dashes): the first
  // step's loss grows linearly in it (the same weights, batches, noise and t); it is stored only
  // when positive, must match to resume, and a negative one is refused.
  void expect_loss_weight(double train::ComMdmTrainOptions::*weight, const std::string& key) const {
    std::string flag = "--" + key;
    std::replace(flag.begin(), flag.end(), '_', '-');
    train::ComMdmTrainOptions plain = options(key + "0.h5", 1), weighted = options(key + "1.h5", 1),
                              heavy = options(key + "3.h5", 1);
    weighted.*weight = 1.0, heavy.*weight = 3.0;
    const double l0 = train::train_commdm(plain).loss, l1 = train::train_commdm(weighted).loss,
                 l3 = train::train_commdm(heavy).loss;
    EXPECT_GT(l1, l0) << key;
    EXPECT_NEAR(l3 - l0, 3.0 * (l1 - l0), 1e-5 * l3) << key;
    EXPECT_EQ(nn::load_checkpoint(weighted.out).config.at("train_commdm").at(key), 1.0);
    EXPECT_FALSE(nn::load_checkpoint(plain.out).config.at("train_commdm").contains(key));
    train::ComMdmTrainOptions other = weighted;
    other.steps = 2, other.resume = true, other.*weight = 0.0;
    testing::expect_error([&] { train::train_commdm(other); }, {flag + ": the run used 1.0, this run asks for 0.0"});
    other.*weight = 1.0;
    EXPECT_EQ(train::train_commdm(other).step, 2) << key;
    weighted.*weight = -1.0, weighted.out = path(key + "neg.h5");
    testing::expect_error([&] { train::train_commdm(weighted); }, {flag + " must be >= 0", "-1"});
  }
  std::unique_ptr<nn::Mdm> prior_;
};

std::map<std::string, std::vector<float>> tensors(const nn::NamedTensors& s) {
  std::map<std::string, std::vector<float>> out;
  for (const auto& [k, t] : s) out[k] = t.to_vector();
  return out;
}

TEST_F(TrainComMdm, OnlyTheBlockChangesAndResumeIsExact) {
  const train::ComMdmTrainOptions straight = options("straight.h5", 10);
  const train::TrainResult r = train::train_commdm(straight);
  EXPECT_EQ(r.step, 10);
  nn::Checkpoint a = nn::load_checkpoint(straight.out);
  const auto trained = tensors(a.state_dict);
  const auto prior = tensors(nn::split_prior_state(prior_->state_dict(), 1));
  for (const auto& [k, v] : prior) {
    ASSERT_TRUE(trained.count(k)) << k;
    EXPECT_EQ(trained.at(k), v) << k << " changed";  // bit-identical frozen prior
  }
  Generator block_init(9 ^ 0xC0FFEE1234567ull);  // the trainer's initialisation of the block
  auto fresh = nn::commdm_from_prior(path("prior.h5"), straight.block, block_init);
  int changed = 0, block = 0;
  for (const auto& [k, v] : tensors(fresh->state_dict()))
    if (k.rfind("multi_person.", 0) == 0) ++block, changed += trained.at(k) != v;
  EXPECT_EQ(changed, block);
  EXPECT_EQ(a.config.at("multi_backbone_split"), 1);
  // Only the block has optimizer state.
  for (const auto& [k, v] : a.optimizer) EXPECT_EQ(k.rfind("multi_person.", 0), 0u) << k;

  train::ComMdmTrainOptions half = options("resumed.h5", 6);
  train::train_commdm(half);
  half.steps = 10, half.resume = true;
  train::train_commdm(half);
  nn::Checkpoint b = nn::load_checkpoint(half.out);
  EXPECT_EQ(b.step, 10);
  EXPECT_EQ(tensors(b.state_dict), trained);
  EXPECT_EQ(tensors(b.optimizer), tensors(a.optimizer));
}

TEST_F(TrainComMdm, Bf16PriorPrecisionTrainsTheBlockAndResumesExactly) {
  if (!kernels::bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  train::ComMdmTrainOptions fp32 = options("fp32.h5", 4), straight = options("bf16.h5", 4);
  straight.prior_precision = "bf16";
  train::train_commdm(fp32);
  const train::TrainResult r = train::train_commdm(straight);
  EXPECT_TRUE(std::isfinite(r.loss));
  const auto a = tensors(nn::load_checkpoint(straight.out).state_dict), f = tensors(nn::load_checkpoint(fp32.out).state_dict);
  for (const auto& [k, v] : tensors(nn::split_prior_state(prior_->state_dict(), 1))) EXPECT_EQ(a.at(k), v) << k;
  EXPECT_NE(a.at("multi_person.canon_out.weight"), f.at("multi_person.canon_out.weight"));  // bf16 really ran
  train::ComMdmTrainOptions half = options("half.h5", 2);
  half.prior_precision = "bf16";
  train::train_commdm(half);
  train::ComMdmTrainOptions other = half;
  other.steps = 4, other.resume = true, other.prior_precision = "fp32";
  testing::expect_error([&] { train::train_commdm(other); }, {"--prior-precision", "\"bf16\"", "\"fp32\""});
  half.steps = 4, half.resume = true;
  train::train_commdm(half);
  EXPECT_EQ(tensors(nn::load_checkpoint(half.out).state_dict), a);
  train::ComMdmTrainOptions bad = options("bad.h5", 1);
  bad.prior_precision = "fp16";
  testing::expect_error([&] { train::train_commdm(bad); }, {"fp16"});
}

TEST_F(TrainComMdm, PrefixModeAndMaxTrain) {
  train::ComMdmTrainOptions o = options("prefix.h5", 3);
  o.mode = "prefix";
  o.max_train = 2;
  EXPECT_TRUE(std::isfinite(train::train_commdm(o).loss));
  const nn::Checkpoint ck = nn::load_checkpoint(o.out);
  EXPECT_EQ(ck.config.at("cond_mask_prob"), 1.0f);  // unconditional, as the original hard-codes
  EXPECT_EQ(ck.config.at("train_commdm").at("sequences"), 4);  // 2 sequences and their mirrors
  data::TwoPersonOptions d;
  d.max_sequences = 1;
  EXPECT_EQ(data::TwoPersonDataset(path("pairs"), {"train"}, d).num_sequences(), 2);
}

TEST_F(TrainComMdm, PrefixModeResumesExactlyAndRefusesOtherSettings) {
  train::ComMdmTrainOptions straight = options("p_straight.h5", 8);
  straight.mode = "prefix";
  train::train_commdm(straight);
  train::ComMdmTrainOptions half = straight;
  half.out = path("p_resumed.h5"), half.steps = 4;
  train::train_commdm(half);
  // Resuming with other settings would not continue exactly: refused, each difference named.
  train::ComMdmTrainOptions other = half;
  other.steps = 8, other.resume = true, other.batch = 4, other.block.func = "in_other_out_cur";
  testing::expect_error([&] { train::train_commdm(other); },
                        {"cannot resume", "--batch: the run used 3, this run asks for 4", "--func", "in_other_out_cur"});
  other = half;
  other.steps = 8, other.resume = true, other.mode = "text";
  testing::expect_error([&] { train::train_commdm(other); }, {"--mode: the run used \"prefix\""});
  half.steps = 8, half.resume = true;
  train::train_commdm(half);
  EXPECT_EQ(tensors(nn::load_checkpoint(half.out).state_dict), tensors(nn::load_checkpoint(straight.out).state_dict));
}

TEST_F(TrainComMdm, CanonGainIsStoredChangesTheTargetAndMustMatchToResume) {
  train::ComMdmTrainOptions plain = options("gain1.h5", 2), gained = options("gain10.h5", 2);
  gained.block.canon_gain = 10.0f;
  const double l1 = train::train_commdm(plain).loss, l10 = train::train_commdm(gained).loss;
  // The same batches, noise and t: only the canon frame's 4 target numbers (and their x_t) differ.
  EXPECT_NE(l1, l10);
  EXPECT_EQ(nn::load_checkpoint(gained.out).config.at("canon_gain"), 10.0f);
  EXPECT_EQ(nn::load_checkpoint(plain.out).config.at("canon_gain"), 1.0f);
  EXPECT_EQ(nn::load_commdm(gained.out)->com_config.canon_gain, 10.0f);
  train::ComMdmTrainOptions other = gained;
  other.steps = 3, other.resume = true, other.block.canon_gain = 1.0f;
  testing::expect_error([&] { train::train_commdm(other); }, {"--canon-gain: the run used 10"});
  gained.block.canon_gain = 0.0f, gained.out = path("gain0.h5");
  testing::expect_error([&] { train::train_commdm(gained); }, {"canon_gain must be a positive number"});
}

TEST_F(TrainComMdm, CanonSigmaIsStoredAndMustMatchToResume) {
  train::ComMdmTrainOptions plain = options("s0.h5", 2), precond = options("s1.h5", 2);
  precond.block.canon_sigma = 0.1f;
  // The same batches, noise and t: only the canon path differs.
  EXPECT_NE(train::train_commdm(plain).loss, train::train_commdm(precond).loss);
  EXPECT_FLOAT_EQ(nn::load_checkpoint(precond.out).config.at("canon_sigma").get<float>(), 0.1f);
  EXPECT_FALSE(nn::load_checkpoint(plain.out).config.contains("canon_sigma"));
  EXPECT_FLOAT_EQ(nn::load_commdm(precond.out)->com_config.canon_sigma, 0.1f);
  train::ComMdmTrainOptions other = precond;
  other.steps = 3, other.resume = true, other.block.canon_sigma = 0.0f;
  testing::expect_error([&] { train::train_commdm(other); }, {"--canon-sigma: the run used 0.1"});
}

// canon_l2 by hand, and --canon-weight: the first step's loss grows by exactly weight × that error.
TEST_F(TrainComMdm, CanonWeightAddsTheCanonNumbersErrorAndMustMatchToResume) {
  Tensor pred = Tensor::zeros(Shape{2, 3, 6}), target = Tensor::zeros(Shape{2, 3, 6});
  pred.data()[0] = 1.0f, pred.data()[3] = 2.0f;  // row 0's canon: errors 1 and 2
  pred.data()[4] = 9.0f, pred.data()[6] = 9.0f;  // beyond the 4 numbers, and frame 1: not counted
  target.data()[18 + 1] = -3.0f;                 // row 1's canon: error 3
  EXPECT_FLOAT_EQ(train::canon_l2(pred, target).item(), (1.0f + 4.0f + 9.0f) / 8.0f);
  testing::expect_error([&] { train::canon_l2(pred, Tensor::zeros(Shape{2, 3, 5})); }, {"canon_l2", "[2, 3, 5]"});

  expect_loss_weight(&train::ComMdmTrainOptions::canon_weight, "canon_weight");
}

// pair_joint_l2: the placement of the header, by hand with data::place_person1 and decode_canon (in
// double), for rows of both current persons; zero at the truth; a placement off by δ metres costs
// δ²/3 (the mean over x, y, z); the same for the root alone; its gradient by central differences.
struct PairRows {
  Tensor pred, target, other, mask, mean, std;
  std::vector<int64_t> current;
  float gain = 3.0f;
};

PairRows pair_rows() {
  const int64_t B = 4, T1 = 6, F = data::kFeatures;
  PairRows r;
  Generator g(17);
  auto rows = [&](float canon_scale) {
    Tensor x = mul(Tensor::randn(Shape{B, T1, F}, g), 0.3f);
    for (int64_t b = 0; b < B; ++b)
      for (int k = 0; k < F; ++k) x.data()[b * T1 * F + k] = k < 4 ? x.data()[b * T1 * F + k] * canon_scale : 0.0f;
    return x;
  };
  r.target = rows(r.gain);  // canon numbers of about ±0.9 in the diffusion's space: ±0.3 in the frame, ±3 m
  r.other = rows(r.gain);
  r.pred = add(r.target, mul(rows(0.5f * r.gain), 0.5f));
  r.mean = mul(Tensor::randn(Shape{F}, g), 0.1f);
  r.std = add(mul(Tensor::rand(Shape{F}, g), 0.5f), 0.5f);
  r.mask = Tensor::ones(Shape{B, T1});
  r.mask.data()[1 * T1 + 5] = 0.0f, r.mask.data()[1 * T1 + 4] = 0.0f;  // row 1: 3 valid frames
  r.current = {0, 1, 1, 0};
  return r;
}

// count: the first `count` of the 22 joints (1: the root only).
double pair_joint_l2_by_hand(const PairRows& r, int64_t count) {
  const int64_t B = r.pred.size(0), T1 = r.pred.size(1), T = T1 - 1, F = r.pred.size(2), J = data::kJoints;
  auto canon = [&](const Tensor& x, int64_t b) {
    Tensor c = Tensor::zeros(Shape{F});
    for (int k = 0; k < 4; ++k) c.data()[k] = x.data()[b * T1 * F + k] / r.gain;
    return c;
  };
  auto joints = [&](const Tensor& x, int64_t b) {
    Tensor f = Tensor::empty(Shape{T, F});
    for (int64_t t = 0; t < T; ++t)
      for (int64_t k = 0; k < F; ++k)
        f.data()[t * F + k] = x.data()[(b * T1 + 1 + t) * F + k] * r.std.data()[k] + r.mean.data()[k];
    return data::recover_from_ric(f);  // (T, J, 3)
  };
  // Person 0 seen from person 1's placed frame: Mᵀ·(j − d), M = R0·R1ᵀ, d = t1 − t0.
  auto from_person1 = [&](const Tensor& j0, const Tensor& c0, const Tensor& c1) {
    const data::CanonPose a = data::decode_canon(c0), p = data::decode_canon(c1);
    Tensor out = Tensor::empty(j0.shape());
    for (int64_t n = 0; n < j0.numel() / 3; ++n) {
      double v[3];
      for (int i = 0; i < 3; ++i) v[i] = j0.data()[3 * n + i] - (p.translation[i] - a.translation[i]);
      for (int i = 0; i < 3; ++i) {  // (Mᵀ v)_i = Σ_k M[k][i] v_k, M[k][i] = Σ_l R0[k][l] R1[i][l]
        double acc = 0;
        for (int k = 0; k < 3; ++k) {
          double mki = 0;
          for (int l = 0; l < 3; ++l) mki += static_cast<double>(a.rotation[3 * k + l]) * p.rotation[3 * i + l];
          acc += mki * v[k];
        }
        out.data()[3 * n + i] = static_cast<float>(acc);
      }
    }
    return out;
  };
  double total = 0;
  for (int64_t b = 0; b < B; ++b) {
    const Tensor oc = canon(r.other, b);
    auto place = [&](const Tensor& x) {
      return r.current[static_cast<size_t>(b)] == 1 ? data::place_person1(joints(x, b), oc, canon(x, b))
                                                   : from_person1(joints(x, b), canon(x, b), oc);
    };
    const Tensor p = place(r.pred), q = place(r.target);
    double err = 0, valid = 0;
    for (int64_t t = 0; t < T; ++t) {
      if (r.mask.data()[b * T1 + 1 + t] == 0.0f) continue;
      valid += 1;
      for (int64_t i = 0; i < count * 3; ++i) {
        const double d = static_cast<double>(p.data()[t * J * 3 + i]) - q.data()[t * J * 3 + i];
        err += d * d;
      }
    }
    total += err / (valid * static_cast<double>(count) * 3);
  }
  return total / static_cast<double>(B);
}

TEST(PairJointL2, PlacesTheCurrentPersonAsPlacePerson1Does) {
  const PairRows r = pair_rows();
  auto loss = [&](const Tensor& pred, bool root_only = false) {
    return train::pair_joint_l2(pred, r.target, r.other, r.mask, r.current, r.mean, r.std, r.gain, root_only).item();
  };
  const double want = pair_joint_l2_by_hand(r, data::kJoints), want_root = pair_joint_l2_by_hand(r, 1);
  EXPECT_GT(want, 0.01);
  EXPECT_GT(want_root, 0.01);
  // The placement dominates both, but the body counts too: they differ by more than ten times the
  // 1e-5 relative tolerance below, so those checks tell the root's loss from the whole body's.
  EXPECT_GT(std::abs(want - want_root), 1e-4 * want);
  // Float against double over a few frames of integrated roots and turned joints: 1e-5 relative.
  EXPECT_NEAR(loss(r.pred), want, 1e-5 * want);
  EXPECT_NEAR(loss(r.pred, true), want_root, 1e-5 * want_root);
  EXPECT_EQ(loss(r.target), 0.0);
  // The current person's canon translation off by δ = 0.5 m along x: every placed joint moves by
  // 0.5 m (rotated for current 0), so each coordinate costs δ²/3 on average.
  Tensor shifted = r.target.clone();
  const int64_t T1 = r.target.size(1), F = r.target.size(2);
  for (int64_t b = 0; b < 4; ++b) shifted.data()[b * T1 * F + 2] += 0.05f * r.gain;
  EXPECT_NEAR(loss(shifted), 0.25 / 3.0, 1e-5);
  EXPECT_NEAR(loss(shifted, true), 0.25 / 3.0, 1e-5);
  testing::expect_error([&] { train::pair_joint_l2(r.pred, r.target, r.other, r.mask, {0, 1}, r.mean, r.std, 1.0f); },
                        {"pair_joint_l2", "expected 4 current persons, got 2"});
  testing::expect_error([&] { train::pair_joint_l2(r.pred, r.target, r.other, r.mask, {0, 1, 2, 0}, r.mean, r.std, 1.0f); },
                        {"row 2's current person must be 0 or 1, got 2"});
  testing::expect_error(
      [&] { train::pair_joint_l2(r.pred, r.target, narrow(r.other, 1, 0, 5), r.mask, r.current, r.mean, r.std, 1.0f); },
      {"pair_joint_l2", "[4, 5, 263]"});
}

TEST(PairJointL2, GradientMatchesFiniteDifferences) {
  PairRows r = pair_rows();
  r.pred.set_requires_grad(true);
  testing::GradcheckOptions o;
  o.max_checks = 600;
  for (bool root_only : {false, true})
    EXPECT_TRUE(testing::gradcheck(
        [&](const std::vector<Tensor>& in) {
          return train::pair_joint_l2(in[0], r.target, r.other, r.mask, r.current, r.mean, r.std, r.gain, root_only);
        },
        {r.pred}, o))
        << "root_only " << root_only;
}

// --pair-joint-weight: the first step's loss grows linearly in the weight; stored, must match to resume.
TEST_F(TrainComMdm, PairJointWeightAddsThePlacedJointsErrorAndMustMatchToResume) {
  expect_loss_weight(&train::ComMdmTrainOptions::pair_joint_weight, "pair_joint_weight");
  expect_loss_weight(&train::ComMdmTrainOptions::pair_root_weight, "pair_root_weight");
}

// --canon-at-crop: the same first batch with each window's own canon frames gives another loss; the
// choice is stored and must match to resume.
TEST_F(TrainComMdm, CanonAtCropIsStoredChangesTheTargetAndMustMatchToResume) {
  train::ComMdmTrainOptions plain = options("c0.h5", 1), crop = options("c1.h5", 1);
  plain.canon_weight = crop.canon_weight = 1.0;  // so the canon's part of the loss is not lost in float rounding
  crop.canon_at_crop = true;
  const double l0 = train::train_commdm(plain).loss, l1 = train::train_commdm(crop).loss;
  EXPECT_NE(l0, l1);
  EXPECT_EQ(nn::load_checkpoint(crop.out).config.at("train_commdm").at("canon_at_crop"), true);
  EXPECT_FALSE(nn::load_checkpoint(plain.out).config.at("train_commdm").contains("canon_at_crop"));
  train::ComMdmTrainOptions other = crop;
  other.steps = 2, other.resume = true, other.canon_at_crop = false;
  testing::expect_error([&] { train::train_commdm(other); }, {"--canon-at-crop: the run used true, this run asks for false"});
  other.canon_at_crop = true;
  EXPECT_EQ(train::train_commdm(other).step, 2);
}

// --order-by-side and --no-mirrors choose the windows the block trains on: on a corpus with a pair
// side by side (8 pairs, one of each family), four steps with either give other weights than
// without; each is stored only when on and must match to resume.
TEST_F(TrainComMdm, OrderBySideAndNoMirrorsAreStoredChangeTheDataAndMustMatchToResume) {
  data::synth::SynthOptions s;
  s.seed = 3, s.two_person = true, s.out = path("families");
  s.train_pairs = 8, s.val_pairs = 1, s.test_pairs = 0;
  data::synth::synthesize_corpus(s);
  auto run = [&](const std::string& name, bool order, bool no_mirrors) {
    train::ComMdmTrainOptions o = options(name, 4);
    o.data = path("families"), o.mode = "text", o.order_by_side = order, o.no_mirrors = no_mirrors;
    train::train_commdm(o);
    return o;
  };
  const train::ComMdmTrainOptions plain = run("plain.h5", false, false), order = run("order.h5", true, false),
                                  nomirror = run("nomirror.h5", false, true);
  const auto w0 = tensors(nn::load_checkpoint(plain.out).state_dict);
  EXPECT_NE(w0, tensors(nn::load_checkpoint(order.out).state_dict));
  EXPECT_NE(w0, tensors(nn::load_checkpoint(nomirror.out).state_dict));
  const nlohmann::json rec = nn::load_checkpoint(plain.out).config.at("train_commdm");
  EXPECT_FALSE(rec.contains("order_by_side"));
  EXPECT_FALSE(rec.contains("no_mirrors"));
  EXPECT_EQ(nn::load_checkpoint(order.out).config.at("train_commdm").at("order_by_side"), true);
  EXPECT_EQ(nn::load_checkpoint(nomirror.out).config.at("train_commdm").at("no_mirrors"), true);
  // A run with `flag` on resumes only with it on, and a prefix-mode run refuses it.
  auto must_match = [&](const train::ComMdmTrainOptions& run, bool train::ComMdmTrainOptions::*flag,
                        const std::string& name) {
    train::ComMdmTrainOptions other = run;
    other.steps = 6, other.resume = true, other.*flag = false;
    testing::expect_error([&] { train::train_commdm(other); }, {name + ": the run used true, this run asks for false"});
    other.*flag = true;
    EXPECT_EQ(train::train_commdm(other).step, 6) << name;
    if (name == "--no-mirrors") return;  // no mirrors is fine in prefix mode
    other = options("prefix_" + name.substr(2) + ".h5", 1);
    other.mode = "prefix", other.*flag = true;
    testing::expect_error([&] { train::train_commdm(other); }, {name + " needs text mode"});
  };
  must_match(order, &train::ComMdmTrainOptions::order_by_side, "--order-by-side");
  must_match(nomirror, &train::ComMdmTrainOptions::no_mirrors, "--no-mirrors");
  // --text-from-start: the same.
  train::ComMdmTrainOptions start = options("start.h5", 4);
  start.data = path("families"), start.mode = "text", start.text_from_start = true;
  train::train_commdm(start);
  EXPECT_NE(w0, tensors(nn::load_checkpoint(start.out).state_dict));
  EXPECT_FALSE(rec.contains("text_from_start"));
  EXPECT_EQ(nn::load_checkpoint(start.out).config.at("train_commdm").at("text_from_start"), true);
  must_match(start, &train::ComMdmTrainOptions::text_from_start, "--text-from-start");
}

// --zero-canon-head: canon_out starts at zero, so after one AdamW step (at most lr per weight) it is
// within lr of zero, where PyTorch's initialisation leaves it at up to 1/√D; the bag of words
// starts at an embedding's scale. Stored, and must match to resume.
TEST_F(TrainComMdm, ZeroCanonHeadStartsTheCanonAtZeroAndMustMatchToResume) {
  train::ComMdmTrainOptions plain = options("z0.h5", 1), zero = options("z1.h5", 1);
  plain.block_words = zero.block_words = true;
  zero.zero_canon_head = true;
  train::train_commdm(plain);
  train::train_commdm(zero);
  auto largest = [](const nn::NamedTensors& s, const std::string& key) {
    for (const auto& [k, t] : s)
      if (k == key) {
        float m = 0;
        for (float v : t.to_vector()) m = std::max(m, std::abs(v));
        return m;
      }
    ADD_FAILURE() << key << " missing";
    return 0.0f;
  };
  const nn::Checkpoint a = nn::load_checkpoint(plain.out), b = nn::load_checkpoint(zero.out);
  const float lr = static_cast<float>(zero.lr);
  EXPECT_LE(largest(b.state_dict, "multi_person.canon_out.weight"), lr * 1.001f);
  EXPECT_LE(largest(b.state_dict, "multi_person.canon_out.bias"), lr * 1.001f);
  EXPECT_GT(largest(a.state_dict, "multi_person.canon_out.weight"), 10 * lr);  // 16 wide: up to 0.25
  // N(0, 1) over 16 × |V| weights reaches past 1.5; Linear's init stays within 1/√|V| + lr.
  EXPECT_GT(largest(b.state_dict, "multi_person.words.weight"), 1.5f);
  EXPECT_LT(largest(a.state_dict, "multi_person.words.weight"), 0.5f);
  EXPECT_EQ(b.config.at("train_commdm").at("zero_canon_head"), true);
  EXPECT_FALSE(a.config.at("train_commdm").contains("zero_canon_head"));
  train::ComMdmTrainOptions other = zero;
  other.steps = 2, other.resume = true, other.zero_canon_head = false;
  testing::expect_error([&] { train::train_commdm(other); }, {"--zero-canon-head: the run used true, this run asks for false"});
}

TEST_F(TrainComMdm, InitBlockStartsFromAnotherRunsBlockWithAFreshOptimizer) {
  train::ComMdmTrainOptions first = options("first.h5", 4);
  first.block_words = true;
  train::train_commdm(first);
  train::ComMdmTrainOptions next = options("next.h5", 1);
  next.block_words = true, next.init_block = first.out, next.seed = 10;
  train::train_commdm(next);
  const nn::Checkpoint a = nn::load_checkpoint(first.out), b = nn::load_checkpoint(next.out);
  // One AdamW step from a fresh state moves each weight by at most lr (m̂/√v̂ is ±1 on the first
  // step; no weight decay here), where a fresh block starts ~0.1–0.5 away from the trained one.
  const auto before = tensors(a.state_dict), after = tensors(b.state_dict);
  float moved = 0;
  for (const auto& [k, v] : after) {
    const std::vector<float>& w = before.at(k);
    for (size_t i = 0; i < v.size(); ++i) moved = std::max(moved, std::abs(v[i] - w[i]));
    if (k.rfind("multi_person.", 0) != 0) {
      EXPECT_EQ(v, w) << k;  // the prior is the same, bit for bit
    }
  }
  EXPECT_GT(moved, 0.0f);
  EXPECT_LE(moved, static_cast<float>(next.lr) * 1.001f);
  EXPECT_EQ(b.step, 1);
  EXPECT_EQ(b.config.at("train_commdm").at("init_block"), first.out);
  EXPECT_EQ(b.config.at("train_commdm").at("init_block_step"), 4);
  // A fresh AdamW after one step: m = (1 − β1)·g and v = (1 − β2)·g², so v = 0.1·m² everywhere
  // (a carried-over state would hold four steps' moments instead).
  EXPECT_EQ(b.optimizer.size(), a.optimizer.size());  // the block's state only, as any run's
  std::map<std::string, std::vector<float>> moments = tensors(b.optimizer);
  int64_t checked = 0;
  for (const auto& [k, m] : moments) {
    if (k.size() < 8 || k.compare(k.size() - 8, 8, ".exp_avg") != 0) continue;
    const std::vector<float>& v = moments.at(k + "_sq");
    for (size_t i = 0; i < m.size(); ++i, ++checked)
      ASSERT_NEAR(v[i], 0.1 * double(m[i]) * m[i], 1e-6 * std::abs(v[i]) + 1e-30) << k << " " << i;
  }
  EXPECT_GT(checked, 1000);
  // Resuming asks for the same --init-block, as the run's record keeps it.
  train::ComMdmTrainOptions more = next;
  more.steps = 2, more.resume = true;
  train::train_commdm(more);
  more.steps = 3, more.init_block.clear();
  testing::expect_error([&] { train::train_commdm(more); }, {"--init-block: the run used \"" + first.out});
  train::ComMdmTrainOptions again = first;
  again.steps = 5, again.resume = true, again.init_block = next.out;
  testing::expect_error([&] { train::train_commdm(again); }, {"--init-block: the run used \"\""});

  // Another block shape, another prior, and a fresh-initialisation option are refused.
  train::ComMdmTrainOptions roles = next;
  roles.out = path("roles.h5"), roles.block.person_roles = true;
  testing::expect_error([&] { train::train_commdm(roles); },
                        {"first.h5's block is not the one this run builds", "--person-roles: this run has true, the block false"});
  train::ComMdmTrainOptions words = next;
  words.out = path("words.h5"), words.block_words = false;
  testing::expect_error([&] { train::train_commdm(words); }, {"--block-words: this run has false, the block true"});
  train::ComMdmTrainOptions prefix = next;
  prefix.out = path("prefix.h5"), prefix.mode = "prefix", prefix.block_words = false;
  testing::expect_error([&] { train::train_commdm(prefix); }, {"trained in text mode, this run is prefix mode"});
  train::ComMdmTrainOptions fewer = next;
  fewer.out = path("fewer.h5"), fewer.max_train = 1;
  testing::expect_error([&] { train::train_commdm(fewer); }, {"the bag of words: this run's captions give", "--max-train"});
  nn::MdmConfig c = prior_->config;
  Generator init(2);
  nn::save_mdm(path("other_prior.h5"), nn::Mdm(c, init));
  train::ComMdmTrainOptions prior = next;
  prior.out = path("prior_other.h5"), prior.prior = path("other_prior.h5");
  testing::expect_error([&] { train::train_commdm(prior); }, {"trained on another prior than --prior"});
  train::ComMdmTrainOptions zero = next;
  zero.out = path("zero.h5"), zero.zero_canon_head = true;
  testing::expect_error([&] { train::train_commdm(zero); }, {"--zero-canon-head initialises a fresh block"});
}

TEST_F(TrainComMdm, PrefixFramesAreOnlyScaledInTheForwardProcess) {
  // The keep mask covers the canon frame and the prefix: x_t there is √ᾱ_t·x0 exactly (§5.5).
  const int64_t T1 = 9, F = 4, prefix = 3;
  const Tensor keep = train::prefix_noise_filter(T1, F, prefix);
  ASSERT_EQ(keep.shape(), (Shape{1, T1, F}));
  infer::GaussianDiffusion diffusion(infer::DiffusionConfig{});
  Generator g(5);
  const Tensor x0 = Tensor::randn(Shape{2, T1, F}, g), noise = Tensor::randn(Shape{2, T1, F}, g);
  const std::vector<int64_t> t = {10, 700};
  const Tensor x_t = diffusion.q_sample(x0, t, noise, keep);
  for (int64_t b = 0; b < 2; ++b) {
    const float s = static_cast<float>(std::sqrt(diffusion.alpha_bar(t[b])));
    for (int64_t f = 0; f < T1; ++f)
      for (int64_t k = 0; k < F; ++k) {
        const int64_t i = (b * T1 + f) * F + k;
        if (f <= prefix) EXPECT_EQ(x_t.data()[i], s * x0.data()[i]) << b << " " << f;
        else EXPECT_NE(x_t.data()[i], s * x0.data()[i]) << b << " " << f;
      }
  }
}

TEST_F(TrainComMdm, BadInputFailsClearly) {
  train::ComMdmTrainOptions o = options("bad.h5", 2);
  o.mode = "dance";
  testing::expect_error([&] { train::train_commdm(o); }, {"--mode must be text or prefix", "dance"});
  o = options("bad.h5", 2);
  o.block.split = 5;
  testing::expect_error([&] { train::train_commdm(o); }, {"has 2 layers", "after layer 5"});
  o = options("bad.h5", 2);
  o.resume = true;
  testing::expect_error([&] { train::train_commdm(o); }, {"bad.h5", "no such file"});
  o = options("bad.h5", 2);
  o.prior = path("pairs/Mean.npy");
  testing::expect_error([&] { train::train_commdm(o); }, {"Mean.npy"});
}

}  // namespace
}  // namespace pm
