// DoubleTake with a tiny prior trained for a few steps: the handshake cross-fade and the soft masks
// against the spec's numbers, the stitched layout (length, segments, frame kinds), that the second
// take changes only the blend frames, chunk- and thread-invariance to the bit, and the prompt-file
// formats with their errors; the heading anchors on a motion that turns, and in the takes.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "data/motion_repr.h"
#include "data/quaternion.h"
#include "data/synth/families.h"
#include "infer/double_take.h"
#include "infer/generate.h"
#include "support/expect.h"
#include "support/tiny_prior.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/ops/matmul.h"
#include "tensor/parallel.h"

namespace pm {
namespace {

namespace fs = std::filesystem;
using infer::DoubleTakeOptions;
using infer::Interval;


// The rotation features of n normalised rows as if each frame faced +Z (data::shift_heading by its
// own heading, counted from the rows' first frame): what the heading anchors must preserve.
std::vector<float> heading_free(const float* rows, int64_t n, const Tensor& mean, const Tensor& std) {
  std::vector<float> d(static_cast<size_t>(n * 263));
  for (int64_t k = 0; k < n * 263; ++k) d[static_cast<size_t>(k)] = rows[k] * std.data()[k % 263] + mean.data()[k % 263];
  const std::vector<double> theta = data::facing_angles(d.data(), n);
  for (int64_t t = 0; t < n; ++t) data::shift_heading(d.data() + t * 263, 1, &theta[static_cast<size_t>(t)], theta[static_cast<size_t>(t)]);
  std::vector<float> rot;
  for (int64_t t = 0; t < n; ++t) rot.insert(rot.end(), d.begin() + t * 263 + 67, d.begin() + t * 263 + 193);
  return rot;
}

float max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  float m = 0;
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

// A body holding one pose (an idle clip's first frame) that turns in place by 1.5 rad over frames
// [10, 50) and then stands: (T, 22, 3).
Tensor turning_in_place(int64_t T) {
  const Tensor pose = data::synth::generate_family_clip("idle", 3, 0).joints;
  Tensor out = Tensor::empty(Shape{T, 22, 3});
  const float* p = pose.data();
  for (int64_t t = 0; t < T; ++t) {
    const data::Quat q = data::quat_about_y(1.5 * std::clamp((static_cast<double>(t) - 10) / 40, 0.0, 1.0));
    for (int j = 0; j < 22; ++j) {
      const data::Vec3 v = data::qrot(q, data::Vec3{p[3 * j] - p[0], p[3 * j + 1], p[3 * j + 2] - p[2]});
      for (int c = 0; c < 3; ++c) out.data()[(t * 22 + j) * 3 + c] = static_cast<float>(v[c]);
    }
  }
  return out;
}

// "a person walks" for 80 frames, sampled plainly with o's steps, seed and guidance.
std::vector<float> plain_sample(const nn::Mdm& model, const DoubleTakeOptions& o) {
  infer::GenerateOptions g;
  g.texts = {"a person walks"};
  g.frames = {80};
  g.steps = o.steps;
  g.seed = o.seed;
  g.guidance = o.guidance;
  return infer::generate(model, g).features.to_vector();
}

class DoubleTake : public testing::TinyPriorSuite {
 protected:
  static DoubleTakeOptions options() {
    DoubleTakeOptions o;
    o.steps = 10;  // skip 100 of 1000 becomes 1 of 10
    o.seed = 5;
    return o;
  }
  static std::vector<Interval> intervals() {
    return {{"a person walks", 90}, {"someone jumps around", 40}, {"a person waves", 100}, {"a person runs", 75}};
  }
};

TEST_F(DoubleTake, HandshakeCrossFadeIsTheCodesLinearRamp) {
  // Two rows of 6 frames, 1 feature: row 0 all 10, row 1 all 20, lengths 5 and 6, h = 4.
  Tensor x = Tensor::zeros(Shape{2, 6, 1});
  for (int t = 0; t < 6; ++t) x.data()[t] = 10, x.data()[6 + t] = 20;
  infer::blend_handshakes(x, {5, 6}, 4);
  // τ_j = (1 − j/4)·10 + (j/4)·20 over row 0's frames [1, 5) and row 1's [0, 4).
  const float tau[4] = {10, 12.5f, 15, 17.5f};
  for (int j = 0; j < 4; ++j) {
    EXPECT_FLOAT_EQ(x.data()[1 + j], tau[j]);
    EXPECT_FLOAT_EQ(x.data()[6 + j], tau[j]);
  }
  EXPECT_FLOAT_EQ(x.data()[0], 10);      // before the handshake: untouched
  EXPECT_FLOAT_EQ(x.data()[5], 10);      // past row 0's length: untouched
  EXPECT_FLOAT_EQ(x.data()[6 + 4], 20);  // after the handshake: untouched
}

TEST_F(DoubleTake, AnchoredCrossFadeOfAContinuationChangesNothing) {
  // Interval 0 turns in place by 1.5 rad and stands; interval 1 is the same motion from interval
  // 0's last 20 frames on, as a clip of its own (facing +Z at its frame 0). Its handshake frames are
  // the same poses, so the anchored cross-fade (clean rows, signal 1) must leave both copies as they
  // are; the original's, which blends rotations measured in the two headings, moves them by > 0.5.
  const Tensor joints = turning_in_place(200);
  const Tensor a = data::joints_to_features(joints);  // 199 rows; the handshake is rows [179, 199)
  const Tensor b = data::joints_to_features(joints.narrow(0, 179, 21).clone());  // 20 rows
  Tensor x = Tensor::zeros(Shape{2, 199, 263});
  std::memcpy(x.data(), a.data(), a.numel() * sizeof(float));
  std::memcpy(x.data() + 199 * 263, b.data(), b.numel() * sizeof(float));
  const Tensor mean = Tensor::zeros(Shape{263}), std = Tensor::ones(Shape{263});
  Tensor anchored = x.clone(), raw = x.clone();
  infer::blend_handshakes_anchored(anchored, x, 1.0, {199, 20}, 20, mean, std);
  infer::blend_handshakes(raw, {199, 20}, 20);
  auto diff = [&](const Tensor& y, int64_t row, int64_t from) {
    float m = 0;
    for (int64_t k = 0; k < 20 * 263; ++k) {
      const int64_t at = (row * 199 + from) * 263 + k;
      m = std::max(m, std::abs(y.data()[at] - x.data()[at]));
    }
    return m;
  };
  // float32 features through double rotations and back: 1e-4 (as the representation's own tests).
  EXPECT_LT(diff(anchored, 0, 179), 1e-4f);
  EXPECT_LT(diff(anchored, 1, 0), 1e-4f);
  EXPECT_GT(diff(raw, 1, 0), 0.5f);
}

TEST_F(DoubleTake, AnchorsTurnTheSignalAndCrossFadeTheNoiseAsTheOriginal) {
  // Rows x = x̂0 + n: the noise n is cross-faded exactly as the original does, the turn is added
  // scaled by the signal coefficient, and with signal 0 the result is the original's, to the bit.
  const Tensor joints = turning_in_place(200);
  const Tensor a = data::joints_to_features(joints), b = data::joints_to_features(joints.narrow(0, 100, 100).clone());
  Tensor x0 = Tensor::zeros(Shape{2, 199, 263});
  std::memcpy(x0.data(), a.data(), a.numel() * sizeof(float));
  std::memcpy(x0.data() + 199 * 263, b.data(), b.numel() * sizeof(float));
  const auto [mean, std] = infer::model_normalization(*model_);
  x0 = data::normalize(x0, mean, std);
  Generator gen(4);
  const Tensor noise = Tensor::randn(x0.shape(), gen);
  Tensor noisy = x0.clone();
  for (int64_t k = 0; k < x0.numel(); ++k) noisy.data()[k] += noise.data()[k];
  Tensor clean = x0.clone(), with_noise = noisy.clone(), unturned = noisy.clone(), raw = noisy.clone();
  const std::vector<int64_t> len = {150, 99};
  infer::blend_handshakes_anchored(clean, x0, 1.0, len, 20, mean, std);
  infer::blend_handshakes_anchored(with_noise, x0, 1.0, len, 20, mean, std);
  infer::blend_handshakes_anchored(unturned, x0, 0.0, len, 20, mean, std);
  infer::blend_handshakes(raw, len, 20);
  EXPECT_EQ(unturned.to_vector(), raw.to_vector());
  Tensor noise_faded = noise.clone();
  infer::blend_handshakes(noise_faded, len, 20);
  for (int64_t k = 0; k < x0.numel(); ++k)
    ASSERT_NEAR(with_noise.data()[k] - clean.data()[k], noise_faded.data()[k], 1e-4f) << k;
  // And the turn really happened: interval 0 had turned 1.5 rad by frame 130.
  float moved = 0;
  for (int64_t k = 0; k < 20 * 263; ++k) moved = std::max(moved, std::abs(clean.data()[199 * 263 + k] - raw.data()[199 * 263 + k] + noise_faded.data()[199 * 263 + k]));
  EXPECT_GT(moved, 0.5f);
}

TEST_F(DoubleTake, SoftMasksFollowTheCodeAndThePaper) {
  DoubleTakeOptions o;
  o.handshake = 20, o.blend = 10;
  const std::vector<float> code = infer::second_take_mask(120, 50, o);
  for (int k = 0; k < 10; ++k) {
    EXPECT_NEAR(code[40 + k], 0.85 - 0.085 * k, 1e-6) << k;  // arange(0.85, 0, -0.085)
    EXPECT_NEAR(code[70 + k], 0.085 * k, 1e-6) << k;         // arange(0, 0.85, 0.085)
  }
  for (int f = 50; f < 70; ++f) EXPECT_EQ(code[f], 1.0f);  // the handshake is kept hard
  EXPECT_EQ(code[39], 1.0f);
  EXPECT_EQ(code[80], 1.0f);
  o.mask = infer::SoftMask::kPaper;
  const std::vector<float> paper = infer::second_take_mask(120, 50, o);
  for (int f = 50; f < 70; ++f) EXPECT_EQ(paper[f], 0.0f);  // M_soft on the handshake
  EXPECT_NEAR(paper[40], 0.85 - 0.85 / 11, 1e-6);         // falling from M_hard ...
  EXPECT_NEAR(paper[49], 0.85 - 0.85 * 10 / 11, 1e-6);    // ... towards M_soft
  EXPECT_NEAR(paper[79], paper[40], 1e-6);                 // symmetric on the far side
  EXPECT_EQ(paper[39], 1.0f);
  o.blend = 1;  // the code skips the ramps for b < 2
  o.mask = infer::SoftMask::kCode;
  for (float v : infer::second_take_mask(120, 50, o)) EXPECT_EQ(v, 1.0f);
}

TEST_F(DoubleTake, StitchesIntervalsWithSegmentsAndFrameKinds) {
  const DoubleTakeOptions o = options();
  int64_t last = 0, total = 0;
  DoubleTakeOptions p = o;
  p.progress = [&](int64_t done, int64_t t, const std::string&) {
    EXPECT_GE(done, last);
    last = done, total = t;
  };
  const data::MotionFile mf = infer::double_take(*model_, intervals(), p);
  // Lengths clamp up to 2h + 2b + 10 = 70: 90, 70, 100, 75; 335 − 3·20 frames.
  EXPECT_EQ(infer::double_take_lengths(intervals(), o, 196), (std::vector<int64_t>{90, 70, 100, 75}));
  EXPECT_EQ(mf.joints.shape(), (Shape{1, 275, 22, 3}));
  EXPECT_EQ(mf.lengths, (std::vector<int64_t>{275}));
  EXPECT_EQ(mf.texts.size(), 4u);
  EXPECT_EQ(total, 10 + 9);  // the first take, then the second from step 8 of 10
  EXPECT_EQ(last, total);
  ASSERT_EQ(mf.segment.size(), 275u);
  // Interval 0 owns [0, 90) (its trailing handshake included), 1 owns [90, 140), 2 [140, 220), 3 the rest.
  EXPECT_EQ(mf.segment[89], 0);
  EXPECT_EQ(mf.segment[90], 1);
  EXPECT_EQ(mf.segment[139], 1);
  EXPECT_EQ(mf.segment[140], 2);
  EXPECT_EQ(mf.segment[274], 3);
  int64_t hs = 0, blends = 0;
  for (int64_t k : mf.frame_kind) hs += k == data::kFrameHandshake, blends += k == data::kFrameBlend;
  EXPECT_EQ(hs, 3 * 20);
  EXPECT_EQ(blends, 3 * 2 * 10);
  EXPECT_EQ(mf.frame_kind[70], data::kFrameHandshake);  // [70, 90): the first handshake
  EXPECT_EQ(mf.frame_kind[69], data::kFrameBlend);
  EXPECT_EQ(mf.frame_kind[90], data::kFrameBlend);
  EXPECT_EQ(mf.frame_kind[100], data::kFrameInterval);
  data::validate_motion_file(mf);
}

class DoubleTakeModes : public DoubleTake, public ::testing::WithParamInterface<bool> {};

TEST_P(DoubleTakeModes, TheSecondTakeChangesOnlyTheBlendFrames) {
  DoubleTakeOptions o = options();
  o.anchor_heading = GetParam();
  const data::MotionFile full = infer::double_take(*model_, intervals(), o);
  o.second_take = false;
  const data::MotionFile first = infer::double_take(*model_, intervals(), o);
  int64_t blends = 0;
  for (int64_t k : first.frame_kind) blends += k == data::kFrameBlend;
  EXPECT_EQ(blends, 0);
  // Mask 1 keeps the first take's x̂0, and the last step returns x̂0 itself, so every frame but the
  // blends (mask < 1) comes out as the first take made it (up to the float rounding of coef1_0).
  // With heading anchors the rotations are compared with each frame turned to face +Z: the
  // stitched ones are in interval 0's heading, which the re-generated blends change for every
  // later interval (as they move its joints), and they went through the turns into and out of the
  // second take's rows (float32 rounding: 1e-4).
  const int64_t F = 263;
  const Tensor zero = Tensor::zeros(Shape{F}), one = Tensor::ones(Shape{F});
  const std::vector<float> rot_full = heading_free(full.features.data(), 275, zero, one);
  const std::vector<float> rot_first = heading_free(first.features.data(), 275, zero, one);
  double changed_blend = 0;
  for (int64_t f = 0; f < 275; ++f)
    for (int64_t c = 0; c < F; ++c) {
      const bool rot = o.anchor_heading && c >= 67 && c < 193;
      const float a = rot ? rot_full[f * 126 + c - 67] : full.features.data()[f * F + c];
      const float b = rot ? rot_first[f * 126 + c - 67] : first.features.data()[f * F + c];
      if (full.frame_kind[f] == data::kFrameBlend) changed_blend += std::abs(a - b);
      else ASSERT_NEAR(a, b, (rot ? 1e-4 : 1e-5) * (1 + std::abs(b))) << "frame " << f << " feature " << c;
    }
  EXPECT_GT(changed_blend, 1.0);  // and the blends were re-generated
}

INSTANTIATE_TEST_SUITE_P(OriginalAndAnchored, DoubleTakeModes, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& p) { return p.param ? "anchored" : "original"; });

// In fp32 and, where the CPU has it, on the bf16 inference path (the samplers' default there):
// its rows are independent and its sums whole-K, so chunking and threads keep the bits too.
TEST_F(DoubleTake, ChunksAndThreadsGiveTheSameBits) {
  std::vector<Precision> precisions = {Precision::kFp32};
  if (kernels::bf16_supported()) precisions.push_back(Precision::kBf16);
  std::vector<std::vector<float>> refs;
  for (Precision precision : precisions) {
    set_inference_precision(precision);
    DoubleTakeOptions o = options();
    o.max_rows = 0;  // all rows in one forward
    const std::vector<float> ref = infer::double_take(*model_, intervals(), o).features.to_vector();
    for (int64_t rows : {1, 2, 3, 5}) {
      o.max_rows = rows;
      EXPECT_EQ(infer::double_take(*model_, intervals(), o).features.to_vector(), ref)
          << precision_name(precision) << " max_rows " << rows;
    }
    const int threads = num_threads();
    set_num_threads(1);
    o.max_rows = 0;
    const std::vector<float> one = infer::double_take(*model_, intervals(), o).features.to_vector();
    set_num_threads(threads);
    EXPECT_EQ(one, ref) << precision_name(precision);
    refs.push_back(ref);
  }
  set_inference_precision(Precision::kFp32);
  if (refs.size() == 2) {
    EXPECT_NE(refs[0], refs[1]) << "bf16 really ran";
  }
  // The heading anchors work row by row too.
  DoubleTakeOptions o = options();
  o.anchor_heading = true;
  o.max_rows = 0;
  const std::vector<float> ref = infer::double_take(*model_, intervals(), o).features.to_vector();
  EXPECT_NE(ref, refs[0]);
  o.max_rows = 3;
  EXPECT_EQ(infer::double_take(*model_, intervals(), o).features.to_vector(), ref);
  const int threads = num_threads();
  set_num_threads(1);
  o.max_rows = 0;
  EXPECT_EQ(infer::double_take(*model_, intervals(), o).features.to_vector(), ref);
  set_num_threads(threads);
}

TEST_F(DoubleTake, TheTwoCopiesOfEachHandshakeAreIdenticalAfterTheFirstTake) {
  DoubleTakeOptions o = options();
  Tensor rows;
  o.first_take_rows = &rows;
  const auto iv = intervals();
  infer::double_take(*model_, iv, o);
  const std::vector<int64_t> len = infer::double_take_lengths(iv, o, 196);
  ASSERT_EQ(rows.shape(), (Shape{4, 100, 263}));
  // The original's cross-fade makes them identical to the bit.
  for (int64_t i = 1; i < 4; ++i)
    for (int64_t j = 0; j < 20; ++j)
      for (int64_t f = 0; f < 263; ++f)
        ASSERT_EQ(rows.data()[((i - 1) * 100 + len[i - 1] - 20 + j) * 263 + f], rows.data()[(i * 100 + j) * 263 + f])
            << "transition " << i << " frame " << j;
  // With heading anchors every feature but the rotations to the bit; the rotations are the same
  // poses in the two intervals' headings (equal once each frame is turned to face +Z; float32
  // rounding through the turns: 1e-4).
  const auto [mean, std] = infer::model_normalization(*model_);
  o.anchor_heading = true;
  infer::double_take(*model_, iv, o);
  for (int64_t i = 1; i < 4; ++i) {
    for (int64_t j = 0; j < 20; ++j)
      for (int64_t f = 0; f < 263; ++f) {
        if (f < 67 || f >= 193) {
          ASSERT_EQ(rows.data()[((i - 1) * 100 + len[i - 1] - 20 + j) * 263 + f], rows.data()[(i * 100 + j) * 263 + f])
              << "transition " << i << " frame " << j;
        }
      }
    const std::vector<float> prev = heading_free(rows.data() + (i - 1) * 100 * 263, len[i - 1], mean, std);
    const std::vector<float> cur = heading_free(rows.data() + i * 100 * 263, 20, mean, std);
    EXPECT_LT(max_abs_diff(std::vector<float>(prev.end() - 20 * 126, prev.end()), cur), 1e-4f) << "transition " << i;
  }
  o.anchor_heading = false;
  // Without the blending (--second-take-only) they differ.
  o.first_take = false;
  infer::double_take(*model_, iv, o);
  EXPECT_NE(rows.data()[(len[0] - 20) * 263], rows.data()[100 * 263]);
}

TEST_F(DoubleTake, OneIntervalEqualsPlainSamplingAndTwoIntervalsWork) {
  const DoubleTakeOptions o = options();
  const data::MotionFile one = infer::double_take(*model_, {{"a person walks", 80}}, o);
  EXPECT_EQ(one.num_frames(), 80);
  EXPECT_EQ(plain_sample(*model_, o), one.features.to_vector());
  const data::MotionFile two = infer::double_take(*model_, {{"a person walks", 80}, {"a person runs", 70}}, o);
  EXPECT_EQ(two.num_frames(), 80 + 70 - 20);
  EXPECT_EQ(two.segment.back(), 1);
}

// A trans_emb model (DoubleTake's BABEL model) is told where the handshakes are in the first take.
TEST_F(DoubleTake, ATransitionEmbeddingModelSeesTheHandshakesFlagged) {
  const Tensor flags = infer::first_take_transition_flags({90, 70, 100, 75}, 20, 100);
  ASSERT_EQ(flags.shape(), (Shape{4, 100}));
  const std::vector<std::vector<std::pair<int, int>>> want = {{{70, 90}}, {{0, 20}, {50, 70}}, {{0, 20}, {80, 100}}, {{0, 20}}};
  for (int i = 0; i < 4; ++i)
    for (int f = 0; f < 100; ++f) {
      bool in = false;
      for (const auto& [a, b] : want[static_cast<size_t>(i)]) in = in || (f >= a && f < b);
      ASSERT_EQ(flags.data()[i * 100 + f], in ? 1.0f : 0.0f) << "interval " << i << " frame " << f;
    }
  testing::expect_error([] { infer::first_take_transition_flags({30, 90}, 20, 100); }, {"interval 0 has 30 frames"});

  const DoubleTakeOptions o = options();
  Generator init(8);
  auto flagged = nn::with_transition_embedding(*model_, init);
  flagged->eval();
  // Its new input columns are zero: the flags reach it and change nothing (but rounding: the input
  // products sum over 267 features instead of 263, in other blocks; 1e-4 against values of order 1).
  const std::vector<float> plain = infer::double_take(*model_, intervals(), o).features.to_vector();
  EXPECT_LT(max_abs_diff(infer::double_take(*flagged, intervals(), o).features.to_vector(), plain), 1e-4f);
  for (auto& [k, p] : flagged->named_parameters())
    if (k == "input_process.poseEmbedding.weight")
      for (int64_t r = 0; r < p.size(0); ++r)
        for (int64_t j = 263; j < 267; ++j) p.data()[r * 267 + j] = 0.5f * static_cast<float>((r * 7 + j) % 5 - 2);
  DoubleTakeOptions all = o;
  all.max_rows = 0;
  const std::vector<float> ref = infer::double_take(*flagged, intervals(), all).features.to_vector();
  EXPECT_GT(max_abs_diff(ref, plain), 1e-2f);
  for (int64_t rows : {1, 3}) {  // each chunk gets its rows' flags
    all.max_rows = rows;
    EXPECT_EQ(infer::double_take(*flagged, intervals(), all).features.to_vector(), ref) << "max_rows " << rows;
  }
  // One interval has no handshake: plain sampling, which flags nothing.
  EXPECT_EQ(plain_sample(*flagged, o), infer::double_take(*flagged, {{"a person walks", 80}}, o).features.to_vector());
}

TEST_F(DoubleTake, BadRequests) {
  const DoubleTakeOptions o = options();
  testing::expect_error([&] { infer::double_take(*model_, {}, o); }, {"at least one interval"});
  testing::expect_error([&] { infer::double_take(*model_, {{"a person walks", 80}, {"  ", 80}}, o); },
                        {"interval 2 has an empty prompt"});
  testing::expect_error([&] { infer::double_take(*model_, {{"a person walks", 500}}, o); },
                        {"interval 1", "500 frames", "[1, 196]"});
  DoubleTakeOptions big = o;
  big.handshake = 90;
  testing::expect_error([&] { infer::double_take(*model_, {{"a person walks", 80}}, big); }, {"at least 210 frames"});
}

TEST_F(DoubleTake, PromptFilesInTheOriginalsFormats) {
  const std::string txt = (dir_ / "p.txt").string(), csv = (dir_ / "p.csv").string();
  std::ofstream(txt) << "a person walks\n  someone jumps  \n\n";
  const auto a = infer::read_prompt_file(txt);
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a[1].text, "someone jumps");
  EXPECT_EQ(a[1].frames, 150);
  std::ofstream(csv) << "text,length\n\"a person walks, then stops\",120\nsomeone jumps ,80\r\n\"say \"\"hi\"\"\" , 90\n";
  const auto b = infer::read_prompt_file(csv);
  ASSERT_EQ(b.size(), 3u);
  EXPECT_EQ(b[0].text, "a person walks, then stops");
  EXPECT_EQ(b[0].frames, 120);
  EXPECT_EQ(b[1].text, "someone jumps");
  EXPECT_EQ(b[2].text, "say \"hi\"");
  EXPECT_EQ(b[2].frames, 90);

  auto bad = [&](const std::string& name, const std::string& body, std::initializer_list<std::string> parts) {
    const std::string p = (dir_ / name).string();
    std::ofstream(p) << body;
    testing::expect_error([&] { infer::read_prompt_file(p); }, parts);
  };
  bad("e1.txt", "walk\n\nrun\n", {"e1.txt:2", "empty line"});
  bad("e2.csv", "prompt,frames\nwalk,80\n", {"e2.csv:1", "header 'text,length'"});
  bad("e3.csv", "text,length\nwalk,80\nrun,eighty\n", {"e3.csv:3", "positive whole number", "'eighty'"});
  bad("e4.csv", "text,length\nwalk,80,3\n", {"e4.csv:2", "expected 2 fields"});
  bad("e5.csv", "text,length\n\"walk,80\n", {"e5.csv:2", "not closed"});
  bad("e6.csv", "text,length\n,80\n", {"e6.csv:2", "text is empty"});
  bad("e7.csv", "text,length\nwalk,-5\n", {"e7.csv:2", "'-5'"});
  bad("e9.csv", "text,length\nsay \"hi\",80\n", {"e9.csv:2", "a quote inside an unquoted field"});
  bad("e8.json", "[]", {"expected a .txt"});
  testing::expect_error([&] { infer::read_prompt_file((dir_ / "none.txt").string()); }, {"cannot be read"});
}

}  // namespace
}  // namespace pm
