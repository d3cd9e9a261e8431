# Benchmark programs on the internal library (the Python scripts next to them
# drive the CLI or these and draw the charts into docs/).
add_executable(soak_bench_diffusion diffusion_accuracy.cpp)
target_link_libraries(soak_bench_diffusion PRIVATE soak_internal)
target_compile_options(soak_bench_diffusion PRIVATE ${SOAK_WARNINGS})

# a light hammock settling: pins and sag against the static spring network
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
add_executable(soak_bench_light_hammock light_hammock.cpp)
target_link_libraries(soak_bench_light_hammock PRIVATE soak_internal Eigen3::Eigen)
target_include_directories(soak_bench_light_hammock PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_options(soak_bench_light_hammock PRIVATE ${SOAK_WARNINGS})
add_executable(soak_bench_xpbd_sag xpbd_sag.cpp)
target_link_libraries(soak_bench_xpbd_sag PRIVATE soak_internal Eigen3::Eigen)
target_include_directories(soak_bench_xpbd_sag PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_options(soak_bench_xpbd_sag PRIVATE ${SOAK_WARNINGS})
