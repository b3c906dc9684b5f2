#pragma once
// A private X server for the display tests: starts Xvfb on a display number
// it picks itself (-displayfd, so parallel tests never collide), points
// DISPLAY at it, and reads pixels back from the screen with XGetImage.
// Every wait has a timeout; the server is killed by the destructor (and by
// the kernel if the test process dies: PR_SET_PDEATHSIG).
//
// No X11 header leaks from here (Xlib's `Status` and `None` macros would
// clash with the project's names): windows are plain X ids.
#include <cstdint>
#include <string>
#include <vector>

#include <sys/types.h>

namespace sr::test {

struct Rgb {
  int r = 0, g = 0, b = 0;
};

// Pixels of a screen rectangle, 8-bit RGB, row major.
struct Screenshot {
  int x = 0, y = 0, width = 0, height = 0;  // where on the root window
  std::vector<uint8_t> rgb;
  Rgb at(int px, int py) const {
    const std::size_t i = (static_cast<std::size_t>(py) * width + px) * 3;
    return {rgb[i], rgb[i + 1], rgb[i + 2]};
  }
};

struct WindowRect {
  int x = 0, y = 0, width = 0, height = 0;  // root coordinates
};

class Xvfb {
 public:
  Xvfb() = default;
  ~Xvfb();
  Xvfb(const Xvfb&) = delete;
  Xvfb& operator=(const Xvfb&) = delete;

  // Starts `Xvfb -displayfd N -screen 0 WxHx24 -nolisten tcp`, waits (at most
  // `timeout_s`) until it accepts a connection, and sets DISPLAY in this
  // process's environment. The server's output goes to `log_path`. False with
  // `error` set when it cannot.
  bool start(int width, int height, const std::string& log_path, std::string* error, double timeout_s = 15.0);
  // SIGTERM, then SIGKILL after 5 s; unsets nothing (DISPLAY is left dangling).
  void stop();
  const std::string& display_name() const { return display_; }

  // The window whose WM_NAME starts with `title`, polled until it appears
  // and is mapped (at most `timeout_s`); 0 when none.
  unsigned long find_window(const std::string& title, double timeout_s = 5.0);
  bool window_rect(unsigned long window, WindowRect* out);
  // XMoveResizeWindow to the screen's top-left corner (so the whole window
  // stays on screen for screenshots) + XSync: the owner gets its
  // ConfigureNotify next.
  bool resize_window(unsigned long window, int width, int height);
  // XGetImage of a root rectangle. Waits for the server to have processed
  // everything sent before (XSync on this connection; the SDL client's own
  // requests are flushed by SDL before its present returns).
  bool screenshot(int x, int y, int width, int height, Screenshot* out, std::string* error);
  bool screenshot_window(unsigned long window, Screenshot* out, std::string* error);
  // From now on, counts the top-level windows mapped on the screen
  // (MapNotify on the root window); windows_mapped() reads the count so far.
  bool watch_maps();
  int windows_mapped();
  // Sends a key press and release (keysym name, e.g. "o", "space") to
  // `window` with XSendEvent: SDL takes it like a typed key.
  bool send_key(unsigned long window, const std::string& keysym_name);

 private:
  pid_t pid_ = -1;
  std::string display_;
  void* connection_ = nullptr;  // Display*
  int windows_mapped_ = 0;
};

// A lossless side-by-side clip of two identical 320x180 eyes (25 fps,
// `seconds` long), each four flat quadrants in `colours` (top-left,
// top-right, bottom-left, bottom-right), so a screenshot's colours are known.
// "" on success, else ffmpeg's error.
std::string make_quadrants_sbs_clip(const std::string& path, const Rgb (&colours)[4], int seconds);

// The bounding box of the pixels of `shot` brighter than `threshold` on any
// channel (the picture inside black letterbox bars); width 0 if none.
WindowRect non_black_box(const Screenshot& shot, int threshold = 24);

}  // namespace sr::test
