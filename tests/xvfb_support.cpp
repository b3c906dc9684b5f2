#include "tests/xvfb_support.h"

#include "tests/test_support.h"

#include <X11/Xlib.h>
#include <X11/Xutil.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SR_XVFB_ASAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define SR_XVFB_ASAN 1
#endif
#if defined(SR_XVFB_ASAN)
#include <sanitizer/lsan_interface.h>
#endif

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <thread>

namespace sr::test {

namespace {

using Clock = std::chrono::steady_clock;

// Xlib loads modules with dlopen (keyboard, input method) and unloads them at
// XCloseDisplay: what they keep is reported by LeakSanitizer with unnamed
// stacks. Exempt on this thread, sanitizer builds only.
struct XlibLeaksExempt {
#if defined(SR_XVFB_ASAN)
  XlibLeaksExempt() { __lsan_disable(); }
  ~XlibLeaksExempt() { __lsan_enable(); }
#else
  XlibLeaksExempt() {}
  ~XlibLeaksExempt() {}
#endif
};

// Xlib's default error handler exits the process; a test must report instead
// (a window that vanished between two calls is a failed check, not an exit).
int last_x_error = 0;
int record_x_error(Display*, XErrorEvent* e) {
  last_x_error = e->error_code;
  return 0;
}

Display* dpy(void* p) { return static_cast<Display*>(p); }

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Depth-first search for a window whose name starts with `title` below `w`.
::Window find_named(Display* d, ::Window w, const std::string& title) {
  char* name = nullptr;
  if (XFetchName(d, w, &name) && name) {
    const bool match = std::string(name).rfind(title, 0) == 0;
    XFree(name);
    if (match) return w;
  }
  ::Window root_return = 0, parent = 0, *children = nullptr;
  unsigned int n = 0;
  if (!XQueryTree(d, w, &root_return, &parent, &children, &n)) return 0;
  ::Window found = 0;
  for (unsigned int i = 0; i < n && !found; ++i) found = find_named(d, children[i], title);
  if (children) XFree(children);
  return found;
}

}  // namespace

Xvfb::~Xvfb() { stop(); }

bool Xvfb::start(int width, int height, const std::string& log_path, std::string* error, double timeout_s) {
  stop();
  int fds[2];
  if (pipe2(fds, O_CLOEXEC) != 0) return *error = "pipe: " + std::string(std::strerror(errno)), false;
  const std::string screen = std::to_string(width) + "x" + std::to_string(height) + "x24";
  const pid_t parent = getpid();
  const pid_t pid = fork();
  if (pid < 0) {
    close(fds[0]);
    close(fds[1]);
    return *error = "fork: " + std::string(std::strerror(errno)), false;
  }
  if (pid == 0) {
    // The server dies with the test, even when the test crashes.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(127);
    const int log = open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (log >= 0) {
      dup2(log, 1);
      dup2(log, 2);
    }
    // fd 3 is the -displayfd pipe (without O_CLOEXEC after dup2).
    dup2(fds[1], 3);
    execlp("Xvfb", "Xvfb", "-displayfd", "3", "-screen", "0", screen.c_str(), "-nolisten", "tcp", "-noreset",
           static_cast<char*>(nullptr));
    _exit(127);
  }
  close(fds[1]);
  pid_ = pid;
  const auto t0 = Clock::now();
  // Xvfb writes its display number and a newline once it listens.
  std::string number;
  while (number.empty() || number.back() != '\n') {
    pollfd p{fds[0], POLLIN, 0};
    const int left_ms = static_cast<int>((timeout_s - since(t0)) * 1000);
    if (left_ms <= 0 || poll(&p, 1, left_ms) <= 0) break;
    char buf[16];
    const ssize_t n = read(fds[0], buf, sizeof buf);
    if (n <= 0) break;
    number.append(buf, static_cast<std::size_t>(n));
  }
  close(fds[0]);
  if (number.empty() || number.back() != '\n') {
    stop();
    return *error = "Xvfb did not start within " + std::to_string(timeout_s) + " s (is the xvfb package installed? log: " +
                    log_path + ")",
           false;
  }
  number.pop_back();
  display_ = ":" + number;
  XSetErrorHandler(record_x_error);
  while (!connection_ && since(t0) < timeout_s) {
    XlibLeaksExempt exempt;
    connection_ = XOpenDisplay(display_.c_str());
    if (!connection_) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  if (!connection_) {
    stop();
    return *error = "cannot connect to Xvfb on " + display_, false;
  }
  setenv("DISPLAY", display_.c_str(), 1);
  return true;
}

void Xvfb::stop() {
  if (connection_) {
    XlibLeaksExempt exempt;
    XCloseDisplay(dpy(connection_));
  }
  connection_ = nullptr;
  if (pid_ <= 0) return;
  kill(pid_, SIGTERM);
  const auto t0 = Clock::now();
  int status = 0;
  while (waitpid(pid_, &status, WNOHANG) == 0) {
    if (since(t0) > 5.0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  pid_ = -1;
}

unsigned long Xvfb::find_window(const std::string& title, double timeout_s) {
  if (!connection_) return 0;
  Display* d = dpy(connection_);
  const auto t0 = Clock::now();
  do {
    XSync(d, False);
    const ::Window w = find_named(d, DefaultRootWindow(d), title);
    XWindowAttributes a{};
    if (w && XGetWindowAttributes(d, w, &a) && a.map_state == IsViewable) return w;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  } while (since(t0) < timeout_s);
  return 0;
}

bool Xvfb::window_rect(unsigned long window, WindowRect* out) {
  if (!connection_) return false;
  Display* d = dpy(connection_);
  XWindowAttributes a{};
  last_x_error = 0;
  if (!XGetWindowAttributes(d, window, &a) || last_x_error) return false;
  int x = 0, y = 0;
  ::Window child = 0;
  if (!XTranslateCoordinates(d, window, DefaultRootWindow(d), 0, 0, &x, &y, &child)) return false;
  *out = {x, y, a.width, a.height};
  return true;
}

bool Xvfb::resize_window(unsigned long window, int width, int height) {
  if (!connection_) return false;
  Display* d = dpy(connection_);
  last_x_error = 0;
  XMoveResizeWindow(d, window, 0, 0, static_cast<unsigned>(width), static_cast<unsigned>(height));
  XSync(d, False);
  return last_x_error == 0;
}

bool Xvfb::screenshot(int x, int y, int width, int height, Screenshot* out, std::string* error) {
  if (!connection_) return *error = "no X connection", false;
  Display* d = dpy(connection_);
  XSync(d, False);
  last_x_error = 0;
  XImage* image = XGetImage(d, DefaultRootWindow(d), x, y, static_cast<unsigned>(width),
                            static_cast<unsigned>(height), AllPlanes, ZPixmap);
  if (!image || last_x_error) {
    if (image) XDestroyImage(image);
    return *error = "XGetImage failed (X error " + std::to_string(last_x_error) + ")", false;
  }
  // The 24-bit TrueColor visual of Xvfb: channels by their masks.
  auto shift_of = [](unsigned long mask) {
    int s = 0;
    while (mask && !(mask & 1)) mask >>= 1, ++s;
    return s;
  };
  const int rs = shift_of(image->red_mask), gs = shift_of(image->green_mask), bs = shift_of(image->blue_mask);
  out->x = x;
  out->y = y;
  out->width = width;
  out->height = height;
  out->rgb.assign(static_cast<std::size_t>(width) * height * 3, 0);
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < width; ++c) {
      const unsigned long p = XGetPixel(image, c, r);
      uint8_t* o = &out->rgb[(static_cast<std::size_t>(r) * width + c) * 3];
      o[0] = static_cast<uint8_t>((p & image->red_mask) >> rs);
      o[1] = static_cast<uint8_t>((p & image->green_mask) >> gs);
      o[2] = static_cast<uint8_t>((p & image->blue_mask) >> bs);
    }
  XDestroyImage(image);
  return true;
}

bool Xvfb::screenshot_window(unsigned long window, Screenshot* out, std::string* error) {
  WindowRect r;
  if (!window_rect(window, &r)) return *error = "the window is gone", false;
  return screenshot(r.x, r.y, r.width, r.height, out, error);
}

bool Xvfb::watch_maps() {
  if (!connection_) return false;
  Display* d = dpy(connection_);
  last_x_error = 0;
  XSelectInput(d, DefaultRootWindow(d), SubstructureNotifyMask);
  XSync(d, False);
  windows_mapped_ = 0;
  return last_x_error == 0;
}

int Xvfb::windows_mapped() {
  if (!connection_) return 0;
  Display* d = dpy(connection_);
  XSync(d, False);
  while (XPending(d) > 0) {
    XEvent e;
    XNextEvent(d, &e);
    if (e.type == MapNotify) ++windows_mapped_;
  }
  return windows_mapped_;
}

bool Xvfb::send_key(unsigned long window, const std::string& keysym_name) {
  if (!connection_) return false;
  XlibLeaksExempt exempt;
  Display* d = dpy(connection_);
  const KeySym sym = XStringToKeysym(keysym_name.c_str());
  if (sym == NoSymbol) return false;
  XKeyEvent e{};
  e.display = d;
  e.window = window;
  e.root = DefaultRootWindow(d);
  e.subwindow = 0;
  e.time = CurrentTime;
  e.same_screen = True;
  e.keycode = XKeysymToKeycode(d, sym);
  e.type = KeyPress;
  last_x_error = 0;
  XSendEvent(d, window, True, KeyPressMask, reinterpret_cast<XEvent*>(&e));
  e.type = KeyRelease;
  XSendEvent(d, window, True, KeyReleaseMask, reinterpret_cast<XEvent*>(&e));
  XSync(d, False);
  return last_x_error == 0;
}

WindowRect non_black_box(const Screenshot& shot, int threshold) {
  int x0 = shot.width, y0 = shot.height, x1 = -1, y1 = -1;
  for (int r = 0; r < shot.height; ++r)
    for (int c = 0; c < shot.width; ++c) {
      const Rgb p = shot.at(c, r);
      if (p.r > threshold || p.g > threshold || p.b > threshold) {
        x0 = std::min(x0, c);
        x1 = std::max(x1, c);
        y0 = std::min(y0, r);
        y1 = std::max(y1, r);
      }
    }
  if (x1 < 0) return {};
  return {x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}

std::string make_quadrants_sbs_clip(const std::string& path, const Rgb (&colours)[4], int seconds) {
  std::string inputs;
  for (const Rgb& c : colours) {
    char colour[96];
    std::snprintf(colour, sizeof colour, "color=c=0x%02X%02X%02X:s=160x90:r=25:d=%d", c.r, c.g, c.b, seconds);
    inputs += std::string(" -f lavfi -i ") + colour;
  }
  const CommandResult made = run("ffmpeg -v error -y" + inputs +
                                 " -filter_complex \"[0][1]hstack[t];[2][3]hstack[b];[t][b]vstack,format=yuv420p,"
                                 "split[l][r];[l][r]hstack\" -c:v ffv1 " + path);
  return made.exit_code == 0 ? "" : "ffmpeg failed: " + made.stderr_text;
}

}  // namespace sr::test
