add_library(sr_platform STATIC process_stats.cpp)
target_include_directories(sr_platform PUBLIC ${PROJECT_SOURCE_DIR})
