// AdamW against 10 recorded torch.optim.AdamW steps, optimizer state round trip, gradient
// clipping, and the flat parameter buffer.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>

#include "nn/module.h"
#include "nn/optim.h"
#include "tensor/hdf5.h"
#include "tensor/ops.h"

namespace pm {
namespace {

class TwoParams : public nn::Module {
 public:
  TwoParams(Tensor a, Tensor b) {
    p0 = register_parameter("p0", std::move(a));
    p1 = register_parameter("p1", std::move(b));
  }
  Tensor p0, p1;
};

double normwise(const Tensor& a, const Tensor& b) {
  double e = 0, r = 1e-30;
  for (int64_t i = 0; i < a.numel(); ++i) {
    e = std::max(e, std::abs(static_cast<double>(a.data()[i]) - b.data()[i]));
    r = std::max(r, std::abs(static_cast<double>(b.data()[i])));
  }
  return e / r;
}

TEST(AdamW, MatchesTorchOverTenSteps) {
  h5::File f = h5::File::open(std::string(PM_SOURCE_DIR) + "/tests/parity/fixtures.h5");
  auto cfg = nlohmann::json::parse(f.get_attr<std::string>("/adamw", "config"));
  TwoParams m(f.read_tensor("/adamw/p0_init"), f.read_tensor("/adamw/p1_init"));
  nn::FlatParameters flat = nn::flatten_parameters(m);
  nn::AdamWOptions o;
  o.lr = cfg["lr"];
  o.beta1 = cfg["betas"][0];
  o.beta2 = cfg["betas"][1];
  o.eps = cfg["eps"];
  o.weight_decay = cfg["weight_decay"];
  nn::AdamW opt(flat, o);
  for (int s = 0; s < 10; ++s) {
    NoGradGuard no_grad;
    m.p0.grad().copy_(f.read_tensor("/adamw/grad0_" + std::to_string(s)));
    m.p1.grad().copy_(f.read_tensor("/adamw/grad1_" + std::to_string(s)));
    opt.step();
    // The same float32 operations in the same order as PyTorch's kernel: agreement to about an ulp.
    EXPECT_LT(normwise(m.p0, f.read_tensor("/adamw/p0_" + std::to_string(s))), 1e-6) << "step " << s;
    EXPECT_LT(normwise(m.p1, f.read_tensor("/adamw/p1_" + std::to_string(s))), 1e-6) << "step " << s;
  }
}

TEST(AdamW, StateRoundTripResumesExactly) {
  Generator g(3);
  auto make = [] {
    Generator init(1);
    return std::make_unique<TwoParams>(Tensor::randn(Shape{4, 3}, init), Tensor::randn(Shape{5}, init));
  };
  auto grads_at = [](int s, const Tensor& p) {
    Generator gg(100 + s);
    return Tensor::randn(p.shape(), gg);
  };
  auto run = [&](TwoParams& m, nn::FlatParameters& flat, nn::AdamW& opt, int from, int to) {
    for (int s = from; s < to; ++s) {
      NoGradGuard no_grad;
      m.p0.grad().copy_(grads_at(2 * s, m.p0));
      m.p1.grad().copy_(grads_at(2 * s + 1, m.p1));
      opt.step();
    }
  };
  auto a = make();
  nn::FlatParameters fa = nn::flatten_parameters(*a);
  nn::AdamW oa(fa, {});
  run(*a, fa, oa, 0, 20);

  auto b = make();
  nn::FlatParameters fb = nn::flatten_parameters(*b);
  nn::AdamW ob(fb, {});
  run(*b, fb, ob, 0, 10);
  nn::NamedTensors state = ob.state();
  nn::NamedTensors weights = b->state_dict();
  auto c = make();
  c->load_state_dict(weights);
  nn::FlatParameters fc = nn::flatten_parameters(*c);
  nn::AdamW oc(fc, {});
  oc.load_state(state, ob.steps());
  run(*c, fc, oc, 10, 20);
  EXPECT_EQ(a->p0.to_vector(), c->p0.to_vector());
  EXPECT_EQ(a->p1.to_vector(), c->p1.to_vector());
  nn::NamedTensors bad = state;
  bad.pop_back();
  EXPECT_THROW(oc.load_state(bad, 3), Error);
}

TEST(AdamW, FrozenParametersAreUntouched) {
  Generator init(2);
  TwoParams m(Tensor::randn(Shape{3}, init), Tensor::randn(Shape{3}, init));
  m.set_trainable("p1", false);
  nn::FlatParameters flat = nn::flatten_parameters(m);
  const std::vector<float> before = m.p1.to_vector();
  {
    NoGradGuard no_grad;
    flat.grads.fill_(1.0f);
  }
  nn::AdamW opt(flat, {});
  opt.step();
  EXPECT_EQ(m.p1.to_vector(), before);
  EXPECT_NE(m.p0.to_vector()[0], 0.0f);
  EXPECT_EQ(opt.state().size(), 2u);  // exp_avg and exp_avg_sq of p0 only
}

TEST(ClipGradNorm, ScalesToMaxNorm) {
  TwoParams m(Tensor::zeros(Shape{2}), Tensor::zeros(Shape{1}));
  nn::FlatParameters flat = nn::flatten_parameters(m);
  {
    NoGradGuard no_grad;
    m.p0.grad().copy_(Tensor::from_vector(Shape{2}, {3, 0}));
    m.p1.grad().copy_(Tensor::from_vector(Shape{1}, {4}));
  }
  EXPECT_DOUBLE_EQ(nn::clip_grad_norm(flat, 10.0), 5.0);  // below the limit: unchanged
  EXPECT_EQ(m.p0.grad().to_vector()[0], 3.0f);
  EXPECT_NEAR(nn::clip_grad_norm(flat, 1.0), 5.0, 1e-12);
  EXPECT_NEAR(m.p0.grad().to_vector()[0], 0.6f, 1e-6);
  EXPECT_NEAR(m.p1.grad().to_vector()[0], 0.8f, 1e-6);
}

TEST(FlatParameters, ParametersAndGradsShareOneBufferEach) {
  TwoParams m(Tensor::ones(Shape{5}), Tensor::full(Shape{2, 2}, 2.0f));
  nn::FlatParameters flat = nn::flatten_parameters(m);
  EXPECT_TRUE(m.p0.shares_storage(flat.values));
  EXPECT_TRUE(m.p1.shares_storage(flat.values));
  EXPECT_EQ(flat.entries[1].offset % 16, 0);  // 64-byte aligned starts
  EXPECT_EQ(m.p1.data()[3], 2.0f);
  sum(mul(m.p0, m.p0)).backward();
  EXPECT_TRUE(m.p0.grad().shares_storage(flat.grads));
  EXPECT_EQ(m.p0.grad().to_vector()[0], 2.0f);
  flat.zero_grad();
  EXPECT_EQ(m.p0.grad().to_vector()[0], 0.0f);
}

}  // namespace
}  // namespace pm
