#pragma once
// The "people" cue of the significance stage: where the frame shows a person
// whose face the cascades found and the checks below believe, so the warp can
// protect the head and the upper body.
//
// A raw cascade hit is not trusted: on real footage the cascades fire on
// posters, floors, shoes and screens. A hit becomes a candidate only when its
// central region is skin-coloured, and a candidate becomes a person only when a
// track of candidates at overlapping places was seen in enough of its recent
// detection runs. Tracks are smoothed and live on through short misses.
//
// Everything is allocated in open(); update() never allocates. The output is
// the same bits for the same frames: the detectors are (cascade.h), the tracker
// visits everything in a fixed order, and its arithmetic is plain float (no
// -ffast-math, no contraction).
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "runtime/analysis/cascade.h"
#include "platform/status.h"

namespace sr::analysis {

struct PeopleCueSettings {
  int width = 0, height = 0;   // the analysis frame (luma and chroma planes at this size, 8-bit), e.g. 320x180
  std::string cascade_dir = "/usr/share/opencv4";  // lbpcascades/ and haarcascades/ below it
  int detect_every = 3;       // run the detectors on every Nth frame (frames in between reuse the tracks)

  // Pyramid step of the detectors. OpenCV's usual 1.1 costs about 6 ms per
  // cascade at 320x180 and 1.25 about 2.8 ms; at 1.25 a detection run (three
  // cascades) takes about 8 ms, 2.7 ms per frame with detect_every = 3, and
  // the astronaut photograph's face is still found at every size from 45 to
  // 70 px.
  double scale_factor = 1.25;
  // Smallest face searched, frame pixels. The cascades cannot see a face
  // smaller than their windows (45x45 frontal, 20x34 profile) without an
  // upscaled frame, which costs 4x per doubling, so at 320x180 the windows are
  // the real limit and this only matters when it is larger.
  int min_face = 12;
  // A group of raw hits must hold more than this many hits (OpenCV's
  // minNeighbors). A real frontal face gives 5 to 9 at the smallest size and
  // 13 to 35 when larger (the astronaut photograph). The profile cascade is the
  // noisy one: on the corridor clip it fires on a reflection in the wooden
  // floor with groups of 4 to 6 hits in about one frame of ten; one more hit
  // than the frontal removes most of them and the tracker the rest. The counts
  // grow with a finer scale_factor (at 1.1 the same reflection reaches 10 hits
  // and is confirmed): change them together.
  int frontal_min_neighbors = 3;
  int profile_min_neighbors = 4;
  // Also search the mirrored frame with the profile cascade: it was trained on
  // faces turned one way only.
  bool mirror_profile = true;

  // Skin chroma (8-bit Cb, Cr as the decoder gives them, BT.601/709 video range):
  // the range of Chai and Ngan's skin map, which holds for skin of every tone
  // because chroma leaves out the brightness; it is wide, so wood floors and
  // orange walls fall inside it too (the tracker and the neighbour counts
  // must reject those).
  int skin_cb_min = 77, skin_cb_max = 127;
  int skin_cr_min = 133, skin_cr_max = 173;
  // A hit is a candidate when at least this share of its central region (the
  // middle half in both directions, inside the face even in a loose box) is skin.
  float min_skin_share = 0.4f;

  // A track is confirmed when it was found in at least confirm_hits of its last
  // confirm_runs detection runs (two of three: one lucky hit is not enough, one
  // miss does not delay), and then stays confirmed until death_runs runs in a
  // row miss it (10 runs: one second at 30 fps with detect_every = 3, long
  // enough for a head that turns away for a moment).
  int confirm_hits = 2, confirm_runs = 3;
  int death_runs = 10;
  // A candidate continues a track when it overlaps the track's last detection
  // by this IoU, or when its centre is within half that box's width and height
  // of the box's centre and neither box is twice the other (a small face that
  // moved, a profile box on a frontal track).
  float min_iou = 0.3f;
  // Weight of a new detection in the track's drawn box (exponential
  // smoothing): half and half halves the jitter of the cascade's scale and
  // position steps, and a face moving at a steady speed is drawn one run's
  // motion behind.
  float smoothing = 0.5f;
  int max_tracks = 16;        // tracks kept at once; candidates beyond them are dropped

  // The person's region from a face box (x, y, w, h), in face widths and
  // heights from the box's top-left corner: the head and the upper body below
  // it. Shoulders and arms are about three face widths across, so x - 1.0 w ..
  // x + 2.0 w; from the hair above the box (y - 0.3 h) down to about the top of
  // the legs, six face heights below it (y + 6 h; a body is seven to eight
  // heads tall). Clipped to the frame.
  float region_left = -1.0f, region_right = 2.0f;
  float region_top = -0.3f, region_bottom = 6.0f;
  // Values of the output map: the face itself, and the softer body region.
  float face_value = 1.0f;
  float body_value = 0.8f;
};

// Counters since open() (for stats and tests).
struct PeopleCueStats {
  int64_t frames = 0;
  int64_t detection_runs = 0;
  int64_t raw_detections = 0;      // grouped cascade hits (or test detections)
  int64_t skin_rejected = 0;       // hits whose central region was not skin
  int64_t tracks_started = 0;
  int64_t tracks_confirmed = 0;
  int64_t candidates_dropped = 0;  // beyond the candidate or track capacity
};

class PeopleCue {
 public:
  // Loads the cascades and allocates everything. A missing cascade file is NOT an error: open() succeeds,
  // available() is false and warning() holds one line saying which file/package is missing (the caller prints it);
  // then update() just writes zeros. Bad settings -> kInvalidArgument.
  Status open(const PeopleCueSettings& s);
  bool available() const { return available_; }
  const std::string& warning() const { return warning_; }
  void reset();   // a scene cut: forget every track (keeps allocations)
  // One frame (left eye). y: luma, u, v: chroma, all width x height, row stride = width.
  // Writes `people` (width*height floats, row-major): in [0, 1], 1 inside a confirmed person's region.
  // Never allocates.
  void update(const uint8_t* y, const uint8_t* u, const uint8_t* v, float* people);
  int tracks() const;  // confirmed tracks now (for stats and tests)

  const PeopleCueSettings& settings() const { return settings_; }
  const PeopleCueStats& stats() const { return stats_; }

  // The test hook: on detection frames update() takes its face boxes (frame
  // pixels, `neighbors` unused) from `source` instead of the cascades, then
  // checks, tracks and draws them as usual, even when available() is false.
  // `source` writes at most `capacity` boxes and returns how many. Set it after
  // open(); an empty function restores the cascades.
  using FaceSource = std::function<int(const uint8_t* y, CascadeDetection* out, int capacity)>;
  void set_face_source_for_tests(FaceSource source) { source_ = std::move(source); }

  // Share of the box's central region whose chroma is skin, in [0, 1] (0 for an
  // empty region). Public for the tests.
  float skin_share(const uint8_t* u, const uint8_t* v, const CascadeDetection& box) const;

 private:
  struct Track {
    float x = 0, y = 0, w = 0, h = 0;  // the smoothed face box (drawn)
    // The box of its last detection: the next one is matched against it, not
    // against the smoothed box, which lags a moving face by a run.
    CascadeDetection last;
    uint32_t history = 0;              // bit 0: the last run, 1 when it was found
    int misses = 0;                    // runs in a row without it
    bool confirmed = false;
  };
  // Candidates kept per detection run: far more than the faces of a frame.
  static constexpr int kMaxCandidates = 64;

  void detection_run(const uint8_t* y, const uint8_t* u, const uint8_t* v);
  void add_hits(const CascadeDetection* hits, int count, bool mirrored, const uint8_t* u, const uint8_t* v);
  void track(int candidate_count);
  void draw(float* people) const;

  PeopleCueSettings settings_;
  bool open_ = false;
  bool available_ = false;
  std::string warning_;
  CascadeDetector frontal_, profile_;
  FaceSource source_;

  std::vector<uint8_t> mirrored_;              // the luma flipped left to right
  std::vector<CascadeDetection> raw_;          // kMaxCandidates: the test source's boxes
  std::vector<CascadeDetection> candidates_;   // kMaxCandidates: the boxes that passed the skin check
  std::vector<uint8_t> candidate_used_;
  std::vector<Track> tracks_;                  // max_tracks
  std::vector<uint8_t> track_matched_;
  std::vector<float> pair_score_;              // candidates x tracks
  int track_count_ = 0;
  int candidate_count_ = 0;
  int64_t frame_index_ = 0;                    // frames since open() or reset()
  PeopleCueStats stats_;
};

}  // namespace sr::analysis
