// Pieces every training loop shares: counter-based random streams per step (so a resumed run
// draws exactly what a straight run would), and the CSV loss log that survives a resume.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "nn/checkpoint.h"
#include "tensor/progress.h"
#include "tensor/random.h"

namespace pm::train {

// Independent counter streams of one seed: stream s of step k starts at counter (k·8 + s)·2^32.
inline Generator stream(uint64_t seed, int64_t step, int s) {
  Generator g(seed);
  g.set_state(seed, (static_cast<uint64_t>(step) * 8 + static_cast<uint64_t>(s)) << 32);
  return g;
}

enum Stream { kData = 0, kTimestep = 1, kNoise = 2, kDropout = 3, kOtherNoise = 4, kKeyframes = 5 };

// Appends rows to a `step,loss` CSV (or starts it, with the header, when append is false).
void write_log(const std::string& path, const std::vector<std::pair<int64_t, double>>& rows, bool append);
// The rows of an existing log up to step `up_to` (the rows after it belong to a lost future).
std::vector<std::pair<int64_t, double>> read_log(const std::string& path, int64_t up_to);

// Where a resumed run picks up: the checkpoint's step (throws naming `what` and `path` when it has
// none) and the loss log's rows up to it.
struct ResumePoint {
  int64_t step = 0;
  std::vector<std::pair<int64_t, double>> log_rows;
};
ResumePoint resume_point(const char* what, const std::string& path, const nn::Checkpoint& ck);

// A resumed run must use the settings it was started with, or it would not continue exactly.
// `stored` is the record in the checkpoint (only its keys are compared, so an older record checks
// what it holds), `now` this run's settings. Throws listing every difference as a flag
// ("--batch: the run used 64, this run asks for 16").
void check_resume_settings(const char* what, const std::string& path, const nlohmann::json& stored,
                           const nlohmann::json& now);

// The end of training step `step` with `loss`: throws if the loss is not finite (naming `what`),
// queues the log row, reports progress ("loss 0.1234"), and calls save(step) every save_every
// steps and at the last one.
void finish_step(const char* what, int64_t step, double loss, int64_t steps, int64_t save_every,
                 std::vector<std::pair<int64_t, double>>& pending, const ProgressFn& progress,
                 const std::function<void(int64_t)>& save);

}  // namespace pm::train
