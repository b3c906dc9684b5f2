find_package(GTest REQUIRED)
include(GoogleTest)

# Every tests/test_*.cpp is one GoogleTest program; its tests are discovered
# by ctest one by one. SR_BIN_DIR and SR_SOURCE_DIR let end-to-end tests run
# the programs and find fixtures.
file(GLOB SR_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
list(FILTER SR_TEST_SOURCES EXCLUDE REGEX ".*/test_support\\.cpp$")
# The display tests (RUN_SERIAL: timing, screenshots) and the V4L2 program
# (it runs inside the VM) run in the plain build only (tools/test-sanitize.sh
# says why): the sanitizer build does not compile them.
if(SR_SANITIZE)
  list(FILTER SR_TEST_SOURCES EXCLUDE REGEX ".*/test_(display|display_aspect|v4l2)\\.cpp$")
endif()
# The helpers every test program shares, compiled once (not once per program:
# that was about 25 compiles of the same file in each of CI's three builds).
add_library(sr_test_support STATIC test_support.cpp)
target_link_libraries(sr_test_support PUBLIC sr_runtime sr_sample GTest::gtest)
target_include_directories(sr_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(sr_test_support PRIVATE SR_BIN_DIR="${CMAKE_BINARY_DIR}/bin")
foreach(source ${SR_TEST_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE sr_test_support sr_runtime sr_sample GTest::gtest GTest::gtest_main)
  # The allocation counter replaces operator new: only in the programs that
  # count (others may replace it themselves).
  if(name MATCHES "^test_alloc" OR name STREQUAL "test_cascade" OR name STREQUAL "test_people_cue")
    target_link_libraries(${name} PRIVATE sr_alloc_hooks)
  endif()
  # The C interface is tested through the shared library a player links.
  if(name STREQUAL "test_c_api")
    target_link_libraries(${name} PRIVATE sr_shared)
  endif()
  target_compile_definitions(${name} PRIVATE
    SR_BIN_DIR="${CMAKE_BINARY_DIR}/bin" SR_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SR_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data/stereo"
    SR_SANITIZED=$<BOOL:${SR_SANITIZE}>)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  add_dependencies(${name} stereoretarget stereoretarget-sample)
  # test_v4l2 needs the real driver: it runs inside the VM (the v4l2 block below).
  if(name MATCHES "^test_display")
    # Timing-sensitive (pacing, screenshots): never next to another test.
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 120 RUN_SERIAL TRUE)
  elseif(NOT name STREQUAL "test_v4l2")
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
  endif()
endforeach()

if(SR_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()

# --- floors: no include runs up a floor of the source tree (tools/check-floors.sh)
add_test(NAME Floors.NoIncludeRunsUpAFloor COMMAND sh ${PROJECT_SOURCE_DIR}/tools/check-floors.sh ${PROJECT_SOURCE_DIR})

# --- v4l2
# test_v4l2 runs against the real v4l2loopback driver inside a qemu VM built
# from Debian packages (tools/v4l2-vm/, docs/V4L2.md): run-test.sh builds the
# image under the build dir when its inputs changed, boots it, runs the
# program there and returns its status. Without qemu, the headers or the
# network to Debian's archive it fails; it never skips.
if(TARGET test_v4l2)
  target_link_libraries(test_v4l2 PRIVATE sr_alloc_hooks)
  add_test(NAME v4l2_loopback_vm
    COMMAND ${PROJECT_SOURCE_DIR}/tools/v4l2-vm/run-test.sh ${CMAKE_BINARY_DIR})
  set_tests_properties(v4l2_loopback_vm PROPERTIES TIMEOUT 400 RUN_SERIAL TRUE)
endif()
# --- end v4l2

# --- display
# test_display drives the SDL2 window under its own Xvfb (Debian xvfb):
# libX11 (Debian libx11-dev) for the screenshots and the resize, SDL2 to
# play the user's keys with SDL_PushEvent, the allocation counter for the
# steady-state check.
if(TARGET test_display)
  pkg_check_modules(X11 REQUIRED IMPORTED_TARGET x11)
  target_sources(test_display PRIVATE xvfb_support.cpp)
  target_link_libraries(test_display PRIVATE PkgConfig::X11 PkgConfig::SDL2 sr_alloc_hooks)
endif()
# --- end display

# --- display aspect: --aspect display under Xvfb, with the
# display test's Xvfb helpers.
if(TARGET test_display_aspect)
  target_sources(test_display_aspect PRIVATE xvfb_support.cpp)
  target_link_libraries(test_display_aspect PRIVATE PkgConfig::X11)
endif()
