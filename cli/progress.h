// Progress display for long runs: on a terminal, one redrawn bar with rate and ETA; otherwise
// (a log file, CI) plain lines at most every few seconds and at the end.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

#include "tensor/progress.h"

namespace pm::cli {

class Progress {
 public:
  // tty: -1 detects from `out`; 0 or 1 forces plain lines or the bar.
  Progress(std::string label, std::FILE* out = stderr, int tty = -1);
  void update(int64_t done, int64_t total, const std::string& info = "");
  // Prints the final state (and the newline after a bar).
  void finish();
  ProgressFn callback() {
    return [this](int64_t d, int64_t t, const std::string& i) { update(d, t, i); };
  }
  // One line of the display, as drawn for `done` of `total` after `seconds`, of which `fresh`
  // units were done in those seconds (tested directly).
  static std::string render(const std::string& label, int64_t done, int64_t total, double seconds,
                            const std::string& info, bool bar, int64_t fresh = -1);

 private:
  using Clock = std::chrono::steady_clock;
  std::string label_;
  std::FILE* out_;
  bool tty_;
  Clock::time_point start_, last_;
  int64_t done_ = 0, total_ = 0;
  int64_t first_done_ = -1;  // the first update's count: a resumed run's rate counts only new work
  std::string info_;
  bool printed_ = false, finished_ = false;
};

// "1h02m", "3m05s", "12s".
std::string format_duration(double seconds);

}  // namespace pm::cli
