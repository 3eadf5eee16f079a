// The diffusion process (see diffusion.h). Constants are computed in double, as the original does
// in numpy, and rounded to float32 where they scale tensors.
#include "infer/diffusion.h"

#include <cfenv>
#include <cmath>
#include <set>
#include <sstream>

#include "nn/noise_schedule.h"
#include "tensor/check.h"
#include "tensor/parallel.h"

namespace pm::infer {

namespace {

int64_t parse_count(const std::string& s, const std::string& all) {
  size_t used = 0;
  int64_t v = -1;
  try {
    v = std::stoll(s, &used);
  } catch (const std::exception&) {
  }
  PM_CHECK(used == s.size() && v > 0, "timestep respacing '", all, "': expected positive step counts, got '", s, "'");
  return v;
}

// Rows of x (dim 0) scaled: out[b] = a[b]·x[b] + c[b]·y[b] (y may be undefined).
// out = a[b]·x + c[b]·y per row b, element by element, so out may be x itself (the sampler's step
// then holds one tensor fewer).
void rowwise_into(Tensor& out, const Tensor& x, const std::vector<float>& a, const Tensor& y, const std::vector<float>& c) {
  const int64_t B = x.size(0), n = x.numel() / std::max<int64_t>(B, 1);
  parallel_for(B * n, 16384, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) {
      const int64_t b = i / n;
      out.data()[i] = a[b] * x.data()[i] + (y.defined() ? c[b] * y.data()[i] : 0.0f);
    }
  });
}

Tensor rowwise(const Tensor& x, const std::vector<float>& a, const Tensor& y, const std::vector<float>& c) {
  Tensor out = Tensor::empty(x.shape());
  rowwise_into(out, x, a, y, c);
  return out;
}

// noise·(1 − keep) with keep broadcast over x's leading dims (keep's shape a suffix-compatible
// broadcast of x's: (T, F), (B, T, F) or (1, T, F)).
Tensor filtered(const Tensor& noise, const Tensor& keep) {
  if (!keep.defined()) return noise;
  const int64_t n = noise.numel(), k = keep.numel();
  // keep's dims, leading 1s dropped, must be the trailing dims of noise: a mask such as (B, T, 1)
  // has a dividing size but would land on the wrong elements.
  int64_t lead = 0;
  while (lead < keep.ndim() - 1 && keep.size(static_cast<int>(lead)) == 1) ++lead;
  bool trailing = keep.ndim() - lead <= noise.ndim();
  for (int64_t d = lead; trailing && d < keep.ndim(); ++d)
    trailing = keep.size(static_cast<int>(d)) == noise.size(static_cast<int>(noise.ndim() - keep.ndim() + d));
  PM_CHECK(k > 0 && trailing, "diffusion: a mask of shape ", keep.shape(), " does not broadcast to ", noise.shape(),
           " (expected the trailing dims of x, such as (T, F) or (1, T, F))");
  Tensor out = Tensor::empty(noise.shape());
  for (int64_t i = 0; i < n; ++i) out.data()[i] = noise.data()[i] * (1.0f - keep.data()[i % k]);
  return out;
}

}  // namespace

std::vector<int64_t> space_timesteps(int64_t num_timesteps, const std::string& section_counts) {
  std::set<int64_t> steps;
  if (section_counts.rfind("ddim", 0) == 0) {
    const int64_t desired = parse_count(section_counts.substr(4), section_counts);
    for (int64_t stride = 1; stride < num_timesteps; ++stride)
      if ((num_timesteps + stride - 1) / stride == desired) {
        std::vector<int64_t> out;
        for (int64_t t = 0; t < num_timesteps; t += stride) out.push_back(t);
        return out;
      }
    throw Error("timestep respacing '" + section_counts + "': cannot create exactly " + std::to_string(desired) +
                " steps with an integer stride from " + std::to_string(num_timesteps));
  }
  std::vector<int64_t> counts;
  std::stringstream ss(section_counts);
  for (std::string part; std::getline(ss, part, ',');) counts.push_back(parse_count(part, section_counts));
  PM_CHECK(!counts.empty(), "timestep respacing: empty section list");
  const int64_t n = static_cast<int64_t>(counts.size());
  const int64_t size_per = num_timesteps / n, extra = num_timesteps % n;
  int64_t start = 0;
  for (int64_t i = 0; i < n; ++i) {
    const int64_t size = size_per + (i < extra ? 1 : 0);
    PM_CHECK(size >= counts[i], "timestep respacing '", section_counts, "': cannot divide a section of ", size,
             " steps into ", counts[i]);
    const double stride = counts[i] <= 1 ? 1.0 : static_cast<double>(size - 1) / static_cast<double>(counts[i] - 1);
    double cur = 0.0;
    for (int64_t k = 0; k < counts[i]; ++k) {
      steps.insert(start + static_cast<int64_t>(std::nearbyint(cur)));  // Python's round: half to even
      cur += stride;
    }
    start += size;
  }
  return {steps.begin(), steps.end()};
}

GaussianDiffusion::GaussianDiffusion(const DiffusionConfig& c) : config_(c) {
  PM_CHECK(std::fegetround() == FE_TONEAREST, "diffusion: the floating-point rounding mode must be to-nearest");
  const std::vector<double> base = nn::beta_schedule(c.schedule, c.steps);
  std::vector<int64_t> keep;
  if (c.respacing.empty()) {
    for (int64_t t = 0; t < c.steps; ++t) keep.push_back(t);
  } else {
    keep = space_timesteps(c.steps, c.respacing);
  }
  // SpacedDiffusion: the kept steps' ᾱ define new betas.
  double ab = 1.0, last = 1.0;
  size_t next = 0;
  for (int64_t t = 0; t < c.steps; ++t) {
    ab *= 1.0 - base[t];
    if (next < keep.size() && keep[next] == t) {
      betas_.push_back(1.0 - ab / last);
      timestep_map_.push_back(t);
      last = ab;
      ++next;
    }
  }
  const int64_t n = num_steps();
  alphas_cumprod_.resize(n);
  double prod = 1.0;
  for (int64_t t = 0; t < n; ++t) alphas_cumprod_[t] = prod *= 1.0 - betas_[t];
  posterior_variance_.resize(n);
  coef1_.resize(n);
  coef2_.resize(n);
  for (int64_t t = 0; t < n; ++t) {
    const double ab_t = alphas_cumprod_[t], ab_prev = alpha_bar_prev(t);
    posterior_variance_[t] = betas_[t] * (1.0 - ab_prev) / (1.0 - ab_t);
    coef1_[t] = betas_[t] * std::sqrt(ab_prev) / (1.0 - ab_t);
    coef2_[t] = (1.0 - ab_prev) * std::sqrt(1.0 - betas_[t]) / (1.0 - ab_t);
  }
  // FIXED_SMALL: log([β̃_1, β̃_1, β̃_2, ...]); FIXED_LARGE: log([β̃_1, β_1, β_2, ...]).
  log_variance_.resize(n);
  for (int64_t t = 0; t < n; ++t) {
    const double v = t == 0 ? (n > 1 ? posterior_variance_[1] : betas_[0])
                            : (c.sigma_small ? posterior_variance_[t] : betas_[t]);
    log_variance_[t] = std::log(v);
  }
}

Tensor GaussianDiffusion::q_sample(const Tensor& x0, const std::vector<int64_t>& t, const Tensor& noise,
                                   const Tensor& keep) const {
  PM_CHECK(x0.ndim() >= 1 && static_cast<int64_t>(t.size()) == x0.size(0), "q_sample: expected ", x0.size(0),
           " timesteps (one per row), got ", t.size());
  PM_CHECK(noise.shape() == x0.shape(), "q_sample: expected noise of shape ", x0.shape(), ", got ", noise.shape());
  std::vector<float> a(t.size()), c(t.size());
  for (size_t b = 0; b < t.size(); ++b) {
    PM_CHECK(t[b] >= 0 && t[b] < num_steps(), "q_sample: step ", t[b], " is outside [0, ", num_steps(), ")");
    a[b] = static_cast<float>(std::sqrt(alphas_cumprod_[t[b]]));
    c[b] = static_cast<float>(std::sqrt(1.0 - alphas_cumprod_[t[b]]));
  }
  return rowwise(x0, a, filtered(noise, keep), c);
}

Tensor GaussianDiffusion::p_sample(const Tensor& x0_hat, const Tensor& x_t, int64_t t, const Tensor& noise,
                                   const Tensor& keep) const {
  PM_CHECK(t >= 0 && t < num_steps(), "p_sample: step ", t, " is outside [0, ", num_steps(), ")");
  PM_CHECK(x0_hat.shape() == x_t.shape() && noise.shape() == x_t.shape(), "p_sample: expected x0, x_t and noise of one shape, got ",
           x0_hat.shape(), ", ", x_t.shape(), " and ", noise.shape());
  const int64_t B = x_t.size(0);
  const float c1 = static_cast<float>(coef1_[t]), c2 = static_cast<float>(coef2_[t]);
  const float sigma = t == 0 ? 0.0f : static_cast<float>(std::exp(0.5 * log_variance_[t]));
  Tensor mean = rowwise(x0_hat, std::vector<float>(B, c1), x_t, std::vector<float>(B, c2));
  if (sigma == 0.0f) return mean;
  rowwise_into(mean, mean, std::vector<float>(B, 1.0f), filtered(noise, keep), std::vector<float>(B, sigma));
  return mean;
}

Tensor GaussianDiffusion::ddim_sample(const Tensor& x0_hat, const Tensor& x_t, int64_t t, const Tensor& noise,
                                      float eta) const {
  PM_CHECK(t >= 0 && t < num_steps(), "ddim_sample: step ", t, " is outside [0, ", num_steps(), ")");
  const double ab = alphas_cumprod_[t], ab_prev = alpha_bar_prev(t);
  // ε from x̂0, then x_{t−1} = √ᾱ_{t−1}·x̂0 + √(1−ᾱ_{t−1}−σ²)·ε + σ·z.
  const double sigma = eta * std::sqrt((1.0 - ab_prev) / (1.0 - ab)) * std::sqrt(1.0 - ab / ab_prev);
  const double inv = std::sqrt(1.0 / ab), eps_scale = 1.0 / std::sqrt(1.0 / ab - 1.0);
  const double dir = std::sqrt(std::max(0.0, 1.0 - ab_prev - sigma * sigma));
  const int64_t B = x_t.size(0);
  // x_{t−1} = (√ᾱ_prev − dir·eps_scale)·x̂0 + dir·eps_scale·inv·x_t (+ σ z)
  const float a = static_cast<float>(std::sqrt(ab_prev) - dir * eps_scale), b = static_cast<float>(dir * eps_scale * inv);
  Tensor out = rowwise(x0_hat, std::vector<float>(B, a), x_t, std::vector<float>(B, b));
  if (t == 0 || sigma == 0.0) return out;
  rowwise_into(out, out, std::vector<float>(B, 1.0f), noise, std::vector<float>(B, static_cast<float>(sigma)));
  return out;
}

}  // namespace pm::infer
