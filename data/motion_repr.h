// The HumanML3D motion representation (spec §3.1, §3.3, §3.4): joint positions ⇄ 263-d features,
// forward kinematics from the 6D rotations, and normalisation. Plain float arrays in pm::Tensor
// (no autograd needed here). Shapes: joints (T, 22, 3) in metres, y up; features (T-1, 263).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "data/skeleton.h"
#include "tensor/tensor.h"

namespace pm::data {

struct FeatureOptions {
  float feet_threshold = 0.002f;  // squared per-frame displacement (m²) below which a foot is in contact
  // process_file's pre-processing: retarget to the reference skeleton (scale by leg length), put
  // on the floor, move the first root xz to the origin, rotate the first frame to face +Z.
  bool retarget = false;  // procedural motions already have the reference proportions
  bool canonicalize = true;
};

// HumanML3D's process_file, quirks included: joints (T, 22, 3) -> features (T-1, 263). When
// canonical_joints is given it receives the pre-processed joints (T, 22, 3) that the features
// describe (what `new_joints/` holds). Throws with a clear message when the facing direction is
// undefined (the across vector is zero: shoulder width equal to hip width) or shapes are wrong.
Tensor joints_to_features(const Tensor& joints, const FeatureOptions& opt = {}, Tensor* canonical_joints = nullptr);

// recover_root_rot_pos for one clip's features (T rows of 263): yaw quaternions (cos θ, 0, sin θ, 0)
// with θ the shifted cumulative sum of feature[0], and root positions from the de-rotated,
// integrated velocities (y: the root height feature). Joint j's world position at frame t is
// qrot(qinv(r_rot[t]), its ric position) plus r_pos[t]'s x and z.
struct Quat;  // data/quaternion.h
void recover_root(const float* clip, int64_t T, std::vector<Quat>& r_rot, std::vector<std::array<double, 3>>& r_pos);

// The facing half-angles of T feature rows as recover_root accumulates them: θ_0 = start,
// θ_t = θ_{t−1} + feature[0] of row t−1. Frame t faces quat (cos θ_t, 0, sin θ_t, 0) (world -> facing).
std::vector<double> facing_angles(const float* rows, int64_t T, double start = 0);

// HumanML3D's rotation features depend on the world's heading, where its positions and velocities
// do not: inverse_kinematics_np measures every bone from a fixed rest direction in world axes
// (shortest arcs), and each chain's first bone from the facing quaternion. A clip that has turned
// since its first frame carries the turn in nearly every joint's 6D rotation (a turn in place of
// the procedural corpus ends 2-3 std from where it started in most joints, its positions 0.1).
// shift_heading rewrites the 126 rotation features of n rows (263 each, un-normalised) in place as
// joints_to_features gives them for the same bone directions in a world turned about +Y so that
// frame t's facing half-angle theta[t] becomes theta[t] − delta (the bones' world directions are
// turned by quat (cos δ, 0, sin δ, 0)). Every other feature is left as it is: they are measured
// in the facing frame. The bone directions are those the rotations imply (FK from the facing
// quaternion). Each local rotation is multiplied by the rotation that takes its implied bone onto
// the turned one, so on joints_to_features's output the result is the turned world's features
// exactly, a network's estimate keeps its magnitudes (a blurred early estimate stays blurred) and
// any twist about a bone, turns compose (δ then −δ gives the rows back) and a turn of 0 changes
// nothing.
void shift_heading(float* rows, int64_t n, const double* theta, double delta);

// recover_from_ric: un-normalised features (..., T, 263) -> joints (..., T, 22, 3).
Tensor recover_from_ric(const Tensor& features);

// Forward kinematics from the features' root trajectory and 6D local rotations, with bone
// lengths from `offsets` (22, 3) (the skeleton's rest offsets, scaled): (T, 263) -> (T, 22, 3),
// also batched (..., T, 263) -> (..., T, 22, 3). Joints come back exactly when the offsets are
// bone_offsets() of the skeleton (lengths along the raw directions), as HumanML3D's are.
Tensor recover_from_rot(const Tensor& features, const Tensor& offsets);

// The reference skeleton's rest offsets (22, 3), metres: SMPL-like proportions with shoulders
// wider than hips (spec §0). The procedural corpus is built on it.
Tensor reference_offsets();

// Pelvis height of the reference skeleton standing in its rest pose with the lowest joints (the
// feet) on the floor.
constexpr float kReferencePelvisHeight = 0.93f;

// Joint positions (22, 3) of a skeleton in its rest pose (offsets (22, 3) accumulated down the
// tree), pelvis at (0, pelvis_height, 0), facing +Z, left = +X.
Tensor rest_pose(const Tensor& offsets, float pelvis_height = kReferencePelvisHeight);

// HumanML3D's Skeleton.get_offsets_joints: for one pose (22, 3), each joint's bone length times its
// raw unit direction (kRawOffsets), (22, 3). These, not reference_offsets(), are the offsets that
// recover_from_rot needs: the IK rotations take the raw directions onto the actual bones.
Tensor bone_offsets(const Tensor& pose);

// Mean and Std over clips (each (T_i, 263)), Std group-averaged as HumanML3D does (7 groups:
// [0], [1:3], [3], ric, rot, vel, contacts). Returns (Mean (263), Std (263)).
// This is the model's Mean/Std (dataset/HumanML3D, cal_mean_variance.ipynb: every group divided by
// 1.0). Frames are pooled over all clips, the std is the population std (ddof 0), and a clip holding
// a NaN is an error (HumanML3D skips such files with a print).
std::pair<Tensor, Tensor> mean_std(const std::vector<Tensor>& clips);
// The text-to-motion evaluator's variant (t2m_mean/t2m_std): the root groups [0], [1:3], [3] and
// the foot contacts are further divided by feat_bias (25 there).
std::pair<Tensor, Tensor> mean_std(const std::vector<Tensor>& clips, float feat_bias);
Tensor normalize(const Tensor& features, const Tensor& mean, const Tensor& std);    // (x - mean) / std
Tensor denormalize(const Tensor& features, const Tensor& mean, const Tensor& std);  // x * std + mean

// Mirrors joints left/right (swap the chains, negate x), as HumanML3D makes the M copies.
Tensor mirror_joints(const Tensor& joints);

}  // namespace pm::data
