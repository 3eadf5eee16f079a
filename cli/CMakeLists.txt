add_executable(priormdm main.cpp)
target_link_libraries(priormdm PRIVATE pm_train pm_infer pm_nn pm_data pm_tensor CLI11::CLI11)
set_target_properties(priormdm PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
target_compile_definitions(priormdm PRIVATE PRIORMDM_VERSION="${PROJECT_VERSION}")
