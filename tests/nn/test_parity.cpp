// PyTorch parity: every layer and the MDM denoiser against fixtures written by PyTorch's own
// modules (tests/parity/make_fixtures.py; committed, so CI needs no torch). For each case the
// test loads PyTorch's parameters, runs the forward in eval mode, and compares the output and
// the gradients of sum(output * R) for every parameter and input.
//
// Tolerances, normwise (max |ours - theirs| / max |theirs|): forward 1e-5 and gradients 1e-4.
// Both sides compute in float32 with different summation orders (blocked GEMM versus MKL/oneDNN),
// which leaves differences of a few float32 ulps times sqrt(K) on sums of K terms (K <= 263 here);
// gradients chain two or three such products, hence the looser bound.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <string>

#include "nn/commdm.h"
#include "nn/layers.h"
#include "nn/mdm.h"
#include "support/tensor_error.h"
#include "tensor/hdf5.h"
#include "tensor/kernels/gemm_bf16.h"
#include "tensor/ops.h"

namespace pm {
namespace {

constexpr int64_t kFormatVersion = 1;
constexpr double kForwardTol = 1e-5, kGradTol = 1e-4;

const std::string& fixture_path() {
  static const std::string p = std::string(PM_SOURCE_DIR) + "/tests/parity/fixtures.h5";
  return p;
}

using testing::normwise_error;

class Case {
 public:
  Case(const h5::File& f, const std::string& name) : f_(f), name_(name) {
    config = nlohmann::json::parse(f.get_attr<std::string>("/" + name, "config"));
  }
  nn::NamedTensors params() const {
    nn::NamedTensors out;
    for (const auto& key : f_.list("/" + name_ + "/params")) out.emplace_back(key, f_.read_tensor(path("params/" + key)));
    return out;
  }
  Tensor input(const std::string& k, bool trainable = false) const {
    Tensor t = f_.read_tensor(path("inputs/" + k));
    return trainable ? t.set_requires_grad(true) : t;
  }
  // A uint8 mask input as a float tensor (nonzero = masked).
  Tensor mask_input(const std::string& k) const {
    h5::ByteArray b = f_.read_uint8(path("inputs/" + k));
    Tensor t = Tensor::empty(b.shape);
    for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = static_cast<float>(b.values[i]);
    return t;
  }
  bool has_input(const std::string& k) const { return f_.exists(path("inputs/" + k)); }
  Tensor output() const { return f_.read_tensor(path("outputs/y")); }
  Tensor cotangent() const { return f_.read_tensor(path("cotangent")); }
  Tensor grad(const std::string& k) const { return f_.read_tensor(path("grads/" + k)); }
  std::vector<std::string> grad_names() const { return f_.list("/" + name_ + "/grads"); }
  std::string path(const std::string& rel) const { return "/" + name_ + "/" + rel; }

  // Runs forward through `fwd`, compares the output, backpropagates R, and compares every
  // recorded gradient of the module's parameters and of the named inputs.
  void check(nn::Module& m, const std::function<Tensor()>& fwd, const std::map<std::string, Tensor>& inputs) const {
    m.load_state_dict(params(), nn::Mdm::regenerable_keys());
    m.eval();
    Tensor y = fwd();
    EXPECT_LT(normwise_error(y, output()), kForwardTol) << name_ << " forward";
    y.backward(cotangent());
    std::map<std::string, Tensor> ours;
    for (const auto& [k, p] : m.named_parameters()) ours[k] = p.grad();
    for (const auto& [k, t] : inputs) ours[k] = t.grad();
    int checked = 0;
    for (const auto& k : grad_names()) {
      ASSERT_TRUE(ours.count(k) && ours[k].defined()) << name_ << ": no gradient for " << k;
      EXPECT_LT(normwise_error(ours[k], grad(k)), kGradTol) << name_ << " gradient of " << k;
      ++checked;
    }
    EXPECT_GT(checked, 0);
  }

  nlohmann::json config;

 private:
  const h5::File& f_;
  std::string name_;
};

class Parity : public ::testing::Test {
 protected:
  void SetUp() override { file_ = std::make_unique<h5::File>(h5::File::open(fixture_path())); }
  const h5::File& file() const { return *file_; }
  std::unique_ptr<h5::File> file_;
  Generator init_{99};
};

TEST_F(Parity, FormatVersion) { EXPECT_EQ(file().get_attr<int64_t>("/", "format_version"), kFormatVersion); }

TEST_F(Parity, Linear) {
  Case c(file(), "linear");
  nn::Linear m(c.config["in"], c.config["out"], init_);
  Tensor x = c.input("x", true);
  c.check(m, [&] { return m.forward(x); }, {{"x", x}});
}

TEST_F(Parity, LayerNorm) {
  Case c(file(), "layer_norm");
  nn::LayerNorm m(c.config["d"], c.config["eps"].get<float>());
  Tensor x = c.input("x", true);
  c.check(m, [&] { return m.forward(x); }, {{"x", x}});
}

TEST_F(Parity, MultiheadAttention) {
  for (const char* name : {"mha", "mha_masked"}) {
    Case c(file(), name);
    nn::MultiheadAttention m(c.config["d"], c.config["heads"], c.config["dropout"], init_);
    Tensor x = c.input("x", true);
    Tensor kpm = c.has_input("key_padding_mask") ? c.mask_input("key_padding_mask") : Tensor();
    Tensor am = c.has_input("attn_mask") ? c.input("attn_mask") : Tensor();
    c.check(m, [&] { return m.forward(x, am, kpm); }, {{"x", x}});
  }
}

TEST_F(Parity, TransformerEncoderLayer) {
  for (const char* name : {"encoder_layer", "encoder_layer_masked", "encoder_layer_prenorm_relu"}) {
    Case c(file(), name);
    nn::EncoderLayerOptions o;
    o.d = c.config["d"];
    o.heads = c.config["heads"];
    o.ff = c.config["ff"];
    o.dropout = c.config["dropout"];
    o.activation = nn::parse_activation(c.config["activation"]);
    o.norm_first = c.config["norm_first"];
    nn::TransformerEncoderLayer m(o, init_);
    Tensor x = c.input("x", true);
    Tensor kpm = c.has_input("key_padding_mask") ? c.mask_input("key_padding_mask") : Tensor();
    Tensor am = c.has_input("attn_mask") ? c.input("attn_mask") : Tensor();
    c.check(m, [&] { return m.forward(x, am, kpm); }, {{"x", x}});
  }
}

// The MDM fixture's forward and every gradient (also run inside a bf16 scope below).
void check_mdm(const h5::File& f, Generator& init) {
  Case c(f, "mdm");
  nn::Mdm m(nn::MdmConfig::from_json(c.config), init);
  Tensor x = c.input("x_t", true);
  IndexTensor t = f.read_int64(c.path("inputs/t"));
  Tensor text = c.input("text_embedding", true);
  h5::ByteArray u = f.read_uint8(c.path("inputs/uncond"));
  c.check(m, [&] { return m.forward(x, t, text, u.values); }, {{"x_t", x}, {"text_embedding", text}});
}

TEST_F(Parity, Mdm) { check_mdm(file(), init_); }

// DoubleTake's BABEL model (trans_emb): the frames' flags through emb_trans_or_not, appended to the features.
TEST_F(Parity, MdmWithTransitionEmbedding) {
  Case c(file(), "mdm_trans_emb");
  const nn::MdmConfig cfg = nn::MdmConfig::from_json(c.config);
  ASSERT_TRUE(cfg.trans_emb);
  nn::Mdm m(cfg, init_);
  Tensor x = c.input("x_t", true);
  IndexTensor t = file().read_int64(c.path("inputs/t"));
  Tensor text = c.input("text_embedding", true);
  h5::ByteArray u = file().read_uint8(c.path("inputs/uncond"));
  const Tensor flags = c.mask_input("transition");
  c.check(m, [&] { return m.forward(x, t, text, u.values, {}, flags); }, {{"x_t", x}, {"text_embedding", text}});
  // The flags matter: all 0 gives another output.
  const Tensor zero = m.forward(x, t, text, u.values, {}, Tensor::zeros(flags.shape()));
  EXPECT_GT(normwise_error(zero, c.output()), 1e-3);
}

// The bf16 inference path's gate (step 8): x0 within 1e-2 (normwise, max-relative as the fp32
// checks) of PyTorch's fp32 output on the MDM and ComMDM fixtures, under a bf16 PrecisionScope with
// autograd off. bf16 operands carry 2⁻⁸ relative rounding, so several layers of it land near 1e-3;
// the test also requires the error to be above fp32's 1e-5, so the bf16 kernel really ran.
class ParityBf16 : public Parity {
 protected:
  void SetUp() override {
    if (!kernels::bf16_supported()) GTEST_SKIP() << "no AVX512-BF16 on this CPU";
    Parity::SetUp();
    set_inference_precision(Precision::kBf16);
  }
  void TearDown() override { set_inference_precision(Precision::kFp32); }
};

// A bf16 case's setup: fixture `name`'s Model with PyTorch's parameters, in eval mode, and the
// fixture's timesteps and uncond flags.
template <class Model, class Config>
struct EvalCase {
  EvalCase(const h5::File& f, const std::string& name, Generator& init)
      : c(f, name), m(Config::from_json(c.config), init) {
    m.load_state_dict(c.params(), nn::Mdm::regenerable_keys());
    m.eval();
    t = f.read_int64(c.path("inputs/t"));
    u = f.read_uint8(c.path("inputs/uncond")).values;
  }
  Case c;
  Model m;
  IndexTensor t;
  std::vector<uint8_t> u;
};

TEST_F(ParityBf16, MdmX0WithinOnePercentOfFp32) {
  EvalCase<nn::Mdm, nn::MdmConfig> e(file(), "mdm", init_);
  auto& [c, m, t, u] = e;
  NoGradGuard no_grad;
  const Tensor fp32 = m.forward(c.input("x_t"), t, c.input("text_embedding"), u);
  EXPECT_LT(normwise_error(fp32, c.output()), kForwardTol) << "outside a scope linear() stays fp32";
  const PrecisionScope bf16;
  const Tensor y = m.forward(c.input("x_t"), t, c.input("text_embedding"), u);
  const double err = normwise_error(y, c.output());
  EXPECT_LT(err, 1e-2);
  EXPECT_GT(err, 1e-5);
  EXPECT_EQ(m.forward(c.input("x_t"), t, c.input("text_embedding"), u).to_vector(), y.to_vector())
      << "the packed weights are reused bit for bit";
}

TEST_F(ParityBf16, ComMdmX0WithinOnePercentOfFp32) {
  for (const char* name : {"commdm", "commdm_other_cond"}) {
    EvalCase<nn::ComMdm, nn::ComMdmConfig> e(file(), name, init_);
    auto& [c, m, t, u] = e;
    NoGradGuard no_grad;
    const PrecisionScope bf16;
    const Tensor y =
        concat(m.forward_persons({c.input("x_t"), c.input("other_x_t")}, t, c.input("text_embedding"), u), 0);
    const double err = normwise_error(y, c.output());
    EXPECT_LT(err, 1e-2) << name;
    EXPECT_GT(err, 1e-5) << name;
  }
}

TEST_F(ParityBf16, AutogradForwardsStayExactInsideTheScope) {
  // Training (and spatial guidance's graph) never runs on bf16: a forward that records a graph is
  // fp32, to the fp32 tolerances.
  const PrecisionScope bf16;
  check_mdm(file(), init_);
}

// ComMDM: both persons' x0 stacked along the batch (person 0 first), gradients for the block and
// the inputs only; the frozen prior gets none (PyTorch stores none, and we check ours are absent).
TEST_F(Parity, ComMdm) {
  for (const char* name : {"commdm", "commdm_other_cond"}) {
    Case c(file(), name);
    nn::ComMdm m(nn::ComMdmConfig::from_json(c.config), init_);
    Tensor x = c.input("x_t", true), other = c.input("other_x_t", true);
    IndexTensor t = file().read_int64(c.path("inputs/t"));
    Tensor text = c.input("text_embedding", true);
    h5::ByteArray u = file().read_uint8(c.path("inputs/uncond"));
    c.check(m, [&] { return concat(m.forward_persons({x, other}, t, text, u.values), 0); },
            {{"x_t", x}, {"other_x_t", other}, {"text_embedding", text}});
    for (const auto& [k, p] : m.named_parameters()) {
      if (k.rfind("multi_person.", 0) != 0) {
        EXPECT_FALSE(p.grad().defined()) << name << ": frozen " << k << " got a gradient";
      }
    }
  }
}

TEST_F(Parity, PositionalTableFollowsPyTorchFloat32Recipe) {
  Tensor theirs = file().read_tensor("/mdm/pe_head");  // (256, 1, 64)
  Tensor ours = nn::PositionalEncoding::make_table(5000, 64).narrow(0, 0, 256);
  // Same float32 recipe; sin/cos of float32 arguments from two libms may differ by an ulp.
  EXPECT_LT(normwise_error(ours, theirs), 1e-6);
}

}  // namespace
}  // namespace pm
