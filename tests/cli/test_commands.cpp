// The priormdm executable end to end: export from a motion file to BVH, NPY and HTML, and the
// error path (a message and a non-zero status, nothing written).
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <unistd.h>

#include "data/bvh.h"
#include "data/motion_file.h"
#include "data/npy.h"
#include "nn/checkpoint.h"
#include "nn/mdm.h"
#include "support/synthetic_motion.h"
#include "tensor/kernels/gemm_bf16.h"
#include "support/run_cli.h"
#include "support/temp_dir.h"

namespace pm {
namespace {

namespace fs = std::filesystem;

class Cli : public testing::TempDirTest {
 protected:
  // Runs priormdm with `args`; returns the exit status and fills `out` with stdout and stderr.
  int run(const std::string& args, std::string& out) const {
    return testing::run_priormdm(args, path("log.txt"), out);
  }
};

TEST_F(Cli, ExportWritesBvhNpyAndHtml) {
  data::MotionFile mf;
  Tensor one = testing::synthetic_motion(30);  // (30, 22, 3)
  mf.joints = Tensor::empty(Shape{2, 30, 22, 3});
  std::copy(one.data(), one.data() + one.numel(), mf.joints.data());
  std::copy(one.data(), one.data() + one.numel(), mf.joints.data() + one.numel());
  mf.lengths = {30, 20};
  mf.texts = {"a person walks", "a person walks again"};
  data::write_motion_file(path("m.h5"), mf);
  std::string out;
  ASSERT_EQ(run("export " + path("m.h5") + " --bvh " + path("m.bvh") + " --npy " + path("m.npy") + " --html " +
                    path("m.html"),
                out),
            0)
      << out;
  EXPECT_TRUE(fs::exists(path("m_s00.bvh"))) << out;
  EXPECT_TRUE(fs::exists(path("m_s01.bvh"))) << out;
  EXPECT_EQ(data::read_bvh(path("m_s01.bvh")).frames, 20);  // cut to its length
  data::NpyArray npy = data::read_npy(path("m.npy"));
  EXPECT_EQ(npy.shape, (Shape{2, 30, 22, 3}));
  EXPECT_GT(fs::file_size(path("m.html")), 1000u);
  EXPECT_NE(out.find("wrote"), std::string::npos);
}

TEST_F(Cli, ErrorsGiveAMessageAndAStatus) {
  std::string out;
  EXPECT_NE(run("export " + path("missing.h5") + " --npy " + path("x.npy"), out), 0);
  EXPECT_NE(out.find("missing.h5"), std::string::npos) << out;
  std::ofstream(path("bad.h5")) << "not hdf5";
  EXPECT_NE(run("export " + path("bad.h5") + " --npy " + path("x.npy"), out), 0);
  EXPECT_NE(out.find("not an HDF5 file"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(path("x.npy")));
  EXPECT_NE(run("export " + path("bad.h5"), out), 0);
  EXPECT_NE(out.find("nothing to do"), std::string::npos) << out;
  EXPECT_EQ(run("--help", out), 0);
  EXPECT_NE(out.find("denoise"), std::string::npos) << out;
  for (const char* cmd : {"double-take", "eval", "pack", "train"}) EXPECT_NE(out.find(cmd), std::string::npos) << cmd;
}

// The sampling and evaluation commands refuse bad requests before any work, naming the problem.
// --precision: bf16 is the default where the CPU has AVX512-BF16, fp32 the exact path; the two
// give close but different motions from one seed, and an unknown precision is refused.
TEST_F(Cli, PrecisionChoosesTheSamplersLinearLayers) {
  std::string out;
  const std::string gen = "double-take --text 'a person walks' --seconds 4 --text 'a person runs' --steps 3 --out ";
  ASSERT_EQ(run("--precision fp32 " + gen + path("fp32.h5"), out), 0) << out;
  ASSERT_EQ(run("--precision fp32 " + gen + path("fp32b.h5"), out), 0) << out;
  const data::MotionFile a = data::read_motion_file(path("fp32.h5")), b = data::read_motion_file(path("fp32b.h5"));
  EXPECT_EQ(a.features.to_vector(), b.features.to_vector()) << "fp32 is deterministic";
  EXPECT_NE(run("--precision fp16 " + gen + path("x.h5"), out), 0);
  EXPECT_NE(out.find("fp16"), std::string::npos) << out;
  if (!kernels::bf16_supported()) {
    EXPECT_NE(run("--precision bf16 " + gen + path("x.h5"), out), 0);
    EXPECT_NE(out.find("AVX512-BF16"), std::string::npos) << out;
    return;
  }
  ASSERT_EQ(run(gen + path("default.h5"), out), 0) << out;
  ASSERT_EQ(run("--precision bf16 " + gen + path("bf16.h5"), out), 0) << out;
  const data::MotionFile d = data::read_motion_file(path("default.h5")), h = data::read_motion_file(path("bf16.h5"));
  EXPECT_EQ(d.features.to_vector(), h.features.to_vector()) << "bf16 is the default here";
  EXPECT_NE(h.features.to_vector(), a.features.to_vector());
  double err = 0, ref = 1e-30;  // 3 steps of bf16 linear layers: a small normwise difference
  for (int64_t i = 0; i < a.features.numel(); ++i) {
    err = std::max(err, static_cast<double>(std::abs(h.features.data()[i] - a.features.data()[i])));
    ref = std::max(ref, static_cast<double>(std::abs(a.features.data()[i])));
  }
  EXPECT_LT(err / ref, 0.05);
}

// double-take and eval doubletake default to the built-in DoubleTake prior: the built-in prior's
// architecture, text encoder and statistics, continued on two-action clips (other weights), with
// a transition embedding added.
TEST_F(Cli, DoubleTakeDefaultsToTheBuiltInDoubleTakePrior) {
  const std::string models = std::string(PM_SOURCE_DIR) + "/data/models/";
  const auto prior = nn::load_mdm(models + "prior.h5"), dt = nn::load_mdm(models + "prior_doubletake.h5");
  nlohmann::json a = prior->config.to_json(), b = dt->config.to_json();
  // Everything but the training record: layers, widths, schedule, text encoder, Mean/Std, steps.
  ASSERT_TRUE(a.contains("normalization") && a.contains("text_encoder"));
  EXPECT_NE(a.at("train"), b.at("train"));
  EXPECT_FALSE(a.contains("trans_emb"));
  EXPECT_EQ(b.at("trans_emb"), true);
  b.erase("trans_emb");
  for (nlohmann::json* j : {&a, &b}) j->erase("train");
  EXPECT_EQ(a, b);
  const nn::Checkpoint pc = nn::load_checkpoint(models + "prior.h5"), dc = nn::load_checkpoint(models + "prior_doubletake.h5");
  EXPECT_GT(dc.step, pc.step) << "continued from the built-in prior";
  EXPECT_NE(pc.state_dict.begin()->second.to_vector(), dc.state_dict.begin()->second.to_vector());
  std::string out;
  for (const char* cmd : {"double-take --help", "eval doubletake --help"}) {
    ASSERT_EQ(run(cmd, out), 0) << out;
    EXPECT_NE(out.find("prior_doubletake.h5"), std::string::npos) << cmd << ": " << out;
  }
  ASSERT_EQ(run("generate --help", out), 0) << out;
  EXPECT_EQ(out.find("prior_doubletake.h5"), std::string::npos) << out;
  const std::string gen = "double-take --text 'a person walks' --seconds 4 --text 'a person waves' --steps 2 --out ";
  ASSERT_EQ(run(gen + path("dt_default.h5"), out), 0) << out;
  ASSERT_EQ(run(gen + path("dt_explicit.h5") + " --model " + models + "prior_doubletake.h5", out), 0) << out;
  ASSERT_EQ(run(gen + path("dt_prior.h5") + " --model " + models + "prior.h5", out), 0) << out;
  const auto features = [&](const char* f) { return data::read_motion_file(path(f)).features.to_vector(); };
  EXPECT_EQ(features("dt_default.h5"), features("dt_explicit.h5"));
  EXPECT_NE(features("dt_default.h5"), features("dt_prior.h5"));
}

// generate plants feet by default (the last 10 steps, here all 3 of --steps 3); --plant-feet 0 is
// the original's sampler; a negative count is refused with what was expected.
TEST_F(Cli, GeneratePlantsFeetByDefault) {
  std::string out;
  const std::string gen = "generate --text 'a person walks forward' --seconds 3 --samples 2 --steps 3 --seed 4 --out ";
  ASSERT_EQ(run(gen + path("default.h5"), out), 0) << out;
  ASSERT_EQ(run(gen + path("ten.h5") + " --plant-feet 10", out), 0) << out;
  ASSERT_EQ(run(gen + path("off.h5") + " --plant-feet 0", out), 0) << out;
  const auto features = [&](const char* f) { return data::read_motion_file(path(f)).features.to_vector(); };
  EXPECT_EQ(features("default.h5"), features("ten.h5"));
  EXPECT_NE(features("default.h5"), features("off.h5"));
  EXPECT_NE(run(gen + path("bad.h5") + " --plant-feet -1", out), 0);
  EXPECT_NE(out.find("--plant-feet"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(path("bad.h5")));
}

TEST_F(Cli, PoolDoubleTakeReproducesTheReadmesPooledLoss) {
  // The README's pooled DoubleTake accuracy comes from these five committed draws.
  const std::string eval = std::string(PM_SOURCE_DIR) + "/docs/eval/doubletake_trans_emb_step19400_";
  std::string files;
  for (const char* d : {"seed0", "seed1", "seed2", "seed3_sequences8", "seed4_sequences8"})
    files += " " + eval + d + ".json";
  std::string out;
  ASSERT_EQ(run("eval pool-doubletake" + files + " --json " + path("pool.json"), out), 0) << out;
  EXPECT_NE(out.find("5 files, 704 intervals per method"), std::string::npos) << out;
  EXPECT_NE(out.find("double_take -5.8 ± 2.3 points"), std::string::npos) << out;
  std::ifstream f(path("pool.json"));
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["methods"][2]["intervals"]["count"], 704);
  EXPECT_NE(run("eval pool-doubletake " + path("none.json"), out), 0);
  // The same draws scored on their joints (`--score-from-joints`), as the README's table.
  files.clear();
  for (const char* d : {"seed0", "seed1", "seed2", "seed3_sequences8", "seed4_sequences8"})
    files += " " + eval + "from_joints_" + d + ".json";
  ASSERT_EQ(run("eval pool-doubletake" + files, out), 0) << out;
  EXPECT_NE(out.find("double_take -4.7 ± 2.5 points"), std::string::npos) << out;
  EXPECT_NE(out.find("naive          accuracy  87.4 %"), std::string::npos) << out;
  EXPECT_NE(out.find("704 intervals per method, scored on their joints"), std::string::npos) << out;
  // A draw scored on its features does not pool with one scored on its joints.
  EXPECT_NE(run("eval pool-doubletake " + eval + "seed0.json " + eval + "from_joints_seed1.json", out), 0);
  EXPECT_NE(out.find("scored on its joints (--score-from-joints), but"), std::string::npos) << out;
}

TEST_F(Cli, DoubleTakeEvalAndPackRefuseBadInput) {
  std::string out;
  EXPECT_NE(run("double-take --model " + path("none.h5") + " --text walk --out " + path("o.h5"), out), 0);
  EXPECT_NE(out.find("no model at"), std::string::npos) << out;
  EXPECT_NE(run("double-take --text walk --text run --seconds 3 --seconds 4 --seconds 5 --out " + path("o.h5"), out), 0);
  EXPECT_NE(out.find("one per --text (2), got 3"), std::string::npos) << out;
  EXPECT_NE(run("double-take --out " + path("o.h5"), out), 0);
  EXPECT_NE(out.find("--prompts FILE"), std::string::npos) << out;
  std::ofstream(path("p.csv")) << "text,length\nwalk,80\nrun,\n";
  EXPECT_NE(run("double-take --prompts " + path("p.csv") + " --out " + path("o.h5"), out), 0);
  EXPECT_NE(out.find("p.csv:3"), std::string::npos) << out;
  EXPECT_NE(run("double-take --text walk --first-take-only --second-take-only --out " + path("o.h5"), out), 0);
  EXPECT_NE(out.find("exclude each other"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(path("o.h5")));
  // With the built-in prior: a too-short interval is clamped, with a warning that says so.
  ASSERT_EQ(run("double-take --text 'a person walks' --seconds 2 --text 'a person runs' --steps 2 --out " + path("d.h5"), out), 0)
      << out;
  EXPECT_NE(out.find("interval 1 ('a person walks') is 40 frames, below the minimum"), std::string::npos) << out;
  EXPECT_NE(out.find("clamped to 70"), std::string::npos) << out;
  EXPECT_EQ(data::read_motion_file(path("d.h5")).num_frames(), 70 + 70 - 20);  // one --seconds for both
  EXPECT_NE(run("eval prior --data " + dir().string() + " --classifier " + path("none.h5"), out), 0);
  EXPECT_NE(out.find("no "), std::string::npos) << out;
  EXPECT_NE(run("pack " + path("none.h5") + " " + path("o.h5"), out), 0);
  EXPECT_FALSE(fs::exists(path("o.h5")));
}

}  // namespace
}  // namespace pm
