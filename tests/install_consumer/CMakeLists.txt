# Builds tools/embed_example.c against an INSTALLED libstereoretarget, the way
# a player's build would: find_package(stereoretarget CONFIG REQUIRED).
cmake_minimum_required(VERSION 3.25)
project(stereoretarget_consumer C)
find_package(stereoretarget CONFIG REQUIRED)
add_executable(embed_example ${EXAMPLE_SOURCE})
target_link_libraries(embed_example PRIVATE stereoretarget::stereoretarget)
