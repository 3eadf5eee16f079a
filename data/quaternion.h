// Small double-precision 3-vector, quaternion and 3x3 rotation helpers for the motion representation
// (HumanML3D's common/quaternion.py conventions). Header-only value types; not a tensor op family and
// not differentiable.
//
// Conventions: quaternions are (w, x, y, z) and unit length; qrot(q, v) rotates v by q; matrices are
// row-major and act on column vectors (M·v); "cont6d" is the first two COLUMNS of the matrix,
// (M00, M10, M20, M01, M11, M21), as quaternion_to_cont6d_np stores it.
#pragma once

#include <array>
#include <cmath>

namespace pm::data {

using Vec3 = std::array<double, 3>;
using Mat3 = std::array<double, 9>;  // row-major
using Cont6d = std::array<double, 6>;

struct Quat {
  double w = 1, x = 0, y = 0, z = 0;
};

inline Vec3 operator+(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
inline Vec3 operator-(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
inline Vec3 operator*(double s, const Vec3& a) { return {s * a[0], s * a[1], s * a[2]}; }
inline double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
inline Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }

inline Quat qinv(const Quat& q) { return {q.w, -q.x, -q.y, -q.z}; }  // unit quaternions only

// Hamilton product: qmul(a, b) rotates by b first, then by a.
inline Quat qmul(const Quat& a, const Quat& b) {
  return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
          a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

inline Vec3 qrot(const Quat& q, const Vec3& v) {
  const Vec3 u = {q.x, q.y, q.z};
  const Vec3 uv = cross(u, v);
  const Vec3 uuv = cross(u, uv);
  return v + 2.0 * (q.w * uv + uuv);
}

// The shortest-arc rotation taking direction a onto direction b (qbetween: w = |a||b| + a·b,
// xyz = a × b, normalised). For exactly opposite directions HumanML3D divides 0 by 0; we return a
// half turn about an axis perpendicular to a instead, so degenerate poses stay finite.
inline Quat qbetween(const Vec3& a, const Vec3& b) {
  const Vec3 c = cross(a, b);
  const double scale = norm(a) * norm(b);
  if (scale == 0.0) return Quat{};
  const Quat q{scale + dot(a, b), c[0], c[1], c[2]};
  const double n = std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  if (n <= 1e-9 * scale) {
    Vec3 axis = cross(a, Vec3{1, 0, 0});
    if (norm(axis) < 1e-6 * norm(a)) axis = cross(a, Vec3{0, 1, 0});
    const double an = norm(axis);
    return an > 0 ? Quat{0, axis[0] / an, axis[1] / an, axis[2] / an} : Quat{};
  }
  return {q.w / n, q.x / n, q.y / n, q.z / n};
}

// A rotation of `angle` radians about +Y (yaw), and about +X / +Z (for building test poses).
inline Quat quat_about_y(double angle) { return {std::cos(angle / 2), 0, std::sin(angle / 2), 0}; }
inline Quat quat_about_x(double angle) { return {std::cos(angle / 2), std::sin(angle / 2), 0, 0}; }
inline Quat quat_about_z(double angle) { return {std::cos(angle / 2), 0, 0, std::sin(angle / 2)}; }

inline Mat3 quat_to_matrix(const Quat& q) {
  const double s = 2.0 / (q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  const double w = q.w, x = q.x, y = q.y, z = q.z;
  return {1 - s * (y * y + z * z), s * (x * y - z * w),     s * (x * z + y * w),
          s * (x * y + z * w),     1 - s * (x * x + z * z), s * (y * z - x * w),
          s * (x * z - y * w),     s * (y * z + x * w),     1 - s * (x * x + y * y)};
}

inline Vec3 matvec(const Mat3& m, const Vec3& v) {
  return {m[0] * v[0] + m[1] * v[1] + m[2] * v[2], m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
          m[6] * v[0] + m[7] * v[1] + m[8] * v[2]};
}

inline Mat3 matmul(const Mat3& a, const Mat3& b) {
  Mat3 c{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) c[3 * i + j] = a[3 * i] * b[j] + a[3 * i + 1] * b[3 + j] + a[3 * i + 2] * b[6 + j];
  return c;
}

inline Mat3 transpose(const Mat3& m) { return {m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8]}; }

inline Cont6d matrix_to_cont6d(const Mat3& m) { return {m[0], m[3], m[6], m[1], m[4], m[7]}; }

// Gram-Schmidt on the two stored columns: x = normalise(c0), z = normalise(x × c1), y = z × x,
// M = [x y z] as columns (HumanML3D's cont6d_to_matrix).
inline Mat3 cont6d_to_matrix(const Cont6d& c) {
  Vec3 x = {c[0], c[1], c[2]};
  const Vec3 y_raw = {c[3], c[4], c[5]};
  x = (1.0 / norm(x)) * x;
  Vec3 z = cross(x, y_raw);
  z = (1.0 / norm(z)) * z;
  const Vec3 y = cross(z, x);
  return {x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]};
}

}  // namespace pm::data
