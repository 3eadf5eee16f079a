# libFuzzer targets for the .npy and caption parsers (PRIORMDM_FUZZ=ON, clang only):
#   cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DPRIORMDM_FUZZ=ON -DPRIORMDM_TESTS=OFF -DPRIORMDM_BENCH=OFF
#   cmake --build build-fuzz --target fuzz_npy fuzz_text_line
#   build-fuzz/tests/fuzz/fuzz_npy -max_total_time=120 <new-corpus-dir> tests/fuzz/corpus/npy
# The targets compile the few sources the parsers need themselves, with the fuzzer's coverage
# instrumentation and ASan/UBSan, instead of linking the uninstrumented pm_data/pm_tensor.
# Under g++ the committed corpus is replayed by tests/data/test_fuzz_corpus.cpp instead.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "PRIORMDM_FUZZ needs clang (libFuzzer); got ${CMAKE_CXX_COMPILER_ID}. "
                      "Configure a separate build folder with -DCMAKE_CXX_COMPILER=clang++.")
endif()

set(pm_fuzz_flags -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer -g -O1)
add_library(pm_fuzz_core STATIC
  ${PROJECT_SOURCE_DIR}/data/npy.cpp
  ${PROJECT_SOURCE_DIR}/data/humanml_dataset.cpp
  ${PROJECT_SOURCE_DIR}/tensor/tensor.cpp
  ${PROJECT_SOURCE_DIR}/tensor/shape.cpp
  ${PROJECT_SOURCE_DIR}/tensor/random.cpp
  ${PROJECT_SOURCE_DIR}/tensor/parallel.cpp
  ${PROJECT_SOURCE_DIR}/tensor/autograd.cpp)
# fuzzer-no-link: coverage instrumentation without a second main().
target_compile_options(pm_fuzz_core PRIVATE -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                       -fno-omit-frame-pointer -g -O1)
target_include_directories(pm_fuzz_core PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(pm_fuzz_core PUBLIC OpenMP::OpenMP_CXX pm_xsimd)

foreach(target fuzz_npy fuzz_text_line)
  add_executable(${target} ${target}.cpp)
  target_compile_definitions(${target} PRIVATE PM_FUZZ_TARGET)
  target_compile_options(${target} PRIVATE ${pm_fuzz_flags})
  target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(${target} PRIVATE pm_fuzz_core)
endforeach()
