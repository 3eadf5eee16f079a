// See trajectory.h.
#include "data/trajectory.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>

#include "data/masks.h"
#include "data/quaternion.h"
#include "data/skeleton.h"
#include "tensor/check.h"

namespace pm::data {

namespace {

std::string trim(std::string_view s) {
  const size_t b = s.find_first_not_of(" \t\r\n"), e = s.find_last_not_of(" \t\r\n");
  return b == std::string_view::npos ? std::string() : std::string(s.substr(b, e - b + 1));
}

std::vector<std::string> split_commas(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  for (std::string field; std::getline(ss, field, ',');) out.push_back(trim(field));
  if (!line.empty() && line.back() == ',') out.emplace_back();
  return out;
}

bool parse_number(const std::string& s, double& out) {
  if (s.empty()) return false;
  char* end = nullptr;
  errno = 0;
  out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && errno == 0;
}

// Angle a − b wrapped into (−π, π].
double wrap(double a) {
  while (a > std::numbers::pi) a -= 2 * std::numbers::pi;
  while (a <= -std::numbers::pi) a += 2 * std::numbers::pi;
  return a;
}

// (x, z) rotated about +y by yaw (+Z goes to (sin yaw, cos yaw)).
std::pair<double, double> rotate_xz(double x, double z, double yaw) {
  const double c = std::cos(yaw), s = std::sin(yaw);
  return {c * x + s * z, -s * x + c * z};
}

void check_trajectory(const Tensor& t, const std::string& what) {
  PM_CHECK(t.defined() && t.ndim() == 2 && t.size(1) == 3, "trajectory features: expected ", what,
           " as (T, 3) positions, got ", t.defined() ? t.shape().str() : "undefined");
}

}  // namespace

Tensor read_trajectory_csv(const std::string& path, bool horizontal, int64_t max_frames) {
  std::ifstream in(path);
  PM_CHECK(in, "trajectory ", path, ": cannot open the file");
  const std::vector<std::string> need = horizontal ? std::vector<std::string>{"x", "z"} : std::vector<std::string>{"x", "y", "z"};
  const char* expect = horizontal ? "x,z (the root path)" : "x,y,z (a joint)";
  std::string line;
  int64_t line_no = 0;
  std::vector<std::string> header;
  while (header.empty() && std::getline(in, line)) {
    ++line_no;
    if (!trim(line).empty()) header = split_commas(line);
  }
  PM_CHECK(!header.empty(), "trajectory ", path, ": the file is empty; expected a header line ", expect,
           " and one line per frame");
  double ignored = 0;
  PM_CHECK(!parse_number(header[0], ignored), "trajectory ", path, ": line ", line_no,
           " holds numbers; expected a header line naming the columns, ", expect);
  std::vector<int> column(3, -1);  // x, y, z
  std::string found;
  for (size_t i = 0; i < header.size(); ++i) {
    std::string h = header[i];
    for (auto& ch : h) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    found += (found.empty() ? "" : ", ") + header[i];
    if (h == "x") column[0] = static_cast<int>(i);
    if (h == "y") column[1] = static_cast<int>(i);
    if (h == "z") column[2] = static_cast<int>(i);
  }
  for (const auto& name : need)
    PM_CHECK(column[name[0] - 'x'] >= 0, "trajectory ", path, ": no column '", name, "'; expected columns ", expect,
             ", found ", found);

  std::vector<float> values;
  const char* names[3] = {"x", "y", "z"};
  while (std::getline(in, line)) {
    ++line_no;
    if (trim(line).empty()) continue;
    const std::vector<std::string> fields = split_commas(line);
    PM_CHECK(fields.size() == header.size(), "trajectory ", path, ": line ", line_no, " has ", fields.size(),
             " fields; the header has ", header.size());
    for (int c = 0; c < 3; ++c) {
      if (horizontal && c == 1) {
        values.push_back(NAN);
        continue;
      }
      double v = 0;
      const std::string& f = fields[static_cast<size_t>(column[c])];
      PM_CHECK(parse_number(f, v) && std::isfinite(v), "trajectory ", path, ": line ", line_no, ", column ", names[c], ": '",
               f, "' is not a finite number");
      values.push_back(static_cast<float>(v));
    }
    const int64_t T = static_cast<int64_t>(values.size()) / 3;
    if (T >= 2) {
      const float* a = values.data() + (T - 2) * 3;
      const float* b = a + 3;
      const double dx = b[0] - a[0], dz = b[2] - a[2], dy = horizontal ? 0.0 : b[1] - a[1];
      const double jump = std::sqrt(dx * dx + dy * dy + dz * dz);
      PM_CHECK(jump <= kMaxJumpMetres, "trajectory ", path, ": line ", line_no, " moves ", jump,
               " m from the frame before; no human moves more than ", kMaxJumpMetres, " m in a frame (10 m/s at 20 fps)");
    }
  }
  const int64_t T = static_cast<int64_t>(values.size()) / 3;
  PM_CHECK(T >= kMinTrajectoryFrames, "trajectory ", path, ": ", T, " frames; expected at least ", kMinTrajectoryFrames);
  PM_CHECK(T <= max_frames, "trajectory ", path, ": ", T, " frames; the model handles at most ", max_frames);
  return Tensor::from_vector(Shape{T, 3}, values);
}

Tensor place_joints(const Tensor& joints, const Placement& p) {
  PM_CHECK(joints.defined() && joints.ndim() >= 1 && joints.size(joints.ndim() - 1) == 3,
           "place_joints: expected positions (..., 3), got ", joints.defined() ? joints.shape().str() : "undefined");
  Tensor out = joints.clone();
  float* d = out.data();
  for (int64_t i = 0; i < out.numel() / 3; ++i) {
    const auto [x, z] = rotate_xz(d[3 * i], d[3 * i + 2], p.yaw);
    d[3 * i] = static_cast<float>(x + p.x);
    d[3 * i + 2] = static_cast<float>(z + p.z);
  }
  return out;
}

TrajectoryFeatures trajectory_features(const Tensor& root_path, const std::vector<std::pair<std::string, Tensor>>& joints,
                                       float root_height) {
  PM_CHECK(root_path.defined() || !joints.empty(), "trajectory features: expected a root path or at least one joint");
  const int64_t T = root_path.defined() ? root_path.size(0) : joints.front().second.size(0);
  if (root_path.defined()) check_trajectory(root_path, "the root path");
  for (const auto& [name, tr] : joints) {
    check_trajectory(tr, name);
    PM_CHECK(tr.size(0) == T, "trajectory features: ", name, " has ", tr.size(0), " frames, the ",
             root_path.defined() ? "root path " : "first trajectory ", T);
    const std::vector<int> f = joint_feature_indices(name);  // throws for unknown names
    PM_CHECK(!f.empty(), "trajectory features: the pelvis is the root; give it as the root path");
  }
  PM_CHECK(T >= 2, "trajectory features: expected at least 2 frames, got ", T);

  TrajectoryFeatures out;
  out.features = Tensor::zeros(Shape{T, kFeatures});
  float* feat = out.features.data();
  // Canonical root positions (x, z) and heading ψ (the forward vector's angle from +Z about +y).
  std::vector<double> cx(static_cast<size_t>(T), 0.0), cz(static_cast<size_t>(T), 0.0), psi(static_cast<size_t>(T), 0.0);
  if (root_path.defined()) {
    const float* p = root_path.data();
    std::vector<double> heading(static_cast<size_t>(T), NAN);
    for (int64_t t = 0; t < T; ++t) {
      const int64_t a = std::max<int64_t>(t - 1, 0), b = std::min<int64_t>(t + 1, T - 1);
      const double dx = p[3 * b] - p[3 * a], dz = p[3 * b + 2] - p[3 * a + 2];
      if (std::hypot(dx, dz) / static_cast<double>(b - a) >= 0.002) heading[static_cast<size_t>(t)] = std::atan2(dx, dz);
    }
    double last = NAN;  // hold the heading where the root stands still; back-fill the start
    for (int64_t t = 0; t < T && std::isnan(last); ++t) last = heading[static_cast<size_t>(t)];
    if (std::isnan(last)) last = 0;
    for (int64_t t = 0; t < T; ++t) {
      const double h = heading[static_cast<size_t>(t)];
      if (!std::isnan(h)) last = t == 0 ? h : psi[static_cast<size_t>(t - 1)] + wrap(h - psi[static_cast<size_t>(t - 1)]);
      psi[static_cast<size_t>(t)] = last;
    }
    out.placement = {p[0], p[2], psi[0]};
    for (int64_t t = 0; t < T; ++t) {
      const auto [x, z] = rotate_xz(p[3 * t] - p[0], p[3 * t + 2] - p[2], -out.placement.yaw);
      cx[static_cast<size_t>(t)] = x, cz[static_cast<size_t>(t)] = z;
      psi[static_cast<size_t>(t)] -= out.placement.yaw;
    }
    out.masks.push_back("root_horizontal");
  }
  // recover_from_ric's root rotation of frame t is (cos θ, 0, sin θ, 0) with θ = −ψ/2, and frame
  // t − 1's features carry θ_t − θ_{t−1} and the step c_t − c_{t−1} rotated into frame t.
  std::vector<Quat> rot(static_cast<size_t>(T));
  for (int64_t t = 0; t < T; ++t) {
    const double theta = -psi[static_cast<size_t>(t)] / 2;
    rot[static_cast<size_t>(t)] = Quat{std::cos(theta), 0, std::sin(theta), 0};
  }
  for (int64_t t = 0; t < T; ++t) {
    float* row = feat + t * kFeatures;
    const int64_t n = std::min<int64_t>(t + 1, T - 1), c = n - 1;  // the last frame repeats the one before
    row[feat::kRootRotVel] = static_cast<float>((psi[static_cast<size_t>(c)] - psi[static_cast<size_t>(n)]) / 2);
    const Vec3 step = qrot(rot[static_cast<size_t>(n)], Vec3{cx[static_cast<size_t>(n)] - cx[static_cast<size_t>(c)], 0,
                                                            cz[static_cast<size_t>(n)] - cz[static_cast<size_t>(c)]});
    row[feat::kRootLinVel] = static_cast<float>(step[0]);
    row[feat::kRootLinVel + 1] = static_cast<float>(step[2]);
    row[feat::kRootY] = root_height;
  }
  for (const auto& [name, tr] : joints) {
    const int first = joint_feature_indices(name).front();
    const float* q = tr.data();
    for (int64_t t = 0; t < T; ++t) {
      const auto [x, z] = rotate_xz(q[3 * t] - out.placement.x, q[3 * t + 2] - out.placement.z, -out.placement.yaw);
      const Vec3 ric = qrot(rot[static_cast<size_t>(t)],
                            Vec3{x - cx[static_cast<size_t>(t)], q[3 * t + 1], z - cz[static_cast<size_t>(t)]});
      for (int k = 0; k < 3; ++k) feat[t * kFeatures + first + k] = static_cast<float>(ric[k]);
    }
    out.masks.push_back(name);
  }
  return out;
}

void write_trajectory_csv(const std::string& path, const Tensor& points, bool horizontal) {
  PM_CHECK(points.defined() && points.ndim() == 2 && points.size(1) == 3, "trajectory csv: expected points (T, 3), got ",
           points.defined() ? points.shape().str() : "undefined");
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    PM_CHECK(out, "trajectory csv: cannot write ", path);
    out << (horizontal ? "x,z\n" : "x,y,z\n");
    char line[96];
    for (int64_t t = 0; t < points.size(0); ++t) {
      const float* p = points.data() + 3 * t;
      if (horizontal)
        std::snprintf(line, sizeof line, "%.5f,%.5f\n", p[0], p[2]);
      else
        std::snprintf(line, sizeof line, "%.5f,%.5f,%.5f\n", p[0], p[1], p[2]);
      out << line;
    }
    PM_CHECK(out.good(), "trajectory csv: writing ", path, " failed");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  PM_CHECK(!ec, "trajectory csv: cannot move ", tmp, " to ", path, ": ", ec.message());
}

namespace {

using Stroke = std::vector<std::pair<double, double>>;  // (u, v) in a letter's unit box

// The letters of "hello" as pen paths, u right, v up, each in [0, 1]².
std::vector<Stroke> hello_letters() {
  Stroke h = {{0, 1}, {0, 0}, {0, 0.45}, {0.2, 0.6}, {0.5, 0.62}, {0.75, 0.5}, {0.8, 0.3}, {0.8, 0}};
  Stroke e, o;
  e.push_back({0.05, 0.3});
  e.push_back({0.8, 0.3});
  for (int k = 0; k <= 12; ++k) {  // the bowl: from the bar's end round the top and down to the bottom right
    const double a = std::numbers::pi * (0.0 + 1.6 * k / 12.0);
    e.push_back({0.42 + 0.38 * std::cos(a), 0.3 + 0.3 * std::sin(a)});
  }
  Stroke l = {{0.3, 0}, {0.3, 1}, {0.35, 0}};
  for (int k = 0; k <= 16; ++k) {
    const double a = std::numbers::pi / 2 + 2 * std::numbers::pi * k / 16.0;
    o.push_back({0.45 + 0.38 * std::cos(a), 0.3 + 0.3 * std::sin(a)});
  }
  return {h, e, l, l, o};
}

}  // namespace

HelloPaths hello_paths(int64_t frames) {
  PM_CHECK(frames >= kMinTrajectoryFrames, "hello paths: expected at least ", kMinTrajectoryFrames, " frames, got ", frames);
  // The word on a wall to the body's left (+X is left when facing +Z): 0.2 m letters, 0.28 m
  // tall, 1.05 to 1.33 m high, in the plane x = 0.42, running along +Z. The root walks straight
  // along +Z beside it and keeps up with the writing; seen from the body's right (the viewer's
  // #yaw=-1.57), the word reads left to right.
  const double letter = 0.2, gap = 0.05, height = 0.28, wall = 0.42, lead = 0.1;
  std::vector<std::pair<double, double>> pts;  // (along the wall z, height y)
  const auto letters = hello_letters();
  for (size_t i = 0; i < letters.size(); ++i)
    for (const auto& [u, v] : letters[i]) pts.push_back({static_cast<double>(i) * (letter + gap) + u * letter, 1.05 + v * height});
  std::vector<double> arc(pts.size(), 0.0);
  for (size_t i = 1; i < pts.size(); ++i)
    arc[i] = arc[i - 1] + std::hypot(pts[i].first - pts[i - 1].first, pts[i].second - pts[i - 1].second);
  const double length = static_cast<double>(letters.size()) * (letter + gap) - gap;
  HelloPaths out;
  out.root = Tensor::empty(Shape{frames, 3});
  out.left_wrist = Tensor::empty(Shape{frames, 3});
  size_t seg = 1;
  for (int64_t t = 0; t < frames; ++t) {
    const double u = static_cast<double>(t) / static_cast<double>(frames - 1);
    out.root.data()[3 * t] = 0.0f;
    out.root.data()[3 * t + 1] = 0.93f;
    out.root.data()[3 * t + 2] = static_cast<float>(length * u);
    const double s = u * arc.back();  // the pen moves at a constant speed along the strokes
    while (seg + 1 < pts.size() && arc[seg] < s) ++seg;
    const double span = arc[seg] - arc[seg - 1], w = span > 0 ? (s - arc[seg - 1]) / span : 0.0;
    out.left_wrist.data()[3 * t] = static_cast<float>(wall);
    out.left_wrist.data()[3 * t + 1] = static_cast<float>(pts[seg - 1].second + w * (pts[seg].second - pts[seg - 1].second));
    out.left_wrist.data()[3 * t + 2] =
        static_cast<float>(lead + pts[seg - 1].first + w * (pts[seg].first - pts[seg - 1].first));
  }
  return out;
}

}  // namespace pm::data
