# libFuzzer targets (clang only; docs/testing.md): configure a separate build
# with CC=clang-14 CXX=clang++-14 -DSOAK_FUZZ=ON.  The whole project is then
# built with -fsanitize=fuzzer-no-link,address,undefined (top-level CMakeLists).
add_executable(fuzz_scene scene.cpp)
add_executable(fuzz_checkpoint checkpoint.cpp)
target_compile_definitions(fuzz_scene PRIVATE
  SOAK_FUZZ_MESHES="${PROJECT_SOURCE_DIR}/bench/scenes","${PROJECT_SOURCE_DIR}/tests/data")
target_compile_definitions(fuzz_checkpoint PRIVATE SOAK_FUZZ_SCENE="${CMAKE_CURRENT_SOURCE_DIR}/fuzz_scene.json")
foreach(t fuzz_scene fuzz_checkpoint)
  target_link_libraries(${t} PRIVATE soak_io)
  target_link_options(${t} PRIVATE -fsanitize=fuzzer)
endforeach()
