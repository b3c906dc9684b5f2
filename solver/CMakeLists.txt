# The warp energy (Eq. 2-6 of the paper) and its conjugate-gradient solver.
file(GLOB SR_SOLVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(sr_solver STATIC ${SR_SOLVER_SOURCES})
target_include_directories(sr_solver PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sr_solver PUBLIC sr_runtime_core Eigen3::Eigen)
