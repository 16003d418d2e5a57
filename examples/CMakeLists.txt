# A separate project that uses an installed mdt, as an embedding application would:
#   cmake -S examples -B build-example -DCMAKE_PREFIX_PATH=<mdt install prefix>
#   cmake --build build-example && build-example/roundtrip
cmake_minimum_required(VERSION 3.25)
project(mdt_examples LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(mdt REQUIRED)
add_executable(roundtrip roundtrip.cpp)
target_link_libraries(roundtrip PRIVATE mdt::mdt)
