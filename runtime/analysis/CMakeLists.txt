# The significance stage: saliency, volumetric segmentation, object
# significance (Eq. 1), significant content (Eq. 7) and boundary weights (Eq. 8).
file(GLOB SR_ANALYSIS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(sr_analysis STATIC ${SR_ANALYSIS_SOURCES})
target_include_directories(sr_analysis PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sr_analysis PUBLIC sr_platform sr_solver sr_io)
# The frame loop is integer-heavy and linear: let GCC vectorise it fully.
# -O3 changes no floating-point semantics (no -ffast-math, so no reordered
# reductions; -ffp-contract=off is set project-wide).
target_compile_options(sr_analysis PRIVATE -O3)
