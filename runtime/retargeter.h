#pragma once
// The retargeting core a player embeds: decoded eye pairs in, retargeted and
// packed frames out, with "feed me / drain me" on both sides (the shape of
// dav1d_send_data / dav1d_get_picture).
//
//   Retargeter r;  r.open(settings);
//   loop: r.input_slot(&l, &r) -> kAgain means pull first; write the eyes;
//         r.commit_input(pts);
//         while (r.pull(&frame, &pts).is_ok()) show(frame);
//   r.flush(); drain pull() until kEof.
//
// Memory: every buffer (the input ring, meshes, output eyes and the packed
// output) is allocated in open(); push/pull never allocate.
// Thread safety: one thread at a time.
#include <array>
#include <cstdint>
#include <vector>

#include "io/stereo_layout.h"
#include "runtime/image.h"
#include "runtime/mesh.h"
#include "runtime/methods.h"
#include "runtime/options.h"
#include "runtime/render.h"
#include "runtime/status.h"

namespace sr {

struct RetargetSettings {
  int eyes = 2;                   // 1 for a mono source
  EyeGeometry source_eye;         // stored and display size of each source eye
  Size target_eye_display;        // per-eye output, display geometry
  Method method = Method::kLinear;
  OutLayout out_layout = OutLayout::kSame;
  StereoLayout same_layout = StereoLayout::kSbs;  // what kSame resolves to
  int grid_cols = 0, grid_rows = 0;               // 0: default_grid()
};

// What an output frame looks like, resolved from the settings.
struct OutputGeometry {
  StereoLayout packing = StereoLayout::kMono;  // kMono for one-eye outputs
  int eyes = 1;
  std::array<int, 2> eye_source = {0, 1};      // which source eye feeds output eye i
  EyeGeometry eye;                             // stored and display size of an output eye
  Size packed;                                 // the frame handed out
};

// Resolves --out-layout against the source. Half layouts need an even stored
// eye, so their display axis is rounded to a multiple of 4 (a change of at
// most 2 pixels of the requested size). Fails for a stereo output of a mono
// source, or `right` of a mono source.
Status resolve_output_geometry(const RetargetSettings& settings, OutputGeometry* out);

struct RetargetStats {
  int64_t frames_in = 0, frames_out = 0;
  double solve_seconds = 0;   // producing the meshes
  double render_seconds = 0;  // rendering and packing
  int64_t uncovered_pixels = 0;
};

class Retargeter {
 public:
  Status open(const RetargetSettings& settings);
  const OutputGeometry& output_geometry() const { return geometry_; }
  // Frames between a commit_input() and the pull() that returns that frame.
  int latency_frames() const { return 0; }

  // The next free input slot, sized at the source's stored eye size; the
  // caller writes the eyes there (right is nullptr for mono). kAgain when the
  // ring is full: pull() first.
  Status input_slot(Image420** left, Image420** right);
  Status commit_input(int64_t pts);

  // The next retargeted frame, packed at output_geometry().packed. The
  // pointer stays valid until the next pull(). kAgain: feed more input;
  // kEof: flushed and drained.
  Status pull(const Image420** frame, int64_t* pts);
  // The meshes of the frame last pulled, per output eye.
  const WarpMesh& mesh(int output_eye) const { return meshes_[output_eye]; }

  // No more input: pull() drains what is held, then says kEof.
  void flush() { flushing_ = true; }
  // Forgets held frames (a seek); keeps every allocation.
  void reset();
  const RetargetStats& stats() const { return stats_; }

 private:
  struct Slot {
    Image420 eye[2];
    int64_t pts = 0;
  };
  RetargetSettings settings_;
  OutputGeometry geometry_;
  std::vector<Slot> ring_;
  int ring_head_ = 0, ring_count_ = 0;
  bool slot_open_ = false, flushing_ = false;
  WarpMesh meshes_[2];
  Image420 out_eye_[2];
  Image420 packed_;
  RetargetStats stats_;
};

}  // namespace sr
