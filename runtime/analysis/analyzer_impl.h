#pragma once
// SignificanceAnalyzer's state, shared by significance.cpp (the analysis) and
// debug_images.cpp (the pictures). Internal to runtime/analysis/.
#include <array>
#include <cstdint>
#include <vector>

#include "runtime/analysis/kernels.h"
#include "runtime/analysis/people_cue.h"
#include "runtime/analysis/segmentation.h"
#include "runtime/analysis/significance.h"
#include "platform/huge_pages.h"

namespace sr {

struct SignificanceAnalyzer::Impl {
  static constexpr int kColourBins = 1024;      // 4 luma x 16 x 16 chroma levels
  static constexpr int kMotionSpan = 4;          // frames the motion cue looks back (motion_cue)
  // Clarification 10: the "most salient" end of the spread that tells a
  // uniform frame (significance.h, uniform_spread).
  static constexpr double kUniformTopQuantile = 0.995;

  AnalysisSettings s;
  bool opened = false;
  int eyes = 2;
  int dw = 0, dh = 0;  // display eye
  int aw = 0, ah = 0;  // analysis
  int cw = 0, ch = 0;  // coarse (half analysis)
  int n = 0;           // analysis pixels per eye
  double ax_to_display = 1, ay_to_display = 1;  // display px per analysis px
  bool shrink_width = true, shrink_height = false;

  analysis::BoxDownscaler down_y, down_c;
  analysis::BilinearUpscaler up_coarse;  // coarse -> analysis size
  struct Eye {
    analysis::Plane8 y, u, v;          // analysis resolution
    analysis::Plane8 fy, fu, fv, fs;   // blurred colour and saliency: segmentation features
    analysis::Plane8 coarse;
    // The last kMotionSpan coarse frames of the scene (a ring, motion_cue);
    // the newest is the previous frame's (previous_coarse()).
    std::array<analysis::Plane8, kMotionSpan> past;
    analysis::PlaneF colour, motion_c, depth_c, cue_a, cue_b, saliency, significance;  // cue_a, cue_b: depth, motion upscaled
    HugePageVector<int32_t> ids;          // object id per analysis pixel
    Ellipse ellipse;
    // Significant-object extents per analysis row / column (-1: none).
    HugePageVector<int32_t> row_min, row_max, col_min, col_max;
  } eye[2];
  analysis::Plane8 tmp8;
  analysis::PlaneF tmpf, tmpf2, tmpc, tmpc2;
  bool have_prev = false;
  float gx = 0, gy = 0;  // camera motion, coarse px
  // Motion over several frames (motion_cue): the ring of past coarse frames
  // (Eye::past), each with the camera motion that led to it; past_head is the
  // slot written next, past_count how many hold frames of this scene.
  std::array<float, kMotionSpan> past_gx{}, past_gy{};
  int past_head = 0, past_count = 0;
  const analysis::Plane8& previous_coarse(const Eye& e) const {
    return e.past[(past_head + kMotionSpan - 1) % kMotionSpan];
  }

  analysis::GlobalMotion motion;
  analysis::DisparityMatcher matcher;
  analysis::PlaneF disp_c, conf_c, ones_c, disp_c_right, disp_a;
  // The depth cue's local plane fit: the weighted moments and their box means.
  static constexpr int kFitMoments = 9;
  std::array<analysis::PlaneF, kFitMoments> fit_in, fit_mean;
  HugePageVector<int64_t> fit_sat;  // wide_box_mean's summed-area table
  HugePageVector<uint32_t> hist_n, hist_y, hist_u, hist_v;
  HugePageVector<int32_t> occupied;
  HugePageVector<float> bin_contrast;
  HugePageVector<uint16_t> colour_bin;  // per analysis pixel: its colour bin (colour_cue)
  HugePageVector<uint32_t> value_hist;  // scratch histogram for percentiles

  analysis::VolumeSegmenter segmenter;
  // Per component of this frame, and of the previous one (for the running
  // means that make the significance volumetric).
  HugePageVector<double> sal_sum, vol, prev_sal_sum, prev_vol, mean_sal, volume;
  HugePageVector<double> frame_sal;
  HugePageVector<int32_t> frame_pix[2];
  HugePageVector<float> w;
  HugePageVector<AnalysisObject> objects;
  int object_count = 0;

  // What viewers watch, per quad and eye (quad_objects): the share of the
  // quad covered by something moving against the camera, held through time
  // (watch_hold per frame), so a person who stops for a moment stays.
  // Faces and the bodies below them (people_cue.h), on the left eye at the
  // analysis size, used for both eyes (the disparity, at most 4 % of the
  // width, is inside the one-quad dilation of update_watch).
  analysis::PeopleCue people;
  analysis::PlaneF people_map;
  std::string warning;  // one line when a cue is off (the cascades are absent)
  HugePageVector<float> quad_watch[2];
  HugePageVector<float> watch_now;  // scratch: this frame's level before the dilation
  bool with_motion_now = false;  // this frame has a motion cue (not a scene's first)
  HugePageVector<uint8_t> protect_mask;  // analysis pixels, 1 = marked by the user
  bool any_protect = false;

  // Grid: analysis pixel ranges of quads.
  HugePageVector<int32_t> qx0, qx1, qy0, qy1;
  HugePageVector<int32_t> quad_count, touched;
  HugePageVector<int32_t> pixel_quad_col, pixel_quad_row;  // analysis x -> quad column, y -> quad row

  bool prepared = false;  // prepare() ran since the last analyze_prepared()
  int64_t last_frame = -1;
  AnalysisFrameStats last_stats;
  GridSignificance last_grid[2];

  Status open(const AnalysisSettings& settings);
  Status prepare(const Image420& left, const Image420* right);
  Status analyze_prepared(int64_t frame_index, GridSignificance* out_left, GridSignificance* out_right,
                          AnalysisFrameStats* stats);
  void prepare_eye(const Image420& img, Eye& e);
  void colour_cue(Eye& e);
  void motion_cue(Eye& e, const analysis::Plane8& past, float mx, float my);
  void depth_cue(const analysis::PlaneF& disp, const analysis::PlaneF& conf, Eye& e);
  void combine_saliency(Eye& e, bool with_depth, bool with_motion);
  void object_significance();
  void significant_content(Eye& e);
  void boundary_weights(const Eye& e, GridSignificance* out) const;
  void quad_objects(const Eye& e, int eye_index, GridSignificance* out);
  void update_watch(const Eye& e, int eye_index);
};

}  // namespace sr
