// See common.h.
#include "bench/common.h"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>

#include "tensor/check.h"
#include "tensor/parallel.h"

namespace pm::bench {


void add_context() {
  benchmark::AddCustomContext("priormdm_threads", std::to_string(num_threads()));
  benchmark::AddCustomContext("priormdm_cpu", cpu_model());
#ifdef PM_GIT_COMMIT
  benchmark::AddCustomContext("priormdm_commit", PM_GIT_COMMIT);
#endif
}

void check_close(const float* got, const float* want, long n, double tol, const std::string& what) {
  double max_err = 0.0, max_ref = 1e-30;
  for (long i = 0; i < n; ++i) {
    max_err = std::max(max_err, std::abs(static_cast<double>(got[i]) - want[i]));
    max_ref = std::max(max_ref, std::abs(static_cast<double>(want[i])));
  }
  PM_CHECK(max_err / max_ref <= tol, what, ": result check failed before timing: max error ", max_err,
           " relative to max |ref| ", max_ref, " exceeds ", tol);
}

}  // namespace pm::bench
