# A separate project that uses an installed mdt, as an embedding application would:
#   cmake -S examples -B build-example -DCMAKE_PREFIX_PATH=<mdt install prefix>
#   cmake --build build-example && build-example/roundtrip
cmake_minimum_required(VERSION 3.25)
project(mdt_examples LANGUAGES CXX)
find_package(mdt REQUIRED)
# No CMAKE_CXX_STANDARD needed: mdt::mdt carries C++20 (its headers use it) to what links it.
add_executable(roundtrip roundtrip.cpp)
target_link_libraries(roundtrip PRIVATE mdt::mdt)
