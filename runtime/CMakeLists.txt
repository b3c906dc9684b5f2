# sr_runtime: methods, renderer and the pipeline.
file(GLOB SR_RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM SR_RUNTIME_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/c_api.cpp ${CMAKE_CURRENT_SOURCE_DIR}/file_pipeline.cpp)
add_library(sr_runtime STATIC ${SR_RUNTIME_SOURCES})
target_link_libraries(sr_runtime PUBLIC sr_analysis sr_io sr_solver sr_platform nlohmann_json::nlohmann_json Threads::Threads)

# sr_capi: the C interface of stereoretarget.h, linked statically (the
# command-line program retargets through it, as a player does).
add_library(sr_capi STATIC c_api.cpp)
target_link_libraries(sr_capi PUBLIC sr_runtime)
target_compile_definitions(sr_capi PRIVATE SR_VERSION_STRING="${PROJECT_VERSION}")

# sr_cli: the command-line program's run (decode, retarget through sr_capi,
# output). It uses the C interface for retargeting and nothing private of the
# Retargeter (file_pipeline.cpp includes stereoretarget.h, not retargeter.h).
add_library(sr_cli STATIC file_pipeline.cpp)
target_link_libraries(sr_cli PUBLIC sr_capi sr_runtime)


add_subdirectory(analysis)

# libstereoretarget: the embedding library, a shared object that exports only
# the C interface of stereoretarget.h (everything else has hidden visibility).
add_library(sr_shared SHARED c_api.cpp)
target_link_libraries(sr_shared PRIVATE $<BUILD_INTERFACE:sr_runtime>)
target_include_directories(sr_shared INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/stereoretarget>)
set_target_properties(sr_shared PROPERTIES OUTPUT_NAME stereoretarget EXPORT_NAME stereoretarget
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
target_compile_definitions(sr_shared PRIVATE SR_VERSION_STRING="${PROJECT_VERSION}")
target_link_options(sr_shared PRIVATE -Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/stereoretarget.map)
set_property(TARGET sr_shared APPEND PROPERTY LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/stereoretarget.map)
