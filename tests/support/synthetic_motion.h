// Test helper: motions with known structure, built by forward kinematics on a rigid 22-joint
// skeleton with SMPL-like proportions (hips below and beside the pelvis, collars beside the neck),
// animated with rotating hips, knees, spine, shoulders and elbows and a walking, turning root.
// Shared by the exporter and metric tests; no test of its own.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>

#include "data/skeleton.h"
#include "tensor/tensor.h"

namespace pm::testing {

using Vec3 = std::array<double, 3>;
using Mat3 = std::array<Vec3, 3>;

inline Mat3 mat_mul(const Mat3& a, const Mat3& b) {
  Mat3 r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
  return r;
}

// Rz(z)·Ry(y)·Rx(x): deliberately another order than the exporter writes.
inline Mat3 euler(double x, double y, double z) {
  const Mat3 rx = {{{1, 0, 0}, {0, std::cos(x), -std::sin(x)}, {0, std::sin(x), std::cos(x)}}};
  const Mat3 ry = {{{std::cos(y), 0, std::sin(y)}, {0, 1, 0}, {-std::sin(y), 0, std::cos(y)}}};
  const Mat3 rz = {{{std::cos(z), -std::sin(z), 0}, {std::sin(z), std::cos(z), 0}, {0, 0, 1}}};
  return mat_mul(rz, mat_mul(ry, rx));
}

// Rest offsets from each joint's parent, metres.
inline std::array<Vec3, data::kJoints> synthetic_offsets() {
  std::array<Vec3, data::kJoints> o{};
  o[1] = {0.08, -0.07, 0.01};
  o[2] = {-0.08, -0.07, 0.01};
  o[3] = {0.0, 0.11, -0.02};
  o[4] = {0.0, -0.38, 0.0};
  o[5] = {0.0, -0.38, 0.0};
  o[6] = {0.0, 0.13, 0.01};
  o[7] = {0.0, -0.40, -0.01};
  o[8] = {0.0, -0.40, -0.01};
  o[9] = {0.0, 0.06, 0.0};
  o[10] = {0.0, -0.05, 0.12};
  o[11] = {0.0, -0.05, 0.12};
  o[12] = {0.0, 0.21, 0.03};
  o[13] = {0.08, 0.11, 0.0};
  o[14] = {-0.08, 0.11, 0.0};
  o[15] = {0.0, 0.10, 0.04};
  o[16] = {0.10, -0.02, 0.0};
  o[17] = {-0.10, -0.02, 0.0};
  o[18] = {0.0, -0.26, 0.0};
  o[19] = {0.0, -0.26, 0.0};
  o[20] = {0.0, -0.25, 0.0};
  o[21] = {0.0, -0.25, 0.0};
  return o;
}

// (T, 22, 3) joints. With animate = false every frame is the rest pose standing at the origin
// (pelvis 0.93 m up, feet on the floor).
inline Tensor synthetic_motion(int64_t T, double fps = 20, bool animate = true) {
  const auto off = synthetic_offsets();
  Tensor out = Tensor::empty(Shape{T, data::kJoints, 3});
  for (int64_t f = 0; f < T; ++f) {
    const double t = animate ? f / fps : 0.0;
    std::array<Mat3, data::kJoints> local;
    for (auto& m : local) m = euler(0, 0, 0);
    local[0] = euler(0.1 * std::sin(t), 0.8 * std::sin(0.5 * t) + 0.3 * t, 0.05 * std::sin(2 * t));
    local[1] = euler(0.6 * std::sin(2 * t), 0.1, 0.1);
    local[2] = euler(-0.6 * std::sin(2 * t), -0.1, -0.1);
    local[4] = euler(0.35 * (1 - std::cos(2 * t)), 0, 0);
    local[5] = euler(0.35 * (1 + std::cos(2 * t)), 0, 0);
    local[7] = euler(0.2 * std::sin(2 * t), 0, 0);
    local[8] = euler(-0.2 * std::sin(2 * t), 0, 0);
    local[3] = euler(0.1, 0.2 * std::sin(t), 0);
    local[6] = euler(0.05, 0.2 * std::sin(t), 0.05);
    local[9] = euler(0, 0.15 * std::sin(t), 0);
    local[12] = euler(0.2 * std::sin(t), 0.3 * std::cos(t), 0);
    local[13] = euler(0, 0, 0.1 * std::sin(t));
    local[14] = euler(0, 0, -0.1 * std::sin(t));
    local[16] = euler(0.4 * std::sin(2 * t), 0.2, -1.0 - 0.3 * std::sin(2 * t));
    local[17] = euler(-0.4 * std::sin(2 * t), -0.2, 1.0 + 0.3 * std::sin(2 * t));
    local[18] = euler(-0.4 * (1 + std::sin(3 * t)), 0.3, 0);
    local[19] = euler(-0.4 * (1 + std::cos(3 * t)), -0.3, 0);
    if (!animate)
      for (auto& m : local) m = euler(0, 0, 0);
    std::array<Mat3, data::kJoints> global;
    std::array<Vec3, data::kJoints> pos;
    global[0] = local[0];
    pos[0] = {0.6 * t, 0.93 + 0.03 * std::sin(3 * t), 0.2 * std::sin(t)};
    for (int j = 1; j < data::kJoints; ++j) {
      const int p = data::kParents[j];
      for (int i = 0; i < 3; ++i)
        pos[j][i] = pos[p][i] + global[p][i][0] * off[j][0] + global[p][i][1] * off[j][1] + global[p][i][2] * off[j][2];
      global[j] = mat_mul(global[p], local[j]);
    }
    for (int j = 0; j < data::kJoints; ++j)
      for (int i = 0; i < 3; ++i) out.data()[(f * data::kJoints + j) * 3 + i] = static_cast<float>(pos[j][i]);
  }
  return out;
}

}  // namespace pm::testing
