#include "solver/synthetic_significance.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

namespace sr {

float synthetic_boundary_weight(double d) {
  if (!(d > 0)) return kHardBoundary;
  const double k = 60.0 / d;
  const double lambda = std::pow(2.7 + k, k);
  if (!(lambda < std::numeric_limits<float>::max())) return kHardBoundary;
  return static_cast<float>(lambda);
}

void make_synthetic_significance(const SyntheticScene& scene, int frame, int eye, GridSignificance* out) {
  const GridSpec& g = scene.grid;
  if (static_cast<int>(out->quad_object.size()) != g.quad_count() || static_cast<int>(out->left.size()) != g.rows + 1 ||
      static_cast<int>(out->top.size()) != g.cols + 1)
    out->allocate(g);
  out->degenerate = false;
  const double cw = static_cast<double>(g.source_width) / g.cols, ch = static_cast<double>(g.source_height) / g.rows;
  const double shift = eye == 1 ? -scene.disparity : 0.0;
  // Significant content: the w-weighted mean and covariance of the quads of
  // objects with w >= T_s = 0.5 (Eq. 7), its 2-sigma ellipse.
  double sw = 0, mx = 0, my = 0, sxx = 0, syy = 0, sxy = 0;
  std::vector<uint8_t> significant(static_cast<std::size_t>(g.quad_count()), 0);
  for (int r = 0; r < g.rows; ++r)
    for (int c = 0; c < g.cols; ++c) {
      const double x = (c + 0.5) * cw, y = (r + 0.5) * ch;
      const int q = r * g.cols + c;
      out->quad_object[q] = scene.background_id;
      out->quad_significance[q] = scene.background_w;
      for (const SyntheticObject& o : scene.objects) {
        const double ox = o.cx + o.vx * frame + shift, oy = o.cy + o.vy * frame;
        const double dx = (x - ox) / o.rx, dy = (y - oy) / o.ry;
        if (dx * dx + dy * dy <= 1) {
          out->quad_object[q] = o.id;
          out->quad_significance[q] = o.w;
          break;
        }
      }
      if (out->quad_significance[q] >= 0.5f) {
        significant[q] = 1;
        const double w = out->quad_significance[q];
        sw += w;
        mx += w * x;
        my += w * y;
      }
    }
  double a = 0, b = 0, d = 0;  // inverse covariance of the ellipse
  bool have_ellipse = sw > 0;
  if (have_ellipse) {
    mx /= sw;
    my /= sw;
    for (int q = 0; q < g.quad_count(); ++q)
      if (significant[q]) {
        const double w = out->quad_significance[q];
        const double x = (q % g.cols + 0.5) * cw - mx, y = (q / g.cols + 0.5) * ch - my;
        sxx += w * x * x;
        syy += w * y * y;
        sxy += w * x * y;
      }
    sxx = sxx / sw + cw * cw / 12;
    syy = syy / sw + ch * ch / 12;
    sxy /= sw;
    const double det = sxx * syy - sxy * sxy;
    a = syy / det / 4;  // 2 sigma
    b = -sxy / det / 4;
    d = sxx / det / 4;
  }
  const double to640 = 640.0 / g.source_width, to360 = 360.0 / g.source_height;
  auto weight_at = [&](double x, double y) -> float {
    if (!have_ellipse) return synthetic_boundary_weight(1e9);
    const double px = x - mx, py = y - my;
    if (scene.hard_inside_ellipse && a * px * px + 2 * b * px * py + d * py * py <= 1) return kHardBoundary;
    // Distance (640x360 pixels) to the ellipse outline (sampled) and to the
    // significant quads.
    double best = 1e300;
    const double l1 = 0.5 * (sxx + syy) + std::sqrt(0.25 * (sxx - syy) * (sxx - syy) + sxy * sxy);
    const double l2 = sxx + syy - l1;
    const double th = 0.5 * std::atan2(2 * sxy, sxx - syy);
    for (int k = 0; k < 128; ++k) {
      const double t = 2 * M_PI * k / 128;
      const double ex = 2 * std::sqrt(l1) * std::cos(t), ey = 2 * std::sqrt(std::max(l2, 0.0)) * std::sin(t);
      const double qx = mx + ex * std::cos(th) - ey * std::sin(th), qy = my + ex * std::sin(th) + ey * std::cos(th);
      best = std::min(best, std::hypot((x - qx) * to640, (y - qy) * to360));
    }
    for (int q = 0; q < g.quad_count(); ++q)
      if (significant[q]) {
        const double qx = (q % g.cols + 0.5) * cw, qy = (q / g.cols + 0.5) * ch;
        const double ddx = std::max(0.0, std::abs(x - qx) - cw / 2) * to640;
        const double ddy = std::max(0.0, std::abs(y - qy) - ch / 2) * to360;
        best = std::min(best, std::hypot(ddx, ddy));
      }
    return synthetic_boundary_weight(std::max(best, 1e-3));
  };
  for (int r = 0; r <= g.rows; ++r) {
    out->left[r] = weight_at(0, r * ch);
    out->right[r] = weight_at(g.source_width, r * ch);
  }
  for (int c = 0; c <= g.cols; ++c) {
    out->top[c] = weight_at(c * cw, 0);
    out->bottom[c] = weight_at(c * cw, g.source_height);
  }
}

SyntheticScene random_synthetic_scene(const GridSpec& grid, uint32_t seed, int n_objects) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0, 1);
  SyntheticScene s;
  s.grid = grid;
  const double w = grid.source_width, h = grid.source_height;
  for (int i = 0; i < n_objects; ++i) {
    SyntheticObject o;
    o.cx = w * (0.1 + 0.8 * u01(rng));
    o.cy = h * (0.15 + 0.7 * u01(rng));
    o.rx = w * (0.05 + 0.12 * u01(rng));
    o.ry = h * (0.08 + 0.2 * u01(rng));
    o.vx = w * 0.004 * (u01(rng) - 0.5);
    o.vy = h * 0.002 * (u01(rng) - 0.5);
    o.w = static_cast<float>(0.1 + 0.9 * u01(rng));
    o.id = i + 1;
    s.objects.push_back(o);
  }
  // The most significant objects cover the others.
  std::stable_sort(s.objects.begin(), s.objects.end(),
                   [](const SyntheticObject& a, const SyntheticObject& b) { return a.w > b.w; });
  s.background_w = 0.1f + 0.1f * static_cast<float>(u01(rng));
  return s;
}

}  // namespace sr
