# The sample generator is a library too: tests build clips in memory with it.
file(GLOB SR_SAMPLE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sample/*.cpp)
list(FILTER SR_SAMPLE_SOURCES EXCLUDE REGEX ".*/sample_main\\.cpp$")
add_library(sr_sample STATIC ${SR_SAMPLE_SOURCES})
target_include_directories(sr_sample PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sr_sample PUBLIC sr_platform sr_io nlohmann_json::nlohmann_json)

add_executable(stereoretarget-sample sample/sample_main.cpp)
target_link_libraries(stereoretarget-sample PRIVATE sr_sample)

add_executable(stereoretarget stereoretarget_main.cpp)
target_link_libraries(stereoretarget PRIVATE sr_cli sr_alloc_hooks)

# The embedding example, built in-tree against the shared library; a test
# also builds it against the installed package (tests/test_install.cpp).
add_executable(embed_example embed_example.c)
target_link_libraries(embed_example PRIVATE sr_shared)
if(SR_SANITIZE AND CMAKE_C_COMPILER_ID STREQUAL "Clang")
  # clang links the sanitizer runtimes statically into executables, and a C
  # link leaves out their C++ part, which UBSan's vptr and function checks
  # inside libstereoretarget need (GCC's runtimes are shared libraries).
  target_link_options(embed_example PRIVATE -fsanitize-link-c++-runtime)
  target_link_libraries(embed_example PRIVATE stdc++)
endif()
add_subdirectory(eval)
