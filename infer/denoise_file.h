// The parity harness behind `priormdm denoise`: one eval-mode denoiser call from an HDF5 input
// file to an HDF5 output file, so users can check a converted checkpoint against PyTorch.
//   IN.h5:  x_t float32 [B, T, F], t int64 [B], text_embedding float32 [B, clip_dim] (before
//           masking), optional uncond uint8 [B] (1 = unconditional row). Instead of
//           text_embedding, a root attribute `texts` (B strings) is encoded by the model's text
//           encoder: the built-in one, or for a CLIP model the CLIP file `clip` (end-to-end parity).
//   OUT.h5: x0 float32 [B, T, F].
// For a ComMDM checkpoint, IN.h5 also holds other_x_t, and x_t/other_x_t are [B, 1+T, F] with the
// canon frame first; OUT.h5's x0 is the current (x_t's) person's [B, 1+T, F], its frame 0 the canon
// prediction zero-padded.
#pragma once

#include <string>

namespace pm::infer {

void denoise_file(const std::string& checkpoint, const std::string& in, const std::string& out,
                  const std::string& clip = "");

}  // namespace pm::infer
