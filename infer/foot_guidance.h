// Foot planting (beyond the original; issue 5): at the last sampling steps, x̂0's feet are held
// still wherever they are on the floor, the legs follow by two-bone IK, and the model's later
// predictions start from the corrected motion. A foot (joints 10 and 11, the ones foot skating
// measures) below the contact height in consecutive frames is one contact; it is held at the
// contact's mean ground position, so the correction is as small as a still foot allows. The root,
// and with it the body's path and speed, is never moved.
#pragma once

#include <cstdint>
#include <vector>

#include "infer/diffusion.h"
#include "infer/sampler.h"
#include "tensor/tensor.h"

namespace pm::infer {

struct FootGuidanceOptions {
  int64_t from_step = 0;  // plant the feet of x̂0 at the last `from_step` (respaced) steps; 0: off
  float height = 0.05f;   // m: a foot below this is on the floor (foot skating's contact height)
  int64_t blend = 3;      // frames beside a contact over which its foot's shift fades out
};

// What keeps a moved foot on its leg: `after` (un-normalised features (B, T, 263)) is `before`
// with the feet's ric positions (joints 10, 11) moved; this moves each leg to follow, keeping its
// bone lengths from `before`. The ankle moves with its foot (the ankle-foot bone is translated), and
// the knee is placed by two-bone IK from the unmoved hip, bent in the plane `before`'s knee was bent
// in. Where the ankle would leave the leg's reach (98 % of thigh + shin, or the hip-ankle distance
// `before` had if longer), the heel rises: the foot (the toe joint) stays where it was sent and the
// ankle-foot bone turns about it towards the hip until the ankle is in reach. Only if that is not
// enough is the whole foot drawn back along the hip-ankle line. Frames whose feet did not move are left bit for bit.
void follow_feet_with_legs(const Tensor& before, Tensor& after);

// Plants the feet of un-normalised features (B, T, 263) in place. For each row, foot, and run of
// two or more consecutive frames below the row's length where the foot's world height is below
// opt.height, the foot is moved to the run's mean xz; the shift at a run's first and last frame
// fades linearly to zero over opt.blend frames beside it (the nearer run's where two meet). The legs
// follow (follow_feet_with_legs); nothing else changes. Returns the number of frames moved.
int64_t plant_feet(Tensor& features, const std::vector<int64_t>& lengths, const FootGuidanceOptions& opt);

// Wraps a denoiser: on the guided steps, x̂0 (normalised; mean and std un-normalise it) has its
// feet planted (plant_feet); only the moved legs' features change. Known features (inpainting) are
// put back afterwards when known is defined.
class FootGuidedDenoiser : public Denoiser {
 public:
  FootGuidedDenoiser(Denoiser& inner, const GaussianDiffusion& diffusion, Tensor mean, Tensor std,
                     std::vector<int64_t> lengths, const FootGuidanceOptions& opt, Tensor known = {}, Tensor mask = {});
  Tensor predict_x0(const Tensor& x_t, const std::vector<int64_t>& t) override;

 private:
  Denoiser& inner_;
  int64_t last_guided_timestep_;
  Tensor mean_, std_, known_, mask_;
  std::vector<int64_t> lengths_;
  FootGuidanceOptions opt_;
};

}  // namespace pm::infer
