find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)

add_executable(soak_cli main.cpp cpu_neighbors.cpp run.cpp)
set_target_properties(soak_cli PROPERTIES OUTPUT_NAME soak)
target_link_libraries(soak_cli PRIVATE soak soak_io CLI11::CLI11 nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX)
target_compile_options(soak_cli PRIVATE ${SOAK_WARNINGS})
