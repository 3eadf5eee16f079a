// Motion metrics (metrics.h). Accumulation is in double and in a fixed order, so results do not
// depend on threads (there are none: these run once per evaluated sample).
#include "data/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "data/skeleton.h"
#include "tensor/check.h"

namespace pm::data {

namespace {

void check_joints(const Tensor& j, const char* op, const char* name = "joints") {
  const Shape& s = j.shape();
  PM_CHECK(s.ndim() == 3 && s[1] == kJoints && s[2] == 3, op, ": expected ", name, " of shape (T, 22, 3), got ", s);
}

double dist(const float* a, const float* b) {
  const double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

}  // namespace

double foot_skating_ratio(const Tensor& joints, const FootSkatingOptions& opt) {
  check_joints(joints, "foot_skating_ratio");
  const int64_t T = joints.size(0);
  PM_CHECK(T >= 2, "foot_skating_ratio: expected at least 2 frames, got ", T);
  PM_CHECK(opt.window >= 1 && opt.fps > 0, "foot_skating_ratio: expected window >= 1 and fps > 0, got window ",
           opt.window, ", fps ", opt.fps);
  const float* p = joints.data();
  const int64_t steps = T - 1;
  std::vector<char> skating(steps, 0);
  for (int foot : {kLeftFoot, kRightFoot}) {
    auto at = [&](int64_t t) { return p + (t * kJoints + foot) * 3; };
    std::vector<double> speed(steps);  // xz only: sliding, not lifting
    for (int64_t i = 0; i < steps; ++i) {
      const double dx = at(i + 1)[0] - at(i)[0], dz = at(i + 1)[2] - at(i)[2];
      speed[i] = std::sqrt(dx * dx + dz * dz) * opt.fps;
    }
    // The window of scipy's uniform_filter1d(size, origin=0): steps [i - size/2, i + (size-1)/2],
    // so centred for an odd size and one step further back for an even one.
    const int64_t lo = opt.window / 2, hi = (opt.window - 1) / 2;
    for (int64_t i = 0; i < steps; ++i) {
      double sum = 0;
      for (int64_t k = i - lo; k <= i + hi; ++k)
        if (k >= 0 && k < steps) sum += speed[k];
      const double avg = sum / opt.window;
      const bool contact = at(i)[1] < opt.height && at(i + 1)[1] < opt.height;
      if (contact && speed[i] > opt.speed && avg > opt.speed) skating[i] = 1;
    }
  }
  int64_t n = 0;
  for (char s : skating) n += s;
  return static_cast<double>(n) / static_cast<double>(steps);
}

Tensor jerk(const Tensor& joints, double fps) {
  check_joints(joints, "jerk");
  const int64_t T = joints.size(0);
  PM_CHECK(T >= 4, "jerk: expected at least 4 frames (a third difference), got ", T);
  PM_CHECK(fps > 0, "jerk: expected fps > 0, got ", fps);
  Tensor out = Tensor::empty(Shape{T - 3, kJoints});
  const float* p = joints.data();
  const double f3 = fps * fps * fps;
  for (int64_t i = 0; i + 3 < T; ++i)
    for (int j = 0; j < kJoints; ++j) {
      double sq = 0;
      for (int c = 0; c < 3; ++c) {
        auto v = [&](int64_t t) { return static_cast<double>(p[(t * kJoints + j) * 3 + c]); };
        const double d3 = v(i + 3) - 3 * v(i + 2) + 3 * v(i + 1) - v(i);
        sq += d3 * d3;
      }
      out.data()[i * kJoints + j] = static_cast<float>(std::sqrt(sq) * f3);
    }
  return out;
}

JerkStats jerk_stats(const Tensor& joints, int64_t begin, int64_t end, double fps) {
  check_joints(joints, "jerk_stats");
  const int64_t T = joints.size(0);
  PM_CHECK(begin >= 0 && end <= T && end - begin >= 4, "jerk_stats: expected a window [begin, end) inside [0, ", T,
           ") of at least 4 frames, got [", begin, ", ", end, ")");
  const Tensor j = jerk(joints.narrow(0, begin, end - begin), fps);  // (end-begin-3, 22)
  JerkStats st;
  for (int64_t i = 0; i < j.size(0); ++i) {
    double m = 0;
    for (int k = 0; k < kJoints; ++k) m = std::max(m, static_cast<double>(j.data()[i * kJoints + k]));
    st.profile.push_back(m);
    st.peak = std::max(st.peak, m);
    st.area += m / fps;
  }
  return st;
}

ControlErrors control_errors(const Tensor& pred, const Tensor& target, const Tensor& mask) {
  const Shape& ps = pred.shape();
  PM_CHECK(ps.ndim() == 4 && ps[2] == kJoints && ps[3] == 3,
           "control_errors: expected pred of shape (N, T, 22, 3), got ", ps);
  PM_CHECK(target.shape() == ps, "control_errors: expected target of shape ", ps, " (as pred), got ", target.shape());
  const Shape want_mask{ps[0], ps[1], kJoints};
  PM_CHECK(mask.shape() == want_mask, "control_errors: expected mask of shape ", want_mask, ", got ", mask.shape());
  const int64_t N = ps[0], T = ps[1];
  ControlErrors e;
  for (int64_t n = 0; n < N; ++n) {
    int64_t count = 0, over20 = 0, over50 = 0;
    double sum = 0;
    for (int64_t t = 0; t < T; ++t)
      for (int j = 0; j < kJoints; ++j) {
        const int64_t idx = (n * T + t) * kJoints + j;
        if (mask.data()[idx] == 0) continue;
        const double d = dist(pred.data() + idx * 3, target.data() + idx * 3);
        PM_CHECK(std::isfinite(d), "control_errors: non-finite pred or target at a controlled location (sequence ",
                 n, ", frame ", t, ", joint ", j, ")");
        ++count;
        sum += d;
        over20 += d > 0.2;
        over50 += d > 0.5;
      }
    if (count == 0) continue;
    ++e.sequences;
    e.traj_err_20cm += over20 > 0;
    e.traj_err_50cm += over50 > 0;
    e.loc_err_20cm += static_cast<double>(over20) / count;
    e.loc_err_50cm += static_cast<double>(over50) / count;
    e.avg_err += sum / count;
  }
  PM_CHECK(e.sequences > 0, "control_errors: expected at least one controlled location (mask != 0), got none in ", N,
           " sequences");
  const double k = 1.0 / static_cast<double>(e.sequences);
  e.traj_err_20cm *= k;
  e.traj_err_50cm *= k;
  e.loc_err_20cm *= k;
  e.loc_err_50cm *= k;
  e.avg_err *= k;
  return e;
}

MpjpeWindows mpjpe_windows(const Tensor& pred, const Tensor& gt, double fps, const std::vector<double>& seconds) {
  const Shape& s = pred.shape();
  PM_CHECK(s.ndim() >= 3 && s.size(-2) == kJoints && s.size(-1) == 3,
           "mpjpe_windows: expected pred of shape (..., T, 22, 3), got ", s);
  PM_CHECK(gt.shape() == s, "mpjpe_windows: expected gt of shape ", s, " (as pred), got ", gt.shape());
  PM_CHECK(fps > 0, "mpjpe_windows: expected fps > 0, got ", fps);
  const int64_t T = s.size(-3), M = s.prod(0, s.ndim() - 3);
  MpjpeWindows w;
  w.seconds = seconds;
  for (double sec : seconds) {
    const auto frames = static_cast<int64_t>(std::llround(sec * fps));
    PM_CHECK(frames >= 1 && frames <= T, "mpjpe_windows: a ", sec, " s window needs ", frames,
             " frames at ", fps, " fps, but the prediction has T = ", T);
    double all = 0, root = 0;
    for (int64_t m = 0; m < M; ++m)
      for (int64_t t = 0; t < frames; ++t)
        for (int j = 0; j < kJoints; ++j) {
          const int64_t idx = ((m * T + t) * kJoints + j) * 3;
          const double d = dist(pred.data() + idx, gt.data() + idx);
          all += d;
          if (j == kPelvis) root += d;
        }
    const double n = static_cast<double>(M * frames);
    w.global.push_back(all / (n * kJoints));
    w.root.push_back(root / n);
    w.no_root.push_back((all - root) / (n * (kJoints - 1)));
  }
  return w;
}

BoneLengthStats bone_length_variation(const Tensor& joints) {
  check_joints(joints, "bone_length_variation");
  const int64_t T = joints.size(0);
  PM_CHECK(T >= 1, "bone_length_variation: expected at least one frame, got 0");
  const float* p = joints.data();
  BoneLengthStats st;
  st.mean.assign(kJoints, 0);
  st.stddev.assign(kJoints, 0);
  st.max_dev.assign(kJoints, 0);
  std::vector<double> len(T);
  for (int j = 1; j < kJoints; ++j) {
    double sum = 0;
    for (int64_t t = 0; t < T; ++t) {
      len[t] = dist(p + (t * kJoints + j) * 3, p + (t * kJoints + kParents[j]) * 3);
      sum += len[t];
    }
    const double mean = sum / T;
    double var = 0, dev = 0;
    for (int64_t t = 0; t < T; ++t) {
      var += (len[t] - mean) * (len[t] - mean);
      dev = std::max(dev, std::abs(len[t] - mean));
    }
    st.mean[j] = mean;
    st.stddev[j] = std::sqrt(var / T);
    st.max_dev[j] = dev;
    st.mean_std += st.stddev[j] / (kJoints - 1);
    st.max_dev_all = std::max(st.max_dev_all, dev);
  }
  return st;
}

GroundPenetration ground_penetration(const Tensor& joints, double floor) {
  check_joints(joints, "ground_penetration");
  const int64_t T = joints.size(0);
  PM_CHECK(T >= 1, "ground_penetration: expected at least one frame, got 0");
  const float* p = joints.data();
  GroundPenetration g;
  for (int64_t t = 0; t < T; ++t) {
    double lowest = std::numeric_limits<double>::infinity();
    for (int j = 0; j < kJoints; ++j) lowest = std::min(lowest, static_cast<double>(p[(t * kJoints + j) * 3 + 1]));
    const double depth = std::max(0.0, floor - lowest);
    g.mean += depth / T;
    g.max = std::max(g.max, depth);
    g.fraction += depth > 0 ? 1.0 / T : 0.0;
  }
  return g;
}

PersonDistance min_person_distance(const Tensor& a, const Tensor& b) {
  check_joints(a, "min_person_distance", "person a");
  check_joints(b, "min_person_distance", "person b");
  PM_CHECK(a.size(0) == b.size(0), "min_person_distance: expected both persons to have the same frames, got ",
           a.size(0), " and ", b.size(0));
  const int64_t T = a.size(0);
  PM_CHECK(T >= 1, "min_person_distance: expected at least one frame, got 0");
  PersonDistance d;
  d.min = std::numeric_limits<double>::infinity();
  for (int64_t t = 0; t < T; ++t) {
    double m = std::numeric_limits<double>::infinity();
    for (int i = 0; i < kJoints; ++i)
      for (int j = 0; j < kJoints; ++j)
        m = std::min(m, dist(a.data() + (t * kJoints + i) * 3, b.data() + (t * kJoints + j) * 3));
    d.per_frame.push_back(m);
    if (m < d.min) {
      d.min = m;
      d.frame = t;
    }
  }
  return d;
}

InteractionStats interaction_stats(const Tensor& a, const Tensor& b, double overlap_radius) {
  check_joints(a, "interaction_stats", "person a");
  check_joints(b, "interaction_stats", "person b");
  PM_CHECK(a.size(0) == b.size(0) && a.size(0) >= 1, "interaction_stats: expected both persons to have the same "
           "frames (at least one), got ", a.size(0), " and ", b.size(0));
  const int64_t T = a.size(0);
  constexpr int kLHip = 1, kRHip = 2, kLShoulder = 16, kRShoulder = 17, kLWrist = 20, kRWrist = 21;
  auto at = [](const Tensor& x, int64_t t, int j) { return x.data() + (t * kJoints + j) * 3; };
  // The ground-plane cosine between p's forward direction and the direction from p to q.
  auto facing = [&](const Tensor& p, const Tensor& q, int64_t t) {
    const float *lh = at(p, t, kLHip), *rh = at(p, t, kRHip), *ls = at(p, t, kLShoulder), *rs = at(p, t, kRShoulder);
    const double ax = (rh[0] - lh[0]) + (rs[0] - ls[0]), az = (rh[2] - lh[2]) + (rs[2] - ls[2]);
    const double fx = az, fz = -ax;  // (0, 1, 0) × (ax, ay, az)
    const double dx = at(q, t, 0)[0] - at(p, t, 0)[0], dz = at(q, t, 0)[2] - at(p, t, 0)[2];
    const double n = std::hypot(fx, fz) * std::hypot(dx, dz);
    return n > 1e-12 ? (fx * dx + fz * dz) / n : 0.0;
  };
  InteractionStats s;
  s.wrist_min = std::numeric_limits<double>::infinity();
  int64_t overlapping = 0;
  double face = 0;
  for (int64_t t = 0; t < T; ++t) {
    const double d = std::hypot(at(b, t, 0)[0] - at(a, t, 0)[0], at(b, t, 0)[2] - at(a, t, 0)[2]);
    s.distance.push_back(d);
    overlapping += d < overlap_radius;
    face += facing(a, b, t) + facing(b, a, t);
    for (int i : {kLWrist, kRWrist})
      for (int j : {kLWrist, kRWrist}) s.wrist_min = std::min(s.wrist_min, dist(at(a, t, i), at(b, t, j)));
  }
  s.facing = face / static_cast<double>(2 * T);
  s.overlap = static_cast<double>(overlapping) / static_cast<double>(T);
  return s;
}

}  // namespace pm::data
