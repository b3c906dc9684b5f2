#pragma once
// PNG plots of the evaluation: drawn into an Image420 and written through
// sr::VideoWriter with a .png path.
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "platform/image.h"
#include "platform/status.h"
#include "tools/eval/metrics.h"

namespace sr::eval {

// Writes `img` as a PNG (its size rounded up to even).
Status write_png(const std::string& path, const Image420& img);

// Draws a line of YUV colour into `img` (luma pixels; chroma at half size).
void draw_line(Image420* img, double x0, double y0, double x1, double y1, uint8_t y, uint8_t u, uint8_t v);

// Text in a built-in 5x7 font, `scale` image pixels per font pixel, the top
// left corner at (x, y): digits, letters (lower case drawn as upper case),
// space and . : - _ / ( ) % = , + x; anything else is drawn as a box.
// A character advances 6 * scale pixels, a line is 7 * scale high.
void draw_text(Image420* img, int x, int y, const std::string& text, int scale, uint8_t cy, uint8_t cu, uint8_t cv);
int text_width(const std::string& text, int scale);

// One panel of a contact sheet: a picture with polylines drawn over it (a
// nullopt point breaks the line) and two lines of label above it.
struct SheetPolyline {
  std::vector<std::optional<Point>> points;
  int colour = 0;          // index into the sheet's palette (cycled)
  std::string tag;         // drawn next to the polyline's first point, e.g. the object id
};
struct SheetPanel {
  std::string title, subtitle;
  Image420 image;
  std::vector<SheetPolyline> lines;
};
// A grid of the panels (up to 4 a row, each in a cell of the largest panel's
// size, labels above) under a title line, on a dark canvas.
Status write_contact_sheet(const std::string& path, const std::string& title, const std::vector<SheetPanel>& panels);

// Like the paper's Fig. 9, on a canvas of the output eye size: the source
// trajectories scaled to the output (W'/W, H'/H) in green, the mapped ones in
// magenta. Identical shapes mean the motion is kept.
Status write_trajectory_plot(const std::string& path, Size source_eye, Size output_eye,
                             const std::vector<Trajectory>& trajectories);

// The panels side by side on a grey canvas, 8 px apart, top aligned.
Status write_side_by_side(const std::string& path, const std::vector<std::pair<std::string, Image420>>& panels);

}  // namespace sr::eval
