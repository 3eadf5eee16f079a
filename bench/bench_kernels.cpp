#include <benchmark/benchmark.h>
#include "bench/common.h"
int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  pm::bench::add_context();
  benchmark::RunSpecifiedBenchmarks();
}
