// libFuzzer target for the .npy parser (see fuzz_entries.h). Compiled to nothing unless
// PM_FUZZ_TARGET is defined: tests/CMakeLists.txt globs every tests/**/*.cpp into pm_tests, and
// two LLVMFuzzerTestOneInput definitions there would not link.
#ifdef PM_FUZZ_TARGET
#include "fuzz/fuzz_entries.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) { return pm::fuzz::run_npy(data, size); }
#endif
