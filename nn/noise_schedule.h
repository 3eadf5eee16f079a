// The diffusion's beta schedule (spec §2.1), here below infer/ because the network needs it too:
// ComMDM's canon preconditioning (commdm.h, canon_sigma) scales by ᾱ_t. Computed in double, as
// the original does in numpy.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace pm::nn {

// betas for `steps` steps: "cosine" (Nichol & Dhariwal, s = 0.008, capped at 0.999) or "linear"
// (1e-4 .. 0.02 scaled by 1000 / steps). Throws for anything else or steps <= 0.
std::vector<double> beta_schedule(const std::string& schedule, int64_t steps);

// ᾱ_t = Π_{s <= t} (1 − β_s), t = 0 .. steps − 1.
std::vector<double> alphas_cumprod(const std::string& schedule, int64_t steps);

}  // namespace pm::nn
