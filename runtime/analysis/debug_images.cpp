// Debug pictures of the significance stage (--debug-dir): what people judge
// this stage by. Drawn in RGB at twice the analysis resolution, converted to
// 4:2:0 and written as PNG by the project's VideoWriter. Debug only: this
// file allocates freely.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "io/video_writer.h"
#include "runtime/analysis/analyzer_impl.h"

namespace sr {

namespace {

constexpr int kZoom = 2;

struct Rgb {
  uint8_t r = 0, g = 0, b = 0;
};

struct Canvas {
  int w = 0, h = 0;
  std::vector<Rgb> px;
  Canvas(int width, int height) : w(width), h(height), px(static_cast<std::size_t>(width) * height) {}
  Rgb& at(int x, int y) { return px[static_cast<std::size_t>(y) * w + x]; }
  void put(int x, int y, Rgb c) {
    if (x >= 0 && y >= 0 && x < w && y < h) at(x, y) = c;
  }
  void blend(int x, int y, Rgb c, float a) {
    if (x < 0 || y < 0 || x >= w || y >= h) return;
    Rgb& d = at(x, y);
    d.r = static_cast<uint8_t>(std::lround(d.r + (c.r - d.r) * a));
    d.g = static_cast<uint8_t>(std::lround(d.g + (c.g - d.g) * a));
    d.b = static_cast<uint8_t>(std::lround(d.b + (c.b - d.b) * a));
  }
  void disc(double cx, double cy, double r, Rgb c) {
    for (int y = static_cast<int>(std::floor(cy - r)); y <= static_cast<int>(std::ceil(cy + r)); ++y)
      for (int x = static_cast<int>(std::floor(cx - r)); x <= static_cast<int>(std::ceil(cx + r)); ++x)
        if ((x + 0.5 - cx) * (x + 0.5 - cx) + (y + 0.5 - cy) * (y + 0.5 - cy) <= r * r) put(x, y, c);
  }
  void line(double x0, double y0, double x1, double y1, double width, Rgb c) {
    const double len = std::hypot(x1 - x0, y1 - y0);
    const int steps = std::max(1, static_cast<int>(std::ceil(len * 2)));
    for (int k = 0; k <= steps; ++k) {
      const double t = static_cast<double>(k) / steps;
      disc(x0 + (x1 - x0) * t, y0 + (y1 - y0) * t, width / 2, c);
    }
  }
};

uint8_t u8(double v) { return static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L)); }

// YUV (limited range, BT.601) to RGB.
Rgb yuv_to_rgb(int y, int u, int v) {
  const double c = (y - 16) * 1.164383, d = u - 128, e = v - 128;
  return Rgb{u8(c + 1.596027 * e), u8(c - 0.391762 * d - 0.812968 * e), u8(c + 2.017232 * d)};
}

// Blue -> cyan -> green -> yellow -> red, as the paper's Fig. 3.
Rgb jet(float t) {
  t = std::clamp(t, 0.0f, 1.0f);
  const double r = std::clamp(1.5 - std::fabs(4.0 * t - 3.0), 0.0, 1.0);
  const double g = std::clamp(1.5 - std::fabs(4.0 * t - 2.0), 0.0, 1.0);
  const double b = std::clamp(1.5 - std::fabs(4.0 * t - 1.0), 0.0, 1.0);
  return Rgb{u8(255 * r), u8(255 * g), u8(255 * b)};
}

// A colour per object id, the same in both eyes and every frame: hue from a
// hash of the id, saturated and bright enough to tell neighbours apart.
Rgb id_colour(int32_t id) {
  uint32_t h = static_cast<uint32_t>(id) * 2654435761u;
  h ^= h >> 15;
  h *= 2246822519u;
  h ^= h >> 13;
  const double hue = (h % 360u), sat = 0.45 + 0.5 * ((h >> 9) % 100u) / 100.0, val = 0.55 + 0.45 * ((h >> 17) % 100u) / 100.0;
  const double c = val * sat, x = c * (1 - std::fabs(std::fmod(hue / 60.0, 2.0) - 1)), m = val - c;
  double r = 0, g = 0, b = 0;
  const int sector = static_cast<int>(hue / 60.0);
  switch (sector) {
    case 0: r = c, g = x; break;
    case 1: r = x, g = c; break;
    case 2: g = c, b = x; break;
    case 3: g = x, b = c; break;
    case 4: r = x, b = c; break;
    default: r = c, b = x; break;
  }
  return Rgb{u8(255 * (r + m)), u8(255 * (g + m)), u8(255 * (b + m))};
}

Status write_png(const Canvas& c, const std::string& path) {
  Image420 img;
  img.allocate(c.w, c.h);
  for (int y = 0; y < c.h; ++y)
    for (int x = 0; x < c.w; ++x) {
      const Rgb& p = c.px[static_cast<std::size_t>(y) * c.w + x];
      img.row(0, y)[x] = u8(16 + (65.481 * p.r + 128.553 * p.g + 24.966 * p.b) / 255.0);
    }
  for (int y = 0; y < img.plane_height(1); ++y)
    for (int x = 0; x < img.plane_width(1); ++x) {
      double r = 0, g = 0, b = 0;
      int k = 0;
      for (int dy = 0; dy < 2; ++dy)
        for (int dx = 0; dx < 2; ++dx) {
          const int xx = std::min(c.w - 1, 2 * x + dx), yy = std::min(c.h - 1, 2 * y + dy);
          const Rgb& p = c.px[static_cast<std::size_t>(yy) * c.w + xx];
          r += p.r, g += p.g, b += p.b, ++k;
        }
      r /= k, g /= k, b /= k;
      img.row(1, y)[x] = u8(128 + (-37.797 * r - 74.203 * g + 112.0 * b) / 255.0);
      img.row(2, y)[x] = u8(128 + (112.0 * r - 93.786 * g - 18.214 * b) / 255.0);
    }
  VideoWriter writer;
  WriterSettings ws;
  ws.path = path;
  ws.size = Size{c.w, c.h};
  SR_RETURN_IF_ERROR(writer.open(ws));
  SR_RETURN_IF_ERROR(writer.write_video(img, 0));
  return writer.close();
}

}  // namespace

Status SignificanceAnalyzer::write_debug_images(const std::string& dir, int64_t frame_index) const {
  const Impl& m = *impl_;
  if (!m.opened || m.last_frame < 0) return invalid_argument("analysis: no analysed frame to draw");
  const int W = m.aw * kZoom, H = m.ah * kZoom;
  char prefix[64];
  std::snprintf(prefix, sizeof(prefix), "%06lld", static_cast<long long>(frame_index));
  static const char* kEyeName[2] = {"left", "right"};
  for (int e = 0; e < m.eyes; ++e) {
    const Impl::Eye& E = m.eye[e];
    const std::string base = dir + "/" + prefix + "_" + kEyeName[e] + "_";
    auto src = [&](int x, int y) { return (y / kZoom) * m.aw + (x / kZoom); };
    auto frame_rgb = [&](int x, int y) {
      const int i = src(x, y);
      return yuv_to_rgb(E.y.px[i], E.u.px[i], E.v.px[i]);
    };

    // 1. Pixel saliency, grey levels.
    Canvas sal(W, H);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const uint8_t v = u8(255.0 * E.saliency.px[src(x, y)]);
        sal.at(x, y) = Rgb{v, v, v};
      }
    SR_RETURN_IF_ERROR(write_png(sal, base + "saliency.png"));
    // 1b. Each cue alone, grey levels (analysis size): colour contrast, depth
    // contrast and motion (upscaled from the coarse level; black where the
    // cue is absent: mono, or a scene's first frame) and people (the left
    // eye's faces and bodies, used for both eyes; black without cascades).
    const struct {
      const analysis::PlaneF* plane;
      const char* name;
    } cues[] = {{&E.colour, "cue_colour.png"},
                {&E.cue_a, "cue_depth.png"},
                {&E.cue_b, "cue_motion.png"},
                {&m.people_map, "cue_people.png"}};
    for (const auto& cue : cues) {
      Canvas img(W, H);
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) {
          const uint8_t v = u8(255.0 * cue.plane->px[src(x, y)]);
          img.at(x, y) = Rgb{v, v, v};
        }
      SR_RETURN_IF_ERROR(write_png(img, base + cue.name));
    }

    // 2. Volumetric objects: one colour per id, dark borders between them.
    Canvas seg(W, H);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const int i = src(x, y);
        const int32_t id = E.ids[i];
        const bool border = (x % kZoom == 0 && x > 0 && E.ids[src(x - 1, y)] != id) ||
                            (y % kZoom == 0 && y > 0 && E.ids[src(x, y - 1)] != id);
        Rgb c = id_colour(id);
        if (border) c = Rgb{static_cast<uint8_t>(c.r / 3), static_cast<uint8_t>(c.g / 3), static_cast<uint8_t>(c.b / 3)};
        seg.at(x, y) = c;
      }
    SR_RETURN_IF_ERROR(write_png(seg, base + "segments.png"));

    // 3. Enhanced significance (Eq. 1), blue (0.1) to red (1), Fig. 3.
    Canvas sig(W, H);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) sig.at(x, y) = jet((E.significance.px[src(x, y)] - 0.1f) / 0.9f);
    SR_RETURN_IF_ERROR(write_png(sig, base + "significance.png"));

    // 4. Overlay, as Fig. 4 / 5: the frame, dimmed outside the significant
    // objects, whose outlines are drawn in black and white; the Eq. 7
    // ellipse in yellow with its axes; boundary weights as bars along the
    // frame edges (length ~ log lambda, red = hard), marked content in cyan.
    Canvas ov(W, H);
    const float ts = static_cast<float>(m.s.significant_threshold);
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        Rgb c = frame_rgb(x, y);
        const bool significant = E.significance.px[src(x, y)] > ts;
        if (!significant) c = Rgb{static_cast<uint8_t>(c.r * 0.45), static_cast<uint8_t>(c.g * 0.45),
                                  static_cast<uint8_t>(c.b * 0.45)};
        ov.at(x, y) = c;
      }
    for (int y = 1; y < H - 1; ++y)
      for (int x = 1; x < W - 1; ++x) {
        const bool in = E.significance.px[src(x, y)] > ts;
        const bool edge = in && (E.significance.px[src(x - 1, y)] <= ts || E.significance.px[src(x + 1, y)] <= ts ||
                                 E.significance.px[src(x, y - 1)] <= ts || E.significance.px[src(x, y + 1)] <= ts);
        if (edge) ov.at(x, y) = Rgb{0, 0, 0};
      }
    if (m.any_protect)
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x)
          if (m.protect_mask[src(x, y)]) ov.blend(x, y, Rgb{0, 255, 255}, 0.25f);
    const double zx = kZoom / m.ax_to_display, zy = kZoom / m.ay_to_display;  // display -> canvas
    const Ellipse& el = E.ellipse;
    if (el.valid) {
      const double ca = std::cos(el.angle), sa = std::sin(el.angle);
      double px = 0, py = 0;
      for (int k = 0; k <= 360; ++k) {
        const double t = k * 3.14159265358979323846 / 180.0;
        const double u = el.major * std::cos(t), v = el.minor * std::sin(t);
        const double x = (el.cx + u * ca - v * sa) * zx, y = (el.cy + u * sa + v * ca) * zy;
        if (k > 0) ov.line(px, py, x, y, 2.0, Rgb{255, 220, 0});
        px = x, py = y;
      }
      ov.line((el.cx - el.major * ca) * zx, (el.cy - el.major * sa) * zy, (el.cx + el.major * ca) * zx,
              (el.cy + el.major * sa) * zy, 1.0, Rgb{255, 220, 0});
      ov.line((el.cx + el.minor * sa) * zx, (el.cy - el.minor * ca) * zy, (el.cx - el.minor * sa) * zx,
              (el.cy + el.minor * ca) * zy, 1.0, Rgb{255, 220, 0});
      ov.disc(el.cx * zx, el.cy * zy, 3.0, Rgb{255, 220, 0});
    }
    // Boundary weights: a bar per vertex pointing inward, length from
    // log10(lambda) (lambda = 1: none; 1e4 or more: full), colour from green
    // (soft, may float) to red (hard).
    const GridSignificance& g = m.last_grid[e];
    const GridSpec& grid = m.s.grid;
    const double full = std::min(W, H) * 0.12;
    auto bar = [&](double x, double y, double dx, double dy, float lambda) {
      const bool hard = std::isinf(lambda);
      const double level = hard ? 1.0 : std::clamp(std::log10(std::max(1.0f, lambda)) / 4.0, 0.0, 1.0);
      const Rgb c = hard ? Rgb{255, 0, 0} : jet(static_cast<float>(0.35 + 0.6 * level));
      const double len = 3 + full * level;
      ov.line(x, y, x + dx * len, y + dy * len, 3.0, c);
      ov.disc(x, y, 3.0, Rgb{255, 255, 255});
    };
    for (int r = 0; r <= grid.rows; ++r) {
      const double y = static_cast<double>(H) * r / grid.rows;
      if (m.shrink_width) {
        bar(1, y, 1, 0, g.left[r]);
        bar(W - 2, y, -1, 0, g.right[r]);
      }
    }
    for (int c = 0; c <= grid.cols; ++c) {
      const double x = static_cast<double>(W) * c / grid.cols;
      if (m.shrink_height) {
        bar(x, 1, 0, 1, g.top[c]);
        bar(x, H - 2, 0, -1, g.bottom[c]);
      }
    }
    if (g.degenerate)
      for (int y = 0; y < 6; ++y)
        for (int x = 0; x < W; ++x) ov.put(x, y, Rgb{255, 0, 255});
    SR_RETURN_IF_ERROR(write_png(ov, base + "overlay.png"));
  }
  return Status::ok();
}

}  // namespace sr
