#include "tools/eval/plot.h"

#include <algorithm>
#include <cmath>
#include <iterator>

#include "io/video_writer.h"

namespace sr::eval {

namespace {

void put(Image420* img, int x, int y, uint8_t cy, uint8_t cu, uint8_t cv) {
  if (x < 0 || y < 0 || x >= img->width() || y >= img->height()) return;
  img->row(0, y)[x] = cy;
  img->row(1, y / 2)[x / 2] = cu;
  img->row(2, y / 2)[x / 2] = cv;
}

int even(int v) { return (v + 1) / 2 * 2; }

// The 5x7 font: 7 rows, top to bottom, bit 4 the leftmost column.
struct Glyph {
  char c;
  uint8_t rows[7];
};
constexpr Glyph kFont[] = {
    {'0', {0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E}}, {'1', {0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E}},
    {'2', {0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F}}, {'3', {0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E}},
    {'4', {0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02}}, {'5', {0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E}},
    {'6', {0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E}}, {'7', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08}},
    {'8', {0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E}}, {'9', {0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C}},
    {'A', {0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}}, {'B', {0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E}},
    {'C', {0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E}}, {'D', {0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C}},
    {'E', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F}}, {'F', {0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10}},
    {'G', {0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F}}, {'H', {0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11}},
    {'I', {0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E}}, {'J', {0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C}},
    {'K', {0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11}}, {'L', {0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F}},
    {'M', {0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11}}, {'N', {0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11}},
    {'O', {0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}}, {'P', {0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10}},
    {'Q', {0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D}}, {'R', {0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11}},
    {'S', {0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E}}, {'T', {0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04}},
    {'U', {0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E}}, {'V', {0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04}},
    {'W', {0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A}}, {'X', {0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11}},
    {'Y', {0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04}}, {'Z', {0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F}},
    {' ', {0, 0, 0, 0, 0, 0, 0}},                      {'.', {0, 0, 0, 0, 0, 0x0C, 0x0C}},
    {':', {0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0}},          {'-', {0, 0, 0, 0x1F, 0, 0, 0}},
    {'_', {0, 0, 0, 0, 0, 0, 0x1F}},                   {'/', {0, 0x01, 0x02, 0x04, 0x08, 0x10, 0}},
    {'(', {0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02}}, {')', {0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08}},
    {'%', {0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03}}, {'=', {0, 0, 0x1F, 0, 0x1F, 0, 0}},
    {',', {0, 0, 0, 0, 0x0C, 0x04, 0x08}},             {'+', {0, 0x04, 0x04, 0x1F, 0x04, 0x04, 0}},
};
constexpr uint8_t kUnknownGlyph[7] = {0x1F, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1F};

const uint8_t* glyph(char c) {
  if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  for (const Glyph& g : kFont)
    if (g.c == c) return g.rows;
  return kUnknownGlyph;
}

void fill_rect(Image420* img, int x0, int y0, int w, int h, uint8_t cy, uint8_t cu, uint8_t cv) {
  for (int y = y0; y < y0 + h; ++y)
    for (int x = x0; x < x0 + w; ++x) put(img, x, y, cy, cu, cv);
}

// Object outlines: colours that stand out on most footage, in YUV.
struct Colour {
  uint8_t y, u, v;
};
constexpr Colour kPalette[] = {{210, 16, 146}, {170, 166, 16}, {107, 202, 222},
                               {145, 54, 34},  {81, 90, 240},  {165, 42, 179}};
constexpr Colour kText{235, 128, 128}, kSubtext{190, 128, 128}, kCanvas{24, 128, 128}, kTagBack{16, 128, 128};

// A line `width` px thick, so it stays visible once the sheet is scaled
// down to a screen.
void draw_thick_line(Image420* img, Point a, Point b, int width, Colour c) {
  for (int dy = 0; dy < width; ++dy)
    for (int dx = 0; dx < width; ++dx) draw_line(img, a.x + dx, a.y + dy, b.x + dx, b.y + dy, c.y, c.u, c.v);
}

}  // namespace

Status write_png(const std::string& path, const Image420& img) {
  WriterSettings ws;
  ws.path = path;
  ws.size = Size{img.width(), img.height()};
  VideoWriter w;
  SR_RETURN_IF_ERROR(w.open(ws));
  SR_RETURN_IF_ERROR(w.write_video(img, 0));
  return w.close();
}

void draw_text(Image420* img, int x, int y, const std::string& text, int scale, uint8_t cy, uint8_t cu, uint8_t cv) {
  for (std::size_t i = 0; i < text.size(); ++i) {
    const uint8_t* rows = glyph(text[i]);
    const int gx = x + static_cast<int>(i) * 6 * scale;
    for (int r = 0; r < 7; ++r)
      for (int c = 0; c < 5; ++c)
        if (rows[r] & (0x10 >> c)) fill_rect(img, gx + c * scale, y + r * scale, scale, scale, cy, cu, cv);
  }
}

int text_width(const std::string& text, int scale) {
  return text.empty() ? 0 : (static_cast<int>(text.size()) * 6 - 1) * scale;
}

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

Status write_contact_sheet(const std::string& path, const std::string& title, const std::vector<SheetPanel>& panels) {
  if (panels.empty()) return Status::ok();
  int cell_w = 0, cell_h = 0;
  for (const SheetPanel& p : panels) {
    cell_w = std::max(cell_w, even(p.image.width()));
    cell_h = std::max(cell_h, even(p.image.height()));
  }
  // Text and lines grow with the panels: a sheet of 1280 px panels is seen
  // scaled down by more than one of 480 px panels.
  const int ui = std::clamp(cell_w / 320, 2, 4), line = 7 * ui;
  const int kMargin = 8, kLabel = even(2 * line + 3 * ui + 2), kTitle = even(line + 2 * kMargin);
  const int n = static_cast<int>(panels.size());
  const int cols = std::min(4, n), rows = (n + cols - 1) / cols;
  Image420 sheet;
  sheet.allocate(kMargin + cols * (cell_w + kMargin), kTitle + rows * (kLabel + cell_h + kMargin));
  sheet.fill(kCanvas.y, kCanvas.u, kCanvas.v);
  const int title_scale = text_width(title, ui) <= sheet.width() - 2 * kMargin ? ui : 1;
  draw_text(&sheet, kMargin, kMargin, title, title_scale, kText.y, kText.u, kText.v);
  for (int i = 0; i < n; ++i) {
    const SheetPanel& p = panels[static_cast<std::size_t>(i)];
    const int x = kMargin + (i % cols) * (cell_w + kMargin), y = kTitle + (i / cols) * (kLabel + cell_h + kMargin);
    const int s1 = text_width(p.title, ui) <= cell_w ? ui : 1, s2 = text_width(p.subtitle, ui) <= cell_w ? ui : 1;
    draw_text(&sheet, x, y, p.title, s1, kText.y, kText.u, kText.v);
    draw_text(&sheet, x, y + line + ui, p.subtitle, s2, kSubtext.y, kSubtext.u, kSubtext.v);
    Image420 panel;
    panel.allocate(even(p.image.width()), even(p.image.height()));
    copy_rect(p.image, ImageRect{0, 0, p.image.width(), p.image.height()}, panel);
    for (const SheetPolyline& l : p.lines) {
      const Colour c = kPalette[static_cast<std::size_t>(l.colour) % std::size(kPalette)];
      for (std::size_t k = 1; k < l.points.size(); ++k)
        if (l.points[k - 1] && l.points[k]) draw_thick_line(&panel, *l.points[k - 1], *l.points[k], ui / 2 + 1, c);
    }
    // Tags after every outline, so no line crosses them: above the first
    // point in the picture (the box's top-left corner, as a rule), so the
    // tag hides nothing of the object, or inside when there is no room.
    for (const SheetPolyline& l : p.lines) {
      if (l.tag.empty()) continue;
      const Colour c = kPalette[static_cast<std::size_t>(l.colour) % std::size(kPalette)];
      for (const std::optional<Point>& q : l.points) {
        if (!q || q->x < 0 || q->y < 0 || q->x >= panel.width() || q->y >= panel.height()) continue;
        const int tx = static_cast<int>(q->x) + 1;
        const int above = static_cast<int>(q->y) - line - 2;
        const int ty = above >= 1 ? above : static_cast<int>(q->y) + ui + 2;
        fill_rect(&panel, tx - 1, ty - 1, text_width(l.tag, ui) + 2, line + 2, kTagBack.y, kTagBack.u, kTagBack.v);
        draw_text(&panel, tx, ty, l.tag, ui, c.y, c.u, c.v);
        break;
      }
    }
    paste(panel, sheet, x, y + kLabel);
  }
  return write_png(path, sheet);
}

}  // namespace sr::eval
