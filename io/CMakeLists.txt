file(GLOB SR_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(sr_io STATIC ${SR_IO_SOURCES})
target_include_directories(sr_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sr_io PUBLIC sr_runtime_core PkgConfig::LIBAV)
