// Joint control from the executable: fine-tune a tiny prior for the root and the left wrist, write
// the hello trajectories, blend both models along them (the output follows the CSVs in world
// coordinates), control from a motion file, pack without the pe tables, the errors a user meets,
// and the shipped control models.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include <nlohmann/json.hpp>

#include "data/motion_file.h"
#include "data/skeleton.h"
#include "data/trajectory.h"
#include "infer/generate.h"
#include "nn/checkpoint.h"
#include "nn/commdm.h"
#include "support/run_cli.h"
#include "support/temp_dir.h"
#include "support/tiny_corpus.h"
#include "train/train_prior.h"

namespace pm {
namespace {

class ControlCli : public testing::TempDirTest {
 protected:
  int run(const std::string& args, std::string& out) const { return testing::run_priormdm(args, path("log.txt"), out); }
};

TEST_F(ControlCli, FineTuneBlendAlongTrajectoriesAndFromAMotion) {
  testing::write_tiny_corpus(path("data"), 8);
  train::PriorTrainOptions o;
  o.data = path("data"), o.out = path("prior.h5");
  o.model.latent_dim = 32, o.model.layers = 2, o.model.heads = 2, o.model.ff_size = 48, o.model.clip_dim = 16;
  o.batch = 4, o.steps = 2;
  train::train_prior(o);
  std::string out;
  const std::string common = " --data " + path("data") + " --prior " + path("prior.h5") + " --steps 2 --batch 4";
  ASSERT_EQ(run("train control --mask root_horizontal --out " + path("root.h5") + common, out), 0) << out;
  ASSERT_EQ(run("train control --mask left_wrist --out " + path("wrist.h5") + common, out), 0) << out;
  ASSERT_EQ(run("pack --drop-pe " + path("wrist.h5") + " " + path("wrist_packed.h5"), out), 0) << out;

  ASSERT_EQ(run("trajectory --frames 40 --out " + path("hello"), out), 0) << out;
  ASSERT_EQ(run("control --model " + path("root.h5") + " --model " + path("wrist_packed.h5") + " --weights 0.5,0.5" +
                " --control " + path("hello/root.csv") + " --joint root --control " + path("hello/left_wrist.csv") +
                " --joint left_wrist --text \"a person walks forward\" --steps 3 --out " + path("c.h5") + " --html " +
                path("c.html"),
                out),
            0)
      << out;
  const data::MotionFile c = data::read_motion_file(path("c.h5"));
  ASSERT_EQ(c.joints.shape(), (Shape{1, 40, 22, 3}));
  EXPECT_EQ(c.target_joints, (std::vector<std::string>{"pelvis", "left_wrist"}));
  // Root xz and the wrist follow the CSVs in world coordinates.
  const Tensor root = data::read_trajectory_csv(path("hello/root.csv"), true, 196);
  const Tensor wrist = data::read_trajectory_csv(path("hello/left_wrist.csv"), false, 196);
  for (int64_t t = 0; t < 40; ++t) {
    const float* j = c.joints.data() + t * 22 * 3;
    EXPECT_NEAR(j[0], root.data()[3 * t], 1e-4);
    EXPECT_NEAR(j[2], root.data()[3 * t + 2], 1e-4);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(j[3 * 20 + k], wrist.data()[3 * t + k], 1e-4);
  }

  // From a motion file: the controlled features of each of its motions.
  ASSERT_EQ(run("generate --model " + path("prior.h5") + " --text \"a person walks\" --frames 24 --samples 2 --steps 3 "
                "--out " + path("g.h5"),
                out),
            0)
      << out;
  ASSERT_EQ(run("control --model " + path("wrist.h5") + " --control " + path("g.h5") + " --index 1 --steps 3 --out " +
                path("m.h5"),
                out),
            0)
      << out;
  const data::MotionFile m = data::read_motion_file(path("m.h5")), g = data::read_motion_file(path("g.h5"));
  ASSERT_EQ(m.features.shape(), (Shape{1, 24, 263}));
  for (int64_t t = 0; t < 24; ++t)
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(m.features.data()[t * 263 + 61 + k], g.features.data()[(24 + t) * 263 + 61 + k], 1e-5);

  // Errors a user meets.
  EXPECT_NE(run("control --model " + path("wrist.h5") + " --control " + path("hello/left_wrist.csv") + " --out " +
                path("x.h5"),
                out),
            0);
  EXPECT_NE(out.find("1 trajectory CSVs but 0 --joint names"), std::string::npos) << out;
  EXPECT_NE(run("control --model " + path("wrist.h5") + " --control " + path("hello/left_wrist.csv") +
                " --joint left_wirst --out " + path("x.h5"),
                out),
            0);
  EXPECT_NE(out.find("--joint left_wirst is no joint; expected root (the path) or one of left_hip"), std::string::npos)
      << out;
  EXPECT_NE(run("control --model " + path("root.h5") + " --model " + path("wrist.h5") + " --control " +
                path("hello/root.csv") + " --joint root --out " + path("x.h5"),
                out),
            0);
  EXPECT_NE(out.find("the models control left_wrist; give its trajectory with --control FILE.csv --joint left_wrist"),
            std::string::npos)
      << out;
  EXPECT_NE(run("control --model " + path("root.h5") + " --control " + path("hello/root.csv") + " --joint root --control " +
                path("hello/left_wrist.csv") + " --joint left_wrist --out " + path("x.h5"),
                out),
            0);
  EXPECT_NE(out.find("a CSV gives left_wrist, which no --model controls"), std::string::npos) << out;
  EXPECT_NE(run("control --model no_such_mask --control " + path("g.h5") + " --out " + path("x.h5"), out), 0);
  EXPECT_NE(out.find("no shipped control model"), std::string::npos) << out;
  EXPECT_NE(run("control --model " + path("wrist.h5") + " --model " + path("root.h5") + " --weights 1 --control " +
                path("g.h5") + " --out " + path("x.h5"),
                out),
            0);
  EXPECT_NE(out.find("1 weights for 2 models"), std::string::npos) << out;
  EXPECT_NE(run("control --model " + path("prior.h5") + " --control " + path("g.h5") + " --out " + path("x.h5"), out), 0);
  EXPECT_NE(out.find("no control mask"), std::string::npos) << out;
  EXPECT_NE(run("train control --data " + path("data") + " --prior " + path("prior.h5") + " --out " + path("y.h5") +
                " --mask left_wrist --steps 2 --batch 4 --resume",
                out),
            0);
  EXPECT_NE(out.find("y.h5"), std::string::npos) << out;
}

TEST_F(ControlCli, TheShippedControlModelsFitTheShippedPriorAndBlend) {
  // Each shipped fine-tune names the prior it was made from by its weights' fingerprint: a new
  // shipped prior without new fine-tunes fails here.
  const std::string models = std::string(PM_SOURCE_DIR) + "/data/models/";
  const nn::Checkpoint prior = nn::load_checkpoint(models + "prior.h5");
  for (const char* mask : {"root_horizontal", "left_wrist", "right_wrist", "left_foot", "right_foot"}) {
    const nn::Checkpoint ck = nn::load_checkpoint(models + "control_" + mask + ".h5");
    EXPECT_EQ(ck.config.at("inpainting_mask"), nlohmann::json::array({mask}));
    EXPECT_EQ(ck.config.at("finetuned_from").at("fingerprint"), nn::prior_fingerprint(prior.state_dict)) << mask;
    EXPECT_EQ(ck.config.at("normalization"), prior.config.at("normalization")) << mask;
    EXPECT_TRUE(ck.optimizer.empty()) << mask;
  }
  std::string out;
  ASSERT_EQ(run("trajectory --out " + path("hello"), out), 0) << out;
  ASSERT_EQ(run("control --model root_horizontal --model left_wrist --control " + path("hello/root.csv") +
                " --joint root --control " + path("hello/left_wrist.csv") + " --joint left_wrist --text \"a person "
                "walks forward\" --steps 5 --out " + path("c.h5"),
                out),
            0)
      << out;
  const data::MotionFile c = data::read_motion_file(path("c.h5"));
  EXPECT_EQ(c.joints.shape(), (Shape{1, 196, 22, 3}));
  const Tensor wrist = data::read_trajectory_csv(path("hello/left_wrist.csv"), false, 196);
  for (int64_t t = 0; t < 196; t += 15)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(c.joints.data()[(t * 22 + 20) * 3 + k], wrist.data()[3 * t + k], 1e-4);
}

}  // namespace
}  // namespace pm
