// Pieces every training loop shares: counter-based random streams per step (so a resumed run
// draws exactly what a straight run would), and the CSV loss log that survives a resume.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "tensor/progress.h"
#include "tensor/random.h"

namespace pm::train {

// Independent counter streams of one seed: stream s of step k starts at counter (k·8 + s)·2^32.
inline Generator stream(uint64_t seed, int64_t step, int s) {
  Generator g(seed);
  g.set_state(seed, (static_cast<uint64_t>(step) * 8 + static_cast<uint64_t>(s)) << 32);
  return g;
}

enum Stream { kData = 0, kTimestep = 1, kNoise = 2, kDropout = 3, kOtherNoise = 4 };

// Appends rows to a `step,loss` CSV (or starts it, with the header, when append is false).
void write_log(const std::string& path, const std::vector<std::pair<int64_t, double>>& rows, bool append);
// The rows of an existing log up to step `up_to` (the rows after it belong to a lost future).
std::vector<std::pair<int64_t, double>> read_log(const std::string& path, int64_t up_to);

// The end of training step `step` with `loss`: throws if the loss is not finite (naming `what`),
// queues the log row, reports progress ("loss 0.1234"), and calls save(step) every save_every
// steps and at the last one.
void finish_step(const char* what, int64_t step, double loss, int64_t steps, int64_t save_every,
                 std::vector<std::pair<int64_t, double>>& pending, const ProgressFn& progress,
                 const std::function<void(int64_t)>& save);

}  // namespace pm::train
