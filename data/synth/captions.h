// Captions of the procedural corpus: varied English descriptions of a clip's label, from templates
// and synonym sets, and their HumanML3D token lines (`word/POS`, lemmatised like spaCy does for
// NOUN/VERB, "left" kept) from a small hand-written lexicon. Not a tagger for arbitrary text.
#pragma once

#include <string>
#include <vector>

#include "data/synth/families.h"
#include "data/synth/kinematics.h"

namespace pm::data::synth {

// n distinct captions of a single-person clip (n <= the number of templates; 3 in the corpus).
std::vector<std::string> make_captions(const MotionLabel& label, Rng& rng, int n);
// n distinct captions of a two-person interaction (5 in the corpus).
std::vector<std::string> make_pair_captions(const MotionLabel& label, Rng& rng, int n);
// "a/DET person/NOUN walk/VERB forward/ADV": lower-cased, punctuation dropped.
std::string token_line(const std::string& caption);
// Words of `caption` missing from the lexicon (tests keep this empty).
std::vector<std::string> unknown_words(const std::string& caption);
// The caption of the mirrored clip: "left" and "right" swapped, as HumanML3D does for M files.
std::string mirror_caption(const std::string& caption);

}  // namespace pm::data::synth
