# The evaluation (docs/EVAL.md): metrics as a library the tests link, and the
# stereoretarget-eval program that runs the built stereoretarget per method.
add_library(sr_eval STATIC metrics.cpp features.cpp objects.cpp plot.cpp)
target_include_directories(sr_eval PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sr_eval PUBLIC sr_platform sr_io nlohmann_json::nlohmann_json)

add_executable(stereoretarget-eval eval_main.cpp)
target_link_libraries(stereoretarget-eval PRIVATE sr_eval sr_sample sr_runtime)
# It runs the program next to it.
add_dependencies(stereoretarget-eval stereoretarget)

# tests/CMakeLists.txt makes one program per tests/test_*.cpp linking only
# sr_runtime and sr_sample; the eval tests also need sr_eval and the eval
# program. The tests folder is added after tools/, so hook them up once the
# whole project has been read.
function(sr_eval_hook_tests)
  foreach(t test_eval test_methods_eval test_objects)
    if(TARGET ${t})
      target_link_libraries(${t} PRIVATE sr_eval)
      add_dependencies(${t} stereoretarget-eval)
    endif()
  endforeach()
endfunction()
cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL sr_eval_hook_tests)
