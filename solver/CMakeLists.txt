# The warp energy (Eq. 2-6 of the paper) and its conjugate-gradient solver.
file(GLOB SR_SOLVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(sr_solver STATIC ${SR_SOLVER_SOURCES})
target_include_directories(sr_solver PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sr_solver PUBLIC sr_platform Eigen3::Eigen)
# -O2's "very cheap" vectoriser skips loops of unknown trip count, i.e. every
# stencil and time-line loop; the dynamic cost model vectorises them. Element-
# wise loops only: without -ffast-math the compiler does not reassociate
# reductions, so the bits are those of the scalar code.
target_compile_options(sr_solver PRIVATE $<$<CXX_COMPILER_ID:GNU>:-fvect-cost-model=dynamic>)
