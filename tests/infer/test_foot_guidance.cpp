// Foot planting: a foot that slides on the floor is held at its contact's mean position, the
// shift fades out beside the contact, the legs keep their bone lengths and the rest of the body
// is untouched; lifted feet are left bit for bit; where a contact is out of the leg's reach the
// heel rises; the denoiser wrapper plants only on its steps and keeps known features; generation
// with it is deterministic across thread counts; bad input fails clearly.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "data/metrics.h"
#include "data/motion_repr.h"
#include "data/skeleton.h"
#include "infer/foot_guidance.h"
#include "infer/generate.h"
#include "support/expect.h"
#include "support/synthetic_motion.h"
#include "support/tiny_prior.h"
#include "tensor/ops.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

constexpr int kLeftFoot = 10, kRightFoot = 11;
constexpr int kLegs[2][4] = {{1, 4, 7, 10}, {2, 5, 8, 11}};

// Returns the same x̂0 whatever it is asked.
class FixedDenoiser : public infer::Denoiser {
 public:
  explicit FixedDenoiser(Tensor x0) : x0_(std::move(x0)) {}
  Tensor predict_x0(const Tensor&, const std::vector<int64_t>&) override { return x0_.clone(); }

 private:
  Tensor x0_;
};

// Row 0: the synthetic walk (about 1 m/s) with legs hanging straight down from the hips and knees
// bent 15 cm forward; the left foot on the floor (y 1 cm) in frames 3..8 and 25 cm up elsewhere, so
// it slides with the body in one contact; the right foot 25 cm up throughout. Row 1: the same walk
// with both feet 25 cm up (nothing to plant). 16 frames of features, not put on the floor (which
// would move the lifted feet down to it).
Tensor walk_rows() {
  Tensor rows[2];
  for (int r = 0; r < 2; ++r) {
    Tensor j = testing::synthetic_motion(17);  // (17, 22, 3)
    for (int64_t t = 0; t < 17; ++t)
      for (const auto& leg : kLegs) {
        float* p = j.data() + t * data::kJoints * 3;
        const float* hip = p + 3 * leg[0];
        const bool down = r == 0 && leg[3] == kLeftFoot && t >= 3 && t <= 8;
        const float foot_y = down ? 0.01f : 0.25f, ankle_y = foot_y + 0.08f;
        const float xyz[3][3] = {{hip[0], (hip[1] + ankle_y) / 2, hip[2] + 0.15f},  // knee
                                 {hip[0], ankle_y, hip[2]},                         // ankle
                                 {hip[0], foot_y, hip[2] + 0.05f}};                 // foot
        for (int i = 0; i < 3; ++i)
          for (int k = 0; k < 3; ++k) p[3 * leg[i + 1] + k] = xyz[i][k];
      }
    data::FeatureOptions fo;
    fo.canonicalize = false;
    rows[r] = data::joints_to_features(j, fo).reshape(Shape{1, 16, data::kFeatures});
  }
  return concat({rows[0], rows[1]}, 0);
}

infer::GaussianDiffusion process(int64_t steps) {
  infer::DiffusionConfig dc;
  dc.steps = steps;
  return infer::GaussianDiffusion(dc);
}

Tensor joints_of(const Tensor& features, int64_t row) {
  return data::recover_from_ric(narrow(features, 0, row, 1)).reshape(Shape{features.size(1), data::kJoints, 3});
}

const float* at(const Tensor& joints, int64_t t, int j) { return joints.data() + (t * data::kJoints + j) * 3; }

double dist(const float* a, const float* b) {
  return std::sqrt(std::pow(a[0] - b[0], 2) + std::pow(a[1] - b[1], 2) + std::pow(a[2] - b[2], 2));
}

TEST(PlantFeet, HoldsTheContactAtItsMeanFadesBesideItAndKeepsTheLegs) {
  const Tensor f = walk_rows();
  Tensor p = f.clone();
  infer::FootGuidanceOptions opt;  // height 5 cm, blend 3
  const int64_t moved = infer::plant_feet(p, {16, 16}, opt);
  EXPECT_EQ(moved, 6 + 2 * 3);  // the contact's 6 frames and 3 faded frames on each side
  const Tensor jb = joints_of(f, 0), ja = joints_of(p, 0);
  // Before, the foot slides; after, it stays at the mean of its old positions over the contact.
  double mx = 0, mz = 0;
  for (int64_t t = 3; t <= 8; ++t) mx += at(jb, t, kLeftFoot)[0] / 6.0, mz += at(jb, t, kLeftFoot)[2] / 6.0;
  EXPECT_GT(dist(at(jb, 3, kLeftFoot), at(jb, 8, kLeftFoot)), 0.1);
  for (int64_t t = 3; t <= 8; ++t) {
    EXPECT_NEAR(at(ja, t, kLeftFoot)[0], mx, 1e-5) << "frame " << t;
    EXPECT_NEAR(at(ja, t, kLeftFoot)[2], mz, 1e-5) << "frame " << t;
    EXPECT_NEAR(at(ja, t, kLeftFoot)[1], at(jb, t, kLeftFoot)[1], 1e-6) << "frame " << t;  // height kept
  }
  EXPECT_GT(data::foot_skating_ratio(jb), 0.3);
  EXPECT_EQ(data::foot_skating_ratio(ja), 0.0);
  // Beside the contact the shift fades: 3/4, 2/4, 1/4 of the edge frame's, then nothing.
  for (int64_t d = 1; d <= 4; ++d) {
    const double w = d <= 3 ? 1.0 - d / 4.0 : 0.0;
    for (const auto& [t, edge] : {std::pair<int64_t, int64_t>{8 + d, 8}, {3 - d, 3}}) {
      if (t < 0) continue;
      for (int k : {0, 2}) {
        const double want = at(jb, t, kLeftFoot)[k] + w * (at(ja, edge, kLeftFoot)[k] - at(jb, edge, kLeftFoot)[k]);
        EXPECT_NEAR(at(ja, t, kLeftFoot)[k], want, 1e-5) << "frame " << t;
      }
    }
  }
  // Every bone of both legs keeps its length; the foot bone keeps its direction too.
  for (int64_t t = 0; t < 16; ++t)
    for (const auto& leg : kLegs)
      for (int i = 0; i < 3; ++i)
        EXPECT_NEAR(dist(at(ja, t, leg[i]), at(ja, t, leg[i + 1])), dist(at(jb, t, leg[i]), at(jb, t, leg[i + 1])), 1e-5)
            << "frame " << t << " bone " << leg[i] << "-" << leg[i + 1];
  // Nothing but the left knee, ankle and foot's ric positions changed; row 1 is left bit for bit.
  for (int64_t i = 0; i < 16 * data::kFeatures; ++i) {
    const int64_t k = i % data::kFeatures;
    const bool leg = (k >= data::feat::ric(4) && k < data::feat::ric(4) + 3) ||
                     (k >= data::feat::ric(7) && k < data::feat::ric(7) + 3) ||
                     (k >= data::feat::ric(10) && k < data::feat::ric(10) + 3);
    if (!leg) ASSERT_EQ(p.data()[i], f.data()[i]) << "feature " << k << " of frame " << i / data::kFeatures;
  }
  EXPECT_EQ(narrow(p, 0, 1, 1).to_vector(), narrow(f, 0, 1, 1).to_vector());
}

TEST(PlantFeet, AContactOutOfReachRaisesTheHeelAndKeepsTheLeg) {
  // Row 0's left foot down for the whole clip, on a nearly straight leg: at the contact's ends its
  // mean is out of the ankle's reach, so the heel rises (the ankle turns up about the foot joint,
  // which stays at the mean, on the floor); where even that is not enough, the foot is drawn back
  // along the leg. Every bone keeps its length and no ankle leaves the leg's reach.
  Tensor f = narrow(walk_rows(), 0, 0, 1).clone();
  {
    Tensor j = data::recover_from_ric(f).reshape(Shape{16, data::kJoints, 3});
    for (int64_t t = 0; t < 16; ++t) {
      j.data()[(t * data::kJoints + 7) * 3 + 1] = 0.09f, j.data()[(t * data::kJoints + kLeftFoot) * 3 + 1] = 0.01f;
      float* knee = j.data() + (t * data::kJoints + 4) * 3;
      const float* hip = j.data() + (t * data::kJoints + 1) * 3;
      knee[1] = (hip[1] + 0.09f) / 2, knee[2] = hip[2] + 0.08f;  // a nearly straight leg
    }
    data::FeatureOptions fo;
    fo.canonicalize = false;
    f = data::joints_to_features(concat({j, narrow(j, 0, 15, 1)}, 0), fo).reshape(Shape{1, 16, data::kFeatures});
  }
  Tensor p = f.clone();
  infer::plant_feet(p, {16}, infer::FootGuidanceOptions{});
  const Tensor jb = joints_of(f, 0), ja = joints_of(p, 0);
  double mx = 0, mz = 0;
  for (int64_t t = 0; t < 16; ++t) mx += at(jb, t, kLeftFoot)[0] / 16.0, mz += at(jb, t, kLeftFoot)[2] / 16.0;
  int64_t held = 0, heel_up = 0;
  for (int64_t t = 0; t < 16; ++t) {
    for (int i = 0; i < 3; ++i)
      EXPECT_NEAR(dist(at(ja, t, kLegs[0][i]), at(ja, t, kLegs[0][i + 1])),
                  dist(at(jb, t, kLegs[0][i]), at(jb, t, kLegs[0][i + 1])), 1e-5)
          << "frame " << t << " bone " << i;
    const double thigh = dist(at(jb, t, 1), at(jb, t, 4)), shin = dist(at(jb, t, 4), at(jb, t, 7));
    const double limit = std::max(0.98, dist(at(jb, t, 1), at(jb, t, 7)) / (thigh + shin));
    EXPECT_LE(dist(at(ja, t, 1), at(ja, t, 7)) / (thigh + shin), limit + 1e-5) << "frame " << t;
    const float* toe = at(ja, t, kLeftFoot);
    const bool at_mean = std::abs(toe[0] - mx) < 1e-5 && std::abs(toe[2] - mz) < 1e-5 &&
                         std::abs(toe[1] - at(jb, t, kLeftFoot)[1]) < 1e-5;
    held += at_mean;
    heel_up += at_mean && at(ja, t, 7)[1] > at(jb, t, 7)[1] + 0.005;
    if (at_mean) {
      // The foot bone (toe to ankle) turned from its old direction towards the hip, not past it.
      double was[3], now[3], up[3], nw = 0, nn = 0, nu = 0;
      for (int k = 0; k < 3; ++k) {
        was[k] = at(jb, t, 7)[k] - at(jb, t, kLeftFoot)[k], now[k] = at(ja, t, 7)[k] - toe[k], up[k] = at(ja, t, 1)[k] - toe[k];
        nw += was[k] * was[k], nn += now[k] * now[k], nu += up[k] * up[k];
      }
      double turned = 0, full = 0;
      for (int k = 0; k < 3; ++k) turned += was[k] * now[k], full += was[k] * up[k];
      EXPECT_GE(turned / std::sqrt(nw * nn), full / std::sqrt(nw * nu) - 1e-6) << "frame " << t;
      EXPECT_GE(at(ja, t, 7)[1], at(jb, t, 7)[1] - 1e-6) << "frame " << t;  // the heel never sinks
    }
  }
  EXPECT_GE(held, 10) << "the foot stays planted in 10 of the 16 frames";
  EXPECT_GT(heel_up, 0) << "some frames needed the heel to rise";
}

TEST(PlantFeet, TheDenoiserPlantsOnItsStepsOnlyAndKeepsKnownFeatures) {
  const Tensor f = walk_rows();
  const Tensor mean = Tensor::full(Shape{data::kFeatures}, 0.1f), std = Tensor::full(Shape{data::kFeatures}, 2.0f);
  const Tensor x0 = div(sub(f, mean), std);  // normalised
  const infer::GaussianDiffusion diffusion = process(10);
  FixedDenoiser inner(x0);
  infer::FootGuidanceOptions opt;
  opt.from_step = 3;
  infer::FootGuidedDenoiser planted(inner, diffusion, mean, std, {16, 16}, opt);
  NoGradGuard no_grad;
  EXPECT_EQ(planted.predict_x0(x0, {5, 5}).to_vector(), x0.to_vector());  // above the planting steps
  Tensor want = f.clone();
  infer::plant_feet(want, {16, 16}, opt);
  const Tensor got = add(mul(planted.predict_x0(x0, {2, 2}), std), mean);
  for (int64_t i = 0; i < got.numel(); ++i) ASSERT_NEAR(got.data()[i], want.data()[i], 1e-5) << i;
  // With the first 5 frames known (a prefix), they come out as known.
  Tensor mask = Tensor::zeros(Shape{2, 16, 1});
  for (int64_t b = 0; b < 2; ++b)
    for (int64_t t = 0; t < 5; ++t) mask.data()[b * 16 + t] = 1.0f;
  const Tensor known = mul(x0, 0.9f);
  infer::FootGuidedDenoiser prefix(inner, diffusion, mean, std, {16, 16}, opt, known, mask);
  const Tensor g = prefix.predict_x0(x0, {0, 0});
  EXPECT_EQ(narrow(g, 1, 0, 5).to_vector(), narrow(known, 1, 0, 5).to_vector());
}

TEST(PlantFeet, BadInputFailsClearly) {
  const Tensor f = walk_rows();
  const Tensor mean = Tensor::zeros(Shape{data::kFeatures}), std = Tensor::ones(Shape{data::kFeatures});
  const infer::GaussianDiffusion diffusion = process(4);
  FixedDenoiser inner(f);
  infer::FootGuidanceOptions opt;
  opt.from_step = 5;
  testing::expect_error([&] { infer::FootGuidedDenoiser(inner, diffusion, mean, std, {16, 16}, opt); },
                        {"from_step 5 is outside [1, 4]"});
  opt.from_step = 2;
  testing::expect_error([&] { infer::FootGuidedDenoiser(inner, diffusion, Tensor::zeros(Shape{3}), std, {16, 16}, opt); },
                        {"expected a mean and std of 263 features"});
  Tensor bad = Tensor::zeros(Shape{2, 16, 262});
  testing::expect_error([&] { infer::plant_feet(bad, {16, 16}, opt); }, {"expected features (B, T, 263), got"});
  Tensor p = f.clone();
  testing::expect_error([&] { infer::plant_feet(p, {16}, opt); }, {"expected one length per row (2), got 1"});
  opt.blend = -1;
  testing::expect_error([&] { infer::plant_feet(p, {16, 16}, opt); }, {"expected blend >= 0 frames, got -1"});
  Tensor a = f.clone(), b = Tensor::zeros(Shape{2, 15, 263});
  testing::expect_error([&] { infer::follow_feet_with_legs(b, a); }, {"of one shape, got"});
}

class PlantFeetGenerate : public testing::TinyPriorSuite {};

TEST_F(PlantFeetGenerate, SameSeedSameBitsWithOneOrTwoThreadsAndStepsAreCapped) {
  infer::GenerateOptions o;
  o.texts = {"a person walks forward"};
  o.frames = {24};
  o.samples = 2;
  o.steps = 5;
  o.seed = 7;
  o.foot.from_step = 5;
  set_num_threads(1);
  const data::MotionFile one = infer::generate(*model_, o);
  set_num_threads(2);
  const data::MotionFile two = infer::generate(*model_, o);
  EXPECT_EQ(one.features.to_vector(), two.features.to_vector());
  o.foot.from_step = 50;  // more steps than the sampler takes: all of them
  EXPECT_EQ(infer::generate(*model_, o).features.to_vector(), one.features.to_vector());
}

}  // namespace
}  // namespace pm
