// `--aspect display` end to end under Xvfb: the player opens its window at
// the source's shape, and when the window is resized to another aspect the
// retargeter follows it from the next solver window: the picture fills the
// new window (no letterbox bars), with the content where it belongs.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <thread>

#include "tests/test_support.h"
#include "tests/xvfb_support.h"

namespace sr {
namespace {

using test::Rgb;
using test::Screenshot;
using test::WindowRect;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

bool near(const Rgb& a, const Rgb& b, int tolerance) {
  return std::abs(a.r - b.r) <= tolerance && std::abs(a.g - b.g) <= tolerance && std::abs(a.b - b.b) <= tolerance;
}

// Polls the window until the picture fills it and the four quadrant colours
// sit in the four quadrants; "" on success, else what was last wrong.
std::string wait_for_filled_quadrants(test::Xvfb& x, unsigned long window, const Rgb (&colours)[4], double timeout_s) {
  const auto t0 = Clock::now();
  std::string last = "no screenshot";
  do {
    Screenshot shot;
    std::string error;
    if (!x.screenshot_window(window, &shot, &error)) {
      last = error;
    } else {
      const WindowRect box = test::non_black_box(shot);
      // Bars are what a picture of the wrong aspect gets: none allowed.
      if (box.width < shot.width - 2 || box.height < shot.height - 2) {
        last = "picture " + std::to_string(box.width) + "x" + std::to_string(box.height) + " in a window of " +
               std::to_string(shot.width) + "x" + std::to_string(shot.height);
      } else {
        last = "";
        for (int q = 0; q < 4 && last.empty(); ++q) {
          const int px = shot.width * (q % 2 == 0 ? 1 : 3) / 4, py = shot.height * (q < 2 ? 1 : 3) / 4;
          const Rgb got = shot.at(px, py);
          if (!near(got, colours[q], 24))
            last = "quadrant " + std::to_string(q) + " is " + std::to_string(got.r) + "," + std::to_string(got.g) +
                   "," + std::to_string(got.b);
        }
        if (last.empty()) return "";
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  } while (seconds_since(t0) < timeout_s);
  return last;
}

class display_aspect : public ::testing::TestWithParam<const char*> {};

TEST_P(display_aspect, ResizingTheWindowRetargetsToItsShape) {
  const std::string dir = test::scratch_dir();
  test::Xvfb xvfb;
  std::string error;
  ASSERT_TRUE(xvfb.start(1280, 720, dir + "/xvfb.log", &error)) << error;
  setenv("SDL_AUDIODRIVER", "dummy", 1);
  // 320x180 eyes side by side, four flat quadrants, 12 s (lossless).
  const Rgb rgb[4] = {{200, 40, 40}, {40, 180, 60}, {40, 60, 200}, {220, 200, 40}};
  const std::string clip = dir + "/quadrants_sbs.mkv";
  ASSERT_EQ(test::make_quadrants_sbs_clip(clip, rgb, 12), "");

  test::CommandResult result;
  std::thread player([&] {
    result = test::run(test::bin("stereoretarget") + " -i " + clip + " --in-layout sbs --aspect display --method " +
                       GetParam() + " -o display --stats-json " + dir + "/stats.json");
  });
  const unsigned long win = xvfb.find_window("stereoretarget", 10.0);
  // The checks run in a lambda: a failed ASSERT leaves it, and q still goes
  // to the window, so the player ends and is joined (returning from the test
  // with it running would abort the process).
  auto drive = [&] {
    WindowRect rect;
    ASSERT_TRUE(xvfb.window_rect(win, &rect));
    // The window opens at the source eye's shape: nothing to retarget yet.
    EXPECT_EQ(rect.width, 320);
    EXPECT_EQ(rect.height, 180);
    EXPECT_EQ(wait_for_filled_quadrants(xvfb, win, rgb, 4.0), "") << "at 16:9";
    // 4:3, then 2:1: each time the picture comes to fill the window. The
    // warp switches at its next window (up to W = 30 frames later, 1.2 s).
    for (const auto& [w, h] : {std::pair{240, 180}, std::pair{400, 200}}) {
      SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h));
      ASSERT_TRUE(xvfb.resize_window(win, w, h));
      EXPECT_EQ(wait_for_filled_quadrants(xvfb, win, rgb, 5.0), "");
    }
  };
  if (win != 0) {
    drive();
    EXPECT_TRUE(xvfb.send_key(win, "q"));
  }
  player.join();
  EXPECT_NE(win, 0u) << "no window; stderr: " << result.stderr_text;
  EXPECT_EQ(result.exit_code, 0) << result.stderr_text;
}

INSTANTIATE_TEST_SUITE_P(Methods, display_aspect, ::testing::Values("linear", "floating"));

}  // namespace
}  // namespace sr
