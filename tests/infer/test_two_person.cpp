// Parallel composition with a tiny ComMDM (the tiny prior plus a fresh block): the coupled
// denoiser equals the model's per-person forward on the stacked rows, each person's x̂0 reads the
// others' x_t only through the block, text sampling's layout and determinism (1 vs 2 threads),
// prefix completion keeps the known frames and canon exactly, person placement through the canon
// frames, the /canon motion-file field, the corpus pairs as a motion file, and the errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "data/motion_repr.h"
#include "data/synth/corpus.h"
#include "data/two_person_dataset.h"
#include "infer/generate.h"
#include "infer/two_person.h"
#include "support/expect.h"
#include "support/gradcheck.h"
#include "support/tiny_prior.h"
#include "tensor/autograd.h"
#include "tensor/ops.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

namespace fs = std::filesystem;

class TwoPerson : public testing::TinyPriorSuite {
 protected:
  static void SetUpTestSuite() {
    TinyPriorSuite::SetUpTestSuite();
    nn::ComMdmConfig c;
    c.split = 1, c.heads = 2, c.ff_size = 24;
    Generator init(4);
    com_ = nn::commdm_from_prior((dir_ / "m.h5").string(), c, init).release();
    com_->eval();
    data::synth::SynthOptions s;
    s.seed = 3, s.two_person = true, s.out = (dir_ / "pairs").string();
    s.train_pairs = 3, s.val_pairs = 1, s.test_pairs = 1;
    data::synth::synthesize_corpus(s);
  }
  static void TearDownTestSuite() {
    delete com_;
    com_ = nullptr;
    TinyPriorSuite::TearDownTestSuite();
  }
  static infer::MultiPersonOptions options() {
    infer::MultiPersonOptions o;
    o.frames = 12, o.steps = 5, o.seed = 7, o.prefix = 4;
    return o;
  }
  static data::MotionFile pairs(int64_t frames) {
    data::TwoPersonOptions d;
    d.prefix_frames = frames;
    std::tie(d.mean, d.std) = infer::model_normalization(*com_);
    return data::pairs_motion_file(data::TwoPersonDataset((dir_ / "pairs").string(), {"train"}, d), frames);
  }
  static inline nn::ComMdm* com_ = nullptr;
};

Tensor rows(const Tensor& x, int64_t from, int64_t n) { return narrow(x, 0, from, n).clone(); }

TEST_F(TwoPerson, CoupledDenoiserIsTheModelOnStackedPersons) {
  NoGradGuard no_grad;
  const int64_t S = 2, T1 = 7, F = com_->config.input_feats();
  const Tensor text = testing::rand_input(Shape{S, com_->config.clip_dim}, 1, false);
  for (int64_t P : {2, 3}) {
    const Tensor x = testing::rand_input(Shape{P * S, T1, F}, 2 + P, false);
    infer::CoupledDenoiser d(*com_, P, text);
    const Tensor y = d.predict_x0(x, std::vector<int64_t>(static_cast<size_t>(P * S), 30));
    std::vector<Tensor> xs;
    for (int64_t p = 0; p < P; ++p) xs.push_back(rows(x, p * S, S));
    const std::vector<Tensor> want = com_->forward_persons(xs, IndexTensor(Shape{S}, {30, 30}), text);
    for (int64_t p = 0; p < P; ++p) EXPECT_EQ(rows(y, p * S, S).to_vector(), want[p].to_vector()) << P << " " << p;
  }
  // Without the block: each person's frames are the prior's own, the canon frame the one given.
  const Tensor x = testing::rand_input(Shape{2 * S, T1, F}, 9, false);
  const Tensor canon = testing::rand_input(Shape{2 * S, 4}, 10, false);
  infer::CoupledDenoiser alone(*com_, 2, text, {}, false, canon);
  const Tensor y = alone.predict_x0(x, std::vector<int64_t>(4, 30));
  const auto prior = nn::load_mdm((dir_ / "m.h5").string());  // the single-person prior itself
  prior->eval();
  for (int64_t p = 0; p < 2; ++p) {
    const Tensor own = prior->forward(narrow(rows(x, p * S, S), 1, 1, T1 - 1), IndexTensor(Shape{S}, {30, 30}), text);
    EXPECT_EQ(narrow(rows(y, p * S, S), 1, 1, T1 - 1).to_vector(), own.to_vector());
    for (int64_t s = 0; s < S; ++s)
      for (int64_t k = 0; k < F; ++k)
        EXPECT_EQ(y.data()[(p * S + s) * T1 * F + k], k < 4 ? canon.data()[(p * S + s) * 4 + k] : 0.0f);
  }
  // The default canon is the identity pose: R = I, t = 0.
  const data::CanonPose id = data::decode_canon(pad(infer::identity_canon(1), {0, F - 4}).reshape(Shape{F}));
  EXPECT_EQ(id.rotation, (std::array<float, 9>{1, 0, 0, 0, 1, 0, 0, 0, 1}));
  EXPECT_EQ(id.translation, (std::array<float, 3>{0, 0, 0}));
  testing::expect_error([&] { infer::CoupledDenoiser(*com_, 1, text); }, {"at least 2 persons"});
  testing::expect_error([&] { alone.predict_x0(x, {30, 30, 31, 31}); }, {"different steps"});
}

// The largest absolute difference of two tensors of one shape.
double max_diff(const Tensor& a, const Tensor& b) {
  EXPECT_EQ(a.shape(), b.shape());
  double m = 0;
  for (int64_t i = 0; i < std::min(a.numel(), b.numel()); ++i)
    m = std::max(m, std::abs(double{a.data()[i]} - double{b.data()[i]}));
  return m;
}
Tensor frames(const Tensor& x, int64_t from, int64_t n) { return narrow(x, 1, from, n).clone(); }

// Group::chain: each link is the pair block on (person k−1 with its canon for link k, person k), as
// forward_persons gives it for that pair alone; the ends take their one link's x̂0, a middle person
// the mean of its two links' motion and each link's canon in its own row. With P = 2 the chain is
// the pair bit for bit.
TEST_F(TwoPerson, AChainRunsThePairBlockOnEachLink) {
  NoGradGuard no_grad;
  const int64_t S = 2, T1 = 7, T = T1 - 1, F = com_->config.input_feats();
  const Tensor text = testing::rand_input(Shape{S, com_->config.clip_dim}, 1, false);
  {
    const Tensor x = testing::rand_input(Shape{2 * S, T1, F}, 4, false);
    infer::CoupledDenoiser mean(*com_, 2, text), chain(*com_, 2, text);
    chain.set_group(infer::Group::chain);
    EXPECT_EQ(infer::group_rows(infer::Group::chain, 2, S), 2 * S);
    EXPECT_EQ(chain.predict_x0(x, std::vector<int64_t>(4, 30)).to_vector(),
              mean.predict_x0(x, std::vector<int64_t>(4, 30)).to_vector());
  }
  // The links run batched (L·S rows) in predict_x0 and one at a time (S rows) here; the kernels may
  // block the rows differently, so the two agree to float rounding of O(1) outputs, not bitwise.
  // Also with person roles (a random role embedding), where each link's order matters.
  constexpr double kTol = 1e-5;
  nn::ComMdmConfig rc = com_->com_config;
  rc.person_roles = true;
  Generator init(5);
  const auto roles = nn::commdm_from_prior((dir_ / "m.h5").string(), rc, init);
  roles->eval();
  for (const nn::ComMdm* model : std::vector<const nn::ComMdm*>{com_, roles.get()})
  for (int64_t P : {3, 4}) {
    const int64_t R = infer::group_rows(infer::Group::chain, P, S);
    ASSERT_EQ(R, (2 * P - 2) * S);
    EXPECT_EQ(infer::group_rows(infer::Group::mean, P, S), P * S);
    const Tensor x = testing::rand_input(Shape{R, T1, F}, 20 + P, false);
    infer::CoupledDenoiser d(*model, P, text);
    d.set_group(infer::Group::chain);
    const Tensor y = d.predict_x0(x, std::vector<int64_t>(static_cast<size_t>(R), 30));
    ASSERT_EQ(y.shape(), x.shape());
    std::vector<std::vector<Tensor>> link;  // link[k − 1] = {first, second}
    for (int64_t k = 1; k < P; ++k) {
      const Tensor canon_row = rows(x, k == 1 ? 0 : (P + k - 2) * S, S);
      const Tensor first = concat({frames(canon_row, 0, 1), frames(rows(x, (k - 1) * S, S), 1, T)}, 1);
      link.push_back(model->forward_persons({first, rows(x, k * S, S)}, IndexTensor(Shape{S}, {30, 30}), text));
    }
    EXPECT_LT(max_diff(rows(y, 0, S), link[0][0]), kTol) << P;
    EXPECT_LT(max_diff(rows(y, (P - 1) * S, S), link[static_cast<size_t>(P - 2)][1]), kTol) << P;
    for (int64_t k = 1; k + 1 < P; ++k) {
      const auto& in = link[static_cast<size_t>(k - 1)][1];
      const auto& out = link[static_cast<size_t>(k)][0];
      const Tensor motion = frames(mul(add(in, out), 0.5f), 1, T);
      for (int64_t r : {k * S, (P + k - 1) * S}) EXPECT_LT(max_diff(frames(rows(y, r, S), 1, T), motion), kTol) << P << k;
      EXPECT_LT(max_diff(frames(rows(y, k * S, S), 0, 1), frames(in, 0, 1)), kTol) << P << k;
      EXPECT_LT(max_diff(frames(rows(y, (P + k - 1) * S, S), 0, 1), frames(out, 0, 1)), kTol) << P << k;
    }
  }
  // Who reads whom (P = 3): person 0 reads only person 1; the extra row's motion frames are not read,
  // its canon frame is (person 1 as the first of link 2).
  const int64_t P = 3, R = 4 * S;
  infer::CoupledDenoiser d(*com_, P, text);
  d.set_group(infer::Group::chain);
  const Tensor x = testing::rand_input(Shape{R, T1, F}, 31, false);
  const Tensor y = d.predict_x0(x, std::vector<int64_t>(R, 30));
  auto changed = [&](int64_t row, int64_t from, int64_t n) {
    Tensor x2 = x.clone();
    for (int64_t r = row; r < row + S; ++r)
      for (int64_t i = from * F; i < (from + n) * F; ++i) x2.data()[r * T1 * F + i] += 0.5f;
    return d.predict_x0(x2, std::vector<int64_t>(R, 30));
  };
  const Tensor person2 = changed(2 * S, 0, T1), extra_motion = changed(3 * S, 1, T), extra_canon = changed(3 * S, 0, 1);
  EXPECT_EQ(rows(person2, 0, S).to_vector(), rows(y, 0, S).to_vector());
  EXPECT_NE(rows(person2, S, S).to_vector(), rows(y, S, S).to_vector());
  EXPECT_EQ(extra_motion.to_vector(), y.to_vector());
  EXPECT_EQ(rows(extra_canon, 0, S).to_vector(), rows(y, 0, S).to_vector());
  EXPECT_NE(rows(extra_canon, 2 * S, S).to_vector(), rows(y, 2 * S, S).to_vector());
  testing::expect_error([&] { d.predict_x0(narrow(x, 0, 0, 3 * S), std::vector<int64_t>(3 * S, 30)); },
                        {"expected x_t of shape (8, 1+T"});
}

// chain_to_star keeps the persons' rows and gives them the star frames of the links it reads: link 1
// (person 0's row, person 1's), link k > 1 (person k−1's extra row P + k − 2, person k's). With a
// canon gain the canon rows are in the diffusion's space: read divided by it, written times it.
TEST_F(TwoPerson, AChainIsPlacedLinkByLink) {
  const int64_t S = 2, T = 4, F = com_->config.input_feats();
  nn::ComMdmConfig gc = com_->com_config;
  gc.canon_gain = 10.0f;
  Generator init(4);
  nn::ComMdm gained(gc, init);
  gained.load_state_dict(com_->state_dict());
  auto canon = [&](const Tensor& x, int64_t row) { return frames(rows(x, row, 1), 0, 1).reshape(Shape{F}).clone(); };
  for (int64_t P : {3, 4}) {
    const int64_t R = (2 * P - 2) * S;
    Tensor z = testing::rand_input(Shape{R, 1 + T, F}, 12 + P, false);
    for (int64_t r = 0; r < R; ++r) {
      float* c = z.data() + r * (1 + T) * F;
      std::fill_n(c, F, 0.0f);
      c[0] = 0.1f * std::cos(0.7f * r), c[1] = 0.1f * std::sin(0.7f * r), c[2] = 0.03f * r, c[3] = 0.05f - 0.02f * r;
    }
    const Tensor star = infer::chain_to_star(*com_, z, P);
    ASSERT_EQ(star.shape(), (Shape{P * S, 1 + T, F}));
    EXPECT_EQ(frames(star, 1, T).to_vector(), frames(rows(z, 0, P * S), 1, T).to_vector());
    for (int64_t s = 0; s < S; ++s) {
      std::vector<std::array<Tensor, 2>> links;
      for (int64_t k = 1; k < P; ++k) links.push_back({canon(z, k == 1 ? s : (P + k - 2) * S + s), canon(z, k * S + s)});
      const std::vector<Tensor> want = data::chain_canons(links);
      for (int64_t p = 0; p < P; ++p)
        for (int64_t i = 0; i < F; ++i)
          EXPECT_EQ(star.data()[((p * S + s) * (1 + T)) * F + i], i < 4 ? want[static_cast<size_t>(p)].data()[i] : 0.0f)
              << P << " " << s << " " << p << " " << i;
    }
    Tensor zg = z.clone();
    nn::scale_canon(zg, 10.0f);
    const Tensor sg = infer::chain_to_star(gained, zg, P);
    for (int64_t r = 0; r < P * S; ++r)
      for (int64_t i = 0; i < 4; ++i) {
        const float want = 10.0f * star.data()[r * (1 + T) * F + i];
        EXPECT_NEAR(sg.data()[r * (1 + T) * F + i], want, 1e-6f * (1.0f + std::abs(want))) << P << " " << r << " " << i;
      }
  }
  testing::expect_error([&] { infer::chain_to_star(*com_, Tensor::zeros(Shape{8, 5, F}), 2); }, {"P > 2"});
}

TEST_F(TwoPerson, EachPersonReadsTheOthersOnlyThroughTheBlock) {
  NoGradGuard no_grad;
  const int64_t S = 1, T1 = 6, F = com_->config.input_feats();
  const Tensor text = testing::rand_input(Shape{S, com_->config.clip_dim}, 3, false);
  Tensor x = testing::rand_input(Shape{2, T1, F}, 4, false);
  Tensor x2 = x.clone();
  for (int64_t i = T1 * F; i < 2 * T1 * F; ++i) x2.data()[i] += 0.5f;  // only person 1 changes
  for (bool block : {true, false}) {
    infer::CoupledDenoiser d(*com_, 2, text, {}, block);
    const Tensor a = rows(d.predict_x0(x, {50, 50}), 0, 1), b = rows(d.predict_x0(x2, {50, 50}), 0, 1);
    if (block) EXPECT_NE(a.to_vector(), b.to_vector()) << "person 0 must see person 1 through the block";
    else EXPECT_EQ(a.to_vector(), b.to_vector()) << "without the block the persons are independent";
  }
}

TEST_F(TwoPerson, TextSamplingLayoutAndDeterminism) {
  infer::MultiPersonOptions o = options();
  o.samples = 2;
  const int threads = num_threads();
  set_num_threads(1);
  const data::MotionFile a = infer::multi_person_text(*com_, {"a person walks", "two people wave"}, o);
  set_num_threads(2);  // (the suite runs with OMP_NUM_THREADS=2)
  const data::MotionFile b = infer::multi_person_text(*com_, {"a person walks", "two people wave"}, o);
  set_num_threads(threads);
  ASSERT_EQ(a.joints.shape(), (Shape{4, 2, 12, 22, 3}));
  EXPECT_EQ(a.features.shape(), (Shape{4, 2, 12, 263}));
  EXPECT_EQ(a.canon.shape(), (Shape{4, 2, 4}));
  EXPECT_EQ(a.texts, (std::vector<std::string>{"a person walks", "a person walks", "two people wave", "two people wave"}));
  EXPECT_EQ(a.joints.to_vector(), b.joints.to_vector());
  EXPECT_EQ(a.features.to_vector(), b.features.to_vector());
  o.seed = 8;
  EXPECT_NE(infer::multi_person_text(*com_, {"a person walks"}, o).joints.to_vector(),
            infer::multi_person_text(*com_, {"a person walks"}, options()).joints.to_vector());
  // Three persons from the pair-trained block: a chain by default, the same with 1 and 2 threads,
  // person 0 at the identity pose (the star frames); the mean of the others differs.
  o.persons = 3, o.samples = 1;
  set_num_threads(1);
  const data::MotionFile c1 = infer::multi_person_text(*com_, {"three people walk"}, o);
  set_num_threads(2);
  const data::MotionFile c2 = infer::multi_person_text(*com_, {"three people walk"}, o);
  set_num_threads(threads);
  EXPECT_EQ(c1.joints.shape(), (Shape{1, 3, 12, 22, 3}));
  EXPECT_EQ(c1.joints.to_vector(), c2.joints.to_vector());
  EXPECT_EQ(std::vector<float>(c1.canon.data(), c1.canon.data() + 4), (std::vector<float>{0.1f, 0, 0, 0}));
  o.group = infer::Group::mean;
  EXPECT_NE(infer::multi_person_text(*com_, {"three people walk"}, o).joints.to_vector(), c1.joints.to_vector());
  // The motion file keeps /canon.
  const fs::path out = dir_ / "two.h5";
  data::write_motion_file(out.string(), a);
  EXPECT_EQ(data::read_motion_file(out.string()).canon.to_vector(), a.canon.to_vector());
}

TEST_F(TwoPerson, PersonsArePlacedThroughTheirCanonFrames) {
  const int64_t S = 2, T = 5, F = com_->config.input_feats();
  Tensor z = testing::rand_input(Shape{2 * S, 1 + T, F}, 11, false);
  for (int64_t r = 0; r < 2 * S; ++r) {  // canon frames: plausible rotations and offsets
    float* c = z.data() + r * (1 + T) * F;
    std::fill_n(c, F, 0.0f);
    c[0] = 0.1f * std::cos(0.3f * r), c[1] = 0.1f * std::sin(0.3f * r), c[2] = 0.05f * r, c[3] = -0.1f * r;
  }
  const data::MotionFile mf = infer::persons_to_motion_file(*com_, z, 2, {});
  const auto [mean, std] = infer::model_normalization(*com_);
  for (int64_t s = 0; s < S; ++s) {
    const Tensor own0 = data::recover_from_ric(data::denormalize(narrow(rows(z, s, 1), 1, 1, T), mean, std));
    const Tensor own1 = data::recover_from_ric(data::denormalize(narrow(rows(z, S + s, 1), 1, 1, T), mean, std));
    const Tensor c0 = narrow(rows(z, s, 1), 1, 0, 1).reshape(Shape{F}).clone();
    const Tensor c1 = narrow(rows(z, S + s, 1), 1, 0, 1).reshape(Shape{F}).clone();
    EXPECT_EQ(data::motion_joints(mf, s, 0).to_vector(), own0.reshape(Shape{T, 22, 3}).to_vector());
    EXPECT_EQ(data::motion_joints(mf, s, 1).to_vector(),
              data::place_person1(own1.reshape(Shape{T, 22, 3}), c0, c1).to_vector());
    for (int k = 0; k < 4; ++k) EXPECT_EQ(mf.canon.data()[(s * 2 + 1) * 4 + k], c1.data()[k]);
  }
}

TEST_F(TwoPerson, PrefixCompletionKeepsTheKnownFramesExactly) {
  const data::MotionFile in = pairs(16);
  ASSERT_EQ(in.num_persons(), 2);
  ASSERT_GE(in.num_samples(), 3);
  infer::MultiPersonOptions o = options();
  o.samples = 2;
  for (bool block : {true, false}) {
    o.block = block;
    const data::MotionFile out = infer::complete_prefix(*com_, in, o);
    ASSERT_EQ(out.joints.shape(), (Shape{2 * in.num_samples(), 2, 12, 22, 3}));
    EXPECT_EQ(out.canon.to_vector(), [&] {  // each input scene twice
      std::vector<float> v;
      for (int64_t s = 0; s < in.num_samples(); ++s)
        for (int k = 0; k < 2; ++k) v.insert(v.end(), in.canon.data() + s * 8, in.canon.data() + (s + 1) * 8);
      return v;
    }());
    for (int64_t s = 0; s < out.num_samples(); ++s)
      for (int64_t p = 0; p < 2; ++p)
        for (int64_t t = 0; t < 12; ++t)
          for (int64_t f = 0; f < 263; f += 37) {
            const float got = out.features.data()[((s * 2 + p) * 12 + t) * 263 + f];
            const float known = in.features.data()[((s / 2 * 2 + p) * 16 + t) * 263 + f];
            if (t < o.prefix) {
              EXPECT_NEAR(got, known, 1e-5f * (1 + std::abs(known))) << s << p << t << f;
            }
          }
    // The known prefix decodes to the same placed joints.
    for (int64_t t = 0; t < o.prefix; ++t)
      EXPECT_NEAR(out.joints.data()[((0 * 2 + 1) * 12 + t) * 66 + 5], in.joints.data()[((0 * 2 + 1) * 16 + t) * 66 + 5], 1e-4);
  }
  data::MotionFile bad = in;
  bad.canon = Tensor();
  testing::expect_error([&] { infer::complete_prefix(*com_, bad, o); }, {"no /canon"});
  bad = in;
  bad.features = Tensor();
  testing::expect_error([&] { infer::complete_prefix(*com_, bad, o); }, {"no /features"});
  o.prefix = 20;
  o.frames = 30;
  testing::expect_error([&] { infer::complete_prefix(*com_, in, o); }, {"16 frames", "prefix of 20"});
}

TEST_F(TwoPerson, CanonGainScalesTheCanonInTheDiffusionOnly) {
  // The same block with canon_gain 10: the canon numbers are 10 × the file's in the diffusion's
  // space, and the file's again in every motion file it writes.
  nn::ComMdmConfig c = com_->com_config;
  c.canon_gain = 10.0f;
  Generator init(4);
  nn::ComMdm gained(c, init);
  gained.load_state_dict(com_->state_dict());
  gained.eval();
  const data::MotionFile in = pairs(16);
  infer::MultiPersonOptions o = options();
  const infer::PrefixKnown k = infer::prefix_known(gained, in, o.frames, o.prefix), k1 = infer::prefix_known(*com_, in, o.frames, o.prefix);
  const int64_t S = in.num_samples(), T1 = 1 + o.frames, F = 263;
  for (int64_t p = 0; p < 2; ++p)
    for (int64_t s = 0; s < S; ++s)
      for (int64_t f = 0; f < F; ++f) {
        const int64_t at = ((p * S + s) * T1) * F + f;
        EXPECT_EQ(k.known.data()[at], f < 4 ? 10.0f * in.canon.data()[(s * 2 + p) * 4 + f] : k1.known.data()[at]) << f;
      }
  for (bool block : {true, false}) {
    o.block = block;
    const data::MotionFile out = infer::complete_prefix(gained, in, o);
    ASSERT_EQ(out.canon.numel(), in.canon.numel());
    for (int64_t i = 0; i < in.canon.numel(); ++i) EXPECT_NEAR(out.canon.data()[i], in.canon.data()[i], 1e-7f) << i;
  }
  // Text mode without the block: the placement given in file units comes back in file units.
  o.block = false, o.samples = 1;
  const Tensor canon = testing::rand_input(Shape{2, 4}, 11, false, 0.1f);
  o.canon = canon;
  const data::MotionFile t = infer::multi_person_text(gained, {"a person"}, o);
  for (int64_t p = 0; p < 2; ++p)
    for (int k2 = 0; k2 < 4; ++k2) EXPECT_NEAR(t.canon.data()[p * 4 + k2], canon.data()[p * 4 + k2], 1e-7f);
  // ... and equals the gain-1 model's, whose priors see the same motion frames.
  const data::MotionFile t1 = infer::multi_person_text(*com_, {"a person"}, o);
  EXPECT_EQ(t.features.to_vector(), t1.features.to_vector());
  o.canon = Tensor::zeros(Shape{3, 4});
  testing::expect_error([&] { infer::multi_person_text(gained, {"a person"}, o); }, {"expected canon of shape [2, 4]"});
}

TEST_F(TwoPerson, BadRequestsFailClearly) {
  infer::MultiPersonOptions o = options();
  testing::expect_error([&] { infer::multi_person_text(*com_, {"  "}, o); }, {"prompt is empty"});
  o.persons = 1;
  testing::expect_error([&] { infer::multi_person_text(*com_, {"walk"}, o); }, {"at least 2 persons"});
  o = options();
  o.frames = 500;
  testing::expect_error([&] { infer::multi_person_text(*com_, {"walk"}, o); }, {"500 frames", "range"});
  // A block trained in prefix mode never saw text (a copy of the suite's model, marked so).
  nn::Checkpoint ck;
  ck.state_dict = com_->state_dict();
  nn::ComMdmConfig cc = com_->com_config;
  cc.prior = com_->config;
  cc.prior.extra["train_commdm"] = {{"mode", "prefix"}, {"prefix", 4}};
  ck.config = cc.to_json();
  const auto prefix_block = nn::commdm_from_checkpoint(ck, "prefix_block.h5");
  prefix_block->eval();
  testing::expect_error([&] { infer::multi_person_text(*prefix_block, {"walk"}, options()); },
                        {"prefix mode", "cannot follow text"});
  EXPECT_EQ(infer::trained_prefix(*prefix_block), 4);
  EXPECT_EQ(infer::trained_prefix(*com_), 20);
  // /canon needs a multi-person file of the right shape.
  data::MotionFile mf = pairs(16);
  mf.canon = Tensor::zeros(Shape{1, 2, 4});
  testing::expect_error([&] { data::validate_motion_file(mf); }, {"canon of shape (S, P, 4)"});
}

TEST_F(TwoPerson, CorpusPairsBecomeAMotionFile) {
  const data::MotionFile mf = pairs(16);
  // 3 train pairs (mirrors left out), 16 frames each, captions as texts.
  EXPECT_EQ(mf.joints.shape(), (Shape{3, 2, 16, 22, 3}));
  ASSERT_EQ(mf.texts.size(), 3u);
  EXPECT_FALSE(mf.texts[0].empty());
  // The features are the corpus's raw features (normalised and back: within float rounding).
  data::TwoPersonOptions d;
  d.prefix_frames = 16;
  const data::TwoPersonDataset ds((dir_ / "pairs").string(), {"train"}, d);
  const Tensor raw = data::denormalize(ds.motion(0, 1), ds.mean(), ds.std_dev());
  for (int64_t i = 0; i < 16 * 263; i += 101)
    EXPECT_NEAR(mf.features.data()[(0 * 2 + 1) * 16 * 263 + i], raw.data()[i], 1e-4f * (1 + std::abs(raw.data()[i])));
}

}  // namespace
}  // namespace pm
