// CLIP's text tower and the converted official checkpoints against PyTorch
// (tests/parity/make_converter_fixtures.py: small checkpoints in the original formats with random
// weights, converted by tools/convert_checkpoint.py; committed, so CI needs no torch).
// Tolerance: the forward tolerance of test_parity.cpp (1e-5 of the output's largest magnitude):
// both sides compute in fp32 from the same (fp16-stored) weights and differ only by summation order.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "infer/control.h"
#include "infer/denoise_file.h"
#include "infer/generate.h"
#include "nn/checkpoint.h"
#include "nn/clip.h"
#include "nn/commdm.h"
#include "nn/mdm.h"
#include "support/expect.h"
#include "support/temp_dir.h"
#include "support/tensor_error.h"
#include "tensor/hdf5.h"
#include "tensor/ops.h"

namespace pm {
namespace {

constexpr double kTol = 1e-5;

std::string fixture(const std::string& rel) { return std::string(PM_SOURCE_DIR) + "/tests/parity/converter/" + rel; }

using testing::normwise_error;

class ConvertedFixtures : public testing::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    expected_ = std::make_unique<h5::File>(h5::File::open(fixture("expected.h5")));
  }
  const h5::File& expected() const { return *expected_; }
  std::vector<std::string> texts(const std::string& group) const {
    return expected().get_attr<std::vector<std::string>>(group, "texts");
  }
  std::unique_ptr<h5::File> expected_;
};

TEST_F(ConvertedFixtures, ClipTokenIdsAreMdmsEncodeTextTokens) {
  const auto clip = nn::load_clip(fixture("converted/clip.h5"));
  const nn::ClipTextEncoder enc(clip, nn::clip_max_text_len("humanml"));
  const IndexTensor want = expected().read_int64("/clip/ids");
  const IndexTensor got = enc.token_ids(texts("/clip"));
  ASSERT_EQ(got.shape, want.shape);
  for (int64_t i = 0; i < got.shape[0]; ++i)
    for (int64_t j = 0; j < got.shape[1]; ++j)
      ASSERT_EQ(got.values[i * got.shape[1] + j], want.values[i * got.shape[1] + j])
          << "text " << i << " ('" << texts("/clip")[i] << "'), position " << j;
}

TEST_F(ConvertedFixtures, ClipEmbeddingMatchesPyTorch) {
  const auto clip = nn::load_clip(fixture("converted/clip.h5"));
  EXPECT_EQ(clip->model->config.width, 64);
  EXPECT_EQ(clip->model->config.heads, 4);
  EXPECT_EQ(clip->model->config.layers, 2);
  const nn::ClipTextEncoder enc(clip, 20);
  const Tensor want = expected().read_tensor("/clip/embedding");
  const Tensor got = enc.encode(texts("/clip"));
  EXPECT_LT(normwise_error(got, want), kTol);
  // The full 77-token context gives the same features: nothing after EOT reaches them.
  NoGradGuard no_grad;
  EXPECT_LT(normwise_error(clip->model->forward(enc.token_ids(texts("/clip"))), want), kTol);
  // The original's fp16 arithmetic (emulated by the generator) differs from the exact fp32 value far
  // more than we do: that gap, not ours, is what a user comparing with the original sees.
  const double fp16_gap = normwise_error(expected().read_tensor("/clip/embedding_fp16"), want);
  EXPECT_GT(fp16_gap, 20 * normwise_error(got, want));
}

TEST_F(ConvertedFixtures, ConvertedMdmWithClipTextMatchesPyTorch) {
  // End to end: captions -> CLIP -> MDM -> x0, through `priormdm denoise`'s harness.
  const std::string in = path("in.h5"), out = path("out.h5");
  {
    h5::File f = h5::File::create(in);
    f.write("/x_t", expected().read_tensor("/mdm/x_t"));
    f.write("/t", expected().read_int64("/mdm/t"));
    const h5::ByteArray u = expected().read_uint8("/mdm/uncond");
    f.write_uint8("/uncond", u.values, u.shape);
    f.set_attr("/", "texts", texts("/mdm"));
    f.close();
  }
  testing::expect_error([&] { infer::denoise_file(fixture("converted/mdm.h5"), in, out); }, {"--clip", "convert_checkpoint.py clip"});
  infer::denoise_file(fixture("converted/mdm.h5"), in, out, fixture("converted/clip.h5"));
  const Tensor x0 = h5::File::open(out).read_tensor("/x0");
  EXPECT_LT(normwise_error(x0, expected().read_tensor("/mdm/x0")), kTol);
}

TEST_F(ConvertedFixtures, ConvertedComMdmMatchesPyTorch) {
  const std::string in = path("in.h5"), out = path("out.h5");
  {
    h5::File f = h5::File::create(in);
    for (const char* k : {"x_t", "other_x_t", "text_embedding"})
      f.write(std::string("/") + k, expected().read_tensor(std::string("/commdm/") + k));
    f.write("/t", expected().read_int64("/commdm/t"));
    const h5::ByteArray u = expected().read_uint8("/commdm/uncond");
    f.write_uint8("/uncond", u.values, u.shape);
    f.close();
  }
  infer::denoise_file(fixture("converted/commdm.h5"), in, out);
  EXPECT_LT(normwise_error(h5::File::open(out).read_tensor("/x0"), expected().read_tensor("/commdm/x0")), kTol);
  const auto m = nn::load_commdm(fixture("converted/commdm.h5"));
  EXPECT_EQ(m->com_config.split, 1);
  EXPECT_EQ(m->com_config.layers, 1);
  EXPECT_EQ(m->com_config.func, "in_both_out_cur");
  EXPECT_TRUE(m->uses_clip());
}

TEST_F(ConvertedFixtures, ConvertedControlModelKeepsItsMasks) {
  const auto m = nn::load_mdm(fixture("converted/control.h5"));
  EXPECT_EQ(infer::model_masks(*m), (std::vector<std::string>{"root_horizontal", "left_wrist"}));
  EXPECT_TRUE(m->config.extra.value("filter_noise", false));  // fine-tuned with noise filtering (spec §6.2)
  EXPECT_EQ(m->config.extra.at("converted_from").at("step"), 100);
  const auto [mean, std] = infer::model_normalization(*m);  // --mean/--std stored
  EXPECT_EQ(mean.numel(), 263);
  EXPECT_GT(std.data()[0], 0.0f);
  // Its pe tables were not in the original file (as newer MDM saves): rebuilt on load, equal to the
  // table PyTorch stored in mdm.h5 on the rows a model reads (frames < 197, timesteps < 1000) within
  // 5.6e-5, spec §0's bound for float32 sin/cos below position 1000 (both use float32 products).
  const nn::Checkpoint ctl = nn::load_checkpoint(fixture("converted/control.h5")), mdm = nn::load_checkpoint(fixture("converted/mdm.h5"));
  Tensor stored;
  for (const auto& [k, t] : ctl.state_dict) EXPECT_EQ(k.find(".pe"), std::string::npos) << k;
  for (const auto& [k, t] : mdm.state_dict)
    if (k == "sequence_pos_encoder.pe") stored = t;
  ASSERT_TRUE(stored.defined());
  EXPECT_LT(normwise_error(m->sequence_pos_encoder->pe.narrow(0, 0, 1000), stored.narrow(0, 0, 1000)), 5.6e-5);
  // The original was a newer-MDM save with use_ema: its EMA weights (model_avg, the MDM's) were taken,
  // not `model` (the same plus one).
  for (const auto& [k, t] : ctl.state_dict)
    for (const auto& [k2, t2] : mdm.state_dict)
      if (k == k2) {
        EXPECT_EQ(t.to_vector(), t2.to_vector()) << k;
      }
  EXPECT_EQ(nn::load_commdm(fixture("converted/commdm.h5"))->config.extra.at("train_commdm").at("mode"), "text");
}

TEST_F(ConvertedFixtures, ClipModelsNeedTheirEncoder) {
  auto m = nn::load_mdm(fixture("converted/mdm.h5"));
  EXPECT_TRUE(m->uses_clip());
  EXPECT_FALSE(m->has_text_encoder());
  testing::expect_error([&] { m->encode_text({"a person walks"}); }, {"CLIP", "--clip CLIP.h5", "convert_checkpoint.py"});
  testing::expect_error([&] { m->attach_clip(nullptr); }, {"--clip"});
  nn::attach_clip(*m, fixture("converted/clip.h5"));
  EXPECT_TRUE(m->has_text_encoder());
  const Tensor e = m->encode_text({"a person walks"});
  EXPECT_EQ(e.shape(), (Shape{1, 512}));
  EXPECT_FALSE(e.requires_grad());  // CLIP is frozen
}

// A CLIP file with the fixture's weights and config and the given merges lines.
void write_clip(const std::string& path, const nn::Checkpoint& ck, const std::string& merges) {
  h5::File f = h5::File::create(path);
  for (const auto& [k, t] : ck.state_dict) f.write("/state_dict/" + k, t);
  f.set_attr("/", "config", ck.config.dump());
  f.write_uint8("/bpe/merges", std::vector<uint8_t>(merges.begin(), merges.end()), Shape{static_cast<int64_t>(merges.size())});
  f.close();
}

TEST_F(ConvertedFixtures, LoadClipRefusesOtherFiles) {
  testing::expect_error([&] { nn::load_clip(path("none.h5")); }, {"no file at", "convert_checkpoint.py clip"});
  testing::expect_error([&] { nn::load_clip(fixture("converted/mdm.h5")); }, {"not a CLIP file"});
  const nn::Checkpoint ck = nn::load_checkpoint(fixture("converted/clip.h5"));
  nn::save_checkpoint(path("no_bpe.h5"), ck);
  testing::expect_error([&] { nn::load_clip(path("no_bpe.h5")); }, {"no /bpe/merges"});
  // Two merges for a 634-entry embedding: 516 entries, and the message says both numbers.
  write_clip(path("few.h5"), ck, "a b\nc d");
  testing::expect_error([&] { nn::load_clip(path("few.h5")); }, {"2 BPE merges", "516 entries", "634 rows"});
  write_clip(path("bad.h5"), ck, std::string(120, 'x'));
  testing::expect_error([&] { nn::load_clip(path("bad.h5")); }, {"1 BPE merges"});
  nn::Checkpoint wide = ck;
  wide.config["heads"] = 3;
  nn::save_checkpoint(path("heads.h5"), wide);
  testing::expect_error([&] { nn::load_clip(path("heads.h5")); }, {"width 64 is not divisible by 3 heads"});
}

}  // namespace
}  // namespace pm
