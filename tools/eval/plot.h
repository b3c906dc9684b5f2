#pragma once
// PNG plots of the evaluation: drawn into an Image420 and written through
// sr::VideoWriter with a .png path.
#include <string>
#include <utility>
#include <vector>

#include "runtime/image.h"
#include "runtime/status.h"
#include "tools/eval/metrics.h"

namespace sr::eval {

// Draws a line of YUV colour into `img` (luma pixels; chroma at half size).
void draw_line(Image420* img, double x0, double y0, double x1, double y1, uint8_t y, uint8_t u, uint8_t v);

// Like the paper's Fig. 9, on a canvas of the output eye size: the source
// trajectories scaled to the output (W'/W, H'/H) in green, the mapped ones in
// magenta. Identical shapes mean the motion is kept.
Status write_trajectory_plot(const std::string& path, Size source_eye, Size output_eye,
                             const std::vector<Trajectory>& trajectories);

// The panels side by side on a grey canvas, 8 px apart, top aligned.
Status write_side_by_side(const std::string& path, const std::vector<std::pair<std::string, Image420>>& panels);

}  // namespace sr::eval
