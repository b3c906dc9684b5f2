#pragma once
// --export-warp: for every output frame and eye, the mesh that maps output to
// source. JSON Lines, written as the frames go (no document held in memory):
//   line 1, the header:
//     {"format":"stereoretarget-warp","version":1,"method":"linear",
//      "coordinates":"display pixels; pixel i spans [i,i+1)",
//      "source_eye":[W,H],"output_eye":[W',H'],"grid":[cols,rows],"eyes":2,
//      "vertex_order":"row-major, (cols+1)*(rows+1) vertices"}
//   then one line per output frame:
//     {"frame":n,"pts":p,"eyes":[{"eye":"left","source_eye":0,
//       "crop":[x,y,w,h],"source":[x0,y0,x1,y1,...],"output":[x0,y0,...]}, ...]}
// "source" holds each vertex on the source eye, "output" the same vertex in
// the warped frame; output pixel (u,v) shows warped point (crop x + u + 0.5,
// crop y + v + 0.5). The warp methods add, per eye, "significance":[w...]:
// cols*rows quads, row-major, the enhanced significance the warp protects
// (sr_frame_significance). See docs/WARP_FORMAT.md.
#include <cstdio>
#include <string>
#include <vector>

#include "platform/mesh.h"
#include "platform/status.h"
#include "runtime/stereoretarget.h"

namespace sr {

class WarpExporter {
 public:
  ~WarpExporter();
  // Writes to "<path>.partial"; close() renames it into place.
  Status open(const std::string& path, const std::string& method, Size source_eye, Size output_eye,
              int cols, int rows, int eyes);
  // `source_eye[i]` is the source eye (0 left, 1 right) of output eye i.
  // `meshes[i]` is output eye i's warp, as sr_frame_mesh gives it.
  // `significance[i]` (may be nullptr, or hold nullptr for an eye): cols*rows
  // values of sr_frame_significance, written as that eye's "significance".
  Status write_frame(int64_t frame, int64_t pts, const sr_mesh* meshes, const int* source_eye, int eyes,
                     const float* const* significance = nullptr);
  // A buffer of cols*rows floats per output eye (0 or 1), allocated at
  // open(), for the caller to fill with sr_frame_significance each frame.
  float* significance_buffer(int eye) { return significance_[eye].data(); }
  int quads() const { return static_cast<int>(significance_[0].size()); }
  Status close();
  bool is_open() const { return file_ != nullptr; }

 private:
  std::FILE* file_ = nullptr;
  std::string path_, partial_;
  std::vector<float> significance_[2];
};

}  // namespace sr
