#pragma once
// A boosted cascade object detector (Viola and Jones) that reads the trained
// cascades OpenCV ships (Debian's opencv-data: /usr/share/opencv4/
// haarcascades/*.xml and lbpcascades/*.xml) and evaluates them as OpenCV 4's
// CascadeClassifier::detectMultiScale does, without linking OpenCV: faces and
// upper bodies for the "people" cue of the significance stage.
//
// Loading reads OpenCV's "new" cascade format (opencv_storage / cascade,
// stageType BOOST, featureType HAAR or LBP) with a small tokenizer of its own
// and allocates freely; errors are Status values. A detector allocates every
// buffer in open() and detect() never allocates. Results are the same bits on
// every run: integer pyramid and integral images, features in float and
// stage sums in double in a fixed order (as OpenCV computes them).
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "platform/status.h"

namespace sr::analysis {

// Where Debian's opencv-data puts the cascades.
inline constexpr const char* kOpenCvCascadeDir = "/usr/share/opencv4";

enum class CascadeFeatureType { kHaar, kLbp };

// Pixels of the cascade's window, origin at its top-left corner.
struct CascadeRect {
  int x = 0, y = 0, w = 0, h = 0;
};

// A Haar feature: the weighted sum of up to three rectangle sums. A tilted
// feature's rectangles are turned 45 degrees: (x, y) is the top corner, w runs
// down-right and h down-left (OpenCV's CV_TILTED_OFS corners).
struct CascadeHaarFeature {
  CascadeRect rect[3];
  float weight[3] = {0, 0, 0};
  int rect_count = 0;
  bool tilted = false;
};

// One split of a weak tree. HAAR: the normalised feature value < threshold
// goes left. LBP: the 8-bit code c goes left when bit c of the node's 256-bit
// subset is set. left / right > 0: a node of the same tree (always a later
// one); <= 0: the leaf -left / -right of the tree.
struct CascadeNode {
  int feature = 0;
  float threshold = 0;
  int left = 0, right = 0;
};

struct CascadeTree {
  int first_node = 0, node_count = 0;
  int first_leaf = 0;  // node_count + 1 leaves
};

struct CascadeStage {
  int first_tree = 0, tree_count = 0;
  // The file's threshold minus 1e-5 in float, as OpenCV loads it: a window
  // passes the stage when the sum of its trees' leaves is >= this.
  float threshold = 0;
};

// A loaded cascade. Plain data, immutable after loading; copyable.
struct Cascade {
  CascadeFeatureType type = CascadeFeatureType::kHaar;
  int window_w = 0, window_h = 0;
  std::vector<CascadeStage> stages;
  std::vector<CascadeTree> trees;
  std::vector<CascadeNode> nodes;
  std::vector<float> leaves;
  std::vector<uint32_t> subsets;           // LBP: 8 words per node (bit c of the code c)
  std::vector<CascadeHaarFeature> haar;    // HAAR features
  std::vector<CascadeRect> lbp;            // LBP features: one block of the 3x3 grid at (x, y)
  bool has_tilted = false;
  int max_tree_nodes = 0;
};

// Parses a cascade XML text. `name` only labels the error messages.
Status parse_cascade(std::string_view xml, Cascade* out, std::string_view name = "cascade");
// Reads and parses a file. A missing file (opencv-data not installed) is a
// kIoError whose message names the file and the package, for the caller to
// turn into a warning; an old-format cascade is kUnsupported.
Status load_cascade(const std::string& path, Cascade* out);

struct CascadeSettings {
  double scale_factor = 1.1;  // pyramid step, > 1 (1.2 is coarser and faster)
  int min_neighbors = 3;      // a group needs more raw hits than this; <= 0: raw hits, ungrouped
  // Object size limits in frame pixels (0: none; max 0 is the frame's size).
  int min_width = 0, min_height = 0;
  int max_width = 0, max_height = 0;
  int max_raw_hits = 4096;    // capacity of the raw hit array; hits beyond it are counted, not kept
};

// A window in frame pixels; `neighbors` is the number of raw hits of its group
// (1 for a raw hit).
struct CascadeDetection {
  int x = 0, y = 0, w = 0, h = 0;
  int neighbors = 0;
};

// Runs one cascade over 8-bit gray frames. Owns a copy of the cascade and all
// its buffers. Not thread-safe; one detector per thread.
class CascadeDetector {
 public:
  // Frames up to max_width x max_height. Allocates everything here.
  Status open(const Cascade& cascade, int max_width, int max_height, const CascadeSettings& settings);
  bool is_open() const { return open_; }
  const Cascade& cascade() const { return cascade_; }
  const CascadeSettings& settings() const { return settings_; }

  // Searches a frame (stride in bytes >= width) at every scale, then groups
  // the raw hits. Never allocates. The results stay valid until the next call.
  Status detect(const uint8_t* gray, int width, int height, int stride);
  // detect() with every window classified by classify_reference(): the same
  // raw hits and detections (tests/test_cascade.cpp), much slower.
  Status detect_reference(const uint8_t* gray, int width, int height, int stride);

  int detection_count() const { return detection_count_; }
  const CascadeDetection* detections() const { return detections_.data(); }
  int raw_hit_count() const { return hit_count_; }
  const CascadeDetection* raw_hits() const { return hits_.data(); }
  // Raw hits of the last detect() that did not fit in max_raw_hits.
  int64_t overflow() const { return overflow_; }
  // Windows classified by the last detect().
  int64_t windows() const { return windows_; }

  // The search, step by step (tests and tools). plan_levels() lists the
  // scales OpenCV searches for a frame of this size and returns their count;
  // build_level() makes the pyramid level k of a frame (resized as OpenCV's
  // INTER_LINEAR_EXACT does, then its integral images).
  int plan_levels(int width, int height);
  float level_scale(int k) const { return scales_[k]; }
  Status build_level(const uint8_t* gray, int width, int height, int stride, int k);
  int level_width() const { return level_w_; }
  int level_height() const { return level_h_; }
  const uint8_t* level_pixels() const { return level_.data(); }
  int level_stride() const { return max_w_; }
  // Classifies the window at (x, y) of the current level, 0 <= x <=
  // level_width() - window_w and likewise for y. Returns OpenCV's code: 1 when
  // it passes every stage, -s when stage s > 0 rejects it, 0 when stage 0
  // does (the search then skips the next window), and -1 when a Haar window is
  // too flat to normalise (standard deviation <= 10 grey levels).
  // *stage_sum: the sum of the last stage evaluated.
  int classify(int x, int y, double* stage_sum) const;
  // The plain version: every rectangle summed from the level's pixels, no
  // integral images, no precomputed offsets. Same codes and sums.
  int classify_reference(int x, int y, double* stage_sum) const;

 private:
  struct HaarOffsets {
    int32_t ofs[3][4];
    float weight[3];
    int rect_count;
    bool tilted;
  };
  struct LbpOffsets {
    int32_t ofs[16];
  };
  Status check_frame(const uint8_t* gray, int width, int height, int stride) const;
  Status search(const uint8_t* gray, int width, int height, int stride, bool reference);
  void resize_level(const uint8_t* gray, int width, int height, int stride, int dw, int dh);
  void build_integrals();
  void group(int frame_w, int frame_h);

  bool open_ = false;
  Cascade cascade_;
  CascadeSettings settings_;
  int max_w_ = 0, max_h_ = 0;
  int istride_ = 0;  // elements per row of the integral images: max_w_ + 1

  std::vector<HaarOffsets> haar_ofs_;
  std::vector<LbpOffsets> lbp_ofs_;
  int32_t norm_ofs_[4] = {0, 0, 0, 0};
  double norm_area_ = 0;

  // The current pyramid level and its integral images ((w + 1) x (h + 1)).
  int level_w_ = 0, level_h_ = 0;
  std::vector<uint8_t> level_;
  std::vector<uint32_t> sum_, tilted_;
  std::vector<uint64_t> sqsum_;
  // INTER_LINEAR_EXACT scratch: per column source index and 8.8 weights, two
  // horizontally resized rows.
  std::vector<int32_t> xofs_;
  std::vector<int16_t> xalpha_;
  std::vector<int32_t> hrow_[2];

  std::vector<float> all_scales_, scales_;
  int scale_count_ = 0;

  std::vector<CascadeDetection> hits_, detections_;
  int hit_count_ = 0, detection_count_ = 0;
  int64_t overflow_ = 0, windows_ = 0;
  // groupRectangles scratch.
  std::vector<int32_t> parent_, label_, class_count_;
  std::vector<int64_t> class_sum_;  // 4 per class
  std::vector<CascadeDetection> class_rect_;
};

}  // namespace sr::analysis
