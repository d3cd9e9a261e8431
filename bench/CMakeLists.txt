# Benchmark programs on the internal library (the Python scripts next to them
# drive the CLI or these and draw the charts into docs/).
add_executable(soak_bench_diffusion diffusion_accuracy.cpp)
target_link_libraries(soak_bench_diffusion PRIVATE soak_internal)
target_compile_options(soak_bench_diffusion PRIVATE ${SOAK_WARNINGS})

# against the static solution of a spring network (Eigen, tests/spring_reference.hpp):
# a light hammock settling, and under-iterated XPBD
find_package(Eigen3 3.3 QUIET NO_MODULE)
if(TARGET Eigen3::Eigen)
  foreach(b light_hammock xpbd_sag)
    add_executable(soak_bench_${b} ${b}.cpp)
    target_link_libraries(soak_bench_${b} PRIVATE soak_internal Eigen3::Eigen)
    target_include_directories(soak_bench_${b} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
    target_compile_options(soak_bench_${b} PRIVATE ${SOAK_WARNINGS})
  endforeach()
else()
  message(STATUS "Eigen3 not found: soak_bench_light_hammock and soak_bench_xpbd_sag are not built")
endif()

# a scene file step by step through the C API (soak_io parses it)
add_executable(soak_bench_scene_steps scene_steps.cpp)
target_link_libraries(soak_bench_scene_steps PRIVATE soak soak_io)
target_compile_options(soak_bench_scene_steps PRIVATE ${SOAK_WARNINGS})
