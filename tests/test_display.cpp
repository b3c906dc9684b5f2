// The SDL2 display output under a private Xvfb: what the window shows
// (screenshots of the X screen, colours at known places, letterbox bars),
// resizing, the original/retargeted toggle, pacing, pause and quit, and the
// audio path (SDL's disk driver writes what the device played to a file).
// These tests fail, never skip, where Xvfb or SDL cannot run.
//
// Suite names contain "display" so `ctest -R display` selects them.
#include <SDL2/SDL.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <thread>
#include <vector>

#include "io/display_output.h"
#include "io/video_reader.h"
#include "platform/alloc_counter.h"
#include "tests/test_support.h"
#include "platform/stop_signal.h"
#include "tests/xvfb_support.h"

extern "C" {
#include <libavcodec/packet.h>
}

namespace sr {
namespace {

using Clock = std::chrono::steady_clock;
using test::Rgb;
using test::Screenshot;
using test::WindowRect;

double seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

struct Yuv {
  uint8_t y, u, v;
};

// Limited-range YUV to RGB with the matrix SDL picks for this resolution (the
// display output sets SDL_YUV_CONVERSION_AUTOMATIC): an independent
// reference for the renderer's conversion.
Rgb to_rgb(Yuv c, int width, int height) {
  const bool bt709 = SDL_GetYUVConversionModeForResolution(width, height) == SDL_YUV_CONVERSION_BT709;
  const double y = 1.164383 * (c.y - 16), u = c.u - 128.0, v = c.v - 128.0;
  const double r = bt709 ? y + 1.792741 * v : y + 1.596027 * v;
  const double g = bt709 ? y - 0.213249 * u - 0.532909 * v : y - 0.391762 * u - 0.812968 * v;
  const double b = bt709 ? y + 2.112402 * u : y + 2.017232 * u;
  auto clamp = [](double x) { return static_cast<int>(std::lround(std::clamp(x, 0.0, 255.0))); };
  return {clamp(r), clamp(g), clamp(b)};
}

// Four colours, clearly apart in RGB: red, green, blue, yellow (limited range).
constexpr Yuv kQuadrant[4] = {{81, 90, 240}, {145, 54, 34}, {41, 240, 110}, {210, 16, 146}};
// The "original" picture: white left half, magenta right half.
constexpr Yuv kOriginalLeft{235, 128, 128};
constexpr Yuv kOriginalRight{106, 202, 222};

void fill_rect(Image420& im, int x0, int y0, int x1, int y1, Yuv c) {
  for (int y = y0; y < y1; ++y) std::fill(im.row(0, y) + x0, im.row(0, y) + x1, c.y);
  for (int y = y0 / 2; y < (y1 + 1) / 2; ++y) {
    std::fill(im.row(1, y) + x0 / 2, im.row(1, y) + (x1 + 1) / 2, c.u);
    std::fill(im.row(2, y) + x0 / 2, im.row(2, y) + (x1 + 1) / 2, c.v);
  }
}

// Quadrants 0 1 / 2 3 (sizes even, so chroma splits exactly).
void make_quadrants(Image420& im, int w, int h) {
  im.allocate(w, h);
  fill_rect(im, 0, 0, w / 2, h / 2, kQuadrant[0]);
  fill_rect(im, w / 2, 0, w, h / 2, kQuadrant[1]);
  fill_rect(im, 0, h / 2, w / 2, h, kQuadrant[2]);
  fill_rect(im, w / 2, h / 2, w, h, kQuadrant[3]);
}

void make_halves(Image420& im, int w, int h) {
  im.allocate(w, h);
  fill_rect(im, 0, 0, w / 2, h, kOriginalLeft);
  fill_rect(im, w / 2, 0, w, h, kOriginalRight);
}

// Where a picture of display aspect dw:dh lands in a W x H window, computed
// here independently of the display output (centred, never stretched).
WindowRect expected_letterbox(int W, int H, int dw, int dh) {
  if (static_cast<int64_t>(W) * dh > static_cast<int64_t>(H) * dw) {
    const int w = static_cast<int>(std::lround(static_cast<double>(H) * dw / dh));
    return {(W - w) / 2, 0, w, H};
  }
  const int h = static_cast<int>(std::lround(static_cast<double>(W) * dh / dw));
  return {0, (H - h) / 2, W, h};
}

bool near(Rgb a, Rgb b, int tolerance) {
  return std::abs(a.r - b.r) <= tolerance && std::abs(a.g - b.g) <= tolerance && std::abs(a.b - b.b) <= tolerance;
}

// snprintf: GCC 12 warns wrongly (-Wrestrict) on "(" + std::to_string(...).
std::string str(Rgb c) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "(%d,%d,%d)", c.r, c.g, c.b);
  return buf;
}
std::string str(const WindowRect& r) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%dx%d+%d+%d", r.width, r.height, r.x, r.y);
  return buf;
}

// The renderer's YUV conversion and filtering are not bit exact; 10 of 255
// per channel is far below the distance between any two test colours.
constexpr int kTolerance = 10;

// Checks that `shot` shows the quadrant pattern (colours from a w x h
// source) inside `pic`, black outside it; "" when it does, else what differs.
std::string check_quadrant_colours(const Screenshot& shot, const WindowRect& pic, const Rgb (&colours)[4]) {
  std::string bad;
  for (int q = 0; q < 4; ++q) {
    // Sample a quarter of the way into each quadrant: centres of a 2x2 grid
    // of points per quadrant, away from the edges the filter blends.
    for (int sy = 0; sy < 2; ++sy)
      for (int sx = 0; sx < 2; ++sx) {
        const double fx = (q % 2) * 0.5 + 0.125 + 0.25 * sx, fy = (q / 2) * 0.5 + 0.125 + 0.25 * sy;
        const int x = pic.x + static_cast<int>(fx * pic.width), y = pic.y + static_cast<int>(fy * pic.height);
        const Rgb want = colours[q], got = shot.at(x, y);
        if (!near(got, want, kTolerance))
          bad += " quadrant " + std::to_string(q) + " at " + std::to_string(x) + "," + std::to_string(y) + ": " +
                 str(got) + " want " + str(want) + ";";
      }
  }
  const WindowRect box = test::non_black_box(shot);
  if (std::abs(box.x - pic.x) > 2 || std::abs(box.y - pic.y) > 2 || std::abs(box.width - pic.width) > 2 ||
      std::abs(box.height - pic.height) > 2)
    bad += " picture at " + str(box) + ", want " + str(pic) + ";";
  return bad;
}

std::string check_quadrants(const Screenshot& shot, const WindowRect& pic, int w, int h) {
  const Rgb colours[4] = {to_rgb(kQuadrant[0], w, h), to_rgb(kQuadrant[1], w, h), to_rgb(kQuadrant[2], w, h),
                          to_rgb(kQuadrant[3], w, h)};
  return check_quadrant_colours(shot, pic, colours);
}

std::string check_halves(const Screenshot& shot, const WindowRect& pic, int w, int h) {
  std::string bad;
  const Rgb left = to_rgb(kOriginalLeft, w, h), right = to_rgb(kOriginalRight, w, h);
  for (double fy : {0.2, 0.5, 0.8}) {
    const int y = pic.y + static_cast<int>(fy * pic.height);
    const int xl = pic.x + pic.width / 4, xr = pic.x + 3 * pic.width / 4;
    if (!near(shot.at(xl, y), left, kTolerance)) bad += " left " + str(shot.at(xl, y)) + " want " + str(left) + ";";
    if (!near(shot.at(xr, y), right, kTolerance))
      bad += " right " + str(shot.at(xr, y)) + " want " + str(right) + ";";
  }
  const WindowRect box = test::non_black_box(shot);
  if (std::abs(box.x - pic.x) > 2 || std::abs(box.y - pic.y) > 2 || std::abs(box.width - pic.width) > 2 ||
      std::abs(box.height - pic.height) > 2)
    bad += " picture at " + str(box) + ", want " + str(pic) + ";";
  return bad;
}

// The X server shows a client's drawing once it has processed that client's
// requests, which another connection cannot force: screenshots are retaken
// until `check` passes or `timeout_s` runs out; the last failure is returned.
template <class Check>
std::string wait_for_screen(test::Xvfb& x, unsigned long window, Check check, double timeout_s = 3.0) {
  const auto t0 = Clock::now();
  std::string last = "no screenshot";
  do {
    Screenshot shot;
    std::string error;
    if (!x.screenshot_window(window, &shot, &error)) {
      last = error;
    } else {
      last = check(shot);
      if (last.empty()) return "";
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
  } while (seconds(t0, Clock::now()) < timeout_s);
  return last;
}

void push_key(SDL_Keycode key) {
  SDL_Event e{};
  e.type = SDL_KEYDOWN;
  e.key.state = SDL_PRESSED;
  e.key.keysym.sym = key;
  ASSERT_EQ(SDL_PushEvent(&e), 1) << SDL_GetError();
}

DisplaySettings settings_for(Size stored, Size display, const std::string& title) {
  DisplaySettings s;
  s.frame_size = stored;
  s.frame_display = display;
  s.title = title;
  s.pace = false;
  return s;
}

// Each test starts its own Xvfb (ctest runs them as separate processes, and
// -displayfd picks a free display, so they may run in parallel).
class display_xvfb : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::scratch_dir();
    std::string error;
    ASSERT_TRUE(xvfb_.start(1280, 720, dir_ + "/xvfb.log", &error)) << error;
    setenv("SDL_AUDIODRIVER", "dummy", 1);
  }
  test::Xvfb xvfb_;
  std::string dir_;
};

// ---------------------------------------------------------------------------

class display_renderer : public display_xvfb, public ::testing::WithParamInterface<const char*> {};

TEST_P(display_renderer, ShowsTheFrameLetterboxedAtItsDisplayAspect) {
  if (std::string(GetParam()) != "default") setenv("SDL_RENDER_DRIVER", GetParam(), 1);
  Image420 frame;
  make_quadrants(frame, 640, 360);
  DisplayOutput out;
  ASSERT_TRUE(xvfb_.watch_maps());
  const Status st = out.open(settings_for({640, 360}, {640, 360}, "quadrants"));
  ASSERT_TRUE(st.is_ok()) << st.message();
  if (std::string(GetParam()) != "default") {
    EXPECT_EQ(out.renderer_name(), GetParam());
  }
  std::printf("renderer: %s\n", out.renderer_name().c_str());
  EXPECT_EQ(out.drawable_size(), (Size{640, 360}));
  ASSERT_TRUE(out.show(frame, nullptr, 0).is_ok());
  const unsigned long win = xvfb_.find_window("quadrants");
  ASSERT_NE(win, 0u) << "no window titled 'quadrants' on " << xvfb_.display_name();
  // One window appears: an OpenGL renderer makes SDL recreate the window,
  // so one shown before its renderer existed flashed up and was replaced.
  EXPECT_EQ(xvfb_.windows_mapped(), 1);
  WindowRect rect;
  ASSERT_TRUE(xvfb_.window_rect(win, &rect));
  EXPECT_EQ(rect.width, 640);
  EXPECT_EQ(rect.height, 360);
  const std::string bad = wait_for_screen(xvfb_, win, [&](const Screenshot& s) {
    return check_quadrants(s, expected_letterbox(640, 360, 640, 360), 640, 360);
  });
  EXPECT_EQ(bad, "");

  // A half-packed frame (stored 320x360, displayed 640x360) in a square
  // window: shown at 16:9, bars above and below.
  out.close();
  Image420 half;
  make_quadrants(half, 320, 360);
  DisplayOutput out2;
  ASSERT_TRUE(out2.open(settings_for({320, 360}, {640, 360}, "half")).is_ok());
  const unsigned long win2 = xvfb_.find_window("half");
  ASSERT_NE(win2, 0u);
  ASSERT_TRUE(xvfb_.resize_window(win2, 500, 500));
  Size resized;
  const auto t0 = Clock::now();
  while (!out2.take_resize(&resized) && seconds(t0, Clock::now()) < 3) {
    ASSERT_TRUE(out2.show(half, nullptr, 0).is_ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(resized, (Size{500, 500}));
  ASSERT_TRUE(out2.show(half, nullptr, 1).is_ok());
  const WindowRect pic = expected_letterbox(500, 500, 640, 360);
  EXPECT_EQ(pic.height, 281);
  EXPECT_EQ(wait_for_screen(xvfb_, win2, [&](const Screenshot& s) { return check_quadrants(s, pic, 320, 360); }), "");
}

INSTANTIATE_TEST_SUITE_P(renderers, display_renderer, ::testing::Values("default", "software"));

TEST_F(display_xvfb, ResizeIsReportedAndThePictureIsLetterboxedAgain) {
  Image420 frame;
  make_quadrants(frame, 640, 360);
  DisplayOutput out;
  ASSERT_TRUE(out.open(settings_for({640, 360}, {640, 360}, "resize")).is_ok());
  Size drawable;
  EXPECT_FALSE(out.take_resize(&drawable)) << "opening is not a resize";
  ASSERT_TRUE(out.show(frame, nullptr, 0).is_ok());
  const unsigned long win = xvfb_.find_window("resize");
  ASSERT_NE(win, 0u);

  // Taller than the picture: bars above and below; the non-black area keeps
  // 16:9 while the window became 4:5.
  ASSERT_TRUE(xvfb_.resize_window(win, 480, 600));
  const auto t0 = Clock::now();
  bool resized = false;
  while (!(resized = out.take_resize(&drawable)) && seconds(t0, Clock::now()) < 3) {
    ASSERT_TRUE(out.show(frame, nullptr, 1).is_ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(resized) << "take_resize() never reported the resize";
  EXPECT_EQ(drawable, (Size{480, 600}));
  EXPECT_EQ(out.drawable_size(), (Size{480, 600}));
  EXPECT_FALSE(out.take_resize(&drawable)) << "a resize is reported once";
  ASSERT_TRUE(out.show(frame, nullptr, 2).is_ok());
  EXPECT_EQ(wait_for_screen(xvfb_, win,
                            [&](const Screenshot& s) {
                              return check_quadrants(s, expected_letterbox(480, 600, 640, 360), 640, 360);
                            }),
            "");

  // The caller retargets to the window's aspect (4:5) and says so: the
  // picture then fills the window, no bars.
  Image420 retargeted;
  make_quadrants(retargeted, 480, 600);
  ASSERT_TRUE(out.set_frame_size({480, 600}, {480, 600}).is_ok());
  ASSERT_TRUE(out.show(retargeted, nullptr, 3).is_ok());
  EXPECT_EQ(wait_for_screen(xvfb_, win,
                            [&](const Screenshot& s) {
                              return check_quadrants(s, WindowRect{0, 0, 480, 600}, 480, 600);
                            }),
            "");
  // A frame of the old size is refused, not drawn wrongly.
  EXPECT_EQ(out.show(frame, nullptr, 4).code(), StatusCode::kInvalidArgument);

  // Wider than the picture: bars left and right.
  ASSERT_TRUE(xvfb_.resize_window(win, 900, 300));
  const auto t1 = Clock::now();
  while (!(resized = out.take_resize(&drawable)) && seconds(t1, Clock::now()) < 3) {
    ASSERT_TRUE(out.show(retargeted, nullptr, 5).is_ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(resized);
  EXPECT_EQ(drawable, (Size{900, 300}));
  ASSERT_TRUE(out.show(retargeted, nullptr, 6).is_ok());
  EXPECT_EQ(wait_for_screen(xvfb_, win,
                            [&](const Screenshot& s) {
                              return check_quadrants(s, expected_letterbox(900, 300, 480, 600), 480, 600);
                            }),
            "");
}

TEST_F(display_xvfb, FullscreenReportsTheScreenAsDrawable) {
  // Only the size: X11 fullscreen goes through the window manager
  // (_NET_WM_STATE_FULLSCREEN), and the bare Xvfb has none, so the window's
  // pixels stay at its old size there. What the screen shows fullscreen is
  // not tested here.
  Image420 frame;
  make_quadrants(frame, 480, 360);
  DisplaySettings s = settings_for({480, 360}, {480, 360}, "fullscreen");
  s.fullscreen = true;
  DisplayOutput out;
  ASSERT_TRUE(out.open(s).is_ok());
  const auto t0 = Clock::now();
  while (out.drawable_size() != Size{1280, 720} && seconds(t0, Clock::now()) < 3) {
    ASSERT_TRUE(out.show(frame, nullptr, 0).is_ok());
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(out.drawable_size(), (Size{1280, 720}));
}

TEST_F(display_xvfb, KeyOTogglesBetweenRetargetedAndOriginal) {
  // Retargeted 4:3, original 16:9 of another pattern: the screen tells which.
  Image420 frame, original;
  make_quadrants(frame, 480, 360);
  make_halves(original, 640, 360);
  DisplaySettings s = settings_for({480, 360}, {480, 360}, "toggle");
  s.original_size = {640, 360};
  s.original_display = {640, 360};
  DisplayOutput out;
  ASSERT_TRUE(out.open(s).is_ok());
  ASSERT_TRUE(out.show(frame, &original, 0).is_ok());
  const unsigned long win = xvfb_.find_window("toggle");
  ASSERT_NE(win, 0u);
  EXPECT_EQ(wait_for_screen(xvfb_, win,
                            [&](const Screenshot& sh) {
                              return check_quadrants(sh, WindowRect{0, 0, 480, 360}, 480, 360);
                            }),
            "");

  push_key(SDLK_o);
  ASSERT_TRUE(out.show(frame, &original, 1).is_ok());
  EXPECT_EQ(wait_for_screen(xvfb_, win,
                            [&](const Screenshot& sh) {
                              return check_halves(sh, expected_letterbox(480, 360, 640, 360), 640, 360);
                            }),
            "");

  // The same key typed on the X window (what a user does) toggles back.
  ASSERT_TRUE(xvfb_.send_key(win, "o"));
  const auto t0 = Clock::now();
  std::string bad;
  do {
    ASSERT_TRUE(out.show(frame, &original, 2).is_ok());
    Screenshot sh;
    std::string error;
    ASSERT_TRUE(xvfb_.screenshot_window(win, &sh, &error)) << error;
    bad = check_quadrants(sh, WindowRect{0, 0, 480, 360}, 480, 360);
    if (bad.empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(30));
  } while (seconds(t0, Clock::now()) < 3);
  EXPECT_EQ(bad, "");
  EXPECT_FALSE(out.quit_requested());

  // No original given to show(): the retargeted frame even when toggled.
  push_key(SDLK_o);
  ASSERT_TRUE(out.show(frame, nullptr, 3).is_ok());
  EXPECT_EQ(wait_for_screen(xvfb_, win,
                            [&](const Screenshot& sh) {
                              return check_quadrants(sh, WindowRect{0, 0, 480, 360}, 480, 360);
                            }),
            "");
}

// Runs show() for frames first..last (pts = index) and returns the seconds
// from the return of the first to the return of the last.
double show_frames(DisplayOutput& out, const Image420& frame, int first, int last) {
  EXPECT_TRUE(out.show(frame, nullptr, first).is_ok());
  const auto t0 = Clock::now();
  for (int i = first + 1; i <= last; ++i) EXPECT_TRUE(out.show(frame, nullptr, i).is_ok());
  return seconds(t0, Clock::now());
}

TEST_F(display_xvfb, PacesAtTheFrameRate) {
  // The software renderer: llvmpipe's OpenGL costs more CPU per present on a
  // machine without a GPU, which is the pacing's own noise, not its error.
  // (ShowCostPer1080pFrame measures both; SR_DISPLAY_TEST_RENDERER=opengl
  // measures this one with it.)
  const char* renderer = std::getenv("SR_DISPLAY_TEST_RENDERER");
  setenv("SDL_RENDER_DRIVER", renderer ? renderer : "software", 1);
  Image420 frame;
  make_quadrants(frame, 640, 360);
  for (const int fps : {25, 60}) {
    DisplaySettings s = settings_for({640, 360}, {640, 360}, "pace");
    s.pace = true;
    s.frame_rate = {fps, 1};
    s.time_base = {1, fps};
    DisplayOutput out;
    ASSERT_TRUE(out.open(s).is_ok());
    // One second of frames after the first.
    const double elapsed = show_frames(out, frame, 0, fps);
    EXPECT_NEAR(elapsed, 1.0, 0.1) << fps << " fps";
    const DisplayStats& st = out.stats();
    EXPECT_EQ(st.frames_shown, fps + 1);
    EXPECT_EQ(st.paced_frames, fps + 1);
    EXPECT_FALSE(st.audio_clock);
    const double mean_ms = 1000 * st.lateness_sum_s / st.paced_frames, max_ms = 1000 * st.lateness_max_s;
    std::printf("pacing at %d fps (%s renderer, 640x360): %.3f s for %d frames, lateness mean %.2f ms, max %.2f ms, "
                "late frames %lld\n",
                fps, out.renderer_name().c_str(), elapsed, fps, mean_ms, max_ms,
                static_cast<long long>(st.late_frames));
    RecordProperty("lateness_mean_ms_" + std::to_string(fps), std::to_string(mean_ms));
    RecordProperty("lateness_max_ms_" + std::to_string(fps), std::to_string(max_ms));
    // On average within half a frame period of the due time; a loaded
    // 2-core machine (llvmpipe, Xvfb and other tests share it) can delay
    // single frames by a few periods.
    EXPECT_LT(mean_ms, 1000.0 / fps / 2);
    EXPECT_LT(max_ms, 1000.0 / fps * 4);
    EXPECT_LE(st.late_frames, fps / 4);
    ASSERT_TRUE(out.close().is_ok());
  }
}

TEST_F(display_xvfb, AFrameQueueHoldsFramesUntilFullAndFlushesOnResizeAndClose) {
  Image420 frame, other;
  make_quadrants(frame, 640, 360);
  DisplaySettings s = settings_for({640, 360}, {640, 360}, "queue");
  s.pace = true;
  s.queue_frames = 3;
  // 10 fps: periods long enough that a loaded machine's slow present does
  // not make the next frame due already.
  s.frame_rate = {10, 1};
  s.time_base = {1, 10};
  DisplayOutput out;
  ASSERT_TRUE(out.open(s).is_ok());
  EXPECT_GE(out.memory_bytes(), 4u * 640 * 360 * 3 / 2) << "three queued frames and the one on screen";
  const auto t0 = Clock::now();
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(out.show(frame, nullptr, i).is_ok());
  EXPECT_LT(seconds(t0, Clock::now()), 0.1) << "a queue with room does not wait";
  EXPECT_EQ(out.stats().frames_shown, 0) << "the clock starts when the queue is full";
  // The caller may reuse its buffer at once: the queue holds copies.
  frame.fill(16, 128, 128);
  // Full: the oldest (pts 0) goes out now, this one is queued.
  ASSERT_TRUE(out.show(frame, nullptr, 3).is_ok());
  EXPECT_EQ(out.stats().frames_shown, 1);
  const unsigned long win = xvfb_.find_window("queue");
  ASSERT_NE(win, 0u);
  EXPECT_EQ(wait_for_screen(xvfb_, win,
                            [&](const Screenshot& sh) {
                              return check_quadrants(sh, WindowRect{0, 0, 640, 360}, 640, 360);
                            }),
            "")
      << "the first frame, not the black one given since";
  // A new frame size: the three queued frames go out first, at their times.
  const auto t1 = Clock::now();
  ASSERT_TRUE(out.set_frame_size({480, 360}, {480, 360}).is_ok());
  EXPECT_EQ(out.stats().frames_shown, 4);
  EXPECT_GT(seconds(t1, Clock::now()), 0.2);
  make_quadrants(other, 480, 360);
  for (int i = 4; i < 6; ++i) ASSERT_TRUE(out.show(other, nullptr, i).is_ok());
  EXPECT_EQ(out.stats().frames_shown, 4);
  // close() shows what is still queued.
  ASSERT_TRUE(out.close().is_ok());
  EXPECT_EQ(out.stats().frames_shown, 6);
  EXPECT_NEAR(out.stats().present_span_s, 5 * 0.1, 0.06);
  EXPECT_EQ(out.stats().late_frames, 0);
}

TEST_F(display_xvfb, LateFramesAreShownAtOnceAndCounted) {
  Image420 frame;
  make_quadrants(frame, 640, 360);
  DisplaySettings s = settings_for({640, 360}, {640, 360}, "late");
  s.pace = true;
  DisplayOutput out;
  ASSERT_TRUE(out.open(s).is_ok());
  ASSERT_TRUE(out.show(frame, nullptr, 0).is_ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // frames 1..7 are now late
  const auto t0 = Clock::now();
  for (int i = 1; i <= 5; ++i) ASSERT_TRUE(out.show(frame, nullptr, i).is_ok());
  EXPECT_LT(seconds(t0, Clock::now()), 0.1) << "late frames must not wait";
  EXPECT_EQ(out.stats().late_frames, 5);
  // Frame 10 is due 0.4 s after frame 0: it waits again.
  ASSERT_TRUE(out.show(frame, nullptr, 10).is_ok());
  EXPECT_GT(seconds(t0, Clock::now()), 0.05);
  EXPECT_EQ(out.stats().late_frames, 5);
}

TEST_F(display_xvfb, PauseBlocksUntilResumedAndQuitWhilePausedReturns) {
  Image420 frame;
  make_quadrants(frame, 640, 360);
  DisplaySettings s = settings_for({640, 360}, {640, 360}, "pause");
  s.pace = true;
  DisplayOutput out;
  ASSERT_TRUE(out.open(s).is_ok());
  ASSERT_TRUE(out.show(frame, nullptr, 0).is_ok());

  // Space pauses; a second space 0.6 s later resumes, and the frame due
  // 40 ms after the first is shown only then.
  push_key(SDLK_SPACE);
  std::thread resumer([] {
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
    push_key(SDLK_SPACE);
  });
  auto t0 = Clock::now();
  ASSERT_TRUE(out.show(frame, nullptr, 1).is_ok());
  const double paused_for = seconds(t0, Clock::now());
  resumer.join();
  EXPECT_GE(paused_for, 0.55);
  EXPECT_LT(paused_for, 1.5);
  EXPECT_FALSE(out.quit_requested());
  // The clock stood still while paused: frame 2, due 40 ms after frame 1,
  // is not late (had the clock run on, frames 1 and 2 would be ~0.6 s late).
  ASSERT_TRUE(out.show(frame, nullptr, 2).is_ok());
  EXPECT_EQ(out.stats().late_frames, 0);
  EXPECT_LT(out.stats().lateness_max_s, 0.2);

  // Paused, then q: show() returns without waiting for a resume.
  push_key(SDLK_SPACE);
  std::thread quitter([] {
    std::this_thread::sleep_for(std::chrono::milliseconds(400));
    push_key(SDLK_q);
  });
  t0 = Clock::now();
  ASSERT_TRUE(out.show(frame, nullptr, 3).is_ok());
  const double until_quit = seconds(t0, Clock::now());
  quitter.join();
  EXPECT_GE(until_quit, 0.35);
  EXPECT_LT(until_quit, 1.5);
  EXPECT_TRUE(out.quit_requested());
  // After a quit show() returns at once.
  t0 = Clock::now();
  ASSERT_TRUE(out.show(frame, nullptr, 100).is_ok());
  EXPECT_LT(seconds(t0, Clock::now()), 0.05);
  EXPECT_EQ(out.stats().frames_shown, 3);
}

// SIGINT while paused: the stop request ends the wait like q (a paused
// player must not hold a Ctrl-C until someone presses space).
TEST_F(display_xvfb, StopSignalWhilePausedReturns) {
  Image420 frame;
  make_quadrants(frame, 640, 360);
  DisplayOutput out;
  ASSERT_TRUE(out.open(settings_for({640, 360}, {640, 360}, "signal")).is_ok());
  ASSERT_TRUE(out.show(frame, nullptr, 0).is_ok());
  push_key(SDLK_SPACE);
  std::thread stopper([] {
    std::this_thread::sleep_for(std::chrono::milliseconds(400));
    platform::request_stop(SIGINT);
  });
  const auto t0 = Clock::now();
  ASSERT_TRUE(out.show(frame, nullptr, 1).is_ok());
  const double waited = seconds(t0, Clock::now());
  stopper.join();
  platform::clear_stop();
  EXPECT_GE(waited, 0.35);
  EXPECT_LT(waited, 1.5);
  EXPECT_TRUE(out.quit_requested());
}

TEST_F(display_xvfb, EscapeAndWindowCloseQuit) {
  Image420 frame;
  make_quadrants(frame, 640, 360);
  {
    DisplayOutput out;
    ASSERT_TRUE(out.open(settings_for({640, 360}, {640, 360}, "esc")).is_ok());
    push_key(SDLK_ESCAPE);
    ASSERT_TRUE(out.show(frame, nullptr, 0).is_ok());
    EXPECT_TRUE(out.quit_requested());
    EXPECT_EQ(out.stats().frames_shown, 0);
  }
  DisplayOutput out;
  ASSERT_TRUE(out.open(settings_for({640, 360}, {640, 360}, "close")).is_ok());
  SDL_Event e{};
  e.type = SDL_QUIT;
  ASSERT_EQ(SDL_PushEvent(&e), 1);
  ASSERT_TRUE(out.show(frame, nullptr, 0).is_ok());
  EXPECT_TRUE(out.quit_requested());
}

TEST_F(display_xvfb, OpenRefusesBadSettingsAndMissingDisplay) {
  DisplayOutput out;
  EXPECT_EQ(out.open(settings_for({0, 360}, {640, 360}, "bad")).code(), StatusCode::kInvalidArgument);
  DisplaySettings s = settings_for({640, 360}, {640, 360}, "bad");
  s.original_size = {640, 360};
  EXPECT_EQ(out.open(s).code(), StatusCode::kInvalidArgument);
  s = settings_for({640, 360}, {640, 360}, "bad");
  s.frame_rate = {0, 1};
  EXPECT_EQ(out.open(s).code(), StatusCode::kInvalidArgument);
  Image420 frame;
  make_quadrants(frame, 640, 360);
  EXPECT_EQ(out.show(frame, nullptr, 0).code(), StatusCode::kInvalidArgument) << "show before open";

  // No X server behind DISPLAY: a one-line error, not a crash or a hang.
  setenv("DISPLAY", ":9999", 1);
  const Status st = out.open(settings_for({640, 360}, {640, 360}, "nodisplay"));
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_EQ(st.message().find('\n'), std::string::npos);
  EXPECT_NE(st.message().find("DISPLAY"), std::string::npos) << st.message();
}

// ---------------------------------------------------------------------------
// Audio.

std::string make_clip(const std::string& dir, const std::string& args) {
  const std::string path = dir + "/clip.mkv";
  const auto r = test::run(test::bin("stereoretarget-sample") + " -o " + path + " --truth " + dir + "/truth.json " + args);
  EXPECT_EQ(r.exit_code, 0) << r.stderr_text;
  return path;
}

struct Playback {
  double seconds = 0;  // from the first show() to the return of close()
  double video_seconds = 0;  // from the first show() to the last
  int frames = 0;
  DisplayStats stats;
  std::vector<std::string> warnings;
};

// Plays `clip` through a DisplayOutput the way the pipeline does: audio
// packets are handed over as the reader meets them, then each frame.
Playback play(const std::string& clip, const std::string& title, bool arm_alloc_counter = false,
              int64_t* steady_allocations = nullptr) {
  Playback p;
  VideoReader reader;
  Status st = reader.open(clip);
  EXPECT_TRUE(st.is_ok()) << st.message();
  if (!st.is_ok()) return p;
  DisplaySettings s;
  s.frame_size = reader.info().size;
  s.frame_display = reader.info().size;
  s.frame_rate = reader.info().frame_rate;
  s.time_base = reader.info().time_base;
  s.audio = reader.audio_parameters();
  s.audio_time_base = reader.audio_time_base();
  s.title = title;
  s.warn = [&](const std::string& m) { p.warnings.push_back(m); };
  EXPECT_NE(s.audio, nullptr) << "the clip has no audio";
  DisplayOutput out;
  st = out.open(s);
  EXPECT_TRUE(st.is_ok()) << st.message();
  if (!st.is_ok()) return p;
  Image420 frame;
  frame.allocate(s.frame_size.width, s.frame_size.height);
  AVPacket* pkt = av_packet_alloc();
  Clock::time_point t0, t_last;
  int64_t pts = 0;
  for (;;) {
    st = reader.read_video(frame, &pts);
    if (st.is_eof()) break;
    EXPECT_TRUE(st.is_ok()) << st.message();
    if (!st.is_ok()) break;
    if (arm_alloc_counter && p.frames == 10) platform::alloc_counter_arm();
    while (reader.next_audio_packet(pkt).is_ok()) {
      EXPECT_TRUE(out.write_audio_packet(pkt).is_ok());
      av_packet_unref(pkt);
    }
    EXPECT_TRUE(out.show(frame, nullptr, pts).is_ok());
    if (p.frames == 0) t0 = Clock::now();
    t_last = Clock::now();
    ++p.frames;
  }
  if (arm_alloc_counter) {
    *steady_allocations = platform::alloc_counter_count();
    platform::alloc_counter_disarm();
  }
  for (int guard = 0; guard < 100; ++guard) {
    const Status d = reader.drain_audio();
    while (reader.next_audio_packet(pkt).is_ok()) {
      EXPECT_TRUE(out.write_audio_packet(pkt).is_ok());
      av_packet_unref(pkt);
    }
    if (d.is_ok()) break;
  }
  av_packet_free(&pkt);
  p.stats = out.stats();
  EXPECT_TRUE(out.close().is_ok());
  p.seconds = seconds(t0, Clock::now());
  p.video_seconds = seconds(t0, t_last);
  p.stats = out.stats();
  return p;
}

std::vector<float> read_floats(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::vector<float> v(bytes.size() / sizeof(float));
  std::memcpy(v.data(), bytes.data(), v.size() * sizeof(float));
  return v;
}

TEST_F(display_xvfb, AudioIsDecodedPlayedAndPacesTheVideo) {
  const std::string clip = make_clip(dir_, "--size 320x180 --frames 50 --fps 25 --layout sbs --audio");
  const std::string raw = dir_ + "/played.f32";
  setenv("SDL_AUDIODRIVER", "disk", 1);
  setenv("SDL_DISKAUDIOFILE", raw.c_str(), 1);
  unsetenv("SDL_DISKAUDIODELAY");
  const Playback p = play(clip, "audio");
  EXPECT_EQ(p.frames, 50);
  EXPECT_TRUE(p.warnings.empty()) << p.warnings.front();
  EXPECT_TRUE(p.stats.audio_clock);
  EXPECT_EQ(p.stats.audio_underruns, 0);
  EXPECT_EQ(p.stats.audio_decode_errors, 0);
  // 49 frame periods at 25 fps; the disk driver sleeps whole milliseconds per
  // 1024-sample buffer (21 ms for 21.33), so its clock runs 1.6 % fast.
  EXPECT_EQ(p.stats.frames_shown, 50);
  EXPECT_NEAR(p.stats.present_span_s, 1.96, 0.15);

  // What the device played: 48 kHz stereo float, the 440 Hz tone of
  // amplitude 0.2 for the clip's 2 s. The disk driver writes whole buffers
  // of silence while the device is paused (before the clock starts); the
  // first buffer after the start begins with the audio of pts 0, the pts of
  // the first video frame.
  const std::vector<float> v = read_floats(raw);
  ASSERT_GT(v.size(), 2u * 48000);
  const int64_t frames = static_cast<int64_t>(v.size() / 2);
  int64_t first = -1, last = -1;
  for (int64_t i = 0; i < frames; ++i)
    if (std::fabs(v[2 * i]) > 0.01f) {
      if (first < 0) first = i;
      last = i;
    }
  ASSERT_GE(first, 0) << "only silence was played";
  EXPECT_LT(first % 1024, 96) << "the tone starts " << first % 1024 << " samples into the first buffer";
  EXPECT_NEAR(static_cast<double>(last - first) / 48000, 2.0, 0.05);
  double energy = 0;
  int crossings = 0;
  float channel_difference = 0;
  for (int64_t i = first + 4800; i < last - 4800; ++i) {
    energy += static_cast<double>(v[2 * i]) * v[2 * i];
    channel_difference = std::max(channel_difference, std::fabs(v[2 * i] - v[2 * i + 1]));
    if ((v[2 * i] < 0) != (v[2 * (i + 1)] < 0)) ++crossings;
  }
  // The same tone on both channels (AAC does not code them bit-identically).
  EXPECT_LT(channel_difference, 0.01f);
  const double span = static_cast<double>(last - first - 9600) / 48000;
  EXPECT_NEAR(std::sqrt(energy / (last - first - 9600)), 0.2 / std::sqrt(2.0), 0.02);
  EXPECT_NEAR(crossings / span / 2, 440.0, 3.0);
}

TEST_F(display_xvfb, TheAudioClockPacesTheVideo) {
  // The disk driver told to take 42 ms per 21.33 ms buffer plays at half
  // speed: video on the audio clock takes twice as long as on the system
  // clock.
  const std::string clip = make_clip(dir_, "--size 320x180 --frames 25 --fps 25 --layout sbs --audio");
  setenv("SDL_AUDIODRIVER", "disk", 1);
  setenv("SDL_DISKAUDIOFILE", (dir_ + "/slow.f32").c_str(), 1);
  setenv("SDL_DISKAUDIODELAY", "42", 1);
  const Playback p = play(clip, "slow");
  unsetenv("SDL_DISKAUDIODELAY");
  EXPECT_EQ(p.frames, 25);
  EXPECT_TRUE(p.stats.audio_clock);
  EXPECT_EQ(p.stats.frames_shown, 25);
  EXPECT_NEAR(p.stats.present_span_s, 2 * 0.96, 0.2);
}

TEST_F(display_xvfb, NoAudioDeviceWarnsOnceAndPacesByTheSystemClock) {
  const std::string clip = make_clip(dir_, "--size 320x180 --frames 25 --fps 25 --layout sbs --audio");
  setenv("SDL_AUDIODRIVER", "no-such-driver", 1);
  const Playback p = play(clip, "noaudio");
  EXPECT_EQ(p.frames, 25);
  ASSERT_EQ(p.warnings.size(), 1u);
  EXPECT_NE(p.warnings[0].find("no audio device"), std::string::npos) << p.warnings[0];
  EXPECT_FALSE(p.stats.audio_clock);
  EXPECT_EQ(p.stats.frames_shown, 25);
  EXPECT_NEAR(p.stats.present_span_s, 0.96, 0.1);
}

// Eigen's nomalloc shape: first prove the counter counts, then count the
// steady state of show() + write_audio_packet().
TEST_F(display_xvfb, TheFrameLoopDoesNotAllocate) {
  ASSERT_TRUE(platform::alloc_counter_linked());
  platform::alloc_counter_arm();
  int* volatile probe = new int(1);
  const int64_t counted = platform::alloc_counter_count();
  platform::alloc_counter_disarm();
  delete probe;
  ASSERT_GE(counted, 1) << "the allocation counter does not fire";

  const std::string clip = make_clip(dir_, "--size 320x180 --frames 40 --fps 25 --layout sbs --audio");
  setenv("SDL_AUDIODRIVER", "disk", 1);
  setenv("SDL_DISKAUDIOFILE", (dir_ + "/nomalloc.f32").c_str(), 1);
  int64_t allocations = -1;
  const Playback p = play(clip, "nomalloc", true, &allocations);
  EXPECT_EQ(p.frames, 40);
  EXPECT_TRUE(p.stats.audio_clock);
  // operator new on every thread while armed (the reader's and our code);
  // SDL and libav are C and allocate with malloc, outside ProjectScope.
  EXPECT_EQ(allocations, 0);
}

// ---------------------------------------------------------------------------
// Measurements (printed and recorded as test properties; bounded loosely so a
// broken path still fails).

TEST_F(display_xvfb, ShowCostPer1080pFrame) {
  // A screen large enough for a 1920x1080 window.
  xvfb_.stop();
  std::string error;
  ASSERT_TRUE(xvfb_.start(1920, 1200, dir_ + "/xvfb-large.log", &error)) << error;
  for (const char* driver : {"default", "software"}) {
    if (std::string(driver) != "default") setenv("SDL_RENDER_DRIVER", driver, 1);
    Image420 frame;
    make_quadrants(frame, 1920, 1080);
    DisplayOutput out;
    ASSERT_TRUE(out.open(settings_for({1920, 1080}, {1920, 1080}, "cost")).is_ok());
    ASSERT_EQ(out.drawable_size(), (Size{1920, 1080}));
    std::vector<double> ms;
    for (int i = 0; i < 60; ++i) {
      const auto t0 = Clock::now();
      ASSERT_TRUE(out.show(frame, nullptr, i).is_ok());
      if (i >= 5) ms.push_back(1000 * seconds(t0, Clock::now()));
    }
    std::sort(ms.begin(), ms.end());
    const double median = ms[ms.size() / 2];
    std::printf("show() of a 1920x1080 frame, %s renderer (%s): median %.2f ms, min %.2f, max %.2f over %zu\n", driver,
                out.renderer_name().c_str(), median, ms.front(), ms.back(), ms.size());
    RecordProperty(std::string("show_1080p_median_ms_") + driver, std::to_string(median));
    EXPECT_LT(median, 100.0) << "a 1080p frame must be shown well within real time";
    out.close();
    unsetenv("SDL_RENDER_DRIVER");
  }
}

// ---------------------------------------------------------------------------
// End to end: `stereoretarget ... -o display` in the Xvfb, screenshot of its
// window, the retargeted frame's colours at their places, the original
// toggle and quit typed on the window.

TEST_F(display_xvfb, CliShowsTheRetargetedFrameTogglesAndQuits) {
  // A side-by-side clip of full 16:9 eyes, 320x180 each, four flat
  // quadrants (lossless, so the colours are known), 10 s long.
  const Rgb rgb[4] = {{200, 40, 40}, {40, 180, 60}, {40, 60, 200}, {220, 200, 40}};
  const std::string clip = dir_ + "/quadrants_sbs.mkv";
  ASSERT_EQ(test::make_quadrants_sbs_clip(clip, rgb, 10), "");
  const auto help = test::run(test::bin("stereoretarget") + " --help");
  ASSERT_NE((help.stdout_text + help.stderr_text).find("display"), std::string::npos)
      << "stereoretarget has no -o display";

  test::CommandResult result;
  const auto t0 = Clock::now();
  std::thread player([&] {
    result = test::run(test::bin("stereoretarget") + " -i " + clip +
                       " --in-layout sbs --aspect 4:3 --method linear -o display --out-layout left");
  });
  // 16:9 -> 4:3 per eye: 240x180, one eye on screen, the window at that size.
  const unsigned long win = xvfb_.find_window("stereoretarget", 8.0);
  std::string bad = "no stereoretarget window";
  WindowRect rect;
  const bool have_rect = win && xvfb_.window_rect(win, &rect);
  EXPECT_TRUE(win == 0 || have_rect) << "the window " << win << " vanished after it was mapped";
  if (have_rect) {
    EXPECT_EQ(rect.width, 240);
    EXPECT_EQ(rect.height, 180);
    bad = wait_for_screen(xvfb_, win, [&](const Screenshot& s) {
      return check_quadrant_colours(s, expected_letterbox(s.width, s.height, 240, 180), rgb);
    });
    EXPECT_EQ(bad, "") << "the retargeted frame";
    // o: the original 16:9 eye, letterboxed in the 4:3 window.
    EXPECT_TRUE(xvfb_.send_key(win, "o"));
    EXPECT_EQ(wait_for_screen(xvfb_, win,
                              [&](const Screenshot& s) {
                                return check_quadrant_colours(s, expected_letterbox(s.width, s.height, 320, 180),
                                                              rgb);
                              }),
              "")
        << "the original after o";
    EXPECT_TRUE(xvfb_.send_key(win, "q"));
  }
  player.join();
  const double ran = seconds(t0, Clock::now());
  EXPECT_NE(win, 0u) << "no window titled stereoretarget*; stderr: " << result.stderr_text;
  EXPECT_EQ(result.exit_code, 0) << result.stderr_text;
  EXPECT_LT(ran, 8.0) << "q did not stop the 10 s clip";
}

}  // namespace
}  // namespace sr
