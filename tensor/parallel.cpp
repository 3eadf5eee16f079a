// Thread-count control for the OpenMP kernels.
#include "tensor/parallel.h"

#include "tensor/check.h"

namespace pm {

void set_num_threads(int n) {
  PM_CHECK(n >= 1, "set_num_threads: expected at least 1 thread, got ", n);
  omp_set_num_threads(n);
}

int num_threads() { return omp_get_max_threads(); }

}  // namespace pm
