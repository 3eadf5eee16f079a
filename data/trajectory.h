// User control trajectories for joint-control models (issue 8): CSV files of per-frame global
// positions, checked, and turned into the 263-d features that the fine-tuned models are
// conditioned on (the root path's velocities and heading, a joint's root-relative ric position).
// Not here: sampling with them (infer/control.h).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "tensor/tensor.h"

namespace pm::data {

// The fastest a controlled point may move between frames: 0.5 m per frame (10 m/s at 20 fps, a
// sprinter's speed and a fast punch's). A larger jump is an error, not a motion.
constexpr double kMaxJumpMetres = 0.5;
// The fewest frames a trajectory may have (half a second at 20 fps).
constexpr int64_t kMinTrajectoryFrames = 10;

// Reads a trajectory CSV: a header line naming the columns, then one line per frame. A joint needs
// x, y, z; the root path (`horizontal`) needs x, z and ignores a y column. Columns may come in any
// order and extra columns (a frame number) are ignored. Returns (T, 3) metres, y up; the root
// path's y is NaN. Errors name the file and line: no header, a missing column, a field that is
// not a finite number, a short line, fewer than kMinTrajectoryFrames frames, more than
// max_frames, a jump of more than kMaxJumpMetres between frames (measured in xz for the root).
Tensor read_trajectory_csv(const std::string& path, bool horizontal, int64_t max_frames);

// Where the features' canonical frame lies in the world: features describe a motion that starts at
// the origin facing +Z, and the world has it start at (x, z) facing `yaw` (radians about +y, 0 = +Z).
struct Placement {
  double x = 0, z = 0, yaw = 0;
};

// Joints (..., 22, 3) moved from the canonical frame into the world by `p` (a copy).
Tensor place_joints(const Tensor& joints, const Placement& p);

struct TrajectoryFeatures {
  Tensor features;                 // (T, 263): the control values; every other feature 0
  std::vector<std::string> masks;  // root_horizontal (for a root path) and each joint's name
  Placement placement;             // canonical -> world
};

// The features of a root path (T, 3) (x, z used; undefined when there is none: the body then
// stands at the origin facing +Z and the joints' positions are taken relative to it) and of joint
// trajectories, each (T, 3) world positions by skeleton name. The heading follows the path's
// tangent, and holds where the root stands still (moves less than 2 mm in a frame); the first
// frame's root and heading define the canonical frame. recover_from_ric of the result puts the
// root on the path and each joint on its trajectory (after place_joints).
TrajectoryFeatures trajectory_features(const Tensor& root_path, const std::vector<std::pair<std::string, Tensor>>& joints,
                                       float root_height = 0.93f);

// Writes a trajectory CSV with the header x,y,z (or x,z for a root path, `horizontal`).
void write_trajectory_csv(const std::string& path, const Tensor& points, bool horizontal);

// The paper's composition demo: the root walks a straight path forward while the left wrist writes
// "hello" in the air on its left (strokes resampled evenly by arc length, the pen keeping pace with
// the walk). Both (frames, 3) world positions; the root's y is the standing pelvis height.
struct HelloPaths {
  Tensor root, left_wrist;
};
HelloPaths hello_paths(int64_t frames);

}  // namespace pm::data
