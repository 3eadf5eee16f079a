// Test helper: a fixture base whose suite shares one tiny prior (D 32, 2 layers, built-in text
// encoder) trained for 3 steps on a tiny corpus (tiny_corpus.h): enough for shapes, layouts,
// determinism and error paths of the samplers, in a second.
#pragma once

#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <string>

#include "nn/mdm.h"
#include "support/tiny_corpus.h"
#include "train/train_prior.h"

namespace pm::testing {

class TinyPriorSuite : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::filesystem::temp_directory_path() / ("pm_tiny_prior_" + std::to_string(::getpid()));
    write_tiny_corpus((dir_ / "data").string(), 8);
    train::PriorTrainOptions o;
    o.data = (dir_ / "data").string();
    o.out = (dir_ / "m.h5").string();
    o.model.latent_dim = 32, o.model.layers = 2, o.model.heads = 2, o.model.ff_size = 48, o.model.clip_dim = 16;
    o.batch = 4;
    o.steps = 3;
    train::train_prior(o);
    model_ = nn::load_mdm(o.out).release();
    model_->eval();
  }
  static void TearDownTestSuite() {
    delete model_;
    model_ = nullptr;
    std::filesystem::remove_all(dir_);
  }
  static inline std::filesystem::path dir_;
  static inline nn::Mdm* model_ = nullptr;
};

}  // namespace pm::testing
