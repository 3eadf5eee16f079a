// Writing the procedural corpus (see corpus.h). Clips are generated in batches: within a batch,
// parallel over clips (each clip's numbers come from its own counter-based stream and each writes
// its own files, so the output does not depend on the thread count); between batches, progress is
// reported on the calling thread. Mean/Std are computed once at the end, over the train clips in
// id order.
#include "data/synth/corpus.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "data/motion_repr.h"
#include "data/npy.h"
#include "data/skeleton.h"
#include "data/synth/captions.h"
#include "data/synth/families.h"
#include "data/synth/kinematics.h"
#include "data/synth/sequential.h"
#include "tensor/check.h"
#include "tensor/parallel.h"

namespace pm::data::synth {
namespace {

namespace fs = std::filesystem;

// Streams of the per-clip generators other than the motion itself.
constexpr uint64_t kCaptionKey = 0x6361707469306e73ull;
constexpr uint64_t kSplitKey = 0x73706c6974733031ull;
constexpr uint64_t kSequentialKey = 0x5365717565303031ull;
constexpr uint64_t kTransitionKey = 0x5472616e73303031ull;
constexpr uint64_t kBetweenKey = 0x4265747765656e31ull;
constexpr uint64_t kSeatedKey = 0x5365617465643031ull;
constexpr int64_t kBatch = 64;

std::string clip_id(int64_t i) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "%06lld", static_cast<long long>(i));
  return buf;
}

// "000123" or its mirror "M000123".
std::string clip_name(int64_t i, bool mirror) {
  std::string id = clip_id(i);
  if (mirror) id.insert(id.begin(), 'M');
  return id;
}

void write_text(const fs::path& path, const std::string& text) {
  std::ofstream f(path, std::ios::binary);
  PM_CHECK(f.good(), "synth: cannot write ", path.string());
  f << text;
  PM_CHECK(f.good(), "synth: write failed for ", path.string());
}

void make_dir(const fs::path& p) {
  std::error_code ec;
  fs::create_directories(p, ec);
  PM_CHECK(!ec, "synth: cannot create folder ", p.string(), ": ", ec.message());
}

std::string json_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

std::string json_number(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

std::string label_json(const MotionLabel& l, const std::string& split, int64_t frames, const std::string& mirror_of) {
  std::ostringstream o;
  o << "{\"family\": " << json_string(l.family) << ", \"split\": " << json_string(split) << ", \"frames\": " << frames;
  o << ", \"mirror_of\": " << (mirror_of.empty() ? "null" : json_string(mirror_of));
  o << ", \"overlay\": " << (l.overlay.empty() ? "null" : json_string(l.overlay));
  if (!l.overlay.empty()) o << ", \"overlay_side\": " << json_string(l.overlay_side);
  o << ", \"params\": {";
  bool first = true;
  for (const auto& [k, v] : l.words) o << (first ? "" : ", ") << json_string(k) << ": " << json_string(v), first = false;
  for (const auto& [k, v] : l.numbers) o << (first ? "" : ", ") << json_string(k) << ": " << json_number(v), first = false;
  o << "}}";
  return o.str();
}

// A caption's time range in frames; [0, 0) is the whole clip (HumanML3D's "#0.0#0.0"). `transition`:
// the clip's frames in it that show a neighbouring action ([from, to) pairs), for trans_emb priors.
struct FrameRange {
  int64_t from = 0, to = 0;
  std::vector<std::pair<int64_t, int64_t>> transition;
};

// HumanML3D caption lines: "caption#tokens#from#to", the range in seconds. A sub-clip's times are
// written a tenth of a frame past its frames, so the loader's trunc(seconds · fps) gives them back.
// Transition frames follow in a fifth field, "#transition=a:b c:d" (data::TextLine), which the original's
// reader ignores.
std::string caption_lines(const std::vector<std::string>& captions, const std::vector<FrameRange>& ranges = {}) {
  std::string out;
  for (size_t i = 0; i < captions.size(); ++i) {
    const FrameRange r = i < ranges.size() ? ranges[i] : FrameRange{};
    char times[64] = "0.0#0.0";
    if (r.to > 0)
      std::snprintf(times, sizeof times, "%.3f#%.3f", (static_cast<double>(r.from) + 0.1) / kFps,
                    (static_cast<double>(r.to) + 0.1) / kFps);
    std::string transition;
    for (const auto& [a, b] : r.transition)
      transition += (transition.empty() ? "#transition=" : " ") + std::to_string(a) + ":" + std::to_string(b);
    out += captions[i] + "#" + token_line(captions[i]) + "#" + times + transition + "\n";
  }
  return out;
}

// Runs f(i) for i in [0, n) in batches, parallel within a batch, reporting progress between them.
template <class F>
void batched(int64_t n, const ProgressFn& progress, F&& f) {
  for (int64_t lo = 0; lo < n; lo += kBatch) {
    const int64_t hi = std::min(n, lo + kBatch);
    // One clip per task: clips differ in length and family, and each writes only its own files.
    parallel_for(hi - lo, 1, [&](int64_t a, int64_t b) {
      for (int64_t i = lo + a; i < lo + b; ++i) f(i);
    });
    if (progress) progress(hi, n);
  }
}

struct ThreadScope {
  int saved;
  explicit ThreadScope(int n) : saved(num_threads()) {
    if (n > 0) set_num_threads(n);
  }
  ~ThreadScope() { set_num_threads(saved); }
};

// One clip's three files (canonical joints, features, captions), mirrored when `mirror`; returns
// the features.
Tensor write_clip_files(const fs::path& root, const std::string& id, const Tensor& world_joints,
                        const std::vector<std::string>& captions, bool mirror, const std::vector<FrameRange>& ranges = {}) {
  const Tensor joints = mirror ? mirror_joints(world_joints) : world_joints;
  Tensor canonical;
  Tensor feats = joints_to_features(joints, FeatureOptions{}, &canonical);
  write_npy((root / "new_joints" / (id + ".npy")).string(), canonical);
  write_npy((root / "new_joint_vecs" / (id + ".npy")).string(), feats);
  std::vector<std::string> text = captions;
  if (mirror)
    for (std::string& c : text) c = mirror_caption(c);
  write_text(root / "texts" / (id + ".txt"), caption_lines(text, ranges));
  return feats;
}

// labels.json's entries, one per line, each ending ",\n" but the last, which ends "\n".
std::string json_entries(const std::vector<std::string>& entries) {
  std::string out;
  for (size_t k = 0; k < entries.size(); ++k) out += entries[k] + (k + 1 < entries.size() ? ",\n" : "\n");
  return out;
}

// Appends clips <prefix><id> (and their mirrors M<prefix><id>) to the train list and families, and
// their labels.json entries to `labels_out`.
void list_train_clips(const std::string& prefix, const std::vector<std::string>& family, int copies,
                      const std::vector<std::string>& labels, std::string& train_list, std::string& families,
                      std::vector<std::string>& labels_out) {
  for (size_t i = 0; i < family.size(); ++i)
    for (int m = 0; m < copies; ++m) {
      const std::string id = (m ? "M" : "") + prefix + clip_id(static_cast<int64_t>(i));
      train_list += id + "\n";
      families += id + " " + family[i] + "\n";
    }
  labels_out.insert(labels_out.end(), labels.begin(), labels.end());
}

// The sequential clips' files; their ids are appended to the train list and families, their
// labels.json entries to `labels_out`.
void write_sequential(const SynthOptions& opt, std::string& train_list, std::string& families,
                      std::vector<std::string>& labels_out) {
  const fs::path root(opt.out);
  const int64_t n = opt.sequential;
  const int copies = opt.mirrors ? 2 : 1;
  std::vector<std::string> labels(n * copies), family(n);
  const int64_t first_moving = n - opt.moving_joins;  // the last moving_joins clips join locomotions in motion
  batched(n, {}, [&](int64_t i) {
    const SequentialClip clip =
        i < first_moving ? generate_sequential_clip(opt.seed, i) : generate_moving_join_clip(opt.seed, i - first_moving);
    family[i] = clip.first.family + "+" + clip.second.family;
    Rng cap_rng(opt.seed ^ kCaptionKey ^ kSequentialKey, static_cast<uint64_t>(i));
    std::vector<std::string> caps = make_sequential_captions(clip, cap_rng, 3);
    std::vector<FrameRange> ranges(caps.size());
    const int64_t frames = clip.joints.size(0);
    if (opt.transitions) {
      // Two sub-clips, as BABEL's "action + transition" and "transition + action" items: each action
      // under its own caption with the frames around the cross-fade (the blend and `ext` more on
      // each side, 15 to 30 frames, about a DoubleTake handshake) at its end or start.
      Rng ext_rng(opt.seed ^ kTransitionKey, static_cast<uint64_t>(i));
      const int64_t ext = ext_rng.integer(kOtherActionExtra[0], kOtherActionExtra[1]);
      const int64_t s = clip.switch_frame;
      // Their transition frames are the cross-fade and the other action's.
      const int64_t end1 = std::min(frames, s + kSequentialBlend + ext), start2 = std::max<int64_t>(0, s - ext);
      caps.push_back(make_captions(clip.first, cap_rng, 1)[0]);
      ranges.push_back({0, end1, {{s, end1}}});
      caps.push_back(make_captions(clip.second, cap_rng, 1)[0]);
      ranges.push_back({start2, frames, {{start2, s + kSequentialBlend}}});
    }
    const std::string base = "S" + clip_id(i);
    for (int m = 0; m < copies; ++m) {
      const std::string id = (m ? "M" : "") + base;
      write_clip_files(root, id, clip.joints, caps, m != 0, ranges);
      const MotionLabel a = m ? mirror_label(clip.first) : clip.first, b = m ? mirror_label(clip.second) : clip.second;
      labels[i * copies + m] = json_string(id) + ": {\"family\": " + json_string(family[i]) +
                               ", \"split\": \"train\", \"frames\": " + std::to_string(frames) +
                               ", \"mirror_of\": " + (m ? json_string(base) : "null") +
                               ", \"switch_frame\": " + std::to_string(clip.switch_frame) +
                               ", \"first\": " + label_json(a, "train", clip.switch_frame, "") +
                               ", \"second\": " + label_json(b, "train", frames - clip.switch_frame, "") + "}";
    }
  });
  list_train_clips("S", family, copies, labels, train_list, families, labels_out);
}

// Between clips' files (ids <prefix>000000..., mirrors M<prefix>000000...), listed and labelled as
// write_sequential's: each captioned as its middle action alone. `n` clips of `generate`, their
// captions drawn from streams keyed by `caption_key`.
void write_between(const SynthOptions& opt, int64_t n, const std::string& prefix, uint64_t caption_key,
                   BetweenClip (*generate)(uint64_t, int64_t), std::string& train_list, std::string& families,
                   std::vector<std::string>& labels_out) {
  const fs::path root(opt.out);
  const int copies = opt.mirrors ? 2 : 1;
  std::vector<std::string> labels(n * copies), family(n);
  batched(n, {}, [&](int64_t i) {
    const BetweenClip clip = generate(opt.seed, i);
    family[i] = clip.before.family + "+" + clip.action.family + "+" + clip.after.family;
    Rng cap_rng(opt.seed ^ kCaptionKey ^ caption_key, static_cast<uint64_t>(i));
    const std::vector<std::string> caps = make_captions(clip.action, cap_rng, 3);
    const int64_t frames = clip.joints.size(0);
    // Whole-clip captions whose transition frames are the neighbours and the cross-fades into them.
    const std::vector<FrameRange> ranges(
        caps.size(), FrameRange{0, 0, {{0, clip.action_start + kSequentialBlend}, {clip.action_end, frames}}});
    const std::string base = prefix + clip_id(i);
    for (int m = 0; m < copies; ++m) {
      const std::string id = (m ? "M" : "") + base;
      write_clip_files(root, id, clip.joints, caps, m != 0, ranges);
      const MotionLabel& a = clip.action;
      labels[i * copies + m] = json_string(id) + ": {\"family\": " + json_string(family[i]) +
                               ", \"split\": \"train\", \"frames\": " + std::to_string(frames) +
                               ", \"mirror_of\": " + (m ? json_string(base) : "null") +
                               ", \"action_start\": " + std::to_string(clip.action_start) +
                               ", \"action_end\": " + std::to_string(clip.action_end) +
                               ", \"before\": " + json_string(clip.before.family) +
                               ", \"action\": " + label_json(m ? mirror_label(a) : a, "train", clip.action_end - clip.action_start, "") +
                               ", \"after\": " + json_string(clip.after.family) + "}";
    }
  });
  list_train_clips(prefix, family, copies, labels, train_list, families, labels_out);
}

void write_single(const SynthOptions& opt, const ProgressFn& progress) {
  const fs::path root(opt.out);
  for (const char* d : {"new_joints", "new_joint_vecs", "texts"}) make_dir(root / d);
  const int64_t n = opt.clips;
  const int copies = opt.mirrors ? 2 : 1;
  std::vector<std::string> split(n), labels(n * copies);
  std::vector<std::string> family(n);
  std::vector<Tensor> features(n * copies);
  batched(n, progress, [&](int64_t i) {
    const SynthClip clip = generate_clip(opt.seed, i);
    Rng split_rng(opt.seed ^ kSplitKey, static_cast<uint64_t>(i));
    const float u = split_rng.uniform();
    // HumanML3D's proportions: 80 % train, 5 % val, 15 % test.
    split[i] = u < 0.80f ? "train" : u < 0.85f ? "val" : "test";
    family[i] = clip.label.family;
    Rng cap_rng(opt.seed ^ kCaptionKey, static_cast<uint64_t>(i));
    const std::vector<std::string> caps = make_captions(clip.label, cap_rng, 3);
    for (int m = 0; m < copies; ++m) {
      const std::string id = clip_name(i, m != 0);
      const Tensor feats = write_clip_files(root, id, clip.joints, caps, m != 0);
      const MotionLabel lab = m ? mirror_label(clip.label) : clip.label;
      labels[i * copies + m] = json_string(id) + ": " + label_json(lab, split[i], clip.joints.size(0), m ? clip_id(i) : "");
      if (split[i] == "train") features[i * copies + m] = feats;
    }
  });
  std::vector<Tensor> train;
  for (const Tensor& f : features)
    if (f.defined()) train.push_back(f);
  PM_CHECK(!train.empty(), "synth: no train clips (clips = ", n, "); use more clips");
  const auto [mean, std] = mean_std(train);
  write_npy((root / "Mean.npy").string(), mean);
  write_npy((root / "Std.npy").string(), std);

  std::string lists[3], fam;
  for (int64_t i = 0; i < n; ++i) {
    const int s = split[i] == "train" ? 0 : split[i] == "val" ? 1 : 2;
    for (int m = 0; m < copies; ++m) {
      lists[s] += clip_name(i, m != 0) + "\n";
      fam += clip_name(i, m != 0) + " " + family[i] + "\n";
    }
  }
  if (opt.sequential > 0) write_sequential(opt, lists[0], fam, labels);
  if (opt.between > 0) write_between(opt, opt.between, "B", kBetweenKey, generate_between_clip, lists[0], fam, labels);
  if (opt.seated > 0)
    write_between(opt, opt.seated, "G", kSeatedKey, generate_seated_between_clip, lists[0], fam, labels);
  write_text(root / "train.txt", lists[0]);
  write_text(root / "val.txt", lists[1]);
  write_text(root / "test.txt", lists[2]);
  write_text(root / "train_val.txt", lists[0] + lists[1]);
  write_text(root / "all.txt", lists[0] + lists[1] + lists[2]);
  write_text(root / "families.txt", fam);
  std::string json = "{\n\"format\": 1,\n\"fps\": 20,\n\"families\": [";
  for (size_t k = 0; k < family_names().size(); ++k) json += (k ? ", " : "") + json_string(family_names()[k]);
  json += "],\n\"clips\": {\n";
  json += json_entries(labels) + "}\n}\n";
  write_text(root / "labels.json", json);
}

// Yaw (about +Y) that takes the xz directions of `world` frame 0 onto those of `canon` frame 0,
// from all joints relative to the root: the canonicalisation's rotation, read off its result.
float canonical_yaw(const Tensor& world, const Tensor& canon) {
  const float* w = world.data();
  const float* c = canon.data();
  double s = 0, k = 0;
  for (int j = 1; j < kJoints; ++j) {
    const double ax = w[3 * j] - w[0], az = w[3 * j + 2] - w[2];
    const double bx = c[3 * j] - c[0], bz = c[3 * j + 2] - c[2];
    s += az * bx - ax * bz;
    k += ax * bx + az * bz;
  }
  return static_cast<float>(std::atan2(s, k));
}

Tensor canon_vector(float yaw, float tx, float tz) {
  // R rotates world -> this person's canonical frame; rows 0 and 1 of the yaw matrix
  // [[c, 0, s], [0, 1, 0], [-s, 0, c]] (yaw_rotate's convention), then the translation.
  const float c = std::cos(yaw), s = std::sin(yaw);
  return Tensor::from_vector(Shape{9}, {c, 0, s, 0, 1, 0, tx, 0, tz});
}

void write_two_person(const SynthOptions& opt, const ProgressFn& progress) {
  const fs::path root(opt.out);
  const char* split_names[3] = {"train", "validation", "test"};
  for (const char* s : split_names)
    for (const char* d : {"new_joint_vecs", "new_joints", "canon_data", "text"}) make_dir(root / d / s);
  const int64_t counts[3] = {opt.train_pairs, opt.val_pairs, opt.test_pairs};
  const int64_t n = counts[0] + counts[1] + counts[2];
  std::vector<std::string> labels(n);
  std::vector<Tensor> features(n * 4);
  batched(n, progress, [&](int64_t i) {
    const int sp = i < counts[0] ? 0 : i < counts[0] + counts[1] ? 1 : 2;
    const std::string seq = "synth_" + clip_id(i);
    const SynthPair pair = generate_pair(opt.seed, i);
    const int copies = opt.mirrors ? 2 : 1;
    for (int m = 0; m < copies; ++m) {
      Tensor w[2], canon[2], feats[2];
      float yaw[2], ox[2], oz[2];
      for (int p = 0; p < 2; ++p) {
        w[p] = m ? mirror_joints(pair.joints[p]) : pair.joints[p];
        feats[p] = joints_to_features(w[p], FeatureOptions{}, &canon[p]);
        yaw[p] = canonical_yaw(w[p], canon[p]);
        ox[p] = w[p].data()[0], oz[p] = w[p].data()[2];
      }
      // World frame for the canon: person 0's canonical axes, origin at the pair's midpoint.
      const float mx = 0.5f * (ox[0] + ox[1]), mz = 0.5f * (oz[0] + oz[1]);
      for (int p = 0; p < 2; ++p) {
        const V3 t = yaw_rotate(V3{ox[p] - mx, 0, oz[p] - mz}, yaw[0]);
        const std::string name = seq + "_p" + std::to_string(p) + (m ? "_M" : "");
        write_npy((root / "new_joint_vecs" / split_names[sp] / (name + ".npy")).string(), feats[p]);
        write_npy((root / "new_joints" / split_names[sp] / (name + ".npy")).string(), canon[p]);
        write_npy((root / "canon_data" / split_names[sp] / (name + ".npy")).string(),
                  canon_vector(yaw[p] - yaw[0], t.x, t.z));
        if (sp == 0) features[i * 4 + m * 2 + p] = feats[p];
      }
    }
    Rng cap_rng(opt.seed ^ kCaptionKey ^ 0x7777, static_cast<uint64_t>(i));
    std::string text;
    for (const std::string& c : make_pair_captions(pair.label, cap_rng, 5)) text += c + "\n";
    write_text(root / "text" / split_names[sp] / (seq + "_p0.txt"), text);
    labels[i] = json_string(seq) + ": " + label_json(pair.label, split_names[sp], pair.joints[0].size(0), "");
  });
  std::vector<Tensor> train;
  for (const Tensor& f : features)
    if (f.defined()) train.push_back(f);
  if (!train.empty()) {
    const auto [mean, std] = mean_std(train);
    write_npy((root / "Mean.npy").string(), mean);
    write_npy((root / "Std.npy").string(), std);
  }
  std::string json = "{\n\"format\": 1,\n\"fps\": 20,\n\"interactions\": [";
  for (size_t k = 0; k < interaction_names().size(); ++k) json += (k ? ", " : "") + json_string(interaction_names()[k]);
  json += "],\n\"sequences\": {\n" + json_entries(labels) + "}\n}\n";
  write_text(root / "labels.json", json);
}

}  // namespace

void synthesize_corpus(const SynthOptions& opt, const ProgressFn& progress) {
  PM_CHECK(!opt.out.empty(), "synth: an output folder is required (--out DIR)");
  PM_CHECK(opt.threads >= 0, "synth: threads must be >= 0, got ", opt.threads);
  ThreadScope threads(opt.threads);
  if (opt.two_person) {
    PM_CHECK(opt.sequential == 0 && opt.moving_joins == 0 && opt.between == 0 && opt.seated == 0,
             "synth: --sequential, --moving-joins, --between and --seated add single-person clips; they do not "
             "combine with --two-person");
    PM_CHECK(opt.train_pairs >= 1 && opt.val_pairs >= 0 && opt.test_pairs >= 0,
             "synth: expected train pairs >= 1 and val/test pairs >= 0, got ", opt.train_pairs, "/", opt.val_pairs, "/",
             opt.test_pairs);
    write_two_person(opt, progress);
  } else {
    PM_CHECK(opt.clips >= 1, "synth: expected clips >= 1, got ", opt.clips);
    PM_CHECK(opt.sequential >= 0, "synth: expected sequential clips >= 0, got ", opt.sequential);
    PM_CHECK(opt.between >= 0, "synth: expected between clips >= 0, got ", opt.between);
    PM_CHECK(opt.seated >= 0, "synth: expected seated clips >= 0, got ", opt.seated);
    PM_CHECK(opt.moving_joins >= 0 && opt.moving_joins <= opt.sequential, "synth: expected moving joins in [0, ",
             opt.sequential, "] (they are some of the --sequential clips), got ", opt.moving_joins);
    PM_CHECK(!opt.transitions || opt.sequential > 0, "synth: --transitions captions the two-action clips' actions; it "
             "needs --sequential N with N > 0");
    write_single(opt, progress);
  }
}

}  // namespace pm::data::synth
