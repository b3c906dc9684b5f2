#pragma once
// Ground truth of a synthetic stereo clip (docs/TRUTH.md): which object is
// where, at which disparity, in every frame and eye. The sample generator
// fills these records; later tools and tests read them back with load_truth().
//
// Units: every coordinate is in per-eye DISPLAY pixels (the full-resolution
// eye, before any half-layout squeeze), origin at the top-left pixel's
// top-left corner, x right, y down; pixel (x, y) covers [x, x+1) x [y, y+1),
// so its centre is (x + 0.5, y + 0.5).
//
// Thread safety: plain values; load/save touch only the named files.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "io/media_types.h"
#include "platform/stereo_layout.h"
#include "platform/status.h"

namespace sr::sample {

// A rectangle in display pixels (own type so truth records compare with ==).
struct Box {
  int x = 0, y = 0, width = 0, height = 0;
  bool operator==(const Box&) const = default;
};

// One horizontal run of mask pixels: row y, columns [x, x + length).
struct MaskRun {
  int y = 0, x = 0, length = 0;
  bool operator==(const MaskRun&) const = default;
};

// An object as seen by one eye in one frame. Only objects with at least one
// visible pixel are listed.
struct EyeObject {
  int id = 0;
  double center_x = 0, center_y = 0;  // centroid of the visible mask (pixel centres)
  Box bbox;                         // tight box of the visible mask
  int64_t area = 0;                   // visible pixels (== sum of run lengths)
  int disparity = 0;                  // left x minus right x, display pixels
  Box shape_bbox;                   // whole shape before occlusion and clipping
  std::vector<MaskRun> runs;          // sorted by (y, x), disjoint, non-adjacent
  bool operator==(const EyeObject&) const = default;
};

struct EyeTruth {
  std::vector<EyeObject> objects;  // by increasing id
  const EyeObject* find(int id) const;
  bool operator==(const EyeTruth&) const = default;
};

struct FrameTruth {
  int frame = 0;
  int scene = 0;
  double camera_x = 0;  // left-eye pixel x shows background texel x + camera_x
  EyeTruth eyes[2];     // 0 = left, 1 = right
  bool operator==(const FrameTruth&) const = default;
};

// An object of the clip; ids start at 1 and are never reused across scenes.
struct TruthObject {
  int id = 0;
  int scene = 0;
  int disparity = 0;
  std::string shape;   // "ellipse", "rounded-rect", "star", "blob"
  std::string motion;  // "roam", "edge-left", "edge-right"
  Size size;           // tight size of the whole shape, display pixels
  bool operator==(const TruthObject&) const = default;
};

struct TruthFile {
  std::string format = "stereoretarget-truth";
  int version = 1;
  Size eye_size;  // display pixels per eye
  StereoLayout layout = StereoLayout::kSbs;
  Rational fps{30, 1};
  int frames = 0;
  uint32_t seed = 0;
  double pan_px_per_frame = 0;
  int background_disparity = 0;
  std::vector<int> cuts;  // first frames of scenes 1, 2, ...
  std::vector<TruthObject> objects;
  std::vector<FrameTruth> per_frame;

  const TruthObject* object(int id) const;
  bool operator==(const TruthFile&) const = default;
};

// Reads a truth file. kIoError when it cannot be read, kInvalidArgument when
// it is not a version-1 truth document (the message names the path and field).
Status load_truth(const std::string& path, TruthFile* out);
Status parse_truth(std::string_view json_text, TruthFile* out);
std::string truth_to_json(const TruthFile& truth);
// Writes "<path>.partial" and renames it to `path`, so a reader never sees a
// half-written file.
Status save_truth(const TruthFile& truth, const std::string& path);
// Writes `text` to PATH.partial, then renames it to `path` (a reader never
// sees half a file); the partial file is removed on failure.
Status write_text_file(const std::string& path, const std::string& text);

// Mask bitmap of `size` (row-major, 1 = in the mask). Runs outside the size
// are clipped.
std::vector<uint8_t> decode_mask(const std::vector<MaskRun>& runs, Size size);
void decode_mask(const std::vector<MaskRun>& runs, Size size, std::vector<uint8_t>* bitmap);

}  // namespace sr::sample
