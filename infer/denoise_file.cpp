// See denoise_file.h.
#include "infer/denoise_file.h"

#include <filesystem>

#include "nn/commdm.h"
#include "nn/mdm.h"
#include "tensor/autograd.h"
#include "tensor/hdf5.h"

namespace pm::infer {

void denoise_file(const std::string& checkpoint, const std::string& in, const std::string& out,
                  const std::string& clip) {
  const nn::Checkpoint ck = nn::load_checkpoint(checkpoint);
  const bool com = nn::ComMdmConfig::is_commdm(ck.config);
  std::unique_ptr<nn::Mdm> model;
  nn::ComMdm* commdm = nullptr;
  if (com) {
    auto m = nn::commdm_from_checkpoint(ck, checkpoint);
    commdm = m.get();
    model = std::move(m);
  } else {
    model = nn::mdm_from_checkpoint(ck, checkpoint);
  }
  model->eval();
  nn::attach_clip(*model, clip);
  const nn::MdmConfig& c = model->config;

  h5::File f = h5::File::open(in);
  Tensor x_t = f.read_tensor("/x_t");
  const char* layout = com ? "[B, 1+T, " : "[B, T, ";
  PM_CHECK(x_t.ndim() == 3 && x_t.size(2) == c.input_feats() && (!com || x_t.size(1) >= 2), in, ": x_t must be ",
           layout, c.input_feats(), "] for this model", com ? " (ComMDM: the canon frame first)" : "", ", got ",
           x_t.shape());
  Tensor other;
  if (com) {
    PM_CHECK(f.exists("/other_x_t"), in, ": a ComMDM checkpoint needs other_x_t [B, 1+T, ", c.input_feats(),
             "] (the other person's x_t) beside x_t");
    other = f.read_tensor("/other_x_t");
    PM_CHECK(other.shape() == x_t.shape(), in, ": other_x_t must have x_t's shape ", x_t.shape(), ", got ",
             other.shape());
  }
  const int64_t B = x_t.size(0);
  IndexTensor t = f.read_int64("/t");
  PM_CHECK(t.shape == Shape{B}, in, ": t must be [", B, "] (one timestep per row of x_t), got ", t.shape);
  const int64_t steps = c.extra.value("diffusion_steps", int64_t{1000});
  for (int64_t v : t.values)
    PM_CHECK(v >= 0 && v < steps, in, ": timestep ", v, " is outside [0, ", steps, ")");
  Tensor text, words;
  if (c.cond_mode == "text") {
    if (!f.exists("/text_embedding") && f.has_attr("/", "texts")) {
      const auto texts = f.get_attr<std::vector<std::string>>("/", "texts");
      PM_CHECK(static_cast<int64_t>(texts.size()) == B, in, ": expected ", B, " texts (one per row of x_t), got ",
               texts.size());
      NoGradGuard no_grad;
      text = model->encode_text(texts);
      if (com) words = commdm->bag_of_words(texts);  // a block with block_words reads the words too
    } else {
      PM_CHECK(f.exists("/text_embedding"), in, ": a text model needs text_embedding [", B, ", ", c.clip_dim,
               "] or a `texts` attribute");
      text = f.read_tensor("/text_embedding");
    }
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
    x0 = com ? commdm->forward_persons({x_t, other}, t, text, uncond, {0}, {}, words)[0]
             : model->forward(x_t, t, text, uncond);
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
