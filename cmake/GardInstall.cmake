# The C libraries for an engineer's own firmware (docs/architecture.md, "The C
# libraries in your own firmware"): `cmake --install` puts the headers, the static
# libraries of the configured target and a CMake package (find_package(gard):
# gard::core, gard::fw) under CMAKE_INSTALL_PREFIX. The same names are aliases in
# the build tree, so add_subdirectory and FetchContent consumers write the same
# target_link_libraries line.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

add_library(gard::core ALIAS gard_core)
set_target_properties(gard_core PROPERTIES EXPORT_NAME core)
set(GARD_INSTALL_TARGETS gard_core)
if(TARGET gard_fw)
  add_library(gard::fw ALIAS gard_fw)
  set_target_properties(gard_fw PROPERTIES EXPORT_NAME fw)
  list(APPEND GARD_INSTALL_TARGETS gard_fw)
endif()

install(TARGETS ${GARD_INSTALL_TARGETS} EXPORT gardTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY c_core/include/gard DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}
        FILES_MATCHING PATTERN "*.h")
if(TARGET gard_fw)
  # the firmware's headers by their own names ("gard_fw.h", "gard_hal.h", ...)
  install(DIRECTORY firmware/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/gard_fw
          FILES_MATCHING PATTERN "*.h")
endif()

set(GARD_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/gard)
install(EXPORT gardTargets NAMESPACE gard:: DESTINATION ${GARD_CMAKE_DIR})
configure_package_config_file(cmake/gardConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/gardConfig.cmake
                              INSTALL_DESTINATION ${GARD_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/gardConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/gardConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/gardConfigVersion.cmake
        DESTINATION ${GARD_CMAKE_DIR})
