// See progress.h.
#include "cli/progress.h"

#include <unistd.h>

#include <cmath>

namespace pm::cli {

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "?";
  const long t = std::lround(s);
  char buf[32];
  if (t >= 3600)
    std::snprintf(buf, sizeof buf, "%ldh%02ldm", t / 3600, (t / 60) % 60);
  else if (t >= 60)
    std::snprintf(buf, sizeof buf, "%ldm%02lds", t / 60, t % 60);
  else
    std::snprintf(buf, sizeof buf, "%lds", t);
  return buf;
}

Progress::Progress(std::string label, std::FILE* out, int tty)
    : label_(std::move(label)), out_(out), tty_(tty < 0 ? ::isatty(::fileno(out)) != 0 : tty != 0),
      start_(Clock::now()), last_(start_) {}

std::string Progress::render(const std::string& label, int64_t done, int64_t total, double seconds,
                             const std::string& info, bool bar, int64_t fresh) {
  const double frac = total > 0 ? static_cast<double>(done) / static_cast<double>(total) : 0.0;
  const double rate = seconds > 0 ? static_cast<double>(fresh < 0 ? done : fresh) / seconds : 0.0;
  const double eta = rate > 0 ? static_cast<double>(total - done) / rate : NAN;
  char rate_s[32];
  if (rate >= 10 || rate == 0)
    std::snprintf(rate_s, sizeof rate_s, "%.0f/s", rate);
  else if (rate >= 0.1)
    std::snprintf(rate_s, sizeof rate_s, "%.2f/s", rate);
  else
    std::snprintf(rate_s, sizeof rate_s, "%.1fs each", 1.0 / rate);
  std::string line = label + " ";
  if (bar) {
    constexpr int kWidth = 28;
    const int filled = static_cast<int>(frac * kWidth);
    line += "[" + std::string(filled, '#') + std::string(kWidth - filled, '.') + "] ";
  }
  char body[160];
  std::snprintf(body, sizeof body, "%3.0f%% %lld/%lld  %s  elapsed %s  ETA %s", 100.0 * frac,
                static_cast<long long>(done), static_cast<long long>(total), rate_s, format_duration(seconds).c_str(),
                done >= total ? "0s" : format_duration(eta).c_str());
  line += body;
  if (!info.empty()) line += "  " + info;
  return line;
}

void Progress::update(int64_t done, int64_t total, const std::string& info) {
  done_ = done, total_ = total, info_ = info;
  const auto now = Clock::now();
  if (first_done_ < 0) {  // rates count from the first update: a resumed run's earlier work is not in them
    first_done_ = done;
    start_ = now;
  }
  const double since = std::chrono::duration<double>(now - last_).count();
  // A bar redraws at most 10 times a second; plain lines come every 5 s (and at the end).
  if (printed_ && done < total && since < (tty_ ? 0.1 : 5.0)) return;
  last_ = now;
  const double secs = std::chrono::duration<double>(now - start_).count();
  const std::string line = render(label_, done, total, secs, info, tty_, done - first_done_);
  if (tty_)
    std::fprintf(out_, "\r%s\033[K", line.c_str());
  else
    std::fprintf(out_, "%s\n", line.c_str());
  std::fflush(out_);
  printed_ = true;
  if (done >= total) finish();
}

void Progress::finish() {
  if (finished_) return;
  finished_ = true;
  if (tty_ && printed_) std::fprintf(out_, "\n");
  std::fflush(out_);
}

}  // namespace pm::cli
