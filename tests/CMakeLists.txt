# One GoogleTest binary built from every tests/**/*.cpp (the folders mirror the source tree);
# ctest sees each TEST as its own case.
find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB_RECURSE test_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(pm_tests ${test_srcs})
target_link_libraries(pm_tests PRIVATE pm_cli pm_train pm_infer pm_nn pm_data pm_tensor GTest::gtest GTest::gtest_main ZLIB::ZLIB)  # zlib: the viewer test decodes PNG screenshots
target_include_directories(pm_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(pm_tests PRIVATE PM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" PM_BINARY_DIR="${PROJECT_BINARY_DIR}")
add_dependencies(pm_tests priormdm)  # some tests run the executable
gtest_discover_tests(pm_tests DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60
                     PROPERTIES ENVIRONMENT "OMP_NUM_THREADS=2")

add_test(NAME layering COMMAND bash ${PROJECT_SOURCE_DIR}/tools/check_layers.sh ${PROJECT_SOURCE_DIR})
