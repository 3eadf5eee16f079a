// See train_classifier.h.
#include "train/train_classifier.h"

#include <fstream>
#include <set>
#include <sstream>

#include "data/humanml_dataset.h"
#include "nn/checkpoint.h"
#include "nn/optim.h"
#include "tensor/ops.h"

namespace pm::train {

std::map<std::string, std::string> read_families(const std::string& path) {
  std::ifstream f(path);
  PM_CHECK(f.good(), "cannot read ", path, " (a corpus from `priormdm dataset synth` has one)");
  std::map<std::string, std::string> out;
  std::string line;
  for (int64_t n = 1; std::getline(f, line); ++n) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::istringstream ss(line);
    std::string id, family, extra;
    PM_CHECK(ss >> id >> family && !(ss >> extra), path, ":", n, ": expected '<clip id> <family>', got '", line, "'");
    out[id] = family;
  }
  PM_CHECK(!out.empty(), path, ": no clips listed");
  return out;
}

const std::string& family_of(const std::map<std::string, std::string>& fam, const std::string& name, const std::string& where) {
  auto it = fam.find(name);
  if (it == fam.end() && name.size() > 2 && name[1] == '_') it = fam.find(name.substr(2));
  PM_CHECK(it != fam.end(), where, ": clip ", name, " has no family");
  return it->second;
}

namespace {

double accuracy(const nn::MotionClassifier& m, const data::HumanMLDataset& ds, const std::map<std::string, std::string>& fam,
                const std::string& where) {
  NoGradGuard no_grad;
  Generator rng(7);
  int64_t correct = 0, total = 0;
  for (int64_t at = 0; at < ds.size(); at += 64) {
    std::vector<int64_t> idx;
    for (int64_t i = at; i < std::min(ds.size(), at + 64); ++i) idx.push_back(i);
    const data::HumanMLDataset::Batch b = ds.sample_batch(idx, rng);
    const Tensor logits = m.forward(b.motion, b.lengths);
    const IndexTensor pred = argmax(logits, 1);
    for (size_t k = 0; k < idx.size(); ++k)
      correct += pred.values[k] == m.class_index(family_of(fam, b.names[k], where)), ++total;
  }
  return total ? static_cast<double>(correct) / static_cast<double>(total) : 0.0;
}
}  // namespace

ClassifierResult train_classifier(const ClassifierTrainOptions& opt) {
  const std::string fam_path = opt.data + "/families.txt";
  const auto fam = read_families(fam_path);
  std::set<std::string> classes;
  for (const auto& [id, f] : fam) {
    PM_CHECK(f.find('+') == std::string::npos, "train classifier: ", fam_path, " lists clip ", id, " as '", f,
             "', a clip of several actions (dataset synth --sequential, --between or --seated); the classifier learns one action "
             "per clip: train it on a corpus written without them");
    classes.insert(f);
  }
  data::HumanMLDataset train_ds(opt.data, "train"), val_ds(opt.data, "val");
  PM_CHECK(train_ds.size() >= opt.batch, "train classifier: ", opt.data, " has ", train_ds.size(),
           " training items, fewer than one batch of ", opt.batch);
  nn::ClassifierConfig c = opt.model;
  c.classes.assign(classes.begin(), classes.end());
  Generator init(opt.seed + 1);
  nn::MotionClassifier model(c, init);
  Generator drop(opt.seed + 2);
  model.set_generator(&drop);
  nn::FlatParameters flat = nn::flatten_parameters(model);
  nn::AdamWOptions ao;
  ao.lr = opt.lr;
  nn::AdamW adam(flat, ao);
  auto save = [&](int64_t step) {
    nn::Checkpoint ck;
    ck.state_dict = model.state_dict();
    ck.config = c.to_json();
    ck.config["normalization"] = {{"mean", train_ds.mean().to_vector()}, {"std", train_ds.std_dev().to_vector()}};
    ck.step = step;
    nn::save_checkpoint(opt.out, ck);
  };
  ClassifierResult r;
  const int64_t per_epoch = train_ds.size() / opt.batch;
  for (int64_t step = 0; step < opt.steps; ++step) {
    const std::vector<int64_t> order = train_ds.epoch_order(opt.seed, step / per_epoch);
    Generator rng(opt.seed * 1000003 + static_cast<uint64_t>(step));
    const auto b = train_ds.sample_batch(
        std::span<const int64_t>(order.data() + (step % per_epoch) * opt.batch, opt.batch), rng);
    std::vector<int64_t> labels;
    for (const auto& n : b.names) labels.push_back(model.class_index(family_of(fam, n, fam_path)));
    model.train();
    flat.zero_grad();
    Tensor loss = nn::cross_entropy(model.forward(b.motion, b.lengths), labels);
    loss.backward();
    adam.step();
    r.loss = loss.item();
    if (opt.progress) {
      char info[48];
      std::snprintf(info, sizeof info, "loss %.4f", r.loss);
      opt.progress(step + 1, opt.steps, info);
    }
    if ((step + 1) % opt.save_every == 0 || step + 1 == opt.steps) save(step + 1);
  }
  model.eval();
  r.val_accuracy = accuracy(model, val_ds, fam, fam_path);
  return r;
}

std::unique_ptr<nn::MotionClassifier> load_classifier(const std::string& path, nlohmann::json* config) {
  nn::Checkpoint ck = nn::load_checkpoint(path);
  if (config) *config = ck.config;
  Generator init(0);
  auto m = std::make_unique<nn::MotionClassifier>(nn::ClassifierConfig::from_json(ck.config), init);
  m->load_state_dict(ck.state_dict, {}, path);
  m->eval();
  return m;
}

}  // namespace pm::train
