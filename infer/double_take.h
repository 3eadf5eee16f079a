// DoubleTake (spec §4): sequential composition. A list of intervals, each with a prompt and a
// length, becomes one continuous motion from a prior trained on short clips, with no training.
//
//   first take   all K intervals in one batch (K rows on a canvas of N = max length frames), each
//                with its own text and CFG; after every denoising step each handshake of h frames is
//                cross-faded between the suffix of interval i−1 and the prefix of interval i,
//                τ = (1 − j/h)·x_{i−1}[L−h+j] + (j/h)·x_i[j], and written to both (§4.3).
//   second take  one unconditional row per transition, [mid_i | handshake | mid_{i+1} | 0], started
//                from q_sample at step (num_steps − 1 − skip) and inpainted with a soft mask (§4.4):
//                the code's mask by default (handshake kept hard, ramps 0.85 → 0 and 0 → 0.85 over
//                b frames beside it), or the paper's (ramps from m_hard down to m_soft, which also
//                covers the handshake).
//   stitch       interval 0 whole, then each interval without its first h frames (§4.4 step 7).
//
// Heading anchors (an option, `anchor_heading`, off by default: the original's code cross-fades
// the features as they are). HumanML3D's 6D rotation features carry the heading turned since a
// clip's first frame (data::shift_heading), and every interval is sampled as a clip of its own,
// facing +Z at its frame 0. So the same handshake frame has other rotation features in interval
// i−1, which may have turned by then, than in interval i, and the original cross-fade puts the
// turned rotations into interval i's prefix: after a turn in place the next interval starts from
// rotations no clip starts with (2-3 std out), and a run after it comes out at 4.2 m/s where the
// run alone goes at 2-3. With anchors:
//   - each handshake is cross-faded in interval i's frame: interval i−1's suffix turned by its
//     heading at the handshake's start, and the blend turned back for interval i−1. The rows are
//     noisy: the turn is applied to the step's clean estimate x̂0 and added to x_{t−1} scaled by
//     √ᾱ_{t−1}, the part of x_{t−1} that is signal;
//   - the second take turns mid_{i+1} into interval i's frame, and its output back;
//   - wherever frames before others changed their turning (the last step's blend, the
//     re-generated blends), the later frames' rotations are turned to match;
//   - the stitched features are turned into interval 0's frame, as joints_to_features gives them
//     for the whole motion.
// Only the 126 rotation features are turned; joints come from the positions. It breaks up the fast
// mode above but, on `eval doubletake`, not the accuracy gap (README), so it is not the default.
//
// A model with a transition embedding (trans_emb, DoubleTake's BABEL model, §4.3) is told which
// frames are handshakes: in the first take the flag is 1 on frames [0, h) of every interval but the
// first and [len_i − h, len_i) of every interval but the last; in the second take it is 0.
//
// Chunking: `max_rows` bounds the rows of one network forward (default 32; the built-in prior then
// needs about 0.25 GB plus 6.5 MB per interval, 0.8 GB for 10 minutes). The noise is drawn for the whole batch
// and each row's forward depends on that row alone, so any chunk size gives the same bits.
//
// Letters: K intervals, N canvas frames, F features, h handshake, b blend length.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "data/motion_file.h"
#include "nn/mdm.h"
#include "tensor/progress.h"

namespace pm::infer {

struct Interval {
  std::string text;
  int64_t frames = 0;  // including the handshakes shared with its neighbours
};

enum class SoftMask { kCode, kPaper };

struct DoubleTakeOptions {
  int64_t handshake = 20, blend = 10;
  int64_t skip_steps = 100;  // of the model's full process; scaled when sampling is respaced
  float guidance = 2.5f;     // first take only (the second take is unconditional)
  bool first_take = true;    // false (--second-take-only): no handshake blending in the first take
  bool second_take = true;   // false: --first-take-only
  SoftMask mask = SoftMask::kCode;
  bool anchor_heading = false;  // true: heading anchors for the rotation features (above; not in the original)
  float m_hard = 0.85f, m_soft = 0.0f;  // the ramp's ends (the paper's names; the code's values)
  int64_t steps = 0;     // respaced sampling steps (0: the model's default)
  int64_t max_rows = 32;  // rows per network forward (0: all); guided rows count twice
  uint64_t seed = 0;
  ProgressFn progress;
  Tensor* first_take_rows = nullptr;  // when set, receives the first take's rows (K, N, F), normalised
};

// The lengths DoubleTake uses: each clamped up to 2h + 2b + 10 (§4.2). Throws for lengths past the
// model's maximum, fewer than one interval, or an empty prompt.
std::vector<int64_t> double_take_lengths(const std::vector<Interval>& intervals, const DoubleTakeOptions& opt,
                                         int64_t max_frames);

// The denoising steps double_take runs for `intervals` intervals (the progress callback's total):
// the first take's, plus the second take's when it runs.
int64_t double_take_steps(const nn::Mdm& model, const DoubleTakeOptions& opt, int64_t intervals);

// The first take's transition flags for a trans_emb model (above), (K, N): 1 on the handshakes.
Tensor first_take_transition_flags(const std::vector<int64_t>& len, int64_t h, int64_t N);

// The first take's handshake cross-fade on rows x (K, N, F) with lengths len, in place (§4.3).
void blend_handshakes(Tensor& x, const std::vector<int64_t>& len, int64_t h);

// The same with heading anchors: x (K, N, F) are the rows after a step, x0_hat the step's clean
// estimate (both normalised with mean/std), signal = √ᾱ of x's noise level (1 for clean rows).
// Afterwards every feature but the rotations is identical in both copies of a handshake, and the
// rotations of interval i−1's copy are interval i's turned by interval i−1's heading there.
void blend_handshakes_anchored(Tensor& x, const Tensor& x0_hat, double signal, const std::vector<int64_t>& len,
                               int64_t h, const Tensor& mean, const Tensor& std);

// The second take's soft mask for one transition row of n2 frames whose handshake starts at m
// (mask 1 = keep the first take's frame).
std::vector<float> second_take_mask(int64_t n2, int64_t m, const DoubleTakeOptions& opt);

// The whole motion: one sample of Σ len_i − (K−1)·h frames, with /segment (the interval of each
// frame; a handshake belongs to the earlier interval) and /frame_kind (handshakes, and with the
// second take the b re-generated frames on each side as blends); texts = the K prompts.
data::MotionFile double_take(const nn::Mdm& model, const std::vector<Interval>& intervals, const DoubleTakeOptions& opt,
                             std::vector<std::string>* unknown = nullptr);

// Reads intervals from a prompt file in the original's formats: `.txt` (one prompt per line, each
// `default_frames` long) or `.csv` (a `text,length` header, then one row per interval, the length in
// frames including handshakes; texts may be double-quoted, with "" for a quote). Errors name the file
// and the line.
std::vector<Interval> read_prompt_file(const std::string& path, int64_t default_frames = 150);

}  // namespace pm::infer
