// The two-person reader for 3DPW converted to the HumanML3D format (spec §5.3, §5.5; the
// original's PW3D_Text2MotionDatasetV2), and the "canon" frame that carries each person's initial
// pose: its encoding from the 9-vector, its decoding to a rotation and translation, and the
// placement of person 1 relative to person 0 that the original applies after recover_from_ric.
// Not here: recover_from_ric itself (motion_repr.h) and the evaluation metrics.
//
// Dimension letters: B batch, T frames, F features (263), J joints (22).
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "data/motion_file.h"
#include "data/quaternion.h"
#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm::data {

// ---------------------------------------------------------------------------------------------
// The canon frame. A person's canon 9-vector holds a 6D rotation (entries 0–5) and a translation
// (6–8). The frame keeps entries [0, 2, 6, 8] divided by 10, zero-padded to F, and is prepended to
// the motion as frame 0 without mean/std normalisation.

constexpr int kCanonValues = 4;    // entries of the canon frame that carry data
constexpr float kCanonScale = 10;  // the frame stores the 9-vector's entries divided by this
constexpr double kSideMargin = 0.2;  // metres; TwoPersonOptions::order_by_side

// pytorch3d's rotation_6d_to_matrix: Gram–Schmidt on the two 3-vectors, the results as the
// matrix's rows (b1; b2; b1 × b2). Row-major 3×3. Degenerate inputs give zero rows, not NaN, as
// torch's normalize (eps 1e-12) does.
std::array<float, 9> rotation_6d_to_matrix(const std::array<float, 6>& d6);

struct CanonPose {
  std::array<float, 9> rotation;     // row-major R
  std::array<float, 3> translation;  // t = (c2, 0, c3)
};

// (9) canon vector -> (F) canon frame.
Tensor encode_canon(const Tensor& canon9);
// A canon frame with values c0..c3 first (an (F) frame or a model's prediction) -> the 9-vector the
// original rebuilds, [10·c0, 0, 10·c1, 0, 1, 0, 10·c2, 0, 10·c3].
std::array<float, 9> decode_canon_vector(const Tensor& frame);
// The same frame as a rotation (rotation_6d_to_matrix of the first 6) and translation.
CanonPose decode_canon(const Tensor& frame);

// Places person 1 relative to person 0: p1 <- (R0 · R1ᵀ) · p1 + (t1 − t0) for every joint of
// p1_joints (T, J, 3), with R and t decoded from the two canon frames. Returns a new (T, J, 3).
// (Spec §10 item 5: the convention is the original code's; some ground-truth pairs come out
// back to back with it.)
Tensor place_person1(const Tensor& p1_joints, const Tensor& canon0, const Tensor& canon1);

// A person's root at one frame, as recover_root gives it from un-normalised features: the yaw
// quaternion r[k] and the position (y: the root height).
struct RootPose {
  Quat rotation;
  std::array<double, 3> position{};
};

// The canon frames (F each) of a window that starts at frame k of a pair whose own canon frames
// (at its frame 0) are canon0 and canon1; root0 and root1 are the persons' roots at frame k. Ours:
// the original crops windows anywhere in a sequence but always gives them the sequence's frame-0
// canon, though a window's decoded persons start at the origin facing +z from frame k, so with
// anyone who has moved or turned by then, the frame places the pair wrongly. Here, with
// M = R0·R1ᵀ, d = t1 − t0 (the pair's placement), A_p = qinv(r_p[k]) as a matrix and x_p the
// root's ground position at k, the window's placement is M' = A0ᵀ·M·A1, d' = A0ᵀ·(M·x1 + d − x0);
// person 0 keeps its rotation numbers and the pair its centre (t0 + t1)/2, so R1' = M'ᵀ·R0 and
// t0', t1' = centre ∓ d'/2. With k = 0 (identity root, origin) these are the pair's own frames.
// Decoding the window's two persons and placing person 1 with them gives the whole placed
// sequence's frames from k, moved rigidly (tested).
std::array<Tensor, 2> canon_frames_at(const Tensor& canon0, const Tensor& canon1, const RootPose& root0,
                                      const RootPose& root1);

// The same pair with its persons in the other order: frames for (person 1, person 0) whose
// placement is the inverse of the pair's. With M = R0·R1ᵀ and d = t1 − t0, the new person 0 takes
// R1 and the new person 1 R0 (so M' = Mᵀ), d' = −Mᵀ·d, and the pair keeps its centre; then
// place_person1 maps x to Mᵀ·(x − d), the pair moved rigidly (tested). Swapping twice gives the
// frames back.
std::array<Tensor, 2> swap_canon_frames(const Tensor& canon0, const Tensor& canon1);

// Where place_person1 puts person 1's root when it starts at the origin, across person 0's first
// heading: the x of d = t1 − t0 in metres (person 0 faces +z at its first frame). For two persons
// facing the same way, swapping them negates it; facing each other, it does not change.
double side_offset(const Tensor& canon0, const Tensor& canon1);

// A chain of pairs (ours, for groups of P > 2): link k = 1..L places person k relative to person
// k − 1 through the link's own two canon frames (links[k − 1][0] for person k − 1, [1] for person
// k). Returns L + 1 canon frames (kCanonValues values each) for the star placement that
// place_person1 and persons_to_motion_file do: person 0 the identity pose at the origin, person k
// the links composed, so place_person1(x, out[0], out[k]) = place_1(place_2(… place_k(x))) with
// place_j = place_person1(·, links[j − 1][0], links[j − 1][1]) (tested). One link gives a frame
// pair that places person 1 exactly as the link does.
std::vector<Tensor> chain_canons(const std::vector<std::array<Tensor, 2>>& links);

// TwoPersonOptions::order_by_side for one pair's frames: swaps them (swap_canon_frames) where that
// moves person 1 to person 0's +x side by more than kSideMargin, and says whether it did (the
// caller then swaps the persons' motions too).
bool order_by_side(std::array<Tensor, 2>& canon);

// ---------------------------------------------------------------------------------------------
// The dataset.

enum class TwoPersonMode {
  prefix,  // a random crop of exactly prefix_frames frames, no padding: 1 + 80 frames
  text,    // length uniform in [min_text_frames, min(max_motion_length, T)], a multiple of
           // unit_length, zero-padded: 1 + 196 frames; a random one of the captions
};

struct TwoPersonOptions {
  TwoPersonMode mode = TwoPersonMode::prefix;
  int64_t replicas = 1000;  // each sequence appears this many times per epoch
  int64_t prefix_frames = 80;
  int64_t min_text_frames = 80;
  int64_t max_motion_length = 196;
  int64_t unit_length = 4;
  int64_t captions = 5;  // required per sequence in train and validation
  bool mirrored = true;  // also load <seq>_p0_M / _p1_M where present (they share <seq>_p0.txt)
  int64_t max_sequences = 0;  // keep the first N sequences by name, with their mirrors (0: all)
  // Ours (false: the original): each item's canon frames describe the persons at the window's
  // first frame (canon_frames_at), not at the sequence's.
  bool canon_at_crop = false;
  // Ours (false: the original): swap an item's persons where that moves person 1 further to person
  // 0's +x side (side_offset grows by more than kSideMargin: for a pair facing the same way, where
  // person 1 stands more than kSideMargin / 2 to the -x side), so that a pair side by side, which the
  // corpus (and its mirrors) puts either way round, comes in one order. Pairs whose side does not
  // change with the order (facing each other, or in line) keep the files' order.
  bool order_by_side = false;
  // Ours (false: the original, whose text windows start at a random frame): text mode only, every
  // window starts at the sequence's first frame (its length still random), as text-to-two-person
  // sampling starts an interaction from its beginning.
  bool text_from_start = false;
  std::string mean_path;  // empty: <root>/Mean.npy (the HumanML3D statistics)
  std::string std_path;   // empty: <root>/Std.npy
  // Given (F each): used instead of any file. A model's own normalisation: the block must see data
  // normalised as its prior's training data was (the original uses the HumanML3D statistics).
  Tensor mean, std;
};

class TwoPersonDataset {
 public:
  struct Item {
    Tensor motion;        // (1 + T, F): the current person, canon frame first, then normalised frames
    Tensor other_motion;  // (1 + T, F): the other person, same frames
    int64_t length = 0;   // 1 + frames (the canon frame counts), as pw3d_collate's lengths
    int person_id = 0;    // which file (p0 or p1) is the current person (with order_by_side: which of the two in the item's order)
    std::string caption;  // empty where the sequence has none (the test split)
    std::string name;     // the sequence, e.g. "downtown_walking_00" or "..._M"
  };
  struct Batch {
    Tensor motion;        // (B, 1 + T, F)
    Tensor other_motion;  // (B, 1 + T, F)
    Tensor mask;          // (B, 1 + T): 1 for frames < length
    std::vector<int64_t> lengths;
    std::vector<int> person_ids;
    std::vector<std::string> texts;
    std::vector<std::string> names;
  };

  // Loads new_joint_vecs/<split>/<seq>_p{0,1}[_M].npy, canon_data/<split>/<same>.npy and
  // text/<split>/<seq>_p0.txt for each split ("train", "validation", "test"). Errors name the
  // file: a missing split folder or partner file, a bad shape, unequal person lengths, a canon
  // file without 9 values, a caption count other than `captions` (train and validation).
  // Sequences shorter than the mode's minimum cannot be sampled and are skipped (skipped()).
  TwoPersonDataset(const std::string& root, const std::vector<std::string>& splits, const TwoPersonOptions& opt = {});

  int64_t num_sequences() const { return static_cast<int64_t>(seqs_.size()); }
  int64_t size() const { return num_sequences() * opt_.replicas; }
  int64_t skipped() const { return skipped_; }
  const TwoPersonOptions& options() const { return opt_; }
  const std::string& sequence_name(int64_t seq) const;
  int64_t sequence_length(int64_t seq) const;
  const std::vector<std::string>& captions(int64_t seq) const;
  // Person p's whole motion (T, F), normalised, and its canon frame (F).
  const Tensor& motion(int64_t seq, int person) const;
  const Tensor& canon_frame(int64_t seq, int person) const;
  // Both persons' canon frames for a window starting at frame `offset` (canon_frames_at; at 0 the
  // sequence's own frames), whatever canon_at_crop says.
  std::array<Tensor, 2> canon_frames(int64_t seq, int64_t offset) const;
  const Tensor& mean() const { return mean_; }
  const Tensor& std_dev() const { return std_; }

  // Item `index` is sequence index % num_sequences(). Draws: the current person, then the crop
  // (and for text mode the length; with text_from_start no start is drawn), then the caption.
  // The canon frames are the sequence's, or with canon_at_crop the window's.
  Item get(int64_t index, Generator& rng) const;
  Batch sample_batch(std::span<const int64_t> indices, Generator& rng) const;
  std::vector<int64_t> epoch_order(uint64_t seed, int64_t epoch) const;

 private:
  struct Sequence {
    std::string name;
    Tensor motion[2];  // (T, F) each, normalised
    Tensor canon[2];   // (F) each, the encoded canon frames
    std::vector<RootPose> root[2];  // each person's root per frame (recover_root, un-normalised)
    std::vector<std::string> captions;
  };
  const Sequence& sequence(int64_t seq) const;

  TwoPersonOptions opt_;
  Tensor mean_, std_;
  std::vector<Sequence> seqs_;
  int64_t skipped_ = 0;
};

TwoPersonDataset::Batch collate(const std::vector<TwoPersonDataset::Item>& items);

// ---------------------------------------------------------------------------------------------
// Persons to a motion file.

// Model-space persons stacked as (P·S, 1+T, F), rows [p·S, (p+1)·S) person p's, frame 0 the canon
// frame, the rest normalised with mean/std -> a motion file with P persons: features denormalised,
// joints by recover_from_ric, every person p > 0 placed relative to person 0 (place_person1 with
// the canon frames), /canon the 4 canon numbers of each person.
MotionFile persons_to_motion_file(const Tensor& z, int64_t persons, const Tensor& mean, const Tensor& std,
                                  std::vector<std::string> texts);

// The dataset's sequences (with mirrors or not) as a two-person motion file of their first
// `frames` frames; shorter ones are left out. Texts: the first caption, or the name where none.
MotionFile pairs_motion_file(const TwoPersonDataset& ds, int64_t frames, bool mirrors = false);

}  // namespace pm::data
