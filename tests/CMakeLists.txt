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
if(TARGET mdtrender_lib)
  mdt_test_binary(mdt_render_tests render mdtrender_lib)
endif()
