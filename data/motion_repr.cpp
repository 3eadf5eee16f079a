// The HumanML3D motion representation: process_file (joints -> 263-d features, its quirks
// included), recover_from_ric, recover_from_rot, the reference skeleton, Mean/Std and mirroring.
// Not a dataset reader and not differentiable: plain float arrays in, plain float arrays out.
//
// All arithmetic is in double (HumanML3D mixes float64 numpy with float32 torch helpers); results
// are stored as float32. Shapes: T frames, J = 22 joints, F = 263 features.
//
// Behaviour that follows the original code rather than what one might expect (spec §3.1):
// - facing: process_file's initial facing uses across = (p2 − p1) + (p17 − p16), while
//   inverse_kinematics_np unpacks the face joints so that its across is (p1 − p2) + (p17 − p16)
//   (hips and shoulders with opposite signs). With shoulders wider than hips both point the same
//   way; with equal widths the second one vanishes and HumanML3D produces NaN. We throw instead.
// - the per-frame forward is normalised across / |across| (3-D norm), crossed with +Y, smoothed
//   with scipy's gaussian_filter1d(σ = 20, mode 'nearest', truncate 4 → radius 80), then normalised.
// - the frame-0 root quaternion is forced to identity (`root_quat[0] = [1, 0, 0, 0]` in the
//   MDM/priorMDM copy of skeleton.py; HumanML3D's own master has that line commented out). So
//   ric[0] and local velocity[0] are in the canonical frame, and feature[0] at frame 0 is half the
//   absolute smoothed yaw of frame 1.
// - root rotation velocity is arcsin(y) of r_rot[t+1]·r_rot[t]⁻¹: half the yaw increment. When the
//   facing crosses ±180° the two quaternions have opposite hemispheres and the sign flips; we keep
//   that (it is what the released features contain).
// - every arm chain starts from the root quaternion, not from spine3's rotation (IK and FK agree).
#include "data/motion_repr.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "data/quaternion.h"
#include "tensor/check.h"

namespace pm::data {
namespace {

constexpr double kSmoothSigma = 20.0;
constexpr int kSmoothRadius = 80;      // int(truncate · σ + 0.5) with scipy's default truncate = 4
constexpr double kMinAcross = 1e-4;    // m: horizontal length below which the facing is undefined
constexpr double kMinBone = 1e-8;      // m: a bone shorter than this has no direction

// Raw (rest) unit direction of joint j's bone.
Vec3 raw_dir(int j) { return {kRawOffsets[j][0], kRawOffsets[j][1], kRawOffsets[j][2]}; }

// (T, J) positions in double, indexed p[t * J + j].
std::vector<Vec3> to_positions(const Tensor& joints, int64_t frames) {
  std::vector<Vec3> p(static_cast<size_t>(frames) * kJoints);
  const float* src = joints.data();
  for (size_t i = 0; i < p.size(); ++i) p[i] = {src[3 * i], src[3 * i + 1], src[3 * i + 2]};
  return p;
}

Tensor from_positions(const std::vector<Vec3>& p, const Shape& shape) {
  Tensor out = Tensor::empty(shape);
  float* dst = out.data();
  for (size_t i = 0; i < p.size(); ++i)
    for (int c = 0; c < 3; ++c) dst[3 * i + c] = static_cast<float>(p[i][c]);
  return out;
}

void check_joints(const Tensor& joints, const char* fn, int64_t min_frames) {
  PM_CHECK(joints.defined(), fn, ": expected joints (T, 22, 3), got an undefined tensor");
  const Shape& s = joints.shape();
  PM_CHECK(s.ndim() == 3 && s[1] == kJoints && s[2] == 3, fn, ": expected joints of shape (T, 22, 3), got ", s);
  PM_CHECK(s[0] >= min_frames, fn, ": expected at least ", min_frames, " frames, got ", s[0]);
  const float* d = joints.data();
  for (int64_t i = 0; i < joints.numel(); ++i)
    PM_CHECK(std::isfinite(d[i]), fn, ": expected finite joint positions, got ", d[i], " at frame ",
             i / (kJoints * 3), ", joint ", (i / 3) % kJoints);
}

// The bones' world directions are kept and their lengths replaced by the target ones
// (uniform_skeleton: IK, then FK with the target offsets; the rotations map each raw direction onto
// the actual bone, so FK puts every joint at parent + length · bone direction). The root
// trajectory is scaled by the leg-length ratio (right knee and ankle bones, l_idx1/l_idx2 = 5, 8).
void retarget(std::vector<Vec3>& p, int64_t frames, const std::array<double, kJoints>& target_len) {
  std::array<double, kJoints> src_len{};
  for (int j = 1; j < kJoints; ++j) src_len[j] = norm(p[j] - p[kParents[j]]);
  const double src_leg = src_len[kRightKnee] + src_len[kRightAnkle];
  PM_CHECK(src_leg > kMinBone, "joints_to_features: retargeting needs a non-zero leg length, got ", src_leg);
  const double scale = (target_len[kRightKnee] + target_len[kRightAnkle]) / src_leg;
  for (int64_t t = 0; t < frames; ++t) {
    Vec3* f = &p[static_cast<size_t>(t) * kJoints];
    std::array<Vec3, kJoints> out;
    out[0] = scale * f[0];
    for (const auto& chain : kChains)
      for (size_t i = 1; i < chain.size() && chain[i] >= 0; ++i) {
        const int j = chain[i], parent = chain[i - 1];
        const Vec3 bone = f[j] - f[parent];
        const double len = norm(bone);
        PM_CHECK(len > kMinBone, "joints_to_features: bone ", kJointNames[parent], " -> ", kJointNames[j],
                 " has zero length at frame ", t);
        out[j] = out[parent] + (target_len[j] / len) * bone;
      }
    std::copy(out.begin(), out.end(), f);
  }
}

// scipy.ndimage.gaussian_filter1d(x, 20, axis=0, mode='nearest') on a (T, 3) sequence.
std::vector<Vec3> gaussian_smooth(const std::vector<Vec3>& x) {
  std::array<double, 2 * kSmoothRadius + 1> w{};
  double total = 0;
  for (int k = -kSmoothRadius; k <= kSmoothRadius; ++k) {
    w[k + kSmoothRadius] = std::exp(-0.5 * k * k / (kSmoothSigma * kSmoothSigma));
    total += w[k + kSmoothRadius];
  }
  const int64_t n = static_cast<int64_t>(x.size());
  std::vector<Vec3> y(x.size(), Vec3{0, 0, 0});
  for (int64_t t = 0; t < n; ++t) {
    Vec3 acc{0, 0, 0};
    for (int k = -kSmoothRadius; k <= kSmoothRadius; ++k) {
      const int64_t s = std::clamp<int64_t>(t + k, 0, n - 1);  // 'nearest' repeats the edge values
      acc = acc + (w[k + kSmoothRadius] / total) * x[s];
    }
    y[t] = acc;
  }
  return y;
}

// The horizontal part of an across vector, or an error naming the frame.
void check_across(const Vec3& across, int64_t frame, const char* formula) {
  const double horizontal = std::hypot(across[0], across[2]);
  PM_CHECK(horizontal > kMinAcross, "joints_to_features: facing direction undefined at frame ", frame,
           ": expected the across vector ", formula, " to have a horizontal length above ", kMinAcross,
           " m, got ", horizontal,
           " m (HumanML3D's facing quirk cancels when shoulder width equals hip width; use a skeleton "
           "with shoulders (16, 17) wider apart than hips (1, 2))");
}

Vec3 at(const std::vector<Vec3>& p, int64_t t, int j) { return p[static_cast<size_t>(t) * kJoints + j]; }

}  // namespace

Tensor reference_offsets() {
  // Parent-relative rest offsets of an average adult (SMPL-like), facing +Z with left = +X: hips
  // 0.18 m apart, shoulders 0.40 m apart, legs 0.81 m + a 0.13 m foot, so the pelvis stands at
  // 0.93 m with the foot joints on the floor. Only the right side is written; the left mirrors it.
  std::array<std::array<float, 3>, kJoints> o{};
  o[kLeftHip] = {0.09f, -0.07f, 0.0f};
  o[kSpine1] = {0.0f, 0.11f, -0.01f};
  o[kLeftKnee] = {0.0f, -0.40f, 0.0f};
  o[kSpine2] = {0.0f, 0.13f, 0.0f};
  o[kLeftAnkle] = {0.0f, -0.41f, 0.0f};
  o[kSpine3] = {0.0f, 0.06f, 0.01f};
  o[kLeftFoot] = {0.0f, -0.05f, 0.12f};
  o[kNeck] = {0.0f, 0.22f, -0.02f};
  o[kLeftCollar] = {0.08f, 0.12f, -0.01f};
  o[kHead] = {0.0f, 0.09f, 0.04f};
  o[kLeftShoulder] = {0.12f, 0.03f, 0.0f};
  o[kLeftElbow] = {0.03f, -0.265f, 0.0f};
  o[kLeftWrist] = {0.01f, -0.25f, 0.0f};
  for (size_t i = 0; i < kLeftChain.size(); ++i) {
    const auto& l = o[kLeftChain[i]];
    o[kRightChain[i]] = {-l[0], l[1], l[2]};
  }
  std::vector<float> v;
  for (const auto& r : o) v.insert(v.end(), r.begin(), r.end());
  return Tensor::from_vector(Shape{kJoints, 3}, v);
}

Tensor rest_pose(const Tensor& offsets, float pelvis_height) {
  PM_CHECK(offsets.defined() && offsets.shape() == (Shape{kJoints, 3}),
           "rest_pose: expected offsets of shape [22, 3], got ", offsets.defined() ? offsets.shape().str() : "undefined");
  Tensor out = Tensor::zeros(Shape{kJoints, 3});
  const float* o = offsets.data();
  float* p = out.data();
  p[1] = pelvis_height;
  for (int j = 1; j < kJoints; ++j)  // parents come before their children in SMPL order
    for (int c = 0; c < 3; ++c) p[3 * j + c] = p[3 * kParents[j] + c] + o[3 * j + c];
  return out;
}

Tensor bone_offsets(const Tensor& pose) {
  PM_CHECK(pose.defined() && pose.shape() == (Shape{kJoints, 3}),
           "bone_offsets: expected a pose of shape [22, 3], got ", pose.defined() ? pose.shape().str() : "undefined");
  Tensor out = Tensor::zeros(Shape{kJoints, 3});
  const float* p = pose.data();
  float* o = out.data();
  for (int j = 1; j < kJoints; ++j) {
    const int q = kParents[j];
    const double len = norm(Vec3{p[3 * j] - double(p[3 * q]), p[3 * j + 1] - double(p[3 * q + 1]),
                                 p[3 * j + 2] - double(p[3 * q + 2])});
    for (int c = 0; c < 3; ++c) o[3 * j + c] = static_cast<float>(len * kRawOffsets[j][c]);
  }
  return out;
}

Tensor joints_to_features(const Tensor& joints, const FeatureOptions& opt, Tensor* canonical_joints) {
  check_joints(joints, "joints_to_features", 2);
  PM_CHECK(opt.feet_threshold > 0, "joints_to_features: expected a positive feet_threshold, got ", opt.feet_threshold);
  const int64_t T = joints.size(0);
  std::vector<Vec3> p = to_positions(joints, T);  // (T, J)

  if (opt.retarget) {
    const Tensor target = reference_offsets();
    const float* o = target.data();
    std::array<double, kJoints> len{};
    for (int j = 1; j < kJoints; ++j) len[j] = norm(Vec3{o[3 * j], o[3 * j + 1], o[3 * j + 2]});
    retarget(p, T, len);
  }

  if (opt.canonicalize) {
    // Floor: the lowest y over all frames and joints goes to 0.
    double floor_y = std::numeric_limits<double>::infinity();
    for (const Vec3& v : p) floor_y = std::min(floor_y, v[1]);
    // Origin: the first frame's root xz goes to 0.
    const Vec3 origin = {p[0][0], floor_y, p[0][2]};
    for (Vec3& v : p) v = v - origin;
    // Facing: process_file's own across (right − left for both pairs), then +Y × across onto +Z.
    const Vec3 across = (at(p, 0, kRightHip) - at(p, 0, kLeftHip)) + (at(p, 0, kRightShoulder) - at(p, 0, kLeftShoulder));
    check_across(across, 0, "(p2 - p1) + (p17 - p16) of process_file");
    Vec3 forward = cross(Vec3{0, 1, 0}, (1.0 / norm(across)) * across);
    forward = (1.0 / norm(forward)) * forward;
    const Quat face = qbetween(forward, Vec3{0, 0, 1});
    for (Vec3& v : p) v = qrot(face, v);
  }
  if (canonical_joints != nullptr) *canonical_joints = from_positions(p, joints.shape());

  // Per-frame facing, inverse_kinematics_np's way (see the banner).
  std::vector<Vec3> forward(static_cast<size_t>(T));
  for (int64_t t = 0; t < T; ++t) {
    const Vec3 across = (at(p, t, kLeftHip) - at(p, t, kRightHip)) + (at(p, t, kRightShoulder) - at(p, t, kLeftShoulder));
    check_across(across, t, "(p1 - p2) + (p17 - p16) of inverse_kinematics_np");
    forward[t] = cross(Vec3{0, 1, 0}, (1.0 / norm(across)) * across);
  }
  forward = gaussian_smooth(forward);
  std::vector<Quat> r_rot(static_cast<size_t>(T));  // world -> facing frame, per frame
  for (int64_t t = 0; t < T; ++t) {
    const double n = norm(forward[t]);
    PM_CHECK(n > 1e-6, "joints_to_features: facing direction undefined at frame ", t,
             ": the smoothed forward direction vanishes (|forward| = ", n, "); the facing turns too fast");
    r_rot[t] = qbetween((1.0 / n) * forward[t], Vec3{0, 0, 1});
  }
  r_rot[0] = Quat{};

  Tensor out = Tensor::zeros(Shape{T - 1, kFeatures});  // (T-1, F)
  float* f = out.data();
  for (int64_t t = 0; t + 1 < T; ++t) {
    float* row = f + t * kFeatures;
    const Vec3 root = at(p, t, 0), root_next = at(p, t + 1, 0);
    const Quat dq = qmul(r_rot[t + 1], qinv(r_rot[t]));
    row[feat::kRootRotVel] = static_cast<float>(std::asin(std::clamp(dq.y, -1.0, 1.0)));
    const Vec3 lin = qrot(r_rot[t + 1], root_next - root);
    row[feat::kRootLinVel] = static_cast<float>(lin[0]);
    row[feat::kRootLinVel + 1] = static_cast<float>(lin[2]);
    row[feat::kRootY] = static_cast<float>(root[1]);

    const Vec3 root_xz = {root[0], 0, root[2]};
    for (int j = 1; j < kJoints; ++j) {
      const Vec3 r = qrot(r_rot[t], at(p, t, j) - root_xz);
      for (int c = 0; c < 3; ++c) row[feat::ric(j) + c] = static_cast<float>(r[c]);
    }

    // Chain-wise IK: R_loc = R⁻¹ · between(raw direction, bone direction), R accumulated down the
    // chain from the root quaternion.
    for (const auto& chain : kChains) {
      Quat R = r_rot[t];
      for (size_t i = 1; i < chain.size() && chain[i] >= 0; ++i) {
        const int j = chain[i], parent = chain[i - 1];
        const Vec3 bone = at(p, t, j) - at(p, t, parent);
        const double len = norm(bone);
        PM_CHECK(len > kMinBone, "joints_to_features: bone ", kJointNames[parent], " -> ", kJointNames[j],
                 " has zero length at frame ", t, "; its rotation is undefined");
        const Quat local = qmul(qinv(R), qbetween(raw_dir(j), (1.0 / len) * bone));
        const Cont6d c6 = matrix_to_cont6d(quat_to_matrix(local));
        for (int c = 0; c < 6; ++c) row[feat::rot(j) + c] = static_cast<float>(c6[c]);
        R = qmul(R, local);
      }
    }

    for (int j = 0; j < kJoints; ++j) {
      const Vec3 v = qrot(r_rot[t], at(p, t + 1, j) - at(p, t, j));
      for (int c = 0; c < 3; ++c) row[feat::vel(j) + c] = static_cast<float>(v[c]);
    }

    for (int k = 0; k < 4; ++k) {
      const Vec3 d = at(p, t + 1, kFootJoints[k]) - at(p, t, kFootJoints[k]);
      row[feat::kContact + k] = dot(d, d) < opt.feet_threshold ? 1.0f : 0.0f;
    }
  }
  return out;
}

namespace {

void check_features(const Tensor& features, const char* fn) {
  PM_CHECK(features.defined(), fn, ": expected features (..., T, 263), got an undefined tensor");
  const Shape& s = features.shape();
  PM_CHECK(s.ndim() >= 2 && s[s.ndim() - 1] == kFeatures, fn, ": expected features of shape (..., T, 263), got ", s);
}

Shape joints_shape(const Shape& feature_shape) {
  Shape out;
  for (int i = 0; i + 1 < feature_shape.ndim(); ++i) out.push_back(feature_shape[i]);
  out.push_back(kJoints);
  out.push_back(3);
  return out;
}

}  // namespace

void recover_root(const float* d, int64_t T, std::vector<Quat>& r_rot, std::vector<Vec3>& r_pos) {
  r_rot.resize(static_cast<size_t>(T));
  r_pos.resize(static_cast<size_t>(T));
  double theta = 0;
  Vec3 pos{0, 0, 0};
  for (int64_t t = 0; t < T; ++t) {
    const float* row = d + t * kFeatures;
    if (t > 0) theta += d[(t - 1) * kFeatures + feat::kRootRotVel];
    r_rot[t] = Quat{std::cos(theta), 0, std::sin(theta), 0};
    if (t > 0) {
      const float* prev = d + (t - 1) * kFeatures;
      pos = pos + qrot(qinv(r_rot[t]), Vec3{prev[feat::kRootLinVel], 0, prev[feat::kRootLinVel + 1]});
    }
    r_pos[t] = {pos[0], row[feat::kRootY], pos[2]};
  }
}

std::vector<double> facing_angles(const float* rows, int64_t T, double start) {
  std::vector<double> theta(static_cast<size_t>(std::max<int64_t>(T, 0)));
  double a = start;
  for (int64_t t = 0; t < T; ++t) {
    if (t > 0) a += rows[(t - 1) * kFeatures + feat::kRootRotVel];
    theta[static_cast<size_t>(t)] = a;
  }
  return theta;
}

void shift_heading(float* rows, int64_t n, const double* theta, double delta) {
  const Quat turn{std::cos(delta), 0, std::sin(delta), 0};
  for (int64_t t = 0; t < n; ++t) {
    float* row = rows + t * kFeatures;
    const Quat facing{std::cos(theta[t]), 0, std::sin(theta[t]), 0};
    const Quat facing_new{std::cos(theta[t] - delta), 0, std::sin(theta[t] - delta), 0};
    // Per joint, the rotation M that takes its implied bone (FK from the facing quaternion) onto
    // the same bone turned, in the turned chain: the local rotation becomes M · local. M is
    // applied to the two stored columns as they are, so a blurred estimate keeps its magnitudes
    // and a twist about a bone stays; on joints_to_features's output (shortest arcs) M · local is
    // exactly the turned world's shortest-arc local rotation.
    for (const auto& chain : kChains) {
      Mat3 parent_old = quat_to_matrix(facing), parent_new = quat_to_matrix(facing_new);
      for (size_t i = 1; i < chain.size() && chain[i] >= 0; ++i) {
        const int j = chain[i];
        float* c = row + feat::rot(j);
        const Mat3 g_old = matmul(parent_old, cont6d_to_matrix(Cont6d{c[0], c[1], c[2], c[3], c[4], c[5]}));
        const Vec3 bone = matvec(g_old, raw_dir(j));
        const Mat3 same = quat_to_matrix(qbetween(raw_dir(j), bone));
        const Mat3 turned = quat_to_matrix(qbetween(raw_dir(j), qrot(turn, bone)));
        const Mat3 world = matmul(turned, transpose(same));  // the bone's turn, in world axes
        const Mat3 m = matmul(transpose(parent_new), matmul(world, parent_old));
        for (int col = 0; col < 2; ++col) {
          const Vec3 v = matvec(m, Vec3{c[3 * col], c[3 * col + 1], c[3 * col + 2]});
          for (int k = 0; k < 3; ++k) c[3 * col + k] = static_cast<float>(v[k]);
        }
        parent_old = g_old, parent_new = matmul(world, g_old);
      }
    }
  }
}

Tensor recover_from_ric(const Tensor& features) {
  check_features(features, "recover_from_ric");
  const Shape& s = features.shape();
  const int64_t T = s[s.ndim() - 2];
  const int64_t clips = T == 0 ? 0 : features.numel() / (T * kFeatures);
  Tensor out = Tensor::empty(joints_shape(s));  // (..., T, J, 3)
  std::vector<Quat> r_rot;
  std::vector<Vec3> r_pos;
  for (int64_t b = 0; b < clips; ++b) {
    const float* d = features.data() + b * T * kFeatures;
    float* o = out.data() + b * T * kJoints * 3;
    recover_root(d, T, r_rot, r_pos);
    for (int64_t t = 0; t < T; ++t) {
      const float* row = d + t * kFeatures;
      float* pose = o + t * kJoints * 3;
      for (int c = 0; c < 3; ++c) pose[c] = static_cast<float>(r_pos[t][c]);
      const Quat back = qinv(r_rot[t]);
      for (int j = 1; j < kJoints; ++j) {
        const float* r = row + feat::ric(j);
        const Vec3 w = qrot(back, Vec3{r[0], r[1], r[2]});
        pose[3 * j] = static_cast<float>(w[0] + r_pos[t][0]);
        pose[3 * j + 1] = static_cast<float>(w[1]);
        pose[3 * j + 2] = static_cast<float>(w[2] + r_pos[t][2]);
      }
    }
  }
  return out;
}

Tensor recover_from_rot(const Tensor& features, const Tensor& offsets) {
  check_features(features, "recover_from_rot");
  PM_CHECK(offsets.defined() && offsets.shape() == (Shape{kJoints, 3}),
           "recover_from_rot: expected offsets of shape [22, 3], got ", offsets.defined() ? offsets.shape().str() : "undefined");
  const Shape& s = features.shape();
  const int64_t T = s[s.ndim() - 2];
  const int64_t clips = T == 0 ? 0 : features.numel() / (T * kFeatures);
  std::array<Vec3, kJoints> off;
  for (int j = 0; j < kJoints; ++j) off[j] = {offsets.data()[3 * j], offsets.data()[3 * j + 1], offsets.data()[3 * j + 2]};
  Tensor out = Tensor::empty(joints_shape(s));  // (..., T, J, 3)
  std::vector<Quat> r_rot;
  std::vector<Vec3> r_pos;
  for (int64_t b = 0; b < clips; ++b) {
    const float* d = features.data() + b * T * kFeatures;
    float* o = out.data() + b * T * kJoints * 3;
    recover_root(d, T, r_rot, r_pos);
    for (int64_t t = 0; t < T; ++t) {
      const float* row = d + t * kFeatures;
      std::array<Vec3, kJoints> pose;
      pose[0] = r_pos[t];
      // The root goes through cont6d and back, as recover_from_rot does.
      const Mat3 root = cont6d_to_matrix(matrix_to_cont6d(quat_to_matrix(r_rot[t])));
      for (const auto& chain : kChains) {
        Mat3 R = root;
        for (size_t i = 1; i < chain.size() && chain[i] >= 0; ++i) {
          const int j = chain[i];
          const float* c = row + feat::rot(j);
          R = matmul(R, cont6d_to_matrix(Cont6d{c[0], c[1], c[2], c[3], c[4], c[5]}));
          pose[j] = pose[chain[i - 1]] + matvec(R, off[j]);
        }
      }
      for (int j = 0; j < kJoints; ++j)
        for (int c = 0; c < 3; ++c) o[(t * kJoints + j) * 3 + c] = static_cast<float>(pose[j][c]);
    }
  }
  return out;
}

namespace {

std::pair<Tensor, Tensor> mean_std_impl(const std::vector<Tensor>& clips, double bias) {
  PM_CHECK(!clips.empty(), "mean_std: expected at least one clip, got none");
  std::vector<double> sum(kFeatures, 0.0);
  int64_t frames = 0;
  for (size_t i = 0; i < clips.size(); ++i) {
    const Tensor& c = clips[i];
    PM_CHECK(c.defined() && c.ndim() == 2 && c.size(1) == kFeatures, "mean_std: expected clip ", i,
             " of shape (T, 263), got ", c.defined() ? c.shape().str() : "undefined");
    const float* d = c.data();
    for (int64_t k = 0; k < c.numel(); ++k) {
      PM_CHECK(!std::isnan(d[k]), "mean_std: clip ", i, " holds a NaN at frame ", k / kFeatures, ", feature ",
               k % kFeatures, " (HumanML3D skips such clips; remove it)");
      sum[k % kFeatures] += d[k];
    }
    frames += c.size(0);
  }
  PM_CHECK(frames > 0, "mean_std: expected at least one frame, got 0");
  std::vector<double> mean(kFeatures), var(kFeatures, 0.0);
  for (int k = 0; k < kFeatures; ++k) mean[k] = sum[k] / frames;
  for (const Tensor& c : clips) {
    const float* d = c.data();
    for (int64_t k = 0; k < c.numel(); ++k) {
      const double e = d[k] - mean[k % kFeatures];
      var[k % kFeatures] += e * e;
    }
  }
  std::vector<double> std_dim(kFeatures);
  for (int k = 0; k < kFeatures; ++k) std_dim[k] = std::sqrt(var[k] / frames);

  // The seven groups of cal_mean_variance; `biased` ones are divided by feat_bias.
  struct Group {
    int begin, end;
    bool biased;
  };
  const Group groups[] = {{feat::kRootRotVel, feat::kRootLinVel, true}, {feat::kRootLinVel, feat::kRootY, true},
                          {feat::kRootY, feat::kRic, true},             {feat::kRic, feat::kRot, false},
                          {feat::kRot, feat::kVel, false},              {feat::kVel, feat::kContact, false},
                          {feat::kContact, kFeatures, true}};
  std::vector<float> mean_f(kFeatures), std_f(kFeatures);
  for (const Group& g : groups) {
    double m = 0;
    for (int k = g.begin; k < g.end; ++k) m += std_dim[k];
    m /= (g.end - g.begin);
    if (g.biased) m /= bias;
    for (int k = g.begin; k < g.end; ++k) std_f[k] = static_cast<float>(m);
  }
  for (int k = 0; k < kFeatures; ++k) mean_f[k] = static_cast<float>(mean[k]);
  return {Tensor::from_vector(Shape{kFeatures}, mean_f), Tensor::from_vector(Shape{kFeatures}, std_f)};
}

void check_stats(const Tensor& features, const Tensor& mean, const Tensor& std, const char* fn) {
  PM_CHECK(features.defined() && features.ndim() >= 1 && features.size(-1) == kFeatures, fn,
           ": expected features of shape (..., 263), got ", features.defined() ? features.shape().str() : "undefined");
  PM_CHECK(mean.defined() && mean.shape() == (Shape{kFeatures}), fn, ": expected mean of shape [263], got ",
           mean.defined() ? mean.shape().str() : "undefined");
  PM_CHECK(std.defined() && std.shape() == (Shape{kFeatures}), fn, ": expected std of shape [263], got ",
           std.defined() ? std.shape().str() : "undefined");
}

}  // namespace

std::pair<Tensor, Tensor> mean_std(const std::vector<Tensor>& clips) { return mean_std_impl(clips, 1.0); }

std::pair<Tensor, Tensor> mean_std(const std::vector<Tensor>& clips, float feat_bias) {
  PM_CHECK(feat_bias > 0, "mean_std: expected a positive feat_bias, got ", feat_bias);
  return mean_std_impl(clips, feat_bias);
}

Tensor normalize(const Tensor& features, const Tensor& mean, const Tensor& std) {
  check_stats(features, mean, std, "normalize");
  const float* m = mean.data();
  const float* s = std.data();
  for (int k = 0; k < kFeatures; ++k)
    PM_CHECK(s[k] != 0.0f, "normalize: expected a non-zero std, got 0 at feature ", k);
  Tensor out = Tensor::empty(features.shape());
  const float* x = features.data();
  float* y = out.data();
  for (int64_t i = 0; i < features.numel(); ++i) y[i] = (x[i] - m[i % kFeatures]) / s[i % kFeatures];
  return out;
}

Tensor denormalize(const Tensor& features, const Tensor& mean, const Tensor& std) {
  check_stats(features, mean, std, "denormalize");
  const float* m = mean.data();
  const float* s = std.data();
  Tensor out = Tensor::empty(features.shape());
  const float* x = features.data();
  float* y = out.data();
  for (int64_t i = 0; i < features.numel(); ++i) y[i] = x[i] * s[i % kFeatures] + m[i % kFeatures];
  return out;
}

Tensor mirror_joints(const Tensor& joints) {
  PM_CHECK(joints.defined() && joints.ndim() >= 2 && joints.size(-2) == kJoints && joints.size(-1) == 3,
           "mirror_joints: expected joints of shape (..., 22, 3), got ", joints.defined() ? joints.shape().str() : "undefined");
  Tensor out = Tensor::empty(joints.shape());
  const float* x = joints.data();
  float* y = out.data();
  std::array<int, kJoints> source;
  for (int j = 0; j < kJoints; ++j) source[j] = j;
  for (size_t i = 0; i < kLeftChain.size(); ++i) {
    source[kLeftChain[i]] = kRightChain[i];
    source[kRightChain[i]] = kLeftChain[i];
  }
  const int64_t poses = joints.numel() / (kJoints * 3);
  for (int64_t p = 0; p < poses; ++p)
    for (int j = 0; j < kJoints; ++j) {
      const float* src = x + (p * kJoints + source[j]) * 3;
      float* dst = y + (p * kJoints + j) * 3;
      dst[0] = -src[0];
      dst[1] = src[1];
      dst[2] = src[2];
    }
  return out;
}

}  // namespace pm::data
