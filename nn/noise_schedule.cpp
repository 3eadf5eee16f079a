// See noise_schedule.h.
#include "nn/noise_schedule.h"

#include <algorithm>
#include <cmath>

#include "tensor/check.h"

namespace pm::nn {

std::vector<double> beta_schedule(const std::string& schedule, int64_t steps) {
  PM_CHECK(steps > 0, "diffusion: expected a positive number of steps, got ", steps);
  std::vector<double> betas(static_cast<size_t>(steps));
  const double T = static_cast<double>(steps);
  if (schedule == "cosine") {
    auto alpha_bar = [](double s) {
      const double v = std::cos((s + 0.008) / 1.008 * M_PI / 2.0);
      return v * v;
    };
    for (int64_t i = 0; i < steps; ++i)
      betas[i] = std::min(1.0 - alpha_bar((i + 1) / T) / alpha_bar(i / T), 0.999);
  } else if (schedule == "linear") {
    const double scale = 1000.0 / T, lo = scale * 0.0001, hi = scale * 0.02;
    for (int64_t i = 0; i < steps; ++i) betas[i] = steps == 1 ? lo : lo + (hi - lo) * i / (T - 1);  // np.linspace
  } else {
    throw Error("diffusion: unknown noise_schedule '" + schedule + "' (expected cosine or linear)");
  }
  return betas;
}

std::vector<double> alphas_cumprod(const std::string& schedule, int64_t steps) {
  std::vector<double> a = beta_schedule(schedule, steps);
  double prod = 1.0;
  for (double& v : a) prod *= 1.0 - v, v = prod;
  return a;
}

}  // namespace pm::nn
