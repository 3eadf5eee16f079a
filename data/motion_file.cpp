// The motion file (motion_file.h): validation, the atomic writer and the reader.
#include "data/motion_file.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <filesystem>

#include "data/skeleton.h"
#include "tensor/check.h"
#include "tensor/hdf5.h"

namespace pm::data {

namespace {

bool all_finite(const Tensor& t) {
  const float* p = t.data();
  for (int64_t i = 0; i < t.numel(); ++i)
    if (!std::isfinite(p[i])) return false;
  return true;
}

}  // namespace

int64_t MotionFile::length(int64_t s) const {
  if (lengths.empty()) return num_frames();
  PM_CHECK(s >= 0 && s < static_cast<int64_t>(lengths.size()), "motion: sample ", s, " out of range [0, ",
           lengths.size(), ")");
  return lengths[s];
}

void validate_motion_file(const MotionFile& mf, const std::string& what) {
  PM_CHECK(mf.joints.defined(), what, ": no joints");
  const Shape& js = mf.joints.shape();
  PM_CHECK((js.ndim() == 4 || js.ndim() == 5) && js.size(-2) == kJoints && js.size(-1) == 3, what,
           ": expected joints of shape (S, T, 22, 3) or (S, P, T, 22, 3), got ", js);
  const int64_t S = mf.num_samples(), P = mf.num_persons(), T = mf.num_frames();
  PM_CHECK(S > 0 && P > 0 && T > 0, what, ": expected at least one sample, person and frame, got joints ", js);
  PM_CHECK(all_finite(mf.joints), what, ": joints contain NaN or infinity");

  if (mf.features.defined()) {
    Shape want = mf.multi_person() ? Shape{S, P, T, kFeatures} : Shape{S, T, kFeatures};
    PM_CHECK(mf.features.shape() == want, what, ": expected features of shape ", want, " to match joints ", js,
             ", got ", mf.features.shape());
  }

  if (!mf.lengths.empty()) {
    PM_CHECK(static_cast<int64_t>(mf.lengths.size()) == S, what, ": expected ", S, " lengths (one per sample), got ",
             mf.lengths.size());
    for (int64_t s = 0; s < S; ++s)
      PM_CHECK(mf.lengths[s] >= 1 && mf.lengths[s] <= T, what, ": expected lengths in [1, ", T,
               "] (T, the frames stored), got lengths[", s, "] = ", mf.lengths[s]);
  }

  PM_CHECK(std::isfinite(mf.fps) && mf.fps > 0, what, ": expected a positive fps, got ", mf.fps);

  if (!mf.frame_kind.empty()) {
    PM_CHECK(static_cast<int64_t>(mf.frame_kind.size()) == T, what, ": expected frame_kind of length T = ", T,
             ", got ", mf.frame_kind.size());
    for (size_t t = 0; t < mf.frame_kind.size(); ++t)
      PM_CHECK(mf.frame_kind[t] >= kFrameInterval && mf.frame_kind[t] <= kFrameHandshake, what,
               ": expected frame_kind codes 0 (interval), 1 (blend) or 2 (handshake), got frame_kind[", t,
               "] = ", mf.frame_kind[t]);
  }

  if (!mf.segment.empty()) {
    PM_CHECK(static_cast<int64_t>(mf.segment.size()) == T, what, ": expected segment of length T = ", T, ", got ",
             mf.segment.size());
    const int64_t lo = *std::min_element(mf.segment.begin(), mf.segment.end());
    const int64_t hi = *std::max_element(mf.segment.begin(), mf.segment.end());
    PM_CHECK(lo >= 0, what, ": expected segment indices >= 0, got ", lo);
    PM_CHECK(static_cast<int64_t>(mf.texts.size()) > hi, what, ": segment indices go up to ", hi,
             ", so expected at least ", hi + 1, " texts (one prompt per segment), got ", mf.texts.size());
  } else {
    const auto n = static_cast<int64_t>(mf.texts.size());
    PM_CHECK(n == 0 || n == 1 || n == S, what, ": expected 0, 1 or S = ", S,
             " texts (one caption per sample), got ", n, "; per-segment prompts need /segment");
  }

  if (mf.canon.defined()) {
    PM_CHECK(mf.multi_person(), what, ": /canon (each person's initial pose) needs a multi-person file, but joints are ",
             mf.joints.shape());
    PM_CHECK(mf.canon.shape() == (Shape{S, mf.num_persons(), 4}), what, ": expected canon of shape (S, P, 4) = (", S,
             ", ", mf.num_persons(), ", 4), got ", mf.canon.shape());
    const float* p = mf.canon.data();
    for (int64_t i = 0; i < mf.canon.numel(); ++i) PM_CHECK(std::isfinite(p[i]), what, ": canon contains non-finite values");
  }

  if (mf.targets.defined()) {
    const Shape& ts = mf.targets.shape();
    PM_CHECK(ts.ndim() == 4 && ts[0] == S && ts[1] == T && ts[3] == 3, what,
             ": expected targets of shape (S, T, K, 3) = (", S, ", ", T, ", K, 3), got ", ts);
    PM_CHECK(static_cast<int64_t>(mf.target_joints.size()) == ts[2], what, ": expected ", ts[2],
             " target joint names (targets has K = ", ts[2], "), got ", mf.target_joints.size());
    for (const auto& name : mf.target_joints)
      PM_CHECK(joint_index(name) >= 0, what, ": unknown target joint \"", name,
               "\"; expected a skeleton joint name such as \"left_wrist\" or \"pelvis\"");
    const float* p = mf.targets.data();
    for (int64_t i = 0; i < mf.targets.numel(); ++i)
      PM_CHECK(!std::isinf(p[i]), what, ": targets contain infinity (use NaN for 'no target')");
  } else {
    PM_CHECK(mf.target_joints.empty(), what, ": target joint names given (", mf.target_joints.size(),
             ") but no targets");
  }
}

void write_motion_file(const std::string& path, const MotionFile& mf) {
  validate_motion_file(mf, path);
  // A unique sibling name: rename() is atomic only within one filesystem, and a per-process,
  // per-call suffix keeps two concurrent writers from sharing a temporary.
  static std::atomic<int> counter{0};
  const std::string tmp = path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(counter++);
  try {
    h5::File f = h5::File::create(tmp);
    f.set_attr("/", "format", kMotionFormat);
    f.set_attr("/", "version", kMotionFormatVersion);
    f.set_attr("/", "fps", mf.fps);
    f.set_attr("/", "texts", mf.texts);
    f.write("/joints", mf.joints);
    if (mf.features.defined()) f.write("/features", mf.features);
    const int64_t S = mf.num_samples();
    std::vector<int64_t> lengths = mf.lengths;
    if (lengths.empty()) lengths.assign(S, mf.num_frames());
    f.write_int64("/lengths", lengths, Shape{S});
    if (!mf.frame_kind.empty())
      f.write_int64("/frame_kind", mf.frame_kind, Shape{static_cast<int64_t>(mf.frame_kind.size())});
    if (!mf.segment.empty())
      f.write_int64("/segment", mf.segment, Shape{static_cast<int64_t>(mf.segment.size())});
    if (mf.canon.defined()) f.write("/canon", mf.canon);
    if (mf.targets.defined()) {
      f.write("/targets", mf.targets);
      f.set_attr("/targets", "joints", mf.target_joints);
    }
    f.close();
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    PM_CHECK(!ec, path, ": could not move the finished temporary file ", tmp, " into place: ", ec.message());
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw;
  }
}

namespace {

std::vector<int64_t> read_int_vector(const h5::File& f, const std::string& name) {
  IndexTensor v = f.read_int64(name);
  PM_CHECK(v.shape.ndim() == 1, f.path(), ": expected ", name, " to be 1-D, got shape ", v.shape);
  return std::move(v.values);
}

}  // namespace

MotionFile read_motion_file(const std::string& path) {
  h5::File f = h5::File::open(path);
  if (f.has_attr("/", "format")) {
    const auto format = f.get_attr<std::string>("/", "format");
    PM_CHECK(format == kMotionFormat, path, ": expected a motion file (format \"", kMotionFormat, "\"), got format \"",
             format, "\"");
  }
  if (f.has_attr("/", "version")) {
    const auto version = f.get_attr<int64_t>("/", "version");
    PM_CHECK(version <= kMotionFormatVersion, path, ": motion file version ", version,
             " is newer than this build reads (", kMotionFormatVersion, ")");
  }
  PM_CHECK(f.is_dataset("/joints"), path, ": not a motion file: missing dataset /joints (S, T, 22, 3)");
  PM_CHECK(f.is_dataset("/lengths"), path, ": not a motion file: missing dataset /lengths (S)");

  MotionFile mf;
  mf.joints = f.read_tensor("/joints");
  if (f.is_dataset("/features")) mf.features = f.read_tensor("/features");
  mf.lengths = read_int_vector(f, "/lengths");
  if (f.has_attr("/", "texts")) mf.texts = f.get_attr<std::vector<std::string>>("/", "texts");
  if (f.has_attr("/", "fps")) mf.fps = f.get_attr<double>("/", "fps");
  if (f.is_dataset("/frame_kind")) mf.frame_kind = read_int_vector(f, "/frame_kind");
  if (f.is_dataset("/segment")) mf.segment = read_int_vector(f, "/segment");
  if (f.is_dataset("/canon")) mf.canon = f.read_tensor("/canon");
  if (f.is_dataset("/targets")) {
    mf.targets = f.read_tensor("/targets");
    PM_CHECK(f.has_attr("/targets", "joints"), path, ": /targets has no `joints` attribute naming its K joints");
    mf.target_joints = f.get_attr<std::vector<std::string>>("/targets", "joints");
  }
  validate_motion_file(mf, path);
  return mf;
}

Tensor motion_joints(const MotionFile& mf, int64_t s, int64_t p) {
  const int64_t S = mf.num_samples(), P = mf.num_persons(), T = mf.num_frames();
  PM_CHECK(s >= 0 && s < S && p >= 0 && p < P, "motion_joints: expected sample in [0, ", S, ") and person in [0, ",
           P, "), got sample ", s, ", person ", p);
  Tensor out = Tensor::empty(Shape{T, kJoints, 3});
  const int64_t n = T * kJoints * 3;
  std::memcpy(out.data(), mf.joints.data() + (s * P + p) * n, sizeof(float) * n);
  return out;
}

}  // namespace pm::data
