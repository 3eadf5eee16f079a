// Joint positions -> BVH (export_bvh.h): rest offsets measured from the motion, rotations solved per
// frame, Euler angles in ZXY order.
#include "data/export_bvh.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>

#include "data/skeleton.h"
#include "tensor/check.h"

namespace pm::data {

namespace {

using Vec3 = std::array<double, 3>;
using Mat3 = std::array<Vec3, 3>;  // row-major; columns are the frame's axes

constexpr Mat3 kIdentity = {{{1, 0, 0}, {0, 1, 0}, {0, 0, 1}}};
constexpr double kTiny = 1e-9;  // metres: shorter vectors have no usable direction

Vec3 sub(const Vec3& a, const Vec3& b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 add(const Vec3& a, const Vec3& b) { return {a[0] + b[0], a[1] + b[1], a[2] + b[2]}; }
Vec3 scale(const Vec3& a, double s) { return {a[0] * s, a[1] * s, a[2] * s}; }
double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
double norm(const Vec3& a) { return std::sqrt(dot(a, a)); }
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec3 rotate(const Mat3& m, const Vec3& v) { return {dot(m[0], v), dot(m[1], v), dot(m[2], v)}; }
Vec3 rotate_t(const Mat3& m, const Vec3& v) {  // mᵀ v
  return {m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2], m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
          m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2]};
}
Mat3 mul(const Mat3& a, const Mat3& b) {
  Mat3 r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[i][j] = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
  return r;
}
Mat3 mul_t(const Mat3& a, const Mat3& b) {  // aᵀ b
  Mat3 r{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r[i][j] = a[0][i] * b[0][j] + a[1][i] * b[1][j] + a[2][i] * b[2][j];
  return r;
}

// Rotation by `angle` about the unit `axis` (Rodrigues).
Mat3 axis_angle(const Vec3& k, double angle) {
  const double c = std::cos(angle), s = std::sin(angle), v = 1 - c;
  return {{{c + k[0] * k[0] * v, k[0] * k[1] * v - k[2] * s, k[0] * k[2] * v + k[1] * s},
           {k[1] * k[0] * v + k[2] * s, c + k[1] * k[1] * v, k[1] * k[2] * v - k[0] * s},
           {k[2] * k[0] * v - k[1] * s, k[2] * k[1] * v + k[0] * s, c + k[2] * k[2] * v}}};
}

// The shortest rotation taking unit a onto unit b. Opposite vectors have no unique shortest
// rotation; any half turn about an axis perpendicular to a does.
Mat3 swing(const Vec3& a, const Vec3& b) {
  const Vec3 k = cross(a, b);
  const double s = norm(k), c = dot(a, b);
  if (s < 1e-12) {
    if (c > 0) return kIdentity;
    Vec3 other = std::abs(a[0]) < 0.9 ? Vec3{1, 0, 0} : Vec3{0, 1, 0};
    Vec3 n = cross(a, other);
    return axis_angle(scale(n, 1 / norm(n)), std::numbers::pi);
  }
  return axis_angle(scale(k, 1 / s), std::atan2(s, c));
}

// The body frame of a branching joint: x from the right child to the left child, y towards the up
// child (made orthogonal to x), z = x × y (forward for the skeleton's rest pose). Returns false when
// the children are degenerate (coincident or collinear), so the caller can keep the last frame.
bool body_frame(const Vec3& origin, const Vec3& left, const Vec3& right, const Vec3& up, Mat3& out) {
  Vec3 x = sub(left, right);
  const double nx = norm(x);
  if (nx < kTiny) return false;
  x = scale(x, 1 / nx);
  Vec3 y = sub(up, origin);
  y = sub(y, scale(x, dot(y, x)));
  const double ny = norm(y);
  if (ny < kTiny) return false;
  y = scale(y, 1 / ny);
  const Vec3 z = cross(x, y);
  for (int i = 0; i < 3; ++i) out[i] = {x[i], y[i], z[i]};
  return true;
}

// R = Rz(a)·Rx(b)·Ry(c) -> (a, b, c) in degrees. At gimbal lock (|b| = 90°) c is set to 0.
Vec3 euler_zxy(const Mat3& r) {
  const double sb = std::clamp(r[2][1], -1.0, 1.0);
  const double b = std::asin(sb);
  double a, c;
  if (std::abs(sb) < 1 - 1e-12) {
    a = std::atan2(-r[0][1], r[1][1]);
    c = std::atan2(-r[2][0], r[2][2]);
  } else {
    a = std::atan2(r[1][0], r[0][0]);
    c = 0;
  }
  const double deg = 180.0 / std::numbers::pi;
  return {a * deg, b * deg, c * deg};
}

struct Branch {
  int joint, left, right, up;
};
constexpr std::array<Branch, 2> kBranches = {{{kPelvis, kLeftHip, kRightHip, kSpine1},
                                              {kSpine3, kLeftCollar, kRightCollar, kNeck}}};

int branch_of(int joint) {
  for (size_t i = 0; i < kBranches.size(); ++i)
    if (kBranches[i].joint == joint) return static_cast<int>(i);
  return -1;
}

// The only child of a joint, -1 for a leaf; branching joints are handled by body frames.
std::array<int, kJoints> single_child() {
  std::array<int, kJoints> child;
  child.fill(-1);
  for (int j = 1; j < kJoints; ++j)
    if (branch_of(kParents[j]) < 0) child[kParents[j]] = j;
  return child;
}

// Hierarchy order (depth first, children by index): the order of the motion columns.
void depth_first(int j, std::vector<int>& order) {
  order.push_back(j);
  for (int c = 1; c < kJoints; ++c)
    if (kParents[c] == j) depth_first(c, order);
}

void append(std::string& out, const char* fmt, double v) {
  char buf[64];
  const int n = std::snprintf(buf, sizeof buf, fmt, std::abs(v) < 5e-7 ? 0.0 : v);  // no "-0.000000"
  out.append(buf, n);
}

}  // namespace

std::string joints_to_bvh(const Tensor& joints, double fps, const BvhOptions& opt) {
  const Shape& s = joints.shape();
  PM_CHECK(s.ndim() == 3 && s[1] == kJoints && s[2] == 3, "joints_to_bvh: expected joints of shape (T, 22, 3), got ",
           s);
  const int64_t T = s[0];
  PM_CHECK(T >= 1, "joints_to_bvh: expected at least one frame, got 0");
  PM_CHECK(std::isfinite(fps) && fps > 0, "joints_to_bvh: expected a positive fps, got ", fps);
  PM_CHECK(std::isfinite(opt.scale) && opt.scale > 0, "joints_to_bvh: expected a positive scale, got ", opt.scale);
  const float* jp = joints.data();
  for (int64_t i = 0; i < joints.numel(); ++i)
    PM_CHECK(std::isfinite(jp[i]), "joints_to_bvh: joints contain NaN or infinity (value ", i, ")");
  auto P = [&](int64_t t, int j) -> Vec3 {
    const float* p = jp + (t * kJoints + j) * 3;
    return {p[0], p[1], p[2]};
  };

  // Body frames of the branching joints per frame, (T) each.
  std::vector<std::vector<Mat3>> frames(kBranches.size(), std::vector<Mat3>(T));
  for (size_t b = 0; b < kBranches.size(); ++b) {
    const Branch& br = kBranches[b];
    Mat3 last = kIdentity;
    for (int64_t t = 0; t < T; ++t) {
      if (body_frame(P(t, br.joint), P(t, br.left), P(t, br.right), P(t, br.up), frames[b][t])) last = frames[b][t];
      else frames[b][t] = last;
    }
  }

  // Rest offsets (metres): measured placement in the body frame for children of branching
  // joints, mean length along kRawOffsets for the others.
  std::array<Vec3, kJoints> offset{};
  std::array<double, kJoints> length{};
  for (int j = 1; j < kJoints; ++j) {
    const int par = kParents[j], b = branch_of(par);
    Vec3 sum{};
    double len = 0;
    for (int64_t t = 0; t < T; ++t) {
      const Vec3 d = sub(P(t, j), P(t, par));
      len += norm(d);
      if (b >= 0) sum = add(sum, rotate_t(frames[b][t], d));
    }
    length[j] = len / T;
    const auto& raw = kRawOffsets[j];
    offset[j] = b >= 0 ? scale(sum, 1.0 / T) : Vec3{raw[0] * length[j], raw[1] * length[j], raw[2] * length[j]};
  }
  std::array<Vec3, kJoints> rest_dir{};
  for (int j = 1; j < kJoints; ++j) {
    const double n = norm(offset[j]);
    const auto& raw = kRawOffsets[j];
    rest_dir[j] = n > kTiny ? scale(offset[j], 1 / n) : Vec3{raw[0], raw[1], raw[2]};
  }

  const auto child = single_child();
  std::vector<int> order;
  depth_first(kPelvis, order);
  const double k = opt.scale;
  // Decimals so that printing loses well under a millimetre: 4 in centimetres, 6 in metres.
  const int pos_decimals = std::max(0, 6 - static_cast<int>(std::lround(std::log10(k))));
  char pos_fmt[16];
  std::snprintf(pos_fmt, sizeof pos_fmt, "%%.%df", pos_decimals);

  std::string out = "HIERARCHY\n";
  // Hierarchy, written recursively with End Sites on the leaves.
  auto write_joint = [&](auto&& self, int j, int depth) -> void {
    const std::string ind(2 * depth, ' ');
    out += ind + (j == kPelvis ? "ROOT " : "JOINT ") + std::string(kJointNames[j]) + "\n" + ind + "{\n";
    out += ind + "  OFFSET";
    for (int i = 0; i < 3; ++i) {
      out += ' ';
      append(out, pos_fmt, offset[j][i] * k);
    }
    out += "\n";
    out += ind + (j == kPelvis ? "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
                               : "  CHANNELS 3 Zrotation Xrotation Yrotation\n");
    bool leaf = true;
    for (int c = 1; c < kJoints; ++c)
      if (kParents[c] == j) {
        leaf = false;
        self(self, c, depth + 1);
      }
    if (leaf) {
      // The End Site continues the leaf's bone by half its length (at least 1 cm) so that
      // viewers draw the last bone.
      const Vec3 end = scale(rest_dir[j], std::max(0.5 * length[j], 0.01));
      out += ind + "  End Site\n" + ind + "  {\n" + ind + "    OFFSET";
      for (int i = 0; i < 3; ++i) {
        out += ' ';
        append(out, pos_fmt, end[i] * k);
      }
      out += "\n" + ind + "  }\n";
    }
    out += ind + "}\n";
  };
  write_joint(write_joint, kPelvis, 0);

  out += "MOTION\nFrames: " + std::to_string(T) + "\n";
  char buf[64];
  std::snprintf(buf, sizeof buf, "Frame Time: %.8f\n", 1.0 / fps);
  out += buf;

  std::array<Mat3, kJoints> global{}, local{};
  std::array<Vec3, kJoints> fk{};  // positions the file will reproduce, to aim each bone from
  for (int64_t t = 0; t < T; ++t) {
    global[kPelvis] = frames[0][t];
    local[kPelvis] = global[kPelvis];
    fk[kPelvis] = P(t, kPelvis);
    for (int j = 1; j < kJoints; ++j) {  // parents come before children in index order
      const int par = kParents[j];
      fk[j] = add(fk[par], rotate(global[par], offset[j]));
      const int b = branch_of(j);
      if (b >= 0) {
        global[j] = frames[b][t];
      } else if (child[j] >= 0) {
        // Aim from the reconstructed joint, not the measured one, so errors do not pile up
        // along a chain when bone lengths vary.
        const Vec3 d = sub(P(t, child[j]), fk[j]);
        const double n = norm(d);
        global[j] = n > kTiny ? mul(swing(rotate(global[par], rest_dir[child[j]]), scale(d, 1 / n)), global[par])
                              : global[par];
      } else {
        global[j] = global[par];
      }
      local[j] = mul_t(global[par], global[j]);
    }
    bool first = true;
    for (int j : order) {
      if (j == kPelvis) {
        for (int i = 0; i < 3; ++i) {
          if (!first) out += ' ';
          first = false;
          append(out, pos_fmt, fk[kPelvis][i] * k);
        }
      }
      const Vec3 e = euler_zxy(local[j]);
      for (int i = 0; i < 3; ++i) {
        out += ' ';
        append(out, "%.5f", e[i]);
      }
    }
    out += '\n';
  }
  return out;
}

void write_bvh(const std::string& path, const Tensor& joints, double fps, const BvhOptions& opt) {
  const std::string text = joints_to_bvh(joints, fps, opt);
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  PM_CHECK(f.good(), path, ": cannot open for writing");
  f.write(text.data(), static_cast<std::streamsize>(text.size()));
  f.close();
  PM_CHECK(!f.fail(), path, ": write failed (disk full?)");
}

std::vector<std::string> export_bvh(const MotionFile& mf, const std::string& path, const BvhOptions& opt) {
  validate_motion_file(mf);
  namespace fs = std::filesystem;
  const int64_t S = mf.num_samples(), P = mf.num_persons();
  const fs::path base(path);
  const std::string ext = base.has_extension() ? base.extension().string() : ".bvh";
  std::vector<std::string> written;
  for (int64_t s = 0; s < S; ++s)
    for (int64_t p = 0; p < P; ++p) {
      std::string out = path;
      if (S * P > 1) {
        char suffix[64];
        if (P > 1) std::snprintf(suffix, sizeof suffix, "_s%02lld_p%lld", static_cast<long long>(s),
                                 static_cast<long long>(p));
        else std::snprintf(suffix, sizeof suffix, "_s%02lld", static_cast<long long>(s));
        out = (base.parent_path() / (base.stem().string() + suffix + ext)).string();
      }
      Tensor j = motion_joints(mf, s, p).narrow(0, 0, mf.length(s));
      write_bvh(out, j, mf.fps, opt);
      written.push_back(out);
    }
  return written;
}

}  // namespace pm::data
