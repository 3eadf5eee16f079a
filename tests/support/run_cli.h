// Test helper: runs the built priormdm executable with arguments and captures what it printed.
#pragma once

#include <cstdlib>
#include <fstream>
#include <iterator>
#include <string>

namespace pm::testing {

// Runs `priormdm args` with stdout and stderr sent to `log`; returns the exit status and fills
// `out` with what was printed.
inline int run_priormdm(const std::string& args, const std::string& log, std::string& out) {
  const int rc = std::system((std::string(PM_BINARY_DIR) + "/priormdm " + args + " > " + log + " 2>&1").c_str());
  std::ifstream in(log);
  out.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return rc;
}

}  // namespace pm::testing
