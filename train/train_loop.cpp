// See train_loop.h.
#include "train/train_loop.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "tensor/check.h"

namespace pm::train {

void write_log(const std::string& path, const std::vector<std::pair<int64_t, double>>& rows, bool append) {
  std::ofstream f(path, append ? std::ios::app : std::ios::trunc);
  PM_CHECK(f.good(), "train: cannot write the loss log ", path);
  if (!append) f << "step,loss\n";
  for (const auto& [s, l] : rows) f << s << "," << l << "\n";
}

std::vector<std::pair<int64_t, double>> read_log(const std::string& path, int64_t up_to) {
  std::vector<std::pair<int64_t, double>> rows;
  std::ifstream f(path);
  std::string line;
  std::getline(f, line);  // header
  while (std::getline(f, line)) {
    std::istringstream ss(line);
    int64_t s = 0;
    char comma = 0;
    double l = 0;
    if (ss >> s >> comma >> l && s <= up_to) rows.emplace_back(s, l);
  }
  return rows;
}

ResumePoint resume_point(const char* what, const std::string& path, const nn::Checkpoint& ck) {
  PM_CHECK(ck.step >= 0, what, ": ", path, " has no training step to resume from");
  PM_CHECK(!ck.optimizer.empty(), what, ": ", path, " has no optimizer state (a packed checkpoint?); resume from the "
           "training checkpoint itself");
  return {ck.step, read_log(path + ".loss.csv", ck.step)};
}

void check_resume_settings(const char* what, const std::string& path, const nlohmann::json& stored,
                           const nlohmann::json& now) {
  if (!stored.is_object()) return;
  std::string diffs;
  for (const auto& [key, value] : stored.items()) {
    if (!now.contains(key) || now[key] == value) continue;
    // JSON keeps 1e-4 as a double either way; compare numbers as numbers (64 == 64.0).
    if ((value.is_number_float() || now[key].is_number_float()) && value.is_number() && now[key].is_number() &&
        value.get<double>() == now[key].get<double>())
      continue;
    std::string flag = key;
    for (char& c : flag)
      if (c == '_') c = '-';
    diffs += "\n  --" + flag + ": the run used " + value.dump() + ", this run asks for " + now[key].dump();
  }
  PM_CHECK(diffs.empty(), what, ": cannot resume ", path, " with other settings than it was started with (the run "
           "would not continue exactly):", diffs, "\nPass the run's settings, or start a fresh run without --resume.");
}

void finish_step(const char* what, int64_t step, double loss, int64_t steps, int64_t save_every,
                 std::vector<std::pair<int64_t, double>>& pending, const ProgressFn& progress,
                 const std::function<void(int64_t)>& save) {
  PM_CHECK(std::isfinite(loss), what, ": the loss became ", loss, " at step ", step);
  pending.emplace_back(step, loss);
  if (progress) {
    char info[48];
    std::snprintf(info, sizeof info, "loss %.4f", loss);
    progress(step, steps, info);
  }
  if (step % save_every == 0 || step == steps) save(step);
}

}  // namespace pm::train
