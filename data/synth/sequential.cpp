// Two-action clips (see sequential.h).
#include "data/synth/sequential.h"

#include <algorithm>
#include <cmath>
#include <optional>

#include "data/skeleton.h"
#include "data/synth/captions.h"
#include "tensor/check.h"

namespace pm::data::synth {
namespace {

// Streams of the sequential clips, disjoint from the single clips' (which use the corpus seed
// itself with the clip index as the stream).
constexpr uint64_t kPickKey = 0x7365717069636b31ull;
constexpr uint64_t kFirstKey = 0x7365716669727331ull;
constexpr uint64_t kSecondKey = 0x7365717365636f6eull;
constexpr uint64_t kMovingPickKey = 0x6d6f767069636b31ull;
constexpr uint64_t kMovingFirstKey = 0x6d6f766669727331ull;
constexpr uint64_t kMovingSecondKey = 0x6d6f767365636f6eull;
constexpr uint64_t kBetweenPickKey = 0x6274777069636b31ull;
constexpr uint64_t kBetweenBeforeKey = 0x6274776265663031ull;
constexpr uint64_t kBetweenActionKey = 0x6274776163743031ull;
constexpr uint64_t kBetweenAfterKey = 0x6274776166743031ull;
constexpr uint64_t kSeatedPickKey = 0x7374647069636b31ull;
constexpr uint64_t kSeatedBeforeKey = 0x7374646265663031ull;
constexpr uint64_t kSeatedActionKey = 0x7374646163743031ull;
constexpr uint64_t kSeatedChangeKey = 0x73746463686e6731ull;
constexpr uint64_t kSeatedAfterKey = 0x7374646166743031ull;
constexpr float kMaxFeetGap = 0.1f;  // m, moving joins: a foot's distance between the two clips' poses
constexpr int kAttempts = 256;  // clip draws per pair of families before the pair is drawn again

// Heading (yaw, yaw_rotate's convention: +Z is 0) of frame t: forward = up × (right − left) from
// the hips and the shoulders, as HumanML3D's face direction.
float heading_at(const Tensor& joints, int64_t t) {
  const float* p = joints.data() + t * kJoints * 3;
  auto x = [&](int j) { return p[3 * j]; };
  auto z = [&](int j) { return p[3 * j + 2]; };
  const float ax = (x(kRightHip) - x(kLeftHip)) + (x(kRightShoulder) - x(kLeftShoulder));
  const float az = (z(kRightHip) - z(kLeftHip)) + (z(kRightShoulder) - z(kLeftShoulder));
  return std::atan2(az, -ax);  // forward = (az, 0, −ax)
}

// Drops a leading subject ("a man waves" -> "waves"); a caption without one is kept whole.
std::string verb_phrase(const std::string& caption) {
  for (const char* s : {"a person ", "someone ", "a man ", "a woman ", "the person ", "a figure ", "a human "}) {
    const std::string p(s);
    if (caption.compare(0, p.size(), p) == 0) return caption.substr(p.size());
  }
  return caption;
}

}  // namespace

const std::vector<std::string>& sequential_first_families() {
  static const std::vector<std::string> f = [] {
    std::vector<std::string> out;
    for (const std::string& n : family_names())
      if (n != "sit_down") out.push_back(n);
    return out;
  }();
  return f;
}

bool ends_at_rest(const Tensor& joints) {
  PM_CHECK(joints.ndim() == 3 && joints.size(1) == kJoints && joints.size(2) == 3 && joints.size(0) >= kRestFrames + 1,
           "ends_at_rest: expected (T > ", kRestFrames, ", 22, 3) joints, got ", joints.shape().str());
  const int64_t T = joints.size(0), per = kJoints * 3;
  for (int64_t t = T - kRestFrames; t < T; ++t) {
    const float* a = joints.data() + (t - 1) * per;
    const float* b = joints.data() + t * per;
    if (std::hypot(b[0] - a[0], b[2] - a[2]) * static_cast<float>(kFps) > kRestSpeed) return false;
  }
  return true;
}

const std::vector<std::string>& sequential_second_families() {
  static const std::vector<std::string> f = [] {
    std::vector<std::string> out;
    for (const std::string& n : family_names())
      if (n != "stand_up") out.push_back(n);
    return out;
  }();
  return f;
}

Tensor join_actions(const Tensor& first, const Tensor& second, int64_t blend, JoinAnchor anchor) {
  PM_CHECK(first.ndim() == 3 && second.ndim() == 3 && first.size(1) == kJoints && second.size(1) == kJoints &&
               first.size(2) == 3 && second.size(2) == 3,
           "join_actions: expected two (T, 22, 3) joint tensors, got ", first.shape().str(), " and ",
           second.shape().str());
  const int64_t t1 = first.size(0), t2 = second.size(0);
  PM_CHECK(blend >= 0 && blend <= t1 && blend <= t2, "join_actions: a blend of ", blend, " frames needs clips at least "
           "that long, got ", t1, " and ", t2);
  const int64_t per = kJoints * 3, n = t1 + t2 - blend;
  // The second action turned to the first's heading and moved to its root position, on its last
  // frame (at rest, the same as the cross-fade's first) or the cross-fade's first (in motion, where
  // the two clips' overlapping frames are the same instants).
  const int64_t anchor_t = anchor == JoinAnchor::kLastFrame ? t1 - 1 : t1 - blend;
  const float yaw = heading_at(first, anchor_t) - heading_at(second, 0);
  const float* f_end = first.data() + anchor_t * per;
  const float* s0 = second.data();
  Tensor placed = Tensor::zeros(second.shape());
  for (int64_t t = 0; t < t2; ++t)
    for (int j = 0; j < kJoints; ++j) {
      const float* p = second.data() + (t * kJoints + j) * 3;
      const V3 v = yaw_rotate(V3{p[0] - s0[0], p[1], p[2] - s0[2]}, yaw);
      float* q = placed.data() + (t * kJoints + j) * 3;
      q[0] = v.x + f_end[0], q[1] = v.y, q[2] = v.z + f_end[2];
    }
  Tensor out = Tensor::zeros(Shape{n, kJoints, 3});
  float* o = out.data();
  std::copy(first.data(), first.data() + (t1 - blend) * per, o);
  auto at = [](const float* p, int j) { return V3{p[3 * j], p[3 * j + 1], p[3 * j + 2]}; };
  V3 moving_root{};  // kBlendStart: the blended root, integrated from the two clips' root velocities
  for (int64_t k = 0; k < blend; ++k) {
    // Weights strictly inside (0, 1): the first and the last blended frame are neither clip alone.
    const float w = smoothstep(static_cast<float>(k + 1) / static_cast<float>(blend + 1));
    const float* a = first.data() + (t1 - blend + k) * per;
    const float* b = placed.data() + k * per;
    float* q = o + (t1 - blend + k) * per;
    // The root moves linearly; every bone turns from one pose's direction to the other's and keeps
    // its length (parents come before their children in the joint order). In motion the root's
    // velocity is the one interpolated instead: interpolating two paths that part at different
    // speeds would overshoot both.
    V3 root = lerp(at(a, 0), at(b, 0), w);
    if (anchor == JoinAnchor::kBlendStart) {
      if (k > 0) {
        const V3 step = lerp(at(a, 0) - at(a - per, 0), at(b, 0) - at(b - per, 0), w);
        root.x = moving_root.x + step.x, root.z = moving_root.z + step.z;
      }
      moving_root = root;
    }
    q[0] = root.x, q[1] = root.y, q[2] = root.z;
    for (int j = 1; j < kJoints; ++j) {
      const int p = kParents[static_cast<size_t>(j)];
      const V3 da = at(a, j) - at(a, p), db = at(b, j) - at(b, p);
      V3 d = lerp(da, db, w);
      const float len = norm(d);
      d = len > 1e-6f ? d * (norm(da) / len) : da;
      const V3 v = at(q, p) + d;
      q[3 * j] = v.x, q[3 * j + 1] = v.y, q[3 * j + 2] = v.z;
    }
    // Turning the leg bones can sink a foot: the frame is moved vertically so that its lowest foot
    // joint is as high as the two poses' lowest, interpolated.
    auto lowest = [](const float* p) {
      float y = p[3 * kLeftAnkle + 1];
      for (int j : {kRightAnkle, kLeftFoot, kRightFoot}) y = std::min(y, p[3 * j + 1]);
      return y;
    };
    const float lift = (1 - w) * lowest(a) + w * lowest(b) - lowest(q);
    for (int j = 0; j < kJoints; ++j) q[3 * j + 1] += lift;
  }
  std::copy(placed.data() + blend * per, placed.data() + t2 * per, o + t1 * per);
  if (anchor == JoinAnchor::kBlendStart && blend > 0) {
    // The rest of the second action continues from where the integrated root left it.
    const float* b_last = placed.data() + (blend - 1) * per;
    const float dx = moving_root.x - b_last[0], dz = moving_root.z - b_last[2];
    for (int64_t t = t1; t < n; ++t)
      for (int j = 0; j < kJoints; ++j) o[(t * kJoints + j) * 3] += dx, o[(t * kJoints + j) * 3 + 2] += dz;
  }
  return out;
}

SequentialClip generate_sequential_clip(uint64_t seed, int64_t index) {
  const auto& firsts = sequential_first_families();
  const auto& seconds = sequential_second_families();
  Rng pick(seed ^ kPickKey, static_cast<uint64_t>(index));
  for (int round = 0;; ++round) {
    PM_CHECK(round < 64, "synth: no two actions fit in ", kMaxFrames, " frames for sequential clip ", index);
    const std::string& a = firsts[static_cast<size_t>(pick.integer(0, static_cast<int>(firsts.size()) - 1))];
    const std::string& b = seconds[static_cast<size_t>(pick.integer(0, static_cast<int>(seconds.size()) - 1))];
    if (a == b) continue;
    for (int k = 0; k < kAttempts; ++k) {
      const uint64_t stream = static_cast<uint64_t>(index) * kAttempts + static_cast<uint64_t>(k);
      SynthClip c1 = generate_family_clip(a, seed ^ kFirstKey, static_cast<int64_t>(stream));
      if (!ends_at_rest(c1.joints)) continue;  // a locomotion that keeps going to its last frame
      SynthClip c2 = generate_family_clip(b, seed ^ kSecondKey, static_cast<int64_t>(stream));
      if (c1.joints.size(0) + c2.joints.size(0) - kSequentialBlend > kMaxFrames) continue;
      SequentialClip s;
      s.joints = join_actions(c1.joints, c2.joints, kSequentialBlend);
      s.first = std::move(c1.label), s.second = std::move(c2.label);
      s.switch_frame = c1.joints.size(0) - kSequentialBlend;
      return s;
    }
  }
}

const std::vector<std::string>& moving_join_families() {
  static const std::vector<std::string> f = {"walk", "jog", "run"};
  return f;
}

namespace {

// How far the feet of frame ta of `a` are from those of frame tb of `b`, each relative to its root
// in its heading frame (m, the larger of the two feet's distances).
float feet_gap(const Tensor& a, int64_t ta, const Tensor& b, int64_t tb) {
  auto rel = [](const Tensor& j, int64_t t, int foot) {
    const float* p = j.data() + t * kJoints * 3;
    const V3 d{p[3 * foot] - p[0], p[3 * foot + 1] - p[1], p[3 * foot + 2] - p[2]};
    return yaw_rotate(d, -heading_at(j, t));
  };
  float gap = 0;
  for (int foot : {kLeftFoot, kRightFoot}) gap = std::max(gap, norm(rel(a, ta, foot) - rel(b, tb, foot)));
  return gap;
}

}  // namespace

SequentialClip generate_moving_join_clip(uint64_t seed, int64_t index) {
  const auto& fams = moving_join_families();
  Rng pick(seed ^ kMovingPickKey, static_cast<uint64_t>(index));
  for (int round = 0;; ++round) {
    PM_CHECK(round < 64, "synth: no two locomotions fit in ", kMaxFrames, " frames for moving join ", index);
    const std::string& a = fams[static_cast<size_t>(pick.integer(0, static_cast<int>(fams.size()) - 1))];
    const std::string& b = fams[static_cast<size_t>(pick.integer(0, static_cast<int>(fams.size()) - 1))];
    for (int k = 0; k < kAttempts; ++k) {
      const uint64_t stream = static_cast<uint64_t>(index) * kAttempts + static_cast<uint64_t>(k);
      LocomotionOptions going, moving;
      going.keep_going = true, moving.start_moving = true;
      SynthClip c1 = generate_family_clip(a, seed ^ kMovingFirstKey, static_cast<int64_t>(stream), going);
      SynthClip c2 = generate_family_clip(b, seed ^ kMovingSecondKey, static_cast<int64_t>(stream), moving);
      const int64_t t1 = c1.joints.size(0);
      if (t1 + c2.joints.size(0) - kSequentialBlend > kMaxFrames) continue;
      // The feet where they are relative to the root in the middle of the cross-fade (the same one
      // ahead, in the same phase), so that it neither swaps them nor drags a planted one far.
      if (feet_gap(c1.joints, t1 - kSequentialBlend / 2, c2.joints, kSequentialBlend / 2) > kMaxFeetGap) continue;
      SequentialClip s;
      s.joints = join_actions(c1.joints, c2.joints, kSequentialBlend, JoinAnchor::kBlendStart);
      s.first = std::move(c1.label), s.second = std::move(c2.label);
      s.switch_frame = t1 - kSequentialBlend;
      return s;
    }
  }
}

namespace {

// A between clip's neighbours: the last kSequentialBlend + e0 frames of a clip of `before` (drawn
// from `before_seed` at `stream`), which must come to rest, and the first kSequentialBlend + e1 of
// one of `after`; nothing when a clip is too short or the first does not stop.
struct Neighbours {
  Tensor tail, head;
  MotionLabel before, after;
};
std::optional<Neighbours> draw_neighbours(const std::string& before, uint64_t before_seed, int64_t e0,
                                          const std::string& after, uint64_t after_seed, int64_t e1, uint64_t stream) {
  SynthClip b = generate_family_clip(before, before_seed, static_cast<int64_t>(stream));
  const int64_t tb = b.joints.size(0), n0 = kSequentialBlend + e0, n1 = kSequentialBlend + e1;
  if (tb < n0 || !ends_at_rest(b.joints)) return std::nullopt;
  SynthClip a = generate_family_clip(after, after_seed, static_cast<int64_t>(stream));
  if (a.joints.size(0) < n1) return std::nullopt;
  return Neighbours{b.joints.narrow(0, tb - n0, n0).clone(), a.joints.narrow(0, 0, n1).clone(), std::move(b.label),
                    std::move(a.label)};
}

}  // namespace

const std::vector<std::string>& between_families() {
  static const std::vector<std::string> f = [] {
    std::vector<std::string> out;
    for (const std::string& n : family_names())
      if (n != "sit_down" && n != "stand_up") out.push_back(n);
    return out;
  }();
  return f;
}

BetweenClip generate_between_clip(uint64_t seed, int64_t index) {
  const auto& firsts = sequential_first_families();
  const auto& middles = between_families();
  const auto& seconds = sequential_second_families();
  Rng pick(seed ^ kBetweenPickKey, static_cast<uint64_t>(index));
  auto draw = [&](const std::vector<std::string>& f) -> const std::string& {
    return f[static_cast<size_t>(pick.integer(0, static_cast<int>(f.size()) - 1))];
  };
  for (int round = 0;; ++round) {
    PM_CHECK(round < 64, "synth: no action fits between two others in ", kMaxFrames, " frames for between clip ", index);
    const std::string& a = draw(firsts);
    const std::string& m = draw(middles);
    const std::string& c = draw(seconds);
    if (a == m || m == c) continue;
    const int64_t e0 = pick.integer(kOtherActionExtra[0], kOtherActionExtra[1]),
                  e1 = pick.integer(kOtherActionExtra[0], kOtherActionExtra[1]);
    for (int k = 0; k < kAttempts; ++k) {
      const uint64_t stream = static_cast<uint64_t>(index) * kAttempts + static_cast<uint64_t>(k);
      SynthClip mid = generate_family_clip(m, seed ^ kBetweenActionKey, static_cast<int64_t>(stream));
      const int64_t tm = mid.joints.size(0);
      if (e0 + tm + e1 > kMaxFrames || !ends_at_rest(mid.joints)) continue;
      std::optional<Neighbours> n =
          draw_neighbours(a, seed ^ kBetweenBeforeKey, e0, c, seed ^ kBetweenAfterKey, e1, stream);
      if (!n) continue;
      BetweenClip out;
      out.joints = join_actions(join_actions(n->tail, mid.joints, kSequentialBlend), n->head, kSequentialBlend);
      out.before = std::move(n->before), out.action = std::move(mid.label), out.after = std::move(n->after);
      out.action_start = e0;
      out.action_end = e0 + tm - kSequentialBlend;
      return out;
    }
  }
}

BetweenClip generate_seated_between_clip(uint64_t seed, int64_t index) {
  const int kind = static_cast<int>(index % 4);
  // Kinds 0 and 3 change posture after the action, 1 and 2 before it; 0 and 2 get up, 1 and 3 sit.
  const bool change_after = kind == 0 || kind == 3, gets_up = kind == 0 || kind == 2;
  const auto& firsts = sequential_first_families();
  const auto& seconds = sequential_second_families();
  const auto& middles = between_families();
  Rng pick(seed ^ kSeatedPickKey, static_cast<uint64_t>(index));
  auto draw = [&](const std::vector<std::string>& f) -> std::string {
    return f[static_cast<size_t>(pick.integer(0, static_cast<int>(f.size()) - 1))];
  };
  for (int round = 0;; ++round) {
    PM_CHECK(round < 64, "synth: no seated clip of kind ", kind, " fits in ", kMaxFrames, " frames for seated clip ",
             index);
    const std::string m = kind == 0 ? "sit_down" : kind == 1 ? "stand_up" : draw(middles);
    const std::string a = kind == 2 ? "sit_down" : draw(firsts);
    const std::string c = kind == 3 ? "stand_up" : draw(seconds);
    if (a == m || c == m) continue;
    const int64_t e0 = pick.integer(kOtherActionExtra[0], kOtherActionExtra[1]),
                  e1 = pick.integer(kOtherActionExtra[0], kOtherActionExtra[1]);
    for (int k = 0; k < kAttempts; ++k) {
      const uint64_t stream = static_cast<uint64_t>(index) * kAttempts + static_cast<uint64_t>(k);
      SynthClip mid = generate_family_clip(m, seed ^ kSeatedActionKey, static_cast<int64_t>(stream));
      const Tensor change = seated_change(seed ^ kSeatedChangeKey, static_cast<int64_t>(stream), gets_up);
      const int64_t tm = mid.joints.size(0), tc = change.size(0), b = kSequentialBlend;
      if (e0 + tm + tc - b + e1 > kMaxFrames || !ends_at_rest(mid.joints)) continue;
      std::optional<Neighbours> n =
          draw_neighbours(a, seed ^ kSeatedBeforeKey, e0, c, seed ^ kSeatedAfterKey, e1, stream);
      if (!n) continue;
      BetweenClip out;
      if (change_after) {
        out.joints = join_actions(join_actions(join_actions(n->tail, mid.joints, b), change, b), n->head, b);
        out.action_start = e0;
      } else {
        out.joints = join_actions(join_actions(join_actions(n->tail, change, b), mid.joints, b), n->head, b);
        out.action_start = e0 + tc - b;
      }
      out.action_end = out.action_start + tm - b;
      out.before = std::move(n->before), out.action = std::move(mid.label), out.after = std::move(n->after);
      return out;
    }
  }
}

std::vector<std::string> make_sequential_captions(const SequentialClip& clip, Rng& rng, int n) {
  const std::vector<std::string> a = make_captions(clip.first, rng, n), b = make_captions(clip.second, rng, n);
  std::vector<std::string> out;
  for (int i = 0; i < n; ++i) out.push_back(a[static_cast<size_t>(i)] + " and then " + verb_phrase(b[static_cast<size_t>(i)]));
  return out;
}

}  // namespace pm::data::synth
