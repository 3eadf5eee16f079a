// `priormdm denoise`, the parity harness: a checkpoint built from the PyTorch MDM fixture, run
// from files through the library call and through the executable, must reproduce PyTorch's x0.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <unistd.h>

#include "infer/denoise_file.h"
#include "tensor/kernels/gemm_bf16.h"
#include "nn/mdm.h"
#include "support/temp_dir.h"
#include "tensor/hdf5.h"

namespace pm {
namespace {

namespace fs = std::filesystem;

class DenoiseFile : public testing::TempDirTest {
 protected:
  void SetUp() override {
    h5::File fx = h5::File::open(std::string(PM_SOURCE_DIR) + "/tests/parity/fixtures.h5");
    nn::Checkpoint ck;
    ck.config = nlohmann::json::parse(fx.get_attr<std::string>("/mdm", "config"));
    for (const auto& k : fx.list("/mdm/params")) ck.state_dict.emplace_back(k, fx.read_tensor("/mdm/params/" + k));
    ckpt_ = path("model.h5");
    nn::save_checkpoint(ckpt_, ck);
    want_ = fx.read_tensor("/mdm/outputs/y");
    h5::File in = h5::File::create(path("in.h5"));
    in.write("/x_t", fx.read_tensor("/mdm/inputs/x_t"));
    in.write("/t", fx.read_int64("/mdm/inputs/t"));
    in.write("/text_embedding", fx.read_tensor("/mdm/inputs/text_embedding"));
    h5::ByteArray u = fx.read_uint8("/mdm/inputs/uncond");
    in.write_uint8("/uncond", u.values, u.shape);
    in.close();
  }
  static double normwise(const Tensor& a, const Tensor& b) {
    double e = 0, r = 1e-30;
    for (int64_t i = 0; i < a.numel(); ++i) {
      e = std::max(e, std::abs(static_cast<double>(a.data()[i]) - b.data()[i]));
      r = std::max(r, std::abs(static_cast<double>(b.data()[i])));
    }
    return e / r;
  }
  std::string ckpt_;
  Tensor want_;
};

TEST_F(DenoiseFile, ReproducesPyTorch) {
  infer::denoise_file(ckpt_, path("in.h5"), path("out.h5"));
  Tensor got = h5::File::open(path("out.h5")).read_tensor("/x0");
  ASSERT_EQ(got.shape(), want_.shape());
  EXPECT_LT(normwise(got, want_), 1e-5);  // the forward tolerance of tests/nn/test_parity.cpp
  EXPECT_FALSE(fs::exists(path("out.h5.tmp")));
}

TEST_F(DenoiseFile, TheExecutableReproducesPyTorch) {
  const std::string cmd = std::string(PM_BINARY_DIR) + "/priormdm denoise --checkpoint " + ckpt_ + " --input " +
                          path("in.h5") + " --output " + path("cli.h5") + " > " + path("log.txt") + " 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  EXPECT_LT(normwise(h5::File::open(path("cli.h5")).read_tensor("/x0"), want_), 1e-5)
      << "the parity harness is fp32 though bf16 is the samplers' default";
  if (kernels::bf16_supported()) {  // asked for, it runs bf16: within the 1e-2 gate, not fp32's bits
    const std::string bf = std::string(PM_BINARY_DIR) + "/priormdm --precision bf16 denoise --checkpoint " + ckpt_ +
                           " --input " + path("in.h5") + " --output " + path("bf.h5") + " > " + path("log.txt") + " 2>&1";
    ASSERT_EQ(std::system(bf.c_str()), 0);
    const double err = normwise(h5::File::open(path("bf.h5")).read_tensor("/x0"), want_);
    EXPECT_LT(err, 1e-2);
    EXPECT_GT(err, 1e-5);
  }
  // A wrong input fails with a message and a non-zero status.
  const std::string bad = std::string(PM_BINARY_DIR) + "/priormdm denoise --checkpoint " + ckpt_ + " --input " +
                          ckpt_ + " --output " + path("bad.h5") + " > " + path("bad.txt") + " 2>&1";
  EXPECT_NE(std::system(bad.c_str()), 0);
  std::ifstream log(path("bad.txt"));
  std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("x_t"), std::string::npos) << text;
  EXPECT_FALSE(fs::exists(path("bad.h5")));
}

// A ComMDM checkpoint: IN.h5 also holds other_x_t, both [B, 1+T, F] with the canon frame first;
// x0 is the current person's, which is the first half of the fixture's stacked output.
TEST_F(DenoiseFile, TheExecutableRunsComMdmCheckpoints) {
  h5::File fx = h5::File::open(std::string(PM_SOURCE_DIR) + "/tests/parity/fixtures.h5");
  nn::Checkpoint ck;
  ck.config = nlohmann::json::parse(fx.get_attr<std::string>("/commdm", "config"));
  for (const auto& k : fx.list("/commdm/params")) ck.state_dict.emplace_back(k, fx.read_tensor("/commdm/params/" + k));
  nn::save_checkpoint(path("com.h5"), ck);
  const Tensor x = fx.read_tensor("/commdm/inputs/x_t");
  const Tensor both = fx.read_tensor("/commdm/outputs/y");  // (2B, 1+T, F)
  const Tensor want = both.narrow(0, 0, x.size(0));
  auto write_in = [&](const std::string& name, bool with_other) {
    h5::File in = h5::File::create(path(name));
    in.write("/x_t", x);
    if (with_other) in.write("/other_x_t", fx.read_tensor("/commdm/inputs/other_x_t"));
    in.write("/t", fx.read_int64("/commdm/inputs/t"));
    in.write("/text_embedding", fx.read_tensor("/commdm/inputs/text_embedding"));
    h5::ByteArray u = fx.read_uint8("/commdm/inputs/uncond");
    in.write_uint8("/uncond", u.values, u.shape);
    in.close();
  };
  write_in("com_in.h5", true);
  write_in("com_missing.h5", false);
  auto run = [&](const std::string& input) {
    const std::string cmd = std::string(PM_BINARY_DIR) + "/priormdm denoise --checkpoint " + path("com.h5") +
                            " --input " + path(input) + " --output " + path("com_out.h5") + " > " +
                            path("com_log.txt") + " 2>&1";
    return std::system(cmd.c_str());
  };
  // Without other_x_t the error says what is missing.
  EXPECT_NE(run("com_missing.h5"), 0);
  std::ifstream log(path("com_log.txt"));
  std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("other_x_t"), std::string::npos) << text;
  ASSERT_EQ(run("com_in.h5"), 0);
  const Tensor got = h5::File::open(path("com_out.h5")).read_tensor("/x0");
  ASSERT_EQ(got.shape(), want.shape());
  EXPECT_LT(normwise(got, want), 1e-5);
}

TEST_F(DenoiseFile, BadInputsSayWhatWasExpected) {
  auto expect_error = [&](const std::function<void(h5::File&)>& write, const std::string& needle) {
    h5::File f = h5::File::create(path("bad_in.h5"));
    write(f);
    f.close();
    try {
      infer::denoise_file(ckpt_, path("bad_in.h5"), path("bad_out.h5"));
      ADD_FAILURE() << "expected an error containing '" << needle << "'";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(path("bad_out.h5")));
  };
  const Tensor text = Tensor::zeros(Shape{2, 48});
  expect_error([&](h5::File& f) { f.write("/x_t", Tensor::zeros(Shape{2, 5, 250})); }, "[B, T, 263]");
  expect_error(
      [&](h5::File& f) {
        f.write("/x_t", Tensor::zeros(Shape{2, 5, 263}));
        f.write("/t", IndexTensor(Shape{2}, {0, 1000}));
        f.write("/text_embedding", text);
      },
      "timestep 1000");
  expect_error(
      [&](h5::File& f) {
        f.write("/x_t", Tensor::zeros(Shape{2, 5, 263}));
        f.write("/t", IndexTensor(Shape{2}, {0, 1}));
        f.write("/text_embedding", Tensor::zeros(Shape{2, 512}));
      },
      "text_embedding must be [2, 48]");
  expect_error(
      [&](h5::File& f) {
        f.write("/x_t", Tensor::zeros(Shape{2, 5, 263}));
        f.write("/t", IndexTensor(Shape{2}, {0, 1}));
      },
      "text_embedding");
}

TEST_F(DenoiseFile, StoredPositionalTablesAreCheckedAgainstTheFormula) {
  nn::Checkpoint ck = nn::load_checkpoint(ckpt_);
  Tensor pe = nn::PositionalEncoding::make_table(5000, 64);
  ck.state_dict.emplace_back("sequence_pos_encoder.pe", pe);
  ck.state_dict.emplace_back("embed_timestep.sequence_pos_encoder.pe", pe);
  nn::save_checkpoint(path("with_pe.h5"), ck);
  EXPECT_NO_THROW(nn::load_mdm(path("with_pe.h5")));
  Tensor wrong = pe.clone();
  wrong.data()[10 * 64 + 3] += 0.5f;
  ck.state_dict.back().second = wrong;
  nn::save_checkpoint(path("bad_pe.h5"), ck);
  try {
    nn::load_mdm(path("bad_pe.h5"));
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("position 10"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace pm
