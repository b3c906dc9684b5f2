# sr_platform: what faces the OS, and the value types every floor shares
# (Status, Size, stereo layouts and eye geometry, Image420, the warp mesh,
# huge-page buffers).
add_library(sr_platform STATIC process_stats.cpp alloc_counter_scope.cpp stop_signal.cpp fault_injection.cpp thread_name.cpp
            image.cpp mesh.cpp huge_pages.cpp stereo_layout.cpp)
target_include_directories(sr_platform PUBLIC ${PROJECT_SOURCE_DIR})

# The allocation-counting replacements of operator new and malloc: an object
# library, linked on purpose into the programs and tests that report
# steady_state_allocations.
add_library(sr_alloc_hooks OBJECT alloc_counter_hooks.cpp)
target_include_directories(sr_alloc_hooks PUBLIC ${PROJECT_SOURCE_DIR})
