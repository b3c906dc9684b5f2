find_package(GTest REQUIRED)
include(GoogleTest)

# Every tests/test_*.cpp is one GoogleTest program; its tests are discovered
# by ctest one by one. SR_BIN_DIR and SR_SOURCE_DIR let end-to-end tests run
# the programs and find fixtures.
file(GLOB SR_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
list(FILTER SR_TEST_SOURCES EXCLUDE REGEX ".*/test_support\\.cpp$")
foreach(source ${SR_TEST_SOURCES})
  get_filename_component(name ${source} NAME_WE)
  add_executable(${name} ${source} test_support.cpp)
  target_link_libraries(${name} PRIVATE sr_runtime sr_sample GTest::gtest GTest::gtest_main)
  # The allocation counter replaces operator new: only in the programs that
  # count (others may replace it themselves).
  if(name MATCHES "^test_alloc")
    target_link_libraries(${name} PRIVATE sr_alloc_hooks)
  endif()
  target_compile_definitions(${name} PRIVATE
    SR_BIN_DIR="${CMAKE_BINARY_DIR}/bin" SR_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    SR_SHARED_DATA_DIR="${PROJECT_SOURCE_DIR}/../shared/data/stereo"
    SR_SANITIZED=$<BOOL:${SR_SANITIZE}>)
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  add_dependencies(${name} stereoretarget stereoretarget-sample)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endforeach()

if(SR_BUILD_BENCHMARKS)
  add_subdirectory(bench)
endif()
