#include "runtime/analysis/significance.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>

#include "runtime/analysis/analyzer_impl.h"

namespace sr {

using analysis::Plane8;
using analysis::PlaneF;

// ---------------------------------------------------------------------------
// Free functions: --protect, Eq. 1, Eq. 8, the ellipse.

Status parse_protect(const std::string& text, ProtectRegion* out) {
  auto bad = [&](const std::string& why) {
    return invalid_argument("--protect: " + why + " (expected T0-T1:X,Y,W,H, seconds and per-eye display pixels, got \"" +
                            text + "\")");
  };
  const auto colon = text.find(':');
  if (colon == std::string::npos) return bad("missing ':'");
  const std::string times = text.substr(0, colon), rect = text.substr(colon + 1);
  const auto dash = times.find('-');
  if (dash == std::string::npos) return bad("missing '-' between the times");
  auto parse_double = [](const std::string& s, double* v) {
    if (s.empty() || s[0] == '+' || s[0] == '-') return false;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
    return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(*v);
  };
  ProtectRegion p;
  if (!parse_double(times.substr(0, dash), &p.t0) || !parse_double(times.substr(dash + 1), &p.t1))
    return bad("times must be non-negative numbers");
  if (p.t1 < p.t0) return bad("T1 is before T0");
  if (std::count(rect.begin(), rect.end(), ',') != 3) return bad("the rectangle needs four numbers");
  int v[4];
  std::size_t pos = 0;
  for (int i = 0; i < 4; ++i) {
    const std::size_t end = i < 3 ? rect.find(',', pos) : rect.size();
    const std::string item = rect.substr(pos, end - pos);
    if (item.empty() || item[0] == '+' || item[0] == '-') return bad("X, Y, W and H must be non-negative integers");
    const auto r = std::from_chars(item.data(), item.data() + item.size(), v[i]);
    if (r.ec != std::errc() || r.ptr != item.data() + item.size())
      return bad("X, Y, W and H must be non-negative integers");
    pos = end + 1;
  }
  if (v[2] <= 0 || v[3] <= 0) return bad("W and H must be positive");
  p.x = v[0], p.y = v[1], p.width = v[2], p.height = v[3];
  *out = p;
  return Status::ok();
}

double boundary_weight(double d, double c, double kappa) {
  if (!(d > 0)) return std::numeric_limits<double>::infinity();
  const double r = kappa / d;
  return std::pow(c + r, r);
}

void enhance_significance(const double* s, const double* volume, int n, float* w, double reference) {
  if (n <= 0) return;
  double vsum = 0;
  for (int i = 0; i < n; ++i) vsum += volume[i];
  const double vbar = vsum / n;
  double s_max = -std::numeric_limits<double>::infinity();
  double omega_min = std::numeric_limits<double>::infinity();
  for (int i = 0; i < n; ++i) {
    s_max = std::max(s_max, s[i]);
    const double omega = volume[i] > 0 ? s[i] * vbar / volume[i] : s[i];
    omega_min = std::min(omega_min, omega);
  }
  const double s_top = std::max(s_max, reference);
  for (int i = 0; i < n; ++i) {
    double v = 0.1;
    // A tolerance of rounding: with one object (or all alike) Omega_min
    // equals s up to the last bit, and nothing stands out.
    const double eps = 1e-9 * std::max(1.0, std::fabs(s_max));
    if (s[i] > omega_min + eps && s_max > omega_min + eps) v = (s[i] - omega_min) / (s_top - omega_min);
    w[i] = static_cast<float>(std::clamp(v, 0.1, 1.0));
  }
}

bool Ellipse::contains(double x, double y) const {
  if (!valid || !(major > 0) || !(minor > 0)) return false;
  const double ca = std::cos(angle), sa = std::sin(angle);
  const double dx = x - cx, dy = y - cy;
  const double u = dx * ca + dy * sa, v = -dx * sa + dy * ca;
  return (u * u) / (major * major) + (v * v) / (minor * minor) <= 1.0;
}

// ---------------------------------------------------------------------------

SignificanceAnalyzer::SignificanceAnalyzer() : impl_(std::make_unique<Impl>()) {}
SignificanceAnalyzer::~SignificanceAnalyzer() = default;

Status SignificanceAnalyzer::open(const AnalysisSettings& settings) {
  auto fresh = std::make_unique<Impl>();
  SR_RETURN_IF_ERROR(fresh->open(settings));
  impl_ = std::move(fresh);
  return Status::ok();
}

const std::string& SignificanceAnalyzer::warning() const {
  static const std::string kNone;
  return impl_ ? impl_->warning : kNone;
}

void SignificanceAnalyzer::begin_scene() {
  impl_->people.reset();
  impl_->have_prev = false;
  impl_->past_count = 0;
  for (auto& q : impl_->quad_watch) std::fill(q.begin(), q.end(), 0.0f);
  impl_->segmenter.reset();
}

Status SignificanceAnalyzer::analyze(const Image420& left, const Image420* right, int64_t frame_index,
                                     GridSignificance* out_left, GridSignificance* out_right,
                                     AnalysisFrameStats* stats) {
  SR_RETURN_IF_ERROR(impl_->prepare(left, right));
  return impl_->analyze_prepared(frame_index, out_left, out_right, stats);
}
Status SignificanceAnalyzer::prepare(const Image420& left, const Image420* right) {
  return impl_->prepare(left, right);
}
Status SignificanceAnalyzer::analyze_prepared(int64_t frame_index, GridSignificance* out_left,
                                              GridSignificance* out_right, AnalysisFrameStats* stats) {
  return impl_->analyze_prepared(frame_index, out_left, out_right, stats);
}
const uint8_t* SignificanceAnalyzer::analysis_plane(int e, int plane) const {
  const Impl::Eye& E = impl_->eye[e];
  return (plane == 0 ? E.y : plane == 1 ? E.u : E.v).px.data();
}

int SignificanceAnalyzer::analysis_width() const { return impl_->aw; }
int SignificanceAnalyzer::analysis_height() const { return impl_->ah; }
const float* SignificanceAnalyzer::saliency(int e) const { return impl_->eye[e].saliency.px.data(); }
const float* SignificanceAnalyzer::significance(int e) const { return impl_->eye[e].significance.px.data(); }
const int32_t* SignificanceAnalyzer::segment_ids(int e) const { return impl_->eye[e].ids.data(); }
const float* SignificanceAnalyzer::disparity() const { return impl_->disp_a.px.data(); }
const Ellipse& SignificanceAnalyzer::ellipse(int e) const { return impl_->eye[e].ellipse; }
int SignificanceAnalyzer::object_count() const { return impl_->object_count; }
const AnalysisObject& SignificanceAnalyzer::object(int i) const { return impl_->objects[i]; }

namespace {
int nearest_index(double v, double scale, int size) {
  return std::clamp(static_cast<int>(std::floor(v / scale)), 0, size - 1);
}
}  // namespace

int32_t SignificanceAnalyzer::segment_id_at(int e, double x, double y) const {
  const Impl& m = *impl_;
  const int i = nearest_index(x, m.ax_to_display, m.aw), j = nearest_index(y, m.ay_to_display, m.ah);
  return m.eye[e].ids[static_cast<std::size_t>(j) * m.aw + i];
}
float SignificanceAnalyzer::significance_at(int e, double x, double y) const {
  const Impl& m = *impl_;
  const int i = nearest_index(x, m.ax_to_display, m.aw), j = nearest_index(y, m.ay_to_display, m.ah);
  return m.eye[e].significance.at(i, j);
}
float SignificanceAnalyzer::saliency_at(int e, double x, double y) const {
  const Impl& m = *impl_;
  const int i = nearest_index(x, m.ax_to_display, m.aw), j = nearest_index(y, m.ay_to_display, m.ah);
  return m.eye[e].saliency.at(i, j);
}

// ---------------------------------------------------------------------------

Status SignificanceAnalyzer::Impl::open(const AnalysisSettings& settings) {
  s = settings;
  const GridSpec& g = s.grid;
  if (s.eyes != 1 && s.eyes != 2) return invalid_argument("analysis: eyes must be 1 or 2");
  if (g.cols < 1 || g.rows < 1 || g.source_width < 32 || g.source_height < 32)
    return invalid_argument("analysis: the grid needs at least one cell over an eye of at least 32x32");
  if (s.stored_width < 16 || s.stored_height < 16 || s.stored_width > g.source_width ||
      s.stored_height > g.source_height)
    return invalid_argument("analysis: the stored eye must be at least 16x16 and no larger than the display eye");
  if (s.target_width < 1 || s.target_height < 1) return invalid_argument("analysis: the target size must be positive");
  if (s.analysis_long_side < 32 || s.analysis_long_side > 4096)
    return invalid_argument("analysis: analysis_long_side must be between 32 and 4096");
  if (!(s.frame_rate > 0) || !std::isfinite(s.frame_rate)) return invalid_argument("analysis: frame rate must be positive");
  if (!(s.colour_weight >= 0 && s.depth_weight >= 0 && s.motion_weight >= 0) ||
      !(s.colour_weight <= 1 && s.depth_weight <= 1 && s.motion_weight <= 1) ||
      !(s.colour_weight + s.depth_weight + s.motion_weight > 0))
    return invalid_argument("analysis: cue weights must be in [0, 1], not all zero");
  if (!(s.significance_memory >= 0 && s.significance_memory < 1))
    return invalid_argument("analysis: significance_memory must be in [0, 1)");
  if (!(s.significance_reference >= 0 && s.significance_reference <= 1))
    return invalid_argument("analysis: significance_reference must be in [0, 1]");
  if (!(s.watch_spread >= 0 && s.watch_spread <= 1)) return invalid_argument("analysis: watch_spread must be in [0, 1]");
  if (!(s.watch_hold >= 0 && s.watch_hold < 1)) return invalid_argument("analysis: watch_hold must be in [0, 1)");
  if (!(s.boundary_c > 1) || !(s.boundary_kappa > 0)) return invalid_argument("analysis: Eq. 8 needs c > 1, kappa > 0");
  eyes = s.eyes;
  dw = g.source_width, dh = g.source_height;
  for (const ProtectRegion& p : s.protect) {
    if (p.width <= 0 || p.height <= 0 || p.x >= dw || p.y >= dh)
      return invalid_argument("--protect: region " + std::to_string(p.x) + "," + std::to_string(p.y) + "," +
                              std::to_string(p.width) + "," + std::to_string(p.height) + " lies outside the " +
                              std::to_string(dw) + "x" + std::to_string(dh) + " eye");
  }

  // Analysis size: the display eye scaled so its long side is about
  // analysis_long_side, never finer than the stored pixels, even sizes (the
  // coarse level is half of it).
  double scale = std::max(dw, dh) / static_cast<double>(s.analysis_long_side);
  scale = std::max({scale, 1.0, static_cast<double>(dw) / s.stored_width, static_cast<double>(dh) / s.stored_height});
  aw = std::max(16, static_cast<int>(std::lround(dw / scale)) & ~1);
  ah = std::max(16, static_cast<int>(std::lround(dh / scale)) & ~1);
  cw = aw / 2, ch = ah / 2;
  n = aw * ah;
  ax_to_display = static_cast<double>(dw) / aw;
  ay_to_display = static_cast<double>(dh) / ah;
  // Clarification 8: which axis shrinks. Equal aspect: a uniform scale, every
  // boundary fixed.
  const int64_t lhs = static_cast<int64_t>(s.target_width) * dh, rhs = static_cast<int64_t>(dw) * s.target_height;
  shrink_width = lhs < rhs;
  shrink_height = lhs > rhs;

  down_y.open(s.stored_width, s.stored_height, aw, ah);
  down_c.open((s.stored_width + 1) / 2, (s.stored_height + 1) / 2, aw, ah);
  up_coarse.open(cw, ch, aw, ah);
  for (int e = 0; e < 2; ++e) {
    Eye& E = eye[e];
    const bool on = e < eyes;
    const int w = on ? aw : 0, h = on ? ah : 0;
    E.y.allocate(w, h), E.u.allocate(w, h), E.v.allocate(w, h);
    E.fy.allocate(w, h), E.fu.allocate(w, h), E.fv.allocate(w, h), E.fs.allocate(w, h);
    E.coarse.allocate(on ? cw : 0, on ? ch : 0);
    for (analysis::Plane8& p : E.past) p.allocate(on ? cw : 0, on ? ch : 0);
    E.colour.allocate(w, h), E.cue_a.allocate(w, h), E.cue_b.allocate(w, h), E.saliency.allocate(w, h), E.significance.allocate(w, h, 0.1f);
    E.motion_c.allocate(on ? cw : 0, on ? ch : 0), E.depth_c.allocate(on ? cw : 0, on ? ch : 0);
    E.ids.assign(on ? n : 0, 0);
    E.row_min.assign(ah, -1), E.row_max.assign(ah, -1), E.col_min.assign(aw, -1), E.col_max.assign(aw, -1);
    E.ellipse = Ellipse{};
  }
  tmp8.allocate(aw, ah);
  tmpf.allocate(aw, ah), tmpf2.allocate(aw, ah), tmpc.allocate(cw, ch), tmpc2.allocate(cw, ch);
  motion.open(cw, ch, std::max(1, static_cast<int>(std::lround(s.motion_range * ch / 2.0))));
  matcher.open(cw, ch, std::max(2, static_cast<int>(std::lround(s.disparity_range * cw))), 3);
  for (int k = 0; k < kFitMoments; ++k) fit_in[k].allocate(cw, ch), fit_mean[k].allocate(cw, ch);
  fit_sat.assign(static_cast<std::size_t>(cw + 1) * (ch + 1), 0);
  disp_c.allocate(cw, ch), conf_c.allocate(cw, ch), ones_c.allocate(cw, ch, 1.0f), disp_c_right.allocate(cw, ch), disp_a.allocate(aw, ah);
  hist_n.assign(kColourBins, 0), hist_y.assign(kColourBins, 0), hist_u.assign(kColourBins, 0),
      hist_v.assign(kColourBins, 0);
  occupied.assign(kColourBins, 0), bin_contrast.assign(kColourBins, 0);
  colour_bin.assign(static_cast<std::size_t>(aw) * ah, 0);
  value_hist.assign(4 * analysis::kQuantileBins, 0);

  analysis::SegmenterSettings ss;
  ss.width = aw, ss.height = ah, ss.stereo = eyes == 2;
  ss.k = static_cast<float>(s.segment_k);
  ss.min_size = s.segment_min_size;
  ss.luma_weight_q = std::max(0, static_cast<int>(std::lround(4 * s.luma_weight)));
  ss.saliency_weight_q = std::max(0, static_cast<int>(std::lround(4 * s.saliency_feature_weight)));
  segmenter.open(ss);
  const std::size_t comps = static_cast<std::size_t>(eyes) * n;
  sal_sum.assign(comps, 0), vol.assign(comps, 0), prev_sal_sum.assign(comps, 0), prev_vol.assign(comps, 0);
  mean_sal.assign(comps, 0), volume.assign(comps, 0), frame_sal.assign(comps, 0);
  frame_pix[0].assign(comps, 0), frame_pix[1].assign(comps, 0);
  w.assign(comps, 0.1f);
  objects.assign(comps, AnalysisObject{});
  object_count = 0;
  protect_mask.assign(n, 0);
  for (int e = 0; e < 2; ++e) quad_watch[e].assign(e < eyes ? g.quad_count() : 0, 0.0f);
  people_map.allocate(aw, ah, 0.0f);
  warning.clear();
  if (s.people_cue) {
    analysis::PeopleCueSettings ps;
    ps.width = aw, ps.height = ah;
    // Every 6th frame: the cascades see only faces of a quarter of the
    // frame's height and more at the analysis size, and a close-up stays for
    // seconds; a confirmation (2 of 3 runs) then takes 0.4 s at 30 fps. The
    // cue costs about 1.3 ms a frame so.
    ps.detect_every = 6;
    ps.cascade_dir = s.cascade_dir;
    SR_RETURN_IF_ERROR(people.open(ps));
    if (!people.available()) warning = people.warning();
  }
  watch_now.assign(g.quad_count(), 0.0f);

  // Quads -> analysis pixels whose centres fall inside (at least one).
  qx0.assign(g.cols, 0), qx1.assign(g.cols, 0), qy0.assign(g.rows, 0), qy1.assign(g.rows, 0);
  auto range = [](double a, double b, double to_display, int size, int32_t* lo, int32_t* hi) {
    int i0 = static_cast<int>(std::ceil(a / to_display - 0.5)), i1 = static_cast<int>(std::ceil(b / to_display - 0.5));
    i0 = std::clamp(i0, 0, size - 1);
    i1 = std::clamp(i1, i0 + 1, size);
    *lo = i0, *hi = i1;
  };
  for (int c = 0; c < g.cols; ++c)
    range(static_cast<double>(dw) * c / g.cols, static_cast<double>(dw) * (c + 1) / g.cols, ax_to_display, aw, &qx0[c],
          &qx1[c]);
  for (int r = 0; r < g.rows; ++r)
    range(static_cast<double>(dh) * r / g.rows, static_cast<double>(dh) * (r + 1) / g.rows, ay_to_display, ah, &qy0[r],
          &qy1[r]);
  quad_count.assign(comps, 0);
  touched.assign(static_cast<std::size_t>(n) + 1, 0);
  // Each analysis pixel's quad: the quad whose pixel range holds it (the
  // ranges tile the row; at a rounding overlap the later quad wins).
  pixel_quad_col.assign(aw, 0), pixel_quad_row.assign(ah, 0);
  for (int c = 0; c < g.cols; ++c)
    for (int x = qx0[c]; x < qx1[c]; ++x) pixel_quad_col[x] = c;
  for (int r = 0; r < g.rows; ++r)
    for (int y = qy0[r]; y < qy1[r]; ++y) pixel_quad_row[y] = r;
  for (int e = 0; e < 2; ++e) last_grid[e].allocate(g);
  have_prev = false;
  past_count = 0;
  opened = true;
  return Status::ok();
}

void SignificanceAnalyzer::Impl::prepare_eye(const Image420& img, Eye& e) {
  down_y.run(img.data(0), img.stride(0), &e.y);
  down_c.run(img.data(1), img.stride(1), &e.u);
  down_c.run(img.data(2), img.stride(2), &e.v);
  analysis::blur121(e.y, &tmp8, &e.fy);
  analysis::blur121(e.u, &tmp8, &e.fu);
  analysis::blur121(e.v, &tmp8, &e.fv);

  analysis::half_size(e.y, &e.coarse);
}

// Colour cue: global contrast of each colour against the whole frame
// (histogram contrast, Cheng et al.), in YCbCr, the chroma opponent axes
// counting twice as much as luma (textures live in luma; objects stand out
// by colour). Rare colours far from the common ones are salient.
void SignificanceAnalyzer::Impl::colour_cue(Eye& e) {
  std::fill(hist_n.begin(), hist_n.end(), 0u);
  std::fill(hist_y.begin(), hist_y.end(), 0u);
  std::fill(hist_u.begin(), hist_u.end(), 0u);
  std::fill(hist_v.begin(), hist_v.end(), 0u);
  const uint8_t* Y = e.fy.px.data();
  const uint8_t* U = e.fu.px.data();
  const uint8_t* V = e.fv.px.data();
  // The bin of every pixel once (a loop that vectorises), for the
  // histogram and again for the per-pixel contrast below.
  uint16_t* bins = colour_bin.data();
  for (int i = 0; i < n; ++i) bins[i] = static_cast<uint16_t>(((Y[i] >> 6) << 8) | ((U[i] >> 4) << 4) | (V[i] >> 4));
  for (int i = 0; i < n; ++i) {
    const int b = bins[i];
    ++hist_n[b], hist_y[b] += Y[i], hist_u[b] += U[i], hist_v[b] += V[i];
  }
  int occ = 0;
  float my[kColourBins], mu[kColourBins], mv[kColourBins], fn[kColourBins];
  for (int b = 0; b < kColourBins; ++b)
    if (hist_n[b] > 0) {
      occupied[occ] = b;
      const float c = static_cast<float>(hist_n[b]);
      my[occ] = hist_y[b] / c, mu[occ] = hist_u[b] / c, mv[occ] = hist_v[b] / c, fn[occ] = c / n;
      ++occ;
    }
  float top = 0;
  const uint32_t min_count = static_cast<uint32_t>(std::max(1, n / 1000));
  for (int i = 0; i < occ; ++i) {
    float sum = 0;
    for (int j = 0; j < occ; ++j)
      sum += fn[j] * (0.5f * std::fabs(my[i] - my[j]) + std::fabs(mu[i] - mu[j]) + std::fabs(mv[i] - mv[j]));
    bin_contrast[occupied[i]] = sum;
    if (hist_n[occupied[i]] >= min_count) top = std::max(top, sum);
  }
  // Relative to the typical (median-pixel) contrast, so the bulk of the frame
  // sits near 0 and a frame without outstanding colours stays dull: the
  // floor of 24 levels keeps small differences from being stretched to 1.
  // Median through a 256-bin histogram of contrast / top. A pixel's
  // contrast is its bin's, so the occupied bins with their pixel counts give
  // the same histogram as the pixels (weighted_histogram_quantiles), and the
  // normalised contrast is computed once per bin by the same float
  // expression, then looked up per pixel.
  const float norm = std::max(top, 1.0f);
  float qv[kColourBins], lut[kColourBins];
  uint32_t qw[kColourBins];
  for (int i = 0; i < occ; ++i) qv[i] = bin_contrast[occupied[i]] / norm, qw[i] = hist_n[occupied[i]];
  const double half = 0.5;
  float p50;
  analysis::weighted_histogram_quantiles(qv, qw, occ, n, &half, 1, value_hist.data(), &p50);
  const float med = p50 * norm;
  const float span = std::max(top - med, 24.0f);
  for (int i = 0; i < occ; ++i) lut[occupied[i]] = std::clamp((bin_contrast[occupied[i]] - med) / span, 0.0f, 1.0f);
  float* t = tmpf.px.data();
  for (int i = 0; i < n; ++i) t[i] = lut[bins[i]];
  analysis::box_mean(tmpf, 1, &tmpf2, &e.colour);
}

// Motion cue: what is left after compensating the camera motion (the global
// translation), so a pan does not make everything salient: the absolute
// difference to a past frame of the scene sampled at p - g (bilinear), g the
// camera's motion since, averaged over 5x5 coarse pixels, relative to a
// noise floor. The past frame is the oldest of the last kMotionSpan (4): a
// person walking at a distance moves a fraction of a coarse pixel per frame,
// and against the previous frame alone the difference stayed under the
// noise floor, so the one thing in a static shot that moves read as still.
void SignificanceAnalyzer::Impl::motion_cue(Eye& e, const analysis::Plane8& past, float mx, float my) {
  const int w = cw, h = ch;
  const float fx = std::floor(mx), fy = std::floor(my);
  const float tx = mx - fx, ty = my - fy;
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  for (int y = 0; y < h; ++y) {
    float* o = tmpc.row(y);
    for (int x = 0; x < w; ++x) {
      const int px = x - ix - 1, py = y - iy - 1;  // p - g = (x - ix - tx, ...): between px and px + 1
      if (px < 0 || py < 0 || px + 1 >= w || py + 1 >= h) {
        o[x] = 0;
        continue;
      }
      const uint8_t* a = past.row(py);
      const uint8_t* b = past.row(py + 1);
      // Sample at (px + 1 - tx, py + 1 - ty).
      const float wx = 1.0f - tx, wy = 1.0f - ty;
      const float top = a[px] + (a[px + 1] - a[px]) * wx;
      const float bottom = b[px] + (b[px + 1] - b[px]) * wx;
      const float prev = top + (bottom - top) * wy;
      o[x] = std::fabs(static_cast<float>(e.coarse.at(x, y)) - prev);
    }
  }
  analysis::box_mean(tmpc, 2, &tmpc2, &e.motion_c);
  float top = 0;
  for (int i = 0; i < w * h; ++i) top = std::max(top, e.motion_c.px[i]);
  // A residual below ~6 levels is interpolation and noise, not motion.
  const float scale = std::max(top, 12.0f);
  for (int i = 0; i < w * h; ++i) e.motion_c.px[i] = std::clamp((e.motion_c.px[i] - 3.0f) / (scale - 3.0f), 0.0f, 1.0f);
}

// Depth cue: what stands out in depth from its surroundings, not raw
// nearness (clarification 12). A floor, a table top or a side wall is near at
// one end and far at the other, but locally it is a plane: it stands out
// from nothing. So the disparity is compared with the plane fitted to it
// around each pixel (a weighted least-squares fit over a (2R+1)^2 window,
// R = an eighth of the coarse width, weights = the match's reliability), and
// only what lies nearer than that plane counts. The fit stays right at the
// frame's edges, where a plain local mean would not: the window there sees
// only the farther side of a receding floor and made the floor at the bottom
// edge the most salient thing in the frame. The excess is taken relative to
// the frame's 99.5th percentile of it, at least 1 coarse pixel, so matching
// noise on a flat scene stays dim. Unreliable matches (flat cost curve) count
// as far.
void SignificanceAnalyzer::Impl::depth_cue(const PlaneF& disp, const PlaneF& conf, Eye& e) {
  const int count = cw * ch;
  const int radius = std::max(3, cw / 8);
  const float inv_w = 1.0f / static_cast<float>(cw);
  // Weighted moments: 1, x, y, xx, yy, xy, d, xd, yd (coordinates in coarse
  // widths, so the squares stay near 1 in float).
  for (int y = 0; y < ch; ++y)
    for (int x = 0; x < cw; ++x) {
      const int i = y * cw + x;
      const float wgt = std::clamp(conf.px[i] * 4.0f, 0.0f, 1.0f) + 1e-3f;
      const float fx = (x + 0.5f) * inv_w, fy = (y + 0.5f) * inv_w, d = disp.px[i];
      fit_in[0].px[i] = wgt;
      fit_in[1].px[i] = wgt * fx;
      fit_in[2].px[i] = wgt * fy;
      fit_in[3].px[i] = wgt * fx * fx;
      fit_in[4].px[i] = wgt * fy * fy;
      fit_in[5].px[i] = wgt * fx * fy;
      fit_in[6].px[i] = wgt * d;
      fit_in[7].px[i] = wgt * fx * d;
      fit_in[8].px[i] = wgt * fy * d;
    }
  for (int k = 0; k < kFitMoments; ++k) analysis::wide_box_mean(fit_in[k], radius, fit_sat.data(), &fit_mean[k]);
  float top = 0;
  for (int y = 0; y < ch; ++y)
    for (int x = 0; x < cw; ++x) {
      const int i = y * cw + x;
      const float m = fit_mean[0].px[i];
      const float inv = 1.0f / m;
      const float mx = fit_mean[1].px[i] * inv, my = fit_mean[2].px[i] * inv;
      const float vxx = fit_mean[3].px[i] * inv - mx * mx, vyy = fit_mean[4].px[i] * inv - my * my;
      const float vxy = fit_mean[5].px[i] * inv - mx * my;
      const float md = fit_mean[6].px[i] * inv;
      const float cxd = fit_mean[7].px[i] * inv - mx * md, cyd = fit_mean[8].px[i] * inv - my * md;
      const float det = vxx * vyy - vxy * vxy;
      float bx = 0, by = 0;
      if (det > 1e-8f) {
        bx = (vyy * cxd - vxy * cyd) / det;
        by = (vxx * cyd - vxy * cxd) / det;
      }
      const float fx = (x + 0.5f) * inv_w, fy = (y + 0.5f) * inv_w;
      const float plane = md + bx * (fx - mx) + by * (fy - my);
      const float excess = std::max(0.0f, disp.px[i] - plane) * std::clamp(conf.px[i] * 4.0f, 0.0f, 1.0f);
      tmpc.px[i] = excess;
      top = std::max(top, excess);
    }
  // The 99.5th percentile through the [0, 1] histogram of excess / top.
  float p995 = 0;
  if (top > 0) {
    const float inv_top = 1.0f / top;
    for (int i = 0; i < count; ++i) fit_in[0].px[i] = tmpc.px[i] * inv_top;
    const double q = 0.995;
    analysis::histogram_quantiles(fit_in[0].px.data(), count, &q, 1, value_hist.data(), &p995);
    p995 *= top;
  }
  const float scale = 1.0f / std::max(p995, 1.0f);
  for (int i = 0; i < count; ++i) tmpc.px[i] = std::min(1.0f, tmpc.px[i] * scale);
  analysis::box_mean(tmpc, 1, &tmpc2, &e.depth_c);
}

void SignificanceAnalyzer::Impl::combine_saliency(Eye& e, bool with_depth, bool with_motion) {
  const float wc = static_cast<float>(s.colour_weight);
  const float wd = with_depth ? static_cast<float>(s.depth_weight) : 0.0f;
  const float wm = with_motion ? static_cast<float>(s.motion_weight) : 0.0f;
  float* S = e.saliency.px.data();
  // One pass: per pixel 1 - ((1 - wc C)(1 - wd D))(1 - wm M), clamped, in
  // this order of operations (no contraction: -ffp-contract=off).
  const float* C = e.colour.px.data();
  const float* D = e.cue_a.px.data();
  const float* M = e.cue_b.px.data();
  // Depth is there on every frame or on none (stereo, a non-zero weight), so
  // cue_a is either written here each frame or stays the zeros of open().
  // Motion is missing on a scene's first frame: cue_b then holds the last
  // scene's and is cleared (once a scene).
  if (wd > 0) up_coarse.run(e.depth_c, 1.0f, &e.cue_a);
  if (wm > 0) up_coarse.run(e.motion_c, 1.0f, &e.cue_b);
  else std::fill(e.cue_b.px.begin(), e.cue_b.px.end(), 0.0f);
  for (int i = 0; i < n; ++i) {
    const float keep = ((1.0f - wc * C[i]) * (1.0f - wd * D[i])) * (1.0f - wm * M[i]);
    S[i] = std::clamp(1.0f - keep, 0.0f, 1.0f);
  }
  if (any_protect)
    for (int i = 0; i < n; ++i)
      if (protect_mask[i]) S[i] = 1.0f;
}

// Object significance: s_i is the mean saliency of the object's pixels in
// both eyes, over its life (a running mean forgetting by
// significance_memory per frame: the object is a volume, not a frame's
// slice), then enhanced by Eq. 1 over the objects of this frame.
void SignificanceAnalyzer::Impl::object_significance() {
  const int M = segmenter.count();
  std::fill(frame_sal.begin(), frame_sal.begin() + M, 0.0);
  std::fill(frame_pix[0].begin(), frame_pix[0].begin() + M, 0);
  std::fill(frame_pix[1].begin(), frame_pix[1].begin() + M, 0);
  // The sum of a run of pixels with one label stays in a register (the
  // same additions in the same order as frame_sal[lab[i]] += S[i], without
  // a store and reload per pixel).
  for (int e = 0; e < eyes; ++e) {
    const int32_t* lab = segmenter.labels(e);
    const float* S = eye[e].saliency.px.data();
    int32_t* pix = frame_pix[e].data();
    int cur = lab[0], run = 0;
    double acc = frame_sal[cur];
    for (int i = 0; i < n; ++i) {
      if (lab[i] != cur) {
        frame_sal[cur] = acc, pix[cur] += run;
        cur = lab[i], acc = frame_sal[cur], run = 0;
      }
      acc += S[i];
      ++run;
    }
    frame_sal[cur] = acc, pix[cur] += run;
  }
  const double mem = s.significance_memory;
  for (int c = 0; c < M; ++c) {
    const int p = segmenter.previous(c);
    const double cnt = frame_pix[0][c] + frame_pix[1][c];
    sal_sum[c] = frame_sal[c] + (p >= 0 ? mem * prev_sal_sum[p] : 0.0);
    vol[c] = cnt + (p >= 0 ? mem * prev_vol[p] : 0.0);
    mean_sal[c] = vol[c] > 0 ? sal_sum[c] / vol[c] : 0.0;
    volume[c] = cnt;
  }
  enhance_significance(mean_sal.data(), volume.data(), M, w.data(), s.significance_reference);
  for (int c = 0; c < M; ++c) {
    AnalysisObject& o = objects[c];
    o.id = segmenter.id(c);
    o.mean_saliency = static_cast<float>(mean_sal[c]);
    o.significance = w[c];
    o.pixels[0] = frame_pix[0][c], o.pixels[1] = frame_pix[1][c];
  }
  object_count = M;
  std::copy(sal_sum.begin(), sal_sum.begin() + M, prev_sal_sum.begin());
  std::copy(vol.begin(), vol.begin() + M, prev_vol.begin());
}

// Eq. 7 and the T_s filter for one eye: the significance map, the wPCA
// ellipse over pixels of significance >= 0.2, and the extents of the
// significant objects (w > T_s, and marked content) per row and column.
void SignificanceAnalyzer::Impl::significant_content(Eye& e) {
  const int32_t* lab = segmenter.labels(static_cast<int>(&e - eye));
  float* sig = e.significance.px.data();
  const float ts = static_cast<float>(s.significant_threshold);
  const float excl = static_cast<float>(s.ellipse_exclusion);
  std::fill(e.row_min.begin(), e.row_min.end(), -1);
  std::fill(e.row_max.begin(), e.row_max.end(), -1);
  std::fill(e.col_min.begin(), e.col_min.end(), -1);
  std::fill(e.col_max.begin(), e.col_max.end(), -1);
  double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0;
  const float* watch = quad_watch[&e - eye].data();
  for (int y = 0; y < ah; ++y) {
    const double py = (y + 0.5) * ay_to_display;
    const float* watch_row = watch + pixel_quad_row[y] * s.grid.cols;
    double rw = 0, rx = 0, rxx = 0;  // per row first: a fixed summation order
    for (int x = 0; x < aw; ++x) {
      const int i = y * aw + x;
      const bool marked = any_protect && protect_mask[i];
      const float v = marked ? 1.0f : std::max(w[lab[i]], std::min(watch_row[pixel_quad_col[x]], 1.0f));
      sig[i] = v;
      e.ids[i] = segmenter.id(lab[i]);
      if (v > ts || marked) {
        if (e.row_min[y] < 0) e.row_min[y] = x;
        e.row_max[y] = x;
        if (e.col_min[x] < 0) e.col_min[x] = y;
        e.col_max[x] = y;
      }
      if (v >= excl) {
        const double px = (x + 0.5) * ax_to_display;
        rw += v, rx += v * px, rxx += v * px * px;
        sxy += v * px * py;
      }
    }
    sw += rw, sx += rx, sxx += rxx, sy += rw * py, syy += rw * py * py;
  }
  Ellipse& el = e.ellipse;
  el = Ellipse{};
  if (sw > 0) {
    const double mx = sx / sw, my = sy / sw;
    const double cxx = std::max(0.0, sxx / sw - mx * mx), cyy = std::max(0.0, syy / sw - my * my);
    const double cxy = sxy / sw - mx * my;
    // Eigen decomposition of the 2x2 covariance (closed form).
    const double tr = cxx + cyy, det = cxx * cyy - cxy * cxy;
    const double disc = std::sqrt(std::max(0.0, tr * tr / 4 - det));
    const double l1 = tr / 2 + disc, l2 = std::max(0.0, tr / 2 - disc);
    el.valid = true;
    el.cx = mx, el.cy = my;
    // A pixel has extent: at least half a pixel of spread on each axis.
    el.major = 2.0 * std::sqrt(l1) + 0.5 * ax_to_display;
    el.minor = 2.0 * std::sqrt(l2) + 0.5 * ax_to_display;
    el.angle = std::atan2(l1 - cxx, cxy);
    if (std::fabs(cxy) < 1e-12) el.angle = cxx >= cyy ? 0.0 : 1.5707963267948966;
  }
}

// Eq. 8 for the boundary pair on the shrunk axis; the other pair is fixed
// (kHardBoundary), as the solver fixes it (Section III-B). d is the distance
// from the boundary vertex to the nearest significant content (w > T_s, or
// marked), not to Eq. 7's ellipse, and no vertex is hard for lying inside
// the ellipse: the weighted-PCA ellipse of every pixel above 0.2 spans most
// of a real frame (its 2-sigma extent reaches the sides whenever something
// significant sits on each half), so the paper's rule made a quarter to
// three quarters of the side vertices hard and the boundaries did not float
// at all; the width cut then came out of the interior, people included.
// lambda(d) still grows without bound as content nears the side (4e5 at
// 10 px), and the solver's content clamp keeps significant content inside.
void SignificanceAnalyzer::Impl::boundary_weights(const Eye& e, GridSignificance* out) const {
  const GridSpec& g = s.grid;
  const double kx = 640.0 / dw, ky = 360.0 / dh;  // clarification 1: distances at 640x360
  auto weight_at = [&](double vx, double vy, int side) -> float {
    const double px = vx * kx, py = vy * ky;
    double d2 = std::numeric_limits<double>::infinity();
    // Significant objects: the nearest significant pixel of each row (left
    // and right sides) or column (top and bottom) is the nearest of that row.
    if (side < 2) {
      for (int y = 0; y < ah; ++y) {
        const int x = side == 0 ? e.row_min[y] : e.row_max[y];
        if (x < 0) continue;
        const double dx = (x + 0.5) * ax_to_display * kx - px, dy = (y + 0.5) * ay_to_display * ky - py;
        d2 = std::min(d2, dx * dx + dy * dy);
      }
    } else {
      for (int x = 0; x < aw; ++x) {
        const int y = side == 2 ? e.col_min[x] : e.col_max[x];
        if (y < 0) continue;
        const double dx = (x + 0.5) * ax_to_display * kx - px, dy = (y + 0.5) * ay_to_display * ky - py;
        d2 = std::min(d2, dx * dx + dy * dy);
      }
    }
    const double lambda = boundary_weight(std::sqrt(d2), s.boundary_c, s.boundary_kappa);
    return lambda > std::numeric_limits<float>::max() ? kHardBoundary : static_cast<float>(lambda);
  };
  for (int r = 0; r <= g.rows; ++r) {
    const double vy = static_cast<double>(dh) * r / g.rows;
    out->left[r] = shrink_width ? weight_at(0.0, vy, 0) : kHardBoundary;
    out->right[r] = shrink_width ? weight_at(static_cast<double>(dw), vy, 1) : kHardBoundary;
  }
  for (int c = 0; c <= g.cols; ++c) {
    const double vx = static_cast<double>(dw) * c / g.cols;
    out->top[c] = shrink_height ? weight_at(vx, 0.0, 2) : kHardBoundary;
    out->bottom[c] = shrink_height ? weight_at(vx, static_cast<double>(dh), 3) : kHardBoundary;
  }
}

// The object covering most of each quad (ties: the first met in raster
// order) and its significance; a quad mostly marked by the user gets 1.
void SignificanceAnalyzer::Impl::quad_objects(const Eye& e, int eye_index, GridSignificance* out) {
  const GridSpec& g = s.grid;
  const int32_t* lab = segmenter.labels(eye_index);
  for (int r = 0; r < g.rows; ++r)
    for (int c = 0; c < g.cols; ++c) {
      int nt = 0, best = -1, best_count = 0, marked = 0, total = 0;
      // A run of one label at a time (a quad holds a few): its count rises
      // by one per pixel, and the per-pixel rule "a count above the best
      // takes the lead" is met during the run exactly when the count at its
      // end is above the best before it (the counts only rise). The first
      // appearances, and so the ties, keep the raster order.
      for (int y = qy0[r]; y < qy1[r]; ++y) {
        const int32_t* row = lab + y * aw;
        for (int x = qx0[c]; x < qx1[c];) {
          const int l = row[x];
          int x1 = x + 1;
          while (x1 < qx1[c] && row[x1] == l) ++x1;
          if (quad_count[l] == 0) touched[nt++] = l;
          quad_count[l] += x1 - x;
          if (quad_count[l] > best_count) best_count = quad_count[l], best = l;
          x = x1;
        }
        if (any_protect)
          for (int x = qx0[c]; x < qx1[c]; ++x) marked += protect_mask[y * aw + x] ? 1 : 0;
        total += qx1[c] - qx0[c];
      }
      for (int t = 0; t < nt; ++t) quad_count[touched[t]] = 0;
      const int q = r * g.cols + c;
      out->quad_object[q] = best >= 0 ? segmenter.id(best) : -1;
      float sig = best >= 0 ? w[best] : 0.1f;
      // Watched (update_watch()) or marked quads above the object's own
      // significance form one object of their own: left in the region that
      // covers them (the floor around a small person), their edges would be
      // held by Eq. 2 to that region's representative edge, squeezed with it.
      const float watch = std::min(quad_watch[eye_index][q], 1.0f);
      const float raised = 2 * marked >= total && marked > 0 ? 1.0f : watch;
      if (raised > sig && raised > static_cast<float>(s.significant_threshold)) {
        out->quad_object[q] = kWatchedObjectId;
        sig = raised;
      }
      out->quad_significance[q] = sig;
    }
  (void)e;
}

// Clarification 12: what moves against the camera, and a confirmed face with
// the body below it (the people cue), is watched, whatever the segmentation
// made of it (a small person far away merges into the floor's
// region, whose mean saliency is the floor's). Per quad: the mean motion cue
// over its pixels, doubled (a quad half covered by motion counts fully),
// held through time: the level decays by watch_hold per frame once the
// motion stops. Enters the quad's significance (quad_objects) and the
// significant content the boundaries keep clear of (significant_content).
void SignificanceAnalyzer::Impl::update_watch(const Eye& e, int eye_index) {
  const GridSpec& g = s.grid;
  const float hold = static_cast<float>(s.watch_hold);
  const bool people_on = s.people_cue && people.available();
  for (int r = 0; r < g.rows; ++r)
    for (int c = 0; c < g.cols; ++c) {
      float moving = 0, person = 0;
      const int total = (qx1[c] - qx0[c]) * (qy1[r] - qy0[r]);
      if (with_motion_now)
        for (int y = qy0[r]; y < qy1[r]; ++y) {
          const float* m = e.cue_b.px.data() + y * aw;
          for (int x = qx0[c]; x < qx1[c]; ++x) moving += m[x];
        }
      if (people_on)
        for (int y = qy0[r]; y < qy1[r]; ++y) {
          const float* p = people_map.px.data() + y * aw;
          for (int x = qx0[c]; x < qx1[c]; ++x) person += p[x];
        }
      const float level = std::max(moving, person) / static_cast<float>(total);
      watch_now[r * g.cols + c] = std::min(1.0f, 2.0f * level);
    }
  // Dilated by one quad (the neighbours at watch_spread of the centre's
  // level): motion marks the parts of a person that move most (the torso of
  // a walker, the arms of someone reading), and the rest of the person lies
  // next to them.
  const float spread = static_cast<float>(s.watch_spread);
  for (int r = 0; r < g.rows; ++r)
    for (int c = 0; c < g.cols; ++c) {
      float now = watch_now[r * g.cols + c];
      for (int dr = -1; dr <= 1; ++dr)
        for (int dc = -1; dc <= 1; ++dc) {
          const int rr = r + dr, cc = c + dc;
          if ((dr == 0 && dc == 0) || rr < 0 || cc < 0 || rr >= g.rows || cc >= g.cols) continue;
          now = std::max(now, spread * watch_now[rr * g.cols + cc]);
        }
      float& watch = quad_watch[eye_index][r * g.cols + c];
      watch = std::max(now, watch * hold);
    }
}

// The eyes' planes at the analysis size (prepare_eye writes y, u, v, the
// blurred features and `coarse` of this frame; the previous frames' coarse
// luma is the ring `past`, which takes `coarse` only at the end of
// analyze_prepared, and
// begin_scene() resets have_prev and the segmenter only).
Status SignificanceAnalyzer::Impl::prepare(const Image420& left, const Image420* right) {
  if (!opened) return invalid_argument("analysis: analyze() before open()");
  if (left.width() != s.stored_width || left.height() != s.stored_height)
    return invalid_argument("analysis: the left eye is not the stored eye size given at open");
  if (eyes == 2 && (right == nullptr || right->width() != s.stored_width || right->height() != s.stored_height))
    return invalid_argument("analysis: the right eye is missing or not the stored eye size");
  prepare_eye(left, eye[0]);
  if (eyes == 2) prepare_eye(*right, eye[1]);
  prepared = true;
  return Status::ok();
}

Status SignificanceAnalyzer::Impl::analyze_prepared(int64_t frame_index, GridSignificance* out_left,
                                                    GridSignificance* out_right, AnalysisFrameStats* stats) {
  if (!prepared) return invalid_argument("analysis: analyze_prepared() without prepare()");
  prepared = false;
  GridSignificance* outs[2] = {out_left, out_right};
  for (int e = 0; e < eyes; ++e) {
    const GridSignificance* o = outs[e];
    if (o == nullptr || static_cast<int>(o->left.size()) != s.grid.rows + 1 ||
        static_cast<int>(o->top.size()) != s.grid.cols + 1 ||
        static_cast<int>(o->quad_object.size()) != s.grid.quad_count() ||
        static_cast<int>(o->quad_significance.size()) != s.grid.quad_count())
      return invalid_argument("analysis: GridSignificance not allocated for the grid");
  }

  // Marked content active at this frame's time.
  const double t = static_cast<double>(frame_index) / s.frame_rate;
  any_protect = false;
  for (const ProtectRegion& p : s.protect)
    if (t >= p.t0 && t <= p.t1) any_protect = true;
  if (any_protect) {
    std::fill(protect_mask.begin(), protect_mask.end(), 0);
    for (const ProtectRegion& p : s.protect) {
      if (!(t >= p.t0 && t <= p.t1)) continue;
      for (int y = 0; y < ah; ++y) {
        const double py = (y + 0.5) * ay_to_display;
        if (py < p.y || py >= static_cast<double>(p.y) + p.height) continue;
        for (int x = 0; x < aw; ++x) {
          const double px = (x + 0.5) * ax_to_display;
          if (px >= p.x && px < static_cast<double>(p.x) + p.width) protect_mask[y * aw + x] = 1;
        }
      }
    }
  }

  // Camera motion from the left eye (both eyes share the camera).
  const bool with_motion = have_prev;
  with_motion_now = with_motion;
  gx = gy = 0;
  if (have_prev) motion.estimate(eye[0].coarse, previous_coarse(eye[0]), &gx, &gy);
  // The camera's motion since the oldest frame of the ring: this frame's,
  // plus that of every younger frame in the ring (the oldest frame's own
  // motion led to it, not away from it). A fixed order of additions.
  const int oldest = (past_head - past_count + kMotionSpan) % kMotionSpan;
  float span_gx = gx, span_gy = gy;
  for (int k = 1; k < past_count; ++k) {
    const int slot = (oldest + k) % kMotionSpan;
    span_gx += past_gx[slot], span_gy += past_gy[slot];
  }

  // Disparity (left), and the right eye's through a forward warp.
  const bool with_depth = eyes == 2;
  if (with_depth) {
    matcher.run(eye[0].coarse, eye[1].coarse, &disp_c, &conf_c);
    analysis::warp_disparity_to_right(disp_c, &disp_c_right);
    up_coarse.run(disp_c, 2.0f, &disp_a);
  }
  for (int e = 0; e < eyes; ++e) {
    Eye& E = eye[e];
    colour_cue(E);
    if (with_motion) motion_cue(E, E.past[oldest], span_gx, span_gy);
    if (with_depth) {
      // The right eye's disparity is the left's warped across, so its
      // reliability was already applied on the left: full confidence here.
      if (e == 0) depth_cue(disp_c, conf_c, E);
      else depth_cue(disp_c_right, ones_c, E);
    }
    combine_saliency(E, with_depth, with_motion);
  }

  // Saliency as a fourth segmentation feature: object boundaries are where
  // it jumps, texture inside an object keeps it similar.
  for (int e = 0; e < eyes; ++e) {
    // Through int (the same value: saliency * 255 + 0.5 lies in [0.5,
    // 255.5]), which vectorises; a float to uint8 conversion does not.
    // (Through local pointers: a byte store could alias the vectors' own
    // pointers, which then reload every pixel and the loop stays scalar.)
    const float* sal = eye[e].saliency.px.data();
    uint8_t* fs = eye[e].fs.px.data();
    for (int i = 0; i < n; ++i) fs[i] = static_cast<uint8_t>(static_cast<int>(sal[i] * 255.0f + 0.5f));
  }
  const Plane8* fl[analysis::kFeatures] = {&eye[0].fy, &eye[0].fu, &eye[0].fv, &eye[0].fs};
  const Plane8* fr[analysis::kFeatures] = {&eye[1].fy, &eye[1].fu, &eye[1].fv, &eye[1].fs};
  segmenter.run(fl, eyes == 2 ? fr : nullptr, with_depth ? &disp_a : nullptr, 2 * gx, 2 * gy);
  object_significance();

  AnalysisFrameStats st;
  st.regions = segmenter.count();
  for (int c = 0; c < segmenter.count(); ++c) {
    st.new_regions += segmenter.previous(c) < 0 ? 1 : 0;
    st.significant_objects += w[c] > s.significant_threshold ? 1 : 0;
  }
  st.camera_dx = static_cast<float>(2 * gx * ax_to_display);
  st.camera_dy = static_cast<float>(2 * gy * ay_to_display);

  // Clarification 10.
  // v > T_s for a float v and the double T_s is v > t with t the largest
  // float not above T_s (no float lies between them): a float comparison,
  // which vectorises, with the same outcome for every v (NaN included).
  float ts_f = static_cast<float>(s.significant_threshold);
  if (static_cast<double>(ts_f) > s.significant_threshold) ts_f = std::nextafter(ts_f, -std::numeric_limits<float>::infinity());
  int64_t filled = 0;
  if (s.people_cue && people.available())
    people.update(eye[0].y.px.data(), eye[0].u.px.data(), eye[0].v.px.data(), people_map.px.data());
  for (int e = 0; e < eyes; ++e) {
    update_watch(eye[e], e);
    significant_content(eye[e]);
    const float* sig = eye[e].significance.px.data();
    int32_t cnt = 0;
    for (int i = 0; i < n; ++i) cnt += sig[i] > ts_f ? 1 : 0;
    filled += cnt;
  }
  float spread = 0;
  for (int e = 0; e < eyes; ++e) {
    // The top 0.5 %, not the 95th percentile: a few small objects cover
    // less than 5 % of the frame, and then p95 is background.
    const double q[2] = {kUniformTopQuantile, 0.50};
    float p[2];  // top, p50 from one histogram
    analysis::histogram_quantiles(eye[e].saliency.px.data(), n, q, 2, value_hist.data(), p);
    spread = std::max(spread, p[0] - p[1]);
  }
  st.uniform = spread < s.uniform_spread;
  st.filled = static_cast<double>(filled) >= s.filled_fraction * eyes * n;
  st.degenerate = st.uniform || st.filled;

  for (int e = 0; e < eyes; ++e) {
    GridSignificance* o = outs[e];
    boundary_weights(eye[e], o);
    quad_objects(eye[e], e, o);
    o->degenerate = st.degenerate;
    // Keep a copy for the debug overlay (sizes fixed at open: no allocation).
    std::copy(o->left.begin(), o->left.end(), last_grid[e].left.begin());
    std::copy(o->right.begin(), o->right.end(), last_grid[e].right.begin());
    std::copy(o->top.begin(), o->top.end(), last_grid[e].top.begin());
    std::copy(o->bottom.begin(), o->bottom.end(), last_grid[e].bottom.begin());
    std::copy(o->quad_object.begin(), o->quad_object.end(), last_grid[e].quad_object.begin());
    std::copy(o->quad_significance.begin(), o->quad_significance.end(), last_grid[e].quad_significance.begin());
    last_grid[e].degenerate = o->degenerate;
  }

  // This frame enters the ring by a swap: `coarse` takes the oldest slot's
  // buffer, which prepare_eye overwrites with the next frame.
  for (int e = 0; e < eyes; ++e) std::swap(eye[e].coarse.px, eye[e].past[past_head].px);
  past_gx[past_head] = gx, past_gy[past_head] = gy;
  past_head = (past_head + 1) % kMotionSpan;
  past_count = std::min(past_count + 1, kMotionSpan);
  have_prev = true;
  last_frame = frame_index;
  last_stats = st;
  if (stats) *stats = st;
  return Status::ok();
}

}  // namespace sr
