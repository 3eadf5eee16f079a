// Two-person reader and canon frame (see two_person_dataset.h). Both persons of a sequence are
// cropped with the same offset and length, so their frames stay in step; only which file is the
// "current" person is drawn per item.
#include "data/two_person_dataset.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <string_view>

#include "data/humanml_dataset.h"
#include "data/motion_repr.h"
#include "data/npy.h"
#include "data/quaternion.h"
#include "data/skeleton.h"
#include "tensor/check.h"
#include "tensor/ops.h"

namespace pm::data {

namespace fs = std::filesystem;

// ---------------------------------------------------------------------------------------------
// Canon frame.

namespace {

using V3f = std::array<float, 3>;

// torch.nn.functional.normalize: x / max(‖x‖, 1e-12).
V3f normalized(const V3f& v) {
  const float n = std::max(std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]), 1e-12f);
  return {v[0] / n, v[1] / n, v[2] / n};
}

V3f cross(const V3f& a, const V3f& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

}  // namespace

std::array<float, 9> rotation_6d_to_matrix(const std::array<float, 6>& d6) {
  const V3f a1 = {d6[0], d6[1], d6[2]}, a2 = {d6[3], d6[4], d6[5]};
  const V3f b1 = normalized(a1);
  const float dot = b1[0] * a2[0] + b1[1] * a2[1] + b1[2] * a2[2];
  const V3f b2 = normalized({a2[0] - dot * b1[0], a2[1] - dot * b1[1], a2[2] - dot * b1[2]});
  const V3f b3 = cross(b1, b2);
  return {b1[0], b1[1], b1[2], b2[0], b2[1], b2[2], b3[0], b3[1], b3[2]};
}

Tensor encode_canon(const Tensor& canon9) {
  PM_CHECK(canon9.numel() == 9, "encode_canon: expected a canon vector of 9 values (6D rotation + translation), got shape ",
           canon9.shape());
  Tensor frame = Tensor::zeros(Shape{kFeatures});
  const float* c = canon9.data();
  const int picks[kCanonValues] = {0, 2, 6, 8};
  for (int k = 0; k < kCanonValues; ++k) frame.data()[k] = c[picks[k]] / kCanonScale;
  return frame;
}

std::array<float, 9> decode_canon_vector(const Tensor& frame) {
  PM_CHECK(frame.numel() >= kCanonValues, "decode_canon: expected a canon frame of at least ", kCanonValues,
           " values, got shape ", frame.shape());
  const float* c = frame.data();
  return {c[0] * kCanonScale, 0.0f, c[1] * kCanonScale, 0.0f, 1.0f, 0.0f, c[2] * kCanonScale, 0.0f, c[3] * kCanonScale};
}

CanonPose decode_canon(const Tensor& frame) {
  const std::array<float, 9> v = decode_canon_vector(frame);
  return {rotation_6d_to_matrix({v[0], v[1], v[2], v[3], v[4], v[5]}), {v[6], v[7], v[8]}};
}

Tensor place_person1(const Tensor& p1_joints, const Tensor& canon0, const Tensor& canon1) {
  PM_CHECK(p1_joints.ndim() >= 1 && p1_joints.size(-1) == 3, "place_person1: expected joints of shape (T, J, 3), got ",
           p1_joints.shape());
  const CanonPose a = decode_canon(canon0), b = decode_canon(canon1);
  // M = R0 · R1ᵀ, so M[i][j] = Σ_k R0[i][k] · R1[j][k].
  float M[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      float s = 0.0f;
      for (int k = 0; k < 3; ++k) s += a.rotation[3 * i + k] * b.rotation[3 * j + k];
      M[3 * i + j] = s;
    }
  const float d[3] = {b.translation[0] - a.translation[0], b.translation[1] - a.translation[1],
                      b.translation[2] - a.translation[2]};
  Tensor out = Tensor::empty(p1_joints.shape());
  const float* p = p1_joints.data();
  float* q = out.data();
  for (int64_t n = 0; n < p1_joints.numel() / 3; ++n, p += 3, q += 3)
    for (int i = 0; i < 3; ++i) q[i] = M[3 * i] * p[0] + M[3 * i + 1] * p[1] + M[3 * i + 2] * p[2] + d[i];
  return out;
}

namespace {

// A pair's two canon frames, checked (`who` names the caller) and decoded in double.
struct PairPose {
  Mat3 R0, R1;
  Vec3 t0, t1;
};
PairPose decode_pair(const char* who, const Tensor& canon0, const Tensor& canon1) {
  PM_CHECK(canon0.numel() >= kCanonValues && canon1.numel() >= kCanonValues, who,
           ": expected canon frames of at least ", kCanonValues, " values, got shapes ", canon0.shape(), " and ",
           canon1.shape());
  const CanonPose c[2] = {decode_canon(canon0), decode_canon(canon1)};
  PairPose out;
  Mat3* R[2] = {&out.R0, &out.R1};
  Vec3* t[2] = {&out.t0, &out.t1};
  for (int p = 0; p < 2; ++p) {
    for (size_t i = 0; i < 9; ++i) (*R[p])[i] = c[p].rotation[i];
    *t[p] = {c[p].translation[0], c[p].translation[1], c[p].translation[2]};
  }
  return out;
}

// Writes the ground translation t (metres) into a canon frame's c2, c3.
void set_canon_translation(Tensor& frame, const Vec3& t) {
  float* f = frame.data();
  f[2] = static_cast<float>(t[0] / kCanonScale), f[3] = static_cast<float>(t[2] / kCanonScale);
}

}  // namespace

std::array<Tensor, 2> canon_frames_at(const Tensor& canon0, const Tensor& canon1, const RootPose& root0,
                                      const RootPose& root1) {
  const auto [R0, R1, t0, t1] = decode_pair("canon_frames_at", canon0, canon1);
  auto ground = [](const RootPose& r) { return Vec3{r.position[0], 0.0, r.position[2]}; };
  // A window's decoded person p is its whole motion's frames from k moved by A_p⁻¹ (A_p: the
  // frame-k heading, qinv(r_p[k]) as recover_from_ric applies it, and position x_p).
  const Mat3 A0 = quat_to_matrix(qinv(root0.rotation)), A1 = quat_to_matrix(qinv(root1.rotation));
  const Mat3 M = matmul(R0, transpose(R1));
  const Mat3 M2 = matmul(transpose(A0), matmul(M, A1));
  const Vec3 d2 = matvec(transpose(A0), matvec(M, ground(root1)) + (t1 - t0) - ground(root0));
  const Mat3 R1n = matmul(transpose(M2), R0);  // so that R0 · R1nᵀ = M2
  const Vec3 centre = 0.5 * (t0 + t1);
  const Vec3 t0n = centre - 0.5 * d2, t1n = centre + 0.5 * d2;
  std::array<Tensor, 2> out = {canon0.clone(), canon1.clone()};  // person 0 keeps its rotation numbers
  float* f1 = out[1].data();
  f1[0] = static_cast<float>(R1n[0] / kCanonScale), f1[1] = static_cast<float>(R1n[2] / kCanonScale);
  set_canon_translation(out[0], t0n), set_canon_translation(out[1], t1n);
  return out;
}

std::array<Tensor, 2> swap_canon_frames(const Tensor& canon0, const Tensor& canon1) {
  const auto [R0, R1, t0, t1] = decode_pair("swap_canon_frames", canon0, canon1);
  const Mat3 Mt = transpose(matmul(R0, transpose(R1)));
  const Vec3 d2 = -1.0 * matvec(Mt, t1 - t0), centre = 0.5 * (t0 + t1);
  std::array<Tensor, 2> out = {canon1.clone(), canon0.clone()};  // the rotation numbers trade places
  set_canon_translation(out[0], centre - 0.5 * d2), set_canon_translation(out[1], centre + 0.5 * d2);
  return out;
}

double side_offset(const Tensor& canon0, const Tensor& canon1) {
  const PairPose pose = decode_pair("side_offset", canon0, canon1);
  return pose.t1[0] - pose.t0[0];
}

std::vector<Tensor> chain_canons(const std::vector<std::array<Tensor, 2>>& links) {
  // Person k in person 0's axes: x -> C_k·x + d_k, with C_k = C_{k−1}·M_k and d_k = C_{k−1}·b_k + d_{k−1}
  // for link k's M_k = R0·R1ᵀ and b_k = t1 − t0. The star frames: person 0 the identity, person k
  // a rotation R with Rᵀ = C_k (its first row is C_k's first column; C_k turns about y only, as every
  // decoded canon rotation does) and the translation d_k.
  std::vector<Tensor> out;
  Tensor identity = Tensor::zeros(Shape{kCanonValues});
  identity.data()[0] = 1.0f / kCanonScale;
  out.push_back(identity);
  Mat3 C = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  Vec3 d = {0, 0, 0};
  for (const auto& link : links) {
    const auto [R0, R1, t0, t1] = decode_pair("chain_canons", link[0], link[1]);
    d = matvec(C, t1 - t0) + d;
    C = matmul(C, matmul(R0, transpose(R1)));
    Tensor frame = Tensor::zeros(Shape{kCanonValues});
    frame.data()[0] = static_cast<float>(C[0] / kCanonScale), frame.data()[1] = static_cast<float>(C[6] / kCanonScale);
    set_canon_translation(frame, d);
    out.push_back(frame);
  }
  return out;
}

bool order_by_side(std::array<Tensor, 2>& canon) {
  std::array<Tensor, 2> swapped = swap_canon_frames(canon[0], canon[1]);
  if (side_offset(swapped[0], swapped[1]) <= side_offset(canon[0], canon[1]) + kSideMargin) return false;
  canon = std::move(swapped);
  return true;
}

// ---------------------------------------------------------------------------------------------
// The dataset.

namespace {

bool ends_with(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

Tensor read_features(const fs::path& path) {
  PM_CHECK(fs::is_regular_file(path), path.string(), ": missing feature file");
  Tensor m = read_npy_tensor(path.string());
  PM_CHECK(m.ndim() == 2 && m.size(1) == kFeatures, path.string(), ": expected features of shape (T, ", kFeatures,
           "), got ", m.shape());
  return m;
}

Tensor read_canon(const fs::path& path) {
  PM_CHECK(fs::is_regular_file(path), path.string(), ": missing canon file");
  const Tensor c = read_npy_tensor(path.string());
  PM_CHECK(c.numel() == 9, path.string(), ": expected a canon vector of 9 values (6D rotation + translation), got shape ",
           c.shape());
  for (float v : c.to_vector()) PM_CHECK(std::isfinite(v), path.string(), ": canon value is not finite (", v, ")");
  return encode_canon(c);
}

// Plain caption lines; a line in the HumanML3D `caption#tokens#...` form contributes its caption.
std::vector<std::string> read_captions(const fs::path& path) {
  std::vector<std::string> out;
  const std::string text = read_text_file(path.string());
  size_t begin = 0;
  while (begin <= text.size()) {
    size_t end = text.find('\n', begin);
    if (end == std::string::npos) end = text.size();
    std::string_view line = std::string_view(text).substr(begin, end - begin);
    line = line.substr(0, line.find('#'));
    const size_t b = line.find_first_not_of(" \t\r\v\f");
    if (b != std::string_view::npos) out.emplace_back(line.substr(b, line.find_last_not_of(" \t\r\v\f") - b + 1));
    begin = end + 1;
  }
  return out;
}

}  // namespace

TwoPersonDataset::TwoPersonDataset(const std::string& root, const std::vector<std::string>& splits,
                                   const TwoPersonOptions& opt)
    : opt_(opt) {
  PM_CHECK(!splits.empty(), "TwoPersonDataset: expected at least one split, got none");
  PM_CHECK(opt.replicas >= 1 && opt.unit_length >= 1 && opt.prefix_frames >= 1 && opt.min_text_frames >= 1 &&
               opt.captions >= 0,
           "TwoPersonDataset: expected replicas, unit_length, prefix_frames, min_text_frames >= 1 and captions >= 0");
  PM_CHECK(opt.unit_length <= opt.min_text_frames && opt.min_text_frames <= opt.max_motion_length,
           "TwoPersonDataset: expected unit_length <= min_text_frames <= max_motion_length, got ", opt.unit_length, ", ",
           opt.min_text_frames, ", ", opt.max_motion_length);
  const fs::path base(root);
  PM_CHECK(opt.mean.defined() == opt.std.defined(), "TwoPersonDataset: give both mean and std, or neither");
  if (opt.mean.defined()) {
    PM_CHECK(opt.mean.shape() == (Shape{kFeatures}) && opt.std.shape() == (Shape{kFeatures}),
             "TwoPersonDataset: expected mean and std of shape [", kFeatures, "], got ", opt.mean.shape(), " and ",
             opt.std.shape());
    mean_ = opt.mean.clone(), std_ = opt.std.clone();
  } else {
    mean_ = read_stat(opt.mean_path.empty() ? (base / "Mean.npy").string() : opt.mean_path, false);
    std_ = read_stat(opt.std_path.empty() ? (base / "Std.npy").string() : opt.std_path, true);
  }
  const int64_t min_frames = opt.mode == TwoPersonMode::prefix ? opt.prefix_frames : opt.min_text_frames;

  for (const std::string& split : splits) {
    PM_CHECK(split == "train" || split == "validation" || split == "test",
             "TwoPersonDataset: expected split train, validation or test, got '", split, "'");
    const fs::path motion_dir = base / "new_joint_vecs" / split;
    PM_CHECK(fs::is_directory(motion_dir), motion_dir.string(), ": missing split folder (expected <seq>_p0.npy and _p1.npy files)");
    // Directory order is unspecified: sort so the dataset (and every seeded draw over it) is stable.
    std::vector<std::string> names;
    for (const auto& entry : fs::directory_iterator(motion_dir)) {
      const std::string file = entry.path().filename().string();
      if (ends_with(file, "_p0.npy")) names.push_back(file.substr(0, file.size() - 4));
      else if (opt.mirrored && ends_with(file, "_p0_M.npy")) names.push_back(file.substr(0, file.size() - 4));
    }
    std::sort(names.begin(), names.end());
    PM_CHECK(!names.empty(), motion_dir.string(), ": no <seq>_p0.npy files in the split folder");

    for (const std::string& p0 : names) {
      const bool mirror = ends_with(p0, "_M");
      const std::string seq = p0.substr(0, p0.size() - (mirror ? 5 : 3));  // strip "_p0" or "_p0_M"
      const std::string p1 = seq + (mirror ? "_p1_M" : "_p1");
      Sequence s;
      s.name = mirror ? seq + "_M" : seq;
      s.motion[0] = read_features(motion_dir / (p0 + ".npy"));
      s.motion[1] = read_features(motion_dir / (p1 + ".npy"));
      PM_CHECK(s.motion[0].size(0) == s.motion[1].size(0), (motion_dir / (p1 + ".npy")).string(), ": expected ",
               s.motion[0].size(0), " frames like ", p0, ".npy (both persons have the same length), got ",
               s.motion[1].size(0));
      s.canon[0] = read_canon(base / "canon_data" / split / (p0 + ".npy"));
      s.canon[1] = read_canon(base / "canon_data" / split / (p1 + ".npy"));

      const fs::path text_path = base / "text" / split / (seq + "_p0.txt");  // mirrors share it
      if (split == "test" && !fs::exists(text_path)) {
        // The test split is unannotated.
      } else {
        PM_CHECK(fs::is_regular_file(text_path), text_path.string(), ": missing caption file (expected ", opt.captions,
                 " captions for ", split, ")");
        s.captions = read_captions(text_path);
        PM_CHECK(split == "test" || static_cast<int64_t>(s.captions.size()) == opt.captions, text_path.string(),
                 ": expected exactly ", opt.captions, " captions, got ", s.captions.size());
      }
      PM_CHECK(opt.mode != TwoPersonMode::text || !s.captions.empty(), text_path.string(),
               ": text mode needs captions, but the sequence has none");
      if (s.motion[0].size(0) < min_frames) {
        ++skipped_;
        continue;
      }
      for (int p = 0; p < 2; ++p) {
        std::vector<Quat> rot;
        std::vector<std::array<double, 3>> pos;
        recover_root(s.motion[p].data(), s.motion[p].size(0), rot, pos);
        for (size_t k = 0; k < rot.size(); ++k) s.root[p].push_back({rot[k], pos[k]});
      }
      for (Tensor& m : s.motion) normalize_frames(m, mean_, std_);
      seqs_.push_back(std::move(s));
    }
  }
  PM_CHECK(!seqs_.empty(), root, ": no two-person sequence of at least ", min_frames, " frames (", skipped_, " shorter ones skipped)");
  if (opt.max_sequences > 0) {
    // The first N sequences by name, each with its mirror.
    std::vector<std::string> bases;
    for (const auto& q : seqs_) {
      const std::string b = ends_with(q.name, "_M") ? q.name.substr(0, q.name.size() - 2) : q.name;
      if (std::find(bases.begin(), bases.end(), b) == bases.end()) bases.push_back(b);
    }
    std::sort(bases.begin(), bases.end());
    bases.resize(std::min<size_t>(bases.size(), static_cast<size_t>(opt.max_sequences)));
    std::erase_if(seqs_, [&](const Sequence& q) {
      const std::string b = ends_with(q.name, "_M") ? q.name.substr(0, q.name.size() - 2) : q.name;
      return std::find(bases.begin(), bases.end(), b) == bases.end();
    });
  }
}

const TwoPersonDataset::Sequence& TwoPersonDataset::sequence(int64_t seq) const {
  PM_CHECK(seq >= 0 && seq < num_sequences(), "TwoPersonDataset: expected a sequence in [0, ", num_sequences(), "), got ", seq);
  return seqs_[static_cast<size_t>(seq)];
}

const std::string& TwoPersonDataset::sequence_name(int64_t seq) const { return sequence(seq).name; }
int64_t TwoPersonDataset::sequence_length(int64_t seq) const { return sequence(seq).motion[0].size(0); }
const Tensor& TwoPersonDataset::motion(int64_t seq, int person) const {
  PM_CHECK(person == 0 || person == 1, "TwoPersonDataset: expected person 0 or 1, got ", person);
  return sequence(seq).motion[person];
}

std::array<Tensor, 2> TwoPersonDataset::canon_frames(int64_t seq, int64_t offset) const {
  const Sequence& s = sequence(seq);
  PM_CHECK(offset >= 0 && offset < s.motion[0].size(0), "TwoPersonDataset: expected a window start in [0, ",
           s.motion[0].size(0), ") for ", s.name, ", got ", offset);
  if (offset == 0) return {s.canon[0], s.canon[1]};
  return canon_frames_at(s.canon[0], s.canon[1], s.root[0][static_cast<size_t>(offset)],
                         s.root[1][static_cast<size_t>(offset)]);
}

const Tensor& TwoPersonDataset::canon_frame(int64_t seq, int person) const {
  PM_CHECK(person == 0 || person == 1, "TwoPersonDataset: expected person 0 or 1, got ", person);
  return sequence(seq).canon[person];
}

const std::vector<std::string>& TwoPersonDataset::captions(int64_t seq) const { return sequence(seq).captions; }

std::vector<int64_t> TwoPersonDataset::epoch_order(uint64_t seed, int64_t epoch) const {
  return shuffled_indices(size(), seed, epoch);
}

TwoPersonDataset::Item TwoPersonDataset::get(int64_t index, Generator& rng) const {
  PM_CHECK(index >= 0 && index < size(), "TwoPersonDataset: expected an index in [0, ", size(), "), got ", index);
  const int64_t seq = index % num_sequences();
  const Sequence& s = seqs_[static_cast<size_t>(seq)];
  const int64_t T = s.motion[0].size(0);
  const int cur = static_cast<int>(uniform_below(rng, 2));

  int64_t frames = opt_.prefix_frames, padded = opt_.prefix_frames;
  if (opt_.mode == TwoPersonMode::text) {
    const int64_t hi = std::min(opt_.max_motion_length, T);
    frames = opt_.min_text_frames + static_cast<int64_t>(uniform_below(rng, static_cast<uint64_t>(hi - opt_.min_text_frames + 1)));
    frames = frames / opt_.unit_length * opt_.unit_length;
    padded = opt_.max_motion_length;
  }
  const auto offset = opt_.mode == TwoPersonMode::text && opt_.text_from_start
                          ? int64_t{0}
                          : static_cast<int64_t>(uniform_below(rng, static_cast<uint64_t>(T - frames + 1)));

  Item item;
  item.person_id = cur;
  item.length = 1 + frames;
  item.name = s.name;
  if (!s.captions.empty()) item.caption = s.captions[uniform_below(rng, s.captions.size())];
  Tensor* out[2] = {&item.motion, &item.other_motion};
  std::array<Tensor, 2> canon =
      opt_.canon_at_crop ? canon_frames(seq, offset) : std::array<Tensor, 2>{s.canon[0], s.canon[1]};
  const Tensor* motion[2] = {&s.motion[0], &s.motion[1]};
  if (opt_.order_by_side && order_by_side(canon)) std::swap(motion[0], motion[1]);  // `cur`: a position in the new order
  for (int k = 0; k < 2; ++k) {
    const int person = k == 0 ? cur : 1 - cur;
    *out[k] = Tensor::zeros(Shape{1 + padded, kFeatures});  // (1 + T, F)
    float* dst = out[k]->data();
    std::memcpy(dst, canon[static_cast<size_t>(person)].data(), kFeatures * sizeof(float));
    std::memcpy(dst + kFeatures, motion[person]->data() + offset * kFeatures,
                static_cast<size_t>(frames * kFeatures) * sizeof(float));
  }
  return item;
}

TwoPersonDataset::Batch TwoPersonDataset::sample_batch(std::span<const int64_t> indices, Generator& rng) const {
  std::vector<Item> items;
  items.reserve(indices.size());
  for (int64_t i : indices) items.push_back(get(i, rng));
  return collate(items);
}

TwoPersonDataset::Batch collate(const std::vector<TwoPersonDataset::Item>& items) {
  PM_CHECK(!items.empty(), "collate: expected at least one item, got none");
  const int64_t B = static_cast<int64_t>(items.size());
  const Shape shape = items[0].motion.shape();
  PM_CHECK(shape.ndim() == 2, "collate: expected items of shape (1 + T, F), got ", shape);
  const int64_t T = shape[0], F = shape[1];
  TwoPersonDataset::Batch batch;
  batch.motion = Tensor::empty(Shape{B, T, F});        // (B, 1 + T, F)
  batch.other_motion = Tensor::empty(Shape{B, T, F});  // (B, 1 + T, F)
  batch.mask = Tensor::zeros(Shape{B, T});             // (B, 1 + T)
  for (int64_t b = 0; b < B; ++b) {
    const TwoPersonDataset::Item& it = items[static_cast<size_t>(b)];
    PM_CHECK(it.motion.shape() == shape && it.other_motion.shape() == shape, "collate: expected every item of shape ",
             shape, ", got ", it.motion.shape(), " and ", it.other_motion.shape(), " for item ", b, " (", it.name, ")");
    PM_CHECK(it.length >= 0 && it.length <= T, "collate: expected a length in [0, ", T, "], got ", it.length, " for item ", b);
    std::memcpy(batch.motion.data() + b * T * F, it.motion.data(), static_cast<size_t>(T * F) * sizeof(float));
    std::memcpy(batch.other_motion.data() + b * T * F, it.other_motion.data(), static_cast<size_t>(T * F) * sizeof(float));
    std::fill(batch.mask.data() + b * T, batch.mask.data() + b * T + it.length, 1.0f);
    batch.lengths.push_back(it.length);
    batch.person_ids.push_back(it.person_id);
    batch.texts.push_back(it.caption);
    batch.names.push_back(it.name);
  }
  return batch;
}


// ---------------------------------------------------------------------------------------------
// Persons to a motion file.

MotionFile persons_to_motion_file(const Tensor& z, int64_t persons, const Tensor& mean, const Tensor& std,
                                  std::vector<std::string> texts) {
  const int64_t F = kFeatures, P = persons;
  PM_CHECK(P >= 1 && z.ndim() == 3 && z.size(0) % P == 0 && z.size(1) >= 2 && z.size(2) == F,
           "two-person: expected persons stacked as (P·S, 1+T, ", F, ") with P = ", P, ", got ", z.shape());
  const int64_t S = z.size(0) / P, T = z.size(1) - 1, J = kJoints;
  const Tensor feats = denormalize(narrow(z, 1, 1, T), mean, std);  // (P·S, T, F)
  const Tensor joints = recover_from_ric(feats);                    // (P·S, T, J, 3)
  MotionFile mf;
  mf.features = Tensor::empty(Shape{S, P, T, F});
  mf.joints = Tensor::empty(Shape{S, P, T, J, 3});
  mf.canon = Tensor::empty(Shape{S, P, kCanonValues});
  auto canon_frame = [&](int64_t row) {  // frame 0 of a row, (F)
    const float* c = z.data() + row * (1 + T) * F;
    return Tensor::from_vector(Shape{F}, std::vector<float>(c, c + F));
  };
  for (int64_t s = 0; s < S; ++s) {
    const Tensor canon0 = canon_frame(s);  // person 0's row is s
    for (int64_t p = 0; p < P; ++p) {
      const int64_t r = p * S + s, dst = s * P + p;
      std::memcpy(mf.features.data() + dst * T * F, feats.data() + r * T * F, sizeof(float) * T * F);
      Tensor j = Tensor::from_vector(Shape{T, J, 3}, std::vector<float>(joints.data() + r * T * J * 3,
                                                                         joints.data() + (r + 1) * T * J * 3));
      const Tensor canon = canon_frame(r);
      if (p > 0) j = place_person1(j, canon0, canon);
      std::memcpy(mf.joints.data() + dst * T * J * 3, j.data(), sizeof(float) * T * J * 3);
      std::memcpy(mf.canon.data() + dst * kCanonValues, canon.data(), sizeof(float) * kCanonValues);
    }
  }
  mf.lengths.assign(static_cast<size_t>(S), T);
  mf.texts = std::move(texts);
  mf.fps = kFps;
  return mf;
}

MotionFile pairs_motion_file(const TwoPersonDataset& ds, int64_t frames, bool mirrors) {
  PM_CHECK(frames >= 1, "pairs_motion_file: expected frames >= 1, got ", frames);
  std::vector<int64_t> seqs;
  for (int64_t q = 0; q < ds.num_sequences(); ++q) {
    const std::string& name = ds.sequence_name(q);
    const bool mirror = name.size() > 2 && name.compare(name.size() - 2, 2, "_M") == 0;
    if ((mirrors || !mirror) && ds.sequence_length(q) >= frames) seqs.push_back(q);
  }
  PM_CHECK(!seqs.empty(), "pairs_motion_file: no sequence has ", frames, " frames");
  const int64_t S = static_cast<int64_t>(seqs.size()), F = kFeatures;
  Tensor z = Tensor::empty(Shape{2 * S, 1 + frames, F});
  std::vector<std::string> texts;
  for (int64_t s = 0; s < S; ++s) {
    const int64_t q = seqs[static_cast<size_t>(s)];
    for (int p = 0; p < 2; ++p) {
      float* row = z.data() + (p * S + s) * (1 + frames) * F;
      std::memcpy(row, ds.canon_frame(q, p).data(), sizeof(float) * F);
      std::memcpy(row + F, ds.motion(q, p).data(), sizeof(float) * frames * F);
    }
    const auto& caps = ds.captions(q);
    texts.push_back(caps.empty() ? ds.sequence_name(q) : caps.front());
  }
  return persons_to_motion_file(z, 2, ds.mean(), ds.std_dev(), texts);
}

}  // namespace pm::data
