// MDM behaviour beyond parity: condition masking (per row, and cond_mask_prob in training), the
// optional key-padding mask over padded frames, config validation, and checkpoint round trips.
#include <gtest/gtest.h>

#include <filesystem>
#include <unistd.h>

#include "nn/mdm.h"
#include "support/expect.h"
#include "support/gradcheck.h"
#include "tensor/ops.h"

namespace pm {
namespace {

nn::MdmConfig tiny() {
  nn::MdmConfig c;
  c.latent_dim = 16, c.layers = 2, c.heads = 2, c.ff_size = 24, c.njoints = 7, c.clip_dim = 5;
  return c;
}

struct Inputs {
  Tensor x, text;
  IndexTensor t;
};
Inputs inputs(int64_t B, int64_t T) {
  return {testing::rand_input(Shape{B, T, 7}, 1, false), testing::rand_input(Shape{B, 5}, 2, false),
          IndexTensor(Shape{B}, std::vector<int64_t>(B, 17))};
}

TEST(Mdm, UncondRowsIgnoreTheirText) {
  Generator init(1);
  nn::Mdm m(tiny(), init);
  m.eval();
  Inputs in = inputs(2, 6);
  Tensor other_text = testing::rand_input(Shape{2, 5}, 9, false);
  const std::vector<uint8_t> uncond = {0, 1};
  Tensor a = m.forward(in.x, in.t, in.text, uncond), b = m.forward(in.x, in.t, other_text, uncond);
  const int64_t row = 6 * 7;
  EXPECT_NE(std::vector<float>(a.data(), a.data() + row), std::vector<float>(b.data(), b.data() + row));
  EXPECT_EQ(std::vector<float>(a.data() + row, a.data() + 2 * row), std::vector<float>(b.data() + row, b.data() + 2 * row));
  // The null condition is exactly time_emb + embed_text.bias: a zero text embedding gives it too.
  Tensor z = m.forward(in.x, in.t, Tensor::zeros(Shape{2, 5}), {0, 0});
  EXPECT_EQ(std::vector<float>(z.data() + row, z.data() + 2 * row), std::vector<float>(a.data() + row, a.data() + 2 * row));
}

TEST(Mdm, TrainingDropsTheConditionWithCondMaskProb) {
  nn::MdmConfig c = tiny();
  c.dropout = 0.0f;  // isolate the condition masking
  c.cond_mask_prob = 1.0f;
  Generator init(1), gen(2);
  nn::Mdm m(c, init);
  m.set_generator(&gen);
  Inputs in = inputs(3, 4);
  m.train();
  Tensor dropped = m.forward(in.x, in.t, in.text);
  m.eval();
  Tensor uncond = m.forward(in.x, in.t, in.text, {1, 1, 1});
  EXPECT_EQ(dropped.to_vector(), uncond.to_vector());
  // With p = 0.5 over many rows, about half the rows lose their condition.
  c.cond_mask_prob = 0.5f;
  nn::Mdm half(c, init);
  half.set_generator(&gen);
  const int64_t B = 400;
  Inputs many = inputs(B, 2);
  half.eval();
  Tensor kept = half.forward(many.x, many.t, many.text), none = half.forward(many.x, many.t, many.text,
                                                                              std::vector<uint8_t>(B, 1));
  half.train();
  Tensor mixed = half.forward(many.x, many.t, many.text);
  int64_t dropped_rows = 0;
  for (int64_t b = 0; b < B; ++b) {
    const bool is_none = mixed.data()[b * 14] == none.data()[b * 14];
    const bool is_kept = mixed.data()[b * 14] == kept.data()[b * 14];
    ASSERT_NE(is_none, is_kept) << b;
    dropped_rows += is_none;
  }
  EXPECT_NEAR(dropped_rows, 200, 50);  // binomial(400, 0.5): sd 10, so 5 sd
}

TEST(Mdm, KeyPaddingMaskHidesPaddedFrames) {
  nn::MdmConfig c = tiny();
  c.mask_frames = true;
  Generator init(1);
  nn::Mdm m(c, init);
  m.eval();
  Inputs in = inputs(1, 8);
  Tensor a = m.forward(in.x, in.t, in.text, {}, {5});
  Tensor x2 = in.x.clone();
  for (int64_t i = 5 * 7; i < 8 * 7; ++i) x2.data()[i] += 3.0f;  // change only the padding
  Tensor b = m.forward(x2, in.t, in.text, {}, {5});
  for (int64_t i = 0; i < 5 * 7; ++i) EXPECT_FLOAT_EQ(a.data()[i], b.data()[i]) << i;
  // Without the mask (the original's default) padded frames take part in attention.
  nn::Mdm plain(tiny(), init);
  plain.load_state_dict(m.state_dict());
  plain.eval();
  EXPECT_NE(plain.forward(in.x, in.t, in.text).data()[0], plain.forward(x2, in.t, in.text).data()[0]);
  EXPECT_THROW(m.forward(in.x, in.t, in.text), Error);  // mask_frames needs lengths
}

TEST(Mdm, ShapeErrorsSayExpectedAndGot) {
  Generator init(1);
  nn::Mdm m(tiny(), init);
  m.eval();
  Inputs in = inputs(2, 4);
  try {
    m.forward(testing::rand_input(Shape{2, 4, 6}, 1, false), in.t, in.text);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("(B, T, 7)"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("[2, 4, 6]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(m.forward(in.x, IndexTensor(Shape{3}, {1, 2, 3}), in.text), Error);
  EXPECT_THROW(m.forward(in.x, IndexTensor(Shape{2}, {1, 5000}), in.text), Error);
  EXPECT_THROW(m.forward(in.x, in.t, Tensor::zeros(Shape{2, 4})), Error);
  EXPECT_THROW(m.forward(in.x, in.t, in.text, {1}), Error);
}

// trans_emb (DoubleTake's BABEL model): the keys and shapes of §1.4, the flag's gradient path, and
// with_transition_embedding, whose copy equals its source whatever the flags until trained.
TEST(Mdm, TransitionEmbeddingAddsAFlagPerFrame) {
  Generator init(1);
  nn::Mdm plain(tiny(), init);
  plain.eval();
  EXPECT_FALSE(plain.config.to_json().contains("trans_emb"));  // absent: files without it keep their bytes
  Generator emb_init(5);
  auto m = nn::with_transition_embedding(plain, emb_init);
  m->eval();
  ASSERT_TRUE(m->config.trans_emb);
  EXPECT_EQ(m->config.to_json()["trans_emb"], true);
  EXPECT_TRUE(nn::MdmConfig::from_json(m->config.to_json()).trans_emb);
  std::map<std::string, Shape> shapes;
  for (const auto& [k, v] : m->state_dict()) shapes[k] = v.shape();
  EXPECT_EQ(shapes.at("emb_trans_or_not.weight"), (Shape{2, 4}));
  EXPECT_EQ(shapes.at("input_process.poseEmbedding.weight"), (Shape{16, 7 + 4}));
  EXPECT_EQ(shapes.size(), plain.state_dict().size() + 1);

  Inputs in = inputs(2, 6);
  Tensor flags = Tensor::zeros(Shape{2, 6});
  for (int f : {0, 1, 2}) flags.data()[f] = 1.0f;  // row 0's first 3 frames
  for (int f : {10, 11}) flags.data()[f] = 1.0f;   // row 1's last 2
  const Tensor want = plain.forward(in.x, in.t, in.text);
  EXPECT_EQ(m->forward(in.x, in.t, in.text, {}, {}, flags).to_vector(), want.to_vector());
  EXPECT_EQ(m->forward(in.x, in.t, in.text).to_vector(), want.to_vector());  // undefined flags: all 0
  // Once the new columns are non-zero, the flags change the output, and only through the flagged frames' inputs.
  for (auto& [k, p] : m->named_parameters())
    if (k == "input_process.poseEmbedding.weight")
      for (int64_t r = 0; r < 16; ++r)
        for (int64_t j = 7; j < 11; ++j) p.data()[r * 11 + j] = 0.1f * static_cast<float>((r + j) % 5 - 2);
  const Tensor a = m->forward(in.x, in.t, in.text, {}, {}, flags), z = m->forward(in.x, in.t, in.text);
  EXPECT_NE(a.to_vector(), z.to_vector());
  // The flag's gradient reaches emb_trans_or_not's rows that were used.
  m->zero_grad();
  Tensor y = m->forward(in.x, in.t, in.text, {}, {}, flags);
  sum(mul(y, y)).backward();
  Tensor g;
  for (const auto& [k, p] : m->named_parameters())
    if (k == "emb_trans_or_not.weight") g = p.grad();
  ASSERT_TRUE(g.defined());
  double row1 = 0;
  for (int j = 0; j < 4; ++j) row1 += std::abs(g.data()[4 + j]);
  EXPECT_GT(row1, 0.0);
  testing::expect_error([&] { m->forward(in.x, in.t, in.text, {}, {}, Tensor::zeros(Shape{2, 5})); },
                        {"transition flags of shape [2, 6]", "[2, 5]"});
  flags.data()[4] = 0.5f;
  testing::expect_error([&] { m->forward(in.x, in.t, in.text, {}, {}, flags); }, {"0 or 1", "0.5"});
  testing::expect_error([&] { nn::with_transition_embedding(*m, emb_init); }, {"already has a transition embedding"});
}

TEST(MdmConfig, JsonRoundTripAndValidation) {
  nn::MdmConfig c = tiny();
  c.extra = {{"diffusion_steps", 1000}, {"noise_schedule", "cosine"}};
  nn::MdmConfig back = nn::MdmConfig::from_json(c.to_json());
  EXPECT_EQ(back.to_json(), c.to_json());
  EXPECT_EQ(back.extra["noise_schedule"], "cosine");
  auto bad = [&](const char* key, nlohmann::json v, const char* needle) {
    nlohmann::json j = c.to_json();
    j[key] = v;
    try {
      nn::MdmConfig::from_json(j);
      ADD_FAILURE() << key;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  bad("latent_dim", "wide", "latent_dim");
  bad("latent_dim", 15, "multiple of heads");
  bad("arch", "gru", "gru");
  bad("activation", "swish", "swish");
  bad("dropout", 1.5, "dropout");
  EXPECT_THROW(nn::MdmConfig::from_json(nlohmann::json::array()), Error);
}

TEST(MdmCheckpoint, SaveLoadWithOptimizerAndStep) {
  const auto dir = std::filesystem::temp_directory_path() / ("pm_mdm_ckpt_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string path = (dir / "m.h5").string();
  Generator init(1);
  nn::Mdm m(tiny(), init);
  m.config.extra["diffusion_steps"] = 1000;
  nn::save_mdm(path, m, {{"embed_text.weight.exp_avg", Tensor::ones(Shape{16, 5})}}, 42);
  nn::Checkpoint ck;
  auto loaded = nn::load_mdm(path, &ck);
  EXPECT_EQ(ck.step, 42);
  EXPECT_EQ(ck.optimizer.size(), 1u);
  EXPECT_EQ(loaded->config.extra["diffusion_steps"], 1000);
  for (const auto& [k, t] : m.state_dict()) {
    auto sd = loaded->state_dict();
    auto it = std::find_if(sd.begin(), sd.end(), [&](const auto& e) { return e.first == k; });
    ASSERT_NE(it, sd.end()) << k;
    EXPECT_EQ(it->second.to_vector(), t.to_vector()) << k;
  }
  // A checkpoint of another shape is refused with the offending key named.
  nn::MdmConfig wide = tiny();
  wide.latent_dim = 32;
  nn::Mdm other(wide, init);
  nn::Checkpoint bad;
  bad.state_dict = other.state_dict();
  bad.config = tiny().to_json();
  nn::save_checkpoint(path, bad);
  try {
    nn::load_mdm(path);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("input_process.poseEmbedding.weight: expected [16, 7], got [32, 7]"),
              std::string::npos)
        << e.what();
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace pm
