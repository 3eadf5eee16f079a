// The two-person reader and the canon frame: rotation_6d_to_matrix, canon encode/decode, the
// placement of person 1, item sampling in prefix and text mode, and the caption-count rule.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <set>
#include <string>
#include <vector>

#include "data/motion_repr.h"
#include "data/npy.h"
#include "data/synth/corpus.h"
#include "data/skeleton.h"
#include "data/two_person_dataset.h"
#include "support/expect.h"
#include "support/temp_dir.h"

namespace pm::data {
namespace {

namespace fs = std::filesystem;
using pm::testing::expect_error;

constexpr int64_t F = kFeatures;

using pm::testing::TempDir;

void write_text(const fs::path& p, const std::string& s) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << s;
}

// Person p's raw value at frame t, feature f; with mean 0 and std 1 it survives normalisation.
float raw_value(int p, int64_t t, int64_t f) { return static_cast<float>(p * 100000 + t * 100 + f % 100); }

std::vector<float> canon9(int p, int seq) {
  const float a = 0.3f * static_cast<float>(p + 1) + 0.1f * static_cast<float>(seq);
  return {std::cos(a), 0.0f, std::sin(a), 0.0f, 1.0f, 0.0f, 1.5f * static_cast<float>(p) - 0.5f, 0.0f, 2.0f + static_cast<float>(seq)};
}

void write_sequence(const fs::path& root, const std::string& split, const std::string& seq, int64_t T, int ncaptions,
                    int seq_id, bool mirror = false) {
  for (int p = 0; p < 2; ++p) {
    const std::string name = seq + "_p" + std::to_string(p) + (mirror ? "_M" : "");
    Tensor m = Tensor::empty(Shape{T, F});
    for (int64_t t = 0; t < T; ++t)
      for (int64_t f = 0; f < F; ++f) m.data()[t * F + f] = raw_value(p, t, f);
    fs::create_directories(root / "new_joint_vecs" / split);
    fs::create_directories(root / "canon_data" / split);
    write_npy((root / "new_joint_vecs" / split / (name + ".npy")).string(), m);
    write_npy((root / "canon_data" / split / (name + ".npy")).string(), Tensor::from_vector(Shape{9}, canon9(p, seq_id)));
  }
  if (ncaptions >= 0) {
    std::string text;
    for (int k = 0; k < ncaptions; ++k) text += seq + " caption " + std::to_string(k) + "\n";
    write_text(root / "text" / split / (seq + "_p0.txt"), text);
  }
}

void write_stats(const fs::path& root) {
  write_npy((root / "Mean.npy").string(), Tensor::zeros(Shape{F}));
  write_npy((root / "Std.npy").string(), Tensor::ones(Shape{F}));
}

// train: courtyard (150 frames, 5 captions, plus its mirror), street (100 frames), short (60 frames,
// skipped); validation: office (120); test: lab (90, no captions).
void write_dataset(const fs::path& root) {
  write_stats(root);
  write_sequence(root, "train", "courtyard", 150, 5, 0);
  write_sequence(root, "train", "courtyard", 150, -1, 1, /*mirror=*/true);
  write_sequence(root, "train", "street", 100, 5, 2);
  write_sequence(root, "train", "short", 60, 5, 3);
  write_sequence(root, "validation", "office", 120, 5, 4);
  write_sequence(root, "test", "lab", 90, -1, 5);
}

TEST(Canon, Rotation6dIsOrthonormalAndMatchesHandComputation) {
  // a1 = (3, 0, 4), a2 = (1, 2, 0): b1 = (0.6, 0, 0.8); b2 = a2 − 0.6·b1 = (0.64, 2, −0.48) / √4.64;
  // b3 = b1 × b2.
  const std::array<float, 9> R = rotation_6d_to_matrix({3, 0, 4, 1, 2, 0});
  const float n = std::sqrt(4.64f);
  const float b2[3] = {0.64f / n, 2.0f / n, -0.48f / n};
  const float expected[9] = {0.6f, 0.0f, 0.8f, b2[0], b2[1], b2[2],
                             0.0f * b2[2] - 0.8f * b2[1], 0.8f * b2[0] - 0.6f * b2[2], 0.6f * b2[1] - 0.0f * b2[0]};
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(R[i], expected[i], 1e-6f) << i;

  Generator g(4);
  for (int trial = 0; trial < 50; ++trial) {
    std::array<float, 6> d6;
    g.normal(d6.data(), 6);
    const std::array<float, 9> M = rotation_6d_to_matrix(d6);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        float dot = 0;
        for (int k = 0; k < 3; ++k) dot += M[3 * i + k] * M[3 * j + k];
        EXPECT_NEAR(dot, i == j ? 1.0f : 0.0f, 1e-5f);
      }
    const float det = M[0] * (M[4] * M[8] - M[5] * M[7]) - M[1] * (M[3] * M[8] - M[5] * M[6]) +
                      M[2] * (M[3] * M[7] - M[4] * M[6]);
    EXPECT_NEAR(det, 1.0f, 1e-5f);
  }
  // A zero input gives zeros, as torch's normalize does, not NaN.
  for (float v : rotation_6d_to_matrix({0, 0, 0, 0, 0, 0})) EXPECT_EQ(v, 0.0f);
}

TEST(Canon, EncodeDecodeRoundTrip) {
  const std::vector<float> c = {0.8f, 0.0f, 0.6f, 0.0f, 1.0f, 0.0f, 1.25f, 0.0f, -3.5f};
  const Tensor frame = encode_canon(Tensor::from_vector(Shape{9}, c));
  ASSERT_EQ(frame.shape(), (Shape{F}));
  EXPECT_FLOAT_EQ(frame.data()[0], 0.08f);
  EXPECT_FLOAT_EQ(frame.data()[1], 0.06f);
  EXPECT_FLOAT_EQ(frame.data()[2], 0.125f);
  EXPECT_FLOAT_EQ(frame.data()[3], -0.35f);
  for (int64_t f = 4; f < F; ++f) ASSERT_EQ(frame.data()[f], 0.0f);
  const std::array<float, 9> v = decode_canon_vector(frame);
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(v[i], c[i], 1e-6f) << i;
  const CanonPose pose = decode_canon(frame);
  // Rows of a rotation about +y: [c 0 s; 0 1 0; −s 0 c].
  const float R[9] = {0.8f, 0, 0.6f, 0, 1, 0, -0.6f, 0, 0.8f};
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(pose.rotation[i], R[i], 1e-6f) << i;
  EXPECT_NEAR(pose.translation[0], 1.25f, 1e-6f);
  EXPECT_EQ(pose.translation[1], 0.0f);
  EXPECT_NEAR(pose.translation[2], -3.5f, 1e-6f);
  // A model's 4-value prediction decodes the same way.
  EXPECT_NEAR(decode_canon(frame.narrow(0, 0, 4)).translation[2], -3.5f, 1e-6f);
  expect_error([] { encode_canon(Tensor::zeros(Shape{6})); }, {"9 values", "[6]"});
}

TEST(Canon, PlacesPerson1ForAKnownRelativePose) {
  // Person 0: no rotation, at (1, 0, 2). Person 1: rotated 90° about +y (rows [0 0 1; 0 1 0; −1 0 0]),
  // at (3, 0, −1). M = R0·R1ᵀ = R1ᵀ = [0 0 −1; 0 1 0; 1 0 0]; t1 − t0 = (2, 0, −3).
  // p = (1, 2, 3) -> M·p = (−3, 2, 1) -> (−1, 2, −2).
  const Tensor c0 = encode_canon(Tensor::from_vector(Shape{9}, {1, 0, 0, 0, 1, 0, 1, 0, 2}));
  const Tensor c1 = encode_canon(Tensor::from_vector(Shape{9}, {0, 0, 1, 0, 1, 0, 3, 0, -1}));
  Tensor joints = Tensor::zeros(Shape{2, kJoints, 3});
  joints.data()[0] = 1, joints.data()[1] = 2, joints.data()[2] = 3;
  const float last[3] = {-4, 0.5f, 7};  // frame 1, joint 21
  std::copy(last, last + 3, joints.data() + (2 * kJoints - 1) * 3);
  const Tensor placed = place_person1(joints, c0, c1);
  ASSERT_EQ(placed.shape(), joints.shape());
  const float* q = placed.data();
  EXPECT_NEAR(q[0], -1.0f, 1e-5f);
  EXPECT_NEAR(q[1], 2.0f, 1e-5f);
  EXPECT_NEAR(q[2], -2.0f, 1e-5f);
  // A joint at the origin lands at t1 − t0.
  EXPECT_NEAR(q[3], 2.0f, 1e-5f);
  EXPECT_NEAR(q[5], -3.0f, 1e-5f);
  // (−4, 0.5, 7) -> M·p = (−7, 0.5, −4) -> (−5, 0.5, −7).
  const float* r = q + (2 * kJoints - 1) * 3;
  EXPECT_NEAR(r[0], -5.0f, 1e-5f);
  EXPECT_NEAR(r[1], 0.5f, 1e-5f);
  EXPECT_NEAR(r[2], -7.0f, 1e-5f);
  // Identical canon frames leave person 1 where it is.
  const Tensor same = place_person1(joints, c1, c1);
  for (int64_t i = 0; i < joints.numel(); ++i) EXPECT_NEAR(same.data()[i], joints.data()[i], 1e-5f);
}

TEST(TwoPersonDataset, LoadsSplitsMirrorsAndReplicates) {
  TempDir dir;
  write_dataset(dir.path);
  TwoPersonOptions opt;
  opt.replicas = 3;
  const TwoPersonDataset ds(dir.path.string(), {"train", "validation"}, opt);
  ASSERT_EQ(ds.num_sequences(), 4);  // courtyard, courtyard_M, street, office; short skipped (< 80)
  EXPECT_EQ(ds.skipped(), 1);
  EXPECT_EQ(ds.size(), 12);
  EXPECT_EQ(ds.sequence_name(0), "courtyard");
  EXPECT_EQ(ds.sequence_name(1), "courtyard_M");
  EXPECT_EQ(ds.sequence_name(2), "street");
  EXPECT_EQ(ds.sequence_name(3), "office");
  EXPECT_EQ(ds.captions(1), ds.captions(0));  // the mirror shares the original's captions
  EXPECT_EQ(ds.captions(2).size(), 5u);
  EXPECT_EQ(ds.sequence_length(3), 120);

  TwoPersonOptions plain = opt;
  plain.mirrored = false;
  EXPECT_EQ(TwoPersonDataset(dir.path.string(), {"train"}, plain).num_sequences(), 2);
  const TwoPersonDataset test(dir.path.string(), {"test"}, opt);
  EXPECT_TRUE(test.captions(0).empty());
  Generator rng(1);
  EXPECT_EQ(test.get(0, rng).caption, "");
  expect_error([&] { ds.get(12, rng); }, {"[0, 12)", "12"});
}

TEST(TwoPersonDataset, PrefixItemsAre81FramesWithCanon) {
  TempDir dir;
  write_dataset(dir.path);
  TwoPersonOptions opt;
  opt.replicas = 2;
  const TwoPersonDataset ds(dir.path.string(), {"train"}, opt);
  Generator rng(8);
  int current0 = 0;
  std::set<int64_t> offsets;
  for (int k = 0; k < 400; ++k) {
    const int64_t index = k % ds.size();
    const TwoPersonDataset::Item it = ds.get(index, rng);
    ASSERT_EQ(it.motion.shape(), (Shape{81, F}));
    ASSERT_EQ(it.other_motion.shape(), (Shape{81, F}));
    EXPECT_EQ(it.length, 81);
    const int cur = it.person_id, other = 1 - cur;
    current0 += cur == 0;
    const int seq_id = static_cast<int>(index % ds.num_sequences());  // courtyard 0, courtyard_M 1, street 2
    const Tensor canon_cur = encode_canon(Tensor::from_vector(Shape{9}, canon9(cur, seq_id)));
    const Tensor canon_other = encode_canon(Tensor::from_vector(Shape{9}, canon9(other, seq_id)));
    for (int64_t f = 0; f < F; ++f) {
      ASSERT_EQ(it.motion.data()[f], canon_cur.data()[f]) << f;
      ASSERT_EQ(it.other_motion.data()[f], canon_other.data()[f]) << f;
    }
    // Frames 1..80 are one window of both persons, in step.
    const int64_t t0 = std::lround((it.motion.data()[F] - raw_value(cur, 0, 0)) / 100.0f);
    for (int64_t t = 0; t < 80; ++t) {
      ASSERT_EQ(it.motion.data()[(1 + t) * F + 7], raw_value(cur, t0 + t, 7));
      ASSERT_EQ(it.other_motion.data()[(1 + t) * F + 7], raw_value(other, t0 + t, 7));
    }
    EXPECT_LE(t0 + 80, ds.sequence_length(index % ds.num_sequences()));
    if (seq_id == 2) offsets.insert(t0);  // street: 100 frames, offsets 0..20
  }
  EXPECT_NEAR(current0, 200, 50);
  EXPECT_EQ(*offsets.begin(), 0);
  EXPECT_EQ(*offsets.rbegin(), 20);
}

TEST(TwoPersonDataset, GivenStatisticsReplaceTheFolders) {
  // A model's normalisation wins over the folder's Mean/Std (zeros and ones here).
  TempDir dir;
  write_dataset(dir.path);
  TwoPersonOptions opt;
  opt.replicas = 1;
  opt.mean = Tensor::full(Shape{F}, 3.0f), opt.std = Tensor::full(Shape{F}, 2.0f);
  const TwoPersonDataset ds(dir.path.string(), {"train"}, opt);
  Generator rng(1);
  const TwoPersonDataset::Item it = ds.get(2, rng);  // street
  const int64_t t0 = std::lround((it.motion.data()[F] * 2.0f + 3.0f - raw_value(it.person_id, 0, 0)) / 100.0f);
  EXPECT_FLOAT_EQ(it.motion.data()[F + 7], (raw_value(it.person_id, t0, 7) - 3.0f) / 2.0f);
  EXPECT_EQ(ds.mean().to_vector(), opt.mean.to_vector());
  opt.std = Tensor();
  expect_error([&] { TwoPersonDataset(dir.path.string(), {"train"}, opt); }, {"both mean and std"});
  opt.std = Tensor::ones(Shape{4});
  expect_error([&] { TwoPersonDataset(dir.path.string(), {"train"}, opt); }, {"mean and std of shape [263]", "[4]"});
}

TEST(TwoPersonDataset, TextItemsAre197FramesWithACaption) {
  TempDir dir;
  write_dataset(dir.path);
  TwoPersonOptions opt;
  opt.mode = TwoPersonMode::text;
  opt.replicas = 1;
  opt.mirrored = false;
  const TwoPersonDataset ds(dir.path.string(), {"train"}, opt);  // courtyard 150, street 100
  Generator rng(21);
  std::set<int64_t> lengths;
  std::set<std::string> captions;
  for (int k = 0; k < 600; ++k) {
    const TwoPersonDataset::Item it = ds.get(0, rng);
    ASSERT_EQ(it.motion.shape(), (Shape{197, F}));
    ASSERT_EQ(it.other_motion.shape(), (Shape{197, F}));
    const int64_t frames = it.length - 1;
    EXPECT_EQ(frames % 4, 0);
    lengths.insert(frames);
    captions.insert(it.caption);
    for (int64_t t = it.length; t < 197; ++t) ASSERT_EQ(it.motion.data()[t * F + 5], 0.0f);
  }
  // Uniform in [80, min(196, 150)] then down to a multiple of 4: 80, 84, ..., 148.
  EXPECT_EQ(*lengths.begin(), 80);
  EXPECT_EQ(*lengths.rbegin(), 148);
  EXPECT_EQ(lengths.size(), 18u);
  EXPECT_EQ(captions.size(), 5u);
  EXPECT_TRUE(captions.count("courtyard caption 3"));

  const std::vector<int64_t> idx = {0, 1, 1, 0};
  Generator a(3), b(3), c(4);
  const TwoPersonDataset::Batch x = ds.sample_batch(idx, a), y = ds.sample_batch(idx, b), z = ds.sample_batch(idx, c);
  ASSERT_EQ(x.motion.shape(), (Shape{4, 197, F}));
  ASSERT_EQ(x.mask.shape(), (Shape{4, 197}));
  for (int64_t i = 0; i < 4; ++i) {
    float valid = 0;
    for (int64_t t = 0; t < 197; ++t) valid += x.mask.data()[i * 197 + t];
    EXPECT_EQ(valid, static_cast<float>(x.lengths[i]));
  }
  EXPECT_EQ(x.motion.to_vector(), y.motion.to_vector());
  EXPECT_EQ(x.person_ids, y.person_ids);
  EXPECT_EQ(x.texts, y.texts);
  EXPECT_TRUE(x.motion.to_vector() != z.motion.to_vector() || x.texts != z.texts);
  EXPECT_EQ(ds.epoch_order(5, 0), ds.epoch_order(5, 0));
}

TEST(TwoPersonDataset, ErrorsNameTheFile) {
  TempDir dir;
  write_dataset(dir.path);
  const std::string root = dir.path.string();
  write_sequence(dir.path, "validation", "four", 100, 4, 6);
  expect_error([&] { TwoPersonDataset(root, {"validation"}); },
               {(dir.path / "text" / "validation" / "four_p0.txt").string(), "exactly 5 captions, got 4"});
  fs::remove(dir.path / "text" / "validation" / "four_p0.txt");
  expect_error([&] { TwoPersonDataset(root, {"validation"}); }, {"four_p0.txt", "missing caption file"});
  fs::remove_all(dir.path / "new_joint_vecs" / "validation");

  expect_error([&] { TwoPersonDataset(root, {"validation"}); }, {"validation", "missing split folder"});
  expect_error([&] { TwoPersonDataset(root, {"val"}); }, {"train, validation or test", "'val'"});

  fs::remove(dir.path / "new_joint_vecs" / "train" / "street_p1.npy");
  expect_error([&] { TwoPersonDataset(root, {"train"}); }, {"street_p1.npy", "missing feature file"});
  write_npy((dir.path / "new_joint_vecs" / "train" / "street_p1.npy").string(), Tensor::zeros(Shape{99, F}));
  expect_error([&] { TwoPersonDataset(root, {"train"}); }, {"street_p1.npy", "100 frames", "99"});
  write_npy((dir.path / "new_joint_vecs" / "train" / "street_p1.npy").string(), Tensor::zeros(Shape{100, 250}));
  expect_error([&] { TwoPersonDataset(root, {"train"}); }, {"street_p1.npy", "263", "[100, 250]"});
  write_npy((dir.path / "new_joint_vecs" / "train" / "street_p1.npy").string(), Tensor::zeros(Shape{100, F}));
  write_npy((dir.path / "canon_data" / "train" / "street_p0.npy").string(), Tensor::zeros(Shape{6}));
  expect_error([&] { TwoPersonDataset(root, {"train"}); }, {"canon_data", "street_p0.npy", "9 values", "[6]"});

  TwoPersonOptions text;
  text.mode = TwoPersonMode::text;
  expect_error([&] { TwoPersonDataset(root, {"test"}, text); }, {"lab_p0.txt", "text mode needs captions"});
}

// The procedural two-person corpus (data/synth) in dir: pairs per split, and their mirrors.
void synth_pairs(const TempDir& dir, uint64_t seed, int64_t train, int64_t val, int64_t test) {
  synth::SynthOptions opt;
  opt.seed = seed, opt.two_person = true, opt.out = dir.path.string();
  opt.train_pairs = train, opt.val_pairs = val, opt.test_pairs = test;
  synth::synthesize_corpus(opt);
}

// The reader on the procedural two-person corpus (data/synth): all three splits, both modes.
TEST(TwoPersonDataset, ReadsTheSynthCorpus) {
  TempDir dir;
  synth_pairs(dir, 5, 4, 1, 1);
  for (TwoPersonMode mode : {TwoPersonMode::prefix, TwoPersonMode::text}) {
    TwoPersonOptions o;
    o.mode = mode;
    o.replicas = 2;
    const TwoPersonDataset ds(dir.path.string(), {"train", "validation", "test"}, o);
    EXPECT_EQ(ds.num_sequences() + ds.skipped(), 12);  // 6 pairs and their mirrors
    EXPECT_GT(ds.num_sequences(), 0);
    Generator rng(2);
    for (int64_t i = 0; i < ds.size(); ++i) {
      const TwoPersonDataset::Item it = ds.get(i, rng);
      EXPECT_EQ(it.motion.size(0), mode == TwoPersonMode::prefix ? 81 : 197);
      EXPECT_FALSE(it.caption.empty());  // the corpus annotates every split
    }
  }
}

// Person 0's and person 1's joints (T, 22, 3) of sequence q from frame `from`, decoded and person 1
// placed with the given canon frames.
std::array<Tensor, 2> placed_pair(const TwoPersonDataset& ds, int64_t q, int64_t from, const std::array<Tensor, 2>& canon) {
  std::array<Tensor, 2> j;
  for (int p = 0; p < 2; ++p) {
    const Tensor& m = ds.motion(q, p);
    const Tensor raw = denormalize(m.narrow(0, from, m.size(0) - from).clone(), ds.mean(), ds.std_dev());
    j[static_cast<size_t>(p)] = recover_from_ric(raw);
  }
  j[1] = place_person1(j[1], canon[0], canon[1]);
  return j;
}

// The largest difference over frames and joint pairs between the distances from person 0's joints
// to person 1's in the whole placed sequence (from frame k on) and in the window placed with `canon`.
// Equal distances between all 22 × 22 joint pairs fix the window's placement up to one rigid motion.
double placement_error(const std::array<Tensor, 2>& whole, const std::array<Tensor, 2>& window, int64_t k) {
  double worst = 0;
  auto at = [](const Tensor& j, int64_t t, int64_t a) { return j.data() + (t * kJoints + a) * 3; };
  auto dist = [](const float* a, const float* b) {
    return std::hypot(double(a[0]) - b[0], double(a[1]) - b[1], double(a[2]) - b[2]);
  };
  for (int64_t t = 0; t < window[0].size(0); ++t)
    for (int64_t a = 0; a < kJoints; ++a)
      for (int64_t b = 0; b < kJoints; ++b)
        worst = std::max(worst, std::abs(dist(at(whole[0], k + t, a), at(whole[1], k + t, b)) -
                                         dist(at(window[0], t, a), at(window[1], t, b))));
  return worst;
}

// The procedural corpus with one pair of each family and the mirrors (16 sequences), all in train.
TwoPersonDataset one_pair_per_family(const TempDir& dir) {
  synth_pairs(dir, 3, 8, 0, 0);
  TwoPersonOptions o;
  o.replicas = 1;
  return TwoPersonDataset(dir.path.string(), {"train"}, o);
}

// canon_frames_at on the procedural corpus (every interaction family, mirrors too): a window that
// starts at frame k, decoded and placed with the window's canon frames, is the whole placed
// sequence from k; with the sequence's own frames (the original's) it is not where anyone has moved.
TEST(Canon, WindowFramesPlaceThePairAsTheWholeSequence) {
  TempDir dir;
  const TwoPersonDataset ds = one_pair_per_family(dir);
  ASSERT_EQ(ds.num_sequences(), 16);
  double worst_window = 0, worst_original = 0;
  for (int64_t q = 0; q < ds.num_sequences(); ++q) {
    const std::array<Tensor, 2> own = {ds.canon_frame(q, 0), ds.canon_frame(q, 1)};
    const std::array<Tensor, 2> at0 = ds.canon_frames(q, 0);  // the API's promise (the arithmetic: `still` below)
    for (int p = 0; p < 2; ++p)
      for (int64_t f = 0; f < F; ++f) ASSERT_EQ(at0[static_cast<size_t>(p)].data()[f], own[static_cast<size_t>(p)].data()[f]);
    const std::array<Tensor, 2> whole = placed_pair(ds, q, 0, own);
    for (int64_t k : {int64_t{1}, int64_t{23}, ds.sequence_length(q) - 20}) {
      worst_window = std::max(worst_window, placement_error(whole, placed_pair(ds, q, k, ds.canon_frames(q, k)), k));
      worst_original = std::max(worst_original, placement_error(whole, placed_pair(ds, q, k, own), k));
    }
  }
  // Measured 4e-7 m: the joints are float32, a few metres from the origin. The original's frames
  // are off by 4.4 m (a pair that walks past each other).
  EXPECT_LT(worst_window, 1e-5) << worst_window;
  EXPECT_GT(worst_original, 1.0) << worst_original;
  // The frames of a pair that has not moved are its own frames.
  const RootPose still;
  const std::array<Tensor, 2> same = canon_frames_at(ds.canon_frame(0, 0), ds.canon_frame(0, 1), still, still);
  for (int p = 0; p < 2; ++p)
    for (int64_t f = 0; f < kCanonValues; ++f)
      EXPECT_NEAR(same[static_cast<size_t>(p)].data()[f], ds.canon_frame(0, p).data()[f], 1e-7f);
  expect_error([&] { ds.canon_frames(0, ds.sequence_length(0)); }, {"window start", "got " + std::to_string(ds.sequence_length(0))});
}

// With canon_at_crop every item carries its window's canon frames.
TEST(TwoPersonDataset, CanonAtCropGivesEachItemItsWindowsFrames) {
  TempDir dir;
  synth_pairs(dir, 4, 8, 0, 0);
  for (TwoPersonMode mode : {TwoPersonMode::prefix, TwoPersonMode::text}) {
    TwoPersonOptions o;
    o.mode = mode, o.replicas = 2, o.canon_at_crop = true;
    const TwoPersonDataset ds(dir.path.string(), {"train"}, o);
    Generator rng(5);
    int moved = 0;
    for (int64_t i = 0; i < ds.size(); ++i) {
      const TwoPersonDataset::Item it = ds.get(i, rng);
      const int64_t q = i % ds.num_sequences();
      // The window's offset: where both persons' frames sit in their motions.
      const Tensor &m = ds.motion(q, it.person_id), &n = ds.motion(q, 1 - it.person_id);
      const int64_t frames = it.length - 1;
      int64_t offset = -1;
      for (int64_t k = 0; k + frames <= m.size(0) && offset < 0; ++k)
        if (std::equal(m.data() + k * F, m.data() + (k + frames) * F, it.motion.data() + F) &&
            std::equal(n.data() + k * F, n.data() + (k + frames) * F, it.other_motion.data() + F))
          offset = k;
      ASSERT_GE(offset, 0);
      const std::array<Tensor, 2> want = ds.canon_frames(q, offset);
      for (int64_t f = 0; f < F; ++f) {
        ASSERT_EQ(it.motion.data()[f], want[static_cast<size_t>(it.person_id)].data()[f]);
        ASSERT_EQ(it.other_motion.data()[f], want[static_cast<size_t>(1 - it.person_id)].data()[f]);
      }
      moved += offset > 0;
    }
    EXPECT_GT(moved, ds.size() / 2);
  }
}

// swap_canon_frames on the procedural corpus (every family, mirrors too): the pair in the other
// order, placed with the swapped frames, is the pair moved rigidly (every joint distance between the
// persons kept); swapping twice gives the frames back; a pair facing the same way changes side,
// a pair facing each other does not.
TEST(Canon, SwappedFramesPlaceThePairInTheOtherOrder) {
  TempDir dir;
  const TwoPersonDataset ds = one_pair_per_family(dir);
  ASSERT_EQ(ds.num_sequences(), 16);
  double worst = 0;
  int same_facing = 0, facing = 0;
  for (int64_t q = 0; q < ds.num_sequences(); ++q) {
    const Tensor &c0 = ds.canon_frame(q, 0), &c1 = ds.canon_frame(q, 1);
    const std::array<Tensor, 2> sw = swap_canon_frames(c0, c1);
    std::array<Tensor, 2> orig = placed_pair(ds, q, 0, {c0, c1}), other;
    for (int p = 0; p < 2; ++p) {
      const Tensor& m = ds.motion(q, 1 - p);
      other[static_cast<size_t>(p)] = recover_from_ric(denormalize(m, ds.mean(), ds.std_dev()));
    }
    other[1] = place_person1(other[1], sw[0], sw[1]);
    std::swap(other[0], other[1]);  // back to (person 0, person 1) for the distances
    worst = std::max(worst, placement_error(orig, other, 0));
    const std::array<Tensor, 2> back = swap_canon_frames(sw[0], sw[1]);
    for (int p = 0; p < 2; ++p)
      for (int64_t f = 0; f < F; ++f)
        ASSERT_NEAR(back[static_cast<size_t>(p)].data()[f], (p == 0 ? c0 : c1).data()[f], 1e-7f) << q << " " << f;
    const CanonPose a = decode_canon(c0), b = decode_canon(c1);
    const double cos_yaw = a.rotation[0] * b.rotation[0] + a.rotation[2] * b.rotation[2];  // heading rows' dot
    const double side = side_offset(c0, c1), side_swapped = side_offset(sw[0], sw[1]);
    if (cos_yaw > 0.999) {
      ++same_facing;
      EXPECT_NEAR(side_swapped, -side, 1e-5) << q;
    } else if (cos_yaw < -0.999) {
      ++facing;
      EXPECT_NEAR(side_swapped, side, 1e-5) << q;
    }
  }
  EXPECT_LT(worst, 1e-5) << worst;  // float32 joints a few metres out, as above
  EXPECT_GT(same_facing, 0);
  EXPECT_GT(facing, 0);
  expect_error([&] { swap_canon_frames(Tensor::zeros(Shape{3}), ds.canon_frame(0, 1)); }, {"swap_canon_frames", "at least 4"});
}

// The corpus's pairs face the same way or each other (M = Mᵀ), so the same check at generic angles
// (37° and 110° of yaw, where M ≠ Mᵀ) on random joints: a swap that did not trade the rotations or
// used −M·d for −Mᵀ·d would move the persons apart here.
TEST(Canon, SwappedFramesPlaceThePairAtAnyRelativeYaw) {
  Generator g(8);
  auto joints = [&] {
    Tensor j = Tensor::empty(Shape{3, kJoints, 3});
    g.normal(j.data(), j.numel());
    return j;
  };
  const Tensor p0 = joints(), p1 = joints();
  auto frame = [](double yaw_deg, float x, float z) {
    const double a = yaw_deg * std::numbers::pi / 180.0;
    return encode_canon(Tensor::from_vector(Shape{9}, {static_cast<float>(std::cos(a)), 0, static_cast<float>(std::sin(a)), 0, 1, 0, x, 0, z}));
  };
  const Tensor c0 = frame(37, 0.4f, -1.2f), c1 = frame(110, -0.7f, 0.9f);
  const std::array<Tensor, 2> sw = swap_canon_frames(c0, c1);
  const std::array<Tensor, 2> orig = {p0, place_person1(p1, c0, c1)};
  const std::array<Tensor, 2> other = {place_person1(p0, sw[0], sw[1]), p1};  // (person 0, person 1) again
  EXPECT_LT(placement_error(orig, other, 0), 1e-5);
  // Not a rigid motion of the pair: the persons exchanged without re-expressing the frames.
  const std::array<Tensor, 2> naive = {place_person1(p0, c1, c0), p1};
  EXPECT_GT(placement_error(orig, naive, 0), 0.1);
}

// A chain of three links at generic yaws: the star frames place every person where placing it link by
// link into its predecessor's axes does; one link places person 1 as the link itself.
TEST(Canon, ChainCanonsComposeTheLinks) {
  Generator g(9);
  auto frame = [](double yaw_deg, float x, float z) {
    const double a = yaw_deg * std::numbers::pi / 180.0;
    return encode_canon(Tensor::from_vector(Shape{9}, {static_cast<float>(std::cos(a)), 0, static_cast<float>(std::sin(a)), 0, 1, 0, x, 0, z}));
  };
  const std::vector<std::array<Tensor, 2>> links = {{frame(37, 0.4f, -1.2f), frame(110, -0.7f, 0.9f)},
                                                    {frame(-20, 1.1f, 0.3f), frame(75, 0.2f, -0.5f)},
                                                    {frame(160, -0.3f, 2.0f), frame(10, 0.8f, 0.1f)}};
  const std::vector<Tensor> star = chain_canons(links);
  ASSERT_EQ(star.size(), 4u);
  const CanonPose id = decode_canon(star[0]);
  EXPECT_EQ(id.rotation, (std::array<float, 9>{1, 0, 0, 0, 1, 0, 0, 0, 1}));
  EXPECT_EQ(id.translation, (std::array<float, 3>{0, 0, 0}));
  for (size_t k = 1; k <= links.size(); ++k) {
    Tensor x = Tensor::empty(Shape{3, kJoints, 3});
    g.normal(x.data(), x.numel());
    Tensor nested = x;
    for (size_t j = k; j >= 1; --j) nested = place_person1(nested, links[j - 1][0], links[j - 1][1]);
    const Tensor direct = place_person1(x, star[0], star[k]);
    double err = 0;
    for (int64_t i = 0; i < x.numel(); ++i) err = std::max(err, std::abs(double{direct.data()[i]} - nested.data()[i]));
    EXPECT_LT(err, 1e-5) << "person " << k;  // float rounding of metres-sized coordinates
    // Not the star placement of the link frames themselves (the chain is not a star around person 0).
    if (k > 1) {
      const Tensor star_link = place_person1(x, links[0][0], links[k - 1][1]);
      double off = 0;
      for (int64_t i = 0; i < x.numel(); ++i) off = std::max(off, std::abs(double{star_link.data()[i]} - nested.data()[i]));
      EXPECT_GT(off, 0.1) << "person " << k;
    }
  }
  EXPECT_EQ(chain_canons({}).size(), 1u);
  expect_error([&] { chain_canons({{Tensor::zeros(Shape{2}), frame(0, 0, 0)}}); }, {"chain_canons", "4 values"});
}

// text_from_start: every text item is its sequence's first frames (both persons, with the
// sequence's own canon frames), its length still drawn; without, some items start later.
TEST(TwoPersonDataset, TextFromStartStartsEveryWindowAtTheFirstFrame) {
  TempDir dir;
  synth_pairs(dir, 4, 4, 0, 0);
  for (bool from_start : {true, false}) {
    TwoPersonOptions o;
    o.mode = TwoPersonMode::text, o.replicas = 8, o.text_from_start = from_start, o.canon_at_crop = true;
    const TwoPersonDataset ds(dir.path.string(), {"train"}, o);
    Generator rng(6);
    int64_t later = 0;
    std::set<int64_t> lengths;
    for (int64_t i = 0; i < ds.size(); ++i) {
      const TwoPersonDataset::Item it = ds.get(i, rng);
      const int64_t q = i % ds.num_sequences(), n = it.length - 1;
      lengths.insert(n);
      bool at_start = true;
      for (int k = 0; k < 2; ++k) {
        const Tensor& m = k == 0 ? it.motion : it.other_motion;
        const int p = k == 0 ? it.person_id : 1 - it.person_id;
        at_start = at_start && std::equal(m.data() + F, m.data() + (1 + n) * F, ds.motion(q, p).data()) &&
                   std::equal(m.data(), m.data() + F, ds.canon_frame(q, p).data());
      }
      if (from_start) ASSERT_TRUE(at_start) << i;
      later += !at_start;
    }
    EXPECT_GT(lengths.size(), 1u);  // lengths are still drawn
    if (!from_start) EXPECT_GT(later, ds.size() / 2);
  }
}

// With order_by_side no item's persons could be swapped to put person 1 further to person 0's +x
// side by more than the margin; the side-by-side pairs (one way round in the files, the other in
// the mirrors) are swapped in some items, and an item's frames are its persons' in the new order.
TEST(TwoPersonDataset, OrderBySideOrdersThePairsThatChangeSide) {
  TempDir dir;
  synth_pairs(dir, 4, 8, 0, 0);
  for (TwoPersonMode mode : {TwoPersonMode::prefix, TwoPersonMode::text}) {
    TwoPersonOptions o;
    o.mode = mode, o.replicas = 4, o.order_by_side = true;
    const TwoPersonDataset ds(dir.path.string(), {"train"}, o);
    TwoPersonOptions plain_opt = o;
    plain_opt.order_by_side = false;
    const TwoPersonDataset plain(dir.path.string(), {"train"}, plain_opt);
    Generator rng(5), plain_rng(5);
    int swapped = 0;
    for (int64_t i = 0; i < ds.size(); ++i) {
      const TwoPersonDataset::Item it = ds.get(i, rng), was = plain.get(i, plain_rng);  // the same draws
      const Tensor* c[2] = {it.person_id == 0 ? &it.motion : &it.other_motion,
                            it.person_id == 0 ? &it.other_motion : &it.motion};
      const Tensor c0 = c[0]->narrow(0, 0, 1).reshape(Shape{F}), c1 = c[1]->narrow(0, 0, 1).reshape(Shape{F});
      const std::array<Tensor, 2> sw = swap_canon_frames(c0, c1);
      EXPECT_LE(side_offset(sw[0], sw[1]), side_offset(c0, c1) + kSideMargin) << i;
      ASSERT_EQ(it.person_id, was.person_id);
      const bool same = std::equal(it.motion.data() + F, it.motion.data() + it.motion.numel(), was.motion.data() + F);
      if (!same) {  // swapped: the current person's frames are the other person's of the plain item
        ++swapped;
        // and the canon frames are the plain item's (in person order) swapped
        const Tensor* plain_c[2] = {was.person_id == 0 ? &was.motion : &was.other_motion,
                                    was.person_id == 0 ? &was.other_motion : &was.motion};
        const std::array<Tensor, 2> want = swap_canon_frames(plain_c[0]->narrow(0, 0, 1).reshape(Shape{F}),
                                                             plain_c[1]->narrow(0, 0, 1).reshape(Shape{F}));
        ASSERT_TRUE(std::equal(c0.data(), c0.data() + F, want[0].data()));
        ASSERT_TRUE(std::equal(c1.data(), c1.data() + F, want[1].data()));
        ASSERT_TRUE(std::equal(it.motion.data() + F, it.motion.data() + it.motion.numel(), was.other_motion.data() + F));
        ASSERT_TRUE(std::equal(it.other_motion.data() + F, it.other_motion.data() + it.other_motion.numel(), was.motion.data() + F));
      }
    }
    EXPECT_GT(swapped, 0);
    EXPECT_LT(swapped, ds.size() / 2);  // only the pairs side by side (and passing, where it decides)
  }
}

}  // namespace
}  // namespace pm::data
