// The people cue (runtime/analysis/people_cue.h): its settings, the cue off
// without opencv-data, the tracker's confirmation and death rules and the
// region it draws (driven by scripted detections), the skin check, no
// allocation in update(), no false alarm confirmed on real footage, and a
// real face confirmed where a face photograph is installed.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "platform/alloc_counter.h"
#include "runtime/analysis/people_cue.h"
#include "tests/test_support.h"

namespace sr::analysis {
namespace {

constexpr int kW = 320, kH = 180;

PeopleCueSettings settings_320() {
  PeopleCueSettings s;
  s.width = kW;
  s.height = kH;
  return s;
}

bool have_cascades() {
  return test::file_exists(std::string(kOpenCvCascadeDir) + "/lbpcascades/lbpcascade_frontalface_improved.xml") &&
         test::file_exists(std::string(kOpenCvCascadeDir) + "/lbpcascades/lbpcascade_profileface.xml");
}

// A frame: luma, and chroma planes at one value each (skin or grey).
struct Frame {
  std::vector<uint8_t> y, u, v;
  Frame(int cb, int cr, int luma = 120)
      : y(kW * kH, static_cast<uint8_t>(luma)), u(kW * kH, static_cast<uint8_t>(cb)), v(kW * kH, static_cast<uint8_t>(cr)) {}
};
constexpr int kSkinCb = 110, kSkinCr = 150;  // inside Cb 77-127, Cr 133-173
constexpr int kGrey = 128;

// Detections scripted per detection run: run k gets script[k] (none when the
// script is shorter). Counts the runs.
struct Script {
  std::vector<std::vector<CascadeDetection>> runs;
  int calls = 0;
  PeopleCue::FaceSource source() {
    return [this](const uint8_t*, CascadeDetection* out, int capacity) {
      int n = 0;
      if (calls < static_cast<int>(runs.size()))
        for (const CascadeDetection& d : runs[calls])
          if (n < capacity) out[n++] = d;
      ++calls;
      return n;
    };
  }
};

// Opens a cue driven by `script` (the cascades are not needed).
void open_scripted(PeopleCue& cue, Script& script, PeopleCueSettings s = settings_320()) {
  s.cascade_dir = "/nonexistent";  // scripted runs work without the cascades
  ASSERT_TRUE(cue.open(s).is_ok());
  cue.set_face_source_for_tests(script.source());
}

// Runs `frames` frames and returns, per frame, the confirmed tracks and the
// map value at (px, py).
struct Trace {
  std::vector<int> tracks;
  std::vector<float> at;
};
Trace run_frames(PeopleCue& cue, const Frame& f, int frames, int px, int py, std::vector<float>* last = nullptr) {
  Trace t;
  std::vector<float> map(kW * kH, -1.0f);
  for (int i = 0; i < frames; ++i) {
    cue.update(f.y.data(), f.u.data(), f.v.data(), map.data());
    t.tracks.push_back(cue.tracks());
    t.at.push_back(map[py * kW + px]);
  }
  if (last) *last = map;
  return t;
}

const CascadeDetection kFace{100, 40, 20, 20, 5};

TEST(PeopleCueSettings, BadSettingsAreInvalidArguments) {
  struct Case {
    const char* what;
    void (*change)(PeopleCueSettings&);
  } cases[] = {
      {"zero width", [](PeopleCueSettings& s) { s.width = 0; }},
      {"negative height", [](PeopleCueSettings& s) { s.height = -5; }},
      {"huge frame", [](PeopleCueSettings& s) { s.width = 100000; }},
      {"detect_every 0", [](PeopleCueSettings& s) { s.detect_every = 0; }},
      {"scale factor 1", [](PeopleCueSettings& s) { s.scale_factor = 1.0; }},
      {"negative min face", [](PeopleCueSettings& s) { s.min_face = -1; }},
      {"raw hits", [](PeopleCueSettings& s) { s.profile_min_neighbors = 0; }},
      {"skin range reversed", [](PeopleCueSettings& s) { s.skin_cr_min = 200; }},
      {"skin range past 255", [](PeopleCueSettings& s) { s.skin_cb_max = 300; }},
      {"skin share NaN", [](PeopleCueSettings& s) { s.min_skin_share = std::nanf(""); }},
      {"skin share above 1", [](PeopleCueSettings& s) { s.min_skin_share = 1.5f; }},
      {"more hits than runs", [](PeopleCueSettings& s) { s.confirm_hits = 4; }},
      {"zero hits", [](PeopleCueSettings& s) { s.confirm_hits = 0; }},
      {"window past 32", [](PeopleCueSettings& s) { s.confirm_runs = 33; }},
      {"death 0", [](PeopleCueSettings& s) { s.death_runs = 0; }},
      {"iou 0", [](PeopleCueSettings& s) { s.min_iou = 0; }},
      {"smoothing 0", [](PeopleCueSettings& s) { s.smoothing = 0; }},
      {"no tracks", [](PeopleCueSettings& s) { s.max_tracks = 0; }},
      {"region inside the face", [](PeopleCueSettings& s) { s.region_right = 0.5f; }},
      {"region below the face", [](PeopleCueSettings& s) { s.region_top = 0.2f; }},
      {"body value above 1", [](PeopleCueSettings& s) { s.body_value = 1.2f; }},
  };
  for (const Case& k : cases) {
    PeopleCueSettings s = settings_320();
    k.change(s);
    PeopleCue cue;
    const Status st = cue.open(s);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << k.what << ": " << st.message();
    EXPECT_NE(st.message().find("people cue"), std::string::npos) << st.message();
  }
  PeopleCue cue;
  EXPECT_TRUE(cue.open(settings_320()).is_ok());
}

TEST(PeopleCue, MissingCascadesTurnTheCueOffWithAWarning) {
  PeopleCueSettings s = settings_320();
  s.cascade_dir = "/nonexistent/opencv4";
  PeopleCue cue;
  ASSERT_TRUE(cue.open(s).is_ok());
  EXPECT_FALSE(cue.available());
  const std::string& w = cue.warning();
  EXPECT_NE(w.find("opencv-data"), std::string::npos) << w;
  EXPECT_NE(w.find("/nonexistent/opencv4/lbpcascades/lbpcascade_frontalface_improved.xml"), std::string::npos) << w;
  EXPECT_EQ(w.find('\n'), std::string::npos) << "one line: " << w;
  Frame f(kSkinCb, kSkinCr);
  std::vector<float> map(kW * kH, 0.5f);
  for (int i = 0; i < 4; ++i) {
    std::fill(map.begin(), map.end(), 0.5f);
    cue.update(f.y.data(), f.u.data(), f.v.data(), map.data());
    EXPECT_TRUE(std::all_of(map.begin(), map.end(), [](float x) { return x == 0.0f; })) << "frame " << i;
    EXPECT_EQ(cue.tracks(), 0);
  }
  EXPECT_EQ(cue.stats().detection_runs, 0);
}

TEST(PeopleCue, AvailableWithOpenCvData) {
  if (!have_cascades()) GTEST_SKIP() << kOpenCvCascadeDir << " absent (Debian package opencv-data)";
  PeopleCue cue;
  ASSERT_TRUE(cue.open(settings_320()).is_ok());
  EXPECT_TRUE(cue.available());
  EXPECT_EQ(cue.warning(), "");
}

// Hits in two of three runs confirm; the region turns on in the frame of the
// confirming run (detection frames 0, 3, 6, ...), not before.
TEST(PeopleCueTracker, ConfirmedByTwoOfThreeRuns) {
  const Frame f(kSkinCb, kSkinCr);
  const int px = 110, py = 50;  // inside the face box
  struct Case {
    const char* what;
    std::vector<bool> hits;  // per run
    int first_on;            // first frame with the region on, -1 never
  } cases[] = {
      {"one hit", {true}, -1},
      {"two in a row", {true, true}, 3},
      {"hit, miss, hit", {true, false, true}, 6},
      {"hit, miss, miss, hit", {true, false, false, true}, -1},
      {"hit, miss, miss, hit, hit", {true, false, false, true, true}, 12},
      {"miss, hit, miss, hit", {false, true, false, true}, 9},
  };
  for (const Case& k : cases) {
    Script script;
    for (bool h : k.hits) script.runs.push_back(h ? std::vector<CascadeDetection>{kFace} : std::vector<CascadeDetection>{});
    PeopleCue cue;
    open_scripted(cue, script);
    const Trace t = run_frames(cue, f, 18, px, py);
    EXPECT_EQ(script.calls, 6) << k.what << ": detection frames 0, 3, ..., 15";
    int first_on = -1;
    for (int i = 0; i < 18; ++i)
      if (t.tracks[i] > 0 && first_on < 0) first_on = i;
    EXPECT_EQ(first_on, k.first_on) << k.what;
    for (int i = 0; i < 18; ++i) {
      const bool on = k.first_on >= 0 && i >= k.first_on;
      EXPECT_EQ(t.tracks[i], on ? 1 : 0) << k.what << ", frame " << i;
      EXPECT_EQ(t.at[i], on ? 1.0f : 0.0f) << k.what << ", frame " << i;
    }
  }
}

// A confirmed track survives death_runs - 1 missed runs and dies on the
// death_runs-th; a hit before that starts the count again.
TEST(PeopleCueTracker, DiesAfterDeathRunsMisses) {
  const Frame f(kSkinCb, kSkinCr);
  {
    Script script;
    script.runs = {{kFace}, {kFace}};  // confirmed at run 1 (frame 3), then missed from run 2 on
    PeopleCue cue;
    open_scripted(cue, script);
    const Trace t = run_frames(cue, f, 40, 110, 50);
    // Run 11 (frame 33) is the 10th miss in a row.
    for (int i = 0; i < 40; ++i) EXPECT_EQ(t.tracks[i], i >= 3 && i < 33 ? 1 : 0) << "frame " << i;
    EXPECT_EQ(t.at[32], 1.0f);
    EXPECT_EQ(t.at[33], 0.0f);
  }
  {
    Script script;
    script.runs = {{kFace}, {kFace}};
    for (int k = 0; k < 8; ++k) script.runs.push_back({});
    script.runs.push_back({kFace});  // run 10: the 9th miss would have been next
    PeopleCue cue;
    open_scripted(cue, script);
    const Trace t = run_frames(cue, f, 70, 110, 50);
    // Hit at run 10, then misses at runs 11..20: dies at run 20 (frame 60).
    for (int i = 0; i < 70; ++i) EXPECT_EQ(t.tracks[i], i >= 3 && i < 60 ? 1 : 0) << "frame " << i;
  }
  {
    PeopleCueSettings s = settings_320();
    s.death_runs = 2;
    s.detect_every = 1;
    Script script;
    script.runs = {{kFace}, {kFace}, {}, {}};
    PeopleCue cue;
    open_scripted(cue, script, s);
    const Trace t = run_frames(cue, f, 6, 110, 50);
    EXPECT_EQ(t.tracks, (std::vector<int>{0, 1, 1, 0, 0, 0}));
  }
}

// The region of a face box (100, 40, 20, 20): the face at 1, the body from
// x - 1.0 w to x + 2.0 w and y - 0.3 h to y + 6 h at 0.8, nothing outside.
TEST(PeopleCueTracker, RegionOfAFace) {
  const Frame f(kSkinCb, kSkinCr);
  Script script;
  script.runs = {{kFace}, {kFace}};
  PeopleCue cue;
  open_scripted(cue, script);
  std::vector<float> map;
  run_frames(cue, f, 4, 0, 0, &map);
  ASSERT_EQ(cue.tracks(), 1);
  auto at = [&](int x, int y) { return map[y * kW + x]; };
  // Face: [100, 120) x [40, 60).
  EXPECT_EQ(at(100, 40), 1.0f);
  EXPECT_EQ(at(119, 59), 1.0f);
  EXPECT_EQ(at(120, 50), 0.8f);
  EXPECT_EQ(at(110, 60), 0.8f);
  EXPECT_EQ(at(99, 50), 0.8f);
  EXPECT_EQ(at(110, 39), 0.8f);
  // Body: [80, 140) x [34, 160).
  EXPECT_EQ(at(80, 34), 0.8f);
  EXPECT_EQ(at(139, 159), 0.8f);
  EXPECT_EQ(at(79, 100), 0.0f);
  EXPECT_EQ(at(140, 100), 0.0f);
  EXPECT_EQ(at(110, 33), 0.0f);
  EXPECT_EQ(at(110, 160), 0.0f);
  int face = 0, body = 0, other = 0;
  for (float v : map) {
    if (v == 1.0f) ++face;
    else if (v == 0.8f) ++body;
    else if (v != 0.0f) ++other;
  }
  EXPECT_EQ(face, 20 * 20);
  EXPECT_EQ(body, 60 * 126 - 20 * 20);
  EXPECT_EQ(other, 0);
}

// A face near the corner: the region is clipped to the frame.
TEST(PeopleCueTracker, RegionIsClippedToTheFrame) {
  const Frame f(kSkinCb, kSkinCr);
  const CascadeDetection corner{5, 150, 20, 20, 5};
  Script script;
  script.runs = {{corner}, {corner}};
  PeopleCue cue;
  open_scripted(cue, script);
  std::vector<float> map;
  run_frames(cue, f, 4, 0, 0, &map);
  ASSERT_EQ(cue.tracks(), 1);
  // Body: x -15..45 -> [0, 45), y 144..270 -> [144, 180). Face: [5, 25) x [150, 170).
  EXPECT_EQ(map[144 * kW + 0], 0.8f);
  EXPECT_EQ(map[179 * kW + 44], 0.8f);
  EXPECT_EQ(map[179 * kW + 45], 0.0f);
  EXPECT_EQ(map[143 * kW + 10], 0.0f);
  EXPECT_EQ(map[150 * kW + 5], 1.0f);
  EXPECT_EQ(map[169 * kW + 24], 1.0f);
  int nonzero = 0;
  for (float v : map) nonzero += v != 0.0f;
  EXPECT_EQ(nonzero, 45 * 36);
}

// Track boxes move halfway to each new detection, so a face that jumps 4 px
// moves the region 2 px.
TEST(PeopleCueTracker, BoxesAreSmoothed) {
  const Frame f(kSkinCb, kSkinCr);
  Script script;
  script.runs = {{kFace}, {{104, 40, 20, 20, 5}}, {{104, 40, 28, 20, 5}}};
  PeopleCue cue;
  open_scripted(cue, script);
  std::vector<float> map;
  run_frames(cue, f, 4, 0, 0, &map);  // runs 0 and 1: x = 100 + (104 - 100) / 2 = 102
  ASSERT_EQ(cue.tracks(), 1);
  EXPECT_EQ(map[50 * kW + 101], 0.8f);
  EXPECT_EQ(map[50 * kW + 102], 1.0f);
  EXPECT_EQ(map[50 * kW + 121], 1.0f);
  EXPECT_EQ(map[50 * kW + 122], 0.8f);
  // Body from 102 - 20 = 82 to 102 + 40 = 142.
  EXPECT_EQ(map[100 * kW + 81], 0.0f);
  EXPECT_EQ(map[100 * kW + 82], 0.8f);
  EXPECT_EQ(map[100 * kW + 141], 0.8f);
  EXPECT_EQ(map[100 * kW + 142], 0.0f);
  run_frames(cue, f, 3, 0, 0, &map);  // run 2: x = 103, w = 24 -> face [103, 127)
  EXPECT_EQ(map[50 * kW + 102], 0.8f);
  EXPECT_EQ(map[50 * kW + 103], 1.0f);
  EXPECT_EQ(map[50 * kW + 126], 1.0f);
  EXPECT_EQ(map[50 * kW + 127], 0.8f);
}

// Two faces apart make two tracks; a second box on the same face (the profile
// cascade's, say) continues the same track; a box that overlaps nothing the
// track had is a new track.
TEST(PeopleCueTracker, TwoFacesAndDuplicates) {
  const Frame f(kSkinCb, kSkinCr);
  const CascadeDetection other{250, 60, 24, 24, 5};
  const CascadeDetection same_face{103, 36, 16, 27, 5};  // centre 3.5 px off, a taller box
  Script script;
  script.runs = {{kFace, same_face, other}, {other, kFace}};
  PeopleCue cue;
  open_scripted(cue, script);
  run_frames(cue, f, 4, 0, 0);
  EXPECT_EQ(cue.tracks(), 2);
  EXPECT_EQ(cue.stats().tracks_started, 2);
  EXPECT_EQ(cue.stats().tracks_confirmed, 2);
}

// A moving face stays one track while each detection overlaps the one before
// (IoU 0.38 at 9 px a run), or its centre stays within half the last box's
// size; a box farther away starts a track of its own.
TEST(PeopleCueTracker, FollowsAMovingFace) {
  const Frame f(kSkinCb, kSkinCr);
  struct Case {
    const char* what;
    std::vector<CascadeDetection> boxes;  // one per run
    int started, confirmed;
  } cases[] = {
      {"9 px a run", {{100, 40, 20, 20, 5}, {109, 40, 20, 20, 5}, {118, 40, 20, 20, 5}, {127, 40, 20, 20, 5},
                      {136, 40, 20, 20, 5}, {145, 40, 20, 20, 5}}, 1, 1},
      // IoU 0.25, centre 6 px off in x and y: the centre rule.
      {"smaller box, centre close", {kFace, {109, 49, 14, 14, 5}}, 1, 1},
      // Centre 11 px off: more than half of 20.
      {"centre too far", {kFace, {111, 40, 20, 20, 5}}, 2, 0},
      // Centre close but the box less than half as wide.
      {"much smaller box", {kFace, {106, 46, 8, 8, 5}}, 2, 0},
  };
  for (const Case& k : cases) {
    Script script;
    for (const CascadeDetection& d : k.boxes) script.runs.push_back({d});
    PeopleCue cue;
    open_scripted(cue, script);
    run_frames(cue, f, 3 * static_cast<int>(k.boxes.size()) - 2, 0, 0);
    EXPECT_EQ(cue.stats().tracks_started, k.started) << k.what;
    EXPECT_EQ(cue.stats().tracks_confirmed, k.confirmed) << k.what;
    EXPECT_EQ(cue.tracks(), k.confirmed) << k.what;
  }
}

// detect_every sets the detection frames; reset() forgets the tracks and the
// next frame is searched at once.
TEST(PeopleCueTracker, CadenceAndReset) {
  const Frame f(kSkinCb, kSkinCr);
  PeopleCueSettings s = settings_320();
  s.detect_every = 4;
  Script script;
  script.runs = {{kFace}, {kFace}, {kFace}, {kFace}, {kFace}};
  PeopleCue cue;
  open_scripted(cue, script, s);
  Trace t = run_frames(cue, f, 6, 110, 50);
  EXPECT_EQ(script.calls, 2);  // frames 0 and 4
  EXPECT_EQ(t.tracks, (std::vector<int>{0, 0, 0, 0, 1, 1}));
  cue.reset();
  EXPECT_EQ(cue.tracks(), 0);
  t = run_frames(cue, f, 5, 110, 50);
  EXPECT_EQ(script.calls, 4);  // searched right after the cut, then 4 frames later
  EXPECT_EQ(t.tracks, (std::vector<int>{0, 0, 0, 0, 1}));
  EXPECT_EQ(t.at, (std::vector<float>{0, 0, 0, 0, 1}));
}

TEST(PeopleCueSkin, ShareOfTheCentralRegion) {
  PeopleCue cue;
  ASSERT_TRUE(cue.open(settings_320()).is_ok());
  const Frame grey(kGrey, kGrey), skin(kSkinCb, kSkinCr);
  const CascadeDetection box{40, 40, 40, 40, 0};
  EXPECT_EQ(cue.skin_share(grey.u.data(), grey.v.data(), box), 0.0f);
  EXPECT_EQ(cue.skin_share(skin.u.data(), skin.v.data(), box), 1.0f);
  // Only the middle half counts: grey outside [50, 70) x [50, 70), skin inside.
  Frame framed(kGrey, kGrey);
  for (int y = 50; y < 70; ++y)
    for (int x = 50; x < 70; ++x) framed.u[y * kW + x] = kSkinCb, framed.v[y * kW + x] = kSkinCr;
  EXPECT_EQ(cue.skin_share(framed.u.data(), framed.v.data(), box), 1.0f);
  // The range's ends are inside, one past them is not.
  const int edges[][3] = {{77, 133, 1}, {127, 173, 1}, {76, 150, 0}, {128, 150, 0}, {110, 132, 0}, {110, 174, 0}};
  for (const auto& e : edges) {
    const Frame c(e[0], e[1]);
    EXPECT_EQ(cue.skin_share(c.u.data(), c.v.data(), box), static_cast<float>(e[2])) << e[0] << "," << e[1];
  }
  // Half of the central rows skin: share 0.5.
  Frame half(kGrey, kGrey);
  for (int y = 50; y < 60; ++y)
    for (int x = 0; x < kW; ++x) half.u[y * kW + x] = kSkinCb, half.v[y * kW + x] = kSkinCr;
  EXPECT_EQ(cue.skin_share(half.u.data(), half.v.data(), box), 0.5f);
}

// The same detections over grey never confirm (each is rejected); over skin
// they do.
TEST(PeopleCueSkin, GreyDetectionsAreRejected) {
  for (const bool is_skin : {false, true}) {
    const Frame f(is_skin ? kSkinCb : kGrey, is_skin ? kSkinCr : kGrey);
    Script script;
    script.runs = {{kFace}, {kFace}, {kFace}};
    PeopleCue cue;
    open_scripted(cue, script);
    const Trace t = run_frames(cue, f, 9, 110, 50);
    EXPECT_EQ(t.tracks.back(), is_skin ? 1 : 0);
    EXPECT_EQ(t.at.back(), is_skin ? 1.0f : 0.0f);
    EXPECT_EQ(cue.stats().skin_rejected, is_skin ? 0 : 3);
  }
}

// Piecewise-flat rectangles with noise: the cascades run deep on it.
void structured_frame(std::mt19937& rng, Frame* f) {
  std::uniform_int_distribution<int> u8(0, 255), noise(-12, 12), xs(0, kW - 1), ys(0, kH - 1);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) f->y[y * kW + x] = static_cast<uint8_t>((x + y) & 255);
  for (int k = 0; k < 40; ++k) {
    const int x0 = xs(rng), y0 = ys(rng), x1 = std::min(kW, x0 + 2 + xs(rng) / 4), y1 = std::min(kH, y0 + 2 + ys(rng) / 4);
    const int v = u8(rng);
    for (int y = y0; y < y1; ++y)
      for (int x = x0; x < x1; ++x) f->y[y * kW + x] = static_cast<uint8_t>(v);
  }
  for (auto& p : f->y) p = static_cast<uint8_t>(std::clamp(p + noise(rng), 0, 255));
}

TEST(PeopleCue, UpdateDoesNotAllocate) {
  if (!platform::alloc_counter_linked()) GTEST_SKIP() << "the allocation counter is not linked";
  ASSERT_TRUE(test::alloc_counter_fires());

  std::mt19937 rng(5);
  Frame a(kSkinCb, kSkinCr), b(kSkinCb, kSkinCr);
  structured_frame(rng, &a);
  structured_frame(rng, &b);
  std::vector<float> map(kW * kH);
  // The cascades, where installed (every frame a detection frame).
  if (have_cascades()) {
    PeopleCueSettings s = settings_320();
    s.detect_every = 1;
    PeopleCue cue;
    ASSERT_TRUE(cue.open(s).is_ok());
    ASSERT_TRUE(cue.available());
    platform::alloc_counter_arm();
    for (int i = 0; i < 4; ++i) {
      platform::ProjectScope scope;
      const Frame& f = i % 2 ? a : b;
      cue.update(f.y.data(), f.u.data(), f.v.data(), map.data());
    }
    platform::alloc_counter_disarm();
    EXPECT_EQ(platform::alloc_counter_count(), 0) << "with the cascades";
  }
  // The tracker at its limits: more boxes than tracks, births, matches, deaths.
  PeopleCueSettings s = settings_320();
  s.max_tracks = 3;
  s.death_runs = 2;
  Script script;
  for (int k = 0; k < 12; ++k) {
    std::vector<CascadeDetection> run;
    for (int j = 0; j < (k % 3 == 2 ? 0 : 6); ++j) run.push_back({10 + 50 * j + k, 20 + 3 * k, 24, 24, 5});
    script.runs.push_back(run);
  }
  PeopleCue cue;
  open_scripted(cue, script, s);
  platform::alloc_counter_arm();
  for (int i = 0; i < 36; ++i) {
    platform::ProjectScope scope;
    cue.update(a.y.data(), a.u.data(), a.v.data(), map.data());
  }
  platform::alloc_counter_disarm();
  EXPECT_EQ(platform::alloc_counter_count(), 0) << "with scripted detections";
  EXPECT_GT(cue.stats().candidates_dropped, 0);
  EXPECT_GT(cue.stats().tracks_confirmed, 0);
}

// Decodes frames [first, first + count) of a clip, cropped by `crop` (an
// ffmpeg crop filter or ""), scaled to 320x180, as planar 4:4:4 bytes.
bool decode_frames(const std::string& clip, const std::string& crop, int first, int count, std::vector<uint8_t>* out) {
  const std::string raw = test::scratch_dir() + "/frames.yuv";
  const std::string filters = "select=between(n\\," + std::to_string(first) + "\\," + std::to_string(first + count - 1) +
                              ")," + (crop.empty() ? "" : crop + ",") + "scale=320:180";
  const test::CommandResult r = test::run("ffmpeg -v error -y -i '" + clip + "' -vf '" + filters +
                                          "' -fps_mode passthrough -frames:v " + std::to_string(count) +
                                          " -pix_fmt yuv444p -f rawvideo '" + raw + "'");
  if (r.exit_code != 0) {
    ADD_FAILURE() << "ffmpeg: " << r.stderr_text;
    return false;
  }
  const std::string bytes = test::read_file(raw);
  if (bytes.size() != static_cast<size_t>(count) * kW * kH * 3) {
    ADD_FAILURE() << "ffmpeg gave " << bytes.size() << " bytes for " << count << " frames";
    return false;
  }
  out->assign(bytes.begin(), bytes.end());
  return true;
}

bool have_ffmpeg() { return test::run("ffmpeg -version").exit_code == 0; }

// Runs the cue over decoded frames: the confirmed tracks per frame. A second
// cue on the same frames must give the same bits.
std::vector<int> run_clip(const std::vector<uint8_t>& frames, int count, PeopleCueStats* stats) {
  PeopleCue cue, twin;
  EXPECT_TRUE(cue.open(settings_320()).is_ok());
  EXPECT_TRUE(twin.open(settings_320()).is_ok());
  std::vector<float> map(kW * kH), twin_map(kW * kH);
  std::vector<int> tracks;
  for (int i = 0; i < count; ++i) {
    const uint8_t* p = frames.data() + static_cast<size_t>(i) * kW * kH * 3;
    cue.update(p, p + kW * kH, p + 2 * kW * kH, map.data());
    twin.update(p, p + kW * kH, p + 2 * kW * kH, twin_map.data());
    EXPECT_EQ(std::memcmp(map.data(), twin_map.data(), map.size() * sizeof(float)), 0) << "frame " << i;
    tracks.push_back(cue.tracks());
  }
  *stats = cue.stats();
  return tracks;
}

// The corridor clip: the rider's face is too small for the cascades at
// 320x180, and the profile cascade keeps firing on a reflection in the
// (skin-coloured) wooden floor around frames 45-75. None of it may become a
// person.
TEST(PeopleCueRealClip, CorridorConfirmsNoFalseAlarm) {
  const std::string clip = std::string(SR_SHARED_DATA_DIR) + "/sav048_corridor_scooter_L.mp4";
  if (!test::file_exists(clip)) GTEST_SKIP() << clip << " absent";
  if (!have_ffmpeg()) GTEST_SKIP() << "ffmpeg absent";
  if (!have_cascades()) GTEST_SKIP() << kOpenCvCascadeDir << " absent (Debian package opencv-data)";
  std::vector<uint8_t> frames;
  ASSERT_TRUE(decode_frames(clip, "", 45, 30, &frames));
  PeopleCueStats stats;
  const std::vector<int> tracks = run_clip(frames, 30, &stats);
  for (int i = 0; i < 30; ++i) EXPECT_EQ(tracks[i], 0) << "frame " << 45 + i;
  EXPECT_EQ(stats.detection_runs, 10);
  EXPECT_EQ(stats.tracks_confirmed, 0);
}

// The office clip (top half, the left view): the person by the TV is a few
// pixels tall at 320x180; nothing may be confirmed.
TEST(PeopleCueRealClip, OfficeConfirmsNoFalseAlarm) {
  const std::string clip = std::string(SR_SHARED_DATA_DIR) + "/bida_demo_office_tab_full.mp4";
  if (!test::file_exists(clip)) GTEST_SKIP() << clip << " absent";
  if (!have_ffmpeg()) GTEST_SKIP() << "ffmpeg absent";
  if (!have_cascades()) GTEST_SKIP() << kOpenCvCascadeDir << " absent (Debian package opencv-data)";
  std::vector<uint8_t> frames;
  ASSERT_TRUE(decode_frames(clip, "crop=iw:ih/2:0:0", 0, 10, &frames));
  PeopleCueStats stats;
  const std::vector<int> tracks = run_clip(frames, 10, &stats);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(tracks[i], 0) << "frame " << i;
  EXPECT_EQ(stats.tracks_confirmed, 0);
}

// A real face, where a face photograph is installed: the astronaut of
// python3-skimage (a large package that tools/install-deps.sh does not
// install), scaled so her face is about 50 px and cropped to 320x180. The same
// frame shown three times a detection run apart is confirmed at the second run.
TEST(PeopleCueRealClip, ConfirmsTheFaceInAPhotograph) {
  const std::string photo = "/usr/lib/python3/dist-packages/skimage/data/astronaut.png";
  if (!test::file_exists(photo)) GTEST_SKIP() << "no face photograph on this machine (python3-skimage's astronaut.png)";
  if (!have_ffmpeg()) GTEST_SKIP() << "ffmpeg absent";
  if (!have_cascades()) GTEST_SKIP() << kOpenCvCascadeDir << " absent (Debian package opencv-data)";
  std::vector<uint8_t> frame;
  ASSERT_TRUE(decode_frames(photo, "scale=360:360,crop=320:180:20:0", 0, 1, &frame));
  PeopleCue cue;
  ASSERT_TRUE(cue.open(settings_320()).is_ok());
  std::vector<float> map(kW * kH);
  const uint8_t* p = frame.data();
  std::vector<int> tracks;
  for (int i = 0; i < 7; ++i) {
    cue.update(p, p + kW * kH, p + 2 * kW * kH, map.data());
    tracks.push_back(cue.tracks());
  }
  EXPECT_EQ(tracks, (std::vector<int>{0, 0, 0, 1, 1, 1, 1}));
  // Her face is about (112..162, 60..110) in this frame; her chest below it;
  // the shuttle on the right is nobody.
  EXPECT_EQ(map[85 * kW + 137], 1.0f);
  EXPECT_EQ(map[150 * kW + 137], 0.8f);
  EXPECT_EQ(map[60 * kW + 290], 0.0f);
}

}  // namespace
}  // namespace sr::analysis
