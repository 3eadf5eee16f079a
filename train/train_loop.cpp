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
