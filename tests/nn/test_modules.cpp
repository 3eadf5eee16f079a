// The generic battery every module passes: train and eval forward, no_grad equals the taped path,
// save/load round trip through a checkpoint file, and a gradient check of every parameter and
// input on a tiny configuration. Plus module-tree behaviour: names, freezing, counting.
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <unistd.h>

#include "nn/checkpoint.h"
#include "nn/layers.h"
#include "nn/mdm.h"
#include "support/gradcheck.h"
#include "tensor/ops.h"

namespace pm {
namespace {

using testing::gradcheck;
using testing::GradcheckOptions;

struct Subject {
  std::string name;
  std::function<std::unique_ptr<nn::Module>(Generator&)> make;
  // Runs the module on fixed inputs; `inputs` are the float inputs (gradchecked too).
  std::function<Tensor(nn::Module&, const std::vector<Tensor>&)> run;
  std::vector<Shape> input_shapes;
  bool has_dropout = true;
};

std::vector<Subject> subjects() {
  std::vector<Subject> s;
  s.push_back({"Linear", [](Generator& g) { return std::make_unique<nn::Linear>(5, 3, g); },
               [](nn::Module& m, const std::vector<Tensor>& in) { return static_cast<nn::Linear&>(m).forward(in[0]); },
               {Shape{2, 5}}, false});
  s.push_back({"LayerNorm", [](Generator&) { return std::make_unique<nn::LayerNorm>(7); },
               [](nn::Module& m, const std::vector<Tensor>& in) { return static_cast<nn::LayerNorm&>(m).forward(in[0]); },
               {Shape{3, 7}}, false});
  s.push_back({"Embedding", [](Generator& g) { return std::make_unique<nn::Embedding>(6, 4, g); },
               [](nn::Module& m, const std::vector<Tensor>& in) {
                 return mul(static_cast<nn::Embedding&>(m).forward(IndexTensor(Shape{2, 2}, {0, 5, 5, 2})), in[0]);
               },
               {Shape{2, 2, 4}}, false});
  s.push_back({"MultiheadAttention", [](Generator& g) { return std::make_unique<nn::MultiheadAttention>(8, 2, 0.2f, g); },
               [](nn::Module& m, const std::vector<Tensor>& in) {
                 return static_cast<nn::MultiheadAttention&>(m).forward(in[0]);
               },
               {Shape{2, 3, 8}}});
  s.push_back({"TransformerEncoderLayer",
               [](Generator& g) {
                 nn::EncoderLayerOptions o;
                 o.d = 8, o.heads = 2, o.ff = 12, o.dropout = 0.2f;
                 return std::make_unique<nn::TransformerEncoderLayer>(o, g);
               },
               [](nn::Module& m, const std::vector<Tensor>& in) {
                 return static_cast<nn::TransformerEncoderLayer&>(m).forward(in[0]);
               },
               {Shape{2, 3, 8}}});
  s.push_back({"Mdm",
               [](Generator& g) {
                 nn::MdmConfig c;
                 c.latent_dim = 8, c.layers = 2, c.heads = 2, c.ff_size = 12, c.njoints = 5, c.clip_dim = 6;
                 return std::make_unique<nn::Mdm>(c, g);
               },
               [](nn::Module& m, const std::vector<Tensor>& in) {
                 return static_cast<nn::Mdm&>(m).forward(in[0], IndexTensor(Shape{2}, {3, 40}), in[1], {0, 1});
               },
               {Shape{2, 4, 5}, Shape{2, 6}}});
  return s;
}

std::vector<Tensor> make_inputs(const Subject& s, uint64_t seed) {
  std::vector<Tensor> in;
  for (const Shape& sh : s.input_shapes) in.push_back(testing::rand_input(sh, seed++));
  return in;
}

class Battery : public ::testing::TestWithParam<int> {
 protected:
  Subject subject() const { return subjects()[GetParam()]; }
};

TEST_P(Battery, TrainAndEvalForward) {
  const Subject s = subject();
  Generator init(1), drop(2);
  auto m = s.make(init);
  m->set_generator(&drop);
  auto in = make_inputs(s, 10);
  m->eval();
  const std::vector<float> e1 = s.run(*m, in).to_vector(), e2 = s.run(*m, in).to_vector();
  EXPECT_EQ(e1, e2) << s.name << ": eval mode must be deterministic";
  m->train();
  drop.set_state(7, 0);
  const std::vector<float> t1 = s.run(*m, in).to_vector();
  drop.set_state(7, 0);
  const std::vector<float> t2 = s.run(*m, in).to_vector();
  EXPECT_EQ(t1, t2) << s.name << ": the same generator state must give the same training forward";
  if (s.has_dropout) {
    EXPECT_NE(t1, e1) << s.name << ": dropout should change the training forward";
  } else {
    EXPECT_EQ(t1, e1) << s.name;
  }
  m->set_generator(nullptr);
  if (s.has_dropout) {
    EXPECT_THROW(s.run(*m, in), Error) << s.name << ": training without a generator";
  }
}

TEST_P(Battery, NoGradEqualsTapedPath) {
  const Subject s = subject();
  Generator init(1);
  auto m = s.make(init);
  m->eval();
  auto in = make_inputs(s, 20);
  Tensor taped = s.run(*m, in);
  EXPECT_TRUE(taped.requires_grad());
  Tensor untaped;
  {
    NoGradGuard no_grad;
    untaped = s.run(*m, in);
  }
  EXPECT_FALSE(untaped.requires_grad());
  EXPECT_EQ(untaped.grad_fn(), nullptr);
  EXPECT_EQ(taped.to_vector(), untaped.to_vector()) << s.name;
}

TEST_P(Battery, SaveLoadRoundTrip) {
  const Subject s = subject();
  const auto dir = std::filesystem::temp_directory_path() / ("pm_battery_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / (s.name + ".h5")).string();
  Generator init_a(1), init_b(2);
  auto a = s.make(init_a), b = s.make(init_b);
  a->eval();
  b->eval();
  auto in = make_inputs(s, 30);
  nn::Checkpoint ck;
  ck.state_dict = a->state_dict();
  nn::save_checkpoint(path, ck);
  {
    NoGradGuard no_grad;  // scramble b, so that the load has something to restore
    Generator scramble(5);
    for (auto& [name, p] : b->named_parameters()) p.copy_(Tensor::randn(p.shape(), scramble));
  }
  EXPECT_NE(s.run(*a, in).to_vector(), s.run(*b, in).to_vector()) << s.name;
  b->load_state_dict(nn::load_checkpoint(path).state_dict);
  EXPECT_EQ(s.run(*a, in).to_vector(), s.run(*b, in).to_vector()) << s.name;
  std::filesystem::remove_all(dir);
}

TEST_P(Battery, GradcheckTinyConfiguration) {
  const Subject s = subject();
  Generator init(1);
  auto m = s.make(init);
  m->eval();
  std::vector<Tensor> all = make_inputs(s, 40);
  const size_t n_inputs = all.size();
  for (auto& [name, p] : m->named_parameters()) all.push_back(p);  // perturbed in place by gradcheck
  GradcheckOptions opt;
  opt.atol = 2e-3;  // chains of up to ~20 float32 ops: rounding in the difference quotient grows with depth
  opt.rtol = 2e-2;
  EXPECT_TRUE(gradcheck(
      [&](const std::vector<Tensor>& in) {
        return s.run(*m, std::vector<Tensor>(in.begin(), in.begin() + static_cast<long>(n_inputs)));
      },
      all, opt))
      << s.name;
}

INSTANTIATE_TEST_SUITE_P(Modules, Battery, ::testing::Range(0, 6), [](const auto& info) {
  return subjects()[info.param].name;
});

TEST(ModuleTree, MdmStateDictNamesMatchPyTorch) {
  Generator init(1);
  nn::MdmConfig c;  // the full-size HumanML3D model
  nn::Mdm m(c, init);
  std::map<std::string, Shape> sd;
  for (const auto& [k, t] : m.state_dict()) sd[k] = t.shape();
  EXPECT_EQ(sd.at("sequence_pos_encoder.pe"), (Shape{5000, 1, 512}));
  EXPECT_EQ(sd.at("embed_timestep.sequence_pos_encoder.pe"), (Shape{5000, 1, 512}));
  EXPECT_EQ(sd.at("embed_timestep.time_embed.0.weight"), (Shape{512, 512}));
  EXPECT_EQ(sd.at("embed_timestep.time_embed.2.bias"), (Shape{512}));
  EXPECT_EQ(sd.at("input_process.poseEmbedding.weight"), (Shape{512, 263}));
  EXPECT_EQ(sd.at("output_process.poseFinal.weight"), (Shape{263, 512}));
  EXPECT_EQ(sd.at("embed_text.weight"), (Shape{512, 512}));
  EXPECT_EQ(sd.at("seqTransEncoder.layers.7.self_attn.in_proj_weight"), (Shape{1536, 512}));
  EXPECT_EQ(sd.at("seqTransEncoder.layers.7.self_attn.out_proj.weight"), (Shape{512, 512}));
  EXPECT_EQ(sd.at("seqTransEncoder.layers.0.linear1.weight"), (Shape{1024, 512}));
  EXPECT_EQ(sd.at("seqTransEncoder.layers.0.norm2.bias"), (Shape{512}));
  EXPECT_EQ(sd.size(), 2u + 4 + 2 + 2 + 2 + 8u * 12);
  // Spec §1.1: 17,880,327 parameters without CLIP (the pe buffers are not parameters).
  EXPECT_EQ(m.num_parameters(), 17880327);
}

TEST(ModuleTree, FreezeByPrefix) {
  Generator init(1);
  nn::MdmConfig c;
  c.latent_dim = 8, c.layers = 3, c.heads = 2, c.ff_size = 12, c.njoints = 5, c.clip_dim = 6;
  nn::Mdm m(c, init);
  m.eval();
  const int64_t total = m.num_parameters();
  EXPECT_EQ(m.set_trainable("", false), static_cast<int>(m.named_parameters().size()));
  EXPECT_EQ(m.num_parameters(true), 0);
  EXPECT_EQ(m.set_trainable("seqTransEncoder.layers.2.", true), 12);
  EXPECT_GT(m.num_parameters(true), 0);
  EXPECT_LT(m.num_parameters(true), total);
  // A backward through the frozen rest reaches only layer 2's parameters.
  Tensor y = m.forward(testing::rand_input(Shape{1, 4, 5}, 1, false), IndexTensor(Shape{1}, {5}),
                       testing::rand_input(Shape{1, 6}, 2, false));
  sum(y).backward();
  for (const auto& [k, p] : m.named_parameters())
    EXPECT_EQ(p.grad().defined(), k.rfind("seqTransEncoder.layers.2.", 0) == 0) << k;
}

TEST(ModuleTree, StrictLoadListsEveryProblem) {
  Generator init(1);
  nn::Linear a(3, 2, init);
  nn::NamedTensors bad = {{"weight", Tensor::zeros(Shape{2, 4})}, {"extra", Tensor::zeros(Shape{1})}};
  try {
    a.load_state_dict(bad);
    FAIL();
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("bias"), std::string::npos) << msg;    // missing
    EXPECT_NE(msg.find("extra"), std::string::npos) << msg;   // unexpected
    EXPECT_NE(msg.find("[2, 4]"), std::string::npos) << msg;  // shape mismatch, got
    EXPECT_NE(msg.find("[2, 3]"), std::string::npos) << msg;  // expected
  }
}

}  // namespace
}  // namespace pm
