file(GLOB MDT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(mdt ${MDT_SOURCES})
add_library(mdt::mdt ALIAS mdt)
target_include_directories(mdt
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
# The public headers use C++20 (std::span, defaulted operator==): consumers of mdt::mdt get it.
target_compile_features(mdt PUBLIC cxx_std_20)
target_compile_options(mdt PRIVATE ${MDT_WARNINGS})
target_link_libraries(mdt PRIVATE ZLIB::ZLIB TIFF::TIFF PkgConfig::ZSTD PkgConfig::LZMA htscodecs::htscodecs)
target_compile_definitions(mdt PRIVATE MDT_VERSION_STRING="${PROJECT_VERSION}")

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS mdt EXPORT mdtTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/mdt DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT mdtTargets NAMESPACE mdt:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mdt)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/mdtConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/mdtConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mdt)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/mdtConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/mdtConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/mdtConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/mdt)
