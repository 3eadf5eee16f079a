// `priormdm eval control` (issue 8): joint control measured with OmniControl's metrics (spec §6.4)
// on test-split control signals, at dense (every frame) and sparse (1, 2, 5 random keyframes)
// densities, for (a) the plain prior with inpainting (MDM, noise not filtered), (b) each fine-tuned
// single-joint model, (c) blends of fine-tuned models against the union of their signals, and
// optionally (d) each fine-tune with spatial guidance. Every method sees the same motions,
// captions, keyframes and seeds.
//
// Per method and density, over the controlled (joint, frame) pairs, with world positions from
// recover_from_ric (root_horizontal controls the pelvis, measured in xz since the model predicts the height):
//   traj err 50 / 20   fraction of motions with any controlled error above 0.5 m / 0.2 m
//   loc err 50         fraction of controlled positions with error above 0.5 m
//   avg err            mean error (m); per joint as well
//   foot skating       the mean foot_skating_ratio of the generated motions
//   accuracy           the evaluator's accuracy for the caption's action family
//   FID, diversity     the evaluator's, against the embeddings of the test motions the controls come from
// Gates: each fine-tune beats plain inpainting on its joint's average error (the mean over the
// densities), and each blend controls each of its joints within 1.5× of that joint's single
// model (mean over the densities).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "nn/mdm.h"
#include "tensor/progress.h"
#include "train/eval_prior.h"
#include "train/evaluator.h"

namespace pm::train {

struct ControlEvalOptions {
  std::string data;     // corpus folder: test split, families.txt
  int64_t motions = 32;  // test motions (control signals), one sample each
  std::vector<int64_t> densities = {0, 1, 2, 5};  // 0: dense (every frame); k: k random keyframes
  int64_t steps = 0;    // sampling steps (0: the models' default)
  float guidance = 2.5f;
  int64_t guidance_steps = 0;  // > 0: also each fine-tune with spatial guidance at the last N steps
  uint64_t seed = 0;
  ProgressFn progress;  // over sampling runs
};

struct ControlScores {
  double traj_err_50 = 0, traj_err_20 = 0, loc_err_50 = 0, avg_err = 0, foot_skating = 0, accuracy = 0;
  double fid = 0, diversity = 0;  // against the test reference set, as OmniControl's table reports them
  std::map<std::string, double> joint_err;  // avg err per controlled joint
};

struct ControlEvalRow {
  std::string method;              // inpaint, finetuned, blend, finetuned+guidance
  std::vector<std::string> masks;  // the controlled masks
  int64_t density = 0;
  ControlScores scores;
  double seconds = 0;
};

struct ControlEvalResult {
  int64_t motions = 0, steps = 0;
  std::vector<ControlEvalRow> rows;
  std::vector<Gate> gates;
  std::vector<std::string> control_models;  // as the user named them (for the JSON)
  nlohmann::json to_json() const;
  std::string table() const;
};

// A fine-tuned model with the mask it controls (its config's inpainting_mask).
struct ControlModel {
  std::string name;  // as the user named it (errors)
  const nn::Mdm* model = nullptr;
};

// prior: the plain prior (the inpainting baseline); singles: the fine-tunes, each for one joint or
// root; blends: lists of indices into singles.
ControlEvalResult evaluate_control(const nn::Mdm& prior, const std::vector<ControlModel>& singles,
                                   const std::vector<std::vector<int>>& blends, const Evaluator& evaluator,
                                   const ControlEvalOptions& opt);

}  // namespace pm::train
