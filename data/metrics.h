// Motion-quality and control metrics on joint positions (metres, y up): foot skating, jerk,
// control errors, MPJPE windows, bone-length variation, ground penetration and the distance
// between two persons. Plain loops in double precision over (T, 22, 3) joints.
// Not here: feature-space metrics (FID, R-precision, diversity), which need the evaluator networks.
//
// Letters: N sequences, T frames, J = 22 joints.
#pragma once

#include <cstdint>
#include <vector>

#include "tensor/tensor.h"

namespace pm::data {

// --- Foot skating (OmniControl's calculate_skating_ratio; spec §6.4) ---------------------------
struct FootSkatingOptions {
  double height = 0.05;  // m: a foot below this in two consecutive frames is in contact
  double speed = 0.5;    // m/s: xz speed above which a contact foot skates
  int window = 5;        // frames of the centred moving average of the speed (zero padded)
  double fps = 20;
};
// joints (T, 22, 3). Step i (frames i -> i+1, 0 <= i < T-1) skates when a foot (joints 10 or 11)
// is below `height` at both frames, its xz speed over the step exceeds `speed`, and so does the
// moving average of that speed over `window` steps centred on i (steps outside [0, T-1) count as
// 0, like scipy's uniform_filter1d mode 'constant'). Returns skating steps / (T-1); T >= 2.
double foot_skating_ratio(const Tensor& joints, const FootSkatingOptions& opt = {});

// --- Jerk ---------------------------------------------------------------------------------------
// Third finite difference times fps³, per joint magnitude: (T, 22, 3) -> (T-3, 22), m/s³. Sample i
// uses frames i..i+3.
Tensor jerk(const Tensor& joints, double fps = 20);

struct JerkStats {
  std::vector<double> profile;  // per jerk sample in the window: max over joints, m/s³
  double peak = 0;              // max of the profile (peak jerk, PJ)
  double area = 0;              // sum of the profile / fps (area under jerk, AUJ), m/s²
};
// Over frames [begin, end): the jerk samples whose four frames all lie inside (end - begin >= 4).
// For a transition, pass a window that straddles it.
JerkStats jerk_stats(const Tensor& joints, int64_t begin, int64_t end, double fps = 20);

// --- Control errors (OmniControl's calculate_trajectory_error, strict; spec §6.4) --------------
struct ControlErrors {
  double traj_err_20cm = 0;  // fraction of sequences with any controlled error > 0.2 m
  double traj_err_50cm = 0;  // ... > 0.5 m
  double loc_err_20cm = 0;   // per sequence: fraction of controlled locations with error > 0.2 m; mean
  double loc_err_50cm = 0;   // ... > 0.5 m
  double avg_err = 0;        // per sequence: mean L2 error over controlled locations (m); mean
  int64_t sequences = 0;     // sequences with at least one controlled location (the ones averaged)
};
// pred, target: (N, T, 22, 3); mask: (N, T, 22), nonzero = that joint is controlled in that frame
// (target values elsewhere are ignored and may be NaN). Sequences without any controlled location
// are skipped; at least one must have one.
ControlErrors control_errors(const Tensor& pred, const Tensor& target, const Tensor& mask);

// --- MPJPE over cumulative windows (ComMDM prefix completion; spec §5.7) -----------------------
struct MpjpeWindows {
  std::vector<double> seconds;  // window lengths: the first 1 s, 2 s, 3 s of the prediction
  std::vector<double> global;   // mean per-joint L2 over all 22 joints (loss1..3), m
  std::vector<double> root;     // root joint only (loss_root1..3)
  std::vector<double> no_root;  // the 21 other joints (loss_no_root1..3)
};
// pred, gt: (..., T, 22, 3) with equal shapes (e.g. (N, P, T, 22, 3)); frame 0 is the first
// predicted frame (drop the prefix first). Window w covers frames [0, round(w·fps)), averaged over
// all leading dims, frames and joints. Every window must fit in T.
MpjpeWindows mpjpe_windows(const Tensor& pred, const Tensor& gt, double fps = 20,
                           const std::vector<double>& seconds = {1, 2, 3});

// --- Skeleton consistency -----------------------------------------------------------------------
struct BoneLengthStats {
  std::vector<double> mean;     // (22) mean length of the bone from each joint's parent; [0] = 0
  std::vector<double> stddev;   // (22) population std over frames
  std::vector<double> max_dev;  // (22) max |length - mean|
  double mean_std = 0;          // mean of stddev over the 21 bones
  double max_dev_all = 0;       // max of max_dev
};
BoneLengthStats bone_length_variation(const Tensor& joints);  // (T, 22, 3)

struct GroundPenetration {
  double mean = 0;      // mean over frames of max(0, floor - lowest joint y), m
  double max = 0;       // its maximum
  double fraction = 0;  // frames whose lowest joint is below the floor
};
GroundPenetration ground_penetration(const Tensor& joints, double floor = 0);  // (T, 22, 3)

// --- Two persons --------------------------------------------------------------------------------
struct PersonDistance {
  std::vector<double> per_frame;  // (T) min over all joint pairs, m
  double min = 0;
  int64_t frame = 0;              // where the minimum is reached
};
PersonDistance min_person_distance(const Tensor& a, const Tensor& b);  // (T, 22, 3) each

// How two persons interact (ComMDM's text evaluation), from joints (T, 22, 3) in one scene.
struct InteractionStats {
  std::vector<double> distance;  // (T) pelvis-to-pelvis distance in the ground plane, m
  // Mean over frames and both persons of cos(angle between the body's forward direction and the
  // ground direction to the other's pelvis): 1 face to face, 0 side by side, -1 back to back.
  // Forward is HumanML3D's: up × ((r_hip − l_hip) + (r_shoulder − l_shoulder)).
  double facing = 0;
  double wrist_min = 0;  // min over frames and the four wrist pairs of the wrist-to-wrist distance, m
  double overlap = 0;    // fraction of frames with the pelvis ground distance below overlap_radius
};
InteractionStats interaction_stats(const Tensor& a, const Tensor& b, double overlap_radius = 0.3);

}  // namespace pm::data
