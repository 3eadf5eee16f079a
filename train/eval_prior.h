// `priormdm eval prior`: how good a text-to-motion prior is, measured with the evaluator
// (evaluator.h) on a corpus's test split, HumanAct12-style.
//
// Protocol. The test split's items are shuffled with the seed and split in two disjoint sets:
//   - the prompt set P (`prompts` items): each item's caption and length is one prompt, its real
//     motion one "real" sample;
//   - the reference set R (every other item): real motions, cropped as in training.
// For each prompt one motion is generated. Both the generated set and P's real motions are scored
// against R, so the real row is the ceiling that the generated row is compared with:
//   accuracy       the evaluator's top-1 for the prompt's family (families.txt);
//   FID            Fréchet distance to R's embeddings;
//   diversity      mean distance of `diversity_pairs` random pairs (the original: 300);
//   multimodality  `mm_prompts` prompts × `mm_repeats` samples, `mm_pairs` pairs within each prompt
//                  (the original: 30 repeats, 10 pairs); generated only;
//   foot skating   the mean foot_skating_ratio (data/metrics.h) over the motions' valid frames.
// Gates (issue 5): generated accuracy >= 80 %, FID <= 5 × the real-versus-real FID, foot skating
// <= 1.5 × the real motions'. Sampling plants feet when opt.foot asks (infer/foot_guidance.h; the
// command line's default).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "data/humanml_dataset.h"
#include "infer/foot_guidance.h"
#include "nn/mdm.h"
#include "tensor/progress.h"
#include "train/evaluator.h"

namespace pm::train {

struct PriorEvalOptions {
  std::string data;          // corpus folder: test split, families.txt
  int64_t prompts = 256;     // size of the prompt set P
  int64_t mm_prompts = 16, mm_repeats = 10, mm_pairs = 10;
  int64_t diversity_pairs = 300;
  int64_t steps = 0;         // sampling steps (0: the model's default, infer::default_sampling_steps)
  float guidance = 2.5f;
  int64_t batch = 32;        // prompts per sampling batch (each is two rows with guidance)
  uint64_t seed = 0;
  infer::FootGuidanceOptions foot;  // foot planting while sampling (from_step 0: off)
  ProgressFn progress;       // over generated samples
};

struct SetScores {
  int64_t count = 0;
  double accuracy = 0, fid = 0, diversity = 0, foot_skating = 0;
  double multimodality = -1;  // -1: not measured (real motions have one sample per prompt)
};

struct Gate {
  std::string name;
  double value = 0, limit = 0;  // value must be >= limit when `at_least`, else <= limit
  bool at_least = false;
  bool strict = false;  // value must beat the limit (> or <), not only reach it
  bool passed() const {
    return at_least ? (strict ? value > limit : value >= limit) : (strict ? value < limit : value <= limit);
  }
};

// The gates as printed lines ("gate <name> <value> <= <limit>  pass") and as a JSON array.
std::string gates_table(const std::vector<Gate>& gates);
nlohmann::json gates_json(const std::vector<Gate>& gates);

struct PriorEvalResult {
  SetScores real, generated;
  int64_t reference = 0;                   // size of R
  int64_t steps = 0;                       // sampling steps used
  int64_t plant_feet = 0;                  // of them, the last ones that planted feet
  std::vector<std::string> unknown_words;  // prompt words outside the model's vocabulary
  std::vector<Gate> gates;
  double seconds = 0;                      // wall time of the sampling
  nlohmann::json to_json() const;
  std::string table() const;               // the printed report
};

PriorEvalResult evaluate_prior(const nn::Mdm& model, const Evaluator& evaluator, const PriorEvalOptions& opt);

// Dataset items as raw (un-normalised) features (N, T, F) with their lengths, captions and names,
// each drawn with `rng` as in training (a random caption and crop).
struct RealSet {
  Tensor features;
  std::vector<int64_t> lengths;
  std::vector<std::string> captions, names;
};
RealSet real_set(const data::HumanMLDataset& ds, const std::vector<int64_t>& indices, Generator& rng);

// Scores of one set of motions (un-normalised features (N, T, F) with lengths) against reference
// embeddings; `labels` are the expected class per motion. Shared with the other `eval` commands.
// `predicted`, when set, receives the evaluator's class for each motion.
SetScores score_set(const Evaluator& evaluator, const Tensor& features, const std::vector<int64_t>& lengths,
                    const std::vector<int64_t>& labels, const Tensor& reference, int64_t diversity_pairs, uint64_t seed,
                    std::vector<int64_t>* predicted = nullptr);

}  // namespace pm::train
