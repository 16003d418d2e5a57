file(GLOB mdtcodec_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(mdtcodec_srcs)
  find_package(CLI11 CONFIG REQUIRED)
  find_package(nlohmann_json REQUIRED)
  find_package(Threads REQUIRED)  # the progress line runs on its own thread
  add_executable(mdtcodec ${mdtcodec_srcs})
  target_link_libraries(mdtcodec PRIVATE mdt::mdt CLI11::CLI11 nlohmann_json::nlohmann_json Threads::Threads)
  target_compile_options(mdtcodec PRIVATE ${MDT_WARNINGS})
endif()
