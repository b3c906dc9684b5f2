#pragma once
// The significance stage (Section III-A and the boundary part of III-B; see
// docs/ANALYSIS.md): per frame and eye, pixel saliency, volumetric objects
// shared by both eyes and persistent through time, their enhanced
// significance (Eq. 1), the significant content (T_s and the weighted-PCA
// ellipse of Eq. 7) and the floating-boundary weights (Eq. 8), delivered to
// the solver as one GridSignificance per frame and eye.
//
// Units: pixel coordinates in settings, ProtectRegion and Ellipse are display
// pixels of one eye (half layouts: the stored eye stretched back, ALGORITHM.md
// clarification 9). Internally everything runs at the analysis resolution
// (about analysis_long_side pixels on the long side, display aspect).
// Memory: open() allocates every buffer; analyze() never allocates.
// Thread safety: one thread at a time per analyzer; the results are the same
// bits on every run (fixed summation orders, no threads inside).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "platform/image.h"
#include "platform/status.h"
#include "solver/grid_significance.h"

namespace sr {

// --protect T0-T1:X,Y,W,H — content the user marks as important: seconds
// [t0, t1] (inclusive) and a rectangle in per-eye display pixels, applied to
// both eyes. Marked pixels get significance 1.
struct ProtectRegion {
  double t0 = 0, t1 = 0;
  int x = 0, y = 0, width = 0, height = 0;
};
// Parses "T0-T1:X,Y,W,H" (T in seconds, decimals allowed; X, Y >= 0 and W,
// H > 0 integers). Errors are one line naming the option.
Status parse_protect(const std::string& text, ProtectRegion* out);

// The object id of quads whose significance comes from what viewers watch
// (motion against the camera, marked regions) rather than from their
// region's own: one object, the same in both eyes and through a scene.
// Segment ids are non-negative and smaller.
constexpr int32_t kWatchedObjectId = 0x7ffffff0;

// Eq. 8 as fixed by ALGORITHM.md clarification 1: the weight of a boundary
// vertex outside the ellipse at distance d (pixels of the frame scaled to
// 640x360) from the significant content, lambda(d) = (c + kappa/d)^(kappa/d).
// Decreasing in d, -> 1 as d -> infinity; d <= 0 gives +infinity. Values
// beyond float range (d below about 2.3 px with the defaults) become
// kHardBoundary when stored in a GridSignificance.
double boundary_weight(double d, double c = 2.7, double kappa = 60);

// Eq. 1: the enhanced significance w_i in [0.1, 1] of n objects from their
// mean pixel saliency s_i and volume V_i (pixels). The volume-normalised
// significance is Omega_i = s_i * Vbar / V_i (Vbar: the mean volume), so a
// large, uniformly dull region (background) has the smallest Omega. Then
// w_i = (s_i - Omega_min) / (max(s_max, reference) - Omega_min) if s_i >
// Omega_min, else 0.1 (reference 0 is the paper's Eq. 1; the analysis passes
// AnalysisSettings::significance_reference); the result is clamped to
// [0.1, 1]. When s_max <= Omega_min every w_i is 0.1.
void enhance_significance(const double* mean_saliency, const double* volume, int n, float* w,
                          double reference = 0);

// The distribution of significant content (Eq. 7): centre, semi-axes along
// the principal directions (2 sigma: a uniformly filled ellipse is recovered
// exactly) and the angle of the major axis from +x (radians, y down).
struct Ellipse {
  bool valid = false;
  double cx = 0, cy = 0;
  double major = 0, minor = 0;
  double angle = 0;
  // True when display point (x, y) lies inside or on the ellipse.
  bool contains(double x, double y) const;
};

struct AnalysisSettings {
  GridSpec grid;          // the warp grid over the source eye (display pixels)
  int eyes = 2;           // 1 (mono) or 2
  int stored_width = 0, stored_height = 0;  // the source eye as stored
  int target_width = 0, target_height = 0;  // the output eye (display)
  int analysis_long_side = 320;
  std::vector<ProtectRegion> protect;
  double frame_rate = 30;  // frames per second: frame index -> seconds for protect

  // Saliency cues (docs/ANALYSIS.md): the strength in [0, 1] of colour
  // contrast, depth contrast (nearer than the surrounding surface) and motion
  // relative to the camera, combined as S = 1 - (1 - wc C)(1 - wd D)(1 - wm M)
  // (any one cue can make a pixel salient on its own; a cue that is absent,
  // depth in mono or motion on a scene's first frame, contributes 0).
  // Colour contrast alone reaches at most 0.4: walls, posters and papers
  // stand out in colour as much as people do (clarification 12).
  double colour_weight = 0.4, depth_weight = 0.9, motion_weight = 1.0;
  // Disparity search range, fraction of the eye width (+- either sign).
  double disparity_range = 0.04;
  // Camera motion search range, fraction of the eye height per frame.
  double motion_range = 0.18;
  // Segmentation: FH scale k and minimum region size, at the analysis
  // resolution; luma counts luma_weight as much as each chroma difference.
  double segment_k = 400;
  int segment_min_size = 24;
  double luma_weight = 0.5;
  double saliency_feature_weight = 0.0;  // saliency (0..255) in the edge weights (it differs between eyes: off)
  // Volumetric significance: each object's mean saliency is a running mean
  // over its life with this forgetting factor per frame (0: this frame only).
  double significance_memory = 0.8;
  // Eq. 1 stretches the objects' mean saliency between Omega_min and the
  // frame's most salient object, so in a frame with nothing outstanding the
  // best of the dull (a poster, a sheet of paper) became 1 and outranked
  // what a viewer watches. The top of the stretch is at least this mean
  // saliency: an object reaches 1 only when it is salient in absolute terms
  // (its depth or motion stands out; colour contrast alone is capped at
  // colour_weight, below it).
  double significance_reference = 0.9;
  // The people cue (people_cue.h: Debian's face cascades, tracked, with a
  // skin check): a confirmed face and the body below it are watched. Off, or
  // absent cascades (a warning, warning()), leave motion as the only cue of
  // what is watched.
  bool people_cue = true;
  std::string cascade_dir = "/usr/share/opencv4";
  // Per frame, how much of a quad's "watched" level (motion against the
  // camera, update_watch) survives when the motion stops: 0.95 holds a
  // fully watched quad above T_s for 13 frames (about half a second).
  double watch_hold = 0.95;
  // The watched level of a quad's 8 neighbours is at least this share of its
  // own (update_watch: one quad of dilation).
  double watch_spread = 0.8;

  // Eq. 7 / Eq. 8 constants (Section IV defaults).
  double significant_threshold = 0.5;  // T_s
  double ellipse_exclusion = 0.2;      // pixels below are left out of the wPCA
  double boundary_c = 2.7;
  double boundary_kappa = 60;
  // Clarification 10: degenerate when the saliency is nearly uniform (the
  // 99.5th minus the 50th percentile of pixel saliency below uniform_spread),
  // or significant objects (w > T_s) cover at least filled_fraction.
  double uniform_spread = 0.08;
  double filled_fraction = 0.6;
};

struct AnalysisFrameStats {
  int regions = 0;            // volumetric objects present in this frame (both eyes)
  int new_regions = 0;        // of which started in this frame
  int significant_objects = 0;
  bool degenerate = false;    // GridSignificance.degenerate of either eye
  bool uniform = false, filled = false;  // the reason
  float camera_dx = 0, camera_dy = 0;  // estimated camera motion, display px/frame
};

// One volumetric object as seen in the last analysed frame.
struct AnalysisObject {
  int32_t id = 0;
  float mean_saliency = 0;  // s_i (running mean over the object's life)
  float significance = 0;   // w_i, Eq. 1
  int pixels[2] = {0, 0};   // analysis pixels in each eye
};

class SignificanceAnalyzer {
 public:
  SignificanceAnalyzer();
  ~SignificanceAnalyzer();
  SignificanceAnalyzer(const SignificanceAnalyzer&) = delete;
  SignificanceAnalyzer& operator=(const SignificanceAnalyzer&) = delete;

  // Checks the settings and sizes every buffer.
  Status open(const AnalysisSettings& settings);
  // One line when a cue is off for want of its data (the people cue without
  // Debian's opencv-data); empty otherwise. Set by open().
  const std::string& warning() const;
  // After a scene cut: segmentation state and motion history start afresh
  // (ids keep increasing, never reused). Keeps the allocations.
  void begin_scene();
  // Analyses frame `frame_index` (stream order, one call per frame) of each
  // eye (right = nullptr for mono), stored pixels (stored_width x
  // stored_height), and fills one GridSignificance per eye (allocated by the
  // caller with allocate(grid); out_right ignored for mono). No heap
  // allocation. stats may be null.
  Status analyze(const Image420& left, const Image420* right, int64_t frame_index, GridSignificance* out_left,
                 GridSignificance* out_right, AnalysisFrameStats* stats);
  // analyze() in two steps, so that the scene-cut decision can be made from
  // the scaled left eye (analysis_plane) and begin_scene() called before the
  // rest: prepare() checks the eyes and scales them to the analysis size
  // (nothing in it depends on the previous frame or the scene, and
  // begin_scene() leaves what it wrote alone); analyze_prepared() is the
  // rest of analyze() for the eyes of the last prepare(). prepare() then
  // analyze_prepared() gives the same bits as analyze(). No heap allocation.
  Status prepare(const Image420& left, const Image420* right);
  Status analyze_prepared(int64_t frame_index, GridSignificance* out_left, GridSignificance* out_right,
                          AnalysisFrameStats* stats);
  // The eye's plane (0 Y, 1 U, 2 V) as the last prepare() scaled it:
  // analysis_width x analysis_height bytes, rows analysis_width apart, the
  // chroma area-averaged from the 4:2:0 planes to the same size (not
  // blurred). Valid until the next prepare().
  const uint8_t* analysis_plane(int eye, int plane) const;
  // Debug pictures of the last analysed frame, PNG files in `dir`:
  // <frame>_<eye>_{saliency,segments,significance,overlay}.png (eye: left,
  // right). Allocates (debug only). `frame` is only used in the names.
  Status write_debug_images(const std::string& dir, int64_t frame_index) const;

  // Accessors of the last analysed frame (tests and tools).
  int analysis_width() const;
  int analysis_height() const;
  const float* saliency(int eye) const;      // [0, 1], analysis_width x analysis_height
  const float* significance(int eye) const;  // per pixel: w of its object, 1 where protected
  const int32_t* segment_ids(int eye) const; // object id per analysis pixel
  const float* disparity() const;            // left eye, analysis pixels (x_left - x_right)
  const Ellipse& ellipse(int eye) const;     // display pixels
  int object_count() const;
  const AnalysisObject& object(int i) const;
  // Object id at a display pixel of the eye (nearest analysis pixel).
  int32_t segment_id_at(int eye, double x, double y) const;
  float significance_at(int eye, double x, double y) const;
  float saliency_at(int eye, double x, double y) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sr
