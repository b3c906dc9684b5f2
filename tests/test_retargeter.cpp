// The Retargeter's windowing: every frame comes out once, in order, within
// the latency it states; scenes are solved on their own.
#include <gtest/gtest.h>

#include <functional>
#include <map>

#include "runtime/retargeter.h"
#include "tests/test_support.h"
#include "tools/sample/sample_generator.h"

namespace sr {
namespace {

uint64_t hash_frame(const Image420& f) {
  uint64_t h = 1469598103934665603ull;  // FNV-1a over every plane's rows
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int y = 0; y < f.plane_height(p); ++y)
      for (int x = 0; x < f.plane_width(p); ++x) h = (h ^ f.row(p, y)[x]) * 1099511628211ull;
  return h;
}

struct RunResult {
  int64_t frames_out = 0;
  int max_wait = 0;  // commits between a frame's commit and its pull
  RetargetStats stats;
  std::vector<uint64_t> hashes;  // per frame out
};

// Writes the generator's current frame into the retargeter's next slot
// (draining first when the ring is full) and leaves it to be committed.
void fill_slot(Retargeter& r, sample::SampleGenerator& gen, const std::function<void()>& drain) {
  Image420 *left = nullptr, *right = nullptr;
  Status st = r.input_slot(&left, &right);
  if (st.is_again()) {
    drain();
    st = r.input_slot(&left, &right);
  }
  ASSERT_TRUE(st.is_ok()) << st.message();
  const Size eye{gen.stored_eye(0).width(), gen.stored_eye(0).height()};
  copy_rect(gen.stored_eye(0), ImageRect{0, 0, eye.width, eye.height}, *left);
  copy_rect(gen.stored_eye(1), ImageRect{0, 0, eye.width, eye.height}, *right);
}

// A 320x180 stereo source retargeted to 240x180 eyes.
RetargetSettings small_settings(Method method, int window, int stride, int threads = 1) {
  RetargetSettings settings;
  settings.eyes = 2;
  settings.source_eye = EyeGeometry{{320, 180}, {320, 180}};
  settings.target_eye_display = {240, 180};
  settings.method = method;
  settings.window = window;
  settings.stride = stride;
  settings.threads = threads;
  return settings;
}

// resize_at >= 0: the target eye becomes 200x180 before that frame's commit.
// Frames [first, end) of the clip are fed (end 0: all).
RunResult run_clip(Method method, int frames, int cuts, double pan, int window = 30, int stride = 8, int threads = 1,
                   int resize_at = -1, int first = 0, int end = 0) {
  sample::SampleSettings s;
  s.eye_size = {320, 180};
  s.frames = frames;
  s.cuts = cuts;
  s.objects = 3;
  s.pan_px_per_frame = pan;
  s.seed = 21;
  sample::SampleGenerator gen;
  EXPECT_TRUE(gen.open(s).is_ok());

  Retargeter r;
  EXPECT_TRUE(r.open(small_settings(method, window, stride, threads)).is_ok());
  RunResult result;
  std::vector<int64_t> committed_at;
  int64_t commits = 0;
  auto drain = [&] {
    const Image420* out = nullptr;
    int64_t pts = 0;
    while (r.pull(&out, &pts).is_ok()) {
      EXPECT_EQ(pts, result.frames_out);  // in order, none lost
      if (resize_at < 0) {
        EXPECT_EQ(out->width(), 480);
      }
      EXPECT_EQ(out->height(), 180);
      result.hashes.push_back(hash_frame(*out));
      result.max_wait = std::max(result.max_wait, static_cast<int>(commits - 1 - committed_at[pts]));
      ++result.frames_out;
    }
  };
  for (int t = first; t < (end > 0 ? end : frames); ++t) {
    if (t == resize_at) {
      EXPECT_TRUE(r.change_target({200, 180}).is_ok());
    }
    EXPECT_TRUE(gen.render(t).is_ok());
    fill_slot(r, gen, drain);
    committed_at.push_back(commits++);
    EXPECT_TRUE(r.commit_input(t - first).is_ok());
    drain();
  }
  EXPECT_TRUE(r.flush().is_ok());
  drain();
  const Image420* out = nullptr;
  int64_t pts = 0;
  EXPECT_TRUE(r.pull(&out, &pts).is_eof());
  EXPECT_LE(result.max_wait, r.latency_frames());
  result.stats = r.stats();
  return result;
}

TEST(Retargeter, BaselineEmitsEachFrameAtOnce) {
  const RunResult r = run_clip(Method::kLinear, 20, 0, 0);
  EXPECT_EQ(r.frames_out, 20);
  EXPECT_EQ(r.max_wait, 0);
}

TEST(Retargeter, FloatingEmitsEveryFrameInOrderWithinTheWindowLatency) {
  const RunResult r = run_clip(Method::kFloating, 70, 0, 1.0);
  EXPECT_EQ(r.frames_out, 70);
  EXPECT_EQ(r.max_wait, 29);  // the first frame of a window waits for W - 1 more
  // Windows of 30 with stride 8 over 70 frames: solved when frames 29, 37,
  // 45, 53, 61 and 69 arrive, then the last 22 at flush.
  EXPECT_EQ(r.stats.windows, 7);
  EXPECT_EQ(r.stats.uncovered_pixels, 0);
}

TEST(Retargeter, ScenesAreSolvedOnTheirOwn) {
  // Two cuts in 60 frames: scenes of 20 frames, each shorter than a window,
  // so each is one window of its own, solved when the next scene starts.
  const RunResult r = run_clip(Method::kFloating, 60, 2, 0);
  EXPECT_EQ(r.frames_out, 60);
  EXPECT_EQ(r.stats.scene_cuts, 2);
  EXPECT_EQ(r.stats.windows, 3);
}

TEST(Retargeter, FixedMethodToo) {
  const RunResult r = run_clip(Method::kFixed, 40, 0, 2.0, 16, 4);
  EXPECT_EQ(r.frames_out, 40);
  EXPECT_LE(r.max_wait, 15);
}

// With two threads the windows are solved on a thread of their own while the
// caller renders the frames of the windows before. Every frame, the windows,
// the solver's iterations and the bits must be one thread's: across scene
// cuts, cuts on a window's end (W = S = 6 and scenes of 18 frames: no frame
// is unsolved at the cut, so the next window begins the scene), the fixed
// method, and a target change mid-stream (the frames held end as a window of
// their own, and the solver is remade only after that window is solved).
TEST(Retargeter, SolveThreadGivesTheFramesStatsAndBitsOfOneThread) {
  struct Case {
    Method method;
    int frames, cuts;
    double pan;
    int window, stride, resize_at;
  };
  const Case cases[] = {{Method::kFloating, 70, 0, 1.0, 30, 8, -1},
                        {Method::kFloating, 72, 3, 0.5, 6, 6, -1},
                        {Method::kFixed, 40, 0, 2.0, 16, 4, -1},
                        {Method::kFloating, 60, 0, 1.0, 30, 8, 25}};
  RetargetStats stats_one[4];
  std::vector<uint64_t> cut_on_window_end;
  for (int i = 0; i < 4; ++i) {
    const Case& c = cases[i];
    SCOPED_TRACE(testing::Message() << "frames " << c.frames << " cuts " << c.cuts << " W " << c.window << " S "
                                    << c.stride << " resize at " << c.resize_at);
    const RunResult one = run_clip(c.method, c.frames, c.cuts, c.pan, c.window, c.stride, 1, c.resize_at);
    const RunResult two = run_clip(c.method, c.frames, c.cuts, c.pan, c.window, c.stride, 2, c.resize_at);
    EXPECT_EQ(one.frames_out, c.frames);
    EXPECT_EQ(two.frames_out, c.frames);
    EXPECT_EQ(two.hashes, one.hashes);
    EXPECT_EQ(two.stats.windows, one.stats.windows);
    EXPECT_EQ(two.stats.scene_cuts, one.stats.scene_cuts);
    EXPECT_EQ(two.stats.iterations_total, one.stats.iterations_total);
    EXPECT_EQ(two.stats.iterations_max, one.stats.iterations_max);
    EXPECT_EQ(two.stats.residual_max, one.stats.residual_max);
    EXPECT_EQ(two.stats.fallback_windows, 0);
    stats_one[i] = one.stats;
    if (i == 1) cut_on_window_end = two.hashes;
  }
  // The cases are what they say. Scenes of 18 frames, W = S = 6: 3 windows
  // each. The resize before frame 25: frames 0-24 as a window of their own,
  // then a window of 30 solved at frame 54, and the last 27 at the flush
  // (without it, 5 windows: at frames 29, 37, 45, 53 and the flush).
  EXPECT_EQ(stats_one[1].scene_cuts, 3);
  EXPECT_EQ(stats_one[1].windows, 12);
  EXPECT_EQ(stats_one[3].windows, 3);
  // Each scene is solved on its own, so the second scene has the bits it has
  // alone; that holds only if the window after the cut began a scene.
  const RunResult alone = run_clip(Method::kFloating, 72, 3, 0.5, 6, 6, 2, -1, 18, 36);
  ASSERT_EQ(alone.hashes.size(), 18u);
  ASSERT_EQ(cut_on_window_end.size(), 72u);
  EXPECT_EQ(alone.hashes, std::vector<uint64_t>(cut_on_window_end.begin() + 18, cut_on_window_end.begin() + 36));
}

// The threads a two-thread Retargeter starts carry names (top -H, perf and
// gdb tell them apart in a player's process), and end with it; one thread
// starts none.
TEST(Retargeter, WorkerThreadsAreNamedAndEndWithIt) {
  // Only the library's threads: a sanitizer's runtime may start threads of
  // its own at any time.
  auto ours = [] {
    std::vector<std::string> names;
    for (const std::string& name : test::thread_names())
      if (name.rfind("sr-", 0) == 0) names.push_back(name);
    return names;
  };
  ASSERT_EQ(ours(), std::vector<std::string>{});
  {
    Retargeter two;
    ASSERT_TRUE(two.open(small_settings(Method::kFloating, 30, 8, 2)).is_ok());
    // Sorted; no sr-ring: open()'s, joined before it returns.
    EXPECT_EQ(ours(), (std::vector<std::string>{"sr-analysis", "sr-render", "sr-solve"}));
  }
  EXPECT_EQ(ours(), std::vector<std::string>{});
  Retargeter one;
  ASSERT_TRUE(one.open(small_settings(Method::kFloating, 30, 8, 1)).is_ok());
  EXPECT_EQ(ours(), std::vector<std::string>{});
}

// The solve thread's short run for the thread sanitizer (tools/test-tsan.sh):
// cuts on window ends (scenes of 12 frames, W = S = 6) and a resize between
// them, at two threads only. 8 windows: 2 per scene, the scene of frames
// 24-35 split by the resize before frame 30 into two windows of 6.
TEST(Retargeter, SolveThreadUnderCutsAndAResize) {
  const RunResult two = run_clip(Method::kFloating, 48, 3, 0.5, 6, 6, 2, 30);
  EXPECT_EQ(two.frames_out, 48);
  EXPECT_EQ(two.stats.scene_cuts, 3);
  EXPECT_EQ(two.stats.windows, 8);
  EXPECT_EQ(two.stats.fallback_windows, 0);
}

// With two threads, eye 1 of the next final frame renders ahead into the
// other output frame: the frame pull() returned must stay as it was until
// the next pull (it is checked again just before it), a reset() with a
// render ahead pending drops it, and every frame has the bits of one thread.
std::map<int64_t, uint64_t> run_with_reset(int threads) {
  sample::SampleSettings s;
  s.eye_size = {320, 180};
  s.frames = 50;
  s.objects = 3;
  s.pan_px_per_frame = 1.5;
  s.seed = 5;
  sample::SampleGenerator gen;
  EXPECT_TRUE(gen.open(s).is_ok());
  Retargeter r;
  EXPECT_TRUE(r.open(small_settings(Method::kFloating, 8, 4, threads)).is_ok());
  std::map<int64_t, uint64_t> hashes;  // by pts
  const Image420* last = nullptr;
  uint64_t last_hash = 0;
  auto pull_one = [&] {
    if (last) {
      EXPECT_EQ(hash_frame(*last), last_hash) << "the frame pulled changed before the next pull";
    }
    const Image420* out = nullptr;
    int64_t pts = 0;
    if (!r.pull(&out, &pts).is_ok()) return false;
    last = out;
    last_hash = hash_frame(*out);
    hashes[pts] = last_hash;
    return true;
  };
  auto drain = [&] {
    while (pull_one()) {
    }
  };
  for (int t = 0; t < 50; ++t) {
    if (t == 30) {
      // A seek, with frames held (and a render ahead likely pending).
      r.reset();
      last = nullptr;
    }
    EXPECT_TRUE(gen.render(t).is_ok());
    fill_slot(r, gen, drain);
    EXPECT_TRUE(r.commit_input(t).is_ok());
    // One frame pulled per frame fed (as the command-line program does), so
    // a final frame waits in the ring while the next is fed.
    pull_one();
  }
  EXPECT_TRUE(r.flush().is_ok());
  drain();
  return hashes;
}

TEST(Retargeter, RenderAheadKeepsThePulledFrameAndTheBitsOfOneThread) {
  const std::map<int64_t, uint64_t> one = run_with_reset(1);
  const std::map<int64_t, uint64_t> two = run_with_reset(2);
  // Which frames before the reset were final and pulled by then depends on
  // the analysis thread's timing; each of them has one thread's bits, and so
  // does every frame after the reset (all of them come out).
  for (const auto& [pts, hash] : two) {
    ASSERT_TRUE(one.count(pts)) << "frame " << pts;
    EXPECT_EQ(hash, one.at(pts)) << "frame " << pts;
  }
  for (int64_t pts = 30; pts < 50; ++pts) {
    EXPECT_TRUE(one.count(pts)) << "frame " << pts;
    EXPECT_TRUE(two.count(pts)) << "frame " << pts;
  }
  EXPECT_GE(one.size(), 20u + 8u);
}

}  // namespace
}  // namespace sr
