// Training the prior end to end on a tiny corpus: the loss falls, a resumed run is bit-identical
// to a straight one, the checkpoint and the loss log hold what they should, and bad input fails
// with a clear message.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <unistd.h>

#include "nn/checkpoint.h"
#include "nn/commdm.h"
#include "nn/mdm.h"
#include "data/motion_repr.h"
#include "support/expect.h"
#include "support/gradcheck.h"
#include "support/synthetic_motion.h"
#include "support/temp_dir.h"
#include "support/tiny_corpus.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/ops.h"
#include "tensor/parallel.h"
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

// --precision bf16: the linear layers' forward and input gradients on AVX512-BF16. It really ran
// (other weights than fp32's), learns the same (the loss within 2 % of fp32's after 10 steps: the
// operands' rounding is 2⁻⁹ relative, and 10 steps of lr 1e-3 do not compound it to 2 %), is
// recorded, resumes exactly, gives the same bits with 1 or 2 threads, and refuses to resume in fp32.
TEST_F(TrainPrior, Bf16PrecisionTrainsResumesExactlyAndIsRecorded) {
  if (!kernels::bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
  auto weights = [](const std::string& p) {
    std::map<std::string, std::vector<float>> m;
    for (const auto& [k, v] : nn::load_checkpoint(p).state_dict) m[k] = v.to_vector();
    return m;
  };
  train::PriorTrainOptions fp32 = options("fp32.h5", 10), straight = options("bf16.h5", 10);
  straight.precision = "bf16";
  const double loss32 = train::train_prior(fp32).loss, loss16 = train::train_prior(straight).loss;
  EXPECT_NEAR(loss16, loss32, 0.02 * loss32);
  EXPECT_NE(weights(straight.out), weights(fp32.out));
  EXPECT_EQ(nn::load_checkpoint(straight.out).config.at("train").at("precision"), "bf16");
  EXPECT_FALSE(nn::load_checkpoint(fp32.out).config.at("train").contains("precision"));
  set_num_threads(1);
  train::PriorTrainOptions one = straight;
  one.out = path("bf16_1thread.h5");
  train::train_prior(one);
  set_num_threads(2);
  EXPECT_EQ(weights(one.out), weights(straight.out));
  train::PriorTrainOptions half = options("half.h5", 5);
  half.precision = "bf16";
  train::train_prior(half);
  half.steps = 10, half.resume = true;
  train::PriorTrainOptions other = half;
  other.precision = "fp32";
  testing::expect_error([&] { train::train_prior(other); }, {"cannot resume", "--precision", "\"bf16\"", "\"fp32\""});
  train::train_prior(half);
  EXPECT_EQ(weights(half.out), weights(straight.out));
  train::PriorTrainOptions bad = options("bad.h5", 1);
  bad.precision = "fp16";
  testing::expect_error([&] { train::train_prior(bad); }, {"unknown precision 'fp16'", "fp32 or bf16"});
}

// --ema: switched on when resuming step 5, the checkpoint's model is the running average of the
// live weights of steps 5..10 (which are the plain run's, bit for bit: the average does not touch
// training), and a run averaged from step 5 and resumed again continues exactly.
TEST_F(TrainPrior, WeightAverageHoldsTheAverageAndResumesExactly) {
  const double beta = 0.8;
  train::PriorTrainOptions plain = options("plain.h5", 5);
  train::train_prior(plain);
  plain.resume = true;
  std::vector<std::map<std::string, std::vector<float>>> live;  // steps 5..10
  auto weights = [](const nn::Checkpoint& ck) {
    std::map<std::string, std::vector<float>> w;
    for (const auto& [k, t] : ck.state_dict) w[k] = t.to_vector();
    return w;
  };
  live.push_back(weights(nn::load_checkpoint(plain.out)));
  for (int64_t k = 6; k <= 10; ++k) {
    plain.steps = k;
    train::train_prior(plain);
    live.push_back(weights(nn::load_checkpoint(plain.out)));
  }
  train::PriorTrainOptions averaged = options("avg.h5", 5);
  train::train_prior(averaged);
  averaged.resume = true, averaged.steps = 10, averaged.ema = beta;
  train::train_prior(averaged);
  const nn::Checkpoint ck = nn::load_checkpoint(averaged.out);
  EXPECT_EQ(ck.config["train"]["ema"], beta);
  EXPECT_EQ(ck.config["train"]["ema_start"], 5);
  std::map<std::string, std::vector<float>> live_10;
  for (const auto& [k, t] : ck.optimizer)
    if (k.rfind("live.", 0) == 0) live_10[k.substr(5)] = t.to_vector();
  ASSERT_FALSE(live_10.empty());
  int64_t compared = 0;
  for (const auto& [name, t] : ck.state_dict) {
    if (!live_10.count(name)) continue;  // buffers (the pe tables) are not averaged
    EXPECT_EQ(live_10[name], live.back()[name]) << name;
    std::vector<float> expect = live[0][name];
    for (size_t s = 1; s < live.size(); ++s)
      for (size_t i = 0; i < expect.size(); ++i) expect[i] += static_cast<float>(1 - beta) * (live[s][name][i] - expect[i]);
    // Five float32 updates: a few ulps of the weights' size (|w| < 2 here).
    const std::vector<float> got = t.to_vector();
    for (size_t i = 0; i < got.size(); ++i) ASSERT_NEAR(got[i], expect[i], 1e-6) << name << "[" << i << "]";
    // And the average is not the live weights (five steps at lr 1e-3 move them).
    EXPECT_NE(got, live.back()[name]) << name;
    ++compared;
  }
  EXPECT_EQ(compared, static_cast<int64_t>(live_10.size()));
  // Once averaged, a resume must keep the decay.
  train::PriorTrainOptions dropped = averaged;
  dropped.steps = 12, dropped.ema = 0;
  testing::expect_error([&] { train::train_prior(dropped); }, {"cannot resume", "--ema: the run used 0.8"});
  // 5 plain + 10 averaged straight equals 5 plain + 5 averaged + 5 averaged resumed.
  averaged.steps = 15;
  train::train_prior(averaged);
  train::PriorTrainOptions straight = options("avg_straight.h5", 5);
  train::train_prior(straight);
  straight.resume = true, straight.steps = 15, straight.ema = beta;
  train::train_prior(straight);
  const nn::Checkpoint a = nn::load_checkpoint(averaged.out), b = nn::load_checkpoint(straight.out);
  ASSERT_EQ(a.state_dict.size(), b.state_dict.size());
  for (size_t i = 0; i < a.state_dict.size(); ++i)
    EXPECT_EQ(a.state_dict[i].second.to_vector(), b.state_dict[i].second.to_vector()) << a.state_dict[i].first;
  ASSERT_EQ(a.optimizer.size(), b.optimizer.size());
  for (size_t i = 0; i < a.optimizer.size(); ++i)
    EXPECT_EQ(a.optimizer[i].second.to_vector(), b.optimizer[i].second.to_vector()) << a.optimizer[i].first;
}

// --continue-from: a packed prior (no optimizer state) continues as a fresh run. Its step counter
// goes on from the file's, so step 6's loss, taken before any update from weights that are the
// file's, is the unbroken run's (the same logged value); the record names where it came from, and
// the continued run itself resumes exactly (AdamW's bias correction counting from the file's step).
TEST_F(TrainPrior, ContinueFromAPackedPrior) {
  train::PriorTrainOptions base = options("base.h5", 5);
  train::train_prior(base);
  nn::Checkpoint packed = nn::load_checkpoint(base.out);
  const std::string fingerprint = nn::prior_fingerprint(packed.state_dict);
  packed.optimizer.clear();
  nn::save_checkpoint(path("packed.h5"), packed);
  train::PriorTrainOptions unbroken = base;
  unbroken.resume = true, unbroken.steps = 10;
  train::train_prior(unbroken);

  train::PriorTrainOptions cont = options("cont.h5", 8);
  cont.continue_from = path("packed.h5");
  cont.model.latent_dim = 64;  // ignored: the file's config is used
  train::train_prior(cont);
  auto rows = [](const std::string& p) {
    std::ifstream f(p + ".loss.csv");
    std::vector<std::string> r;
    for (std::string line; std::getline(f, line);) r.push_back(line);
    return r;
  };
  const std::vector<std::string> log = rows(cont.out), full = rows(unbroken.out);
  ASSERT_EQ(log.size(), 4u);  // header + steps 6, 7, 8
  ASSERT_EQ(full.size(), 11u);
  EXPECT_EQ(log[1].substr(0, 2), "6,");
  EXPECT_EQ(log[1], full[6]);  // step 6: the same weights and the same draws
  EXPECT_NE(log[3], full[8]);  // by step 8 the fresh moments have moved it elsewhere
  nn::Checkpoint ck;
  auto m = nn::load_mdm(cont.out, &ck);
  EXPECT_EQ(ck.step, 8);
  EXPECT_EQ(m->config.latent_dim, 32);
  const nlohmann::json& from = ck.config.at("train").at("continued_from");
  EXPECT_EQ(from["path"], cont.continue_from);
  EXPECT_EQ(from["step"], 5);
  EXPECT_EQ(from["fingerprint"], fingerprint);
  EXPECT_EQ(from["train"]["lr"], base.lr);
  EXPECT_FALSE(ck.config.contains("inpainting_mask"));
  EXPECT_FALSE(ck.config.contains("finetuned_from"));

  // 5 → 8 → resumed 10 equals 5 → 10 continued straight, and keeps the record.
  train::PriorTrainOptions resumed = options("cont.h5", 10);
  resumed.resume = true;
  train::train_prior(resumed);
  train::PriorTrainOptions straight = options("cont_straight.h5", 10);
  straight.continue_from = path("packed.h5");
  train::train_prior(straight);
  const nn::Checkpoint a = nn::load_checkpoint(resumed.out), b = nn::load_checkpoint(straight.out);
  EXPECT_EQ(a.config.at("train").at("continued_from"), from);
  ASSERT_EQ(a.state_dict.size(), b.state_dict.size());
  for (size_t i = 0; i < a.state_dict.size(); ++i)
    EXPECT_EQ(a.state_dict[i].second.to_vector(), b.state_dict[i].second.to_vector()) << a.state_dict[i].first;
  EXPECT_EQ(rows(resumed.out), rows(straight.out));

  train::PriorTrainOptions done = options("done.h5", 5);
  done.continue_from = path("packed.h5");
  testing::expect_error([&] { train::train_prior(done); }, {"already at step 5", "--steps (the total) is 5"});
  train::PriorTrainOptions both = cont;
  both.resume = true;
  testing::expect_error([&] { train::train_prior(both); }, {"--continue-from", "does not combine with --resume"});
  train::PriorTrainOptions onto_itself = options("packed.h5", 8);
  onto_itself.continue_from = path("packed.h5");
  testing::expect_error([&] { train::train_prior(onto_itself); }, {"is the --continue-from file itself"});
  nn::Checkpoint stepless = nn::load_checkpoint(path("packed.h5"));
  stepless.step = -1;
  nn::save_checkpoint(path("stepless.h5"), stepless);
  train::PriorTrainOptions no_step = options("from_stepless.h5", 8);
  no_step.continue_from = path("stepless.h5");
  testing::expect_error([&] { train::train_prior(no_step); }, {"stepless.h5 records no training step"});
  train::PriorTrainOptions ft = options("ft.h5", 1);
  ft.init_from = path("packed.h5"), ft.masks = {"left_wrist"};
  train::train_control(ft);
  train::PriorTrainOptions from_ft = options("from_ft.h5", 8);
  from_ft.continue_from = ft.out;
  testing::expect_error([&] { train::train_prior(from_ft); }, {"is a joint-control fine-tune", "left_wrist"});
}

// --trans-emb on a continued prior: the transition embedding is added (the step's loss unchanged
// until it has trained), the captions' transition frames reach the loss, and the record says so.
TEST_F(TrainPrior, ContinueWithATransitionEmbedding) {
  train::PriorTrainOptions base = options("base.h5", 5);
  train::train_prior(base);
  // A copy of the corpus whose captions flag their first 12 frames as another action's.
  fs::copy(path("data"), path("flagged"), fs::copy_options::recursive);
  for (const auto& e : fs::directory_iterator(path("flagged") + "/texts")) {
    std::ifstream in(e.path());
    std::string out;
    for (std::string line; std::getline(in, line);) out += line + "#transition=0:12\n";
    in.close();
    std::ofstream(e.path()) << out;
  }
  auto run = [&](const std::string& name, const std::string& data, bool trans_emb) {
    train::PriorTrainOptions o = options(name, 9);
    o.continue_from = base.out, o.data = data, o.trans_emb = trans_emb;
    train::train_prior(o);
    std::ifstream f(o.out + ".loss.csv");
    std::vector<std::string> r;
    for (std::string line; std::getline(f, line);) r.push_back(line);
    return r;
  };
  const auto plain = run("plain.h5", path("data"), false), plain_flagged = run("plain_f.h5", path("flagged"), false);
  const auto emb = run("emb.h5", path("data"), true), emb_flagged = run("emb_f.h5", path("flagged"), true);
  EXPECT_EQ(plain, plain_flagged);  // a model without the embedding ignores the field
  ASSERT_EQ(emb_flagged.size(), 5u);  // header + steps 6..9
  EXPECT_EQ(emb[1], plain[1]);         // step 6: the added embedding's columns are zero, nothing changes
  EXPECT_EQ(emb_flagged[1], emb[1]);
  EXPECT_NE(emb_flagged[4], emb[4]);   // once they have trained, the flagged frames' inputs differ
  nn::Checkpoint ck;
  auto m = nn::load_mdm(path("emb_f.h5"), &ck);
  EXPECT_TRUE(m->config.trans_emb);
  EXPECT_EQ(ck.config.at("train").at("trans_emb_added"), true);
  EXPECT_EQ(ck.step, 9);
  train::PriorTrainOptions late = options("plain.h5", 12);
  late.resume = true, late.trans_emb = true;
  testing::expect_error([&] { train::train_prior(late); }, {"has no transition embedding", "cannot add one"});
  train::PriorTrainOptions more = options("emb_f.h5", 11);  // a trans_emb run resumes with or without the flag
  more.resume = true, more.data = path("flagged");
  train::train_prior(more);
  EXPECT_TRUE(nn::load_mdm(more.out)->config.trans_emb);
}

// The geometric losses against loops over data::recover_from_ric's joints (double yaw; the graph's
// float yaw differs by < 1e-4 m over 24 frames, so 1e-3 relative), rcxyz and vel zero on the target itself, and
// their gradients against finite differences. Row 0's frames 10-15 stand still (the same frame,
// no root velocity), so its feet are in contact there and fc has something to count; row 1 glides
// below the contact threshold for a few frames, so the threshold itself is tested.
class GeometricLossesTest : public ::testing::Test {
 protected:
  static constexpr int64_t B = 2, T = 24, F = 263;
  void SetUp() override {
    // Two windows of one synthetic motion, 7 frames apart.
    Tensor raw = Tensor::empty(Shape{B, T, F});
    const Tensor f = data::joints_to_features(testing::synthetic_motion(T + 8));
    for (int64_t b = 0; b < B; ++b) std::copy_n(f.data() + 7 * b * F, T * F, raw.data() + b * T * F);
    for (int64_t t = 10; t < 16; ++t) {
      float* row = raw.data() + t * F;
      std::copy_n(raw.data() + 10 * F, F, row);
      row[0] = row[1] = row[2] = 0.0f;
    }
    // Row 1's frames 3-7 glide at 4 mm a frame (the same pose, root velocity (0.004, 0)): in contact
    // by the 0.01 m rule, though moving.
    for (int64_t t = 3; t < 8; ++t) {
      float* row = raw.data() + (T + t) * F;
      std::copy_n(raw.data() + (T + 3) * F, F, row);
      row[0] = 0.0f, row[1] = 0.004f, row[2] = 0.0f;
    }
    Generator g(3);
    mean_ = mul(Tensor::randn(Shape{F}, g), 0.1f);
    std_ = add(Tensor::rand(Shape{F}, g), 0.5f);
    target_ = div(sub(raw, mean_.reshape(Shape{1, 1, F})), std_.reshape(Shape{1, 1, F}));
    pred_ = add(target_, mul(Tensor::randn(Shape{B, T, F}, g), 0.05f));
    mask_ = Tensor::ones(Shape{B, T});
    for (int64_t t = 18; t < T; ++t) mask_.data()[T + t] = 0.0f;  // row 1: 18 valid frames
  }
  Tensor unnormalised(const Tensor& x) const {
    return add(mul(x, std_.reshape(Shape{1, 1, F})), mean_.reshape(Shape{1, 1, F}));
  }
  Tensor mean_, std_, target_, pred_, mask_;
};

TEST_F(GeometricLossesTest, MatchLoopReferencesAndVanishOnTheTarget) {
  const train::GeometricLosses g = train::geometric_losses(pred_, target_, mask_, mean_, std_);
  const Tensor jp = data::recover_from_ric(unnormalised(pred_)), jt = data::recover_from_ric(unnormalised(target_));
  const int feet[4] = {7, 10, 8, 11};
  double rcxyz = 0, vel = 0, fc = 0;
  int64_t contacts = 0, gliding = 0;
  for (int64_t b = 0; b < B; ++b) {
    const int64_t valid = b == 0 ? T : 18;
    double r = 0, v = 0, c = 0;
    for (int64_t t = 0; t < valid; ++t)
      for (int64_t k = 0; k < 66; ++k) {
        const double d = jp.data()[(b * T + t) * 66 + k] - jt.data()[(b * T + t) * 66 + k];
        r += d * d;
      }
    for (int64_t t = 1; t < valid; ++t) {
      for (int64_t f = 0; f < F - 1; ++f) {
        const auto at = [&](const Tensor& x, int64_t u) { return static_cast<double>(x.data()[(b * T + u) * F + f]); };
        const double d = (at(pred_, t) - at(pred_, t - 1)) - (at(target_, t) - at(target_, t - 1));
        v += d * d;
      }
      for (int j : feet) {
        double gt = 0, pr = 0;
        for (int a = 0; a < 3; ++a) {
          const auto pos = [&](const Tensor& x, int64_t u) { return static_cast<double>(x.data()[((b * T + u) * 22 + j) * 3 + a]); };
          const double dg = pos(jt, t) - pos(jt, t - 1), dp = pos(jp, t) - pos(jp, t - 1);
          gt += dg * dg, pr += dp * dp;
        }
        if (std::sqrt(gt) <= 0.01) c += pr, ++contacts, gliding += gt > 1e-6;
      }
    }
    rcxyz += r / (valid * 66.0) / B, vel += v / ((valid - 1) * (F - 1.0)) / B, fc += c / ((valid - 1) * 12.0) / B;
  }
  EXPECT_GE(contacts, 4 * 5);  // row 0's five still pairs, each foot joint
  EXPECT_GE(gliding, 4 * 4);   // row 1's four gliding pairs
  EXPECT_GT(fc, 0.0);
  EXPECT_NEAR(g.rcxyz.item(), rcxyz, 1e-3 * rcxyz);
  EXPECT_NEAR(g.vel.item(), vel, 1e-5 * vel);
  EXPECT_NEAR(g.fc.item(), fc, 1e-3 * fc);
  const train::GeometricLosses zero = train::geometric_losses(target_, target_, mask_, mean_, std_);
  EXPECT_EQ(zero.rcxyz.item(), 0.0f);
  EXPECT_EQ(zero.vel.item(), 0.0f);
  // fc also counts the data's own glide: row 1's 4 pairs × 4 foot joints at 4 mm, over its 17
  // pairs × 12 values, halved by the batch mean.
  EXPECT_NEAR(zero.fc.item(), 16 * 0.004 * 0.004 / (17 * 12.0) / 2, 1e-3 * 16 * 0.004 * 0.004 / (17 * 12.0) / 2);
  testing::expect_error([&] { train::geometric_losses(pred_, target_, Tensor::ones(Shape{B, T - 1}), mean_, std_); },
                        {"mask of shape [2, 24]", "[2, 23]"});
  testing::expect_error([&] { train::geometric_losses(narrow(pred_, 2, 0, 262), narrow(target_, 2, 0, 262), mask_, mean_, std_); },
                        {"expected pred and target (B, T, 263)", "[2, 24, 262]"});
}

TEST_F(GeometricLossesTest, GradientsPassFiniteDifferences) {
  // 14 frames keep the checks quick and hold 3 of row 0's still pairs. Each loss is a mean over
  // thousands of values, so its gradients are ~1e-4: scaled by 1e4 to make the tolerances bite.
  Tensor p = narrow(pred_, 1, 0, 14);
  p.set_requires_grad(true);
  const Tensor t = narrow(target_, 1, 0, 14), m = narrow(mask_, 1, 0, 14);
  for (int which = 0; which < 3; ++which) {
    testing::GradcheckOptions o;
    o.eps = 1e-2f, o.rtol = 2e-2;
    EXPECT_TRUE(testing::gradcheck(
        [&](const std::vector<Tensor>& in) {
          const train::GeometricLosses g = train::geometric_losses(in[0], t, m, mean_, std_);
          return mul(which == 0 ? g.rcxyz : which == 1 ? g.vel : g.fc, 1e4f);
        },
        {p}, o))
        << "loss " << which;
  }
}

// --lambda-*: the geometric losses join the step's loss (a larger loss than the plain run's at step
// 1, the same weights before it), are recorded, and resuming with other weights is refused.
TEST_F(TrainPrior, GeometricLossesAreAddedRecordedAndCheckedOnResume) {
  train::PriorTrainOptions plain = options("plain.h5", 1), geo = options("geo.h5", 1);
  geo.lambda_rcxyz = geo.lambda_vel = geo.lambda_fc = 1.0;
  const double l0 = train::train_prior(plain).loss, l1 = train::train_prior(geo).loss;
  EXPECT_GT(l1, l0);
  const nlohmann::json rec = nn::load_checkpoint(geo.out).config.at("train");
  EXPECT_EQ(rec.at("lambda_rcxyz"), 1.0);
  EXPECT_EQ(rec.at("lambda_fc"), 1.0);
  EXPECT_FALSE(nn::load_checkpoint(plain.out).config.at("train").contains("lambda_vel"));
  geo.steps = 3, geo.resume = true;
  train::PriorTrainOptions other = geo;
  other.lambda_vel = 0.5;
  testing::expect_error([&] { train::train_prior(other); }, {"cannot resume", "--lambda-vel: the run used 1"});
  plain.steps = 3, plain.resume = true;
  train::PriorTrainOptions added = plain;
  added.lambda_fc = 1.0;
  testing::expect_error([&] { train::train_prior(added); }, {"cannot resume", "--lambda-fc: the run used 0"});
  EXPECT_EQ(train::train_prior(geo).step, 3);
  train::PriorTrainOptions negative = options("neg.h5", 1);
  negative.lambda_rcxyz = -1;
  testing::expect_error([&] { train::train_prior(negative); }, {"must be >= 0", "--lambda-rcxyz -1"});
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
