# cmake --install: the programs, libstereoretarget with its C header, a CMake
# package (find_package(stereoretarget) -> stereoretarget::stereoretarget) and
# a pkg-config file (pkg-config --cflags --libs stereoretarget).
include(CMakePackageConfigHelpers)

install(TARGETS stereoretarget stereoretarget-sample RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(TARGETS sr_shared EXPORT stereoretargetTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES ${PROJECT_SOURCE_DIR}/runtime/stereoretarget.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/stereoretarget)
install(EXPORT stereoretargetTargets NAMESPACE stereoretarget::
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/stereoretarget)

file(WRITE ${CMAKE_BINARY_DIR}/stereoretargetConfig.cmake.in [=[
@PACKAGE_INIT@
include("${CMAKE_CURRENT_LIST_DIR}/stereoretargetTargets.cmake")
check_required_components(stereoretarget)
]=])
configure_package_config_file(${CMAKE_BINARY_DIR}/stereoretargetConfig.cmake.in
  ${CMAKE_BINARY_DIR}/stereoretargetConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/stereoretarget)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/stereoretargetConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_BINARY_DIR}/stereoretargetConfig.cmake ${CMAKE_BINARY_DIR}/stereoretargetConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/stereoretarget)

file(WRITE ${CMAKE_BINARY_DIR}/stereoretarget.pc.in [=[
prefix=@CMAKE_INSTALL_PREFIX@
libdir=${prefix}/@CMAKE_INSTALL_LIBDIR@
includedir=${prefix}/@CMAKE_INSTALL_INCLUDEDIR@

Name: stereoretarget
Description: Stereoscopic video retargeting with floating boundaries
Version: @PROJECT_VERSION@
Libs: -L${libdir} -lstereoretarget
Cflags: -I${includedir}/stereoretarget
]=])
# The prefix is read at install time, so `cmake --install --prefix P` writes P.
install(CODE "
  set(CMAKE_INSTALL_PREFIX \"\${CMAKE_INSTALL_PREFIX}\")
  set(CMAKE_INSTALL_LIBDIR \"${CMAKE_INSTALL_LIBDIR}\")
  set(CMAKE_INSTALL_INCLUDEDIR \"${CMAKE_INSTALL_INCLUDEDIR}\")
  set(PROJECT_VERSION \"${PROJECT_VERSION}\")
  configure_file(\"${CMAKE_BINARY_DIR}/stereoretarget.pc.in\" \"${CMAKE_BINARY_DIR}/stereoretarget.pc.install\" @ONLY)
  file(INSTALL \"${CMAKE_BINARY_DIR}/stereoretarget.pc.install\" DESTINATION \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_LIBDIR}/pkgconfig\"
       RENAME stereoretarget.pc)
")
