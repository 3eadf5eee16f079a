// Training the evaluator's motion classifier on a corpus's action families (families.txt: one
// "<clip id> <family>" line per clip), with the same data pipeline as the prior. Its embedding is
// the feature space of FID, diversity and multimodality (`priormdm eval prior`).
#pragma once

#include <map>
#include <memory>
#include <string>

#include "nn/motion_classifier.h"
#include "tensor/progress.h"

namespace pm::train {

// families.txt of a corpus folder: clip id -> family. Errors name the file and line.
std::map<std::string, std::string> read_families(const std::string& path);
// The family of a dataset item named `name` (a clip id, or <letter>_<id> for a sub-clip); throws
// naming `where` (the families file) when the clip is not listed.
const std::string& family_of(const std::map<std::string, std::string>& families, const std::string& name,
                             const std::string& where);

struct ClassifierTrainOptions {
  std::string data;   // corpus folder with families.txt
  std::string out;    // checkpoint (.h5)
  nn::ClassifierConfig model;  // classes are filled from families.txt
  int64_t batch = 64, steps = 2000, save_every = 500;
  double lr = 3e-4;
  uint64_t seed = 0;
  ProgressFn progress;
};

struct ClassifierResult {
  double loss = 0, val_accuracy = 0;
};

ClassifierResult train_classifier(const ClassifierTrainOptions& opt);
// Loads a classifier checkpoint in eval mode; `config`, when given, receives the checkpoint's whole
// config (with the "normalization" it was trained with).
std::unique_ptr<nn::MotionClassifier> load_classifier(const std::string& path, nlohmann::json* config = nullptr);

}  // namespace pm::train
