find_package(GTest REQUIRED)
include(GoogleTest)
# One test binary per area; each globs its own folder so areas can grow independently.
set(MDT_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Shared real volumes")
function(mdt_test_binary name dir)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*.cpp)
  if(NOT srcs)
    return()
  endif()
  add_executable(${name} ${srcs} ${CMAKE_CURRENT_SOURCE_DIR}/support/test_support.cpp)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support)
  target_link_libraries(${name} PRIVATE mdt::mdt GTest::gtest_main ${ARGN})
  target_compile_definitions(${name} PRIVATE
    MDT_SHARED_DATA_DIR="${MDT_SHARED_DATA_DIR}"
    MDT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    MDT_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()
mdt_test_binary(mdt_unit_tests unit)
# The unit tests of the tree builder and of the predictive and context coders are white-box: they include
# the library's internal headers ("internal/..."). Every other test binary, the tools, the
# renderer and the benches (but bench_predictive) use the public headers only.
if(TARGET mdt_unit_tests)
  target_include_directories(mdt_unit_tests PRIVATE ${PROJECT_SOURCE_DIR}/libmdt/src)
  # test_tiff.cpp writes its inputs with libtiff directly, independently of mdt::write_tiff.
  target_link_libraries(mdt_unit_tests PRIVATE TIFF::TIFF)
endif()
if(TARGET mdtrender_lib)
  mdt_test_binary(mdt_render_tests render mdtrender_lib)
endif()

# CLI tests run the real build/bin/mdtcodec, so they need it built first.
if(TARGET mdtcodec)
  find_package(nlohmann_json REQUIRED)
  mdt_test_binary(mdt_cli_tests cli nlohmann_json::nlohmann_json)
  if(TARGET mdt_cli_tests)
    add_dependencies(mdt_cli_tests mdtcodec)
  endif()
endif()

# The package works for an embedding project: install into a temporary prefix, then build
# and run examples/ against it with find_package(mdt).
set(mdt_example_flags "")
if(MDT_SANITIZE)
  set(mdt_example_flags "-fsanitize=address,undefined")
endif()
add_test(NAME install_example
         COMMAND ${CMAKE_COMMAND} "-DMDT_BUILD_DIR=${CMAKE_BINARY_DIR}" "-DMDT_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
                 "-DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install-example" "-DGENERATOR=${CMAKE_GENERATOR}"
                 "-DCXX_COMPILER=${CMAKE_CXX_COMPILER}" "-DEXTRA_FLAGS=${mdt_example_flags}"
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/install/install_example.cmake)
set_tests_properties(install_example PROPERTIES TIMEOUT 300)
mdt_test_binary(mdt_conformance_tests conformance)
add_executable(mdt_conformance_gen ${CMAKE_CURRENT_SOURCE_DIR}/conformance/gen/conformance_gen.cpp)
target_link_libraries(mdt_conformance_gen PRIVATE mdt::mdt)
mdt_test_binary(mdt_corruption_tests corruption)

# Fuzz targets (tests/fuzz): replay drivers always; libFuzzer binaries with MDT_FUZZ=ON (clang).
set(MDT_FUZZ_TARGETS header check decode traversal nrrd tf roundtrip volfmt)
foreach(t ${MDT_FUZZ_TARGETS})
  set(src ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/fuzz_${t}.cpp)
  add_executable(mdt_fuzz_replay_${t} ${src} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/replay_main.cpp)
  target_link_libraries(mdt_fuzz_replay_${t} PRIVATE mdt::mdt)
  add_test(NAME fuzz_replay_${t}
           COMMAND mdt_fuzz_replay_${t} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${t}
                   ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/regressions/${t}
                   ${PROJECT_SOURCE_DIR}/format-spec/conformance)
  if(MDT_FUZZ)
    add_executable(mdt_fuzz_${t} ${src})
    target_compile_options(mdt_fuzz_${t} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(mdt_fuzz_${t} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(mdt_fuzz_${t} PRIVATE mdt::mdt)
  endif()
endforeach()
