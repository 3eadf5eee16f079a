// Threading for the kernels: OpenMP, with static partitions of independent work. Every kernel
// computes each output element with a fixed operation order, so results are bit-identical for any
// thread count. Nested calls (a kernel inside a parallel region) run serially.
#pragma once

#include <cstdint>
#include <string>

#include <omp.h>

namespace pm {

void set_num_threads(int n);
int num_threads();
// The CPU's model name (/proc/cpuinfo), for reports and benchmark context.
std::string cpu_model();

// Calls f(begin, end) on disjoint chunks covering [0, n). Chunks hold at least `grain` items, and
// a range smaller than 2 * grain runs on the calling thread.
template <class F>
void parallel_for(int64_t n, int64_t grain, F&& f) {
  if (n <= 0) return;
  const int threads = omp_in_parallel() ? 1 : omp_get_max_threads();
  int64_t chunks = grain > 0 ? n / grain : n;
  if (chunks > threads) chunks = threads;
  if (chunks <= 1) {
    f(int64_t{0}, n);
    return;
  }
#pragma omp parallel for num_threads(static_cast<int>(chunks)) schedule(static, 1)
  for (int64_t c = 0; c < chunks; ++c) f(n * c / chunks, n * (c + 1) / chunks);
}

}  // namespace pm
