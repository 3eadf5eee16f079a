# The command-line layer: pm_cli holds the commands and the progress display (so tests can reach
# them); the priormdm executable is only main.cpp.
file(GLOB cli_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM cli_srcs ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
add_library(pm_cli STATIC ${cli_srcs})
target_link_libraries(pm_cli PUBLIC pm_train pm_infer pm_nn pm_data pm_tensor CLI11::CLI11)
add_executable(priormdm main.cpp)
target_link_libraries(priormdm PRIVATE pm_cli)
target_compile_definitions(pm_cli PRIVATE PRIORMDM_VERSION="${PROJECT_VERSION}" PRIORMDM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_definitions(priormdm PRIVATE PRIORMDM_VERSION="${PROJECT_VERSION}")
set_target_properties(priormdm PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
