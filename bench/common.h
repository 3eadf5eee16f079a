// Shared pieces of the benchmark binaries: the run context (threads, CPU, commit) and the
// result checks that every benchmark performs before it times anything.
#pragma once

#include <string>

namespace pm::bench {

// Adds threads, CPU model and git commit to Google Benchmark's context block.
void add_context();
// Throws pm::Error if max |got - want| / (max |want| + tiny) exceeds tol.
void check_close(const float* got, const float* want, long n, double tol, const std::string& what);

}  // namespace pm::bench
