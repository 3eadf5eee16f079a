// The official-checkpoint path from the command line: `priormdm tokenize`, sampling and `denoise`
// with --clip on converted checkpoints, the error a CLIP model without --clip gets, and (where
// Debian's python3-torch, python3-h5py and python3-regex are installed) tools/convert_checkpoint.py
// itself: rebuilding the original-format fixtures reproduces the committed conversions exactly,
// and the converter refuses unknown keys, missing keys and unsupported datasets by name.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "nn/checkpoint.h"
#include "support/expect.h"
#include "support/run_cli.h"
#include "support/temp_dir.h"
#include "support/tensor_error.h"
#include "tensor/hdf5.h"

namespace pm {
namespace {

std::string fixture(const std::string& rel) { return std::string(PM_SOURCE_DIR) + "/tests/parity/converter/" + rel; }

class ConvertCli : public testing::TempDirTest {
 protected:
  int run(const std::string& args, std::string& out) { return testing::run_priormdm(args, path("log.txt"), out); }
};

TEST_F(ConvertCli, TokenizePrintsMdmsTokenIds) {
  const h5::File e = h5::File::open(fixture("expected.h5"));
  const auto texts = e.get_attr<std::vector<std::string>>("/clip", "texts");
  const IndexTensor ids = e.read_int64("/clip/ids");
  std::string out;
  ASSERT_EQ(run("tokenize --clip " + fixture("converted/clip.h5") + " --context 22 --pad 77 '" + texts[0] + "' '" +
                    texts[6] + "'",
                out),
            0)
      << out;
  std::istringstream lines(out);
  for (int row : {0, 6}) {
    std::string line;
    ASSERT_TRUE(std::getline(lines, line)) << out;
    std::string want;
    for (int64_t j = 0; j < 77; ++j) {
      if (j) want += ' ';
      want += std::to_string(ids.values[row * 77 + j]);
    }
    EXPECT_EQ(line, want) << texts[row];
  }
  EXPECT_NE(run("tokenize --clip " + fixture("converted/mdm.h5") + " 'x'", out), 0);
  EXPECT_TRUE(testing::contains(out, "not a CLIP file")) << out;
}

TEST_F(ConvertCli, ConvertedModelsSampleWithClip) {
  std::string out;
  const std::string gen = "generate --model " + fixture("converted/mdm.h5") +
                          " --text 'a person walks forward' --frames 24 --steps 4 --out " + path("g.h5");
  EXPECT_NE(run(gen, out), 0);
  EXPECT_TRUE(testing::contains(out, "--clip CLIP.h5")) << out;
  EXPECT_TRUE(testing::contains(out, "convert_checkpoint.py clip")) << out;
  ASSERT_EQ(run(gen + " --clip " + fixture("converted/clip.h5"), out), 0) << out;
  EXPECT_TRUE(std::filesystem::exists(path("g.h5")));
  // The control fine-tune, driven by a motion file's controlled features.
  ASSERT_EQ(run("control --model " + fixture("converted/control.h5") + " --control " + path("g.h5") +
                    " --text 'a person walks' --steps 4 --clip " + fixture("converted/clip.h5") + " --out " + path("c.h5"),
                out),
            0)
      << out;
  EXPECT_TRUE(std::filesystem::exists(path("c.h5")));
  // DoubleTake and two-person text on the converted prior and ComMDM.
  ASSERT_EQ(run("double-take --model " + fixture("converted/mdm.h5") + " --text 'a person walks' --text 'a person jumps'"
                " --seconds 2 --handshake 6 --blend 3 --steps 4 --clip " + fixture("converted/clip.h5") + " --out " +
                    path("d.h5"),
                out),
            0)
      << out;
  ASSERT_EQ(run("two-person --model " + fixture("converted/commdm.h5") + " --text 'two people dance' --frames 16"
                " --steps 4 --clip " + fixture("converted/clip.h5") + " --out " + path("p.h5"),
                out),
            0)
      << out;
  EXPECT_NE(run("two-person --model " + fixture("converted/commdm.h5") + " --text 'two people dance' --frames 16"
                " --steps 4 --out " + path("p2.h5"),
                out),
            0);
  EXPECT_TRUE(testing::contains(out, "--clip CLIP.h5")) << out;
}

TEST_F(ConvertCli, DenoiseParityOfAConvertedModelWithClipText) {
  const h5::File e = h5::File::open(fixture("expected.h5"));
  {
    h5::File f = h5::File::create(path("in.h5"));
    f.write("/x_t", e.read_tensor("/mdm/x_t"));
    f.write("/t", e.read_int64("/mdm/t"));
    const h5::ByteArray u = e.read_uint8("/mdm/uncond");
    f.write_uint8("/uncond", u.values, u.shape);
    f.set_attr("/", "texts", e.get_attr<std::vector<std::string>>("/mdm", "texts"));
    f.close();
  }
  std::string out;
  ASSERT_EQ(run("denoise --checkpoint " + fixture("converted/mdm.h5") + " --input " + path("in.h5") + " --output " +
                    path("out.h5") + " --clip " + fixture("converted/clip.h5"),
                out),
            0)
      << out;
  EXPECT_LT(testing::normwise_error(h5::File::open(path("out.h5")).read_tensor("/x0"), e.read_tensor("/mdm/x0")), 1e-5);  // fp32 on both sides (denoise runs fp32 unless --precision is given)
}

bool have_python_peers() {
  return std::system("/usr/bin/python3 -c 'import torch, h5py, regex' > /dev/null 2>&1") == 0;
}

// Equal state dicts and configs (the config's converted_from path aside: it names the original file).
void expect_same_checkpoint(const std::string& a, const std::string& b) {
  nn::Checkpoint x = nn::load_checkpoint(a), y = nn::load_checkpoint(b);
  for (auto* c : {&x.config, &y.config})
    if (c->contains("converted_from")) (*c)["converted_from"].erase("path");
  EXPECT_EQ(x.config, y.config) << a;
  ASSERT_EQ(x.state_dict.size(), y.state_dict.size()) << a;
  for (size_t i = 0; i < x.state_dict.size(); ++i) {
    EXPECT_EQ(x.state_dict[i].first, y.state_dict[i].first);
    EXPECT_EQ(x.state_dict[i].second.to_vector(), y.state_dict[i].second.to_vector()) << a << ": " << x.state_dict[i].first;
  }
}

TEST_F(ConvertCli, ConverterReproducesTheCommittedFixturesAndRefusesBadInput) {
  if (!have_python_peers()) GTEST_SKIP() << "needs /usr/bin/python3 with torch, h5py and regex (tools/install_deps.sh --peers)";
  const std::string dir = path("fx"), src = std::string(PM_SOURCE_DIR);
  // The fixtures' random weights come from torch's generator: another torch version may draw others.
  ASSERT_EQ(std::system(("/usr/bin/python3 -c 'import torch; print(torch.__version__, end=\"\")' > " + path("v.txt")).c_str()), 0);
  std::ifstream vf(path("v.txt"));
  const std::string version((std::istreambuf_iterator<char>(vf)), std::istreambuf_iterator<char>());
  const std::string made_with = h5::File::open(fixture("expected.h5")).get_attr<std::string>("/", "torch_version");
  if (version != made_with) GTEST_SKIP() << "the fixtures were made with torch " << made_with << ", this is " << version;
  ASSERT_EQ(std::system(("cd " + src + " && /usr/bin/python3 tests/parity/make_converter_fixtures.py " + dir + " > " +
                         path("gen.log") + " 2>&1")
                            .c_str()),
            0);
  for (const char* f : {"clip", "mdm", "commdm", "control"})
    expect_same_checkpoint(dir + "/converted/" + f + ".h5", fixture(std::string("converted/") + f + ".h5"));

  auto convert = [&](const std::string& args, std::string& out) {
    const int rc = std::system(("/usr/bin/python3 " + src + "/tools/convert_checkpoint.py " + args + " > " +
                                path("conv.log") + " 2>&1")
                                   .c_str());
    std::ifstream in(path("conv.log"));
    out.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    return rc;
  };
  std::string out;
  const std::string orig = dir + "/original";
  // args.json describing 3 layers: the third layer's keys are missing, named.
  {
    std::ofstream a(path("args3.json"));
    a << R"({"arch": "trans_enc", "latent_dim": 32, "layers": 3, "dataset": "humanml"})";
  }
  EXPECT_NE(convert("mdm " + orig + "/mdm/model000000100.pt --args " + path("args3.json") + " --out " + path("x.h5"), out), 0);
  EXPECT_TRUE(testing::contains(out, "missing keys")) << out;
  EXPECT_TRUE(testing::contains(out, "seqTransEncoder.layers.2.self_attn.in_proj_weight")) << out;
  EXPECT_FALSE(std::filesystem::exists(path("x.h5")));
  // A key the architecture does not have is refused by name.
  ASSERT_EQ(std::system(("/usr/bin/python3 -c \"import torch; sd = torch.load('" + orig +
                         "/mdm/model000000100.pt'); sd['extra_head.weight'] = torch.zeros(2); torch.save(sd, '" +
                         path("extra.pt") + "')\"")
                            .c_str()),
            0);
  EXPECT_NE(convert("mdm " + path("extra.pt") + " --args " + orig + "/mdm/args.json --out " + path("x.h5"), out), 0);
  EXPECT_TRUE(testing::contains(out, "unknown keys (1): extra_head.weight")) << out;
  {
    std::ofstream a(path("babel.json"));
    a << R"({"arch": "trans_enc", "dataset": "babel"})";
  }
  EXPECT_NE(convert("mdm " + orig + "/mdm/model000000100.pt --args " + path("babel.json") + " --out " + path("x.h5"), out), 0);
  EXPECT_TRUE(testing::contains(out, "dataset 'babel' is not supported")) << out;
  // A prefix-mode ComMDM (pw3d_prefix) is recorded as trained unconditionally: two-person refuses text for it.
  std::string args;
  {
    std::ifstream in(orig + "/commdm/args.json");
    args.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    const size_t at = args.find("\"text\"");
    ASSERT_NE(at, std::string::npos) << args;
    args.replace(at, 6, "\"prefix\"");
    std::ofstream o(path("prefix.json"));
    o << args;
  }
  ASSERT_EQ(convert("mdm " + orig + "/commdm/model000000100.pt --args " + path("prefix.json") + " --mean " + orig +
                        "/Mean.npy --std " + orig + "/Std.npy --out " + path("prefix.h5"),
                    out),
            0)
      << out;
  const nn::Checkpoint pre = nn::load_checkpoint(path("prefix.h5"));
  EXPECT_EQ(pre.config.at("train_commdm").at("mode"), "prefix");
  EXPECT_EQ(pre.config.at("cond_mask_prob"), 1.0);
  std::string cli;
  EXPECT_NE(run("two-person --model " + path("prefix.h5") + " --text 'two people' --frames 8 --steps 2 --clip " +
                    fixture("converted/clip.h5") + " --out " + path("t.h5"),
                cli),
            0);
  EXPECT_TRUE(testing::contains(cli, "trained in prefix mode")) << cli;
  EXPECT_NE(convert("clip " + orig + "/mdm/model000000100.pt --bpe " + orig + "/bpe.txt.gz --out " + path("x.h5"), out), 0);
  EXPECT_TRUE(testing::contains(out, "keys that are not CLIP's")) << out;
  EXPECT_NE(convert("clip " + orig + "/clip.pt --bpe " + path("args3.json") + " --out " + path("x.h5"), out), 0);
  EXPECT_TRUE(testing::contains(out, "merge lines")) << out;
}

}  // namespace
}  // namespace pm
