// Checkpoints: the round trip, the on-disk layout other tools rely on, the strict key/shape check,
// rejected files, and the atomic save (a failed save leaves the previous file and no temporaries).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "support/expect.h"
#include "support/temp_dir.h"
#include "nn/checkpoint.h"
#include "tensor/hdf5.h"
#include "tensor/random.h"
#include "tensor/tensor.h"

namespace pm {
namespace {

using testing::contains;

using testing::error_of;

namespace fs = std::filesystem;
using nn::Checkpoint;

class CheckpointIO : public testing::TempDirTest {
 protected:
  // Everything in the scratch directory, to prove a save left no temporaries behind.
  std::vector<std::string> entries() const {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(dir())) out.push_back(e.path().filename().string());
    std::sort(out.begin(), out.end());
    return out;
  }
};


bool same_bits(const Tensor& a, const Tensor& b) {
  return a.shape() == b.shape() && std::memcmp(a.data(), b.data(), sizeof(float) * a.numel()) == 0;
}

// A miniature MDM: the real key names, small widths (d = 8, F = 5, one layer).
Checkpoint tiny_mdm(uint64_t seed) {
  Generator gen(seed);
  Checkpoint c;
  auto add = [&](const std::string& k, const Shape& s) { c.state_dict.emplace_back(k, Tensor::randn(s, gen)); };
  add("sequence_pos_encoder.pe", Shape{16, 1, 8});
  add("embed_timestep.time_embed.0.weight", Shape{8, 8});
  add("embed_timestep.time_embed.0.bias", Shape{8});
  add("input_process.poseEmbedding.weight", Shape{8, 5});
  add("seqTransEncoder.layers.0.self_attn.in_proj_weight", Shape{24, 8});
  add("seqTransEncoder.layers.0.self_attn.in_proj_bias", Shape{24});
  add("output_process.poseFinal.weight", Shape{5, 8});
  c.config = {{"arch", "trans_enc"}, {"latent_dim", 8},     {"layers", 1},         {"cond_mask_prob", 0.1},
              {"dataset", "humanml"}, {"diffusion_steps", 50}, {"noise_schedule", "cosine"},
              {"sigma_small", true},  {"heads", 4},          {"ff_size", 16},       {"dropout", 0.1},
              {"activation", "gelu"}, {"njoints", 263},      {"nfeats", 1},         {"data_rep", "hml_vec"},
              {"cond_mode", "text"},  {"clip_dim", 512}};
  return c;
}

std::vector<std::pair<std::string, Shape>> shapes_of(const Checkpoint& c) {
  std::vector<std::pair<std::string, Shape>> out;
  for (const auto& [k, t] : c.state_dict) out.emplace_back(k, t.shape());
  return out;
}

const Tensor& find(const std::vector<std::pair<std::string, Tensor>>& v, const std::string& key) {
  for (const auto& [k, t] : v)
    if (k == key) return t;
  throw Error("test: no key " + key);
}

TEST_F(CheckpointIO, RoundTripStateDictConfigOptimizerAndStep) {
  Checkpoint c = tiny_mdm(1);
  Generator gen(2);
  c.optimizer.emplace_back("exp_avg.embed_timestep.time_embed.0.weight", Tensor::randn(Shape{8, 8}, gen));
  c.optimizer.emplace_back("lr", Tensor::scalar(1e-4f));
  c.step = 600000;
  const std::string p = path("model.h5");
  nn::save_checkpoint(p, c);
  EXPECT_EQ(entries(), (std::vector<std::string>{"model.h5"}));

  Checkpoint back = nn::load_checkpoint(p);
  ASSERT_EQ(back.state_dict.size(), c.state_dict.size());
  for (size_t i = 1; i < back.state_dict.size(); ++i)  // comes back sorted by key
    EXPECT_LT(back.state_dict[i - 1].first, back.state_dict[i].first);
  for (const auto& [k, t] : c.state_dict) EXPECT_TRUE(same_bits(find(back.state_dict, k), t)) << k;
  EXPECT_EQ(back.config, c.config);
  ASSERT_EQ(back.optimizer.size(), 2u);
  for (const auto& [k, t] : c.optimizer) EXPECT_TRUE(same_bits(find(back.optimizer, k), t)) << k;
  EXPECT_EQ(back.step, 600000);
  EXPECT_NO_THROW(nn::check_state_dict(shapes_of(c), back, p));

  // The layout a PyTorch-side converter writes: flat dotted names, config as a JSON string.
  h5::File f = h5::File::open(p);
  EXPECT_TRUE(f.list_groups("/state_dict").empty());
  EXPECT_EQ(f.shape("/state_dict/seqTransEncoder.layers.0.self_attn.in_proj_weight"), (Shape{24, 8}));
  EXPECT_EQ(f.dtype("/state_dict/sequence_pos_encoder.pe"), "float32");
  EXPECT_EQ(nlohmann::json::parse(f.get_attr<std::string>("/", "config"))["latent_dim"], 8);
  EXPECT_EQ(f.get_attr<int64_t>("/", "step"), 600000);
}

TEST_F(CheckpointIO, NoOptimizerAndNoStepWriteNothingForThem) {
  Checkpoint c = tiny_mdm(3);
  const std::string p = path("m.h5");
  nn::save_checkpoint(p, c);
  h5::File f = h5::File::open(p);
  EXPECT_FALSE(f.exists("/optimizer"));
  EXPECT_FALSE(f.has_attr("/", "step"));
  Checkpoint back = nn::load_checkpoint(p);
  EXPECT_TRUE(back.optimizer.empty());
  EXPECT_EQ(back.step, -1);
}

TEST_F(CheckpointIO, StrictCheckReportsEveryProblemInOneError) {
  Checkpoint c;
  c.state_dict.emplace_back("input_process.poseEmbedding.weight", Tensor::zeros(Shape{512, 250}));
  c.state_dict.emplace_back("embed_text.bias", Tensor::zeros(Shape{512}));
  c.state_dict.emplace_back("clip_model.positional_embedding", Tensor::zeros(Shape{77, 512}));
  c.state_dict.emplace_back("sequence_pos_encoder.pe", Tensor::zeros(Shape{5000, 1, 256}));
  const std::vector<std::pair<std::string, Shape>> expected = {
      {"input_process.poseEmbedding.weight", Shape{512, 263}},
      {"embed_text.bias", Shape{512}},
      {"output_process.poseFinal.weight", Shape{263, 512}},
      {"output_process.poseFinal.bias", Shape{263}},
      {"sequence_pos_encoder.pe", Shape{5000, 1, 512}},
      {"embed_timestep.sequence_pos_encoder.pe", Shape{5000, 1, 512}},
  };
  const std::vector<std::string> optional = {"sequence_pos_encoder.pe", "embed_timestep.sequence_pos_encoder.pe"};
  const std::string e = error_of([&] { nn::check_state_dict(expected, c, "model.h5", optional); });
  EXPECT_TRUE(contains(e, "model.h5: state dict does not match the model (2 missing keys, 1 unexpected key, "
                          "2 shape mismatches)"))
      << e;
  EXPECT_TRUE(contains(e, "missing keys: output_process.poseFinal.weight, output_process.poseFinal.bias")) << e;
  EXPECT_TRUE(contains(e, "unexpected keys: clip_model.positional_embedding")) << e;
  EXPECT_TRUE(contains(e, "input_process.poseEmbedding.weight: expected [512, 263], got [512, 250]")) << e;
  // An optional key may be absent, but when present its shape still counts.
  EXPECT_FALSE(contains(e, "embed_timestep.sequence_pos_encoder.pe")) << e;
  EXPECT_TRUE(contains(e, "sequence_pos_encoder.pe: expected [5000, 1, 512], got [5000, 1, 256]")) << e;
  // Without the optional list the absent buffer is missing too.
  EXPECT_TRUE(contains(error_of([&] { nn::check_state_dict(expected, c, "model.h5"); }), "3 missing keys"));
}

TEST_F(CheckpointIO, StrictCheckCapsLongListings) {
  Checkpoint c;
  std::vector<std::pair<std::string, Shape>> expected;
  for (int i = 0; i < 30; ++i) expected.emplace_back("layers." + std::to_string(i) + ".weight", Shape{2});
  const std::string e = error_of([&] { nn::check_state_dict(expected, c, "m.h5"); });
  EXPECT_TRUE(contains(e, "30 missing keys")) << e;
  EXPECT_TRUE(contains(e, "layers.19.weight, and 10 more")) << e;
  EXPECT_FALSE(contains(e, "layers.20.weight")) << e;
}

TEST_F(CheckpointIO, LoadRejectsFilesThatAreNotCheckpoints) {
  auto write = [&](const std::string& name, auto&& fill) {
    h5::File f = h5::File::create(path(name));
    fill(f);
    return path(name);
  };
  auto expect_msg = [&](const std::string& p, const std::string& part) {
    const std::string e = error_of([&] { nn::load_checkpoint(p); });
    EXPECT_TRUE(contains(e, p)) << e;
    EXPECT_TRUE(contains(e, part)) << e;
  };
  auto with_weights = [](h5::File& f) { f.write("/state_dict/a.weight", Tensor::ones(Shape{2})); };

  expect_msg(write("no_sd.h5", [](h5::File& f) { f.set_attr("/", "config", "{}"); }), "no group /state_dict");
  expect_msg(write("no_config.h5", with_weights), "no root attribute 'config'");
  expect_msg(write("bad_json.h5",
                   [&](h5::File& f) {
                     with_weights(f);
                     f.set_attr("/", "config", "{\"arch\": trans_enc}");
                   }),
             "root attribute 'config' is not valid JSON: [json.exception.parse_error");
  expect_msg(write("array.h5",
                   [&](h5::File& f) {
                     with_weights(f);
                     f.set_attr("/", "config", "[1, 2]");
                   }),
             "root attribute 'config' is a JSON array, expected an object");
  expect_msg(write("int_config.h5",
                   [&](h5::File& f) {
                     with_weights(f);
                     f.set_attr("/", "config", int64_t{3});
                   }),
             "attribute 'config' on / has type int64, expected string");
  expect_msg(write("int_weight.h5",
                   [](h5::File& f) {
                     f.write_int64("/state_dict/a.weight", {1}, Shape{1});
                     f.set_attr("/", "config", "{}");
                   }),
             "dataset /state_dict/a.weight has type int64, expected float32");
  expect_msg(write("nested.h5",
                   [](h5::File& f) {
                     f.write("/state_dict/a/weight", Tensor::ones(Shape{1}));
                     f.set_attr("/", "config", "{}");
                   }),
             "/state_dict holds groups (a/");

  const std::string text = path("notes.h5");
  std::ofstream(text) << "not a checkpoint\n";
  expect_msg(text, "is not an HDF5 file (or is truncated)");
  expect_msg(path("absent.h5"), "no such file");

  const std::string good = path("good.h5");
  nn::save_checkpoint(good, tiny_mdm(4));
  fs::resize_file(good, fs::file_size(good) / 2);
  expect_msg(good, "is not an HDF5 file (or is truncated)");
}

TEST_F(CheckpointIO, SaveIntoMissingDirectoryThrowsAndLeavesNothing) {
  const std::string p = path("no/such/dir/model.h5");
  const std::string e = error_of([&] { nn::save_checkpoint(p, tiny_mdm(5)); });
  EXPECT_TRUE(contains(e, "save_checkpoint: could not write " + p)) << e;
  EXPECT_TRUE(contains(e, "does not exist")) << e;
  EXPECT_TRUE(entries().empty());
}

TEST_F(CheckpointIO, BadArgumentsAreRejectedBeforeAnyFileIsWritten) {
  const std::string p = path("m.h5");
  Checkpoint c = tiny_mdm(6);
  c.state_dict.emplace_back("layers/0.weight", Tensor::ones(Shape{1}));
  EXPECT_TRUE(contains(error_of([&] { nn::save_checkpoint(p, c); }), "cannot save key 'layers/0.weight'"));
  c = tiny_mdm(6);
  c.optimizer.emplace_back("", Tensor::ones(Shape{1}));
  EXPECT_TRUE(contains(error_of([&] { nn::save_checkpoint(p, c); }), "cannot save key ''"));
  c = tiny_mdm(6);
  c.config = nlohmann::json::array();
  EXPECT_TRUE(contains(error_of([&] { nn::save_checkpoint(p, c); }), "config must be a JSON object, got array"));
  EXPECT_TRUE(entries().empty());
}

// Failures in the middle of writing the temporary file, and at the final rename: the previous
// checkpoint must survive byte for byte and no temporary may remain.
TEST_F(CheckpointIO, FailedSaveLeavesThePreviousCheckpointIntact) {
  const std::string p = path("model.h5");
  const Checkpoint v1 = tiny_mdm(7);
  nn::save_checkpoint(p, v1);
  const auto size_v1 = fs::file_size(p);

  Checkpoint undefined = tiny_mdm(8);
  undefined.state_dict.insert(undefined.state_dict.begin() + 3, {"embed_text.weight", Tensor()});
  std::string e = error_of([&] { nn::save_checkpoint(p, undefined); });
  EXPECT_TRUE(contains(e, "could not write " + p + " (any previous file there is unchanged)")) << e;
  EXPECT_TRUE(contains(e, "/state_dict/embed_text.weight: the tensor is undefined")) << e;

  Checkpoint duplicate = tiny_mdm(9);
  duplicate.state_dict.push_back(duplicate.state_dict.front());
  e = error_of([&] { nn::save_checkpoint(p, duplicate); });
  EXPECT_TRUE(contains(e, "/state_dict/sequence_pos_encoder.pe: it already exists")) << e;

  Checkpoint bad_utf8 = tiny_mdm(10);  // the config serialiser itself throws, after the tensors
  bad_utf8.config["text"] = std::string("\xff\xfe");
  EXPECT_THROW(nn::save_checkpoint(p, bad_utf8), Error);

  EXPECT_EQ(entries(), (std::vector<std::string>{"model.h5"}));
  EXPECT_EQ(fs::file_size(p), size_v1);
  Checkpoint back = nn::load_checkpoint(p);
  for (const auto& [k, t] : v1.state_dict) EXPECT_TRUE(same_bits(find(back.state_dict, k), t)) << k;

  // The target is a directory: everything is written, then the rename fails.
  const std::string d = path("model_dir.h5");
  fs::create_directory(d);
  fs::path marker = fs::path(d) / "keep";
  std::ofstream(marker) << "x";
  e = error_of([&] { nn::save_checkpoint(d, v1); });
  EXPECT_TRUE(contains(e, "could not write " + d)) << e;
  EXPECT_TRUE(fs::is_directory(d));
  EXPECT_TRUE(fs::exists(marker));
  EXPECT_EQ(entries(), (std::vector<std::string>{"model.h5", "model_dir.h5"}));
}

TEST_F(CheckpointIO, SuccessfulSaveReplacesTheOldFileWhole) {
  const std::string p = path("model.h5");
  Checkpoint big = tiny_mdm(11);
  Generator gen(12);
  for (int i = 0; i < 40; ++i)
    big.state_dict.emplace_back("extra." + std::to_string(i) + ".weight", Tensor::randn(Shape{64, 64}, gen));
  big.step = 5;
  nn::save_checkpoint(p, big);

  Checkpoint small = tiny_mdm(13);
  small.config["latent_dim"] = 16;
  nn::save_checkpoint(p, small);
  EXPECT_EQ(entries(), (std::vector<std::string>{"model.h5"}));
  Checkpoint back = nn::load_checkpoint(p);
  EXPECT_EQ(back.state_dict.size(), small.state_dict.size());  // nothing of the old file survives
  for (const auto& [k, t] : small.state_dict) EXPECT_TRUE(same_bits(find(back.state_dict, k), t)) << k;
  EXPECT_EQ(back.config["latent_dim"], 16);
  EXPECT_EQ(back.step, -1);
  EXPECT_NO_THROW(nn::check_state_dict(shapes_of(small), back, p));
}

}  // namespace
}  // namespace pm
