// The built-in text encoder: word splitting, vocabulary, unknown words reported by name, padding
// independence, gradients, and its place in an MDM checkpoint.
#include <gtest/gtest.h>

#include <filesystem>
#include <unistd.h>

#include "nn/mdm.h"
#include "nn/text_encoder.h"
#include "support/gradcheck.h"
#include "tensor/ops.h"

namespace pm {
namespace {

nn::BuiltinTextOptions small() {
  nn::BuiltinTextOptions o;
  o.vocab = nn::build_vocab({"a person walks forward", "someone waves with the left hand", "A person runs!"});
  o.width = 16, o.heads = 2, o.ff = 24, o.max_words = 8, o.output_dim = 6;
  return o;
}

TEST(TextEncoder, TokenizeAndVocab) {
  EXPECT_EQ(nn::tokenize_words("A person walks, then RUNS-fast!"),
            (std::vector<std::string>{"a", "person", "walks", "then", "runs", "fast"}));
  EXPECT_TRUE(nn::tokenize_words("  ...  ").empty());
  const auto v = small().vocab;
  EXPECT_TRUE(std::is_sorted(v.begin(), v.end()));
  EXPECT_EQ(v.size(), 11u);  // a person walks forward someone waves with the left hand runs
}

TEST(TextEncoder, UnknownWordsAreReportedByName) {
  Generator init(1);
  nn::BuiltinTextEncoder enc(small(), init);
  enc.eval();
  std::vector<std::string> unknown;
  Tensor e = enc.encode({"a person moonwalks", "someone juggles and moonwalks", ""}, &unknown);
  EXPECT_EQ(e.shape(), (Shape{3, 6}));
  EXPECT_EQ(unknown, (std::vector<std::string>{"moonwalks", "juggles", "and"}));
  std::vector<int64_t> len;
  IndexTensor ids = enc.ids({"a person walks", ""}, len, nullptr);
  EXPECT_EQ(len, (std::vector<int64_t>{3, 1}));
  EXPECT_EQ(ids.values[3], 0);  // padding after the words
  EXPECT_EQ(ids.values[8], 1);  // an empty caption is one <unk>
}

TEST(TextEncoder, PaddingAndBatchmatesDoNotChangeAnEmbedding) {
  Generator init(1);
  nn::BuiltinTextEncoder enc(small(), init);
  enc.eval();
  Tensor alone = enc.encode({"a person walks"});
  Tensor batch = enc.encode({"someone waves with the left hand", "a person walks"});
  for (int64_t i = 0; i < 6; ++i) EXPECT_NEAR(alone.data()[i], batch.data()[6 + i], 1e-6);
  Tensor other = enc.encode({"a person runs"});
  EXPECT_GT(std::abs(other.data()[0] - alone.data()[0]) + std::abs(other.data()[1] - alone.data()[1]), 1e-4);
}

TEST(TextEncoder, GradcheckThroughEveryParameter) {
  Generator init(1);
  nn::BuiltinTextEncoder enc(small(), init);
  enc.eval();
  std::vector<Tensor> params;
  for (auto& [k, p] : enc.named_parameters()) params.push_back(p);
  testing::GradcheckOptions o;
  o.atol = 2e-3;  // a pre-norm layer, a LayerNorm and a projection deep: see test_modules.cpp
  o.rtol = 2e-2;
  EXPECT_TRUE(testing::gradcheck([&](const std::vector<Tensor>&) { return enc.encode({"a person walks forward", "the left hand"}); },
                                 params, o));
}

TEST(TextEncoder, LivesInTheMdmCheckpoint) {
  nn::MdmConfig c;
  c.latent_dim = 16, c.layers = 1, c.heads = 2, c.ff_size = 24, c.njoints = 7, c.clip_dim = 6;
  c.text_encoder = small().to_json();
  Generator init(1);
  nn::Mdm m(c, init);
  m.eval();
  bool found = false;
  for (const auto& [k, t] : m.state_dict()) found |= k == "text_encoder.token_embedding.weight";
  EXPECT_TRUE(found);
  const auto dir = std::filesystem::temp_directory_path() / ("pm_text_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  nn::save_mdm((dir / "m.h5").string(), m);
  auto back = nn::load_mdm((dir / "m.h5").string());
  back->eval();
  EXPECT_EQ(back->encode_text({"a person walks"}).to_vector(), m.encode_text({"a person walks"}).to_vector());
  std::filesystem::remove_all(dir);
  // A CLIP model has no built-in encoder.
  nn::MdmConfig clip = c;
  clip.text_encoder = nullptr;
  clip.clip_dim = 6;
  nn::Mdm cm(clip, init);
  EXPECT_THROW(cm.encode_text({"x"}), Error);
  // The encoder's width must match clip_dim.
  c.clip_dim = 7;
  EXPECT_THROW(nn::MdmConfig::from_json(c.to_json()), Error);
}

}  // namespace
}  // namespace pm
