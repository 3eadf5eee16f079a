// `priormdm eval doubletake`: the original's DoubleTake protocol where it applies (spec §4.7), with
// the evaluator of evaluator.h in place of the T2M networks.
//
// The corpus's test items are shuffled with the seed and packed into `sequences` long sequences of
// `intervals` prompts each (the original: 32), each with its caption and its clip's length clamped
// up to 2h + 2b + 10. Three methods run on the same prompts and seeds:
//   naive        independent samples (no handshake blending, no second take), stitched alike;
//   first_take   the first take only;
//   double_take  both takes.
// Intervals: each interval's own frames without handshakes, scored with score_set (eval_prior.h)
// against its own prompt's family and, for FID, against the test items not used as prompts.
// Transitions: the handshake plus margin/2 frames on each side (60 frames for h 20, margin 40):
// peak jerk and area under jerk (data/metrics.h, max over joints) and the foot skating ratio,
// averaged over transitions. The real row gives the same numbers for the prompts' own motions and
// for random windows of the same length inside real clips.
// The table ends with the middle intervals' accuracy by family, for the families any method misses.
// Gates (issue 6): double_take's mean peak jerk at most half of naive's, and its interval accuracy
// at most 5 points below naive's.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "infer/double_take.h"
#include "nn/mdm.h"
#include "tensor/progress.h"
#include "train/eval_prior.h"
#include "train/evaluator.h"

namespace pm::train {

struct DoubleTakeEvalOptions {
  std::string data;            // corpus folder: test split, families.txt
  int64_t sequences = 4;       // long sequences per method
  int64_t intervals = 32;      // prompts per sequence
  int64_t margin = 40;         // transition window: the handshake and margin/2 frames each side
  int64_t diversity_pairs = 300;
  infer::DoubleTakeOptions dt;  // handshake, blend, skip, guidance, steps, max_rows, seed
  // Score every interval (and the real and reference motions) as the clip its joints show: each
  // is re-derived from its joints by features_from_joints before the evaluator reads it. Not the
  // original's (false), which scores the sampled features themselves, including the rotations,
  // joint velocities and foot contacts that no output joint depends on.
  bool score_from_joints = false;
  std::string dump;            // if set, each method's long motions go to DUMP/<method>_<sequence>.h5
  ProgressFn progress;
};

struct MethodScores {
  std::string method;
  SetScores intervals;  // accuracy, FID, diversity, foot skating of the intervals
  // Accuracy of the first and last interval of each sequence (one handshake each) and of the
  // others (two handshakes): where the first take's cross-fade costs accuracy, it shows here.
  double accuracy_ends = 0, accuracy_middle = 0;
  // The middle intervals by their prompt's family, to see which actions lose and to what.
  struct FamilyScore {
    int64_t count = 0;
    std::map<std::string, int64_t> mistaken_for;  // predicted family -> intervals
    int64_t right() const {
      int64_t wrong = 0;
      for (const auto& [name, n] : mistaken_for) wrong += n;
      return count - wrong;
    }
  };
  std::map<std::string, FamilyScore> middle_by_family;
  std::vector<int8_t> right;  // per interval, in prompt order (sequence-major): 1 if the evaluator agrees
  int64_t transitions = 0;
  double peak_jerk = 0, area_under_jerk = 0, transition_skating = 0;  // transition means
  double seconds = 0;   // sampling wall time
};

// A method's accuracy minus a baseline's on the same intervals, with the half-width of its normal
// 95 % interval from the paired per-interval differences (1.96 · sd / √n, sd with n − 1): the
// methods score the same prompts, so pairing removes the prompts' own difficulty from the noise.
struct PairedDifference {
  int64_t count = 0;
  double difference = 0, half_width_95 = 0;  // fractions (0.05 is 5 points)
};
PairedDifference paired_difference(const std::vector<int8_t>& method, const std::vector<int8_t>& baseline);

struct DoubleTakeEvalResult {
  MethodScores real;  // prompts' own motions; transitions: random windows inside real clips
  std::vector<MethodScores> methods;  // naive, first_take, double_take
  std::vector<Gate> gates;
  nlohmann::json settings;  // what the run used: sequences, intervals, handshake, blend, skip, soft mask, ...
  // Method i's accuracy against naive's (methods[0]), paired by interval (naive's own is 0 ± 0).
  PairedDifference vs_naive(size_t i) const;
  nlohmann::json to_json() const;
  std::string table() const;
};

// Each row of raw features (N, T, F) with its length re-derived from the joints it shows
// (`--score-from-joints`): its joints (recover_from_ric, which reads only the root and position
// features) made a clip of their own by joints_to_features, as the corpus makes its clips (the
// floor at the lowest joint over the row's frames, origin and facing at its first frame). The
// rotations, joint velocities and foot contacts then agree with the positions, whatever the
// sampler's carried in over a handshake (the rotations: the heading turned in frames before the
// row). n joints give n − 1 rows, so each row loses its last frame (lengths must be at least 2);
// the rest stays zero. Reads `feats` only, and rebinds it to a new tensor. F must be 263.
void features_from_joints(Tensor& feats, std::vector<int64_t>& lengths);

DoubleTakeEvalResult evaluate_double_take(const nn::Mdm& model, const Evaluator& evaluator,
                                          const DoubleTakeEvalOptions& opt);

// `priormdm eval pool-doubletake`: several draws' `--json` files pooled into one larger draw. Each
// method's intervals are concatenated across the files, in the files' order, and its accuracy and
// paired difference from naive's (paired_difference) come from all of them. Every file must hold
// the same methods, naive first, with their per-interval `right` lists.
struct PooledDoubleTake {
  struct Method {
    std::string method;
    std::vector<int8_t> right;
    double accuracy() const;
  };
  std::vector<std::string> files;
  bool score_from_joints = false;  // the files' scoring (all alike: a mix is refused)
  std::vector<Method> methods;  // naive first
  PairedDifference vs_naive(size_t i) const;
  nlohmann::json to_json() const;
  std::string table() const;
};
PooledDoubleTake pool_double_take(const std::vector<std::string>& json_files);

}  // namespace pm::train
