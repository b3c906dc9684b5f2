#include "tools/eval/features.h"

#include <algorithm>
#include <cmath>

namespace sr::eval {

float Gray::sample(double x, double y) const {
  x = std::clamp(x, 0.0, static_cast<double>(width - 1));
  y = std::clamp(y, 0.0, static_cast<double>(height - 1));
  const int x0 = std::min(static_cast<int>(x), width - 2 < 0 ? 0 : width - 2);
  const int y0 = std::min(static_cast<int>(y), height - 2 < 0 ? 0 : height - 2);
  const int x1 = std::min(x0 + 1, width - 1), y1 = std::min(y0 + 1, height - 1);
  const double fx = x - x0, fy = y - y0;
  const double top = at(x0, y0) * (1 - fx) + at(x1, y0) * fx;
  const double bottom = at(x0, y1) * (1 - fx) + at(x1, y1) * fx;
  return static_cast<float>(top * (1 - fy) + bottom * fy);
}

namespace {

Gray half(const Gray& g) {
  Gray h;
  h.width = std::max(1, g.width / 2);
  h.height = std::max(1, g.height / 2);
  h.v.resize(static_cast<std::size_t>(h.width) * h.height);
  for (int y = 0; y < h.height; ++y)
    for (int x = 0; x < h.width; ++x) {
      const int x0 = std::min(2 * x, g.width - 1), x1 = std::min(2 * x + 1, g.width - 1);
      const int y0 = std::min(2 * y, g.height - 1), y1 = std::min(2 * y + 1, g.height - 1);
      h.v[static_cast<std::size_t>(y) * h.width + x] = (g.at(x0, y0) + g.at(x1, y0) + g.at(x0, y1) + g.at(x1, y1)) / 4;
    }
  return h;
}

void gradients(const Gray& g, std::vector<float>* gx, std::vector<float>* gy) {
  gx->assign(g.v.size(), 0);
  gy->assign(g.v.size(), 0);
  for (int y = 1; y + 1 < g.height; ++y)
    for (int x = 1; x + 1 < g.width; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * g.width + x;
      (*gx)[i] = (g.at(x + 1, y) - g.at(x - 1, y)) / 2;
      (*gy)[i] = (g.at(x, y + 1) - g.at(x, y - 1)) / 2;
    }
}

// One level of iterative Lucas-Kanade from `guess`; false if ill-conditioned.
bool lk_level(const Gray& a, const Gray& b, Point pa, Point* pb) {
  constexpr int kHalf = 7;
  double gxx = 0, gxy = 0, gyy = 0;
  std::vector<double> ix, iy, ia;
  ix.reserve(225), iy.reserve(225), ia.reserve(225);
  for (int dy = -kHalf; dy <= kHalf; ++dy)
    for (int dx = -kHalf; dx <= kHalf; ++dx) {
      const double x = pa.x + dx, y = pa.y + dy;
      const double gx = (a.sample(x + 1, y) - a.sample(x - 1, y)) / 2;
      const double gy = (a.sample(x, y + 1) - a.sample(x, y - 1)) / 2;
      ix.push_back(gx), iy.push_back(gy), ia.push_back(a.sample(x, y));
      gxx += gx * gx, gxy += gx * gy, gyy += gy * gy;
    }
  const double det = gxx * gyy - gxy * gxy;
  if (det < 1e-3 * 225) return false;
  for (int it = 0; it < 20; ++it) {
    double bx = 0, by = 0;
    std::size_t k = 0;
    for (int dy = -kHalf; dy <= kHalf; ++dy)
      for (int dx = -kHalf; dx <= kHalf; ++dx, ++k) {
        const double diff = b.sample(pb->x + dx, pb->y + dy) - ia[k];
        bx += diff * ix[k], by += diff * iy[k];
      }
    const double ux = -(gyy * bx - gxy * by) / det, uy = -(-gxy * bx + gxx * by) / det;
    pb->x += ux, pb->y += uy;
    if (ux * ux + uy * uy < 1e-4) break;
  }
  return true;
}

bool lk(const std::vector<Gray>& pa, const std::vector<Gray>& pb, Point p, Point* q) {
  const int levels = static_cast<int>(pa.size());
  const double top = std::ldexp(1.0, levels - 1);
  // Pixel-centre coordinates (centre of pixel i is i) at each level.
  Point guess{(p.x - 0.5) / top, (p.y - 0.5) / top};
  for (int l = levels - 1; l >= 0; --l) {
    const double s = std::ldexp(1.0, l);
    const Point pl{(p.x - 0.5) / s, (p.y - 0.5) / s};
    if (!lk_level(pa[l], pb[l], pl, &guess)) return false;
    if (l > 0) guess.x *= 2, guess.y *= 2;
  }
  *q = Point{guess.x + 0.5, guess.y + 0.5};
  return q->x >= 0 && q->y >= 0 && q->x <= pa[0].width && q->y <= pa[0].height;
}

std::vector<Gray> pyramid(const Gray& g) {
  std::vector<Gray> p{g};
  for (int l = 1; l < 3 && p.back().width >= 32 && p.back().height >= 32; ++l) p.push_back(half(p.back()));
  return p;
}

double sad(const Gray& l, const Gray& r, int xl, int yl, int xr, int yr) {
  constexpr int kHalf = 5;
  double s = 0;
  for (int dy = -kHalf; dy <= kHalf; ++dy)
    for (int dx = -kHalf; dx <= kHalf; ++dx) s += std::fabs(l.at(xl + dx, yl + dy) - r.at(xr + dx, yr + dy));
  return s;
}

// Best integer offset of block (x, y) of `a` in `b` over dx in [lo, hi],
// dy in [-2, 2]; returns false near borders. Sub-pixel x by a parabola.
bool best_offset(const Gray& a, const Gray& b, int x, int y, int lo, int hi, double* ox, int* oy) {
  constexpr int kHalf = 5, kDy = 2;
  if (x < kHalf || y < kHalf + kDy || x >= a.width - kHalf || y >= a.height - kHalf - kDy) return false;
  double best = 1e300;
  int bdx = 0, bdy = 0;
  for (int dy = -kDy; dy <= kDy; ++dy)
    for (int dx = lo; dx <= hi; ++dx) {
      const int xr = x + dx;
      if (xr < kHalf || xr >= b.width - kHalf) continue;
      const double s = sad(a, b, x, y, xr, y + dy);
      if (s < best) best = s, bdx = dx, bdy = dy;
    }
  if (best == 1e300) return false;
  double sub = 0;
  const int xr = x + bdx;
  if (xr - 1 >= kHalf && xr + 1 < b.width - kHalf) {
    const double sm = sad(a, b, x, y, xr - 1, y + bdy), sp = sad(a, b, x, y, xr + 1, y + bdy);
    const double den = sm - 2 * best + sp;
    if (den > 0) sub = std::clamp((sm - sp) / (2 * den), -0.5, 0.5);
  }
  *ox = bdx + sub;
  *oy = bdy;
  return true;
}

}  // namespace

std::vector<Point> detect_corners(const Gray& g, int max_count, double quality, double min_distance) {
  std::vector<float> gx, gy;
  gradients(g, &gx, &gy);
  std::vector<float> score(g.v.size(), 0);
  float best = 0;
  constexpr int kHalf = 3, kBorder = 12;
  for (int y = kBorder; y < g.height - kBorder; ++y)
    for (int x = kBorder; x < g.width - kBorder; ++x) {
      double a = 0, b = 0, c = 0;
      for (int dy = -kHalf; dy <= kHalf; ++dy)
        for (int dx = -kHalf; dx <= kHalf; ++dx) {
          const std::size_t i = static_cast<std::size_t>(y + dy) * g.width + x + dx;
          a += gx[i] * gx[i], b += gx[i] * gy[i], c += gy[i] * gy[i];
        }
      const float e = static_cast<float>((a + c) / 2 - std::sqrt((a - c) * (a - c) / 4 + b * b));
      score[static_cast<std::size_t>(y) * g.width + x] = e;
      best = std::max(best, e);
    }
  std::vector<std::pair<float, int>> cand;
  for (std::size_t i = 0; i < score.size(); ++i)
    if (score[i] > 0 && score[i] >= quality * best) cand.emplace_back(score[i], static_cast<int>(i));
  std::sort(cand.begin(), cand.end(), [](const auto& p, const auto& q) { return p.first > q.first || (p.first == q.first && p.second < q.second); });
  std::vector<Point> out;
  for (const auto& [s, i] : cand) {
    const Point p{i % g.width + 0.5, i / g.width + 0.5};
    bool far = true;
    for (const Point& q : out)
      if (std::hypot(p.x - q.x, p.y - q.y) < min_distance) {
        far = false;
        break;
      }
    if (far) out.push_back(p);
    if (static_cast<int>(out.size()) >= max_count) break;
  }
  return out;
}

void track_points(const Gray& a, const Gray& b, const std::vector<Point>& points, std::vector<Point>* out,
                  std::vector<bool>* ok) {
  const std::vector<Gray> pa = pyramid(a), pb = pyramid(b);
  out->assign(points.size(), Point{});
  ok->assign(points.size(), false);
  for (std::size_t i = 0; i < points.size(); ++i) {
    Point q, back;
    if (!lk(pa, pb, points[i], &q)) continue;
    if (!lk(pb, pa, q, &back)) continue;
    if (std::hypot(back.x - points[i].x, back.y - points[i].y) > 1.0) continue;
    (*out)[i] = q;
    (*ok)[i] = true;
  }
}

bool match_right(const Gray& left, const Gray& right, Point p, Point* q) {
  const int x = static_cast<int>(std::floor(p.x)), y = static_cast<int>(std::floor(p.y));
  const int lo = -left.width / 32, hi = left.width / 5;
  double dx = 0;
  int dy = 0;
  // Right x = left x - disparity: search offsets -hi..-lo.
  if (!best_offset(left, right, x, y, -hi, -lo, &dx, &dy)) return false;
  const int xr = x + static_cast<int>(std::lround(dx)), yr = y + dy;
  double bx = 0;
  int by = 0;
  if (!best_offset(right, left, xr, yr, lo, hi, &bx, &by)) return false;
  if (std::fabs(xr + bx - x) > 1.0 || yr + by != y) return false;
  *q = Point{p.x + dx, p.y + dy};
  return true;
}

std::vector<float> texture_saliency(const Gray& g) {
  std::vector<float> mag(g.v.size(), 0);
  for (int y = 1; y + 1 < g.height; ++y)
    for (int x = 1; x + 1 < g.width; ++x) {
      const double sx = (g.at(x + 1, y - 1) + 2 * g.at(x + 1, y) + g.at(x + 1, y + 1)) -
                        (g.at(x - 1, y - 1) + 2 * g.at(x - 1, y) + g.at(x - 1, y + 1));
      const double sy = (g.at(x - 1, y + 1) + 2 * g.at(x, y + 1) + g.at(x + 1, y + 1)) -
                        (g.at(x - 1, y - 1) + 2 * g.at(x, y - 1) + g.at(x + 1, y - 1));
      mag[static_cast<std::size_t>(y) * g.width + x] = static_cast<float>(std::hypot(sx, sy));
    }
  // 9x9 box filter through an integral image.
  const int w = g.width, h = g.height;
  std::vector<double> integral(static_cast<std::size_t>(w + 1) * (h + 1), 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      integral[static_cast<std::size_t>(y + 1) * (w + 1) + x + 1] = mag[static_cast<std::size_t>(y) * w + x] +
                                                                   integral[static_cast<std::size_t>(y) * (w + 1) + x + 1] +
                                                                   integral[static_cast<std::size_t>(y + 1) * (w + 1) + x] -
                                                                   integral[static_cast<std::size_t>(y) * (w + 1) + x];
  std::vector<float> box(mag.size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int x0 = std::max(0, x - 4), x1 = std::min(w, x + 5), y0 = std::max(0, y - 4), y1 = std::min(h, y + 5);
      const double s = integral[static_cast<std::size_t>(y1) * (w + 1) + x1] - integral[static_cast<std::size_t>(y0) * (w + 1) + x1] -
                       integral[static_cast<std::size_t>(y1) * (w + 1) + x0] + integral[static_cast<std::size_t>(y0) * (w + 1) + x0];
      box[static_cast<std::size_t>(y) * w + x] = static_cast<float>(s / ((x1 - x0) * (y1 - y0)));
    }
  std::vector<float> sorted = box;
  const std::size_t k = sorted.size() * 3 / 4;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(k), sorted.end());
  const float threshold = sorted[k];
  std::vector<float> out(box.size());
  for (std::size_t i = 0; i < box.size(); ++i) out[i] = box[i] >= threshold && box[i] > 0 ? 1.0f : 0.0f;
  return out;
}

}  // namespace sr::eval
