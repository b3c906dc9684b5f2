file(GLOB SR_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(sr_io STATIC ${SR_IO_SOURCES})
target_include_directories(sr_io PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sr_io PUBLIC sr_platform PkgConfig::LIBAV)
# SDL2 (Debian libsdl2-dev): the display window and audio device of
# display_output.cpp. Private: no header of sr_io includes SDL; GLOBAL so the
# display test can use SDL_PushEvent to play the user's keys.
pkg_check_modules(SDL2 REQUIRED IMPORTED_TARGET GLOBAL sdl2)
target_link_libraries(sr_io PRIVATE PkgConfig::SDL2)
