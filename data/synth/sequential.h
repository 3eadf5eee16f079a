// Two-action clips of the procedural corpus ("a person bows and then jumps forward"), as HumanML3D
// has many: every other clip shows one action from rest to rest, so a prior trained on those alone
// has never seen one action turn into another inside a clip, which is what DoubleTake's handshakes
// ask of it. A sequential clip is a first action whose clip ends at rest, then a second one started where
// and facing the way the first one ended, cross-faded over kSequentialBlend frames, all within the
// corpus's 196 frames. `dataset synth --sequential N` adds N of them to the train split only.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "data/synth/families.h"
#include "data/synth/kinematics.h"

namespace pm::data::synth {

constexpr int64_t kSequentialBlend = 10;  // frames over which the first action fades into the second
// Frames of the other action beyond a cross-fade, drawn in [5, 20]: in the two-action clips'
// sub-clips (dataset synth --transitions) and on each side of a between clip.
constexpr int kOtherActionExtra[2] = {5, 20};

struct SequentialClip {
  Tensor joints;        // (T, 22, 3), T <= 196, world as the single clips (origin, facing +Z at frame 0)
  MotionLabel first, second;
  int64_t switch_frame = 0;  // the first frame of the cross-fade (the first action's length − blend)
};

// The first actions: every family but sit_down (a clip that ends seated cannot lead into a standing
// action). Its clip must end at rest (ends_at_rest): a locomotion is redrawn until it stops, so the
// corpus shows walks, jogs and runs that stop and turn into something else, as DoubleTake's middle
// intervals must.
const std::vector<std::string>& sequential_first_families();
// Whether the root stands still (horizontal speed at most kRestSpeed) over the last kRestFrames
// frames: the cross-fade's 10 and 5 before it.
constexpr int64_t kRestFrames = 15;
constexpr float kRestSpeed = 0.05f;  // m/s
bool ends_at_rest(const Tensor& joints);
// The second actions: families that start standing (all but stand_up).
const std::vector<std::string>& sequential_second_families();

// Sequential clip `index`: the pair of families is drawn from the clip's own stream, each action's
// clip from streams disjoint from the single clips', retried until the two fit in 196 frames.
SequentialClip generate_sequential_clip(uint64_t seed, int64_t index);

// n captions "<first> and then <second>", the second's subject dropped ("a man waves" -> "waves").
std::vector<std::string> make_sequential_captions(const SequentialClip& clip, Rng& rng, int n);

// Where join_actions places the second action: at the first's last frame (both at rest there), or
// at the cross-fade's first frame (both in motion: the overlapping frames are the same instants).
enum class JoinAnchor { kLastFrame, kBlendStart };

// The two actions' joints placed one after the other: `second` (starting at the origin facing +Z)
// is turned and moved to where `first` is on the anchor frame, facing its heading, and the last `blend`
// frames of `first` are cross-faded into the first `blend` frames of it (the root linearly, each bone
// turning between the two poses' directions at its own length, the frame lifted so that its lowest
// foot joint is the two poses' lowest, interpolated). (T1 + T2 − blend, 22, 3).
Tensor join_actions(const Tensor& first, const Tensor& second, int64_t blend,
                    JoinAnchor anchor = JoinAnchor::kLastFrame);

// Two-action clips of locomotions joined in motion ("a person jogs and then runs"), which the
// clips above never show (their first action ends at rest, and every corpus clip starts at rest):
// a walk, jog or run that keeps going, then one (the same gait or another) started at full speed,
// anchored at the cross-fade's start (JoinAnchor::kBlendStart), with both feet within 10 cm of
// where they were relative to the root in the middle of the cross-fade (the same phase). Clip `index` draws from streams disjoint from the other clips'.
const std::vector<std::string>& moving_join_families();
SequentialClip generate_moving_join_clip(uint64_t seed, int64_t index);

// An action between the ends of two others, captioned as that action alone: what a DoubleTake
// middle interval is asked to be. Its first frames are the last of another action (which came to
// rest) cross-faded into it, its last frames the start of a third one; the two-action clips and
// their sub-clips show another action at one end only. BABEL's items (spec §4.6) also have one
// transition each; these are ours.
struct BetweenClip {
  Tensor joints;  // (T, 22, 3), T <= 196, facing +Z at the origin on frame 0 once canonicalised
  MotionLabel before, action, after;
  int64_t action_start = 0;  // the first frame of the cross-fade into the action
  int64_t action_end = 0;    // the first frame of the cross-fade out of it
};
// The middle actions: families that start standing and end at rest standing (neither sit_down
// nor stand_up); a locomotion is redrawn until it stops, as a first action is.
const std::vector<std::string>& between_families();
// Between clip `index`: the neighbour before from sequential_first_families(), the action from
// between_families() (not the family of either neighbour), the one after from
// sequential_second_families(); the last kSequentialBlend + e0 frames of the first, the whole
// action, the first kSequentialBlend + e1 frames of the last, joined by join_actions. Streams are
// disjoint from every other clip's.
BetweenClip generate_between_clip(uint64_t seed, int64_t index);

// Seated between clips: actions next to a seated neighbour, which the clips above never show (a
// seated end cannot lead into a standing action), though DoubleTake's intervals have any
// neighbours. A quick change of posture (families.h's seated_change) joins the seated and the
// standing side, among the transition frames, as a neighbour's frames are. By index % 4:
//   0: sit_down between two standing actions, getting up again after it;
//   1: stand_up between two standing actions, sitting down quickly before it;
//   2: an action of between_families() after the end of a sit_down, getting up before it;
//   3: an action of between_families() before the start of a stand_up, sitting down after it.
// (A sit_down's last 15 to 30 frames, or a stand_up's first, may still hold the end of its own
// descent or the start of its rise.) [action_start, action_end) is the action clip's own frames up
// to the cross-fade out of it; the transition frames are [0, action_start + kSequentialBlend) and
// [action_end, T), as a between clip's. The other neighbours come from sequential_first_families() and
// sequential_second_families(), with 5 to 20 frames beyond their cross-fades, as a between clip's;
// no neighbour is the action's family. Streams are disjoint from every other clip's.
BetweenClip generate_seated_between_clip(uint64_t seed, int64_t index);

}  // namespace pm::data::synth
