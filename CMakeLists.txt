cmake_minimum_required(VERSION 3.25)
project(mdt VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Multi-dimensional branch-on-need trees for compressed, renderable volumes")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(MDT_TOP_LEVEL ON)
else()
  set(MDT_TOP_LEVEL OFF)
endif()
option(MDT_BUILD_TOOLS "Build mdtcodec" ${MDT_TOP_LEVEL})
option(MDT_BUILD_RENDER "Build the OSMesa reference renderer and mdtrender" ${MDT_TOP_LEVEL})
option(MDT_BUILD_TESTS "Build the GoogleTest suite" ${MDT_TOP_LEVEL})
option(MDT_BUILD_BENCH "Build the Google Benchmark programs" ${MDT_TOP_LEVEL})
option(MDT_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(MDT_FUZZ "Build libFuzzer targets (needs clang); instruments the whole build for coverage" OFF)

# Deterministic floating point (renderer-notes 2.10): no FMA contraction, no fast-math.
add_compile_options(-ffp-contract=off)
if(MDT_SANITIZE)
  # -O1, as the AddressSanitizer documentation advises: the Debug build's -O0 ran the suite's
  # largest cases (embryo's bounds, the page-budget search) past ctest's 600 s timeout.
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all -O1)
  add_link_options(-fsanitize=address,undefined)
endif()
if(MDT_FUZZ)
  # Coverage instrumentation for the library too, or libFuzzer only sees the harness.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
set(MDT_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion)

find_package(ZLIB REQUIRED)
# libtiff: TIFF stacks (mdt::read_tiff / write_tiff), as microscopy writes them.
find_package(TIFF REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
pkg_check_modules(LZMA REQUIRED IMPORTED_TARGET liblzma)
# htscodecs (Debian libhtscodecs-dev): the rANS-Nx16 entropy coder of CRAM 3.1, used for the
# predictive codec's symbol streams. It ships no pkg-config file.
find_path(HTSCODECS_INCLUDE_DIR htscodecs/rANS_static4x16.h REQUIRED)
find_library(HTSCODECS_LIBRARY htscodecs REQUIRED)
add_library(htscodecs::htscodecs UNKNOWN IMPORTED)
set_target_properties(htscodecs::htscodecs PROPERTIES IMPORTED_LOCATION ${HTSCODECS_LIBRARY}
                      INTERFACE_INCLUDE_DIRECTORIES ${HTSCODECS_INCLUDE_DIR})

add_subdirectory(libmdt)
if(MDT_BUILD_TOOLS)
  add_subdirectory(mdtcodec)
endif()
if(MDT_BUILD_RENDER)
  add_subdirectory(render)
endif()
if(MDT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MDT_BUILD_BENCH)
  add_subdirectory(bench)
endif()
