find_package(GTest REQUIRED)
include(GoogleTest)

set(SOAK_TEST_ENV "SOAK_CACHE_DIR=${CMAKE_BINARY_DIR}/test-cache")

function(soak_gtest name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest_main)
  target_compile_options(${name} PRIVATE ${SOAK_WARNINGS})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "${SOAK_TEST_ENV}" LABELS unit)
endfunction()

# Internal C++ tests (primitives and stages against CPU references).
soak_gtest(test_core core_scan.cpp core_sort.cpp core_programs.cpp core_attributes.cpp fixture.cpp)
target_link_libraries(test_core PRIVATE soak_api_static)
soak_gtest(test_neighbor_search neighbor_search.cpp fixture.cpp)
target_link_libraries(test_neighbor_search PRIVATE soak_internal)

# The C ABI through the shared library only.
soak_gtest(test_api api.cpp api_solver.cpp)
target_link_libraries(test_api PRIVATE soak)

# The header as C99 with every warning an error.
add_executable(test_c_header c_header.c)
set_target_properties(test_c_header PROPERTIES C_STANDARD 99 C_EXTENSIONS OFF)
target_compile_options(test_c_header PRIVATE -std=c99 -pedantic -Wall -Wextra -Werror)
target_link_libraries(test_c_header PRIVATE soak)
add_test(NAME c_header COMMAND test_c_header)
set_tests_properties(c_header PROPERTIES ENVIRONMENT "${SOAK_TEST_ENV}" LABELS unit)

# The CLI on its own output.
add_test(NAME cli.devices COMMAND soak_cli devices)
add_test(NAME cli.devices_json COMMAND soak_cli devices --json)
add_test(NAME cli.bench_neighbors COMMAND soak_cli bench neighbors --n 5000 --reps 1 --json)
set_tests_properties(cli.devices cli.devices_json PROPERTIES ENVIRONMENT "${SOAK_TEST_ENV}" LABELS unit)
# exit code 1 when the device and CPU densities disagree
set_tests_properties(cli.bench_neighbors PROPERTIES ENVIRONMENT "${SOAK_TEST_ENV}" LABELS unit)

# A second OpenCL implementation checks the kernels: oclgrind reports
# out-of-bounds accesses, data races and uninitialised reads; any report fails.
find_program(OCLGRIND oclgrind)
if(OCLGRIND)
  function(soak_oclgrind name exe filter)
    add_test(NAME oclgrind.${name}
             COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_oclgrind.sh ${OCLGRIND} $<TARGET_FILE:${exe}>
                     --gtest_filter=${filter})
    set_tests_properties(oclgrind.${name} PROPERTIES LABELS oclgrind TIMEOUT 1500
      ENVIRONMENT "SOAK_TEST_SMALL=1;SOAK_DEVICE=;SOAK_CACHE_DIR=${CMAKE_BINARY_DIR}/oclgrind-cache")
  endfunction()
  soak_oclgrind(scan test_core "ScanTest.*")
  soak_oclgrind(sort test_core "SortTest.*")
  soak_oclgrind(attributes test_core "AttributesTest.*")
  # the 2^32-pair overflow needs ~4e9 distance checks: too slow for the simulator
  soak_oclgrind(neighbor_search test_neighbor_search "*:-*ListsBeyond32BitsAreRefused")
else()
  message(WARNING "oclgrind not found: the kernel checks under the simulator are not registered")
endif()

soak_gtest(test_pipeline_ledger pipeline_ledger.cpp fixture.cpp)
target_link_libraries(test_pipeline_ledger PRIVATE soak_internal)

soak_gtest(test_boundary boundary.cpp fixture.cpp)
target_link_libraries(test_boundary PRIVATE soak_internal)
if(OCLGRIND)
  # not the rest-density placement check: 57 of the binary's 61 s under
  # oclgrind, through kernels PsiMatchesDoubleReference and test_dfsph cover
  soak_oclgrind(boundary test_boundary "*:-*FluidPlaced2_2rFromAkinciWallsStartsAtRestDensity")
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
soak_gtest(test_dfsph dfsph.cpp fixture.cpp)
target_link_libraries(test_dfsph PRIVATE soak_internal Eigen3::Eigen nlohmann_json::nlohmann_json)
target_compile_definitions(test_dfsph PRIVATE SOAK_SCENES="${PROJECT_SOURCE_DIR}/bench/scenes")
if(OCLGRIND)
  soak_oclgrind(dfsph test_dfsph "*DoubleReference*")
endif()

# Output library (no OpenCL).
soak_gtest(test_io_xdmf io_xdmf.cpp)
target_link_libraries(test_io_xdmf PRIVATE soak_io)
soak_gtest(test_akinci_forces akinci_forces.cpp fixture.cpp)
target_link_libraries(test_akinci_forces PRIVATE soak_internal Eigen3::Eigen)

# Scene files: JSON and meshes through the C API of the shared library (soak_io
# links soak); the test reads the built scene's SceneSpec through
# api/handles.hpp (layout only, no internal symbols).
soak_gtest(test_io_scene io_scene.cpp)
target_link_libraries(test_io_scene PRIVATE soak_io)
target_compile_definitions(test_io_scene PRIVATE SOAK_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data"
                                                 SOAK_SCENES="${PROJECT_SOURCE_DIR}/bench/scenes")

soak_gtest(test_lifecycle lifecycle.cpp fixture.cpp)
target_link_libraries(test_lifecycle PRIVATE soak_internal)

# `soak run` end to end: JSON keys, exit codes, reruns, resume, a killed run.
find_package(nlohmann_json 3 REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
soak_gtest(test_cli_run cli_run.cpp)
target_link_libraries(test_cli_run PRIVATE nlohmann_json::nlohmann_json hdf5::hdf5)
target_compile_definitions(test_cli_run PRIVATE SOAK_CLI="$<TARGET_FILE:soak_cli>" SOAK_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
add_dependencies(test_cli_run soak_cli)

# ParaView's own readers on the default scene's output (0.1 s of it): every
# time step, grid and array, no reader error.  Registered when pvpython is
# installed (label paraview; .ci/test runs it then, and says when it cannot).
find_program(PVPYTHON pvpython)
if(PVPYTHON)
  add_test(NAME paraview.default_scene
           COMMAND sh -c "rm -rf paraview_out && \"$1\" run \"$2\" --end 0.1 --quiet --out paraview_out && \"$3\" \"$4\" paraview_out/dam_break_mm.xdmf"
                   sh $<TARGET_FILE:soak_cli> ${PROJECT_SOURCE_DIR}/bench/scenes/dam_break_mm.json ${PVPYTHON}
                   ${CMAKE_CURRENT_SOURCE_DIR}/paraview_check.py)
  set_tests_properties(paraview.default_scene PROPERTIES LABELS paraview TIMEOUT 600 ENVIRONMENT "${SOAK_TEST_ENV}")
endif()
if(OCLGRIND)
  # not the momentum check (15 s under oclgrind; the reference tests run its kernels)
  soak_oclgrind(akinci_forces test_akinci_forces "*:-*SurfaceTensionConservesMomentumWithEqualMasses")
  soak_oclgrind(lifecycle test_lifecycle "*")
endif()

soak_gtest(test_cloth cloth.cpp fixture.cpp)
target_link_libraries(test_cloth PRIVATE soak_internal Eigen3::Eigen)

soak_gtest(test_diffusion diffusion.cpp fixture.cpp)
target_link_libraries(test_diffusion PRIVATE soak_internal)
if(OCLGRIND)
  soak_oclgrind(diffusion test_diffusion "*MatchesTheDoubleReference*:*BadParameters*")
endif()

soak_gtest(test_cloth_implicit cloth_implicit.cpp fixture.cpp)
target_link_libraries(test_cloth_implicit PRIVATE soak_internal Eigen3::Eigen)
soak_gtest(test_cloth_porous cloth_porous.cpp fixture.cpp)
target_link_libraries(test_cloth_porous PRIVATE soak_internal Eigen3::Eigen)
if(OCLGRIND)
  soak_oclgrind(cloth test_cloth "*Reference*:*FreeFall*:*BadMeshes*:*SmallXpbdRun*")
  soak_oclgrind(cloth_porous test_cloth_porous "*")
  soak_oclgrind(cloth_implicit test_cloth_implicit "*DoubleNewtonStep*:*AFreeSheetsMomentum*")
endif()

soak_gtest(test_coupling coupling.cpp fixture.cpp)
target_link_libraries(test_coupling PRIVATE soak_internal Eigen3::Eigen)
if(OCLGRIND)
  soak_oclgrind(coupling test_coupling "*ExchangeMatches*:*NoLeakCheck*:*StrongCouplingsParts*")
endif()

# Every shipped scene (bench/scenes, not paper/) run to its own run.end:
# stable, with an exact mass budget (label `scenes`; .ci/test runs it).
file(GLOB SOAK_SHIPPED_SCENES ${PROJECT_SOURCE_DIR}/bench/scenes/*.json)
foreach(scene ${SOAK_SHIPPED_SCENES})
  get_filename_component(stem ${scene} NAME_WE)
  add_test(NAME scene.${stem}
           COMMAND ${CMAKE_COMMAND} -DCLI=$<TARGET_FILE:soak_cli> -DSCENE=${scene}
                   -DOUT=${CMAKE_BINARY_DIR}/scene-runs/${stem} -P ${CMAKE_CURRENT_SOURCE_DIR}/scenes/run_scene.cmake)
  set_tests_properties(scene.${stem} PROPERTIES LABELS scenes TIMEOUT 1200 ENVIRONMENT "${SOAK_TEST_ENV}")
endforeach()

# Which stages a scene builds (plan), and the pipeline building exactly those.
soak_gtest(test_pipeline_plan pipeline_plan.cpp fixture.cpp)
target_link_libraries(test_pipeline_plan PRIVATE soak_internal)

# Absorption of fluid into a porous cloth: references, rates, whole absorption, momentum.
soak_gtest(test_absorption absorption.cpp fixture.cpp)
target_link_libraries(test_absorption PRIVATE soak_internal)
if(OCLGRIND)
  soak_oclgrind(absorption test_absorption "*MatchesTheDoubleReference*")  # Darcy's too, smaller there
endif()

# Emission of a porous cloth's excess: eqs. 9-10 reference, coalescing drops, bucket, drip rate, resume.
soak_gtest(test_emission emission.cpp fixture.cpp)
target_link_libraries(test_emission PRIVATE soak_internal)
if(OCLGRIND)
  soak_oclgrind(emission test_emission "*EachNodeGivesItsExcess*")
endif()

# Reservoirs: held nodes of a porous cloth; horizontal wicking through the pipeline.
soak_gtest(test_reservoir reservoir.cpp fixture.cpp)
target_link_libraries(test_reservoir PRIVATE soak_internal)
if(OCLGRIND)
  soak_oclgrind(reservoir test_reservoir "*HeldNodesAreSetToTheirTarget*")
endif()

soak_gtest(test_cloth_contact cloth_contact.cpp fixture.cpp)
target_link_libraries(test_cloth_contact PRIVATE soak_internal Eigen3::Eigen)
if(OCLGRIND)
  soak_oclgrind(cloth_contact test_cloth_contact "*DoubleReference*:*Refused*")
endif()
