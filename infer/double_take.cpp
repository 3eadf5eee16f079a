// See double_take.h.
#include "infer/double_take.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

#include "data/motion_repr.h"
#include "data/skeleton.h"
#include "infer/generate.h"
#include "infer/sampler.h"
#include "tensor/autograd.h"

namespace pm::infer {

namespace {

// Frames [from, from + n) of row `b` of a (B, T, F) tensor.
float* frames(Tensor& x, int64_t b, int64_t from) { return x.data() + (b * x.size(1) + from) * x.size(2); }
const float* frames(const Tensor& x, int64_t b, int64_t from) { return x.data() + (b * x.size(1) + from) * x.size(2); }

void copy_frames(Tensor& dst, int64_t db, int64_t dfrom, const Tensor& src, int64_t sb, int64_t sfrom, int64_t n) {
  if (n > 0) std::memcpy(frames(dst, db, dfrom), frames(src, sb, sfrom), static_cast<size_t>(n * src.size(2)) * sizeof(float));
}

// Row starts of chunks of at most `rows` rows (0: one chunk).
std::vector<int64_t> chunk_starts(int64_t B, int64_t rows) {
  std::vector<int64_t> s;
  const int64_t step = rows > 0 ? rows : B;
  for (int64_t a = 0; a < B; a += step) s.push_back(a);
  s.push_back(B);
  return s;
}

// Chained progress over the two takes: `offset` steps are done before this one's.
ProgressFn shifted(const ProgressFn& p, int64_t offset, int64_t total) {
  if (!p) return nullptr;
  return [p, offset, total](int64_t done, int64_t, const std::string& info) { p(offset + done, total, info); };
}

// Skip steps scale with respacing: 100 of 1000 becomes 10 of 100.
int64_t scaled_skip(const nn::Mdm& model, const GaussianDiffusion& diffusion, const DoubleTakeOptions& opt) {
  const int64_t full = model.config.extra.value("diffusion_steps", int64_t{1000});
  return std::clamp<int64_t>(
      static_cast<int64_t>(std::llround(static_cast<double>(opt.skip_steps) * diffusion.num_steps() / full)), 0,
      diffusion.num_steps() - 1);
}

// Un-normalised copies of n rows of 263 normalised features.
std::vector<float> denormalized(const float* rows, int64_t n, const Tensor& mean, const Tensor& std) {
  std::vector<float> d(static_cast<size_t>(n * data::kFeatures));
  for (int64_t k = 0; k < n * data::kFeatures; ++k) {
    const int64_t f = k % data::kFeatures;
    d[static_cast<size_t>(k)] = rows[k] * std.data()[f] + mean.data()[f];
  }
  return d;
}

// Facing half-angles of frames [from, from + n) of row b of normalised rows x (B, T, 263), counted
// from `start` at frame `from`.
std::vector<double> row_facing(const Tensor& x, int64_t b, int64_t from, int64_t n, const Tensor& mean,
                               const Tensor& std, double start = 0) {
  return data::facing_angles(denormalized(frames(x, b, from), n, mean, std).data(), n, start);
}

// data::shift_heading on n normalised rows: only the rotation features are written back.
void turn_rows(float* rows, int64_t n, const double* theta, double delta, const Tensor& mean, const Tensor& std) {
  std::vector<float> d = denormalized(rows, n, mean, std);
  data::shift_heading(d.data(), n, theta, delta);
  for (int64_t t = 0; t < n; ++t)
    for (int64_t f = data::feat::kRot; f < data::feat::kVel; ++f) {
      const int64_t k = t * data::kFeatures + f;
      rows[k] = (d[static_cast<size_t>(k)] - mean.data()[f]) / std.data()[f];
    }
}

// Row b's first n frames hold rotation features turned for the headings enc[k] (counted from the
// row's frame 0); turns each to the heading the row's own feature[0] integrates to, so that the
// rotations agree with the trajectory again after frames before them changed their turning.
void reconcile_heading(Tensor& rows, int64_t b, int64_t n, const std::vector<double>& enc, const Tensor& mean,
                       const Tensor& std) {
  const std::vector<double> act = row_facing(rows, b, 0, n, mean, std);
  for (int64_t k = 0; k < n; ++k) {
    const size_t u = static_cast<size_t>(k);
    if (enc[u] != act[u]) turn_rows(frames(rows, b, k), 1, &enc[u], enc[u] - act[u], mean, std);
  }
}

// The first take's denoiser, keeping the last clean estimate for the anchored cross-fade.
class RecordingDenoiser final : public Denoiser {
 public:
  explicit RecordingDenoiser(Denoiser& inner) : inner_(inner) {}
  Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) override { return last_ = inner_.predict_x0(x_t, t); }
  const Tensor& last() const { return last_; }

 private:
  Denoiser& inner_;
  Tensor last_;
};

}  // namespace

int64_t double_take_steps(const nn::Mdm& model, const DoubleTakeOptions& opt, int64_t intervals) {
  const GaussianDiffusion diffusion(model_diffusion(model, opt.steps));
  const bool second = opt.second_take && intervals >= 2;
  return diffusion.num_steps() + (second ? diffusion.num_steps() - scaled_skip(model, diffusion, opt) : 0);
}

void blend_handshakes(Tensor& x, const std::vector<int64_t>& len, int64_t h) {
  const int64_t F = x.size(2);
  for (size_t i = 1; i < len.size(); ++i) {
    const int64_t L = len[i - 1];
    for (int64_t j = 0; j < h; ++j) {
      const float a = static_cast<float>(j) / static_cast<float>(h);
      float* prev = frames(x, static_cast<int64_t>(i) - 1, L - h + j);
      float* cur = frames(x, static_cast<int64_t>(i), j);
      for (int64_t f = 0; f < F; ++f) {
        const float tau = (1.0f - a) * prev[f] + a * cur[f];
        prev[f] = tau, cur[f] = tau;
      }
    }
  }
}

void blend_handshakes_anchored(Tensor& x, const Tensor& x0_hat, double signal, const std::vector<int64_t>& len,
                               int64_t h, const Tensor& mean, const Tensor& std) {
  PM_CHECK(x.ndim() == 3 && x.size(2) == data::kFeatures && x0_hat.shape() == x.shape(),
           "blend_handshakes_anchored: expected rows and clean estimates of one shape (K, N, 263), got ", x.shape(),
           " and ", x0_hat.shape());
  const int64_t F = data::kFeatures;
  const float s = static_cast<float>(signal);
  // The clean estimate as the blends leave it: interval i's heading at its suffix counts the
  // blended prefix that handshake i−1 gave it.
  Tensor est = x0_hat.clone();
  for (size_t i = 1; i < len.size(); ++i) {
    const int64_t prev = static_cast<int64_t>(i) - 1, cur = static_cast<int64_t>(i), L = len[i - 1];
    // Interval i−1's heading at the handshake's first frame is interval i's zero. Its suffix's
    // rotations were made for the step's own estimate's headings (before handshake i−1 blended
    // its prefix); the blend goes back for the headings its blended prefix leads to.
    const std::vector<double> theta = row_facing(x0_hat, prev, 0, L, mean, std);
    const double turn = row_facing(est, prev, 0, L - h + 1, mean, std).back();
    float* p0 = frames(est, prev, L - h);
    float* c0 = frames(est, cur, 0);
    std::vector<float> p_cur(p0, p0 + h * F);  // interval i−1's clean suffix in interval i's frame
    turn_rows(p_cur.data(), h, theta.data() + (L - h), theta[static_cast<size_t>(L - h)], mean, std);
    std::vector<float> tau0(static_cast<size_t>(h * F));  // the clean blend, in interval i's frame
    for (int64_t j = 0; j < h; ++j) {
      const float a = static_cast<float>(j) / static_cast<float>(h);
      float* xp = frames(x, prev, L - h + j);
      float* xc = frames(x, cur, j);
      for (int64_t f = 0; f < F; ++f) {
        const size_t k = static_cast<size_t>(j * F + f);
        const float moved = xp[f] + s * (p_cur[k] - p0[j * F + f]);
        xc[f] = (1.0f - a) * moved + a * xc[f];
        tau0[k] = (1.0f - a) * p_cur[k] + a * c0[j * F + f];
      }
    }
    // Back into interval i−1's frame: the blend's own headings, from 0, turned by −turn.
    std::vector<float> back(tau0);
    const std::vector<double> theta_blend = data::facing_angles(denormalized(tau0.data(), h, mean, std).data(), h);
    turn_rows(back.data(), h, theta_blend.data(), -turn, mean, std);
    for (int64_t j = 0; j < h; ++j) {
      float* xp = frames(x, prev, L - h + j);
      const float* xc = frames(x, cur, j);
      for (int64_t f = 0; f < F; ++f) {
        const size_t k = static_cast<size_t>(j * F + f);
        xp[f] = xc[f] + s * (back[k] - tau0[k]);
      }
    }
    std::copy(back.begin(), back.end(), p0);
    std::copy(tau0.begin(), tau0.end(), c0);
  }
}

std::vector<int64_t> double_take_lengths(const std::vector<Interval>& intervals, const DoubleTakeOptions& opt,
                                         int64_t max_frames) {
  PM_CHECK(!intervals.empty(), "double take: expected at least one interval");
  PM_CHECK(opt.handshake >= 1 && opt.blend >= 0, "double take: expected a handshake of at least 1 frame and a blend of "
           "at least 0, got ", opt.handshake, " and ", opt.blend);
  const int64_t min_len = 2 * opt.handshake + 2 * opt.blend + 10;
  PM_CHECK(min_len <= max_frames, "double take: a handshake of ", opt.handshake, " and a blend of ", opt.blend,
           " need intervals of at least ", min_len, " frames, more than this model's ", max_frames);
  std::vector<int64_t> len;
  for (size_t i = 0; i < intervals.size(); ++i) {
    const auto& iv = intervals[i];
    PM_CHECK(iv.text.find_first_not_of(" \t\r\n") != std::string::npos, "double take: interval ", i + 1,
             " has an empty prompt");
    PM_CHECK(iv.frames >= 1 && iv.frames <= max_frames, "double take: interval ", i + 1, " ('", iv.text, "') is ",
             iv.frames, " frames long, outside this model's range [1, ", max_frames, "] (",
             static_cast<double>(max_frames) / data::kFps, " s at ", data::kFps, " fps)");
    len.push_back(std::max(iv.frames, min_len));
  }
  return len;
}

std::vector<float> second_take_mask(int64_t n2, int64_t m, const DoubleTakeOptions& opt) {
  const int64_t h = opt.handshake, b = opt.blend;
  std::vector<float> mask(static_cast<size_t>(n2), 1.0f);
  auto set = [&](int64_t f, float v) {
    if (f >= 0 && f < n2) mask[static_cast<size_t>(f)] = v;
  };
  if (opt.mask == SoftMask::kCode) {
    // The released code: only for b >= 2; the handshake stays 1 (kept from the first take).
    if (b >= 2)
      for (int64_t k = 0; k < b; ++k) {
        const float step = opt.m_hard / static_cast<float>(b);
        set(m - b + k, opt.m_hard - step * static_cast<float>(k));  // arange(0.85, 0, -0.85/b)
        set(m + h + k, step * static_cast<float>(k));                // arange(0, 0.85, 0.85/b)
      }
    return mask;
  }
  // The paper: linear from m_hard (far side) to m_soft (next to the handshake), and m_soft on it.
  for (int64_t k = 0; k < b; ++k) {
    const float w = static_cast<float>(k + 1) / static_cast<float>(b + 1);
    set(m - b + k, opt.m_hard + (opt.m_soft - opt.m_hard) * w);
    set(m + h + b - 1 - k, opt.m_hard + (opt.m_soft - opt.m_hard) * w);
  }
  for (int64_t k = 0; k < h; ++k) set(m + k, opt.m_soft);
  return mask;
}

Tensor first_take_transition_flags(const std::vector<int64_t>& len, int64_t h, int64_t N) {
  const auto K = static_cast<int64_t>(len.size());
  PM_CHECK(K >= 1 && h >= 0, "first_take_transition_flags: expected at least one interval and h >= 0, got ", K, " and ", h);
  Tensor flags = Tensor::zeros(Shape{K, N});
  for (int64_t i = 0; i < K; ++i) {
    const int64_t L = len[static_cast<size_t>(i)];
    PM_CHECK(L >= 2 * h && L <= N, "first_take_transition_flags: interval ", i, " has ", L,
             " frames; expected 2h = ", 2 * h, " to N = ", N);
    float* row = flags.data() + i * N;
    if (i > 0) std::fill(row, row + h, 1.0f);
    if (i + 1 < K) std::fill(row + L - h, row + L, 1.0f);
  }
  return flags;
}

data::MotionFile double_take(const nn::Mdm& model, const std::vector<Interval>& intervals, const DoubleTakeOptions& opt,
                             std::vector<std::string>* unknown) {
  const int64_t max_frames = model.config.extra.value("max_frames", int64_t{data::kMaxFrames});
  const std::vector<int64_t> len = double_take_lengths(intervals, opt, max_frames);
  PM_CHECK(opt.max_rows >= 0, "double take: max_rows must be >= 0, got ", opt.max_rows);
  const auto [mean, std] = model_normalization(model);
  const int64_t K = static_cast<int64_t>(len.size()), N = *std::max_element(len.begin(), len.end());
  const int64_t F = model.config.input_feats(), h = opt.handshake, b = opt.blend;
  const GaussianDiffusion diffusion(model_diffusion(model, opt.steps));
  const int64_t skip = scaled_skip(model, diffusion, opt);
  const bool second = opt.second_take && K >= 2;
  const int64_t first_steps = diffusion.num_steps(), second_steps = second ? diffusion.num_steps() - skip : 0;
  const int64_t total_steps = first_steps + second_steps;

  NoGradGuard no_grad;
  std::vector<std::string> texts;
  for (const auto& iv : intervals) texts.push_back(iv.text);
  const Tensor text = model.encode_text(texts, unknown);  // (K, clip_dim), once per prompt
  Generator gen(opt.seed);

  // ---- First take: K rows, each guided by its own text; handshakes blended after every step.
  const int64_t guided_rows = opt.max_rows > 0 ? std::max<int64_t>(1, opt.max_rows / 2) : 0;
  std::vector<int64_t> starts = chunk_starts(K, guided_rows);
  std::vector<std::unique_ptr<Denoiser>> parts;
  // A trans_emb model is told where the handshakes are; the second take's flags are all 0.
  const Tensor flags = model.config.trans_emb ? first_take_transition_flags(len, h, N) : Tensor();
  for (size_t k = 0; k + 1 < starts.size(); ++k) {
    const int64_t a = starts[k], n = starts[k + 1] - a;
    parts.push_back(std::make_unique<GuidedDenoiser>(model, text.narrow(0, a, n).clone(), std::vector<float>(n, opt.guidance),
                                                     std::vector<int64_t>(len.begin() + a, len.begin() + a + n),
                                                     flags.defined() ? flags.narrow(0, a, n).clone() : Tensor()));
  }
  ChunkedDenoiser chunked(std::move(parts), starts);
  RecordingDenoiser first_denoiser(chunked);
  const bool anchor = opt.anchor_heading && F == data::kFeatures;  // HumanML3D's features only
  SampleOptions so;
  so.gen = &gen;
  if (opt.first_take && anchor)
    so.after_step = [&](int64_t t, Tensor& x) {
      blend_handshakes_anchored(x, first_denoiser.last(), std::sqrt(diffusion.alpha_bar_prev(t)), len, h, mean, std);
    };
  else if (opt.first_take)
    so.after_step = [&](int64_t, Tensor& x) { blend_handshakes(x, len, h); };
  so.progress = shifted(opt.progress, 0, total_steps);
  Tensor x = sample(diffusion, first_denoiser, Shape{K, N, F}, so);  // (K, N, F), normalised
  if (opt.first_take && anchor)  // the last step's blend changed each prefix's turning; its mid follows
    for (int64_t i = 1; i < K; ++i) {
      const int64_t L = len[static_cast<size_t>(i)];
      std::vector<double> enc = row_facing(x, i, 0, L, mean, std);
      const std::vector<double> own = row_facing(first_denoiser.last(), i, 0, L, mean, std);
      // ... and the last interval's suffix too, which no later blend rewrote
      std::copy(own.begin() + h, own.begin() + (i + 1 < K ? L - h : L), enc.begin() + h);
      reconcile_heading(x, i, L, enc, mean, std);
    }
  if (opt.first_take_rows) *opt.first_take_rows = x.clone();

  // ---- Second take: one unconditional row per transition, inpainted with the soft mask.
  if (second) {
    const int64_t N2 = 2 * (N - 2 * h) + h;
    // The mask is one value per frame (blend_known broadcasts it over the features).
    Tensor rows = Tensor::zeros(Shape{K - 1, N2, F}), mask = Tensor::zeros(Shape{K - 1, N2, 1});
    std::vector<int64_t> m(static_cast<size_t>(K));
    std::vector<std::vector<double>> x_theta;  // each first-take row's headings (rotations agree with them)
    for (int64_t i = 0; anchor && i < K; ++i) x_theta.push_back(row_facing(x, i, 0, len[static_cast<size_t>(i)], mean, std));
    for (int64_t i = 0; i < K; ++i) m[static_cast<size_t>(i)] = len[static_cast<size_t>(i)] - 2 * h;
    for (int64_t i = 0; i + 1 < K; ++i) {
      const int64_t mi = m[static_cast<size_t>(i)], mj = m[static_cast<size_t>(i + 1)];
      copy_frames(rows, i, 0, x, i, h, mi);                 // mid_i
      copy_frames(rows, i, mi, x, i, mi + h, h);            // right_i (the handshake)
      copy_frames(rows, i, mi + h, x, i + 1, h, mj);        // mid_{i+1}
      if (anchor) {  // ... in interval i's frame, where it starts at interval i's heading at the handshake
        const double turn = x_theta[static_cast<size_t>(i)][static_cast<size_t>(mi + h)];  // frame len_i − h
        const double* theta = x_theta[static_cast<size_t>(i + 1)].data() + h;
        turn_rows(frames(rows, i, mi + h), mj, theta, -turn, mean, std);
      }
      const std::vector<float> mk = second_take_mask(N2, mi, opt);
      std::copy(mk.begin(), mk.end(), mask.data() + i * N2);
    }
    const std::vector<int64_t> s2 = chunk_starts(K - 1, opt.max_rows);
    std::vector<std::unique_ptr<Denoiser>> parts2;
    for (size_t k = 0; k + 1 < s2.size(); ++k) {
      const int64_t n = s2[k + 1] - s2[k];
      parts2.push_back(std::make_unique<MdmDenoiser>(model, Tensor::zeros(Shape{n, text.size(1)}),
                                                     std::vector<uint8_t>(static_cast<size_t>(n), 1)));
    }
    ChunkedDenoiser uncond(std::move(parts2), s2);
    InpaintedDenoiser inpainted(uncond, rows, mask);
    SampleOptions s;
    s.gen = &gen;
    s.init = rows;
    s.skip_steps = skip;
    s.progress = shifted(opt.progress, first_steps, total_steps);
    const Tensor y = sample(diffusion, inpainted, Shape{K - 1, N2, F}, s);

    // Rebuild the interval rows from the first take and the refined transitions (§4.4 step 6).
    Tensor rebuilt = x.clone();
    std::vector<std::vector<double>> enc = x_theta;  // the headings each rebuilt frame's rotations are for
    for (int64_t i = 0; i + 1 < K; ++i) {
      const int64_t mi = m[static_cast<size_t>(i)], li = len[static_cast<size_t>(i)];
      copy_frames(rebuilt, i, h + mi - b, y, i, mi - b, b);  // the last b frames of mid_i
      copy_frames(rebuilt, i, h + mi, y, i, mi, li - h - mi);  // the handshake, end of row i
      copy_frames(rebuilt, i + 1, 0, y, i, mi, h);           // ... and start of row i+1
      copy_frames(rebuilt, i + 1, h, y, i, mi + h, b);       // the first b frames of mid_{i+1}
      if (anchor) {
        // The headings the copied rotations were made for, in row i's count: the left blend's
        // follow mid_i's; the handshake (kept) and the right blend's follow the first take's
        // handshake. Row i+1 counts from the handshake's start.
        const std::vector<double>& xi = x_theta[static_cast<size_t>(i)];
        // (With the paper's mask the handshake is re-generated too, and follows the left blend.)
        const std::vector<double> left = row_facing(y, i, 0, mi + 1, mean, std, xi[static_cast<size_t>(h)]);
        const double hs = opt.mask == SoftMask::kCode ? xi[static_cast<size_t>(h + mi)] : left.back();
        const std::vector<double> right = row_facing(y, i, mi, h + b, mean, std, hs);
        std::copy(left.end() - 1 - b, left.end() - 1, enc[static_cast<size_t>(i)].begin() + (h + mi - b));
        std::copy(right.begin(), right.begin() + h, enc[static_cast<size_t>(i)].begin() + (h + mi));
        turn_rows(frames(rebuilt, i + 1, 0), h + b, right.data(), right[0], mean, std);
        for (int64_t k = 0; k < h + b; ++k) enc[static_cast<size_t>(i + 1)][static_cast<size_t>(k)] = right[static_cast<size_t>(k)] - right[0];
      }
    }
    for (int64_t i = 0; anchor && i < K; ++i) reconcile_heading(rebuilt, i, len[static_cast<size_t>(i)], enc[static_cast<size_t>(i)], mean, std);
    x = std::move(rebuilt);
  }

  // ---- Stitch: row 0 whole, then each row without its first h frames (§4.4 step 7).
  int64_t total = len[0];
  for (int64_t i = 1; i < K; ++i) total += len[static_cast<size_t>(i)] - h;
  Tensor out = Tensor::zeros(Shape{1, total, F});
  data::MotionFile mf;
  mf.frame_kind.assign(static_cast<size_t>(total), data::kFrameInterval);
  mf.segment.assign(static_cast<size_t>(total), 0);
  copy_frames(out, 0, 0, x, 0, 0, len[0]);
  int64_t at = len[0];
  for (int64_t i = 1; i < K; ++i) {
    const int64_t n = len[static_cast<size_t>(i)] - h;
    copy_frames(out, 0, at, x, i, h, n);
    std::fill_n(mf.segment.begin() + at, n, i);
    // The handshake between i−1 and i is the h frames before `at`; the blends are b frames each side.
    std::fill_n(mf.frame_kind.begin() + (at - h), h, data::kFrameHandshake);
    if (second && b > 0) {
      std::fill_n(mf.frame_kind.begin() + std::max<int64_t>(0, at - h - b), std::min(b, at - h), data::kFrameBlend);
      std::fill_n(mf.frame_kind.begin() + at, std::min(b, total - at), data::kFrameBlend);
    }
    at += n;
  }
  mf.features = data::denormalize(out, mean, std);
  if (anchor) {  // every interval's rotations into interval 0's frame: the whole motion's own features
    const std::vector<double> theta = data::facing_angles(mf.features.data(), total);
    int64_t from = len[0];
    for (int64_t i = 1; i < K; ++i) {
      const int64_t n = len[static_cast<size_t>(i)] - h;
      const double zero = theta[static_cast<size_t>(from - h)];  // interval i's frame 0
      std::vector<double> own(theta.begin() + from, theta.begin() + from + n);
      for (double& a : own) a -= zero;
      data::shift_heading(mf.features.data() + from * F, n, own.data(), -zero);
      from += n;
    }
  }
  mf.joints = data::recover_from_ric(mf.features);
  mf.lengths = {total};
  mf.texts = texts;
  mf.fps = data::kFps;
  return mf;
}

namespace {

std::string trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  return s.substr(a, s.find_last_not_of(" \t\r\n") - a + 1);
}

// One CSV record's fields (RFC 4180 quoting within one line).
std::vector<std::string> csv_fields(const std::string& line, const std::string& where) {
  std::vector<std::string> out;
  std::string cur;
  bool quoted = false, was_quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') cur += '"', ++i;
      else if (c == '"') quoted = false;
      else cur += c;
    } else if (c == '"') {
      PM_CHECK(trim(cur).empty(), where, ": a quote inside an unquoted field");
      cur.clear(), quoted = true, was_quoted = true;
    } else if (c == ',') {
      out.push_back(was_quoted ? cur : trim(cur)), cur.clear(), was_quoted = false;
    } else if (was_quoted) {  // after the closing quote only blanks may come before the comma
      PM_CHECK(c == ' ' || c == '\t' || c == '\r', where, ": text after a closing quote");
    } else {
      cur += c;
    }
  }
  PM_CHECK(!quoted, where, ": a quoted field is not closed");
  out.push_back(was_quoted ? cur : trim(cur));
  return out;
}

}  // namespace

std::vector<Interval> read_prompt_file(const std::string& path, int64_t default_frames) {
  std::ifstream f(path);
  PM_CHECK(f.good(), "prompt file ", path, ": cannot be read");
  const bool csv = path.size() >= 4 && path.substr(path.size() - 4) == ".csv";
  PM_CHECK(csv || (path.size() >= 4 && path.substr(path.size() - 4) == ".txt"), "prompt file ", path,
           ": expected a .txt (one prompt per line) or a .csv (text,length)");
  std::vector<std::string> lines;
  for (std::string line; std::getline(f, line);) lines.push_back(line);
  while (!lines.empty() && trim(lines.back()).empty()) lines.pop_back();  // trailing blank lines
  std::vector<Interval> out;
  size_t first = 0;
  if (csv) {
    PM_CHECK(!lines.empty(), "prompt file ", path, ": empty; expected a 'text,length' header");
    const auto header = csv_fields(lines[0], path + ":1");
    PM_CHECK(header.size() == 2 && header[0] == "text" && header[1] == "length", path,
             ":1: expected the header 'text,length', got '", trim(lines[0]), "'");
    first = 1;
  }
  for (size_t n = first; n < lines.size(); ++n) {
    const std::string where = path + ":" + std::to_string(n + 1);
    if (!csv) {
      const std::string t = trim(lines[n]);
      PM_CHECK(!t.empty(), where, ": an empty line; expected one prompt per line");
      out.push_back({t, default_frames});
      continue;
    }
    const auto fields = csv_fields(lines[n], where);
    PM_CHECK(fields.size() == 2, where, ": expected 2 fields (text,length), got ", fields.size(), " in '", trim(lines[n]), "'");
    PM_CHECK(!trim(fields[0]).empty(), where, ": the text is empty");
    int64_t frames = 0;
    size_t used = 0;
    try {
      frames = std::stoll(fields[1], &used);
    } catch (const std::exception&) {
      used = 0;
    }
    PM_CHECK(used > 0 && used == fields[1].size() && frames > 0, where,
             ": expected the length as a positive whole number of frames, got '", fields[1], "'");
    out.push_back({trim(fields[0]), frames});
  }
  PM_CHECK(!out.empty(), "prompt file ", path, ": no prompts");
  return out;
}

}  // namespace pm::infer
