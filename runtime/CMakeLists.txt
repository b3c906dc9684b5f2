# sr_runtime_core: the picture and status types every library shares.
add_library(sr_runtime_core STATIC image.cpp mesh.cpp)
target_include_directories(sr_runtime_core PUBLIC ${PROJECT_SOURCE_DIR})

# sr_runtime: methods, renderer and the pipeline.
file(GLOB SR_RUNTIME_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM SR_RUNTIME_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/image.cpp ${CMAKE_CURRENT_SOURCE_DIR}/mesh.cpp)
add_library(sr_runtime STATIC ${SR_RUNTIME_SOURCES})
target_link_libraries(sr_runtime PUBLIC sr_runtime_core sr_analysis sr_io sr_solver sr_platform nlohmann_json::nlohmann_json Threads::Threads)

add_subdirectory(analysis)
