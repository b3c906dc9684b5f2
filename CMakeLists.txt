cmake_minimum_required(VERSION 3.25)
project(stereoretarget VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
# Everything is position independent so the static stages can go into the
# shared embedding library, which exports only the C interface.
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_CXX_VISIBILITY_PRESET hidden)
set(CMAKE_C_VISIBILITY_PRESET hidden)
set(CMAKE_VISIBILITY_INLINES_HIDDEN ON)
include(GNUInstallDirs)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()

option(SR_SANITIZE "Build with address + undefined behaviour sanitizers" OFF)
option(SR_TSAN "Build with the thread sanitizer (tools/test-tsan.sh)" OFF)
option(SR_BUILD_TESTS "Build the GoogleTest suites" ON)
option(SR_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

# Deterministic floating point: no -ffast-math anywhere, no FMA contraction
# (contraction would make results depend on the compiler's choices).
add_compile_options(-Wall -Wextra -Werror -ffp-contract=off)
if(SR_SANITIZE)
  # -Wno-mismatched-new-delete: GCC 12 flags the tests' replaced operator new
  # (allocation counting) as mismatched under the sanitizers, wrongly.
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all
                      $<$<COMPILE_LANGUAGE:CXX>:-Wno-mismatched-new-delete>)
  add_link_options(-fsanitize=address,undefined)
endif()
if(SR_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer $<$<COMPILE_LANGUAGE:CXX>:-Wno-mismatched-new-delete>)
  add_compile_definitions(SR_NO_IFUNC=1)  # runtime/analysis/segmentation.cpp
  add_link_options(-fsanitize=thread)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBAV REQUIRED IMPORTED_TARGET
  libavformat libavcodec libavutil libswscale libswresample)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
# nlohmann/json (Debian nlohmann-json3-dev, header only): reads and writes the
# truth, stats and warp-export JSON files; not used in the frame loop.
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)

add_subdirectory(platform)
add_subdirectory(io)
add_subdirectory(solver)
add_subdirectory(runtime)
add_subdirectory(tools)
# The libFuzzer targets (tools/fuzz.sh, docs/FUZZING.md).
option(SR_BUILD_FUZZERS "Build the libFuzzer targets of tests/fuzz (clang; tools/fuzz.sh)" OFF)
if(SR_BUILD_FUZZERS)
  add_subdirectory(tests/fuzz)
endif()
include(cmake/install.cmake)
if(SR_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
