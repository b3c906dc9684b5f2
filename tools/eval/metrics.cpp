#include "tools/eval/metrics.h"

#include <algorithm>
#include <cmath>
#include <fstream>

#include <nlohmann/json.hpp>

namespace sr::eval {

namespace {

// Vertices of triangle t (see locate_triangle).
void triangle_vertices(const WarpMesh& m, int t, int v[3]) {
  const int cell = t / 2, c = cell % m.cols, r = cell / m.cols;
  if (t % 2 == 0) {
    v[0] = m.vertex_index(c, r), v[1] = m.vertex_index(c, r + 1), v[2] = m.vertex_index(c + 1, r + 1);
  } else {
    v[0] = m.vertex_index(c, r), v[1] = m.vertex_index(c + 1, r + 1), v[2] = m.vertex_index(c + 1, r);
  }
}

// Barycentric weights of p in the source triangle; true when inside (with a
// tolerance of 1e-9 of the triangle, so shared edges belong to both).
bool barycentric(const WarpMesh& m, int t, Point p, double w[3]) {
  int v[3];
  triangle_vertices(m, t, v);
  const double x0 = m.source[v[0]].x, y0 = m.source[v[0]].y;
  const double x1 = m.source[v[1]].x, y1 = m.source[v[1]].y;
  const double x2 = m.source[v[2]].x, y2 = m.source[v[2]].y;
  const double det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
  if (det == 0) return false;
  w[1] = ((p.x - x0) * (y2 - y0) - (x2 - x0) * (p.y - y0)) / det;
  w[2] = ((x1 - x0) * (p.y - y0) - (p.x - x0) * (y1 - y0)) / det;
  w[0] = 1 - w[1] - w[2];
  constexpr double kEps = -1e-9;
  return w[0] >= kEps && w[1] >= kEps && w[2] >= kEps;
}

double mean_abs_second_difference(const std::vector<Trajectory>& ts, bool mapped, double sx, double sy,
                                  int64_t* count) {
  double sum = 0;
  *count = 0;
  for (const Trajectory& t : ts) {
    const std::vector<Point>& p = mapped ? t.mapped : t.source;
    for (std::size_t i = 1; i + 1 < p.size(); ++i) {
      if (t.frames[i] - t.frames[i - 1] != 1 || t.frames[i + 1] - t.frames[i] != 1) continue;
      const double ax = p[i + 1].x - 2 * p[i].x + p[i - 1].x;
      const double ay = p[i + 1].y - 2 * p[i].y + p[i - 1].y;
      if (mapped) {
        sum += std::hypot(ax, ay);
      } else if (t.jacobian.size() == p.size()) {
        const std::array<double, 4>& j = t.jacobian[i];
        sum += std::hypot(j[0] * ax + j[1] * ay, j[2] * ax + j[3] * ay);
      } else {
        sum += std::hypot(ax * sx, ay * sy);
      }
      ++*count;
    }
  }
  return *count ? sum / static_cast<double>(*count) : 0;
}

}  // namespace

int locate_triangle(const WarpMesh& m, Point p) {
  if (m.cols <= 0 || m.rows <= 0) return -1;
  // Fast path: the methods write a regular source grid, so the first row and
  // column give the cell; look there and in its neighbours, then everywhere.
  auto column_of = [&](double x) {
    int lo = 0, hi = m.cols;
    while (hi - lo > 1) {
      const int mid = (lo + hi) / 2;
      (m.source[m.vertex_index(mid, 0)].x <= x ? lo : hi) = mid;
    }
    return lo;
  };
  auto row_of = [&](double y) {
    int lo = 0, hi = m.rows;
    while (hi - lo > 1) {
      const int mid = (lo + hi) / 2;
      (m.source[m.vertex_index(0, mid)].y <= y ? lo : hi) = mid;
    }
    return lo;
  };
  const int c0 = column_of(p.x), r0 = row_of(p.y);
  double w[3];
  for (int dr = 0; dr <= 2; ++dr)
    for (int dc = 0; dc <= 2; ++dc) {
      const int r = r0 + (dr == 2 ? -1 : dr), c = c0 + (dc == 2 ? -1 : dc);
      if (r < 0 || c < 0 || r >= m.rows || c >= m.cols) continue;
      for (int k = 0; k < 2; ++k)
        if (barycentric(m, 2 * (r * m.cols + c) + k, p, w)) return 2 * (r * m.cols + c) + k;
    }
  for (int t = 0; t < 2 * m.cols * m.rows; ++t)
    if (barycentric(m, t, p, w)) return t;
  return -1;
}

std::optional<Point> map_to_output(const WarpMesh& m, Point p) {
  const int t = locate_triangle(m, p);
  if (t < 0) return std::nullopt;
  double w[3];
  barycentric(m, t, p, w);
  int v[3];
  triangle_vertices(m, t, v);
  Point q;
  for (int k = 0; k < 3; ++k) {
    q.x += w[k] * m.output[v[k]].x;
    q.y += w[k] * m.output[v[k]].y;
  }
  q.x -= m.crop.x;
  q.y -= m.crop.y;
  return q;
}

void triangle_jacobian(const WarpMesh& m, int t, double jac[4]) {
  int v[3];
  triangle_vertices(m, t, v);
  // [du1 du2; dv1 dv2] = J [dx1 dx2; dy1 dy2]  ->  J = U X^-1.
  const double dx1 = m.source[v[1]].x - m.source[v[0]].x, dy1 = m.source[v[1]].y - m.source[v[0]].y;
  const double dx2 = m.source[v[2]].x - m.source[v[0]].x, dy2 = m.source[v[2]].y - m.source[v[0]].y;
  const double du1 = m.output[v[1]].x - m.output[v[0]].x, dv1 = m.output[v[1]].y - m.output[v[0]].y;
  const double du2 = m.output[v[2]].x - m.output[v[0]].x, dv2 = m.output[v[2]].y - m.output[v[0]].y;
  const double det = dx1 * dy2 - dx2 * dy1;
  if (det == 0) {
    jac[0] = jac[1] = jac[2] = jac[3] = 0;
    return;
  }
  // X^-1 = [dy2 -dx2; -dy1 dx1] / det
  jac[0] = (du1 * dy2 - du2 * dy1) / det;
  jac[1] = (-du1 * dx2 + du2 * dx1) / det;
  jac[2] = (dv1 * dy2 - dv2 * dy1) / det;
  jac[3] = (-dv1 * dx2 + dv2 * dx1) / det;
}

double similarity_departure(const double j[4]) {
  // Singular values of [a b; c d]: with E = (a+d)/2, F = (a-d)/2, G = (c+b)/2,
  // H = (c-b)/2, s_max = Q + R and s_min = |Q - R|, Q = hypot(E, H), R = hypot(F, G).
  const double e = (j[0] + j[3]) / 2, f = (j[0] - j[3]) / 2, g = (j[2] + j[1]) / 2, h = (j[2] - j[1]) / 2;
  const double q = std::hypot(e, h), r = std::hypot(f, g);
  const double smax = q + r, smin = std::fabs(q - r);
  if (smax <= 0) return 1;
  return 1 - smin / smax;
}

std::optional<double> correlation(const std::vector<double>& a, const std::vector<double>& b) {
  const std::size_t n = std::min(a.size(), b.size());
  if (n < 2) return std::nullopt;
  double ma = 0, mb = 0;
  for (std::size_t i = 0; i < n; ++i) ma += a[i], mb += b[i];
  ma /= static_cast<double>(n);
  mb /= static_cast<double>(n);
  double cab = 0, caa = 0, cbb = 0;
  for (std::size_t i = 0; i < n; ++i) {
    cab += (a[i] - ma) * (b[i] - mb);
    caa += (a[i] - ma) * (a[i] - ma);
    cbb += (b[i] - mb) * (b[i] - mb);
  }
  // Relative guard: a sample whose spread is rounding noise has no variance.
  if (caa <= 1e-18 * n || cbb <= 1e-18 * n) return std::nullopt;
  return cab / std::sqrt(caa * cbb);
}

std::optional<double> ccef_t(const std::vector<Trajectory>& ts) {
  std::vector<double> before, after;
  for (const Trajectory& t : ts) {
    const std::size_t n = t.source.size();
    if (n < 2) continue;
    Point ms, mm;
    for (std::size_t i = 0; i < n; ++i) {
      ms.x += t.source[i].x, ms.y += t.source[i].y;
      mm.x += t.mapped[i].x, mm.y += t.mapped[i].y;
    }
    ms.x /= static_cast<double>(n), ms.y /= static_cast<double>(n);
    mm.x /= static_cast<double>(n), mm.y /= static_cast<double>(n);
    for (std::size_t i = 0; i < n; ++i) {
      before.push_back(t.source[i].x - ms.x);
      before.push_back(t.source[i].y - ms.y);
      after.push_back(t.mapped[i].x - mm.x);
      after.push_back(t.mapped[i].y - mm.y);
    }
  }
  return correlation(before, after);
}

std::optional<double> jitter(const std::vector<Trajectory>& ts, double sx, double sy) {
  int64_t n_mapped = 0, n_source = 0;
  const double mapped = mean_abs_second_difference(ts, true, 1, 1, &n_mapped);
  const double source = mean_abs_second_difference(ts, false, sx, sy, &n_source);
  if (n_mapped == 0) return std::nullopt;
  return mapped - source;
}

std::optional<double> ccef_d(const std::vector<Correspondence>& cs) {
  std::vector<double> before, after;
  before.reserve(cs.size());
  after.reserve(cs.size());
  for (const Correspondence& c : cs) {
    before.push_back(c.left.x - c.right.x);
    after.push_back(c.left_out.x - c.right_out.x);
  }
  return correlation(before, after);
}

VerticalDisparity vertical_disparity(const std::vector<Correspondence>& cs, double scale_y) {
  VerticalDisparity v;
  for (const Correspondence& c : cs) {
    const double s = c.local_scale_y >= 0 ? c.local_scale_y : scale_y;
    const double d = std::fabs((c.left_out.y - c.right_out.y) - (c.left.y - c.right.y) * s);
    v.max = std::max(v.max, d);
    v.mean += d;
  }
  if (!cs.empty()) v.mean /= static_cast<double>(cs.size());
  return v;
}

std::optional<double> SalientAccumulator::shape_distortion() const {
  if (weight <= 0) return std::nullopt;
  return distortion_sum / weight;
}
std::optional<double> SalientAccumulator::salient_kept() const {
  if (weight <= 0) return std::nullopt;
  return kept / weight;
}

void accumulate_salient(const WarpMesh& m, Size size, const std::vector<float>& weights, SalientAccumulator* acc) {
  std::vector<double> departure(static_cast<std::size_t>(2 * m.cols * m.rows), -1);
  const double ow = m.crop.width, oh = m.crop.height;
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) {
      const float wgt = weights[static_cast<std::size_t>(y) * size.width + x];
      if (wgt <= 0) continue;
      const Point p{x + 0.5, y + 0.5};
      const int t = locate_triangle(m, p);
      if (t < 0) continue;
      double& d = departure[static_cast<std::size_t>(t)];
      if (d < 0) {
        double j[4];
        triangle_jacobian(m, t, j);
        d = similarity_departure(j);
      }
      acc->weight += wgt;
      acc->distortion_sum += wgt * d;
      const std::optional<Point> q = map_to_output(m, p);
      if (q && q->x >= 0 && q->x <= ow && q->y >= 0 && q->y <= oh) acc->kept += wgt;
    }
}

std::vector<float> significance_weights(const std::vector<float>& q, int cols, int rows, Size size) {
  std::vector<float> qw(q.size());
  bool any = false;
  for (std::size_t i = 0; i < q.size(); ++i) {
    // In float, as the analysis writes it: the floor 0.1f gives exactly 0.
    qw[i] = std::clamp((q[i] - 0.1f) / 0.9f, 0.0f, 1.0f);
    any = any || qw[i] > 0;
  }
  if (!any || cols <= 0 || rows <= 0 || q.size() != static_cast<std::size_t>(cols) * rows) return {};
  // The quad of a pixel centre: vertex c lies at W c / cols, so the centre
  // x + 0.5 is in column floor((x + 0.5) cols / W).
  std::vector<int> qx(static_cast<std::size_t>(size.width)), qy(static_cast<std::size_t>(size.height));
  for (int x = 0; x < size.width; ++x)
    qx[static_cast<std::size_t>(x)] =
        std::min(cols - 1, static_cast<int>(std::floor((x + 0.5) * cols / size.width)));
  for (int y = 0; y < size.height; ++y)
    qy[static_cast<std::size_t>(y)] =
        std::min(rows - 1, static_cast<int>(std::floor((y + 0.5) * rows / size.height)));
  std::vector<float> w(static_cast<std::size_t>(size.width) * size.height);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x)
      w[static_cast<std::size_t>(y) * size.width + x] =
          qw[static_cast<std::size_t>(qy[static_cast<std::size_t>(y)]) * cols + qx[static_cast<std::size_t>(x)]];
  return w;
}

const std::vector<float>* WarpFrame::significance_for_source(int source) const {
  for (std::size_t i = 0; i < eyes.size(); ++i)
    if (source_eye[i] == source) return i < significance.size() && !significance[i].empty() ? &significance[i] : nullptr;
  return nullptr;
}

const WarpMesh* WarpFrame::eye_for_source(int source) const {
  for (std::size_t i = 0; i < eyes.size(); ++i)
    if (source_eye[i] == source) return &eyes[i];
  return nullptr;
}

Status load_warp_file(const std::string& path, WarpFile* out) {
  std::ifstream in(path);
  if (!in) return Status(StatusCode::kIoError, "cannot read '" + path + "'");
  std::string line;
  if (!std::getline(in, line)) return invalid_argument("'" + path + "' is empty");
  try {
    const nlohmann::json h = nlohmann::json::parse(line);
    if (h.value("format", "") != "stereoretarget-warp") return invalid_argument("'" + path + "' is not a warp export");
    out->method = h.at("method").get<std::string>();
    out->source_eye = Size{h.at("source_eye")[0].get<int>(), h.at("source_eye")[1].get<int>()};
    out->output_eye = Size{h.at("output_eye")[0].get<int>(), h.at("output_eye")[1].get<int>()};
    const int cols = h.at("grid")[0].get<int>(), rows = h.at("grid")[1].get<int>();
    out->frames.clear();
    while (std::getline(in, line)) {
      if (line.empty()) continue;
      const nlohmann::json f = nlohmann::json::parse(line);
      WarpFrame wf;
      wf.frame = f.at("frame").get<int64_t>();
      wf.pts = f.at("pts").get<int64_t>();
      for (const nlohmann::json& e : f.at("eyes")) {
        WarpMesh m;
        m.allocate(cols, rows);
        const nlohmann::json& s = e.at("source");
        const nlohmann::json& o = e.at("output");
        if (s.size() != 2 * m.source.size() || o.size() != 2 * m.source.size())
          return invalid_argument("'" + path + "': frame " + std::to_string(wf.frame) + " has a wrong vertex count");
        for (std::size_t i = 0; i < m.source.size(); ++i) {
          m.source[i] = Vec2f{s[2 * i].get<float>(), s[2 * i + 1].get<float>()};
          m.output[i] = Vec2f{o[2 * i].get<float>(), o[2 * i + 1].get<float>()};
        }
        const nlohmann::json& c = e.at("crop");
        m.crop = CropWindow{c[0].get<float>(), c[1].get<float>(), c[2].get<int>(), c[3].get<int>()};
        wf.eyes.push_back(std::move(m));
        wf.source_eye.push_back(e.at("source_eye").get<int>());
        std::vector<float> q;
        if (e.contains("significance")) {
          const nlohmann::json& sj = e.at("significance");
          if (sj.size() != static_cast<std::size_t>(cols) * rows)
            return invalid_argument("'" + path + "': frame " + std::to_string(wf.frame) +
                                    " has a significance of " + std::to_string(sj.size()) + " values, not cols*rows");
          q.reserve(sj.size());
          for (const nlohmann::json& v : sj) q.push_back(v.get<float>());
        }
        wf.significance.push_back(std::move(q));
      }
      out->frames.push_back(std::move(wf));
    }
  } catch (const nlohmann::json::exception& e) {
    return invalid_argument("'" + path + "': " + e.what());
  }
  return Status::ok();
}

}  // namespace sr::eval
