# priormdm: human-motion diffusion priors and their compositions, on the CPU, in C++.
cmake_minimum_required(VERSION 3.25)
project(priormdm VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Debug builds use -Og, not -O0: without __OPTIMIZE__ GCC defines some AVX-512 intrinsics as macros
# whose casts xsimd 8.1's integer paths do not compile.
set(CMAKE_CXX_FLAGS_DEBUG "-g -Og" CACHE STRING "Debug flags" FORCE)

option(PRIORMDM_NATIVE   "Compile for this CPU (-march=native)" ON)
option(PRIORMDM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(PRIORMDM_WERROR   "Treat warnings as errors" OFF)
option(PRIORMDM_TESTS    "Build the GoogleTest suite" ON)
option(PRIORMDM_BENCH    "Build the Google Benchmark binaries" ON)
option(PRIORMDM_FUZZ     "Build the libFuzzer targets (clang only; tests/fuzz)" OFF)

find_package(OpenMP REQUIRED)
find_package(xsimd REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(ZLIB REQUIRED)
find_package(ICU REQUIRED COMPONENTS uc i18n)  # CLIP's tokenizer: Unicode classes, case mapping, normalisation
# Debian's xsimd target links "xtl", which only its optional xtl-complex support needs: take the
# headers alone.
get_target_property(pm_xsimd_inc xsimd INTERFACE_INCLUDE_DIRECTORIES)
add_library(pm_xsimd INTERFACE)
target_include_directories(pm_xsimd SYSTEM INTERFACE ${pm_xsimd_inc})

# Flags every priormdm target gets.
add_library(pm_flags INTERFACE)
# GCC 12 reports false "maybe uninitialized" warnings inside its own AVX-512 intrinsic headers
# when xsimd inlines them; the warning is off so that PRIORMDM_WERROR stays usable.
target_compile_options(pm_flags INTERFACE -Wall -Wextra -Wno-unused-parameter -Wno-maybe-uninitialized)
if(PRIORMDM_NATIVE)
  target_compile_options(pm_flags INTERFACE -march=native)
endif()
if(PRIORMDM_WERROR)
  target_compile_options(pm_flags INTERFACE -Werror)
endif()
if(PRIORMDM_SANITIZE)
  target_compile_options(pm_flags INTERFACE -fsanitize=address,undefined -fno-sanitize-recover=undefined
                         -fno-omit-frame-pointer)
  target_link_options(pm_flags INTERFACE -fsanitize=address,undefined)
endif()
target_include_directories(pm_flags INTERFACE ${PROJECT_SOURCE_DIR})

# pm_add_layer(NAME DEPS ...): one folder, one library. Its sources are the folder's .cpp files;
# its dependencies are explicit, and tools/check_layers.sh verifies that #includes respect them.
function(pm_add_layer name)
  cmake_parse_arguments(L "" "" "DEPS" ${ARGN})
  file(GLOB_RECURSE srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
  if(srcs)
    add_library(pm_${name} STATIC ${srcs})
    target_link_libraries(pm_${name} PUBLIC pm_flags ${L_DEPS})
  else()
    add_library(pm_${name} INTERFACE)
    target_link_libraries(pm_${name} INTERFACE pm_flags ${L_DEPS})
  endif()
endfunction()

add_subdirectory(tensor)
add_subdirectory(nn)
add_subdirectory(data)
add_subdirectory(infer)
add_subdirectory(train)
add_subdirectory(cli)

if(PRIORMDM_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(PRIORMDM_BENCH)
  add_subdirectory(bench)
endif()
if(PRIORMDM_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
