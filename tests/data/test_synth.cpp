// The procedural corpus: physical plausibility of every family (bone lengths, floor, foot skating
// as OmniControl measures it, accelerations, knee limits, lengths), captions and token lines, the
// HumanML3D folder layout, determinism across thread counts, and the two-person canon round trip.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "data/humanml_dataset.h"
#include "data/motion_repr.h"
#include "data/npy.h"
#include "data/skeleton.h"
#include "data/synth/captions.h"
#include "data/synth/corpus.h"
#include "data/synth/families.h"
#include "data/synth/kinematics.h"
#include "data/synth/sequential.h"
#include "support/expect.h"
#include "train/train_classifier.h"

namespace pm::data::synth {
namespace {

namespace fs = std::filesystem;

struct P3 {
  const Tensor& j;
  float at(int t, int k, int a) const { return j.data()[(static_cast<int64_t>(t) * kJoints + k) * 3 + a]; }
  V3 v(int t, int k) const { return {at(t, k, 0), at(t, k, 1), at(t, k, 2)}; }
  int T() const { return static_cast<int>(j.size(0)); }
};

double max_bone_deviation(const Tensor& joints) {
  P3 p{joints};
  double worst = 0;
  for (int k = 1; k < kJoints; ++k) {
    const float l0 = norm(p.v(0, k) - p.v(0, kParents[k]));
    for (int t = 0; t < p.T(); ++t) worst = std::max(worst, double(std::fabs(norm(p.v(t, k) - p.v(t, kParents[k])) - l0)));
  }
  return worst;
}

double min_foot_height(const Tensor& joints) {
  P3 p{joints};
  double lo = 1e9;
  for (int t = 0; t < p.T(); ++t)
    for (int k : {kLeftAnkle, kRightAnkle, kLeftFoot, kRightFoot}) lo = std::min(lo, double(p.at(t, k, 1)));
  return lo;
}

// OmniControl's foot skating ratio (spec §6.4): frames where a foot joint (10, 11) is below 5 cm in
// two consecutive frames and its xz speed exceeds 0.5 m/s both per frame and in a 5-frame moving
// average, divided by T - 1.
double skating_ratio(const Tensor& joints) {
  P3 p{joints};
  const int T = p.T();
  std::vector<std::vector<float>> speed(2, std::vector<float>(T - 1));
  for (int f = 0; f < 2; ++f)
    for (int t = 0; t + 1 < T; ++t) {
      const int k = f == 0 ? kLeftFoot : kRightFoot;
      const float dx = p.at(t + 1, k, 0) - p.at(t, k, 0), dz = p.at(t + 1, k, 2) - p.at(t, k, 2);
      speed[f][t] = std::sqrt(dx * dx + dz * dz) * kFps;
    }
  int skating = 0;
  for (int t = 0; t + 1 < T; ++t) {
    bool any = false;
    for (int f = 0; f < 2; ++f) {
      const int k = f == 0 ? kLeftFoot : kRightFoot;
      if (!(p.at(t, k, 1) < 0.05f && p.at(t + 1, k, 1) < 0.05f)) continue;
      float avg = 0;
      int n = 0;
      for (int q = std::max(0, t - 2); q <= std::min(T - 2, t + 2); ++q) avg += speed[f][q], ++n;
      if (speed[f][t] > 0.5f && avg / n > 0.5f) any = true;
    }
    skating += any;
  }
  return double(skating) / (T - 1);
}

double max_acceleration(const Tensor& joints) {  // metres / frame²
  P3 p{joints};
  double worst = 0;
  for (int t = 1; t + 1 < p.T(); ++t)
    for (int k = 0; k < kJoints; ++k)
      worst = std::max(worst, double(norm(p.v(t + 1, k) - p.v(t, k) * 2.0f + p.v(t - 1, k))));
  return worst;
}

// Knee flexion in degrees (0 = straight) and whether it ever bends backwards: the bend must be
// towards the front, i.e. (thigh x shank) points to the body's left for a forward bend.
void knee_range(const Tensor& joints, double* max_flex, double* min_signed) {
  P3 p{joints};
  *max_flex = 0, *min_signed = 1;
  for (int t = 0; t < p.T(); ++t) {
    const V3 left = p.v(t, kLeftHip) - p.v(t, kRightHip);
    for (int s = 0; s < 2; ++s) {
      const V3 u = p.v(t, s ? kRightKnee : kLeftKnee) - p.v(t, s ? kRightHip : kLeftHip);
      const V3 w = p.v(t, s ? kRightAnkle : kLeftAnkle) - p.v(t, s ? kRightKnee : kLeftKnee);
      const double c = dot(u, w) / (norm(u) * norm(w));
      const double flex = std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / kPi;
      *max_flex = std::max(*max_flex, flex);
      if (flex > 10) *min_signed = std::min(*min_signed, double(dot(cross(u, w), left) / (norm(u) * norm(w) * norm(left))));
    }
  }
}

double mean_root_speed(const Tensor& joints) {  // m/s over the clip
  P3 p{joints};
  double d = 0;
  for (int t = 0; t + 1 < p.T(); ++t) {
    V3 a = p.v(t, kPelvis), b = p.v(t + 1, kPelvis);
    a.y = b.y = 0;
    d += norm(b - a);
  }
  return d * kFps / (p.T() - 1);
}

// Families whose motion is calm by nature; everything else may be impulsive (feet in a run swing
// from rest to ~2x body speed within ~8 frames, a kick or a punch within ~6).
const std::set<std::string> kCalm = {"idle", "bow", "squat", "sit_down", "stand_up", "raise_arms", "clap", "wave"};

TEST(Synth, EveryFamilyIsPhysicallyPlausible) {
  const auto& names = family_names();
  ASSERT_GE(names.size(), 20u);
  double skate_sum = 0;
  int clips = 0;
  for (const std::string& fam : names) {
    for (int k = 0; k < 3; ++k) {
      const SynthClip c = generate_family_clip(fam, 11, 1000 + k);
      SCOPED_TRACE(fam + " #" + std::to_string(k));
      EXPECT_EQ(c.label.family, fam);
      const int64_t T = c.joints.size(0);
      EXPECT_GE(T, 40);
      EXPECT_LE(T, kMaxFrames);
      EXPECT_LT(max_bone_deviation(c.joints), 1e-3);
      EXPECT_GE(min_foot_height(c.joints), -0.01);
      const double skate = skating_ratio(c.joints);
      EXPECT_LT(skate, 0.05);
      skate_sum += skate, ++clips;
      // At 20 fps, 1 cm/frame² is 4 m/s². Calm motions stay under 8 cm/frame² (a hand swung from
      // the side to overhead in 0.8 s peaks near 5); impulsive ones under 25 cm/frame² (a running
      // foot covers a ~2.5 m stride in ~9 frames: at least 4 D / N² = 12), below what a one-frame
      // 13 cm jump, the kind of glitch this guards against, would give.
      EXPECT_LT(max_acceleration(c.joints), kCalm.count(fam) ? 0.08 : 0.25);
      double flex, sign;
      knee_range(c.joints, &flex, &sign);
      EXPECT_LE(flex, 150.0);
      EXPECT_GT(sign, -0.1) << "a knee bends backwards";
      // Every clip starts at the origin on the floor.
      EXPECT_NEAR(c.joints.data()[0], 0.0f, 1e-4);
      EXPECT_NEAR(c.joints.data()[2], 0.0f, 1e-4);
    }
  }
  EXPECT_LT(skate_sum / clips, 0.02);
}

TEST(Synth, FamiliesAreDistinguishableFromMotion) {
  auto stats = [](const std::string& fam, int k, double* speed, double* wrist_over_head) {
    const SynthClip c = generate_family_clip(fam, 5, k);
    P3 p{c.joints};
    *speed = mean_root_speed(c.joints);
    *wrist_over_head = -1;
    for (int t = 0; t < p.T(); ++t)
      *wrist_over_head = std::max(*wrist_over_head, double(std::max(p.at(t, kLeftWrist, 1), p.at(t, kRightWrist, 1)) -
                                                           p.at(t, kHead, 1)));
  };
  for (int k = 0; k < 6; ++k) {
    double walk, run, idle, wave, h;
    stats("walk", k, &walk, &h);
    stats("run", k, &run, &h);
    stats("idle", k, &idle, &h);
    EXPECT_LT(h, -0.3) << "idle hands hang";
    stats("wave", k, &wave, &h);
    EXPECT_GT(h, -0.25) << "a waving hand reaches head height";
    EXPECT_LT(idle, 0.05);
    EXPECT_LT(wave, 0.05);
    EXPECT_GT(walk, 0.4);
    EXPECT_LT(walk, 1.7);
    EXPECT_GT(run, 2.0);
  }
}

TEST(Synth, SameSeedSameClipAndMirrorLabels) {
  const SynthClip a = generate_clip(3, 17), b = generate_clip(3, 17), c = generate_clip(4, 17);
  ASSERT_EQ(a.joints.shape(), b.joints.shape());
  EXPECT_EQ(a.joints.to_vector(), b.joints.to_vector());
  EXPECT_TRUE(c.joints.shape() != a.joints.shape() || c.joints.to_vector() != a.joints.to_vector());
  MotionLabel l;
  l.family = "wave";
  l.words = {{"hand", "left"}};
  EXPECT_EQ(mirror_label(l).word("hand"), "right");
  EXPECT_EQ(mirror_caption("a man waves the left hand, then the right one"), "a man waves the right hand, then the left one");
}

TEST(Synth, CaptionsUseTheLexiconAndTokenFormat) {
  std::set<std::string> distinct;
  for (int64_t i = 0; i < 220; ++i) {
    const SynthClip c = generate_clip(9, i);
    Rng r(77, static_cast<uint64_t>(i));
    const auto caps = make_captions(c.label, r, 3);
    ASSERT_EQ(caps.size(), 3u);
    EXPECT_EQ(std::set<std::string>(caps.begin(), caps.end()).size(), 3u) << c.label.family;
    for (const std::string& cap : caps) {
      distinct.insert(cap);
      EXPECT_TRUE(unknown_words(cap).empty()) << cap << ": " << unknown_words(cap)[0];
      EXPECT_TRUE(unknown_words(mirror_caption(cap)).empty()) << cap;
      std::istringstream toks(token_line(cap));
      std::string tok;
      while (toks >> tok) EXPECT_NE(tok.find('/'), std::string::npos) << tok;
    }
  }
  EXPECT_GT(distinct.size(), 400u) << "captions should vary";
  EXPECT_EQ(token_line("A person walks forward slowly."), "a/DET person/NOUN walk/VERB forward/ADV slowly/ADV");
  EXPECT_EQ(token_line("waves the left hand"), "wave/VERB the/DET left/ADJ hand/NOUN");
  for (const std::string& fam : interaction_names()) {
    MotionLabel l;
    l.family = fam;
    Rng r(1, 2);
    for (const std::string& cap : make_pair_captions(l, r, 5)) EXPECT_TRUE(unknown_words(cap).empty()) << cap;
  }
}

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::ostringstream s;
  s << f.rdbuf();
  return s.str();
}

std::vector<std::string> lines(const fs::path& p) {
  std::vector<std::string> out;
  std::istringstream s(slurp(p));
  std::string l;
  while (std::getline(s, l))
    if (!l.empty()) out.push_back(l);
  return out;
}

fs::path temp_dir(const std::string& name) {
  const fs::path p = fs::temp_directory_path() / ("pm_synth_test_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(p);
  return p;
}

std::map<std::string, std::string> folder_bytes(const fs::path& root) {
  std::map<std::string, std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file()) out[fs::relative(e.path(), root).string()] = slurp(e.path());
  return out;
}

TEST(Synth, CorpusLayoutAndDeterminismAcrossThreads) {
  const fs::path a = temp_dir("a"), b = temp_dir("b");
  SynthOptions opt;
  opt.seed = 21, opt.clips = 48, opt.threads = 1, opt.out = a.string();
  int64_t last = 0, calls = 0;
  synthesize_corpus(opt, [&](int64_t done, int64_t total) {
    EXPECT_EQ(total, 48);
    EXPECT_GT(done, last);
    last = done, ++calls;
  });
  EXPECT_EQ(last, 48);
  EXPECT_GE(calls, 1);
  opt.threads = 2, opt.out = b.string();
  synthesize_corpus(opt);
  const auto fa = folder_bytes(a), fb = folder_bytes(b);
  EXPECT_EQ(fa.size(), fb.size());
  for (const auto& [name, bytes] : fa) {
    ASSERT_TRUE(fb.count(name)) << name;
    EXPECT_TRUE(bytes == fb.at(name)) << name << " differs between 1 and 2 threads";
  }

  // Layout: every split id has its three files; splits partition all ids, mirrors included.
  std::set<std::string> all;
  for (const char* s : {"train.txt", "val.txt", "test.txt"})
    for (const std::string& id : lines(a / s)) EXPECT_TRUE(all.insert(id).second) << id << " in two splits";
  EXPECT_EQ(all.size(), 96u);
  EXPECT_EQ(lines(a / "all.txt").size(), 96u);
  EXPECT_EQ(lines(a / "families.txt").size(), 96u);
  EXPECT_FALSE(lines(a / "train.txt").empty());
  const std::string labels = slurp(a / "labels.json");
  for (const std::string& id : all) {
    SCOPED_TRACE(id);
    const Tensor joints = read_npy_tensor((a / "new_joints" / (id + ".npy")).string());
    const Tensor feats = read_npy_tensor((a / "new_joint_vecs" / (id + ".npy")).string());
    ASSERT_EQ(joints.ndim(), 3);
    EXPECT_EQ(joints.size(1), kJoints);
    EXPECT_EQ(feats.shape(), (Shape{joints.size(0) - 1, kFeatures}));
    EXPECT_GE(joints.size(0), 40);
    EXPECT_LE(joints.size(0), kMaxFrames);
    // The written (canonical) joints keep the generator's guarantees.
    EXPECT_LT(max_bone_deviation(joints), 1e-3);
    EXPECT_GE(min_foot_height(joints), -0.01);
    const auto text = lines(a / "texts" / (id + ".txt"));
    ASSERT_EQ(text.size(), 3u);
    for (const std::string& l : text) {
      // caption#tokens#0.0#0.0
      std::vector<std::string> parts;
      std::stringstream ss(l);
      std::string part;
      while (std::getline(ss, part, '#')) parts.push_back(part);
      ASSERT_EQ(parts.size(), 4u) << l;
      EXPECT_FALSE(parts[0].empty());
      EXPECT_EQ(parts[1], token_line(parts[0]));
      EXPECT_EQ(parts[2], "0.0");
      EXPECT_EQ(parts[3], "0.0");
    }
    EXPECT_NE(labels.find("\"" + id + "\": {\"family\""), std::string::npos);
    if (id[0] == 'M') {
      const auto orig = lines(a / "texts" / (id.substr(1) + ".txt"));
      for (size_t k = 0; k < 3; ++k) EXPECT_EQ(text[k].substr(0, text[k].find('#')), mirror_caption(orig[k].substr(0, orig[k].find('#'))));
    }
  }
  const Tensor mean = read_npy_tensor((a / "Mean.npy").string()), std = read_npy_tensor((a / "Std.npy").string());
  EXPECT_EQ(mean.shape(), (Shape{kFeatures}));
  EXPECT_EQ(std.shape(), (Shape{kFeatures}));
  for (float s : std.to_vector()) EXPECT_GT(s, 0.0f);
  EXPECT_NEAR(mean.data()[3], 0.9f, 0.12f) << "mean root height";
  fs::remove_all(a);
  fs::remove_all(b);
}

TEST(Synth, InteractionsArePlausibleAndMeet) {
  const auto& names = interaction_names();
  for (size_t i = 0; i < 2 * names.size(); ++i) {
    const SynthPair pair = generate_pair(3, static_cast<int64_t>(i));
    SCOPED_TRACE(pair.label.family);
    EXPECT_EQ(pair.label.family, names[i % names.size()]);
    ASSERT_EQ(pair.joints[0].shape(), pair.joints[1].shape());
    EXPECT_GE(pair.joints[0].size(0), 80);
    EXPECT_LE(pair.joints[0].size(0), kMaxFrames);
    double closest_hands = 1e9, closest_roots = 1e9;
    P3 a{pair.joints[0]}, b{pair.joints[1]};
    for (int t = 0; t < a.T(); ++t) {
      closest_hands = std::min(closest_hands, double(norm(a.v(t, kRightWrist) - b.v(t, kRightWrist))));
      V3 d = a.v(t, kPelvis) - b.v(t, kPelvis);
      d.y = 0;
      closest_roots = std::min(closest_roots, double(norm(d)));
    }
    for (const Tensor& j : pair.joints) {
      EXPECT_LT(max_bone_deviation(j), 1e-3);
      EXPECT_GE(min_foot_height(j), -0.01);
      EXPECT_LT(skating_ratio(j), 0.05);
      EXPECT_LT(max_acceleration(j), 0.25);
    }
    // The interactions do what they say: hands meet, bodies come close, nobody walks through.
    if (pair.label.family == "shake_hands" || pair.label.family == "high_five") {
      EXPECT_LT(closest_hands, 0.08);
    }
    if (pair.label.family == "hug") {
      EXPECT_LT(closest_roots, 0.5);
    }
    EXPECT_GT(closest_roots, 0.3);
  }
}

TEST(Synth, TwoPersonLayoutAndCanonRoundTrip) {
  ASSERT_GE(interaction_names().size(), 8u);
  const fs::path dir = temp_dir("pairs");
  SynthOptions opt;
  opt.seed = 5, opt.two_person = true, opt.out = dir.string();
  opt.train_pairs = 8, opt.val_pairs = 1, opt.test_pairs = 1;
  synthesize_corpus(opt);
  int64_t seq = 0;
  for (const auto& [split, n] : std::vector<std::pair<std::string, int>>{{"train", 8}, {"validation", 1}, {"test", 1}}) {
    for (int k = 0; k < n; ++k, ++seq) {
      char name[32];
      std::snprintf(name, sizeof name, "synth_%06lld", static_cast<long long>(seq));
      SCOPED_TRACE(name);
      EXPECT_EQ(lines(dir / "text" / split / (std::string(name) + "_p0.txt")).size(), 5u);
      for (const char* m : {"", "_M"}) {
        Tensor f[2], canon[2], joints[2];
        for (int p = 0; p < 2; ++p) {
          const std::string file = std::string(name) + "_p" + std::to_string(p) + m + ".npy";
          f[p] = read_npy_tensor((dir / "new_joint_vecs" / split / file).string());
          canon[p] = read_npy_tensor((dir / "canon_data" / split / file).string());
          joints[p] = read_npy_tensor((dir / "new_joints" / split / file).string());
          ASSERT_EQ(canon[p].shape(), (Shape{9}));
        }
        ASSERT_EQ(f[0].shape(), f[1].shape());
        EXPECT_GE(f[0].size(0) + 1, 80);
        // Person 0 defines the world axes.
        EXPECT_NEAR(canon[0].data()[0], 1.0f, 1e-5);
        EXPECT_NEAR(canon[0].data()[2], 0.0f, 1e-5);
        // Decode as ComMDM does: p1 <- (R0 R1^T) p1 + (t1 - t0), on recover_from_ric outputs,
        // then compare with the generator's true relative placement, read from the world joints.
        const Tensor r0 = recover_from_ric(f[0]), r1 = recover_from_ric(f[1]);
        auto R = [](const Tensor& c) {  // rows 0, 1 from the 6D, row 2 = row0 x row1
          const float* d = c.data();
          const V3 a{d[0], d[1], d[2]}, b{d[3], d[4], d[5]};
          return std::array<V3, 3>{a, b, cross(a, b)};
        };
        const auto R0 = R(canon[0]), R1 = R(canon[1]);
        const V3 dt{canon[1].data()[6] - canon[0].data()[6], 0, canon[1].data()[8] - canon[0].data()[8]};
        // True relative placement: regenerate the pair's world joints.
        SynthPair pair = generate_pair(opt.seed, seq);
        const Tensor w0 = m[0] ? mirror_joints(pair.joints[0]) : pair.joints[0];
        const Tensor w1 = m[0] ? mirror_joints(pair.joints[1]) : pair.joints[1];
        P3 pw0{w0}, pw1{w1}, pr0{r0}, pr1{r1};
        // Person 0's canonical frame: its recovered root at frame 0 is the origin.
        double worst = 0;
        for (int t = 0; t < pr1.T(); t += 7)
          for (int j = 0; j < kJoints; j += 3) {
            const V3 c1 = pr1.v(t, j);
            // M = R0 R1^T: M c = R0 (R1^T c), with R1^T c = sum_i c_i R1[i].
            const V3 w = R1[0] * c1.x + R1[1] * c1.y + R1[2] * c1.z;
            const V3 placed = V3{dot(R0[0], w), dot(R0[1], w), dot(R0[2], w)} + dt;
            // Truth: p1's world joint relative to p0's world root at frame 0, in p0's canonical axes
            // (p0 world -> canonical is the yaw that maps w0 onto r0).
            const V3 rel_w = pw1.v(t, j) - pw0.v(0, 0);
            const V3 c0a = pr0.v(0, kLeftShoulder) - pr0.v(0, kRightShoulder);
            const V3 w0a = pw0.v(0, kLeftShoulder) - pw0.v(0, kRightShoulder);
            const float yaw = std::atan2(w0a.z * c0a.x - w0a.x * c0a.z, w0a.x * c0a.x + w0a.z * c0a.z);
            V3 truth = yaw_rotate(rel_w, yaw);
            truth.y = pw1.at(t, j, 1);
            V3 d = placed - truth;
            d.y = 0;  // heights are each person's own (floor at 0 for both)
            worst = std::max(worst, double(norm(d)));
          }
        EXPECT_LT(worst, 0.03) << "canon placement misses the true relative position";
      }
    }
  }
  fs::remove_all(dir);
}

// Facing of frame t (yaw from +Z): forward = up × (right − left) over the hips and the shoulders.
double facing(const Tensor& joints, int64_t t) {
  P3 p{joints};
  const int f = static_cast<int>(t);
  const V3 a = (p.v(f, kRightHip) - p.v(f, kLeftHip)) + (p.v(f, kRightShoulder) - p.v(f, kLeftShoulder));
  return std::atan2(a.z, -a.x);
}

TEST(Synth, JoinActionsKeepsTheFirstAndPlacesTheSecondRigidly) {
  // A turn that ends facing well away from +Z, then a walk.
  SynthClip a = generate_family_clip("turn_in_place", 3, 0);
  for (int64_t k = 1; k < 20 && std::fabs(facing(a.joints, a.joints.size(0) - 1)) < 0.5; ++k)
    a = generate_family_clip("turn_in_place", 3, k);
  const SynthClip b = generate_family_clip("walk", 3, 6);
  const int64_t t1 = a.joints.size(0), t2 = b.joints.size(0), blend = kSequentialBlend;
  EXPECT_NEAR(facing(b.joints, 0), 0.0, 0.05) << "clips start facing +Z";
  const Tensor out = join_actions(a.joints, b.joints, blend);
  ASSERT_EQ(out.shape(), (Shape{t1 + t2 - blend, kJoints, 3}));
  P3 o{out}, pa{a.joints}, pb{b.joints};
  // Before the cross-fade: the first action's frames, bit for bit.
  for (int t = 0; t < t1 - blend; ++t)
    for (int k = 0; k < kJoints; ++k)
      for (int c = 0; c < 3; ++c) ASSERT_EQ(o.at(t, k, c), pa.at(t, k, c));
  // After it: the second action moved rigidly, so every distance to its root at the handover is kept.
  const int h = static_cast<int>(t1);
  for (int i = 0; i + blend < t2; i += 7)
    for (int k = 0; k < kJoints; ++k)
      EXPECT_NEAR(norm(o.v(h + i, k) - o.v(h, kPelvis)), norm(pb.v(static_cast<int>(blend) + i, k) - pb.v(static_cast<int>(blend), kPelvis)), 1e-4);
  // ... and turned to the first action's last facing: the walk heads the way the turn ended.
  const double end_facing = facing(a.joints, t1 - 1);
  EXPECT_GT(std::fabs(end_facing), 0.3) << "this turn ends facing elsewhere than +Z";
  const V3 walked = o.v(static_cast<int>(out.size(0)) - 1, kPelvis) - o.v(h, kPelvis);
  EXPECT_NEAR(std::remainder(std::atan2(walked.x, walked.z) - end_facing, 2 * kPi), 0.0, 0.15);
  // The cross-fade lies between the two: no frame of it is either clip alone.
  EXPECT_NE(o.at(h - 1, kLeftWrist, 1), pa.at(h - 1, kLeftWrist, 1));
  EXPECT_THROW(join_actions(a.joints, b.joints.narrow(0, 0, 5), blend), Error);
}

TEST(Synth, EndsAtRestTellsAStoppedWalkFromOneThatKeepsGoing) {
  // fam_walk records whether it stops ("ending" stop / continue); the joints must say the same.
  int stopped = 0, going = 0;
  for (int64_t i = 0; i < 40 && (stopped < 3 || going < 3); ++i) {
    const SynthClip c = generate_family_clip("jog", 9, i);
    if (c.label.word("ending") == "stop") {
      EXPECT_TRUE(ends_at_rest(c.joints)) << i;
      ++stopped;
    } else {
      EXPECT_FALSE(ends_at_rest(c.joints)) << i;
      ++going;
    }
  }
  EXPECT_GE(stopped, 3);
  EXPECT_GE(going, 3);
  EXPECT_TRUE(ends_at_rest(generate_family_clip("wave", 9, 0).joints));
  pm::testing::expect_error([] { ends_at_rest(Tensor::zeros(Shape{3, 22, 3})); }, {"expected (T > 15, 22, 3)", "[3, 22, 3]"});
}

TEST(Synth, SequentialClipsArePlausibleAndCaptionedAsTwoActions) {
  const char* const locomotion[] = {"walk", "jog", "run", "walk_backwards", "side_step", "walk_circle"};
  const auto& firsts = sequential_first_families();
  const auto& seconds = sequential_second_families();
  EXPECT_EQ(std::count(seconds.begin(), seconds.end(), "stand_up"), 0);
  EXPECT_EQ(std::count(firsts.begin(), firsts.end(), "sit_down"), 0) << "ends seated";
  for (const char* loco : locomotion)
    EXPECT_EQ(std::count(firsts.begin(), firsts.end(), loco), 1) << loco << ": a locomotion that stops leads on";
  std::set<std::string> pairs, locomotion_firsts;
  for (int64_t i = 0; i < 24; ++i) {
    SCOPED_TRACE(i);
    const SequentialClip c = generate_sequential_clip(4, i);
    EXPECT_EQ(std::count(firsts.begin(), firsts.end(), c.first.family), 1);
    EXPECT_EQ(std::count(seconds.begin(), seconds.end(), c.second.family), 1);
    EXPECT_NE(c.first.family, c.second.family);
    pairs.insert(c.first.family + "+" + c.second.family);
    // The first action has come to rest before the cross-fade: its root stands still over the 5
    // frames before it (a jog would move 0.6 m).
    const float* r0 = c.joints.data() + (c.switch_frame - 5) * kJoints * 3;
    const float* r1 = c.joints.data() + c.switch_frame * kJoints * 3;
    EXPECT_LT(std::hypot(r1[0] - r0[0], r1[2] - r0[2]), 5 * kRestSpeed / kFps + 1e-5);
    for (const char* loco : locomotion)
      if (c.first.family == loco) locomotion_firsts.insert(loco);
    const int64_t T = c.joints.size(0);
    EXPECT_LE(T, kMaxFrames);
    EXPECT_GE(c.switch_frame, 40 - kSequentialBlend);
    EXPECT_LT(c.switch_frame, T - 40);
    // The cross-fade keeps the bones (as the single clips, 1 mm), the feet on the floor, no skating, no jump.
    EXPECT_LT(max_bone_deviation(c.joints), 1e-3);
    EXPECT_GE(min_foot_height(c.joints), -0.01);
    EXPECT_LT(skating_ratio(c.joints), 0.05);
    EXPECT_LT(max_acceleration(c.joints), 0.25);
    Rng r(8, static_cast<uint64_t>(i));
    for (const std::string& cap : make_sequential_captions(c, r, 3)) {
      EXPECT_NE(cap.find(" and then "), std::string::npos) << cap;
      EXPECT_TRUE(unknown_words(cap).empty()) << cap;
    }
  }
  EXPECT_GE(pairs.size(), 20u) << "the pairs vary";
  EXPECT_GE(locomotion_firsts.size(), 2u) << "locomotion leads into other actions";
  const SequentialClip a = generate_sequential_clip(4, 3), b = generate_sequential_clip(4, 3);
  EXPECT_EQ(a.joints.to_vector(), b.joints.to_vector());
}

// Every file of corpus `before` is in `after` with the same bytes, but the lists and labels that
// name the clips `after` adds.
void expect_files_kept(const fs::path& before, const fs::path& after) {
  const auto fa = folder_bytes(before), fb = folder_bytes(after);
  for (const auto& [name, bytes] : fa) {
    if (name == "train.txt" || name == "train_val.txt" || name == "all.txt" || name == "families.txt" ||
        name == "labels.json")
      continue;
    ASSERT_TRUE(fb.count(name)) << name;
    EXPECT_TRUE(bytes == fb.at(name)) << name;
  }
}

// Root speed (m/s, horizontal) between frames t0 and t1 - 1 (the t1 - t0 - 1 steps among [t0, t1)).
double root_speed(const Tensor& joints, int64_t t0, int64_t t1) {
  PM_CHECK(t0 >= 0 && t1 <= joints.size(0) && t1 - t0 >= 2, "root_speed: bad frames ", t0, "..", t1);
  P3 p{joints};
  double d = 0;
  for (int64_t t = t0; t + 1 < t1; ++t) {
    V3 a = p.v(static_cast<int>(t), kPelvis), b = p.v(static_cast<int>(t) + 1, kPelvis);
    a.y = b.y = 0;
    d += norm(b - a);
  }
  return d * kFps / static_cast<double>(t1 - t0 - 1);
}

TEST(Synth, LocomotionCanStartMovingAndKeepGoing) {
  for (const char* fam : {"walk", "jog", "run"})
    for (int64_t i = 0; i < 6; ++i) {
      SCOPED_TRACE(std::string(fam) + " " + std::to_string(i));
      const SynthClip plain = generate_family_clip(fam, 5, i);
      const SynthClip none = generate_family_clip(fam, 5, i, LocomotionOptions{});
      EXPECT_EQ(plain.joints.to_vector(), none.joints.to_vector()) << "no option: the corpus's clip";
      LocomotionOptions moving, going;
      moving.start_moving = true, going.keep_going = true;
      const SynthClip m = generate_family_clip(fam, 5, i, moving), g = generate_family_clip(fam, 5, i, going);
      const double v = plain.label.number("speed_mps");
      EXPECT_EQ(m.label.number("speed_mps"), v) << "the same draws";
      ASSERT_EQ(m.joints.size(0), plain.joints.size(0));
      // From rest the first 5 frames barely move (the ramp-in starts 2-10 frames in); started at
      // speed they move at the clip's speed (a turning walk's path is as long, a few % for gait sway).
      EXPECT_LT(root_speed(plain.joints, 0, 6), 0.25 * v);
      EXPECT_NEAR(root_speed(m.joints, 0, 6), v, 0.1 * v);
      // Kept going, the last 10 frames still move at speed; the word says so.
      EXPECT_FALSE(ends_at_rest(g.joints));
      EXPECT_EQ(g.label.word("ending"), "continue");
      const int64_t T = g.joints.size(0);
      EXPECT_NEAR(root_speed(g.joints, T - 11, T), v, 0.1 * v);
      // A gait under way at frame 0 is as plausible as the corpus's clips (thresholds of
      // EveryFamilyIsPhysicallyPlausible).
      for (const Tensor* j : {&m.joints, &g.joints}) {
        EXPECT_LT(max_bone_deviation(*j), 1e-3);
        EXPECT_GE(min_foot_height(*j), -0.01);
        EXPECT_LT(skating_ratio(*j), 0.05);
      }
    }
  LocomotionOptions moving;
  moving.start_moving = true;
  testing::expect_error([&] { generate_family_clip("wave", 5, 0, moving); }, {"walk, jog and run", "'wave'"});
}

TEST(Synth, MovingJoinsJoinTwoLocomotionsInMotion) {
  std::set<std::string> pairs;
  for (int64_t i = 0; i < 12; ++i) {
    SCOPED_TRACE(i);
    const SequentialClip c = generate_moving_join_clip(4, i);
    const auto& fams = moving_join_families();
    EXPECT_EQ(std::count(fams.begin(), fams.end(), c.first.family), 1);
    EXPECT_EQ(std::count(fams.begin(), fams.end(), c.second.family), 1);
    pairs.insert(c.first.family + "+" + c.second.family);
    const int64_t T = c.joints.size(0), s = c.switch_frame, b = kSequentialBlend;
    EXPECT_LE(T, kMaxFrames);
    // Moving at the first's speed into the cross-fade and at the second's right after it: neither
    // stops, and the root's speed passes between the two within the blend without overshooting
    // either (by more than the gaits' own few % of sway).
    const double v1 = c.first.number("speed_mps"), v2 = c.second.number("speed_mps");
    EXPECT_NEAR(root_speed(c.joints, s - 6, s), v1, 0.1 * v1);
    EXPECT_NEAR(root_speed(c.joints, s + b - 1, s + b + 5), v2, 0.1 * v2);
    for (int64_t t = s - 1; t < s + b; ++t) {
      EXPECT_LE(root_speed(c.joints, t, t + 2), 1.1 * std::max(v1, v2)) << t;
      EXPECT_GE(root_speed(c.joints, t, t + 2), 0.9 * std::min(v1, v2)) << t;
    }
    // The bones keep their lengths, the feet stay on the floor, and the cross-fade drags no foot
    // (the same skating bound as the single clips').
    EXPECT_LT(max_bone_deviation(c.joints), 1e-3);
    EXPECT_GE(min_foot_height(c.joints), -0.01);
    EXPECT_LT(skating_ratio(c.joints), 0.05);
    EXPECT_LT(skating_ratio(c.joints.narrow(0, s - 5, b + 10)), 0.25) << "at most 5 of the 19 frames around the blend";
  }
  EXPECT_GE(pairs.size(), 5u) << "the pairs vary";
  const SequentialClip a = generate_moving_join_clip(4, 3), b = generate_moving_join_clip(4, 3);
  EXPECT_EQ(a.joints.to_vector(), b.joints.to_vector());
}

// `after`'s train list is `before`'s followed by `added` clips, the first of them `first` and its
// mirror M`first`.
void expect_train_list_appended(const fs::path& before, const fs::path& after, size_t added, const std::string& first) {
  const auto train = lines(after / "train.txt"), plain_train = lines(before / "train.txt");
  ASSERT_EQ(train.size(), plain_train.size() + added);
  EXPECT_TRUE(std::equal(plain_train.begin(), plain_train.end(), train.begin()));
  EXPECT_EQ(train[plain_train.size()], first);
  EXPECT_EQ(train[plain_train.size() + 1], "M" + first);
}

TEST(Synth, MovingJoinsAreTheLastSequentialClipsAndLeaveTheOthersAsTheyWere) {
  const fs::path four = temp_dir("seq_four"), six = temp_dir("seq_six_two_moving");
  SynthOptions opt;
  opt.seed = 21, opt.clips = 48, opt.sequential = 4, opt.transitions = true, opt.out = four.string();
  synthesize_corpus(opt);
  opt.sequential = 6, opt.moving_joins = 2, opt.out = six.string();
  synthesize_corpus(opt);
  expect_files_kept(four, six);
  const nlohmann::json labels = nlohmann::json::parse(slurp(six / "labels.json"));
  for (int64_t k = 0; k < 2; ++k) {
    const std::string id = "S00000" + std::to_string(4 + k);
    const SequentialClip c = generate_moving_join_clip(21, k);
    const nlohmann::json& l = labels.at("clips").at(id);
    EXPECT_EQ(l.at("family"), c.first.family + "+" + c.second.family);
    EXPECT_EQ(l.at("switch_frame"), c.switch_frame);
    const Tensor feats = read_npy_tensor((six / "new_joint_vecs" / (id + ".npy")).string());
    EXPECT_EQ(feats.shape(), (Shape{c.joints.size(0) - 1, kFeatures}));
    EXPECT_EQ(lines(six / "texts" / (id + ".txt")).size(), 5u) << "the sub-clips too";
  }
  opt.moving_joins = 7;
  testing::expect_error([&] { synthesize_corpus(opt); }, {"moving joins in [0, 6]", "got 7"});
  fs::remove_all(four);
  fs::remove_all(six);
}

TEST(Synth, SequentialClipsGoToTrainOnlyAndLeaveTheRestOfTheCorpusAsItWas) {
  const fs::path plain = temp_dir("plain"), seq = temp_dir("seq");
  SynthOptions opt;
  opt.seed = 21, opt.clips = 48, opt.out = plain.string();
  synthesize_corpus(opt);
  opt.sequential = 6, opt.out = seq.string();
  synthesize_corpus(opt);
  // Every single-clip file, Mean/Std and the val/test lists are unchanged.
  expect_files_kept(plain, seq);
  expect_train_list_appended(plain, seq, 12, "S000000");
  std::map<std::string, std::string> fam;
  for (const std::string& l : lines(seq / "families.txt")) fam[l.substr(0, l.find(' '))] = l.substr(l.find(' ') + 1);
  const nlohmann::json labels = nlohmann::json::parse(slurp(seq / "labels.json"));
  for (int64_t i = 0; i < 6; ++i) {
    char id[16];
    std::snprintf(id, sizeof id, "S%06lld", static_cast<long long>(i));
    const SequentialClip c = generate_sequential_clip(21, i);
    EXPECT_EQ(fam.at(id), c.first.family + "+" + c.second.family);
    const nlohmann::json& l = labels.at("clips").at(id);
    EXPECT_EQ(l.at("family"), fam.at(id));
    EXPECT_EQ(l.at("split"), "train");
    EXPECT_EQ(l.at("switch_frame"), c.switch_frame);
    EXPECT_EQ(l.at("first").at("family"), c.first.family);
    EXPECT_EQ(labels.at("clips").at(std::string("M") + id).at("mirror_of"), id);
    const Tensor feats = read_npy_tensor((seq / "new_joint_vecs" / (std::string(id) + ".npy")).string());
    EXPECT_EQ(feats.shape(), (Shape{c.joints.size(0) - 1, kFeatures}));
    const auto text = lines(seq / "texts" / (std::string(id) + ".txt"));
    ASSERT_EQ(text.size(), 3u);
    EXPECT_NE(text[0].find(" and then "), std::string::npos);
  }
  // The classifier's classes are single actions: it refuses the corpus, naming a two-action clip.
  train::ClassifierTrainOptions c;
  c.data = seq.string(), c.out = (seq / "clf.h5").string();
  try {
    train::train_classifier(c);
    ADD_FAILURE() << "train classifier accepted a corpus with two-action clips";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--sequential"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(seq / "clf.h5"));
  opt.two_person = true;
  EXPECT_THROW(synthesize_corpus(opt), Error);
  fs::remove_all(plain);
  fs::remove_all(seq);
}

// A between clip's files and labels in corpus `root`: its family "before+action+after", its
// action's frames, its mirror, its features, and three whole-clip captions whose transition frames
// are the neighbours and the cross-fades into them (trans_emb priors). (That a caption is the
// action's alone is not checked here: a single action's caption may itself read "... and then stops".)
void expect_between_clip_written(const fs::path& root, const nlohmann::json& labels, const std::string& id,
                                 const BetweenClip& c) {
  SCOPED_TRACE(id);
  const nlohmann::json& l = labels.at("clips").at(id);
  EXPECT_EQ(l.at("family"), c.before.family + "+" + c.action.family + "+" + c.after.family);
  EXPECT_EQ(l.at("action_start"), c.action_start);
  EXPECT_EQ(l.at("action_end"), c.action_end);
  EXPECT_EQ(l.at("action").at("family"), c.action.family);
  EXPECT_EQ(labels.at("clips").at("M" + id).at("mirror_of"), id);
  const Tensor feats = read_npy_tensor((root / "new_joint_vecs" / (id + ".npy")).string());
  EXPECT_EQ(feats.shape(), (Shape{c.joints.size(0) - 1, kFeatures}));
  const auto text = lines(root / "texts" / (id + ".txt"));
  ASSERT_EQ(text.size(), 3u);
  const std::string tr = "#transition=0:" + std::to_string(c.action_start + kSequentialBlend) + " " +
                         std::to_string(c.action_end) + ":" + std::to_string(c.joints.size(0));
  for (const std::string& t : text) {
    EXPECT_NE(t.find("#0.0#0.0"), std::string::npos) << t << ": the whole clip";
    EXPECT_EQ(t.substr(t.size() - std::min(t.size(), tr.size())), tr) << t;
  }
}

TEST(Synth, BetweenClipsShowAnActionBetweenTwoOthersCaptionedAsItAlone) {
  const auto& middles = between_families();
  EXPECT_EQ(std::count(middles.begin(), middles.end(), "sit_down"), 0) << "ends seated";
  EXPECT_EQ(std::count(middles.begin(), middles.end(), "stand_up"), 0) << "starts seated";
  EXPECT_EQ(std::count(middles.begin(), middles.end(), "jog"), 1);
  std::set<std::string> actions;
  for (int64_t i = 0; i < 16; ++i) {
    SCOPED_TRACE(i);
    const BetweenClip c = generate_between_clip(4, i);
    EXPECT_NE(c.before.family, c.action.family);
    EXPECT_NE(c.after.family, c.action.family);
    EXPECT_EQ(std::count(middles.begin(), middles.end(), c.action.family), 1);
    actions.insert(c.action.family);
    const int64_t T = c.joints.size(0);
    EXPECT_LE(T, kMaxFrames);
    // 5 to 20 frames of each neighbour beyond its cross-fade of kSequentialBlend frames.
    EXPECT_GE(c.action_start, kOtherActionExtra[0]);
    EXPECT_LE(c.action_start, kOtherActionExtra[1]);
    EXPECT_GE(T - c.action_end - kSequentialBlend, kOtherActionExtra[0]);
    EXPECT_LE(T - c.action_end - kSequentialBlend, kOtherActionExtra[1]);
    EXPECT_GE(c.action_end - c.action_start, 40 - kSequentialBlend);
    // Both the neighbour before and the action have come to rest before their cross-fades: the root
    // moves at most kRestSpeed over the 5 frames before each (a jog would move 0.6 m).
    for (int64_t s : {c.action_start, c.action_end}) {
      const float* r0 = c.joints.data() + std::max<int64_t>(0, s - 6) * kJoints * 3;
      const float* r1 = c.joints.data() + (s - 1) * kJoints * 3;
      EXPECT_LT(std::hypot(r1[0] - r0[0], r1[2] - r0[2]), 5 * kRestSpeed / kFps + 1e-5) << s;
    }
    EXPECT_LT(max_bone_deviation(c.joints), 1e-3);
    EXPECT_GE(min_foot_height(c.joints), -0.01);
    EXPECT_LT(skating_ratio(c.joints), 0.05);
    EXPECT_LT(max_acceleration(c.joints), 0.25);
  }
  EXPECT_GE(actions.size(), 8u) << "the actions vary";
  const BetweenClip a = generate_between_clip(4, 3), b = generate_between_clip(4, 3);
  EXPECT_EQ(a.joints.to_vector(), b.joints.to_vector());

  // In a corpus: train only, listed after the sequential clips, every other file kept.
  const fs::path plain = temp_dir("between_plain"), with = temp_dir("between");
  SynthOptions opt;
  opt.seed = 21, opt.clips = 48, opt.sequential = 2, opt.out = plain.string();
  synthesize_corpus(opt);
  opt.between = 3, opt.out = with.string();
  synthesize_corpus(opt);
  expect_files_kept(plain, with);
  expect_train_list_appended(plain, with, 6, "B000000");
  const nlohmann::json labels = nlohmann::json::parse(slurp(with / "labels.json"));
  EXPECT_TRUE(labels.at("clips").contains("MS000001")) << "the sequential clips' labels are kept";
  for (int64_t i = 0; i < 3; ++i)
    expect_between_clip_written(with, labels, "B00000" + std::to_string(i), generate_between_clip(21, i));
  opt.between = -1;
  testing::expect_error([&] { synthesize_corpus(opt); }, {"between clips >= 0", "got -1"});
  fs::remove_all(plain);
  fs::remove_all(with);
}

TEST(Synth, SeatedChangesSitOrStandQuicklyFromRestToRest) {
  const Body& b = body();
  for (int64_t i = 0; i < 8; ++i) {
    SCOPED_TRACE(i);
    for (bool up : {false, true}) {
      const Tensor j = seated_change(7, i, up);
      const int64_t T = j.size(0);
      EXPECT_GE(T, kSeatedChangeSeconds[0] * kFps + 2 * kSeatedChangeHold);
      EXPECT_LE(T, kSeatedChangeSeconds[1] * kFps + 2 * kSeatedChangeHold + 1);
      const float y0 = j.data()[1], y1 = j.data()[(T - 1) * kJoints * 3 + 1];
      const float stand = b.stand_root_y, seated = up ? y0 : y1, standing = up ? y1 : y0;
      // realize grounds the feet, which moves the pelvis by 0.3 mm here.
      EXPECT_NEAR(standing, stand, 1e-3);
      EXPECT_LT(seated, stand - 0.3f) << "the pelvis on the seat";
      EXPECT_NEAR(j.data()[0], 0.0f, 1e-6);
      EXPECT_NEAR(j.data()[2], 0.0f, 1e-6);
      EXPECT_LT(max_bone_deviation(j), 1e-3);
      EXPECT_GE(min_foot_height(j), -0.01);
      EXPECT_LT(max_acceleration(j), 0.25);
    }
    // Standing up is the same draw played backwards.
    const Tensor down = seated_change(7, i, false), up = seated_change(7, i, true);
    const int64_t T = down.size(0), per = kJoints * 3;
    ASSERT_EQ(up.size(0), T);
    for (int64_t t = 0; t < T; ++t)
      EXPECT_NEAR(up.data()[t * per + 1], down.data()[(T - 1 - t) * per + 1], 1e-6) << t;
  }
}

TEST(Synth, SeatedBetweenClipsChangePostureInTheirTransitionFrames) {
  const float stand = body().stand_root_y;
  auto pelvis_y = [](const BetweenClip& c, int64_t t) { return c.joints.data()[t * kJoints * 3 + 1]; };
  const auto& firsts = sequential_first_families();
  const auto& seconds = sequential_second_families();
  const auto& middles = between_families();
  std::set<std::string> befores, afters, actions;
  for (int64_t i = 0; i < 16; ++i) {
    SCOPED_TRACE(i);
    const BetweenClip c = generate_seated_between_clip(4, i);
    const int kind = static_cast<int>(i % 4);
    const std::string& act = c.action.family;
    const std::string want = kind == 0 ? "sit_down" : kind == 1 ? "stand_up" : "";
    if (want.empty()) {
      EXPECT_EQ(std::count(middles.begin(), middles.end(), act), 1) << act;
    } else {
      EXPECT_EQ(act, want);
    }
    if (kind == 2) {
      EXPECT_EQ(c.before.family, "sit_down");
    } else {
      EXPECT_EQ(std::count(firsts.begin(), firsts.end(), c.before.family), 1);
    }
    if (kind == 3) {
      EXPECT_EQ(c.after.family, "stand_up");
    } else {
      EXPECT_EQ(std::count(seconds.begin(), seconds.end(), c.after.family), 1);
    }
    EXPECT_NE(c.before.family, act);
    EXPECT_NE(c.after.family, act);
    befores.insert(c.before.family), afters.insert(c.after.family);
    if (kind >= 2) actions.insert(act);
    const int64_t T = c.joints.size(0), blend = kSequentialBlend;
    EXPECT_LE(T, kMaxFrames);
    EXPECT_LT(c.action_start, c.action_end);
    auto highest = [&](int64_t t0, int64_t t1) {
      float y = -1;
      for (int64_t t = t0; t < t1; ++t) y = std::max(y, pelvis_y(c, t));
      return y;
    };
    // The change of posture lies among the transition frames on its side: seated where it meets
    // the seated clip, standing where it meets the standing one (a neighbour's own frames may
    // crouch, as a squat's, so "standing" is the highest frame of a span).
    const bool change_after = kind == 0 || kind == 3;
    if (change_after) {
      EXPECT_GE(c.action_start, kOtherActionExtra[0]);
      EXPECT_LE(c.action_start, kOtherActionExtra[1]);
    } else {
      EXPECT_GE(T - c.action_end - blend, kOtherActionExtra[0]);
      EXPECT_LE(T - c.action_end - blend, kOtherActionExtra[1]);
    }
    if (kind == 0) {  // sit_down, then up again
      EXPECT_GT(pelvis_y(c, c.action_start), stand - 0.1f) << "standing before sitting down";
      EXPECT_LT(pelvis_y(c, c.action_end), stand - 0.3f);
      EXPECT_GT(highest(c.action_end, T), stand - 0.05f) << "up again after it";
    } else if (kind == 1) {  // a quick sit, then stand_up
      EXPECT_GT(highest(0, c.action_start), stand - 0.05f) << "standing before the quick sit";
      EXPECT_LT(pelvis_y(c, c.action_start + blend), stand - 0.3f);
      EXPECT_GT(pelvis_y(c, c.action_end), stand - 0.1f) << "standing after standing up";
    } else if (kind == 2) {  // seated, up, the action
      EXPECT_LT(pelvis_y(c, 0), stand - 0.3f) << "the sit_down's seated end";
      EXPECT_GT(pelvis_y(c, c.action_start + blend), stand - 0.05f) << "up before the action";
    } else {  // the action, a quick sit, seated
      EXPECT_GT(pelvis_y(c, c.action_end), stand - 0.1f) << "standing after the action";
      EXPECT_LT(pelvis_y(c, T - 1), stand - 0.3f) << "the stand_up's seated start";
    }
    EXPECT_LT(max_bone_deviation(c.joints), 1e-3);
    EXPECT_GE(min_foot_height(c.joints), -0.01);
    EXPECT_LT(skating_ratio(c.joints), 0.05);
    EXPECT_LT(max_acceleration(c.joints), 0.25);
  }
  EXPECT_GE(befores.size(), 4u) << "the neighbours vary";
  EXPECT_GE(afters.size(), 4u);
  EXPECT_GE(actions.size(), 4u);
  const BetweenClip a = generate_seated_between_clip(4, 5), b = generate_seated_between_clip(4, 5);
  EXPECT_EQ(a.joints.to_vector(), b.joints.to_vector());

  // In a corpus: train only, listed after the between clips, every other file kept, the quick
  // change among the transition frames.
  const fs::path plain = temp_dir("seated_plain"), with = temp_dir("seated");
  SynthOptions opt;
  opt.seed = 21, opt.clips = 48, opt.between = 2, opt.out = plain.string();
  synthesize_corpus(opt);
  opt.seated = 4, opt.out = with.string();
  synthesize_corpus(opt);
  expect_files_kept(plain, with);
  expect_train_list_appended(plain, with, 8, "G000000");
  const nlohmann::json labels = nlohmann::json::parse(slurp(with / "labels.json"));
  EXPECT_TRUE(labels.at("clips").contains("MB000001")) << "the between clips' labels are kept";
  for (int64_t i = 0; i < 4; ++i)
    expect_between_clip_written(with, labels, "G00000" + std::to_string(i), generate_seated_between_clip(21, i));
  opt.seated = -1;
  testing::expect_error([&] { synthesize_corpus(opt); }, {"seated clips >= 0", "got -1"});
  opt.seated = 1, opt.between = 0, opt.two_person = true;
  testing::expect_error([&] { synthesize_corpus(opt); }, {"--seated", "--two-person"});
  fs::remove_all(plain);
  fs::remove_all(with);
}

TEST(Synth, TransitionSubClipsCaptionEachActionWithTheFramesAroundTheSwitch) {
  const fs::path seq = temp_dir("seq_plain"), tr = temp_dir("seq_transitions");
  SynthOptions opt;
  opt.seed = 21, opt.clips = 48, opt.sequential = 6, opt.out = seq.string();
  synthesize_corpus(opt);
  opt.transitions = true, opt.out = tr.string();
  synthesize_corpus(opt);
  // Only the two-action clips' caption files change; the motions, lists and labels keep their bytes.
  const auto fa = folder_bytes(seq), fb = folder_bytes(tr);
  ASSERT_EQ(fa.size(), fb.size());
  for (const auto& [name, bytes] : fa) {
    ASSERT_TRUE(fb.count(name)) << name;
    const bool seq_text = name.rfind("texts/S", 0) == 0 || name.rfind("texts/MS", 0) == 0;
    EXPECT_EQ(bytes == fb.at(name), !seq_text) << name;
  }
  HumanMLOptions ho;
  const data::HumanMLDataset plain(seq.string(), "train", ho), with(tr.string(), "train", ho);
  std::map<std::string, std::pair<int64_t, std::string>> sub;  // sub-clip name -> length, caption
  for (int64_t i = 0; i < with.size(); ++i)
    if (with.name(i).find('_') != std::string::npos) sub[with.name(i)] = {with.length(i), with.texts(i)[0].caption};
  for (int64_t i = 0; i < 6; ++i) {
    char id[16];
    std::snprintf(id, sizeof id, "S%06lld", static_cast<long long>(i));
    const SequentialClip c = generate_sequential_clip(21, i);
    const int64_t frames = c.joints.size(0), s = c.switch_frame;
    for (const std::string& name : {std::string(id), std::string("M") + id}) {
      const auto before = lines(seq / "texts" / (name + ".txt")), text = lines(tr / "texts" / (name + ".txt"));
      ASSERT_EQ(text.size(), 5u) << name;
      EXPECT_TRUE(std::equal(before.begin(), before.end(), text.begin())) << name;  // the whole clip's three
      // Line 4: the first action, to `ext` frames past the cross-fade; line 5: from `ext` frames
      // before it to the end; ext in [5, 20], the same in both.
      auto field = [](const std::string& l, int k) {
        size_t a = 0;
        for (int j = 0; j < k; ++j) a = l.find('#', a) + 1;
        return l.substr(a, l.find('#', a) - a);
      };
      const int64_t end_a = static_cast<int64_t>(std::trunc(std::stod(field(text[3], 3)) * kFps));
      const int64_t from_b = static_cast<int64_t>(std::trunc(std::stod(field(text[4], 2)) * kFps));
      EXPECT_EQ(std::stod(field(text[3], 2)), 0.005) << name;
      const int64_t ext = end_a - s - kSequentialBlend;
      EXPECT_GE(ext, 5) << name;
      EXPECT_LE(ext, 20) << name;
      EXPECT_EQ(from_b, s - ext) << name;
      EXPECT_EQ(static_cast<int64_t>(std::trunc(std::stod(field(text[4], 3)) * kFps)), frames) << name;
      // Each one's transition frames: the cross-fade and the other action's.
      EXPECT_EQ(field(text[3], 4), "transition=" + std::to_string(s) + ":" + std::to_string(end_a)) << name;
      EXPECT_EQ(field(text[4], 4), "transition=" + std::to_string(from_b) + ":" + std::to_string(s + kSequentialBlend)) << name;
      EXPECT_EQ(text[3].find(" and then "), std::string::npos) << text[3];
      EXPECT_EQ(text[4].find(" and then "), std::string::npos) << text[4];
      // The loader makes each a sub-clip item of its own caption (the features have frames − 1 rows).
      int found = 0;
      for (const auto& [n, v] : sub) {
        if (n.size() <= name.size() || n.compare(n.size() - name.size() - 1, std::string::npos, "_" + name) != 0) continue;
        const bool is_a = v.second == field(text[3], 0), is_b = v.second == field(text[4], 0);
        EXPECT_TRUE(is_a || is_b) << n << ": " << v.second;
        if (is_a) { EXPECT_EQ(v.first, end_a) << n; }
        if (is_b) { EXPECT_EQ(v.first, frames - 1 - from_b) << n; }
        ++found;
      }
      EXPECT_EQ(found, 2) << name;
    }
  }
  EXPECT_EQ(with.size(), plain.size() + static_cast<int64_t>(sub.size()));
  EXPECT_EQ(sub.size(), 24u);
  opt.sequential = 0;
  testing::expect_error([&] { synthesize_corpus(opt); }, {"--transitions", "--sequential"});
  fs::remove_all(seq);
  fs::remove_all(tr);
}

}  // namespace
}  // namespace pm::data::synth
