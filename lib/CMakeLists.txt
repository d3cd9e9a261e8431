# Kernel sources embedded at build time (#include resolved).
file(GLOB SOAK_CL_FILES RELATIVE ${PROJECT_SOURCE_DIR}/cl CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/cl/*.cl)
file(GLOB SOAK_CL_DEPS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/cl/*.cl ${PROJECT_SOURCE_DIR}/cl/*.h)
set(SOAK_EMBEDDED ${CMAKE_CURRENT_BINARY_DIR}/kernel_sources.cpp)
add_custom_command(
  OUTPUT ${SOAK_EMBEDDED}
  COMMAND ${CMAKE_COMMAND} -DCL_DIR=${PROJECT_SOURCE_DIR}/cl -DOUT=${SOAK_EMBEDDED}
          "-DSOURCES=${SOAK_CL_FILES}" -P ${CMAKE_CURRENT_SOURCE_DIR}/core/embed_kernels.cmake
  DEPENDS ${SOAK_CL_DEPS} ${CMAKE_CURRENT_SOURCE_DIR}/core/embed_kernels.cmake
  COMMENT "Embedding OpenCL kernels"
  VERBATIM)

# Internal library: everything but the C entry points; tests link it directly.
add_library(soak_internal STATIC
  core/error.cpp core/device.cpp core/context.cpp core/kernel.cpp core/scan.cpp core/sort.cpp core/attributes.cpp
  stages/neighbor_search.cpp stages/boundary.cpp stages/dfsph.cpp stages/akinci_forces.cpp
  stages/lifecycle.cpp stages/cloth.cpp stages/cloth_implicit.cpp stages/cloth_porous.cpp stages/cloth_contact.cpp stages/coupling.cpp stages/diffusion.cpp stages/absorption.cpp stages/emission.cpp stages/reservoir.cpp
  pipeline/plan.cpp pipeline/seeding.cpp pipeline/translate.cpp pipeline/budget.cpp pipeline/checkpoint.cpp
  pipeline/ledger.cpp pipeline/pipeline.cpp
  ${SOAK_EMBEDDED})
target_include_directories(soak_internal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(soak_internal PUBLIC OpenCL::OpenCL)
target_compile_options(soak_internal PRIVATE ${SOAK_WARNINGS})
target_compile_definitions(soak_internal PUBLIC SOAK_BUILDING_LIBRARY)
set_target_properties(soak_internal PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
if(SOAK_KERNELS_FROM_DISK)
  target_compile_definitions(soak_internal PRIVATE SOAK_KERNEL_DIR="${PROJECT_SOURCE_DIR}/cl")
endif()

set(SOAK_API_SOURCES api/api.cpp api/bench.cpp api/scene.cpp api/solver.cpp)

# The public library: the C ABI, nothing else exported.
add_library(soak SHARED ${SOAK_API_SOURCES})
target_link_libraries(soak PRIVATE soak_internal)
target_include_directories(soak PUBLIC ${PROJECT_SOURCE_DIR}/include)
target_compile_options(soak PRIVATE ${SOAK_WARNINGS})
set_target_properties(soak PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON
                                      VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})

# Static twin of the API for tests that reach into internals and the C ABI at once.
add_library(soak_api_static STATIC ${SOAK_API_SOURCES})
target_link_libraries(soak_api_static PUBLIC soak_internal)
target_compile_options(soak_api_static PRIVATE ${SOAK_WARNINGS})

# The second library: output and scene files (JSON, meshes through assimp).
# The CLI links it; the core library and an engine that embeds it do not.  The
# scene parser reaches the library through the public C API only (soak).
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(nlohmann_json 3 REQUIRED)
find_package(assimp REQUIRED)
add_library(soak_io STATIC io/xdmf_writer.cpp io/scene_file.cpp io/mesh.cpp io/shapes.cpp)
target_include_directories(soak_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(soak_io PUBLIC soak hdf5::hdf5 PRIVATE nlohmann_json::nlohmann_json assimp::assimp)
target_compile_options(soak_io PRIVATE ${SOAK_WARNINGS})
