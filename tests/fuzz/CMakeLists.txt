# libFuzzer targets. Built only with -DSR_BUILD_FUZZERS=ON by clang
# (tools/fuzz.sh): the project libraries are compiled with
# -fsanitize=fuzzer-no-link,address,undefined (SR_SANITIZE plus the
# CMAKE_CXX_FLAGS that tools/fuzz.sh passes), the targets below link the
# libFuzzer driver.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "SR_BUILD_FUZZERS needs clang (libFuzzer): configure with CXX=clang++-14, see tools/fuzz.sh")
endif()
if(NOT SR_SANITIZE)
  message(FATAL_ERROR "SR_BUILD_FUZZERS needs -DSR_SANITIZE=ON (address + undefined sanitizers): see tools/fuzz.sh")
endif()
if(NOT CMAKE_CXX_FLAGS MATCHES "fuzzer-no-link")
  message(WARNING "the project libraries get no coverage instrumentation: pass "
                  "-DCMAKE_C_FLAGS=-fsanitize=fuzzer-no-link -DCMAKE_CXX_FLAGS=-fsanitize=fuzzer-no-link (tools/fuzz.sh does)")
endif()

# fuzz_<name> from fuzz_<name>.cpp; extra sources and definitions per target.
function(sr_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEFINITIONS;LIBRARIES" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name} PRIVATE ${ARG_LIBRARIES})
  target_compile_definitions(${name} PRIVATE ${ARG_DEFINITIONS})
endfunction()

sr_add_fuzzer(fuzz_options SOURCES fuzz_options.cpp LIBRARIES sr_runtime)
sr_add_fuzzer(fuzz_layout SOURCES fuzz_layout.cpp LIBRARIES sr_io)
sr_add_fuzzer(fuzz_pipeline SOURCES fuzz_pipeline.cpp LIBRARIES sr_cli)
# The same pipeline target with the N-th allocation failing (alloc_fail.h).
sr_add_fuzzer(fuzz_pipeline_allocfail SOURCES fuzz_pipeline.cpp alloc_fail.cpp
              DEFINITIONS SR_FUZZ_ALLOC_FAIL=1 LIBRARIES sr_cli)
# The replaced allocator runs inside AddressSanitizer's own start-up, before
# the sanitizer and coverage runtimes may be called: no instrumentation in it
# (and -O2 so its atomics are inline, not calls).
set_source_files_properties(alloc_fail.cpp PROPERTIES COMPILE_OPTIONS "-fno-sanitize=all;-O2")

# The solver and the significance stage read no untrusted bytes, only pixels
# and meshes; libFuzzer's comparison tracing (trace-cmp) in their numeric
# loops took two thirds of a warp run's time (perf). Edge coverage stays.
target_compile_options(sr_solver PRIVATE -fno-sanitize-coverage=trace-cmp)
target_compile_options(sr_analysis PRIVATE -fno-sanitize-coverage=trace-cmp)
