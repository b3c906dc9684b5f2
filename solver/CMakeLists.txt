# The warp energy and its solver arrive with the solver issue; the target
# exists now so that runtime/ can already depend on it.
add_library(sr_solver STATIC solver_info.cpp)
target_include_directories(sr_solver PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sr_solver PUBLIC Eigen3::Eigen)
