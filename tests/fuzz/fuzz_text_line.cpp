// libFuzzer target for the HumanML3D caption parser (see fuzz_entries.h). Compiled to nothing
// unless PM_FUZZ_TARGET is defined, for the reason given in fuzz_npy.cpp.
#ifdef PM_FUZZ_TARGET
#include "fuzz/fuzz_entries.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) { return pm::fuzz::run_text(data, size); }
#endif
