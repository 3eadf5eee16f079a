# Google Benchmark binaries. Each bench_*.cpp is its own executable; bench/compare_kernels.sh runs
# them beside the PyTorch peer on the same shapes and prints the ratios.
find_package(benchmark REQUIRED)
file(GLOB bench_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${bench_srcs})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src} ${CMAKE_CURRENT_SOURCE_DIR}/common.cpp)
  target_link_libraries(${name} PRIVATE pm_train pm_infer pm_nn pm_data pm_tensor benchmark::benchmark)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
endforeach()
execute_process(COMMAND git -C ${PROJECT_SOURCE_DIR} rev-parse --short HEAD OUTPUT_VARIABLE pm_commit
                OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(pm_commit)
  foreach(src ${bench_srcs})
    get_filename_component(name ${src} NAME_WE)
    target_compile_definitions(${name} PRIVATE PM_GIT_COMMIT="${pm_commit}")
  endforeach()
endif()
