// Joint control and DiffusionBlending with the tiny prior and a tiny fine-tune of it: the blend's
// arithmetic, the controlled features come out exactly, the targets mark the controlled joints and
// frames, a blend of a model with itself is that model, determinism, the joint-recovery graph
// (values equal recover_from_ric, gradients pass a finite-difference check), spatial guidance
// lowers the joint error, and the errors.
#include <gtest/gtest.h>

#include <cmath>

#include "data/motion_repr.h"
#include "data/skeleton.h"
#include "infer/control.h"
#include "infer/generate.h"
#include "infer/joint_guidance.h"
#include "support/expect.h"
#include "support/gradcheck.h"
#include "support/synthetic_motion.h"
#include "support/tiny_prior.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tensor/parallel.h"
#include "train/train_prior.h"

namespace pm {
namespace {

constexpr int kLeftWrist = 20;

class Control : public testing::TinyPriorSuite {
 protected:
  static void SetUpTestSuite() {
    TinyPriorSuite::SetUpTestSuite();
    train::PriorTrainOptions o;
    o.data = (dir_ / "data").string();
    o.out = (dir_ / "wrist.h5").string();
    o.init_from = (dir_ / "m.h5").string();
    o.masks = {"left_wrist"};
    o.batch = 4, o.steps = 2;
    train::train_control(o);
    wrist_ = nn::load_mdm(o.out).release();
    wrist_->eval();
  }
  static void TearDownTestSuite() {
    delete wrist_;
    wrist_ = nullptr;
    TinyPriorSuite::TearDownTestSuite();
  }
  // Two real motions' features (16 frames): a turning, walking synthetic body.
  static infer::ControlSignal signal() {
    const Tensor f = data::joints_to_features(testing::synthetic_motion(17));  // (16, 263)
    infer::ControlSignal s;
    s.features = concat({f.reshape(Shape{1, 16, 263}), f.reshape(Shape{1, 16, 263})}, 0);
    s.lengths = {16, 12};
    s.texts = {"a person walks forward"};
    return s;
  }
  static infer::ControlOptions options() {
    infer::ControlOptions o;
    o.steps = 5, o.seed = 3, o.samples = 2;
    return o;
  }
  static inline nn::Mdm* wrist_ = nullptr;
};

TEST_F(Control, BlendedDenoiserIsTheWeightedSum) {
  struct Constant : infer::Denoiser {
    float v;
    explicit Constant(float x) : v(x) {}
    Tensor predict_x0(const Tensor& x, const std::vector<int64_t>&) override { return Tensor::full(x.shape(), v); }
  };
  std::vector<std::unique_ptr<infer::Denoiser>> parts;
  parts.push_back(std::make_unique<Constant>(2.0f));
  parts.push_back(std::make_unique<Constant>(-4.0f));
  infer::BlendedDenoiser b(std::move(parts), {0.25f, 0.75f});
  const Tensor out = b.predict_x0(Tensor::zeros(Shape{2, 3, 4}), {1, 1});
  for (int64_t i = 0; i < out.numel(); ++i) EXPECT_FLOAT_EQ(out.data()[i], 0.25f * 2 - 0.75f * 4);
}

TEST_F(Control, ControlledFeaturesAndTargetsComeOutExactly) {
  const infer::ControlSignal s = signal();
  const data::MotionFile mf = infer::control({wrist_}, s, options());
  ASSERT_EQ(mf.features.shape(), (Shape{4, 16, 263}));
  EXPECT_EQ(mf.lengths, (std::vector<int64_t>{16, 16, 12, 12}));
  EXPECT_EQ(mf.target_joints, (std::vector<std::string>{"left_wrist"}));
  const int f0 = data::feat::ric(kLeftWrist);
  const Tensor want = data::recover_from_ric(s.features);
  for (int64_t b = 0; b < 4; ++b)
    for (int64_t t = 0; t < 16; ++t) {
      // The mask holds on every frame (the original expands it over all of them); normalising and
      // back costs a few float roundings.
      for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(mf.features.data()[(b * 16 + t) * 263 + f0 + c], s.features.data()[((b / 2) * 16 + t) * 263 + f0 + c], 1e-5);
      const float* tg = mf.targets.data() + (b * 16 + t) * 3;
      if (t >= mf.lengths[b]) {
        EXPECT_TRUE(std::isnan(tg[0]));
      } else {
        for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(tg[c], want.data()[(((b / 2) * 16 + t) * 22 + kLeftWrist) * 3 + c]);
      }
    }
}

TEST_F(Control, SparseKeyframesOnlyControlThoseFrames) {
  infer::ControlSignal s = signal();
  s.frames = Tensor::zeros(Shape{2, 16});
  s.frames.data()[3] = 1, s.frames.data()[16 + 7] = 1;
  infer::ControlOptions o = options();
  o.samples = 1;
  const data::MotionFile mf = infer::control({wrist_}, s, o);
  int64_t targets = 0;
  for (int64_t i = 0; i < mf.targets.numel(); i += 3) targets += !std::isnan(mf.targets.data()[i]);
  EXPECT_EQ(targets, 2);
  EXPECT_FALSE(std::isnan(mf.targets.data()[3 * 3]));
  EXPECT_FALSE(std::isnan(mf.targets.data()[(16 + 7) * 3]));
  const int f0 = data::feat::ric(kLeftWrist);
  EXPECT_NEAR(mf.features.data()[3 * 263 + f0], s.features.data()[3 * 263 + f0], 1e-5);
}

TEST_F(Control, ABlendOfAModelWithItselfIsThatModel) {
  const infer::ControlSignal s = signal();
  const data::MotionFile one = infer::control({wrist_}, s, options());
  const data::MotionFile two = infer::control({wrist_, wrist_}, s, options());
  EXPECT_EQ(one.features.to_vector(), two.features.to_vector());
  infer::ControlOptions w = options();
  w.weights = {0.3f, 0.7f};
  const data::MotionFile other = infer::control({wrist_, wrist_}, s, w);
  EXPECT_NE(one.features.to_vector(), other.features.to_vector());  // 0.3 + 0.7 rounds differently
}

TEST_F(Control, SameSeedSameBitsWithOneOrTwoThreads) {
  const infer::ControlSignal s = signal();
  set_num_threads(1);
  const data::MotionFile a = infer::control({wrist_, model_}, s, options());
  set_num_threads(2);
  const data::MotionFile b = infer::control({wrist_, model_}, s, options());
  EXPECT_EQ(a.features.to_vector(), b.features.to_vector());
}

TEST_F(Control, RecoveryGraphEqualsRecoverFromRic) {
  const Tensor f = data::joints_to_features(testing::synthetic_motion(41)).reshape(Shape{1, 40, 263});
  const Tensor a = infer::recover_from_ric_graph(f), b = data::recover_from_ric(f);
  ASSERT_EQ(a.shape(), b.shape());
  double worst = 0;
  for (int64_t i = 0; i < a.numel(); ++i) worst = std::max(worst, std::abs(static_cast<double>(a.data()[i]) - b.data()[i]));
  EXPECT_LT(worst, 1e-4);  // the yaw summed in float over 40 frames
}

TEST_F(Control, RecoveryGraphGradientsPassFiniteDifferences) {
  Generator g(5);
  Tensor f = mul(Tensor::randn(Shape{2, 5, 263}, g), 0.3f);
  f.set_requires_grad(true);
  EXPECT_TRUE(testing::gradcheck([](const std::vector<Tensor>& in) { return infer::recover_from_ric_graph(in[0]); }, {f}));
}

TEST_F(Control, SpatialGuidanceLowersTheJointError) {
  // The wrist's world position depends on the generated root: guidance moves the root features.
  const infer::ControlSignal s = signal();
  auto error = [&](int64_t guidance_steps) {
    infer::ControlOptions o = options();
    o.guidance_steps = guidance_steps;
    const data::MotionFile mf = infer::control({wrist_}, s, o);
    double e = 0;
    int64_t n = 0;
    for (int64_t b = 0; b < 4; ++b)
      for (int64_t t = 0; t < mf.lengths[b]; ++t) {
        const float* tg = mf.targets.data() + (b * 16 + t) * 3;
        const float* j = mf.joints.data() + ((b * 16 + t) * 22 + kLeftWrist) * 3;
        e += std::sqrt(std::pow(j[0] - tg[0], 2) + std::pow(j[1] - tg[1], 2) + std::pow(j[2] - tg[2], 2)), ++n;
      }
    return e / static_cast<double>(n);
  };
  const double off = error(0), on = error(5);
  EXPECT_LT(on, 0.7 * off) << "without guidance " << off << " m, with " << on << " m";
}

TEST_F(Control, BadInputFailsClearly) {
  const infer::ControlSignal s = signal();
  using testing::expect_error;
  infer::ControlOptions o = options();
  o.weights = {1.0f};
  expect_error([&] { infer::control({wrist_, wrist_}, s, o); }, {"1 weights for 2 models"});
  expect_error([&] { infer::control({model_}, s, options()); }, {"no control mask", "--mask"});
  infer::ControlOptions g = options();
  g.guidance_steps = 2, g.guidance_lr = 2.0f;
  expect_error([&] { infer::control({wrist_}, s, g); }, {"step fraction in (0, 1]", "2"});
  infer::ControlSignal wide = s;
  wide.features = Tensor::zeros(Shape{1, 8, 200});
  expect_error([&] { infer::control({wrist_}, wide, options()); }, {"expected signal features (S, T, 263)"});
  infer::ControlSignal long_one = s;
  long_one.features = Tensor::zeros(Shape{1, 300, 263});
  long_one.lengths.clear();
  expect_error([&] { infer::control({wrist_}, long_one, options()); }, {"300 frames", "at most 196"});
  infer::ControlSignal bad_len = s;
  bad_len.lengths = {16, 40};
  expect_error([&] { infer::control({wrist_}, bad_len, options()); }, {"length of 40"});
  // Models on another normalisation cannot be blended.
  nn::Checkpoint ck = nn::load_checkpoint((dir_ / "wrist.h5").string());
  auto other = nn::mdm_from_checkpoint(ck, "other");
  auto& mean = other->config.extra["normalization"]["mean"];
  mean[0] = mean[0].get<float>() + 1.0f;
  expect_error([&] { infer::control({wrist_, other.get()}, s, options()); }, {"model 2", "another normalisation"});
}

TEST_F(Control, TheFineTuneRecordsItsMaskAndPrior) {
  EXPECT_EQ(infer::model_masks(*wrist_), (std::vector<std::string>{"left_wrist"}));
  EXPECT_TRUE(wrist_->config.extra.value("filter_noise", false));
  EXPECT_EQ(infer::controlled_joints({"root_horizontal", "left_wrist", "lower_body", "pelvis"}),
            (std::vector<std::string>{"pelvis", "left_wrist"}));
}

}  // namespace
}  // namespace pm
