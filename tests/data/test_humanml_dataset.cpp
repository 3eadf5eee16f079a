// The HumanML3D reader on a tiny dataset folder written by the test: the caption parser, the
// length filter, sub-clips, the 2/3–1/3 crop rule, normalisation and padding, masks, seeded
// reproducibility, and errors that name the file.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include "data/humanml_dataset.h"
#include "data/npy.h"
#include "data/synth/corpus.h"
#include "data/skeleton.h"
#include "tensor/ops.h"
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

// Raw feature value of frame t, feature f: the frame index can be read back from feature 0.
float raw_value(int64_t t, int64_t f) { return static_cast<float>(t * 1000 + f); }
float mean_of(int64_t f) { return 0.5f + 0.01f * static_cast<float>(f); }
float std_of(int64_t f) { return 2.0f + 0.001f * static_cast<float>(f); }

void write_clip(const fs::path& root, const std::string& id, int64_t T, int64_t features = F) {
  Tensor m = Tensor::empty(Shape{T, features});
  for (int64_t t = 0; t < T; ++t)
    for (int64_t f = 0; f < features; ++f) m.data()[t * features + f] = raw_value(t, f);
  fs::create_directories(root / "new_joint_vecs");
  write_npy((root / "new_joint_vecs" / (id + ".npy")).string(), m);
}

void write_stats(const fs::path& root) {
  Tensor mean = Tensor::empty(Shape{F}), std = Tensor::empty(Shape{F});
  for (int64_t f = 0; f < F; ++f) mean.data()[f] = mean_of(f), std.data()[f] = std_of(f);
  write_npy((root / "Mean.npy").string(), mean);
  write_npy((root / "Std.npy").string(), std);
}

// Clips: 000001 (120 frames; two whole-clip captions, one of them NaN#NaN, two sub-clips and one
// too short), 000002 (43), 000003 (30, filtered, no caption file), 000004 (200, filtered),
// M000001 (199, the longest kept). Items sorted by length: 43, 60, 70, 120, 199.
void write_dataset(const fs::path& root) {
  write_stats(root);
  write_clip(root, "000001", 120);
  write_clip(root, "000002", 43);
  write_clip(root, "000003", 30);
  write_clip(root, "000004", 200);
  write_clip(root, "M000001", 199);
  write_text(root / "texts" / "000001.txt",
             "a man walks forward#a/DET man/NOUN walk/VERB forward/ADV#0.0#0.0\n"
             "he turns around#he/PRON turn/VERB around/ADV#1.0#4.5\n"
             "he waves#he/PRON wave/VERB#2.0#5.0\n"
             "too short#too/ADV short/ADJ#0.0#1.0\n"
             "a person walks#a/DET person/NOUN walk/VERB#nan#nan\n");
  write_text(root / "texts" / "000002.txt", "someone jumps#someone/PRON jump/VERB#0.0#0.0\n\n");
  write_text(root / "texts" / "000004.txt", "never read#never/ADV#0.0#0.0\n");
  write_text(root / "texts" / "M000001.txt", "a man walks#a/DET man/NOUN walk/VERB#0.0#0.0\n");
  write_text(root / "train.txt", "000001\n000002\n000003\n000004\nM000001\n");
}

// The original frame index of normalised frame k of an item (from feature 0).
int64_t source_frame(const Tensor& motion, int64_t k) {
  const float z = motion.data()[k * F];
  return std::lround((z * std_of(0) + mean_of(0)) / 1000.0f);
}

TEST(HumanMLText, ParsesFieldsTokensAndTimes) {
  const TextLine t = parse_text_line("  a man walks#a/DET man/NOUN walk/VERB#1.5#4.25 \r", "f.txt:1");
  EXPECT_EQ(t.caption, "a man walks");
  EXPECT_EQ(t.tokens, (std::vector<std::string>{"a/DET", "man/NOUN", "walk/VERB"}));
  EXPECT_EQ(t.start, 1.5);
  EXPECT_EQ(t.end, 4.25);
  EXPECT_FALSE(t.whole_clip());
  EXPECT_TRUE(parse_text_line("x#x/X#0.0#0.0", "f").whole_clip());
  EXPECT_TRUE(parse_text_line("x#x/X#nan#NaN", "f").whole_clip());
  EXPECT_TRUE(parse_text_line("x#x/X# 0 #-0.0#extra#fields", "f").whole_clip());
  EXPECT_TRUE(std::isinf(parse_text_line("x#x#inf#1e400", "f").end));
  EXPECT_EQ(parse_text_line("x#a  b#+.5#2.", "f").tokens, (std::vector<std::string>{"a", "", "b"}));
}

TEST(HumanMLText, MalformedLinesNameTheFile) {
  expect_error([] { parse_text_line("a man walks#a/DET#0.0", "texts/x.txt:3"); }, {"texts/x.txt:3", "3 fields"});
  expect_error([] { parse_text_line("a#b#zero#1.0", "texts/x.txt:1"); }, {"texts/x.txt:1", "start", "'zero'"});
  expect_error([] { parse_text_line("a#b#0#nan(1)", "t"); }, {"end"});
  expect_error([] { parse_text_line("a#b#0x10#1", "t"); }, {"start"});
  expect_error([] { parse_text_file("\n  \n", "texts/e.txt"); }, {"texts/e.txt", "empty caption file"});
  expect_error([] { parse_text_file("a#b#0#0\nbroken\n", "texts/b.txt"); }, {"texts/b.txt:2", "malformed caption line"});
}

TEST(HumanMLText, TransitionFramesInAFifthField) {
  const TextLine t = parse_text_line("a man jogs#a/DET man/NOUN jog/VERB#0.0#0.0#transition=0:25 110:130 ", "f");
  EXPECT_EQ(t.transition, (std::vector<std::pair<int64_t, int64_t>>{{0, 25}, {110, 130}}));
  EXPECT_TRUE(t.whole_clip());
  EXPECT_TRUE(parse_text_line("x#x/X#0.0#0.0#transition=", "f").transition.empty());
  EXPECT_TRUE(parse_text_line("x#x/X#0.0#0.0#extra", "f").transition.empty());  // not ours: ignored
  expect_error([] { parse_text_line("x#x#0#0#transition=5:5", "texts/y.txt:2"); }, {"texts/y.txt:2", "from:to", "'5:5'"});
  expect_error([] { parse_text_line("x#x#0#0#transition=3-9", "t"); }, {"0 <= from < to", "'3-9'"});
  expect_error([] { parse_text_line("x#x#0#0#transition=-1:4", "t"); }, {"'-1:4'"});
  expect_error([] { parse_text_line("x#x#0#0#transition=1:4x", "t"); }, {"'1:4x'"});
}

// An item's flags are its caption's transition frames that its crop holds, in the crop's frames.
TEST(HumanMLDataset, TransitionFlagsFollowTheCrop) {
  TempDir dir;
  write_stats(dir.path);
  write_clip(dir.path, "000001", 100);
  write_text(dir.path / "texts" / "000001.txt",
             "a man jogs#a/DET man/NOUN jog/VERB#1.005#4.505#transition=70:95\n"
             "a man waves#a/DET man/NOUN wave/VERB#0.0#0.0#transition=0:12 88:100\n");
  write_text(dir.path / "train.txt", "000001\n");
  const HumanMLDataset ds(dir.path.string(), "train");
  ASSERT_EQ(ds.size(), 2);  // the sub-clip [20, 90) and the whole clip
  Generator rng(4);
  for (int64_t i = 0; i < 2; ++i)
    for (int k = 0; k < 40; ++k) {
      const HumanMLDataset::Item it = ds.get(i, rng);
      const bool sub = ds.length(i) == 70;
      ASSERT_EQ(it.transition.numel(), 196);
      for (int64_t f = 0; f < 196; ++f) {
        const int64_t src = f < it.length ? source_frame(it.motion, f) : -1;
        const bool want = f < it.length && (sub ? src >= 70 && src < 95 : src < 12 || src >= 88);
        ASSERT_EQ(it.transition.data()[f], want ? 1.0f : 0.0f) << i << " frame " << f << " (clip frame " << src << ")";
      }
    }
  const std::vector<int64_t> both = {0, 1};
  const HumanMLDataset::Batch b = ds.sample_batch(both, rng);
  ASSERT_EQ(b.transition.shape(), (Shape{2, 196}));
  EXPECT_GT(sum(b.transition).item(), 0.0f);
}

TEST(HumanMLText, TokenPadding) {
  int64_t n = 0;
  const auto p = pad_tokens({"a/DET", "man/NOUN", "walk/VERB"}, 20, &n);
  ASSERT_EQ(p.size(), 22u);
  EXPECT_EQ(n, 5);
  EXPECT_EQ(p[0], "sos/OTHER");
  EXPECT_EQ(p[4], "eos/OTHER");
  EXPECT_EQ(p[21], "unk/OTHER");
  const auto q = pad_tokens(std::vector<std::string>(25, "w/X"), 20, &n);
  EXPECT_EQ(q.size(), 22u);
  EXPECT_EQ(n, 22);
  EXPECT_EQ(q[21], "eos/OTHER");
}

TEST(HumanMLDataset, FiltersAndExtractsSubClips) {
  TempDir dir;
  write_dataset(dir.path);
  const HumanMLDataset ds(dir.path.string(), "train");
  ASSERT_EQ(ds.size(), 5);
  const std::vector<int64_t> lengths = {43, 60, 70, 120, 199};
  for (int64_t i = 0; i < 5; ++i) EXPECT_EQ(ds.length(i), lengths[i]) << i;
  EXPECT_EQ(ds.name(0), "000002");
  EXPECT_EQ(ds.name(3), "000001");
  EXPECT_EQ(ds.name(4), "M000001");
  const std::regex sub("[A-W]_000001");
  EXPECT_TRUE(std::regex_match(ds.name(1), sub)) << ds.name(1);
  EXPECT_TRUE(std::regex_match(ds.name(2), sub)) << ds.name(2);
  EXPECT_NE(ds.name(1), ds.name(2));
  EXPECT_EQ(ds.texts(1)[0].caption, "he waves");
  EXPECT_EQ(ds.texts(2)[0].caption, "he turns around");
  ASSERT_EQ(ds.texts(3).size(), 2u);  // the whole clip keeps only its whole-clip captions
  EXPECT_EQ(ds.texts(3)[1].caption, "a person walks");

  // Sub-clip "he turns around" is motion[int(1.0·20):int(4.5·20)] = frames [20, 90).
  Generator rng(3);
  int64_t lo = 1000, hi = -1;
  for (int k = 0; k < 300; ++k) {
    const HumanMLDataset::Item it = ds.get(2, rng);
    for (int64_t f = 0; f < it.length; ++f) EXPECT_EQ(source_frame(it.motion, f), source_frame(it.motion, 0) + f);
    lo = std::min(lo, source_frame(it.motion, 0));
    hi = std::max(hi, source_frame(it.motion, it.length - 1));
  }
  EXPECT_EQ(lo, 20);
  EXPECT_EQ(hi, 89);
}

TEST(HumanMLDataset, CropRuleIsTwoThirdsFullUnits) {
  TempDir dir;
  write_dataset(dir.path);
  const HumanMLDataset ds(dir.path.string(), "train");
  Generator rng(11);
  std::map<int64_t, int> counts;
  std::set<int64_t> offsets;
  const int n = 6000;
  for (int k = 0; k < n; ++k) {
    const HumanMLDataset::Item it = ds.get(0, rng);  // 43 frames: 40 (p = 2/3) or 36 (p = 1/3)
    ++counts[it.length];
    offsets.insert(source_frame(it.motion, 0));
  }
  ASSERT_EQ(counts.size(), 2u);
  EXPECT_NEAR(counts[40] / double(n), 2.0 / 3.0, 0.02);  // ~5 sigma
  EXPECT_NEAR(counts[36] / double(n), 1.0 / 3.0, 0.02);
  EXPECT_EQ(offsets, (std::set<int64_t>{0, 1, 2, 3, 4, 5, 6, 7}));  // every offset 0..43-36 occurs
  // The longest clip (199) crops to 196 = max_motion_length at most.
  for (int k = 0; k < 50; ++k) EXPECT_LE(ds.get(4, rng).length, 196);
}

TEST(HumanMLDataset, NormalisesPadsAndMasks) {
  TempDir dir;
  write_dataset(dir.path);
  const HumanMLDataset ds(dir.path.string(), "train");
  Generator rng(5);
  const std::vector<int64_t> idx = {0, 1, 2, 3, 4, 0};
  const HumanMLDataset::Batch b = ds.sample_batch(idx, rng);
  ASSERT_EQ(b.motion.shape(), (Shape{6, 196, F}));
  ASSERT_EQ(b.mask.shape(), (Shape{6, 196}));
  ASSERT_EQ(b.lengths.size(), 6u);
  for (int64_t i = 0; i < 6; ++i) {
    const int64_t L = b.lengths[i];
    EXPECT_EQ(L % 4, 0);
    const float* m = b.motion.data() + i * 196 * F;
    const int64_t t0 = std::lround((m[0] * std_of(0) + mean_of(0)) / 1000.0f);
    for (int64_t t = 0; t < 196; ++t) {
      EXPECT_EQ(b.mask.data()[i * 196 + t], t < L ? 1.0f : 0.0f);
      for (int64_t f : {0, 1, 100, 262}) {
        const float expected = t < L ? (raw_value(t0 + t, f) - mean_of(f)) / std_of(f) : 0.0f;
        ASSERT_NEAR(m[t * F + f], expected, 1e-3f * std::max(1.0f, std::fabs(expected))) << i << " " << t << " " << f;
      }
    }
  }
  EXPECT_EQ(b.texts[0], "someone jumps");
  EXPECT_EQ(b.tokens[0].rfind("sos/OTHER_someone/PRON_jump/VERB_eos/OTHER_unk/OTHER", 0), 0u) << b.tokens[0];
}

TEST(HumanMLDataset, RandomCaptionChoice) {
  TempDir dir;
  write_dataset(dir.path);
  const HumanMLDataset ds(dir.path.string(), "train");
  Generator rng(9);
  std::map<std::string, int> seen;
  for (int k = 0; k < 400; ++k) ++seen[ds.get(3, rng).caption];
  ASSERT_EQ(seen.size(), 2u);
  EXPECT_GT(seen["a man walks forward"], 140);
  EXPECT_GT(seen["a person walks"], 140);
}

TEST(HumanMLDataset, SeededAndReproducible) {
  TempDir dir;
  write_dataset(dir.path);
  const HumanMLDataset a(dir.path.string(), "train");
  const HumanMLDataset b(dir.path.string(), "train");
  for (int64_t i = 0; i < a.size(); ++i) EXPECT_EQ(a.name(i), b.name(i));  // same letters
  HumanMLOptions other;
  other.seed = 12345;
  const HumanMLDataset c(dir.path.string(), "train", other);
  EXPECT_TRUE(c.name(1) != a.name(1) || c.name(2) != a.name(2)) << "different seeds should change some letters";

  auto run = [&](uint64_t seed) {
    Generator rng(seed);
    std::vector<float> values;
    std::vector<int64_t> lengths;
    for (int64_t epoch = 0; epoch < 3; ++epoch) {
      const std::vector<int64_t> order = a.epoch_order(seed, epoch);
      const HumanMLDataset::Batch batch = a.sample_batch(std::span<const int64_t>(order).first(4), rng);
      const std::vector<float> v = batch.motion.to_vector();
      values.insert(values.end(), v.begin(), v.end());
      lengths.insert(lengths.end(), batch.lengths.begin(), batch.lengths.end());
    }
    return std::make_pair(values, lengths);
  };
  EXPECT_EQ(run(1), run(1));
  EXPECT_NE(run(1), run(2));
}

TEST(HumanMLDataset, EpochOrderIsAFixedPermutation) {
  const std::vector<int64_t> p = shuffled_indices(1000, 7, 0);
  std::vector<int64_t> sorted = p;
  std::sort(sorted.begin(), sorted.end());
  for (int64_t i = 0; i < 1000; ++i) ASSERT_EQ(sorted[i], i);
  EXPECT_EQ(p, shuffled_indices(1000, 7, 0));
  EXPECT_NE(p, shuffled_indices(1000, 7, 1));
  EXPECT_NE(p, shuffled_indices(1000, 8, 0));
  // Pinned values: the shuffle depends only on Philox words, so these hold on every platform.
  // (Values from this implementation's first run; a change here changes every training order.)
  EXPECT_EQ(shuffled_indices(8, 42, 3), (std::vector<int64_t>{5, 7, 6, 0, 4, 1, 3, 2}));
  EXPECT_TRUE(shuffled_indices(0, 1, 0).empty());
  // uniform_below is unbiased enough to see: 3 buckets over 30000 draws.
  Generator g(1);
  int count[3] = {0, 0, 0};
  for (int k = 0; k < 30000; ++k) ++count[uniform_below(g, 3)];
  for (int c : count) EXPECT_NEAR(c, 10000, 400);
}

TEST(HumanMLDataset, ErrorsNameTheFile) {
  TempDir dir;
  write_dataset(dir.path);
  const std::string root = dir.path.string();
  expect_error([&] { HumanMLDataset(root, "val"); }, {(dir.path / "val.txt").string(), "missing split file"});

  write_text(dir.path / "wide.txt", "000009\n");
  write_clip(dir.path, "000009", 100, 250);
  expect_error([&] { HumanMLDataset(root, "wide"); },
               {(dir.path / "new_joint_vecs" / "000009.npy").string(), "263", "[100, 250]"});

  write_text(dir.path / "empty.txt", "000010\n");
  write_clip(dir.path, "000010", 100);
  write_text(dir.path / "texts" / "000010.txt", "");
  expect_error([&] { HumanMLDataset(root, "empty"); }, {(dir.path / "texts" / "000010.txt").string(), "empty caption file"});

  write_text(dir.path / "bad.txt", "000011\n");
  write_clip(dir.path, "000011", 100);
  write_text(dir.path / "texts" / "000011.txt", "fine#a/DET#0#0\nno time fields#a/DET\n");
  expect_error([&] { HumanMLDataset(root, "bad"); },
               {(dir.path / "texts" / "000011.txt").string() + ":2", "malformed caption line"});

  write_text(dir.path / "gone.txt", "000012\n");
  expect_error([&] { HumanMLDataset(root, "gone"); }, {(dir.path / "new_joint_vecs" / "000012.npy").string(), "missing"});

  write_text(dir.path / "short.txt", "000003\n");  // only a filtered clip
  expect_error([&] { HumanMLDataset(root, "short"); }, {"short.txt", "no clip"});

  Tensor zero_std = Tensor::ones(Shape{F});
  zero_std.data()[7] = 0.0f;
  write_npy((dir.path / "Std0.npy").string(), zero_std);
  HumanMLOptions opt;
  opt.std_path = (dir.path / "Std0.npy").string();
  expect_error([&] { HumanMLDataset(root, "train", opt); }, {"Std0.npy", "> 0", "feature 7"});
}

// The reader on the procedural corpus (data/synth), end to end: every split loads and every item
// samples. A contract test between the corpus writer and this reader.
TEST(HumanMLDataset, ReadsTheSynthCorpus) {
  TempDir dir;
  synth::SynthOptions opt;
  opt.seed = 3, opt.clips = 24, opt.threads = 1, opt.out = dir.path.string();
  synth::synthesize_corpus(opt);
  int64_t total = 0;
  for (const char* split : {"train", "val", "test"}) {
    SCOPED_TRACE(split);
    std::unique_ptr<HumanMLDataset> ds;
    try {
      ds = std::make_unique<HumanMLDataset>(dir.path.string(), split);
    } catch (const Error& e) {
      // A tiny corpus may leave a split empty or with no clip in [40, 200); nothing else may fail.
      const std::string msg = e.what();
      ASSERT_TRUE(msg.find("no clip") != std::string::npos || msg.find("empty split file") != std::string::npos) << msg;
      continue;
    }
    total += ds->size();
    Generator rng(1);
    std::vector<int64_t> all(static_cast<size_t>(ds->size()));
    for (int64_t i = 0; i < ds->size(); ++i) all[i] = i;
    const HumanMLDataset::Batch b = ds->sample_batch(all, rng);
    for (int64_t i = 0; i < ds->size(); ++i) {
      EXPECT_GE(b.lengths[i], 36);
      EXPECT_LE(b.lengths[i], 196);
      EXPECT_FALSE(b.texts[i].empty());
    }
    for (float v : b.motion.to_vector()) ASSERT_TRUE(std::isfinite(v));
  }
  EXPECT_GT(total, 0);
}

}  // namespace
}  // namespace pm::data
