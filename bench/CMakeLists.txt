# Benchmark programs on the internal library (the Python scripts next to them
# drive the CLI or these and draw the charts into docs/).
add_executable(soak_bench_diffusion diffusion_accuracy.cpp)
target_link_libraries(soak_bench_diffusion PRIVATE soak_internal)
target_compile_options(soak_bench_diffusion PRIVATE ${SOAK_WARNINGS})
