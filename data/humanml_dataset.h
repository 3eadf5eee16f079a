// The HumanML3D dataset reader (spec §3.5; the original's Text2MotionDatasetV2): split files,
// new_joint_vecs/<id>.npy features (T, 263), texts/<id>.txt captions with sub-clips, the length
// filter, the crop to a multiple of unit_length, normalisation, zero padding and the batch collate.
// Also the seeded integer draws and the epoch shuffle that every reader here uses.
// Not here: the evaluator's GloVe/POS embedding of tokens, the (min, max) num_frames mode, text-only
// loading, and worker threads (items are cheap: one crop and copy of pre-normalised frames).
//
// Dimension letters: B batch, T frames, F features (263).
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm::data {

// ---------------------------------------------------------------------------------------------
// Seeded draws. Only pm::Generator's 64-bit words are used, so a seed gives the same sequence on
// every platform and standard library (std::uniform_int_distribution and std::shuffle do not).

// Uniform in [0, n), unbiased (rejection of the 2^64 mod n lowest words). n must be > 0.
uint64_t uniform_below(Generator& rng, uint64_t n);
// A permutation of [0, n) by Fisher–Yates. Epoch e draws from counters starting at e·2^40 of the
// seed's stream, so epochs are independent and any epoch can be recomputed alone.
std::vector<int64_t> shuffled_indices(int64_t n, uint64_t seed, int64_t epoch);

// ---------------------------------------------------------------------------------------------
// Captions.

// One line of texts/<id>.txt: `caption#tok/POS tok/POS ...#start#end`, times in seconds, and
// optionally (ours; the original's split('#') ignores it) a fifth field naming the frames of the
// clip that belong to a neighbouring action, not to the caption: `transition=` and space-separated
// `from:to` ranges, frame numbers of the whole clip, `to` exclusive (`#transition=0:25 110:130`);
// any other fifth field is ignored. A trans_emb model is trained
// with those frames flagged, as DoubleTake's BABEL model is with BABEL's transitions (§4.6).
struct TextLine {
  std::string caption;
  std::vector<std::string> tokens;  // split on single spaces, as the original's split(' ')
  // Start and end in seconds, kept as double: the sub-clip bounds int(start·20) must truncate exactly
  // as Python's float arithmetic does. NaN is read as 0, as the original does.
  double start = 0.0, end = 0.0;
  std::vector<std::pair<int64_t, int64_t>> transition;  // [from, to) frame ranges of the clip
  bool whole_clip() const { return start == 0.0 && end == 0.0; }
};

// Parses one line (surrounding whitespace ignored; fields after the fourth are ignored, as the
// original's split('#') does, but for a fifth `transition=...`). Throws naming `where` for fewer
// than four fields, a time that is not a number, or a transition range that is not `from:to` with
// 0 <= from < to. The caption parser the fuzz target drives.
TextLine parse_text_line(std::string_view line, const std::string& where);
// Every non-blank line of a caption file; `where` is the file, errors add the line number. Throws
// for a file with no caption at all.
std::vector<TextLine> parse_text_file(std::string_view contents, const std::string& where);
// Reads a whole text file; throws naming it when it cannot be opened.
std::string read_text_file(const std::string& path);

// ---------------------------------------------------------------------------------------------
// The dataset.

struct HumanMLOptions {
  int64_t min_len = 40;             // clips (and sub-clips) shorter than this are skipped (24 for KIT)
  int64_t max_len = 200;            // ... and those this long or longer (exclusive bound)
  int64_t max_motion_length = 196;  // items are zero-padded to this many frames
  int64_t unit_length = 4;          // crop lengths are multiples of this
  int64_t fps = 20;                 // converts caption times to frames
  int64_t max_text_len = 20;        // tokens kept before sos/eos/unk padding (to max_text_len + 2)
  std::string mean_path;            // empty: <root>/Mean.npy
  std::string std_path;             // empty: <root>/Std.npy
  uint64_t seed = 0;                // the letters of sub-clip names (<letter>_<id>)
};

class HumanMLDataset {
 public:
  struct Item {
    Tensor motion;  // (max_motion_length, F), normalised; frames >= length are zero
    Tensor transition;  // (max_motion_length): 1 on the crop's frames in the caption's transition ranges
    int64_t length = 0;
    std::string caption;
    std::vector<std::string> tokens;  // sos/OTHER, up to max_text_len tokens, eos/OTHER, unk/OTHER padding
    int64_t sent_len = 0;             // tokens before the unk padding (sos and eos included)
    std::string name;
  };
  struct Batch {
    Tensor motion;                 // (B, max_motion_length, F), frames-major
    Tensor mask;                   // (B, max_motion_length): 1 for frames < length, else 0
    Tensor transition;             // (B, max_motion_length): the items' transition flags
    std::vector<int64_t> lengths;  // (B)
    std::vector<std::string> texts;
    std::vector<std::string> tokens;  // each item's tokens joined by '_', as t2m_collate does
    std::vector<std::string> names;
  };

  // Loads <root>/<split>.txt, then for each id new_joint_vecs/<id>.npy and (for clips passing the
  // length filter) texts/<id>.txt. Errors name the file: a missing split or feature file, a
  // feature file that is not (T, 263), an empty or malformed caption file, bad Mean/Std.
  HumanMLDataset(const std::string& root, const std::string& split, const HumanMLOptions& opt = {});

  int64_t size() const { return static_cast<int64_t>(items_.size()); }
  const HumanMLOptions& options() const { return opt_; }
  // Items are ordered by length (stable), as the original sorts them.
  const std::string& name(int64_t index) const;
  int64_t length(int64_t index) const;  // frames before cropping
  const std::vector<TextLine>& texts(int64_t index) const;
  const Tensor& mean() const { return mean_; }  // (F)
  const Tensor& std_dev() const { return std_; }  // (F)

  // One training item: a random caption, the length cropped to a multiple of unit_length (to
  // ⌊L/u⌋·u with probability 2/3, to (⌊L/u⌋ − 1)·u with 1/3, for unit_length < 10), a random offset.
  Item get(int64_t index, Generator& rng) const;
  Batch sample_batch(std::span<const int64_t> indices, Generator& rng) const;
  // The item order of one epoch (shuffle=True); batches are consecutive slices, the last partial
  // one dropped (drop_last=True): size() / batch_size of them.
  std::vector<int64_t> epoch_order(uint64_t seed, int64_t epoch) const { return shuffled_indices(size(), seed, epoch); }

 private:
  struct Record {
    int64_t clip = 0;   // index into clips_
    int64_t begin = 0;  // first frame in the clip
    int64_t length = 0;
    std::string name;
    std::vector<TextLine> texts;
  };
  const Record& record(int64_t index) const;

  HumanMLOptions opt_;
  Tensor mean_, std_;
  std::vector<Tensor> clips_;  // each (T, F), already normalised
  std::vector<Record> items_;
};

HumanMLDataset::Batch collate(const std::vector<HumanMLDataset::Item>& items);

// Pads tokens as the original's __getitem__ does: [sos, up to max_len tokens, eos, unk...] to
// max_len + 2 entries. Returns the tokens and sets *sent_len to the count before the unk padding.
std::vector<std::string> pad_tokens(const std::vector<std::string>& tokens, int64_t max_len, int64_t* sent_len);

// (x − mean) / std for every frame of a (T, F) tensor, in place; mean and std are (F).
void normalize_frames(Tensor& frames, const Tensor& mean, const Tensor& std);
// Reads and checks a Mean or Std file: F float values, all finite; for Std also all > 0.
Tensor read_stat(const std::string& path, bool is_std);

}  // namespace pm::data
