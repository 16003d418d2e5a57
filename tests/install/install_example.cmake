# ctest `install_example`: installs the built project into a fresh prefix, configures and
# builds examples/ (a separate project doing find_package(mdt)) against it, and runs it.
# Run as: cmake -DMDT_BUILD_DIR=... -DMDT_SOURCE_DIR=... -DWORK_DIR=... [-DGENERATOR=...]
#               [-DCXX_COMPILER=...] [-DEXTRA_FLAGS=...] -P install_example.cmake
foreach(var MDT_BUILD_DIR MDT_SOURCE_DIR WORK_DIR)
  if(NOT ${var})
    message(FATAL_ERROR "install_example: ${var} is not set")
  endif()
endforeach()

function(step name)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "install_example: ${name} failed (${rc})\n${out}\n${err}")
  endif()
  message(STATUS "install_example: ${name}: ok")
  set(step_output "${out}" PARENT_SCOPE)
endfunction()

file(REMOVE_RECURSE "${WORK_DIR}")
set(prefix "${WORK_DIR}/prefix")
step("cmake --install" "${CMAKE_COMMAND}" --install "${MDT_BUILD_DIR}" --prefix "${prefix}")
if(NOT EXISTS "${prefix}/include/mdt/mdt.hpp")
  message(FATAL_ERROR "install_example: headers missing under ${prefix}/include/mdt")
endif()

set(configure "${CMAKE_COMMAND}" -S "${MDT_SOURCE_DIR}/examples" -B "${WORK_DIR}/build"
    "-DCMAKE_PREFIX_PATH=${prefix}" -DCMAKE_BUILD_TYPE=Release)
if(GENERATOR)
  list(APPEND configure -G "${GENERATOR}")
endif()
if(CXX_COMPILER)
  list(APPEND configure "-DCMAKE_CXX_COMPILER=${CXX_COMPILER}")
endif()
if(EXTRA_FLAGS)
  list(APPEND configure "-DCMAKE_CXX_FLAGS=${EXTRA_FLAGS}" "-DCMAKE_EXE_LINKER_FLAGS=${EXTRA_FLAGS}")
endif()
step("configure examples (find_package(mdt))" ${configure})
step("build examples" "${CMAKE_COMMAND}" --build "${WORK_DIR}/build")
step("run roundtrip" "${WORK_DIR}/build/roundtrip")
message(STATUS "${step_output}")
if(EXISTS "${prefix}/bin/mdtcodec")
  step("installed mdtcodec --version" "${prefix}/bin/mdtcodec" --version)
endif()

# Optional mdt support: with a dependency missing (no pkg-config files found),
# find_package(mdt QUIET) leaves mdt_FOUND false and the consumer configures (it was a fatal
# error from the REQUIRED inside mdtConfig.cmake); find_package(mdt REQUIRED) fails naming it.
set(opt "${WORK_DIR}/optional")
file(WRITE "${opt}/CMakeLists.txt" "cmake_minimum_required(VERSION 3.25)\nproject(optional_mdt LANGUAGES CXX)\n"
     "find_package(mdt QUIET)\nmessage(STATUS \"mdt_FOUND=[\${mdt_FOUND}]\")\n")
set(ENV{PKG_CONFIG_LIBDIR} "${opt}/no-pkgconfig")
step("configure a project with optional mdt, libzstd missing" "${CMAKE_COMMAND}" -S "${opt}" -B "${opt}/build"
     "-DCMAKE_PREFIX_PATH=${prefix}")
if(NOT step_output MATCHES "mdt_FOUND=\\[0\\]")
  message(FATAL_ERROR "install_example: find_package(mdt QUIET) without libzstd should leave mdt_FOUND false:\n${step_output}")
endif()
file(WRITE "${opt}/CMakeLists.txt" "cmake_minimum_required(VERSION 3.25)\nproject(required_mdt LANGUAGES CXX)\n"
     "find_package(mdt REQUIRED)\n")
execute_process(COMMAND "${CMAKE_COMMAND}" -S "${opt}" -B "${opt}/build2" "-DCMAKE_PREFIX_PATH=${prefix}"
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(rc EQUAL 0 OR NOT err MATCHES "mdt needs libzstd")
  message(FATAL_ERROR "install_example: find_package(mdt REQUIRED) without libzstd should fail naming it (${rc}):\n${err}")
endif()
message(STATUS "install_example: find_package(mdt) without libzstd: QUIET not found, REQUIRED fails naming it: ok")
unset(ENV{PKG_CONFIG_LIBDIR})
file(REMOVE_RECURSE "${WORK_DIR}")
