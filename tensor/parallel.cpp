// Thread-count control for the OpenMP kernels.
#include "tensor/parallel.h"

#include <fstream>

#include "tensor/check.h"

namespace pm {

void set_num_threads(int n) {
  PM_CHECK(n >= 1, "set_num_threads: expected at least 1 thread, got ", n);
  omp_set_num_threads(n);
}

int num_threads() { return omp_get_max_threads(); }

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  for (std::string line; std::getline(in, line);)
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  return "unknown";
}

}  // namespace pm
