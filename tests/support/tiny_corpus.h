// Test helper: a tiny HumanML3D-layout folder (smooth random 263-d clips, captions with token
// lines, splits, Mean/Std), so training and evaluation can run end to end in a test.
#pragma once

#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "data/npy.h"
#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm::testing {

// Writes `clips` clips of 40..(40 + 4·clips) frames into dir (created), all in the train split.
inline void write_tiny_corpus(const std::string& dir, int clips, uint64_t seed = 1) {
  namespace fs = std::filesystem;
  fs::create_directories(fs::path(dir) / "new_joint_vecs");
  fs::create_directories(fs::path(dir) / "texts");
  const char* words[] = {"walks", "runs", "jumps", "waves"};
  std::ofstream split(fs::path(dir) / "train.txt");
  Generator g(seed);
  for (int c = 0; c < clips; ++c) {
    char id[16];
    std::snprintf(id, sizeof id, "%06d", c);
    const int64_t T = 40 + 4 * c;
    Tensor x = Tensor::empty(Shape{T, 263});
    Tensor phase = Tensor::rand(Shape{263}, g);
    for (int64_t t = 0; t < T; ++t)
      for (int64_t f = 0; f < 263; ++f)
        x.data()[t * 263 + f] = std::sin(0.1f * static_cast<float>(t) * (1 + c % 4) + 6.28f * phase.data()[f]);
    data::write_npy((fs::path(dir) / "new_joint_vecs" / (std::string(id) + ".npy")).string(), x);
    std::ofstream txt(fs::path(dir) / "texts" / (std::string(id) + ".txt"));
    txt << "a person " << words[c % 4] << "#a/DET person/NOUN " << words[c % 4] << "/VERB#0.0#0.0\n";
    txt << "someone " << words[c % 4] << " around#someone/PRON " << words[c % 4] << "/VERB around/ADV#0.0#0.0\n";
    split << id << "\n";
  }
  data::write_npy((fs::path(dir) / "Mean.npy").string(), Tensor::zeros(Shape{263}));
  data::write_npy((fs::path(dir) / "Std.npy").string(), Tensor::ones(Shape{263}));
}

}  // namespace pm::testing
