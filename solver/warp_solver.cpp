#include "solver/warp_solver.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>

#include "solver/solver_clones.h"

namespace sr {

namespace {

bool significance_is_finite(const GridSignificance& g) {
  for (float w : g.quad_significance)
    if (!std::isfinite(w)) return false;
  for (const std::vector<float>* lambdas : {&g.left, &g.right, &g.top, &g.bottom})
    for (float l : *lambdas)
      if (std::isnan(l) || l < 0 || (std::isinf(l) && l != kHardBoundary)) return false;
  return true;
}

// Clarification 3: a floating boundary vertex further inside the crop than
// this (shrink-frame pixels) is clamped to the crop edge and the window is
// re-solved; what is left below it is snapped, a sub-millipixel move.
constexpr double kCoverageTol = 1e-3;
// Clarification 4: the two triangles of every quad (split as the renderer
// splits it, along (c,r)-(c+1,r+1)) keep at least this share of the source
// cell's doubled area.
constexpr double kMinAreaShare = 1e-3;
// Output pixels: a floating boundary vertex this close to the crop edge (or
// inside it, by float rounding) is put exactly on it.
constexpr float kSnapPx = 1e-3f;
// Section III-C: clearly significant content (w >= 0.7, above T_s = 0.5)
// further past a crop edge than this (shrink-frame pixels) holds that side
// of its frame. At T_s itself, a region that only just crosses it (a
// corridor's wall at 0.5-0.55, a desk's edge at 0.5-0.65) held its side at
// the crop's edge, and on the corridor clip pulled the floated left side
// back from -150 px to 0 over 26 frames: a pan of a static shot (CCef_T
// -0.07). Content between T_s and 0.7 is still kept clear of the sides by
// Eq. 8's lambda(d).
constexpr float kSignificant = 0.7f;
constexpr double kContentTol = 0.5;
constexpr float kContentBoost = 30, kContentBoostMax = 1e4f;
constexpr int kMaxFoldRepairs = 3;
// Eq. 3's E_z weight of a floating boundary vertex's floating coordinate (x
// of the left and right columns for a narrower target). Eq. 4 gives it k_max,
// which against Eq. 6's beta lambda (~1e-4) froze each side's track: a side
// moved ~0.05 px a frame, so after a fallback, or when content left an edge,
// the boundary took seconds to float again. At this weight a side follows
// the content within a window and still moves smoothly (the Bezier smoothing
// and the jump_px figure of the evaluation watch it).
constexpr double kFloatTimeWeight = 10.0;
constexpr double kFoldStiffening = 10;
// spread_folds() may change the map inside the crop by this much (output
// px), locally, against a fallback that changes the whole frame by the
// difference between the warp and the linear squeeze (tens of pixels). 1 px
// left one soak window of 2419 linear (an interior fold near the left edge,
// spread by 1.16 px); the largest accepted on the reproducers was 0.77 px.
constexpr double kFoldSpreadMaxPx = 2.0;
constexpr int kMaxRounds = 12;
// Fixed mode: the significance centroid track is smoothed by
// min sum (c_f - raw_f)^2 + mu sum (c_{f+1} - c_f)^2 (a tridiagonal solve).
constexpr double kCropSmoothing = 16;
constexpr double kCheckTolerance = 1e-10;
// Output size (px, larger side) up to which the tolerance applies as set;
// larger outputs stop proportionally tighter (WarpSolverSettings::tolerance).
constexpr double kToleranceReferencePx = 640;
constexpr int kCheckBudget = 200000;
constexpr uint8_t kHardStructural = 1, kHardClamp = 2;
// An Eq. 6 weight this large pins its vertex to within 1e-5 px anyway; it is
// held as a hard constraint instead, because as a weight it would only ruin
// the conditioning (clarification 2). Eq. 8 reaches it below d = 4 px.
constexpr float kMaxSoftWeight = 1e8f;

double now_ms() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Fixed-order dot products: four interleaved partial sums, combined in one
// order, so the result does not depend on anything but the data.
double dot(const double* a, const double* b, int n) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    s0 += a[i] * b[i];
    s1 += a[i + 1] * b[i + 1];
    s2 += a[i + 2] * b[i + 2];
    s3 += a[i + 3] * b[i + 3];
  }
  for (; i < n; ++i) s0 += a[i] * b[i];
  return (s0 + s1) + (s2 + s3);
}

}  // namespace

Status WarpSolver::open(const WarpSolverSettings& s) {
  open_ = false;
  const GridSpec& g = s.grid;
  if (g.cols < 1 || g.rows < 1 || g.cols > 1024 || g.rows > 1024)
    return invalid_argument("solver: grid must have 1..1024 cells per axis, got " + std::to_string(g.cols) + "x" +
                            std::to_string(g.rows));
  if (g.source_width <= 0 || g.source_height <= 0 || s.target_width <= 0 || s.target_height <= 0)
    return invalid_argument("solver: source and target sizes must be positive");
  if (s.eyes != 1 && s.eyes != 2) return invalid_argument("solver: eyes must be 1 or 2");
  if (s.window < 1 || s.window > 1000 || s.stride < 1 || s.stride > s.window)
    return invalid_argument("solver: need 1 <= stride <= window <= 1000, got window " + std::to_string(s.window) +
                            " stride " + std::to_string(s.stride));
  if (!(s.alpha >= 0 && s.alpha <= 1) || !(s.k_max > 0))
    return invalid_argument("solver: need 0 <= alpha <= 1 and k_max > 0");
  if (!(s.tolerance > 0 && s.tolerance < 1) || s.max_iterations < 1 || !(s.stop_error_px >= 0))
    return invalid_argument("solver: need 0 < tolerance < 1, max_iterations >= 1 and stop_error_px >= 0");
  if (!(s.fixed_warp_fraction >= 0 && s.fixed_warp_fraction <= 1))
    return invalid_argument("solver: fixed_warp_fraction must be in [0, 1]");
  // beta = 0 would leave a frame with no content (every Eq. 6 weight soft)
  // without an x anchor: a singular system.
  if (!(s.boundary_weight_scale > 0 && s.boundary_weight_scale <= 1e6))
    return invalid_argument("solver: boundary_weight_scale must be in (0, 1e6]");
  s_ = s;
  // The pixel bound of the stopping rule (settings): the error left at a
  // relative tolerance grows with the output size (q^1.5: measured 0.068 px
  // at 1440x1080 with q alone, 0.029 px with q^1.5; docs/SOLVER.md).
  const double tol_scale = std::min(1.0, kToleranceReferencePx / std::max(s.target_width, s.target_height));
  tol_ = s_.tolerance * tol_scale * std::sqrt(tol_scale);
  nc_ = g.cols + 1;
  nr_ = g.rows + 1;
  nv_ = nc_ * nr_;
  nq_ = g.cols * g.rows;
  eyes_ = s.eyes;
  window_ = s.window;
  wsrc_ = g.source_width;
  hsrc_ = g.source_height;
  cw_ = wsrc_ / g.cols;
  ch_ = hsrc_ / g.rows;
  const double tw = s.target_width, th = s.target_height;
  // Clarification 8: a target narrower than the source (tw/th <= W/H) shrinks
  // the width to ws = tw H / th and then scales uniformly by th / H; a wider one
  // shrinks the height. Equal aspects take the first branch with ws = W.
  if (tw * hsrc_ <= th * wsrc_) {
    horizontal_ = true;
    scale_ = th / hsrc_;
    ws_ = tw * hsrc_ / th;
    hs_ = hsrc_;
  } else {
    horizontal_ = false;
    scale_ = tw / wsrc_;
    ws_ = wsrc_;
    hs_ = th * wsrc_ / tw;
  }
  stop_px_ = s.stop_error_px / scale_;  // the estimate is in shrink-frame pixels
  const double src_len = horizontal_ ? wsrc_ : hsrc_, dst_len = horizontal_ ? ws_ : hs_;
  edge_lo_ = 0;
  // kFixed warps with hard boundaries to an intermediate size, then crops.
  edge_hi_ = s.mode == WarpSolverSettings::Mode::kFixed ? dst_len + s.fixed_warp_fraction * (src_len - dst_len)
                                                          : dst_len;

  nx_ = window_ * eyes_ * nv_;
  ny_ = window_ * nv_;
  pad_ = eyes_ * nv_;
  length_ = nx_ + ny_ + 3 * pad_;
  const std::size_t n = static_cast<std::size_t>(length_);
  for (HugePageVector<double>* v : {&w_c_, &w_r_, &w_t_, &w_e_, &diag_, &b_, &free_, &extra_, &fixed_val_, &u_, &r_, &z_,
                                 &p_, &q_, &inv_sqrt_diag_, &u_ref_, &post_, &u_prev_, &u_snap_, &tl_a_, &tl_b_, &tl_c_, &tl_w_,
                                 &edge_w_c_, &edge_w_r_, &lambda_, &lambda_target_, &energy_tmp_})
    v->assign(n, 0.0);
  hard_.assign(n, 0);
  const int max_objects = eyes_ * window_ * nq_ + 1;
  objects_.assign(static_cast<std::size_t>(max_objects) + 1, Object{});
  obj_scratch_.assign(static_cast<std::size_t>(max_objects + 1) * 8, 0.0);
  obj_pull_.assign(4 * static_cast<std::size_t>(nv_ + nc_), 0.0);  // the nc leading zeros of each stay zero
  std::size_t hash_size = 1;
  while (hash_size < static_cast<std::size_t>(2 * max_objects)) hash_size <<= 1;
  hash_key_.assign(hash_size, 0);
  hash_slot_.assign(hash_size, 0);
  hash_gen_.assign(hash_size, 0);
  gen_ = 0;
  quad_slot_.assign(static_cast<std::size_t>(eyes_) * window_ * nq_, 0);
  for (HugePageVector<int32_t>* v : {&rep_id_, &rep_frame_, &rep_eye_, &rep_v_, &rep_dir_, &prev_id_, &prev_frame_,
                                  &prev_eye_, &prev_v_, &prev_dir_})
    v->assign(static_cast<std::size_t>(max_objects), 0);
  edge_obj_c_.assign(n, max_objects);
  edge_obj_r_.assign(n, max_objects);
  for (HugePageVector<int32_t>* v : {&obj_run_c_, &obj_run_r_})
    v->assign(static_cast<std::size_t>(eyes_) * window_ * 2 * (nv_ + 1), 0);
  stiff_.assign(static_cast<std::size_t>(eyes_) * window_ * nq_, 1.0f);
  content_boost_.assign(2 * static_cast<std::size_t>(window_), 1.0f);
  anchor_x_.assign(static_cast<std::size_t>(eyes_) * nv_, 0.0);
  shown_.assign(static_cast<std::size_t>(eyes_) * nv_ * 2, 0.0f);
  shown_crop_.assign(static_cast<std::size_t>(eyes_), 0.0f);
  scratch_mesh_.allocate(nc_ - 1, nr_ - 1);
  has_shown_ = false;
  anchor_y_.assign(static_cast<std::size_t>(nv_), 0.0);
  crop_off_.assign(window_, 0.0);
  crop_raw_.assign(2 * static_cast<std::size_t>(window_), 0.0);
  // Two-level aggregates: about 4 vertices a side, balanced.
  nac_ = std::max(1, (nc_ + 2) / 4);
  nar_ = std::max(1, (nr_ + 2) / 4);
  agg_c_.resize(nc_);
  agg_r_.resize(nr_);
  for (int c = 0; c < nc_; ++c) agg_c_[c] = c * nac_ / nc_;
  for (int r = 0; r < nr_; ++r) agg_r_[r] = r * nar_ / nr_;
  agg_col_start_.assign(static_cast<std::size_t>(nac_) + 1, nc_);
  for (int c = nc_ - 1; c >= 0; --c) agg_col_start_[agg_c_[c]] = c;
  const int per_frame = nac_ * nar_;
  coarse_n_ = 2 * window_ * per_frame;
  coarse_bw_ = per_frame;
  node_agg_.assign(n, -1);
  v_agg_.resize(nv_);
  for (int v = 0; v < nv_; ++v) v_agg_[v] = agg_r_[v / nc_] * nac_ + agg_c_[v % nc_];
  for (int f = 0; f < window_; ++f)
    for (int v = 0; v < nv_; ++v) {
      const int a = agg_r_[v / nc_] * nac_ + agg_c_[v % nc_];
      for (int e = 0; e < eyes_; ++e) node_agg_[x_index(f, e, v)] = f * per_frame + a;
      node_agg_[y_index(f, v)] = (window_ + f) * per_frame + a;
    }
  coarse_band_.assign(static_cast<std::size_t>(coarse_n_) * (coarse_bw_ + 1), 0.0);
  coarse_v_.assign(static_cast<std::size_t>(coarse_n_), 0.0);
  tl_t_.assign(n, 0.0);
  tl_z_.assign(n, 0.0);
  const double sx = horizontal_ ? ws_ / wsrc_ : 1.0, sy = horizontal_ ? 1.0 : hs_ / hsrc_;
  uniform_.assign(n, 0.0);
  for (int f = 0; f < window_; ++f)
    for (int r = 0; r < nr_; ++r)
      for (int c = 0; c < nc_; ++c) {
        const int v = r * nc_ + c;
        for (int e = 0; e < eyes_; ++e) uniform_[x_index(f, e, v)] = wsrc_ * c / (nc_ - 1) * sx;
        uniform_[y_index(f, v)] = hsrc_ * r / (nr_ - 1) * sy;
      }
  frames_ = 0;
  fallback_ = false;
  open_ = true;
  begin_scene();
  return Status::ok();
}

void WarpSolver::begin_scene() {
  has_shown_ = false;  // a cut is a cut: nothing to blend from
  prev_count_ = 0;
  prev_shift_ = 0;
  has_anchor_ = false;
  known_frames_ = 0;
  anchor_crop_ = 0;
}

int WarpSolver::object_find(int32_t id) const {
  const std::size_t mask = hash_key_.size() - 1;
  std::size_t i = (static_cast<uint32_t>(id) * 2654435761u) & mask;
  for (;;) {
    if (hash_gen_[i] != gen_) return -1;
    if (hash_key_[i] == id) return hash_slot_[i];
    i = (i + 1) & mask;
  }
}

int WarpSolver::object_slot(int32_t id) {
  const std::size_t mask = hash_key_.size() - 1;
  std::size_t i = (static_cast<uint32_t>(id) * 2654435761u) & mask;
  for (;;) {
    if (hash_gen_[i] != gen_) {
      hash_gen_[i] = gen_;
      hash_key_[i] = id;
      const int slot = object_count_++;
      hash_slot_[i] = slot;
      Object& o = objects_[slot];
      o = Object{};
      o.id = id;
      o.rep_x = -1;
      o.best_d2 = 1e300;
      return slot;
    }
    if (hash_key_[i] == id) return hash_slot_[i];
    i = (i + 1) & mask;
  }
}

// The uniform scale (the linear method in the shrink frame) for frames
// [f_begin, window).
void WarpSolver::uniform_start(int f_begin) {
  std::copy(uniform_.begin() + x_index(f_begin, 0, 0), uniform_.begin() + x_index(window_, 0, 0),
            u_.begin() + x_index(f_begin, 0, 0));
  std::copy(uniform_.begin() + y_index(f_begin, 0), uniform_.begin() + y_index(window_, 0),
            u_.begin() + y_index(f_begin, 0));
}

// Builds the whole quadratic of Eq. 9 for the current window: objects and
// their representative edges (Eq. 2), the stencil weights (Eq. 3-6), the
// linear term, and the eliminated unknowns (clarification 2).
// Eq. 3's E_z weight of vertex v's z-edges (Eq. 4: k_max on the lateral
// faces of the space-time cube), for its x (y false) or its y. The coordinate
// normal to a face (x on the left and right columns, y on the top and bottom
// rows) has k_max. The coordinate along a face has k_max too, except in a
// window whose fold repairs relaxed it (relax_faces_, set by find_folds()):
// held in time by k_max, the top and bottom rows' x lag a floating boundary
// that retracts and fold the squeezed corner quads beside it (the soak's
// fallbacks, docs/SOLVER.md). Relaxed in every window, warm windows needed
// 50% more iterations (31.4 against 20.9 on the bench); relaxed only at the
// folded vertices, the folds stayed.
double WarpSolver::z_weight(bool y, int v) const {
  const int r = v / nc_, c = v % nc_;
  const bool on_rows = r == 0 || r == nr_ - 1, on_cols = c == 0 || c == nc_ - 1;
  // The floating coordinate normal to a floating face: kFloatTimeWeight.
  if (y ? on_rows : on_cols) return y != horizontal_ ? kFloatTimeWeight : s_.k_max;
  if (!(y ? on_cols : on_rows)) return 1 - s_.alpha;
  return relax_faces_ ? 1 - s_.alpha : s_.k_max;
}

void WarpSolver::assemble(const GridSignificance* const* sig) {
  const double alpha = s_.alpha, kmax = s_.k_max, beta = s_.boundary_weight_scale;
  const int dummy = static_cast<int>(objects_.size()) - 1;
  const int ev = eyes_ * nv_;
  const bool fixed_mode = s_.mode == WarpSolverSettings::Mode::kFixed;

  // ---- Objects: one slot per id seen in the window (quad_object -1 is the
  // background, one more object), and the frames it appears in.
  ++gen_;
  object_count_ = 0;
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      const GridSignificance& gs = *sig[f * eyes_ + e];
      int32_t* qs = &quad_slot_[static_cast<std::size_t>(f * eyes_ + e) * nq_];
      for (int q = 0; q < nq_; ++q) {
        const int slot = object_slot(gs.quad_object[q] < 0 ? -1 : gs.quad_object[q]);
        qs[q] = slot;
        Object& o = objects_[slot];
        if (o.count == 0) o.f_first = f;
        o.f_last = f;
        o.count += 1;
      }
    }
  // The pivot frame of each object's representative edge. The paper takes the
  // edge closest to the centre of the volumetric object; the sliding window
  // only sees a 30-frame slice of it, and a representative edge that changes
  // changes the energy of every frame the windows share (the warm start is
  // then as far off as a cold one: measured 40-80 iterations against 1-12,
  // docs/SOLVER.md). An edge at frame t stays in floor(t / S) + 1 windows,
  // so the pivot is the most central frame of those that live longest: the
  // latest multiple of the stride within the object's frames (or its last
  // frame), moved back to the latest frame that has the object's quads (an
  // object may leave and come back). Spatially it is the edge closest to the
  // object's centre in that frame.
  const int stride = std::max(1, s_.stride);
  for (int o = 0; o < object_count_; ++o) {
    Object& ob = objects_[o];
    ob.pivot_f = ob.f_last - ob.f_last % stride;  // the target; the frame is found below
    if (ob.pivot_f < ob.f_first) ob.pivot_f = ob.f_last;
    ob.sum_t = -1;  // latest frame <= target holding the object
  }
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      const int32_t* qs = &quad_slot_[static_cast<std::size_t>(f * eyes_ + e) * nq_];
      for (int q = 0; q < nq_; ++q) {
        Object& o = objects_[qs[q]];
        if (f <= o.pivot_f) o.sum_t = f;
      }
    }
  for (int o = 0; o < object_count_; ++o) {
    Object& ob = objects_[o];
    ob.pivot_f = static_cast<int>(ob.sum_t);  // >= f_first, which holds the object
    ob.sum_t = 0;
  }
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      const int32_t* qs = &quad_slot_[static_cast<std::size_t>(f * eyes_ + e) * nq_];
      for (int r = 0; r + 1 < nr_; ++r)
        for (int c = 0; c + 1 < nc_; ++c) {
          Object& o = objects_[qs[r * (nc_ - 1) + c]];
          if (o.pivot_f != f) continue;
          o.sum_x += (c + 0.5) * cw_;
          o.sum_y += (r + 0.5) * ch_;
          o.sum_t += 1;
        }
    }
  for (int o = 0; o < object_count_; ++o) {
    Object& ob = objects_[o];
    ob.sum_x /= ob.sum_t;  // sum_t: the object's quads in the pivot frame (> 0)
    ob.sum_y /= ob.sum_t;
    ob.sum_t = ob.pivot_f;
  }

  // ---- Edge owners (clarification 5: the object covering most of the
  // adjacent quads; a 1:1 tie goes to the more significant quad, then to the
  // quad above / left) and the representative edge: the owned edge closest to
  // the object's pivot (centre of the pivot frame, above), first in scan order
  // on ties.
  std::fill(edge_obj_c_.begin(), edge_obj_c_.end(), dummy);
  std::fill(edge_obj_r_.begin(), edge_obj_r_.end(), dummy);
  std::fill(edge_w_c_.begin(), edge_w_c_.end(), 0.0);
  std::fill(edge_w_r_.begin(), edge_w_r_.end(), 0.0);
  const double cell = 0.5 * (cw_ + ch_);
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      const GridSignificance& gs = *sig[f * eyes_ + e];
      const int32_t* qs = &quad_slot_[static_cast<std::size_t>(f * eyes_ + e) * nq_];
      const float* st = &stiff_[static_cast<std::size_t>(f * eyes_ + e) * nq_];
      for (int r = 0; r < nr_; ++r)
        for (int c = 0; c < nc_; ++c) {
          const int n = x_index(f, e, r * nc_ + c);
          for (int dir = 0; dir < 2; ++dir) {
            int qa = -1, qb = -1;  // adjacent quads: above/below (dir 0) or left/right (dir 1)
            bool on_boundary;
            if (dir == 0) {
              if (c + 1 >= nc_) continue;
              if (r > 0) qa = (r - 1) * (nc_ - 1) + c;
              if (r + 1 < nr_) qb = r * (nc_ - 1) + c;
              on_boundary = r == 0 || r == nr_ - 1;
            } else {
              if (r + 1 >= nr_) continue;
              if (c > 0) qa = r * (nc_ - 1) + c - 1;
              if (c + 1 < nc_) qb = r * (nc_ - 1) + c;
              on_boundary = c == 0 || c == nc_ - 1;
            }
            int owner;
            float w, stiff;
            if (qa < 0 || qb < 0) {
              const int q = qa < 0 ? qb : qa;
              owner = qs[q];
              w = gs.quad_significance[q];
              stiff = st[q];
            } else {
              stiff = std::max(st[qa], st[qb]);
              if (qs[qa] == qs[qb]) {
                owner = qs[qa];
                w = std::max(gs.quad_significance[qa], gs.quad_significance[qb]);
              } else if (gs.quad_significance[qb] > gs.quad_significance[qa]) {
                owner = qs[qb];
                w = gs.quad_significance[qb];
              } else {
                owner = qs[qa];
                w = gs.quad_significance[qa];
              }
            }
            // Eq. 4: psi_OP counts fully on boundary edges, alpha inside.
            const double weight = static_cast<double>(w) * (on_boundary ? 1.0 : alpha) * stiff;
            (dir == 0 ? edge_obj_c_ : edge_obj_r_)[n] = owner;
            (dir == 0 ? edge_w_c_ : edge_w_r_)[n] = weight;
            Object& ob = objects_[owner];
            const double mx = (c + (dir == 0 ? 0.5 : 0.0)) * cw_ - ob.sum_x;
            const double my = (r + (dir == 1 ? 0.5 : 0.0)) * ch_ - ob.sum_y;
            const double mt = (f - ob.sum_t) * cell;
            const double d2 = mx * mx + my * my + mt * mt;
            if (d2 < ob.best_d2) {
              ob.best_d2 = d2;
              ob.rep_x = n;
              ob.rep_dir = dir;
            }
          }
        }
    }
  // Keep an object's representative edge from the previous window while it is
  // still in the window and still the object's: the energy of the frames the
  // windows share then stays the same, the warm start stays close, and the
  // object keeps one pivot across windows (still one per window).
  for (int k = 0; k < prev_count_; ++k) {
    const int slot = object_find(prev_id_[k]);
    if (slot < 0) continue;
    const int f = prev_frame_[k] - prev_shift_;
    if (f < 0 || f >= frames_) continue;
    const int n = x_index(f, prev_eye_[k], prev_v_[k]);
    const int dir = prev_dir_[k];
    if ((dir == 0 ? edge_obj_c_ : edge_obj_r_)[n] != slot) continue;
    objects_[slot].rep_x = n;
    objects_[slot].rep_dir = dir;
  }

  // The owners as runs per block (header: obj_run_c_), for apply_objects.
  // The owners are final here (the carried-over edges above change only
  // which edge is C).
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      const int n0 = x_index(f, e, 0);
      const std::size_t b = static_cast<std::size_t>(f * eyes_ + e) * 2 * (nv_ + 1);
      for (int dir = 0; dir < 2; ++dir) {
        const int32_t* own = (dir == 0 ? edge_obj_c_ : edge_obj_r_).data() + n0;
        int32_t* run = (dir == 0 ? obj_run_c_ : obj_run_r_).data() + b;
        int k = 0;
        for (int v = 0; v < nv_; ++v)
          if (v == 0 || own[v] != own[v - 1]) {
            run[2 * k] = v;
            run[2 * k + 1] = own[v];
            ++k;
          }
        run[2 * k] = nv_;
      }
    }

  // Similarities T (clarification 5), from the undeformed edges: an edge along
  // c is (cw, 0), along r (0, ch); T = e_j / C as complex numbers.
  for (int o = 0; o < object_count_; ++o) {
    Object& ob = objects_[o];
    if (ob.rep_x < 0) {
      // An object whose quads lost every edge to their neighbours owns no
      // edge: no Eq. 2 term, no representative edge, nothing to carry over.
      rep_id_[o] = std::numeric_limits<int32_t>::min();
      rep_frame_[o] = rep_eye_[o] = rep_v_[o] = rep_dir_[o] = 0;
      continue;
    }
    if (ob.rep_dir == 0) {
      ob.ph = 1, ob.qh = 0;
      ob.pv = 0, ob.qv = ch_ / cw_;
    } else {
      ob.ph = 0, ob.qh = -cw_ / ch_;
      ob.pv = 1, ob.qv = 0;
    }
    // The representative edge's own term is identically zero: leave it out.
    (ob.rep_dir == 0 ? edge_w_c_ : edge_w_r_)[ob.rep_x] = 0;
    const int local = ob.rep_x - pad_;
    rep_id_[o] = ob.id;
    rep_frame_[o] = local / (eyes_ * nv_);
    rep_eye_[o] = (local / nv_) % eyes_;
    rep_v_[o] = local % nv_;
    rep_dir_[o] = ob.rep_dir;
  }

  // ---- Stencil.
  std::fill(w_c_.begin(), w_c_.end(), 0.0);
  std::fill(w_r_.begin(), w_r_.end(), 0.0);
  std::fill(w_t_.begin(), w_t_.end(), 0.0);
  std::fill(w_e_.begin(), w_e_.end(), 0.0);
  std::fill(extra_.begin(), extra_.end(), 0.0);
  std::fill(b_.begin(), b_.end(), 0.0);
  std::fill(lambda_.begin(), lambda_.end(), 0.0);
  for (int i = 0; i < length_; ++i) hard_[i] &= kHardClamp;
  double* rep_w = &obj_scratch_[0];  // per object: sum of s_j^2 w_j (Eq. 2 expanded on C)
  std::fill(rep_w, rep_w + object_count_, 0.0);
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      const GridSignificance& gs = *sig[f * eyes_ + e];
      const float* st = &stiff_[static_cast<std::size_t>(f * eyes_ + e) * nq_];
      for (int r = 0; r < nr_; ++r)
        for (int c = 0; c < nc_; ++c) {
          const int v = r * nc_ + c;
          const int n = x_index(f, e, v), m = y_index(f, v);
          if (c + 1 < nc_) {
            // Eq. 3 E_x edge: (y_i - y_j)^2; k_max along the top and bottom boundary.
            float stiff = 1;
            if (r > 0) stiff = std::max(stiff, st[(r - 1) * (nc_ - 1) + c]);
            if (r + 1 < nr_) stiff = std::max(stiff, st[r * (nc_ - 1) + c]);
            w_c_[m] += (r == 0 || r == nr_ - 1 ? kmax : 1 - alpha) * stiff;
            // Eq. 2, the local part of ||e_j - T C||^2: w ||e_j||^2.
            w_c_[n] += edge_w_c_[n];
            w_c_[m] += edge_w_c_[n];
            const Object& ob = objects_[edge_obj_c_[n]];
            rep_w[edge_obj_c_[n]] += edge_w_c_[n] * (ob.ph * ob.ph + ob.qh * ob.qh);
          }
          if (r + 1 < nr_) {
            // Eq. 3 E_y edge: (x_i - x_j)^2; k_max along the left and right boundary.
            float stiff = 1;
            if (c > 0) stiff = std::max(stiff, st[r * (nc_ - 1) + c - 1]);
            if (c + 1 < nc_) stiff = std::max(stiff, st[r * (nc_ - 1) + c]);
            w_r_[n] += (c == 0 || c == nc_ - 1 ? kmax : 1 - alpha) * stiff;
            w_r_[n] += edge_w_r_[n];
            w_r_[m] += edge_w_r_[n];
            const Object& ob = objects_[edge_obj_r_[n]];
            rep_w[edge_obj_r_[n]] += edge_w_r_[n] * (ob.pv * ob.pv + ob.qv * ob.qv);
          }
          // Eq. 3 E_z edges, k_max on the lateral faces of the space-time cube
          // (z_weight()); frame 0 is tied to the anchor (the last emitted
          // frame) the same way.
          if (f + 1 < frames_) {
            w_t_[n] += z_weight(false, v);
            w_t_[m] += z_weight(true, v);
          }
          if (f == 0 && has_anchor_) {
            const double wz_x = z_weight(false, v), wz_y = z_weight(true, v);
            extra_[n] += wz_x;
            b_[n] += wz_x * anchor_x_[static_cast<std::size_t>(e) * nv_ + v];
            extra_[m] += wz_y;
            b_[m] += wz_y * anchor_y_[v];
          }
          // Eq. 5 on x; y is one unknown shared by both eyes (clarification 6).
          if (e == 0 && eyes_ == 2) w_e_[n] += 1;
          // Eq. 6 on the shrunk axis; the other pair is fixed (hard).
          if (horizontal_) {
            // Clarification 11: the unshrunk axis keeps its scale. Every y is
            // the source's (the uniform start's), eliminated: Eq. 2's
            // similarity then holds a significant object's width to its
            // height, scale 1, instead of letting it shrink uniformly and
            // pushing the height it lost into a vertical stretch of the rest
            // of its column (the top and bottom rows are fixed). Rows stay
            // level by construction: no vertical disparity.
            hard_[m] |= kHardStructural;
            fixed_val_[m] = uniform_[m];
            if (c == 0 || c == nc_ - 1) {
              const float lambda = c == 0 ? gs.left[r] : gs.right[r];
              const double target = c == 0 ? edge_lo_ : edge_hi_;
              if (fixed_mode || !(lambda < kMaxSoftWeight)) {
                hard_[n] |= kHardStructural;
                fixed_val_[n] = target;
              } else {
                // Eq. 6 scaled by beta (settings: the unit balance with Eq. 2).
                const double wb = beta * lambda * content_boost_[static_cast<std::size_t>(f) * 2 + (c == 0 ? 0 : 1)];
                extra_[n] += wb;
                b_[n] += wb * target;
                lambda_[n] += wb;
                lambda_target_[n] = target;
              }
            }
          } else {
            // The same, transposed: every x is the source's, in both eyes
            // (so Eq. 5 holds exactly and the disparity is the source's).
            hard_[n] |= kHardStructural;
            fixed_val_[n] = uniform_[n];
            if (r == 0 || r == nr_ - 1) {
              // y is shared: the Eq. 6 terms of both eyes add up; hard if either is.
              const float lambda = r == 0 ? gs.top[c] : gs.bottom[c];
              const double target = r == 0 ? edge_lo_ : edge_hi_;
              if (fixed_mode || !(lambda < kMaxSoftWeight)) {
                hard_[m] |= kHardStructural;
                fixed_val_[m] = target;
              } else {
                // Eq. 6 scaled by beta (settings: the unit balance with Eq. 2).
                const double wb = beta * lambda * content_boost_[static_cast<std::size_t>(f) * 2 + (r == 0 ? 0 : 1)];
                extra_[m] += wb;
                b_[m] += wb * target;
                lambda_[m] += wb;
                lambda_target_[m] = target;
              }
            }
          }
        }
    }
  // Eq. 2 expanded on the representative edge: sum_j w_j s_j^2 ||C||^2.
  for (int o = 0; o < object_count_; ++o) {
    const Object& ob = objects_[o];
    if (ob.rep_x < 0) continue;  // owns no edge
    const int n = ob.rep_x;
    const int f = (n - pad_) / ev, v = (n - pad_) % nv_;
    const int m = y_index(f, v);
    (ob.rep_dir == 0 ? w_c_ : w_r_)[n] += rep_w[o];
    (ob.rep_dir == 0 ? w_c_ : w_r_)[m] += rep_w[o];
  }

  // The constant of Eq. 9 (Eq. 6 and anchor terms, sum w t^2), for energy().
  c0_ = 0;
  for (int i = 0; i < length_; ++i) c0_ += lambda_[i] * lambda_target_[i] * lambda_target_[i];
  if (has_anchor_)
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) {
        const double wz_x = z_weight(false, v), wz_y = z_weight(true, v);
        c0_ += wz_x * anchor_x_[static_cast<std::size_t>(e) * nv_ + v] * anchor_x_[static_cast<std::size_t>(e) * nv_ + v];
        c0_ += wz_y * anchor_y_[v] * anchor_y_[v];
      }

  // ---- Diagonal, elimination mask, fixed values.
  const int vstride = eyes_ == 2 ? nv_ : 0;
  for (int i = 0; i < length_; ++i) {
    free_[i] = 0;
    diag_[i] = 0;
    inv_sqrt_diag_[i] = 0;
  }
  for (int f = 0; f < frames_; ++f) {
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) {
        const int n = x_index(f, e, v);
        diag_[n] = w_c_[n] + w_c_[n - 1] + w_r_[n] + w_r_[n - nc_] + w_t_[n] + w_t_[n - ev] + extra_[n];
        if (vstride) diag_[n] += w_e_[n] + w_e_[n - vstride];
      }
    for (int v = 0; v < nv_; ++v) {
      const int m = y_index(f, v);
      diag_[m] = w_c_[m] + w_c_[m - 1] + w_r_[m] + w_r_[m - nc_] + w_t_[m] + w_t_[m - nv_] + extra_[m];
    }
  }
  for (int f = 0; f < frames_; ++f) {
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) {
        const int n = x_index(f, e, v);
        if (hard_[n]) u_[n] = fixed_val_[n];
        free_[n] = hard_[n] ? 0.0 : 1.0;
      }
    for (int v = 0; v < nv_; ++v) {
      const int m = y_index(f, v);
      if (hard_[m]) u_[m] = fixed_val_[m];
      free_[m] = hard_[m] ? 0.0 : 1.0;
    }
  }
  for (int i = 0; i < length_; ++i)
    if (free_[i] != 0) inv_sqrt_diag_[i] = 1.0 / diag_[i];  // holds 1/d: the weights of the stopping norm
}

namespace {

// One block of the stencil product (x or y nodes [n0, n1)): the neighbours at
// fixed offsets +-1 (c), +-nc (r), +-nt (time) and, for x of two eyes, +-ne
// (the other eye). The pads hold zeros, so there are no branches. kResidual:
// out = fr (r - A_s u) instead (the two-level cycle's residuals, one pass).
template <bool kEyes, bool kResidual>
inline void stencil_block(const double* __restrict u, double* __restrict out, const double* __restrict d,
                          const double* __restrict wc, const double* __restrict wr, const double* __restrict wt,
                          const double* __restrict we, const double* __restrict r, const double* __restrict fr,
                          int n0, int n1, int nc, int nt, int ne) {
  for (int n = n0; n < n1; ++n) {
    double s = d[n] * u[n] - (wc[n] * u[n + 1] + wc[n - 1] * u[n - 1]) - (wr[n] * u[n + nc] + wr[n - nc] * u[n - nc]) -
               (wt[n] * u[n + nt] + wt[n - nt] * u[n - nt]);
    if constexpr (kEyes) s -= we[n] * u[n + ne] + we[n - ne] * u[n - ne];
    if constexpr (kResidual)
      out[n] = fr[n] * (r[n] - s);
    else
      out[n] = s;
  }
}

template <bool kResidual>
SR_SOLVER_CLONES void stencil_x2(const double* u, double* out, const double* d, const double* wc, const double* wr,
                                 const double* wt, const double* we, const double* r, const double* fr, int n0, int n1,
                                 int nc, int nt, int ne) {
  stencil_block<true, kResidual>(u, out, d, wc, wr, wt, we, r, fr, n0, n1, nc, nt, ne);
}

template <bool kResidual>
SR_SOLVER_CLONES void stencil_1(const double* u, double* out, const double* d, const double* wc, const double* wr,
                                const double* wt, const double* r, const double* fr, int n0, int n1, int nc, int nt) {
  stencil_block<false, kResidual>(u, out, d, wc, wr, wt, nullptr, r, fr, n0, n1, nc, nt, 0);
}

}  // namespace

// The stencil part: a weighted graph Laplacian plus a diagonal, in one pass
// per block with the neighbours at fixed offsets (the pads hold zeros).
template <bool kResidual>
void WarpSolver::stencil(const double* u, const double* r, double* out) const {
  const int ev = eyes_ * nv_;
  const int x0 = pad_, x1 = pad_ + nx_;
  const double* fr = free_.data();
  if (eyes_ == 2)
    stencil_x2<kResidual>(u, out, diag_.data(), w_c_.data(), w_r_.data(), w_t_.data(), w_e_.data(), r, fr, x0, x1,
                          nc_, ev, nv_);
  else
    stencil_1<kResidual>(u, out, diag_.data(), w_c_.data(), w_r_.data(), w_t_.data(), r, fr, x0, x1, nc_, ev);
  const int y0 = 2 * pad_ + nx_, y1 = y0 + ny_;
  stencil_1<kResidual>(u, out, diag_.data(), w_c_.data(), w_r_.data(), w_t_.data(), r, fr, y0, y1, nc_, nv_);
  for (int i = 0; i < pad_; ++i) {
    out[i] = 0;
    out[x1 + i] = 0;
    out[y1 + i] = 0;
  }
}

void WarpSolver::apply_local(const double* u, double* out) const { stencil<false>(u, nullptr, out); }

// out = fr (r - A_s u): masked residual of the stencil part.
void WarpSolver::local_residual(const double* u, const double* r, double* out) const { stencil<true>(u, r, out); }

namespace {

// The pull form of Eq. 2's scatter for one (frame, eye) block: node v of the
// block receives -h(v-1) - v(v-nc) from the edges ending at it and +h(v) +
// v(v) from the edges starting at it, in that order (which is the order in
// which the edge-by-edge scatter added them). h and v have nc zeros in front
// (no edge ends at the first row); h(v-1) at c = 0 is the previous row's last
// column, whose weight is zero. No dependency between nodes: vectorised.
SR_SOLVER_CLONES void object_pull(double* __restrict ox, double* __restrict oy, const double* __restrict hx,
                                  const double* __restrict hy, const double* __restrict vx,
                                  const double* __restrict vy, int nv, int nc) {
  for (int v = 0; v < nv; ++v) {
    ox[v] = (((ox[v] - vx[v - nc]) - hx[v - 1]) + hx[v]) + vx[v];
    oy[v] = (((oy[v] - vy[v - nc]) - hy[v - 1]) + hy[v]) + vy[v];
  }
}

// Eq. 2's gather over one block, edges along one direction (offset off: 1
// along c, nc along r): slot o of sc (8 doubles per object) accumulates
// sum_j w_j (u(j + off) - u(j)) for x in sc[8 o] and y in sc[8 o + 1], run
// by run (run: the owner list of the block, header obj_run_c_), each run's
// sum in registers.
void gather_runs(double* __restrict sc, const int32_t* __restrict run, const double* __restrict w,
                 const double* __restrict ux, const double* __restrict uy, int off, int nv) {
  for (int k = 0; run[2 * k] < nv; ++k) {
    double* s = sc + 8 * static_cast<std::size_t>(run[2 * k + 1]);
    double gx = s[0], gy = s[1];
    const int v1 = run[2 * k + 2];
    for (int v = run[2 * k]; v < v1; ++v) {
      const double wv = w[v];
      gx += wv * (ux[v + off] - ux[v]);
      gy += wv * (uy[v + off] - uy[v]);
    }
    s[0] = gx;
    s[1] = gy;
  }
}

// Eq. 2's scatter values over one block, one direction: ex[v] = w[v] tc[0],
// ey[v] = w[v] tc[1] with tc = the owner's T C (sc + 8 o + 4 or + 6), run by
// run: a broadcast product per run, vectorised (the per-edge form was one
// indexed read and four scalar stores per vertex, store-bound).
SR_SOLVER_CLONES void scatter_runs(double* __restrict ex, double* __restrict ey, const double* __restrict tc,
                                   const int32_t* __restrict run, const double* __restrict w, int nv) {
  for (int k = 0; run[2 * k] < nv; ++k) {
    const double* t = tc + 8 * static_cast<std::size_t>(run[2 * k + 1]);
    const double tx = t[0], ty = t[1];
    const int v1 = run[2 * k + 2];
    for (int v = run[2 * k]; v < v1; ++v) {
      ex[v] = w[v] * tx;
      ey[v] = w[v] * ty;
    }
  }
}

}  // namespace

// Eq. 2's cross terms -2 w_j e_j' T_j C: per object a rank-4 correction,
// applied as a gather of sum_j w_j e_j over the object's edges, then a
// scatter of w_j T_j C onto them (the edge-loop order is fixed).
void WarpSolver::apply_objects(const double* u, double* out) const {
  const int dummy = static_cast<int>(objects_.size()) - 1;
  double* sc = obj_scratch_.data();
  const int nobj = object_count_;
  for (int o = 0; o < nobj; ++o)
    for (int k = 0; k < 4; ++k) sc[8 * o + k] = 0;
  for (int k = 0; k < 8; ++k) sc[8 * dummy + k] = 0;
  const int nc = nc_;
  // Gather. The runs of edges with one owner (assemble) are summed in
  // registers and stored when the run ends: the same additions in the same
  // order as adding into the slot edge by edge (per slot: frame, eye, then
  // vertex order), without the chain of store-to-load round trips through
  // memory or a branch per edge.
  const std::size_t run_stride = 2 * static_cast<std::size_t>(nv_ + 1);
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      const int n0 = x_index(f, e, 0), m0 = y_index(f, 0);
      const std::size_t b = static_cast<std::size_t>(f * eyes_ + e) * run_stride;
      gather_runs(sc, obj_run_c_.data() + b, edge_w_c_.data() + n0, u + n0, u + m0, 1, nv_);
      gather_runs(sc + 2, obj_run_r_.data() + b, edge_w_r_.data() + n0, u + n0, u + m0, nc, nv_);
    }
  const int ev = eyes_ * nv_;
  for (int o = 0; o < nobj; ++o) {
    const Object& ob = objects_[o];
    double* s = sc + 8 * o;
    if (ob.rep_x < 0) {  // owns no edge: nothing reads its T C
      s[4] = s[5] = s[6] = s[7] = 0;
      continue;
    }
    const int n = ob.rep_x, off = ob.rep_dir == 0 ? 1 : nc;
    const int f = (n - pad_) / ev, v = (n - pad_) % nv_;
    const int m = y_index(f, v);
    const double dx = u[n + off] - u[n], dy = u[m + off] - u[m];
    const double gx = ob.ph * s[0] + ob.qh * s[1] + ob.pv * s[2] + ob.qv * s[3];
    const double gy = -ob.qh * s[0] + ob.ph * s[1] - ob.qv * s[2] + ob.pv * s[3];
    s[4] = ob.ph * dx - ob.qh * dy;  // T_h C
    s[5] = ob.qh * dx + ob.ph * dy;
    s[6] = ob.pv * dx - ob.qv * dy;  // T_v C
    s[7] = ob.qv * dx + ob.pv * dy;
    out[n + off] -= gx;
    out[n] += gx;
    out[m + off] -= gy;
    out[m] += gy;
  }
  // Scatter of w_j T_j C, per block: the edge values first (per run of one
  // owner, a broadcast product), then the pull.
  double* hx = obj_pull_.data() + nc;
  double* hy = hx + (nv_ + nc);
  double* vx = hy + (nv_ + nc);
  double* vy = vx + (nv_ + nc);
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      const int n0 = x_index(f, e, 0), m0 = y_index(f, 0);
      const std::size_t b = static_cast<std::size_t>(f * eyes_ + e) * run_stride;
      scatter_runs(hx, hy, sc + 4, obj_run_c_.data() + b, edge_w_c_.data() + n0, nv_);
      scatter_runs(vx, vy, sc + 6, obj_run_r_.data() + b, edge_w_r_.data() + n0, nv_);
      object_pull(out + n0, out + m0, hx, hy, vx, vy, nv_, nc);
    }
}

void WarpSolver::apply_operator(const double* u, double* out) const {
  apply_local(u, out);
  apply_objects(u, out);
}

// The operator with Eq. 2's cross terms written plainly, edge by edge: the
// gather adds into the owner's slot edge by edge, the scatter adds w_j T_j C
// into both ends of every edge (the order the pull form of apply_objects
// reproduces). The reference for apply_operator (the same bits).
void WarpSolver::apply_operator_reference(const double* u, double* out) const {
  apply_local(u, out);
  const int nobj = static_cast<int>(objects_.size());  // every slot, the dummy included
  std::vector<double> sc(static_cast<std::size_t>(nobj) * 8, 0.0);
  const int nc = nc_, ev = eyes_ * nv_;
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) {
        const int n = x_index(f, e, v), m = y_index(f, v);
        double* h = &sc[8 * static_cast<std::size_t>(edge_obj_c_[n])];
        double* g = &sc[8 * static_cast<std::size_t>(edge_obj_r_[n]) + 2];
        h[0] += edge_w_c_[n] * (u[n + 1] - u[n]);
        h[1] += edge_w_c_[n] * (u[m + 1] - u[m]);
        g[0] += edge_w_r_[n] * (u[n + nc] - u[n]);
        g[1] += edge_w_r_[n] * (u[m + nc] - u[m]);
      }
  for (int o = 0; o < object_count_; ++o) {
    const Object& ob = objects_[o];
    double* s = &sc[8 * static_cast<std::size_t>(o)];
    if (ob.rep_x < 0) {
      s[4] = s[5] = s[6] = s[7] = 0;
      continue;
    }
    const int n = ob.rep_x, off = ob.rep_dir == 0 ? 1 : nc;
    const int m = y_index((n - pad_) / ev, (n - pad_) % nv_);
    const double dx = u[n + off] - u[n], dy = u[m + off] - u[m];
    const double gx = ob.ph * s[0] + ob.qh * s[1] + ob.pv * s[2] + ob.qv * s[3];
    const double gy = -ob.qh * s[0] + ob.ph * s[1] - ob.qv * s[2] + ob.pv * s[3];
    s[4] = ob.ph * dx - ob.qh * dy;
    s[5] = ob.qh * dx + ob.ph * dy;
    s[6] = ob.pv * dx - ob.qv * dy;
    s[7] = ob.qv * dx + ob.pv * dy;
    out[n + off] -= gx;
    out[n] += gx;
    out[m + off] -= gy;
    out[m] += gy;
  }
  for (int o = object_count_; o < nobj; ++o)
    for (int k = 4; k < 8; ++k) sc[8 * static_cast<std::size_t>(o) + k] = 0;
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) {
        const int n = x_index(f, e, v), m = y_index(f, v);
        const double* h = &sc[8 * static_cast<std::size_t>(edge_obj_c_[n]) + 4];
        const double* g = &sc[8 * static_cast<std::size_t>(edge_obj_r_[n]) + 6];
        const double hx = edge_w_c_[n] * h[0], hy = edge_w_c_[n] * h[1];
        const double gx = edge_w_r_[n] * g[0], gy = edge_w_r_[n] * g[1];
        out[n] += hx;
        out[m] += hy;
        if (v + 1 < nv_) {  // the block's last edge value is zero, and its end is in the next block
          out[n + 1] -= hx;
          out[m + 1] -= hy;
        }
        out[n] += gx;
        out[m] += gy;
        if (v + nc < nv_) {
          out[n + nc] -= gx;
          out[m + nc] -= gy;
        }
      }
}

void WarpSolver::apply_masked(const double* u, double* out) const {
  apply_operator(u, out);
  const double* fr = free_.data();
  for (int i = 0; i < length_; ++i) out[i] *= fr[i];
}

double WarpSolver::energy(const double* u) const {
  double* tmp = energy_tmp_.data();
  apply_operator(u, tmp);
  return dot(u, tmp, length_) - 2 * dot(b_.data(), u, length_) + c0_;
}

// Plain reference: every term of Eq. 9 enumerated as w (g'u - t)^2 and
// accumulated into A = sum w g g', b = sum w t g, c0 = sum w t^2.
void WarpSolver::build_reference(Eigen::SparseMatrix<double>* a, Eigen::VectorXd* bvec, double* c0) const {
  std::vector<Eigen::Triplet<double>> trip;
  Eigen::VectorXd b = Eigen::VectorXd::Zero(length_);
  double c = 0;
  auto term = [&](double w, std::initializer_list<std::pair<int, double>> g, double t) {
    if (w == 0) return;
    for (auto [i, gi] : g)
      for (auto [j, gj] : g) trip.emplace_back(i, j, w * gi * gj);
    for (auto [i, gi] : g) b[i] += w * t * gi;
    c += w * t * t;
  };
  const double alpha = s_.alpha, kmax = s_.k_max;
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      const float* st = &stiff_[static_cast<std::size_t>(f * eyes_ + e) * nq_];
      auto stiff_of = [&](int qa, int qb) {
        float s = 1;
        if (qa >= 0) s = std::max(s, st[qa]);
        if (qb >= 0) s = std::max(s, st[qb]);
        return s;
      };
      for (int r = 0; r < nr_; ++r)
        for (int cc = 0; cc < nc_; ++cc) {
          const int v = r * nc_ + cc;
          const int n = x_index(f, e, v), m = y_index(f, v);
          if (cc + 1 < nc_) {
            const float s = stiff_of(r > 0 ? (r - 1) * (nc_ - 1) + cc : -1, r + 1 < nr_ ? r * (nc_ - 1) + cc : -1);
            term((r == 0 || r == nr_ - 1 ? kmax : 1 - alpha) * s, {{m + 1, 1.0}, {m, -1.0}}, 0);
          }
          if (r + 1 < nr_) {
            const float s = stiff_of(cc > 0 ? r * (nc_ - 1) + cc - 1 : -1, cc + 1 < nc_ ? r * (nc_ - 1) + cc : -1);
            term((cc == 0 || cc == nc_ - 1 ? kmax : 1 - alpha) * s, {{n + nc_, 1.0}, {n, -1.0}}, 0);
          }
          if (f + 1 < frames_) {
            term(z_weight(false, v), {{x_index(f + 1, e, v), 1.0}, {n, -1.0}}, 0);
            term(z_weight(true, v), {{y_index(f + 1, v), 1.0}, {m, -1.0}}, 0);
          }
          if (f == 0 && has_anchor_) {
            term(z_weight(false, v), {{n, 1.0}}, anchor_x_[static_cast<std::size_t>(e) * nv_ + v]);
            term(z_weight(true, v), {{m, 1.0}}, anchor_y_[v]);
          }
          if (e == 0 && eyes_ == 2) term(1.0, {{n, 1.0}, {x_index(f, 1, v), -1.0}}, 0);
        }
    }
  // Eq. 6 soft terms, with the weights the assembly took from the significance.
  for (int i = 0; i < length_; ++i)
    if (lambda_[i] != 0) term(lambda_[i], {{i, 1.0}}, lambda_target_[i]);
  // Eq. 2, term by term with the full g of each residual component.
  const int ev = eyes_ * nv_;
  for (int f = 0; f < frames_; ++f)
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) {
        const int n = x_index(f, e, v), m = y_index(f, v);
        for (int dir = 0; dir < 2; ++dir) {
          const double w = dir == 0 ? edge_w_c_[n] : edge_w_r_[n];
          if (w == 0) continue;
          const Object& ob = objects_[dir == 0 ? edge_obj_c_[n] : edge_obj_r_[n]];
          const int off = dir == 0 ? 1 : nc_;
          const double p = dir == 0 ? ob.ph : ob.pv, q = dir == 0 ? ob.qh : ob.qv;
          const int cn = ob.rep_x, coff = ob.rep_dir == 0 ? 1 : nc_;
          const int cm = y_index((cn - pad_) / ev, (cn - pad_) % nv_);
          // r_x = dx_j - (p dCx - q dCy), r_y = dy_j - (q dCx + p dCy)
          term(w, {{n + off, 1.0}, {n, -1.0}, {cn + coff, -p}, {cn, p}, {cm + coff, q}, {cm, -q}}, 0);
          term(w, {{m + off, 1.0}, {m, -1.0}, {cn + coff, -q}, {cn, q}, {cm + coff, -p}, {cm, p}}, 0);
        }
      }
  a->resize(length_, length_);
  a->setFromTriplets(trip.begin(), trip.end());
  *bvec = b;
  *c0 = c;
}


// ---------------------------------------------------------------------------
// The window: rounds of solve, coverage, smoothing and fold checks.

Status WarpSolver::solve(const GridSignificance* const* sig, int frames, WindowReport* report, int emitted) {
  if (!open_) return invalid_argument("solver: solve() before open()");
  if (sig == nullptr || report == nullptr || frames < 1 || frames > window_)
    return invalid_argument("solver: solve() needs 1.." + std::to_string(window_) + " frames");
  for (int i = 0; i < frames * eyes_; ++i) {
    const GridSignificance* g = sig[i];
    if (g == nullptr || static_cast<int>(g->left.size()) != nr_ || static_cast<int>(g->right.size()) != nr_ ||
        static_cast<int>(g->top.size()) != nc_ || static_cast<int>(g->bottom.size()) != nc_ ||
        static_cast<int>(g->quad_object.size()) != nq_ || static_cast<int>(g->quad_significance.size()) != nq_)
      return invalid_argument("solver: significance " + std::to_string(i) + " is not allocated for the grid");
  }
  const double t0 = now_ms();
  *report = WindowReport{};
  frames_ = frames;
  emitted_ = emitted < 0 ? frames : std::min(emitted, frames);
  fallback_ = false;
  info_ = Eigen::Success;
  last_iterations_ = 0;
  last_error_ = 0;
  for (int i = 0; i < frames * eyes_; ++i)
    if (sig[i]->degenerate) {
      make_fallback("degenerate", report);
      report->solve_ms = now_ms() - t0;
      return Status::ok();
    }
  // A NaN or an Inf in the input would either poison CG (caught below) or,
  // where a comparison skips it, be silently read as some other weight:
  // refuse it up front. kHardBoundary (+inf) is the one legal infinity.
  for (int i = 0; i < frames * eyes_; ++i)
    if (!significance_is_finite(*sig[i])) {
      make_fallback("nan", report);
      report->solve_ms = now_ms() - t0;
      return Status::ok();
    }
  // Start: the previous solution shifted (advance() did it), new frames from
  // the last known one; or the uniform scale.
  if (s_.cold_start || known_frames_ <= 0) {
    uniform_start(0);
  } else {
    const int last = std::min(known_frames_, window_) - 1;
    for (int f = last + 1; f < window_; ++f) {
      for (int e = 0; e < eyes_; ++e)
        for (int v = 0; v < nv_; ++v) u_[x_index(f, e, v)] = u_[x_index(last, e, v)];
      for (int v = 0; v < nv_; ++v) u_[y_index(f, v)] = u_[y_index(last, v)];
    }
  }
  std::fill(hard_.begin(), hard_.end(), uint8_t{0});
  std::fill(stiff_.begin(), stiff_.end(), 1.0f);
  relax_faces_ = false;
  std::fill(content_boost_.begin(), content_boost_.end(), 1.0f);
  int total = 0;
  bool ok = false, nan = false;
  const char* reason = "coverage";
  double res = 0;
  for (int round = 0; round < kMaxRounds; ++round) {
    assemble(sig);
    precond_setup();
    bool converged = false;
    total += cg(tol_, stop_px_, s_.max_iterations - total, &res, &nan, &converged);
    report->relative_residual = res;
    if (nan) {
      reason = "nan";
      break;
    }
    if (!converged) {
      reason = "no convergence";
      break;
    }
    int content = 0;
    const int clamped = enforce_coverage(sig, &content);
    if (clamped > 0) {
      report->coverage_repairs += clamped;
      report->content_clamps += content;
      continue;
    }
    smooth_and_snap();
    if (find_folds() > 0) {
      if (report->fold_repairs < kMaxFoldRepairs) {
        ++report->fold_repairs;
        continue;
      }
      // The repairs did not take: spread the folded lines apart where that
      // moves what is shown by at most kFoldSpreadMaxPx, else fall back.
      double visible_px = 0;
      if (!spread_folds(&visible_px) || visible_px > kFoldSpreadMaxPx || find_folds() > 0) {
        reason = "fold";
        break;
      }
      report->fold_spreads = 1;
      report->fold_spread_px = visible_px;
    }
    ok = true;
    break;
  }
  report->iterations = total;
  last_iterations_ = total;
  last_error_ = res;
  if (!ok) {
    info_ = nan ? Eigen::NumericalIssue : Eigen::NoConvergence;
    make_fallback(reason, report);
    report->iterations = total;
    report->relative_residual = res;
    report->solve_ms = now_ms() - t0;
    return Status::ok();
  }
  report->converged = true;
  if (s_.check) {
    // --solver-check: the same final system solved to 1e-10 from here.
    std::copy(u_.begin(), u_.end(), u_prev_.begin());
    double ref_res;
    bool ref_nan;
    bool ref_converged = false;
    cg(kCheckTolerance, 0, kCheckBudget, &ref_res, &ref_nan, &ref_converged);
    double err = 0;
    // Over the emitted frames, what this window shows (the stop estimates
    // the same error; the later frames are solved again before they are shown).
    for (int f = 0; f < emitted_; ++f)
      for (int e = 0; e < eyes_; ++e)
        for (int v = 0; v < nv_; ++v) {
          const double dx = u_[x_index(f, e, v)] - u_prev_[x_index(f, e, v)];
          const double dy = u_[y_index(f, v)] - u_prev_[y_index(f, v)];
          err = std::max(err, std::sqrt(dx * dx + dy * dy) * scale_);
        }
    report->error_px = ref_nan ? std::numeric_limits<double>::infinity() : err;
    std::copy(u_prev_.begin(), u_prev_.end(), u_.begin());
  }
  if (s_.mode == WarpSolverSettings::Mode::kFixed) place_fixed_crops(sig);
  report->solve_ms = now_ms() - t0;
  return Status::ok();
}

void WarpSolver::make_fallback(const char* reason, WindowReport* report) {
  fallback_ = true;
  report->fallback = true;
  report->fallback_reason = reason;
  report->converged = false;
}

// Clarification 3, active set: a floating boundary vertex inside the crop is
// held at the crop edge (eliminated) in the next round.
//
// Section III-C: "warping with content-aware boundary constraints maintains
// high-significance contents within the critical region". Eq. 8 alone does not
// guarantee it: at the default beta a boundary vertex 40 px (640 scale) from
// significant content weighs only ~8.6 beta, and the low-significance gap
// between content and edge is squeezed while the edge floats, so content can
// end up past the crop. So this is an active set too: when a vertex of a
// significant quad (w >= T_s = 0.5, either eye) of frame f lies more than
// kContentTol past a crop edge, the floating boundary on that side of frame f
// (both eyes) is held at the crop edge, which is the fixed-boundary warp there.
int WarpSolver::enforce_coverage(const GridSignificance* const* sig, int* content_clamps) {
  *content_clamps = 0;
  if (s_.mode == WarpSolverSettings::Mode::kFixed) return 0;
  int count = 0;
  auto clamp = [&](int i, bool low_side) {
    if (hard_[i]) return;
    const double edge = low_side ? edge_lo_ : edge_hi_;
    if (low_side ? u_[i] > edge + kCoverageTol : u_[i] < edge - kCoverageTol) {
      hard_[i] |= kHardClamp;
      fixed_val_[i] = edge;
      u_[i] = edge;
      ++count;
    }
  };
  for (int f = 0; f < frames_; ++f) {
    if (horizontal_) {
      for (int e = 0; e < eyes_; ++e)
        for (int r = 0; r < nr_; ++r) {
          clamp(x_index(f, e, r * nc_), true);
          clamp(x_index(f, e, r * nc_ + nc_ - 1), false);
        }
    } else {
      for (int c = 0; c < nc_; ++c) {
        clamp(y_index(f, c), true);
        clamp(y_index(f, (nr_ - 1) * nc_ + c), false);
      }
    }
  }
  // Significant content past the crop: clamp that side of the frame.
  for (int f = 0; f < frames_; ++f) {
    bool past_lo = false, past_hi = false;
    for (int e = 0; e < eyes_; ++e) {
      const GridSignificance& gs = *sig[f * eyes_ + e];
      const GridSignificance& before = *sig[std::max(0, f - 1) * eyes_ + e];
      const GridSignificance& after = *sig[std::min(frames_ - 1, f + 1) * eyes_ + e];
      for (int r = 0; r + 1 < nr_; ++r)
        for (int c = 0; c + 1 < nc_; ++c) {
          // Content that is significant in this frame and in its neighbours
          // in time: a quad that crosses the bound for a frame or two is
          // noise of the significance, and holding a side for it holds that
          // side's boundary track through the window.
          const int q = r * (nc_ - 1) + c;
          if (std::min({gs.quad_significance[q], before.quad_significance[q], after.quad_significance[q]}) < kSignificant)
            continue;
          for (int k = 0; k < 4; ++k) {
            const int v = (r + (k >> 1)) * nc_ + c + (k & 1);
            const double p = horizontal_ ? u_[x_index(f, e, v)] : u_[y_index(f, v)];
            past_lo |= p < edge_lo_ - kContentTol;
            past_hi |= p > edge_hi_ + kContentTol;
          }
        }
    }
    for (int side = 0; side < 2; ++side) {
      if (!(side == 0 ? past_lo : past_hi)) continue;
      // First stiffen that side's Eq. 6 weights (x kContentBoost per round),
      // so the boundary track retracts smoothly through the window; a hard
      // clamp at once forces it back within a frame or two, faster than the
      // squeezed columns beside it follow, and folds the quads between.
      float& boost = content_boost_[static_cast<std::size_t>(f) * 2 + side];
      if (boost < kContentBoostMax) {
        boost *= kContentBoost;
        ++count;
        ++*content_clamps;
        continue;
      }
      const double edge = side == 0 ? edge_lo_ : edge_hi_;
      auto hold = [&](int i) {
        if (hard_[i]) return;
        hard_[i] |= kHardClamp;
        fixed_val_[i] = edge;
        u_[i] = edge;
        ++count;
        ++*content_clamps;
      };
      if (horizontal_) {
        for (int e = 0; e < eyes_; ++e)
          for (int r = 0; r < nr_; ++r) hold(x_index(f, e, r * nc_ + (side == 0 ? 0 : nc_ - 1)));
      } else {
        for (int c = 0; c < nc_; ++c) hold(y_index(f, (side == 0 ? 0 : nr_ - 1) * nc_ + c));
      }
    }
  }
  return count;
}

// Temporal smoothing along the z-edges (end of Section III-B): each vertex
// track is replaced by the piecewise quadratic Bezier curve whose control
// points are the solved positions and whose joints are the z-edge midpoints,
// sampled at the frames: 1/4, 1/2, 1/4. The first frame uses the anchor (the
// last emitted frame) as its predecessor, so the curve continues across
// windows; without one, and at the last frame, the curve is clamped (the end
// point interpolates). Eliminated vertices keep their values. Convex weights
// keep clamped boundaries on the right side of the crop edge.
// No vertical disparity (clarification 6): corresponding
// points of a rectified pair lie on one row, at x and x - d. y is shared by
// the eyes per vertex, but a row whose y varies along x still maps the two
// points to different heights (measured up to 1 px on synthetic clips and
// 3.8 px on real ones). Every emitted row therefore gets one y per frame,
// the mean of its solved y (a fixed summation order): then the output height
// of a point depends on its source height only, and the added vertical
// disparity is exactly 0. The solved u_ keeps the variation (the check
// against the converged solution compares u_); folds and coverage are
// checked on the emitted, levelled positions. For a wider target the
// floating top and bottom rows become straight lines, as the crop's edges
// are.
void WarpSolver::level_rows() {
  if (horizontal_) return;  // every y is eliminated at the source's: already level
  for (int f = 0; f < frames_; ++f)
    for (int r = 0; r < nr_; ++r) {
      double sum = 0;
      for (int c = 0; c < nc_; ++c) sum += post_[y_index(f, r * nc_ + c)];
      const double mean = sum / nc_;
      for (int c = 0; c < nc_; ++c) post_[y_index(f, r * nc_ + c)] = mean;
    }
}

void WarpSolver::smooth_and_snap() {
  const int ev = eyes_ * nv_;
  auto smooth = [&](int i, int step, int f, double anchor) {
    if (hard_[i] || f == frames_ - 1 || (f == 0 && !has_anchor_)) {
      post_[i] = u_[i];
      return;
    }
    const double prev = f == 0 ? anchor : u_[i - step];
    post_[i] = 0.25 * prev + 0.5 * u_[i] + 0.25 * u_[i + step];
  };
  for (int f = 0; f < frames_; ++f) {
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) smooth(x_index(f, e, v), ev, f, anchor_x_[static_cast<std::size_t>(e) * nv_ + v]);
    for (int v = 0; v < nv_; ++v) smooth(y_index(f, v), nv_, f, anchor_y_[v]);
  }
  level_rows();
  if (s_.mode == WarpSolverSettings::Mode::kFixed) return;
  for (int f = 0; f < frames_; ++f) {
    if (horizontal_) {
      for (int e = 0; e < eyes_; ++e)
        for (int r = 0; r < nr_; ++r) {
          double& lo = post_[x_index(f, e, r * nc_)];
          double& hi = post_[x_index(f, e, r * nc_ + nc_ - 1)];
          lo = std::min(lo, edge_lo_);
          hi = std::max(hi, edge_hi_);
        }
    } else {
      for (int c = 0; c < nc_; ++c) {
        double& lo = post_[y_index(f, c)];
        double& hi = post_[y_index(f, (nr_ - 1) * nc_ + c)];
        lo = std::min(lo, edge_lo_);
        hi = std::max(hi, edge_hi_);
      }
    }
  }
}

// Clarification 4 on the emitted positions: both triangles of every quad
// positively oriented with a minimum area. A folded quad gets its bending
// and object weights raised for the next round.
int WarpSolver::find_folds() {
  const double min_cross = kMinAreaShare * cw_ * ch_;
  int folds = 0;
  for (int f = 0; f < emitted_; ++f)
    for (int e = 0; e < eyes_; ++e) {
      float* st = &stiff_[static_cast<std::size_t>(f * eyes_ + e) * nq_];
      for (int r = 0; r + 1 < nr_; ++r)
        for (int c = 0; c + 1 < nc_; ++c) {
          const int v00 = r * nc_ + c, v10 = v00 + 1, v01 = v00 + nc_, v11 = v01 + 1;
          auto X = [&](int v) { return post_[x_index(f, e, v)]; };
          auto Y = [&](int v) { return post_[y_index(f, v)]; };
          const double ax = X(v10) - X(v00), ay = Y(v10) - Y(v00);
          const double bx = X(v11) - X(v00), by = Y(v11) - Y(v00);
          const double cx = X(v01) - X(v00), cy = Y(v01) - Y(v00);
          const double t1 = ax * by - ay * bx, t2 = bx * cy - by * cx;
          if (!(t1 > min_cross) || !(t2 > min_cross)) {
            st[r * (nc_ - 1) + c] *= static_cast<float>(kFoldStiffening);
            ++folds;
            relax_faces_ = true;  // and the faces' vertices move along them freely in time (z_weight())
          }
        }
    }
  return folds;
}

// The last resort of clarification 4, after kMaxFoldRepairs rounds of local
// stiffening, on the emitted frames. With levelled rows (level_rows()) every
// quad has a horizontal top and bottom edge, and its two triangles have the
// doubled areas h (x10 - x00) and h (x11 - x01), h its row spacing: the mesh
// is fold-free exactly when the rows' y increase and, along every row, x
// increases, each by a gap that keeps those areas above kMinAreaShare of a
// cell. The folds the repairs leave sit beside a boundary: in the margin a
// floating boundary has squeezed to cells under a pixel wide, where the
// boundary column retracts faster (Eq. 6, the coverage clamp) than the
// squeezed columns beside it follow, or a corner quad whose boundary vertex
// is held on the crop edge. Pushing the values of each line apart, from its
// middle outward, moves those vertices further out of the crop, where nothing
// is shown; a floating boundary only ever moves outward (coverage holds), a
// hard one (pinned) never moves. *visible_px: how far the map changed inside
// the crop, output pixels. Returns false when a pinned end would have to move.
bool WarpSolver::spread_folds(double* visible_px) {
  const bool fixed_mode = s_.mode == WarpSolverSettings::Mode::kFixed;
  const double min_cross = kMinAreaShare * cw_ * ch_;
  const double row_gap = std::sqrt(kMinAreaShare) * ch_;
  std::copy(post_.begin(), post_.end(), u_prev_.begin());  // the positions before, for *visible_px
  // One line: values p[0], p[step], ... made to increase by >= gap.
  auto spread = [](double* p, int n, int step, double gap, bool pinned) {
    const int mid = n / 2;
    for (int k = mid + 1; k < n; ++k) {
      const double want = p[(k - 1) * step] + gap;
      if (!(p[k * step] >= want)) {
        if (k == n - 1 && pinned) return false;
        p[k * step] = want;
      }
    }
    for (int k = mid - 1; k >= 0; --k) {
      const double want = p[(k + 1) * step] - gap;
      if (!(p[k * step] <= want)) {
        if (k == 0 && pinned) return false;
        p[k * step] = want;
      }
    }
    return true;
  };
  for (int f = 0; f < emitted_; ++f) {
    // Rows (y is one value per row after level_rows(): column 0 carries it).
    if (!spread(&post_[y_index(f, 0)], nr_, nc_, row_gap, horizontal_ || fixed_mode)) return false;
    for (int r = 0; r < nr_; ++r)
      for (int c = 1; c < nc_; ++c) post_[y_index(f, r * nc_ + c)] = post_[y_index(f, r * nc_)];
    // Columns, per eye and row; the gap from the row's smaller spacing.
    for (int r = 0; r < nr_; ++r) {
      const double y = post_[y_index(f, r * nc_)];
      double h = std::numeric_limits<double>::infinity();
      if (r > 0) h = std::min(h, y - post_[y_index(f, (r - 1) * nc_)]);
      if (r + 1 < nr_) h = std::min(h, post_[y_index(f, (r + 1) * nc_)] - y);
      const double gap = 1.01 * min_cross / h;  // 1 % over the bound: rounding
      for (int e = 0; e < eyes_; ++e)
        if (!spread(&post_[x_index(f, e, r * nc_)], nc_, 1, gap, !horizontal_ || fixed_mode)) return false;
    }
  }
  // What is shown changes only inside quads that overlap the crop (before or
  // after), and there by at most the largest move of their four vertices
  // (the map inside a triangle is an affine blend of its vertices).
  const double x0 = horizontal_ ? edge_lo_ : 0, x1 = horizontal_ ? edge_hi_ : ws_;
  const double y0 = horizontal_ ? 0 : edge_lo_, y1 = horizontal_ ? hs_ : edge_hi_;
  double shown_move = 0;
  for (int f = 0; f < emitted_; ++f)
    for (int e = 0; e < eyes_; ++e)
      for (int r = 0; r + 1 < nr_; ++r)
        for (int c = 0; c + 1 < nc_; ++c) {
          double move = 0;
          bool overlaps = false;
          for (const HugePageVector<double>* pos : {&u_prev_, &post_}) {
            double xa = std::numeric_limits<double>::infinity(), xb = -xa, ya = xa, yb = -xa;
            for (int k = 0; k < 4; ++k) {
              const int v = (r + (k >> 1)) * nc_ + c + (k & 1);
              const double x = (*pos)[x_index(f, e, v)], y = (*pos)[y_index(f, v)];
              xa = std::min(xa, x), xb = std::max(xb, x), ya = std::min(ya, y), yb = std::max(yb, y);
              if (pos == &post_)
                move = std::max(move, std::hypot(x - u_prev_[x_index(f, e, v)], y - u_prev_[y_index(f, v)]));
            }
            overlaps |= xa < x1 && xb > x0 && ya < y1 && yb > y0;
          }
          if (overlaps) shown_move = std::max(shown_move, move);
        }
  *visible_px = shown_move * scale_;
  return true;
}

// kFixed (the foil, after Wang et al. 2010): the warp has hard boundaries at
// an intermediate size edge_hi_; each frame then gets a target-size crop
// centred on the significance-weighted centroid of the warped quads (quads
// with w >= T_s = 0.5, both eyes; all quads weighted by w if none), smoothed
// over time by a least-squares track tied to the last emitted crop, and
// clamped inside the warped frame.
void WarpSolver::place_fixed_crops(const GridSignificance* const* sig) {
  const double len = horizontal_ ? ws_ : hs_;
  const double max_off = std::max(0.0, edge_hi_ - len);
  double* raw = crop_raw_.data();
  double* cp = crop_raw_.data() + window_;
  for (int f = 0; f < frames_; ++f) {
    double sw = 0, sp = 0;
    for (int pass = 0; pass < 2 && sw == 0; ++pass)
      for (int e = 0; e < eyes_; ++e) {
        const GridSignificance& gs = *sig[f * eyes_ + e];
        for (int r = 0; r + 1 < nr_; ++r)
          for (int c = 0; c + 1 < nc_; ++c) {
            const int q = r * (nc_ - 1) + c;
            const double w = gs.quad_significance[q];
            if (pass == 0 && w < 0.5) continue;
            const int v = r * nc_ + c;
            double centre;
            if (horizontal_)
              centre = 0.25 * (post_[x_index(f, e, v)] + post_[x_index(f, e, v + 1)] + post_[x_index(f, e, v + nc_)] +
                               post_[x_index(f, e, v + nc_ + 1)]);
            else
              centre = 0.25 * (post_[y_index(f, v)] + post_[y_index(f, v + 1)] + post_[y_index(f, v + nc_)] +
                               post_[y_index(f, v + nc_ + 1)]);
            sw += w;
            sp += w * centre;
          }
      }
    raw[f] = sw > 0 ? sp / sw - 0.5 * len : 0.5 * max_off;
  }
  // Thomas algorithm on (I + mu L) c = raw (+ mu anchor on frame 0).
  const double mu = kCropSmoothing;
  for (int f = 0; f < frames_; ++f) {
    double diag = 1 + mu * ((f > 0 || has_anchor_ ? 1 : 0) + (f + 1 < frames_ ? 1 : 0));
    double rhs = raw[f] + (f == 0 && has_anchor_ ? mu * anchor_crop_ : 0.0);
    if (f > 0) {
      diag -= mu * mu / cp[f - 1];
      rhs += mu * crop_off_[f - 1] / cp[f - 1];
    }
    cp[f] = diag;
    crop_off_[f] = rhs;  // forward-eliminated right-hand side
  }
  for (int f = frames_ - 1; f >= 0; --f) {
    double x = crop_off_[f];
    if (f + 1 < frames_) x += mu * crop_off_[f + 1];
    crop_off_[f] = x / cp[f];
  }
  for (int f = 0; f < frames_; ++f) crop_off_[f] = std::clamp(crop_off_[f], 0.0, max_off);
}

void WarpSolver::get_mesh(int f, int e, WarpMesh* mesh) const {
  if (mesh->cols != nc_ - 1 || mesh->rows != nr_ - 1 || static_cast<int>(mesh->source.size()) != nv_ ||
      static_cast<int>(mesh->output.size()) != nv_)
    mesh->allocate(nc_ - 1, nr_ - 1);
  const Size source{s_.grid.source_width, s_.grid.source_height};
  const Size target{s_.target_width, s_.target_height};
  f = std::clamp(f, 0, std::max(0, frames_ - 1));
  e = std::clamp(e, 0, eyes_ - 1);
  if (fallback_ || frames_ == 0) {
    // make_baseline_mesh(Method::kLinear, ...) lives in sr_runtime, which links
    // this library, not the other way round: the same arithmetic here (x * W'
    // / W on the float source grid), checked equal by tests/test_solver.cpp.
    set_regular_source_grid(source, mesh);
    const double w = source.width, h = source.height, tw = target.width, th = target.height;
    for (std::size_t i = 0; i < mesh->source.size(); ++i)
      mesh->output[i] = Vec2f{static_cast<float>(mesh->source[i].x * tw / w),
                              static_cast<float>(mesh->source[i].y * th / h)};
    mesh->crop = CropWindow{0, 0, target.width, target.height};
    blend_from_shown(f, e, mesh);
    return;
  }
  set_regular_source_grid(source, mesh);
  const bool fixed_mode = s_.mode == WarpSolverSettings::Mode::kFixed;
  const float tw = static_cast<float>(s_.target_width), th = static_cast<float>(s_.target_height);
  const float hi = static_cast<float>(edge_hi_ * scale_);
  for (int r = 0; r < nr_; ++r)
    for (int c = 0; c < nc_; ++c) {
      const int v = r * nc_ + c;
      float x = static_cast<float>(post_[x_index(f, e, v)] * scale_);
      float y = static_cast<float>(post_[y_index(f, v)] * scale_);
      // The hard pair sits exactly on the output edges; a floating boundary
      // never inside the crop (clarification 3, also after float rounding).
      if (horizontal_) {
        if (r == 0) y = 0;
        if (r == nr_ - 1) y = th;
        if (c == 0) x = fixed_mode || x > -kSnapPx ? 0.0f : x;
        if (c == nc_ - 1) x = fixed_mode ? hi : (x < tw + kSnapPx ? tw : x);
      } else {
        if (c == 0) x = 0;
        if (c == nc_ - 1) x = tw;
        if (r == 0) y = fixed_mode || y > -kSnapPx ? 0.0f : y;
        if (r == nr_ - 1) y = fixed_mode ? hi : (y < th + kSnapPx ? th : y);
      }
      mesh->output[v] = Vec2f{x, y};
    }
  mesh->crop = CropWindow{0, 0, s_.target_width, s_.target_height};
  if (fixed_mode) {
    const float off = static_cast<float>(crop_off_[f] * scale_);
    const float limit = std::max(0.0f, hi - (horizontal_ ? tw : th));
    (horizontal_ ? mesh->crop.x : mesh->crop.y) = std::clamp(off, 0.0f, limit);
  }
  blend_from_shown(f, e, mesh);
}

// A switch between a solved window and a linear fallback (either way) would
// jump the picture from one frame to the next by the whole difference of the
// two warps (8-15 px per vertex on real clips). The switch is blended
// instead: the window's frame f shows the last emitted frame moved towards
// its own mesh by (f + 1) / kSwitchBlendFrames, so the move is spread evenly
// over the first kSwitchBlendFrames frames. Both ends cover the crop and
// keep the floating boundaries on the outer side of its edges, and so does
// every convex combination of them (clarification 3). Not across a scene cut.
void WarpSolver::blend_from_shown(int f, int e, WarpMesh* mesh) const {
  if (!has_shown_ || (fallback_ || frames_ == 0) == shown_fallback_ || f >= kSwitchBlendFrames) return;
  const float t = static_cast<float>(f + 1) / static_cast<float>(kSwitchBlendFrames);
  const float* shown = &shown_[static_cast<std::size_t>(e) * nv_ * 2];
  for (int v = 0; v < nv_; ++v) {
    mesh->output[v].x = shown[2 * v] + (mesh->output[v].x - shown[2 * v]) * t;
    mesh->output[v].y = shown[2 * v + 1] + (mesh->output[v].y - shown[2 * v + 1]) * t;
  }
  float& offset = horizontal_ ? mesh->crop.x : mesh->crop.y;
  offset = shown_crop_[e] + (offset - shown_crop_[e]) * t;
}

void WarpSolver::advance(int count) {
  count = std::clamp(count, 0, frames_);
  if (count == 0) return;
  // The last emitted frame as shown (blend_from_shown()). A blend that this
  // window could not finish (it emitted fewer than kSwitchBlendFrames frames)
  // goes on in the next one, from the frame shown last: shown_fallback_
  // keeps the other kind until then.
  const bool current_fallback = fallback_ || frames_ == 0;
  const bool unfinished_blend =
      has_shown_ && current_fallback != shown_fallback_ && count < kSwitchBlendFrames;
  for (int e = 0; e < eyes_; ++e) {
    get_mesh(count - 1, e, &scratch_mesh_);
    float* shown = &shown_[static_cast<std::size_t>(e) * nv_ * 2];
    for (int v = 0; v < nv_; ++v) shown[2 * v] = scratch_mesh_.output[v].x, shown[2 * v + 1] = scratch_mesh_.output[v].y;
    shown_crop_[e] = horizontal_ ? scratch_mesh_.crop.x : scratch_mesh_.crop.y;
  }
  has_shown_ = true;
  if (!unfinished_blend) shown_fallback_ = current_fallback;
  // Representative edges carried to the next window (see assemble()).
  prev_count_ = fallback_ ? 0 : object_count_;
  prev_shift_ = count;
  std::copy(rep_id_.begin(), rep_id_.begin() + prev_count_, prev_id_.begin());
  std::copy(rep_frame_.begin(), rep_frame_.begin() + prev_count_, prev_frame_.begin());
  std::copy(rep_eye_.begin(), rep_eye_.begin() + prev_count_, prev_eye_.begin());
  std::copy(rep_v_.begin(), rep_v_.begin() + prev_count_, prev_v_.begin());
  std::copy(rep_dir_.begin(), rep_dir_.begin() + prev_count_, prev_dir_.begin());
  const int last = count - 1;
  if (fallback_ || frames_ == 0) {
    // The emitted frame was linear: anchor to it; the next window starts cold.
    const double sx = horizontal_ ? ws_ / wsrc_ : 1.0, sy = horizontal_ ? 1.0 : hs_ / hsrc_;
    for (int r = 0; r < nr_; ++r)
      for (int c = 0; c < nc_; ++c) {
        const int v = r * nc_ + c;
        for (int e = 0; e < eyes_; ++e) anchor_x_[static_cast<std::size_t>(e) * nv_ + v] = wsrc_ * c / (nc_ - 1) * sx;
        anchor_y_[v] = hsrc_ * r / (nr_ - 1) * sy;
      }
    anchor_crop_ = 0.5 * std::max(0.0, edge_hi_ - (horizontal_ ? ws_ : hs_));
    known_frames_ = 0;
  } else {
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) anchor_x_[static_cast<std::size_t>(e) * nv_ + v] = post_[x_index(last, e, v)];
    // y: the raw solution, not the emitted rows. Those are levelled
    // (level_rows(): one y per row and frame), a projection the energy does
    // not know; tied to it, the next window's frame 0 started 3-4e-2 off in
    // y (relative scaled residual, real clips: most of the whole warm
    // start's), and CG paid for pulling the warm start level at frame 0 and
    // back again. Emitted frames stay continuous: each is the levelled,
    // smoothed raw track, and the raw track is tied across windows here.
    for (int v = 0; v < nv_; ++v) anchor_y_[v] = u_[y_index(last, v)];
    anchor_crop_ = crop_off_[last];
    // Warm start: the raw solution shifted by `count` frames.
    const int keep = frames_ - count;
    const int ev = eyes_ * nv_;
    std::copy(u_.begin() + x_index(count, 0, 0), u_.begin() + x_index(count, 0, 0) + keep * ev,
              u_.begin() + x_index(0, 0, 0));
    std::copy(u_.begin() + y_index(count, 0), u_.begin() + y_index(count, 0) + keep * nv_,
              u_.begin() + y_index(0, 0));
    known_frames_ = keep;
    if (keep == 0) {  // the whole window was emitted: start the next from its last frame
      std::copy(u_.begin() + x_index(last, 0, 0), u_.begin() + x_index(last, 0, 0) + ev, u_.begin() + x_index(0, 0, 0));
      std::copy(u_.begin() + y_index(last, 0), u_.begin() + y_index(last, 0) + nv_, u_.begin() + y_index(0, 0));
      known_frames_ = 1;
    }
  }
  has_anchor_ = true;
  frames_ -= count;
  fallback_ = false;
}

}  // namespace sr
