// `priormdm control`: joint control with one fine-tuned model or a DiffusionBlending of several,
// from the controlled features of a motion file or from trajectory CSVs; `priormdm trajectory`:
// writes the demo's trajectories (the root's path and the left wrist writing "hello").
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/progress.h"
#include "data/masks.h"
#include "data/motion_repr.h"
#include "data/skeleton.h"
#include "data/trajectory.h"
#include "infer/control.h"
#include "tensor/check.h"

namespace pm::cli {

std::string default_control_path(const std::string& mask) {
  return std::string(PRIORMDM_SOURCE_DIR) + "/data/models/control_" + mask + ".h5";
}

namespace {
bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}
}  // namespace

std::string control_model_path(const std::string& m) {
  if (std::filesystem::exists(m) || ends_with(m, ".h5")) return m;
  const std::string shipped = default_control_path(m);
  PM_CHECK(std::filesystem::exists(shipped), "--model ", m, ": no such file, and no shipped control model ", shipped);
  return shipped;
}

namespace {

bool is_root_name(const std::string& j) { return j == "root" || j == "pelvis" || j == "root_horizontal"; }

// The signal from trajectory CSVs, paired in order with their --joint names.
infer::ControlSignal csv_signal(const std::vector<std::string>& files, const std::vector<std::string>& joints,
                                const std::vector<std::string>& controlled, int64_t max_frames) {
  PM_CHECK(files.size() == joints.size(), "control: ", files.size(), " trajectory CSVs but ", joints.size(),
           " --joint names; give one --joint per CSV, in the same order (root for the root path)");
  Tensor root;
  std::vector<std::pair<std::string, Tensor>> tracks;
  for (size_t i = 0; i < files.size(); ++i) {
    if (is_root_name(joints[i])) {
      PM_CHECK(!root.defined(), "control: two root paths given");
      root = data::read_trajectory_csv(files[i], true, max_frames);
    } else {
      if (data::joint_index(joints[i]) <= 0) {
        std::string valid;
        for (size_t j = 1; j < data::kJointNames.size(); ++j) valid += (j > 1 ? ", " : "") + std::string(data::kJointNames[j]);
        throw Error("control: --joint " + joints[i] + " is no joint; expected root (the path) or one of " + valid);
      }
      tracks.emplace_back(joints[i], data::read_trajectory_csv(files[i], false, max_frames));
    }
  }
  const data::TrajectoryFeatures tf = data::trajectory_features(root, tracks);
  // Every controlled mask needs its trajectory, and every trajectory a model (or --mask) that uses it.
  for (const auto& m : controlled)
    PM_CHECK(std::find(tf.masks.begin(), tf.masks.end(), m) != tf.masks.end(), "control: the models control ", m,
             m == "root_horizontal" ? "; give its path with --control FILE.csv --joint root"
             : m == "root"          ? " (height and velocities too), which a path cannot give; use a motion file"
                                    : "; give its trajectory with --control FILE.csv --joint " + m);
  for (const auto& m : tf.masks)
    PM_CHECK(std::find(controlled.begin(), controlled.end(), m) != controlled.end(), "control: a CSV gives ", m,
             ", which no --model controls; add a model for it, or --mask to list what to control");
  infer::ControlSignal s;
  s.features = tf.features.reshape(Shape{1, tf.features.size(0), tf.features.size(1)});
  s.placement = tf.placement;
  return s;
}

}  // namespace

void add_control(CLI::App& app) {
  struct Opts {
    infer::ControlOptions c;
    std::vector<std::string> models, controls, joints, masks, texts;
    std::vector<float> weights;
    std::vector<int64_t> index;
    std::string noise = "auto";
    MotionOutputs out;
  };
  auto o = std::make_shared<Opts>();
  auto* cmd = app.add_subcommand("control", "Joint control: a fine-tuned model, or several blended (DiffusionBlending), "
                                            "follows a motion's joints or trajectory CSVs");
  cmd->add_option("--model", o->models, "Control model: a checkpoint, or a shipped one by mask name (root_horizontal, "
                                        "left_wrist, right_wrist, left_foot, right_foot); repeat to blend")
      ->required();
  cmd->add_option("--weights", o->weights, "Blending weights, one per --model (default: equal)")->delimiter(',');
  cmd->add_option("--control", o->controls, "A motion file (.h5, its controlled features are used) or a trajectory CSV "
                                            "(x,y,z per frame; x,z for the root path); repeat for several CSVs")
      ->required();
  cmd->add_option("--joint", o->joints, "The joint of each CSV, in order: root (the path) or a joint name");
  cmd->add_option("--index", o->index, "Motions of an .h5 control file to use (default: all)");
  cmd->add_option("--mask", o->masks, "Features to control, overriding the models' own (e.g. for the plain prior "
                                      "with inpainting)")
      ->delimiter(',');
  cmd->add_option("--text", o->texts, "Text (default: a motion file's own captions; none for CSVs: unconditional)");
  cmd->add_option("--guidance", o->c.guidance, "Classifier-free guidance scale of each model")->capture_default_str();
  cmd->add_option("--samples", o->c.samples, "Samples per control signal")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--seed", o->c.seed, "Random seed")->capture_default_str();
  cmd->add_option("--steps", o->c.steps, "Sampling steps (respaced; 0: the model's default)")->capture_default_str();
  cmd->add_option("--noise-filter", o->noise, "Keep the controlled features un-noised: on, off, or auto (on for "
                                              "fine-tuned models)")
      ->capture_default_str()
      ->check(CLI::IsMember({"auto", "on", "off"}));
  cmd->add_option("--guidance-steps", o->c.guidance_steps, "Spatial guidance on the joints' world positions at the "
                                                           "last N steps (0: off)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--guidance-lr", o->c.guidance_lr, "Spatial guidance: the fraction of each Polyak step taken (0, 1]")->capture_default_str();
  add_output_options(cmd, o->out);
  add_clip_option(cmd);
  cmd->callback([o] {
    std::vector<std::unique_ptr<nn::Mdm>> owned;
    std::vector<const nn::Mdm*> models;
    for (const auto& m : o->models) {
      owned.push_back(load_prior(control_model_path(m)));
      models.push_back(owned.back().get());
    }
    const int64_t max_frames = models.front()->config.extra.value("max_frames", int64_t{data::kMaxFrames});
    size_t csvs = 0;
    for (const auto& f : o->controls) csvs += ends_with(f, ".csv") ? 1 : 0;
    infer::ControlSignal signal;
    if (csvs > 0) {
      PM_CHECK(csvs == o->controls.size(), "control: give either one motion file or trajectory CSVs, not both");
      signal = csv_signal(o->controls, o->joints, infer::control_masks(models, o->masks), max_frames);
    } else {
      PM_CHECK(o->controls.size() == 1, "control: expected one motion file, got ", o->controls.size());
      PM_CHECK(o->joints.empty(), "control: --joint names the joints of CSVs; a motion file's joints come from the masks");
      const data::MotionFile in = data::read_motion_file(o->controls.front());
      PM_CHECK(in.features.defined() && !in.multi_person(), "control: ", o->controls.front(),
               " has no single-person /features to take the control from");
      std::vector<int64_t> rows = o->index;
      if (rows.empty())
        for (int64_t s = 0; s < in.num_samples(); ++s) rows.push_back(s);
      const int64_t T = in.features.size(1), F = in.features.size(2);
      signal.features = Tensor::empty(Shape{static_cast<int64_t>(rows.size()), T, F});
      for (size_t r = 0; r < rows.size(); ++r) {
        PM_CHECK(rows[r] >= 0 && rows[r] < in.num_samples(), "control: --index ", rows[r], " is outside the file's ",
                 in.num_samples(), " motions");
        std::copy(in.features.data() + rows[r] * T * F, in.features.data() + (rows[r] + 1) * T * F,
                  signal.features.data() + static_cast<int64_t>(r) * T * F);
        signal.lengths.push_back(in.length(rows[r]));
        if (in.texts.size() == static_cast<size_t>(in.num_samples())) signal.texts.push_back(in.texts[rows[r]]);
      }
    }
    if (!o->texts.empty()) signal.texts = o->texts;
    o->c.weights = o->weights;
    o->c.masks = o->masks;
    o->c.filter_noise = o->noise == "auto" ? -1 : o->noise == "on" ? 1 : 0;
    Progress bar("control");
    o->c.progress = bar.callback();
    std::vector<std::string> unknown;
    data::MotionFile mf = infer::control(models, signal, o->c, &unknown);
    bar.finish();
    warn_unknown_words(unknown);
    write_outputs(mf, o->out);
  });

  struct TrajOpts {
    std::string shape = "hello", out;
    int64_t frames = 196;
  };
  auto t = std::make_shared<TrajOpts>();
  auto* traj = app.add_subcommand("trajectory", "Write demo trajectory CSVs for `priormdm control`");
  traj->add_option("--shape", t->shape, "hello: the root walks a gently bending path while the left wrist writes \"hello\"")
      ->capture_default_str()
      ->check(CLI::IsMember({"hello"}));
  traj->add_option("--frames", t->frames, "Frames (20 fps)")->capture_default_str()->check(CLI::Range(10, 196));
  traj->add_option("--out", t->out, "Folder for root.csv and left_wrist.csv")->required();
  traj->callback([t] {
    std::filesystem::create_directories(t->out);
    const data::HelloPaths h = data::hello_paths(t->frames);
    const std::string root = t->out + "/root.csv", wrist = t->out + "/left_wrist.csv";
    data::write_trajectory_csv(root, h.root, true);
    data::write_trajectory_csv(wrist, h.left_wrist, false);
    std::printf("wrote %s\nwrote %s\n", root.c_str(), wrist.c_str());
  });
}

}  // namespace pm::cli
