#include "tools/eval/plot.h"

#include <algorithm>
#include <cmath>

#include "io/video_writer.h"

namespace sr::eval {

namespace {

void put(Image420* img, int x, int y, uint8_t cy, uint8_t cu, uint8_t cv) {
  if (x < 0 || y < 0 || x >= img->width() || y >= img->height()) return;
  img->row(0, y)[x] = cy;
  img->row(1, y / 2)[x / 2] = cu;
  img->row(2, y / 2)[x / 2] = cv;
}

Status write_png(const std::string& path, const Image420& img) {
  WriterSettings ws;
  ws.path = path;
  ws.size = Size{img.width(), img.height()};
  VideoWriter w;
  SR_RETURN_IF_ERROR(w.open(ws));
  SR_RETURN_IF_ERROR(w.write_video(img, 0));
  return w.close();
}

int even(int v) { return (v + 1) / 2 * 2; }

}  // namespace

void draw_line(Image420* img, double x0, double y0, double x1, double y1, uint8_t cy, uint8_t cu, uint8_t cv) {
  const int steps = std::max(1, static_cast<int>(std::ceil(std::max(std::fabs(x1 - x0), std::fabs(y1 - y0)))));
  for (int i = 0; i <= steps; ++i) {
    const double t = static_cast<double>(i) / steps;
    put(img, static_cast<int>(std::floor(x0 + (x1 - x0) * t)), static_cast<int>(std::floor(y0 + (y1 - y0) * t)), cy, cu,
        cv);
  }
}

Status write_trajectory_plot(const std::string& path, Size source_eye, Size output_eye,
                             const std::vector<Trajectory>& trajectories) {
  Image420 img;
  img.allocate(even(output_eye.width), even(output_eye.height));
  img.fill(40);
  const double sx = static_cast<double>(output_eye.width) / source_eye.width;
  const double sy = static_cast<double>(output_eye.height) / source_eye.height;
  for (const Trajectory& t : trajectories)
    for (std::size_t i = 1; i < t.source.size(); ++i) {
      if (t.frames[i] != t.frames[i - 1] + 1) continue;
      draw_line(&img, t.source[i - 1].x * sx, t.source[i - 1].y * sy, t.source[i].x * sx, t.source[i].y * sy, 150, 60,
                60);
      draw_line(&img, t.mapped[i - 1].x, t.mapped[i - 1].y, t.mapped[i].x, t.mapped[i].y, 110, 200, 210);
    }
  return write_png(path, img);
}

Status write_side_by_side(const std::string& path, const std::vector<std::pair<std::string, Image420>>& panels) {
  if (panels.empty()) return Status::ok();
  int w = 0, h = 0;
  for (const auto& p : panels) {
    w += even(p.second.width()) + 8;
    h = std::max(h, even(p.second.height()));
  }
  Image420 img;
  img.allocate(even(w - 8), h);
  img.fill(64);
  int x = 0;
  for (const auto& p : panels) {
    Image420 panel;
    panel.allocate(even(p.second.width()), even(p.second.height()));
    copy_rect(p.second, ImageRect{0, 0, p.second.width(), p.second.height()}, panel);
    paste(panel, img, x, 0);
    x += panel.width() + 8;
  }
  return write_png(path, img);
}

}  // namespace sr::eval
