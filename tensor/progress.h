// The progress callback that long-running library work (training, sampling, corpus synthesis)
// reports through. Libraries only call it; the CLI renders it (cli/progress.h).
#pragma once

#include <cstdint>
#include <functional>
#include <string>

namespace pm {

// done of total units; `info` is a short status such as "loss 0.0412". May be empty.
using ProgressFn = std::function<void(int64_t done, int64_t total, const std::string& info)>;

}  // namespace pm
