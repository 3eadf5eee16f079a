// See denoise_file.h.
#include "infer/denoise_file.h"

#include <filesystem>

#include "nn/mdm.h"
#include "tensor/autograd.h"
#include "tensor/hdf5.h"

namespace pm::infer {

void denoise_file(const std::string& checkpoint, const std::string& in, const std::string& out) {
  std::unique_ptr<nn::Mdm> model = nn::load_mdm(checkpoint);
  model->eval();
  const nn::MdmConfig& c = model->config;

  h5::File f = h5::File::open(in);
  Tensor x_t = f.read_tensor("/x_t");
  PM_CHECK(x_t.ndim() == 3 && x_t.size(2) == c.input_feats(), in, ": x_t must be [B, T, ", c.input_feats(),
           "] for this model, got ", x_t.shape());
  const int64_t B = x_t.size(0);
  IndexTensor t = f.read_int64("/t");
  PM_CHECK(t.shape == Shape{B}, in, ": t must be [", B, "] (one timestep per row of x_t), got ", t.shape);
  const int64_t steps = c.extra.value("diffusion_steps", int64_t{1000});
  for (int64_t v : t.values)
    PM_CHECK(v >= 0 && v < steps, in, ": timestep ", v, " is outside [0, ", steps, ")");
  Tensor text;
  if (c.cond_mode == "text") {
    text = f.read_tensor("/text_embedding");
    PM_CHECK(text.shape() == (Shape{B, c.clip_dim}), in, ": text_embedding must be [", B, ", ", c.clip_dim, "], got ",
             text.shape());
  }
  std::vector<uint8_t> uncond;
  if (f.exists("/uncond")) {
    h5::ByteArray u = f.read_uint8("/uncond");
    PM_CHECK(u.shape == Shape{B}, in, ": uncond must be [", B, "], got ", u.shape);
    uncond = u.values;
  }
  f.close();

  Tensor x0;
  {
    NoGradGuard no_grad;
    x0 = model->forward(x_t, t, text, uncond);
  }
  // Written beside the target and renamed, so a failure never leaves a half-written OUT.h5.
  const std::string tmp = out + ".tmp";
  {
    h5::File o = h5::File::create(tmp);
    o.write("/x0", x0);
    o.close();
  }
  std::filesystem::rename(tmp, out);
}

}  // namespace pm::infer
