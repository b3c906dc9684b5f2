// The conjugate gradient of the warp solver and its preconditioners.
#include <algorithm>
#include <cmath>
#include <vector>

#include "solver/solver_clones.h"
#include "solver/warp_solver.h"

namespace sr {

namespace {

// The error-based stop (WarpSolverSettings::stop_error_px): estimated every
// kErrorStride iterations, and trusted only once the relative residual is
// within kErrorStopMaxResidual of the tolerance (a start still far off can
// move little per iteration and converge slowly: a small step there is not a
// small error).
constexpr int kErrorStride = 6;
constexpr double kErrorStopMaxResidual = 64;

double dot_n(const double* a, const double* b, int n) {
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

// max |a_i - b_i| (order-free, so exact at any vector width).
double max_abs_diff(const double* a, const double* b, int n) {
  double m = 0;
  for (int i = 0; i < n; ++i) m = std::max(m, std::abs(a[i] - b[i]));
  return m;
}

double wnorm2(const double* a, const double* w, int n) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    s0 += a[i] * a[i] * w[i];
    s1 += a[i + 1] * a[i + 1] * w[i + 1];
    s2 += a[i + 2] * a[i + 2] * w[i + 2];
    s3 += a[i + 3] * a[i + 3] * w[i + 3];
  }
  for (; i < n; ++i) s0 += a[i] * a[i] * w[i];
  return (s0 + s1) + (s2 + s3);
}

// z += fr * cv[agg[v]] over one frame block (the coarse correction).
SR_SOLVER_CLONES void prolong_block(double* __restrict z, const double* __restrict fr, const double* __restrict cv,
                                    const int* __restrict agg, int nv) {
  for (int v = 0; v < nv; ++v) z[v] += fr[v] * cv[agg[v]];
}

// q *= fr and the dot product p'q, in the lanes of dot_n (same bits as
// masking first and calling dot_n).
SR_SOLVER_CLONES double mask_dot(double* __restrict q, const double* __restrict fr, const double* __restrict p,
                                 int n) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    q[i] *= fr[i];
    q[i + 1] *= fr[i + 1];
    q[i + 2] *= fr[i + 2];
    q[i + 3] *= fr[i + 3];
    s0 += p[i] * q[i];
    s1 += p[i + 1] * q[i + 1];
    s2 += p[i + 2] * q[i + 2];
    s3 += p[i + 3] * q[i + 3];
  }
  for (; i < n; ++i) {
    q[i] *= fr[i];
    s0 += p[i] * q[i];
  }
  return (s0 + s1) + (s2 + s3);
}

// u += a p, r -= a q, and ||r||^2 weighted by w in the lanes of wnorm2.
SR_SOLVER_CLONES double update_wnorm2(double* __restrict u, double* __restrict r, const double* __restrict p,
                                      const double* __restrict q, double a, const double* __restrict w, int n) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    for (int k = 0; k < 4; ++k) {
      u[i + k] += a * p[i + k];
      r[i + k] -= a * q[i + k];
    }
    s0 += r[i] * r[i] * w[i];
    s1 += r[i + 1] * r[i + 1] * w[i + 1];
    s2 += r[i + 2] * r[i + 2] * w[i + 2];
    s3 += r[i + 3] * r[i + 3] * w[i + 3];
  }
  for (; i < n; ++i) {
    u[i] += a * p[i];
    r[i] -= a * q[i];
    s0 += r[i] * r[i] * w[i];
  }
  return (s0 + s1) + (s2 + s3);
}

// CG's next search direction p = z + beta p (element-wise, cloned).
SR_SOLVER_CLONES void next_direction(double* __restrict p, const double* __restrict z, double beta, int n) {
  for (int i = 0; i < n; ++i) p[i] = z[i] + beta * p[i];
}

// z += z2 and the dot product r'z of the result, in the lanes of dot_n (same
// bits as the two loops one after the other).
SR_SOLVER_CLONES double add_dot(double* __restrict z, const double* __restrict z2, const double* __restrict r,
                                int n) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    z[i] += z2[i];
    z[i + 1] += z2[i + 1];
    z[i + 2] += z2[i + 2];
    z[i + 3] += z2[i + 3];
    s0 += r[i] * z[i];
    s1 += r[i + 1] * z[i + 1];
    s2 += r[i + 2] * z[i + 2];
    s3 += r[i + 3] * z[i + 3];
  }
  for (; i < n; ++i) {
    z[i] += z2[i];
    s0 += r[i] * z[i];
  }
  return (s0 + s1) + (s2 + s3);
}

}  // namespace

// Preconditioned CG on the free unknowns (the eliminated ones stay at their
// values: search directions are zero there, so this is CG on A_ff exactly).
// Stops when ||D^-1/2 r|| <= tol ||D^-1/2 r_uniform||: the Jacobi-scaled
// residual relative to that of the cold start, or (stop_px > 0) when the
// error estimated from the last kErrorStride steps is below stop_px
// (shrink-frame pixels; WarpSolverSettings::stop_error_px). *converged says
// whether either held within the budget. Returns the iterations used.
int WarpSolver::cg(double tol, double stop_px, int budget, double* residual, bool* nan, bool* converged) {
  const int n = length_;
  double* u = u_.data();
  double* r = r_.data();
  double* z = z_.data();
  double* p = p_.data();
  double* q = q_.data();
  const double* b = b_.data();
  const double* fr = free_.data();
  const double* wd = inv_sqrt_diag_.data();
  *nan = false;
  *converged = false;
  // The reference: the residual of the uniform scale on this system. Eq. 6
  // targets are met exactly there, so it measures the interior forces only,
  // not the spread of the boundary weights (which would dominate ||b||).
  const double* uni = uniform_.data();
  for (int i = 0; i < n; ++i) p[i] = fr[i] != 0 ? uni[i] : u[i];
  apply_operator(p, q);
  for (int i = 0; i < n; ++i) z[i] = fr[i] * (b[i] - q[i]);
  double bn2 = wnorm2(z, wd, n);
  // When the uniform scale (nearly) solves the system (an identity target),
  // its residual is rounding noise and a ratio to it means nothing. Floor:
  // the scaled residual of moving every free vertex by 1e-6 px, since
  // ||D^-1/2 A e||^2 ~ sum d_i e_i^2. Far below any real interior force.
  double dsum = 0;
  for (int i = 0; i < n; ++i) dsum += fr[i] * diag_[i];
  bn2 = std::max(bn2, 1e-12 * dsum);
  if (!(bn2 > 0)) bn2 = 1;
  apply_operator(u, q);
  for (int i = 0; i < n; ++i) r[i] = fr[i] * (b[i] - q[i]);
  double res = std::sqrt(wnorm2(r, wd, n) / bn2);
  *residual = res;
  if (!std::isfinite(res)) {
    *nan = true;
    return 0;
  }
  if (res <= tol) {
    *converged = true;
    return 0;
  }
  // The representative edges first (relax_representative_edges()): their
  // residual is the slow part of a warm start, and the cycle does not resolve it.
  relax_representative_edges(r);
  apply_operator(u, q);
  for (int i = 0; i < n; ++i) r[i] = fr[i] * (b[i] - q[i]);
  res = std::sqrt(wnorm2(r, wd, n) / bn2);
  *residual = res;
  if (!std::isfinite(res)) {
    *nan = true;
    return 0;
  }
  if (res <= tol) {
    *converged = true;
    return 0;
  }
  double rz;
  precondition(r, z, &rz);
  for (int i = 0; i < n; ++i) p[i] = z[i];
  int it = 0;
  // The error estimate's moves are those of the emitted frames' unknowns
  // (their x, then their y: two ranges of u). Why: only those frames are
  // shown from this window; the later ones are provisional, solved again by
  // the next windows before they are shown, and their error (largest at the
  // window's end, where the new frames start far off) held every window to
  // the accuracy of frames nobody sees. Over the 22 runs of docs/SOLVER.md
  // ("The stop measures the emitted frames"): 7.5% fewer iterations, the
  // emitted frames' error at most 0.027 px.
  const int x_begin = x_index(0, 0, 0), x_len = emitted_ * eyes_ * nv_;
  const int y_begin = y_index(0, 0), y_len = emitted_ * nv_;
  double* snap = u_snap_.data();
  auto take_snapshot = [&] {
    std::copy(u + x_begin, u + x_begin + x_len, snap + x_begin);
    std::copy(u + y_begin, u + y_begin + y_len, snap + y_begin);
  };
  if (stop_px > 0) take_snapshot();
  double snap_res = res;
  int snap_it = 0;
  while (it < budget) {
    ++it;
    apply_operator(p, q);
    const double pq = mask_dot(q, fr, p, n);  // q = fr A p, pq = p'q
    if (!(pq > 0) || !std::isfinite(pq)) {
      *nan = !std::isfinite(pq);
      break;
    }
    const double a = rz / pq;
    res = std::sqrt(update_wnorm2(u, r, p, q, a, wd, n) / bn2);
    if (!std::isfinite(res)) {
      *nan = true;
      break;
    }
    if (res <= tol) {
      *converged = true;
      break;
    }
    if (stop_px > 0 && it - snap_it == kErrorStride) {
      const double moved = std::max(max_abs_diff(u + x_begin, snap + x_begin, x_len),
                                    max_abs_diff(u + y_begin, snap + y_begin, y_len));
      const double ratio = res / snap_res;
      if (ratio < 1 && res <= kErrorStopMaxResidual * tol && moved * ratio / (1 - ratio) <= stop_px) {
        *converged = true;
        break;
      }
      take_snapshot();
      snap_res = res;
      snap_it = it;
    }
    double rz_new;
    precondition(r, z, &rz_new);
    const double beta = rz_new / rz;
    rz = rz_new;
    next_direction(p, z, beta, n);
  }
  *residual = res;
  return it;
}

// One block Gauss-Seidel step on every object's representative edge C: its
// two vertices' x (the edge's eye) and their shared y, solved against the
// stencil part's 2x2 blocks (x and y do not couple there) with everything
// else held, u += B^-1 r on those unknowns. Why: C carries the stiffness of
// its whole object (w s_j^2 |C|^2 summed over the object's edges, in the
// stencil), while the object's edges are tied to it only through Eq. 2's
// rank-4 cross term, which the two-level cycle leaves out. A warm start's C
// is off by what the window slide changed (the edges of the dropped frames
// no longer pull on it; a new C, one window in four, lies in a new frame
// copied from the last one): its residual was 1e2-1e4 times that of the
// frames around it, and CG needed 50-90 iterations to resolve it through
// the object, against 5-35 otherwise (docs/SOLVER.md, "Third speed
// round"). With the others held, C's block of A is its stencil block up to
// the cross terms of the few edges that share a vertex with C (a sum over
// ~thousands of edges' w s^2 against a handful of w), so the step meets C's
// own balance and CG starts from there. (Measured: the part of the step
// along C, its two vertices moving apart, carries the whole gain; the part
// moving them together alone gains nothing.) Objects whose C share a vertex
// both move from the same r (a Jacobi step between them): rare, and any
// start is a valid CG start.
void WarpSolver::relax_representative_edges(const double* r) {
  double* u = u_.data();
  const double* fr = free_.data();
  const double* d = diag_.data();
  // One 2x2 system [d_a -w; -w d_b] (x or y of the edge's two nodes a, b),
  // unknowns eliminated where fr is 0.
  auto relax_pair = [&](int a, int b, double w) {
    const double fa = fr[a], fb = fr[b];
    if (fa != 0 && fb != 0) {
      const double det = d[a] * d[b] - w * w;
      if (!(det > 0)) return;
      const double da = (d[b] * r[a] + w * r[b]) / det;
      const double db = (w * r[a] + d[a] * r[b]) / det;
      u[a] += da;
      u[b] += db;
    } else if (fa != 0) {
      if (d[a] > 0) u[a] += r[a] / d[a];
    } else if (fb != 0) {
      if (d[b] > 0) u[b] += r[b] / d[b];
    }
  };
  for (int o = 0; o < object_count_; ++o) {
    const Object& ob = objects_[o];
    if (ob.rep_x < 0) continue;  // owns no edge
    const int step = ob.rep_dir ? nc_ : 1;
    const int xa = ob.rep_x, xb = xa + step;
    const int k = xa - pad_, v = k % nv_, f = k / nv_ / eyes_;
    const int ya = y_index(f, v), yb = ya + step;
    relax_pair(xa, xb, ob.rep_dir ? w_r_[xa] : w_c_[xa]);
    relax_pair(ya, yb, ob.rep_dir ? w_r_[ya] : w_c_[ya]);
  }
}

void WarpSolver::precond_setup() {
  if (s_.preconditioner != WarpSolverSettings::Preconditioner::kJacobi) time_line_setup();
  if (s_.preconditioner == WarpSolverSettings::Preconditioner::kTwoLevel) coarse_setup();
}

void WarpSolver::apply_preconditioner(const double* r, double* z) { precondition(r, z, nullptr); }

// z = M^-1 r and, with rz, the dot product r'z in the lanes of dot_n (for
// the two-level cycle fused into its last pass over z).
void WarpSolver::precondition(const double* r, double* z, double* rz) {
  switch (s_.preconditioner) {
    case WarpSolverSettings::Preconditioner::kJacobi: {
      const double* wd = inv_sqrt_diag_.data();
      for (int i = 0; i < length_; ++i) z[i] = r[i] * wd[i];
      if (rz != nullptr) *rz = dot_n(r, z, length_);
      return;
    }
    case WarpSolverSettings::Preconditioner::kTimeLine:
      time_line_apply(r, z);
      if (rz != nullptr) *rz = dot_n(r, z, length_);
      return;
    case WarpSolverSettings::Preconditioner::kTwoLevel: {
      // Symmetric two-level cycle: time-line smoothing, coarse correction on
      // the residual of the stencil part A_s, time-line smoothing again. It is
      // a symmetric positive definite approximation of A_s^-1, which differs
      // from A only by Eq. 2's low-rank object terms that CG resolves itself.
      double* t = tl_t_.data();
      double* cv = coarse_v_.data();
      const double* fr = free_.data();
      time_line_apply(r, z);
      local_residual(z, r, t);  // t = fr (r - A_s z)
      for (int i = 0; i < coarse_n_; ++i) cv[i] = 0;
      // Restriction, per block (the aggregate of vertex v is the same in
      // every frame and eye, v_agg_, offset by the block's first aggregate),
      // each row's run of one aggregate summed in a register: the same
      // additions in the same order as adding into cv node by node in index
      // order. Frames past a short window are skipped: fr is 0 there, so
      // they only added +-0 to a +0.
      const int per_frame = nac_ * nar_;
      for (int f = 0; f < frames_; ++f) {
        for (int e = 0; e < eyes_; ++e) restrict_block(cv + f * per_frame, t + x_index(f, e, 0));
        restrict_block(cv + (window_ + f) * per_frame, t + y_index(f, 0));
      }
      coarse_solve(cv);
      // Prolongation, per frame block, with the same aggregate map.
      for (int f = 0; f < frames_; ++f) {
        for (int e = 0; e < eyes_; ++e) {
          const int n0 = x_index(f, e, 0);
          prolong_block(z + n0, fr + n0, cv + f * per_frame, v_agg_.data(), nv_);
        }
        const int m0 = y_index(f, 0);
        prolong_block(z + m0, fr + m0, cv + (window_ + f) * per_frame, v_agg_.data(), nv_);
      }
      local_residual(z, r, t);
      double* z2 = tl_z_.data();
      time_line_apply(t, z2);
      // z += z2, fused with CG's r'z.
      if (rz != nullptr)
        *rz = add_dot(z, z2, r, length_);
      else
        for (int i = 0; i < length_; ++i) z[i] += z2[i];
      return;
    }
  }
}

// One block's restriction (above): cv (the block's first aggregate) +=
// t over the runs of agg_col_start_ in every row.
void WarpSolver::restrict_block(double* cv, const double* t) const {
  const int* cs = agg_col_start_.data();
  for (int r = 0; r < nr_; ++r) {
    double* cvr = cv + agg_r_[r] * nac_;
    const double* tr = t + r * nc_;
    for (int a = 0; a < nac_; ++a) {
      double acc = cvr[a];
      for (int c = cs[a]; c < cs[a + 1]; ++c) acc += tr[c];
      cvr[a] = acc;
    }
  }
}

namespace {

// Sum of a[k] * b[k] over k = k0..k1-1 in four interleaved partial sums (a
// fixed order; one chain of dependent additions is latency-bound).
inline double dot4(const double* a, const double* b, int k0, int k1) {
  double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  int k = k0;
  for (; k + 4 <= k1; k += 4) {
    s0 += a[k] * b[k];
    s1 += a[k + 1] * b[k + 1];
    s2 += a[k + 2] * b[k + 2];
    s3 += a[k + 3] * b[k + 3];
  }
  for (; k < k1; ++k) s0 += a[k] * b[k];
  return (s0 + s1) + (s2 + s3);
}

// Banded Cholesky in place: band[i*w1 + k] = L(i, i-k). Row i's entries
// L(i, i-bw..i-1) are band[i*w1 + bw..1]: reversed, so the products below
// read both rows from the same end.
void band_cholesky(double* band, int n, int bw) {
  const int w1 = bw + 1;
  for (int j = 0; j < n; ++j) {
    double* lj = band + static_cast<std::size_t>(j) * w1;
    if (!(lj[0] > 0)) {  // an aggregate with no free unknown (or a frame past the window)
      for (int k = 1; k < w1; ++k) lj[k] = 0;
      lj[0] = 1;
    }
    const int lenj = std::min(j, bw);  // L(j, j-lenj) .. L(j, j-1) = lj[lenj] .. lj[1]
    const double djj = lj[0] - dot4(lj + 1, lj + 1, 0, lenj);
    const double ljj = std::sqrt(std::max(djj, 1e-300));
    lj[0] = ljj;
    const int i1 = std::min(n - 1, j + bw);
    for (int i = j + 1; i <= i1; ++i) {
      double* li = band + static_cast<std::size_t>(i) * w1;
      // sum over k = max(0, i-bw) .. j-1 of L(i,k) L(j,k); L(i,k) = li[i-k],
      // L(j,k) = lj[j-k]: with t = j - k = 1..j-max(0,i-bw), li[t + i - j].
      const int len = j - std::max(0, i - bw);
      li[i - j] = (li[i - j] - dot4(li + (i - j) + 1, lj + 1, 0, len)) / ljj;
    }
  }
}

// Column j of band_cholesky above, updating rows j+1 .. min(i_last, j + bw).
inline void band_cholesky_column(double* band, int j, int i_last, int bw) {
  const int w1 = bw + 1;
  double* lj = band + static_cast<std::size_t>(j) * w1;
  if (!(lj[0] > 0)) {
    for (int k = 1; k < w1; ++k) lj[k] = 0;
    lj[0] = 1;
  }
  const int lenj = std::min(j, bw);
  const double djj = lj[0] - dot4(lj + 1, lj + 1, 0, lenj);
  const double ljj = std::sqrt(std::max(djj, 1e-300));
  lj[0] = ljj;
  const int i1 = std::min(i_last, j + bw);
  for (int i = j + 1; i <= i1; ++i) {
    double* li = band + static_cast<std::size_t>(i) * w1;
    const int len = j - std::max(0, i - bw);
    li[i - j] = (li[i - j] - dot4(li + (i - j) + 1, lj + 1, 0, len)) / ljj;
  }
}

// band_cholesky for a matrix of two uncoupled halves [0, h) and [h, 2h) (the
// coarse x and y aggregates: the stencil has no x-y coupling), h >= bw, the
// columns of both halves interleaved: two independent chains of dependent
// square roots, divisions and dot products at once instead of one after the
// other. The same bits as band_cholesky on the whole band: its entries
// coupling the halves are +0 there (zero in A, and every product in their
// sums has a +0 factor), so not writing them leaves the +0 of the assembly,
// and every other entry is computed by the same operations.
void band_cholesky_halves(double* band, int h, int bw) {
  for (int j = 0; j < h; ++j) {
    band_cholesky_column(band, j, h - 1, bw);
    band_cholesky_column(band, h + j, 2 * h - 1, bw);
  }
}

}  // namespace

// Galerkin coarse operator of the stencil part for piecewise-constant
// aggregates over the free unknowns: the coupling of two aggregates is minus
// the sum of the edge weights between them; an aggregate's diagonal is the
// sum of its diagonals minus twice its internal edges. Nearest-neighbour
// boxes, so it is banded with bandwidth one frame of aggregates.
void WarpSolver::coarse_setup() {
  coarse_assemble(coarse_band_.data());
  band_cholesky_halves(coarse_band_.data(), coarse_n_ / 2, coarse_bw_);
}

// The Galerkin band (above) into band, coarse_n_ x (bw + 1), unfactored.
void WarpSolver::coarse_assemble(double* band) const {
  const int bw = coarse_bw_, w1 = bw + 1;
  std::fill(band, band + static_cast<std::size_t>(coarse_n_) * w1, 0.0);
  const double* fr = free_.data();
  const int ev = eyes_ * nv_;
  auto couple = [&](int i, int j, double w) {
    if (w == 0 || fr[i] == 0 || fr[j] == 0) return;
    const int a = node_agg_[i], b = node_agg_[j];
    if (a == b) {
      band[static_cast<std::size_t>(a) * w1] -= 2 * w;
    } else {
      const int hi = std::max(a, b), lo = std::min(a, b);
      band[static_cast<std::size_t>(hi) * w1 + (hi - lo)] -= w;
    }
  };
  for (int f = 0; f < frames_; ++f) {
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) {
        const int n = x_index(f, e, v);
        if (fr[n] == 0) continue;
        band[static_cast<std::size_t>(node_agg_[n]) * w1] += diag_[n];
        couple(n, n + 1, w_c_[n]);
        couple(n, n + nc_, w_r_[n]);
        if (f + 1 < frames_) couple(n, n + ev, w_t_[n]);
        if (e == 0 && eyes_ == 2) couple(n, n + nv_, w_e_[n]);
      }
    for (int v = 0; v < nv_; ++v) {
      const int m = y_index(f, v);
      if (fr[m] == 0) continue;
      band[static_cast<std::size_t>(node_agg_[m]) * w1] += diag_[m];
      couple(m, m + 1, w_c_[m]);
      couple(m, m + nc_, w_r_[m]);
      if (f + 1 < frames_) couple(m, m + nv_, w_t_[m]);
    }
  }
}

namespace {

// The banded triangular solves of the coarse level, L L' x = rhs with
// band[i*w1 + k] = L(i, i-k). Forward: each row's dot product in four
// interleaved partial sums (a fixed order; one chain of dependent additions
// would be latency-bound). Backward by columns of L' (rows of L, contiguous
// in the band): an axpy per unknown, no chain.
SR_SOLVER_CLONES void band_forward(const double* __restrict band, double* __restrict x, int n, int bw) {
  const int w1 = bw + 1;
  for (int i = 0; i < n; ++i) {
    const double* li = band + static_cast<std::size_t>(i) * w1;
    const int len = std::min(i, bw);  // L(i, i-1) .. L(i, i-len)
    const double* xi = x + i;
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    int k = 1;
    for (; k + 3 <= len; k += 4) {
      s0 += li[k] * xi[-k];
      s1 += li[k + 1] * xi[-k - 1];
      s2 += li[k + 2] * xi[-k - 2];
      s3 += li[k + 3] * xi[-k - 3];
    }
    for (; k <= len; ++k) s0 += li[k] * xi[-k];
    x[i] = (x[i] - ((s0 + s1) + (s2 + s3))) / li[0];
  }
}

SR_SOLVER_CLONES void band_backward(const double* __restrict band, double* __restrict x, int n, int bw) {
  const int w1 = bw + 1;
  for (int i = n - 1; i >= 0; --i) {
    const double* li = band + static_cast<std::size_t>(i) * w1;
    const double xi = x[i] / li[0];
    x[i] = xi;
    const int len = std::min(i, bw);
    double* xb = x + i - len;  // x[i-len] .. x[i-1]; li[len] .. li[1]
    for (int k = 0; k < len; ++k) xb[k] -= li[len - k] * xi;
  }
}

// The two solves above for a factor of two uncoupled halves [0, h) and [h, 2h)
// (band_cholesky_halves), the rows of both interleaved: two independent
// recurrences at once (each row's division and sum wait for the rows just
// before it). Same bits as band_forward / band_backward on the whole band:
// forward, the first bw rows of the upper half still sum over the full
// band width in the same lanes, and the entries there coupling the halves
// are +0, so their products are +-0 and leave the sums as they are (whether
// the lower half's x is solved yet or not, as long as it is finite; with a
// NaN or an Inf the cycle is NaN either way); backward, the upper half's
// axpys stop at its first row: the ones dropped only subtracted +-0 from
// the lower half.
SR_SOLVER_CLONES void band_forward_halves(const double* __restrict band, double* __restrict x, int h, int bw) {
  const int w1 = bw + 1;
  auto row = [&](int i) {
    const double* li = band + static_cast<std::size_t>(i) * w1;
    const int len = std::min(i, bw);
    const double* xi = x + i;
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    int k = 1;
    for (; k + 3 <= len; k += 4) {
      s0 += li[k] * xi[-k];
      s1 += li[k + 1] * xi[-k - 1];
      s2 += li[k + 2] * xi[-k - 2];
      s3 += li[k + 3] * xi[-k - 3];
    }
    for (; k <= len; ++k) s0 += li[k] * xi[-k];
    x[i] = (x[i] - ((s0 + s1) + (s2 + s3))) / li[0];
  };
  for (int j = 0; j < h; ++j) {
    row(j);
    row(h + j);
  }
}

SR_SOLVER_CLONES void band_backward_halves(const double* __restrict band, double* __restrict x, int h, int bw) {
  const int w1 = bw + 1;
  auto row = [&](int i, int first) {
    const double* li = band + static_cast<std::size_t>(i) * w1;
    const double xi = x[i] / li[0];
    x[i] = xi;
    const int len = std::min(i - first, bw);
    double* xb = x + i - len;
    for (int k = 0; k < len; ++k) xb[k] -= li[len - k] * xi;
  };
  for (int j = h - 1; j >= 0; --j) {
    row(h + j, h);
    row(j, 0);
  }
}

}  // namespace

void WarpSolver::coarse_solve(double* x) const {
  band_forward_halves(coarse_band_.data(), x, coarse_n_ / 2, coarse_bw_);
  band_backward_halves(coarse_band_.data(), x, coarse_n_ / 2, coarse_bw_);
}

// The coarse level done plainly: the Galerkin band assembled again, factored
// and solved row after row over the whole band (band_cholesky, band_forward,
// band_backward), for the test of the interleaved kernels. Allocates.
void WarpSolver::solve_coarse_reference(double* x) const {
  std::vector<double> band(static_cast<std::size_t>(coarse_n_) * (coarse_bw_ + 1));
  coarse_assemble(band.data());
  band_cholesky(band.data(), coarse_n_, coarse_bw_);
  band_forward(band.data(), x, coarse_n_, coarse_bw_);
  band_backward(band.data(), x, coarse_n_, coarse_bw_);
}

// Time-line preconditioner: for every grid vertex, the exact inverse of the
// part of A along time (Eq. 3 z-edges, the anchor) and across the eyes
// (Eq. 5): a block-tridiagonal system over the window's frames with 2x2 blocks
// (x of both eyes) or scalars (y), factored by block LDL' once per round.
// Eliminated unknowns are identity rows.
void WarpSolver::time_line_setup() {
  const int ev = eyes_ * nv_;
  const double* fr = free_.data();
  const double* d = diag_.data();
  const double* wt = w_t_.data();
  const double* we = w_e_.data();
  for (int f = 0; f < frames_; ++f) {
    for (int v = 0; v < nv_; ++v) {
      const int n0 = x_index(f, 0, v);
      if (eyes_ == 2) {
        const int n1 = n0 + nv_;
        double d0 = fr[n0] != 0 ? d[n0] : 1.0, d1 = fr[n1] != 0 ? d[n1] : 1.0;
        double k = -we[n0] * fr[n0] * fr[n1];
        if (f > 0) {
          const int m0 = n0 - ev, m1 = n1 - ev;
          const double t0 = wt[m0] * fr[m0] * fr[n0], t1 = wt[m1] * fr[m1] * fr[n1];
          d0 -= t0 * t0 * tl_a_[m0];
          d1 -= t1 * t1 * tl_c_[m0];
          k -= t0 * t1 * tl_b_[m0];
        }
        const double det = d0 * d1 - k * k;
        tl_a_[n0] = d1 / det;
        tl_b_[n0] = -k / det;
        tl_c_[n0] = d0 / det;
      } else {
        double d0 = fr[n0] != 0 ? d[n0] : 1.0;
        if (f > 0) {
          const int m0 = n0 - ev;
          const double t0 = wt[m0] * fr[m0] * fr[n0];
          d0 -= t0 * t0 * tl_a_[m0];
        }
        tl_a_[n0] = 1.0 / d0;
      }
    }
    for (int v = 0; v < nv_; ++v) {
      const int m = y_index(f, v);
      double d0 = fr[m] != 0 ? d[m] : 1.0;
      if (f > 0) {
        const int p = m - nv_;
        const double t0 = wt[p] * fr[p] * fr[m];
        d0 -= t0 * t0 * tl_a_[p];
      }
      tl_a_[m] = 1.0 / d0;
    }
  }
  // The apply below reads masked pivots and couplings, so it needs no mask
  // of its own: an eliminated node has zero pivots (its row of the inverse is
  // zero), and a z-edge to or from one has zero coupling. The factorisation
  // above never reads an eliminated node's pivots (its couplings are zero),
  // so masking them afterwards changes nothing else; on free nodes the
  // products by 1.0 are exact, so the bits are those of the masked form.
  for (int f = 0; f < window_; ++f) {
    const int x0 = x_index(f, 0, 0), y0 = y_index(f, 0);
    for (int i = x0; i < x0 + ev; ++i) {
      const bool live = f < frames_;
      tl_w_[i] = live && f + 1 < frames_ ? wt[i] * fr[i] * fr[i + ev] : 0.0;
      if (!live || fr[i] == 0) {
        tl_a_[i] = 0;
        tl_b_[i] = 0;
      }
      if (eyes_ == 2 && (i - x0) < nv_ && (!live || fr[i + nv_] == 0)) {
        tl_c_[i] = 0;
        tl_b_[i] = 0;
      }
    }
    for (int i = y0; i < y0 + nv_; ++i) {
      const bool live = f < frames_;
      tl_w_[i] = live && f + 1 < frames_ ? wt[i] * fr[i] * fr[i + nv_] : 0.0;
      if (!live || fr[i] == 0) tl_a_[i] = 0;
    }
  }
}

namespace {

// Time-line forward and backward sweeps of one frame (the loops over the
// frame's vertices are independent: vectorised; same IEEE operations in every
// clone, no FMA, so every clone gives the same bits). `prev` and `cur` point
// into the same vector one frame apart, never overlapping.
SR_SOLVER_CLONES void tl_forward_x2(const double* __restrict r, const double* __restrict wprev,
                                    const double* __restrict zprev, const double* __restrict a,
                                    const double* __restrict b, const double* __restrict c, double* __restrict z,
                                    int nv, bool first) {
  const double* r1 = r + nv;
  const double* w1 = wprev + nv;
  const double* zp1 = zprev + nv;
  double* z1 = z + nv;
  if (first) {
    for (int v = 0; v < nv; ++v) {
      const double y0 = r[v], y1 = r1[v];
      z[v] = a[v] * y0 + b[v] * y1;
      z1[v] = b[v] * y0 + c[v] * y1;
    }
  } else {
    for (int v = 0; v < nv; ++v) {
      const double y0 = r[v] + wprev[v] * zprev[v], y1 = r1[v] + w1[v] * zp1[v];
      z[v] = a[v] * y0 + b[v] * y1;
      z1[v] = b[v] * y0 + c[v] * y1;
    }
  }
}

SR_SOLVER_CLONES void tl_backward_x2(const double* __restrict w, const double* __restrict znext,
                                     const double* __restrict a, const double* __restrict b,
                                     const double* __restrict c, double* __restrict z, int nv) {
  for (int v = 0; v < nv; ++v) {
    const double s0 = w[v] * znext[v], s1 = w[v + nv] * znext[v + nv];
    z[v] += a[v] * s0 + b[v] * s1;
    z[v + nv] += b[v] * s0 + c[v] * s1;
  }
}

SR_SOLVER_CLONES void tl_forward_1(const double* __restrict r, const double* __restrict wprev,
                                   const double* __restrict zprev, const double* __restrict a, double* __restrict z,
                                   int n, bool first) {
  if (first) {
    for (int v = 0; v < n; ++v) z[v] = a[v] * r[v];
  } else {
    for (int v = 0; v < n; ++v) z[v] = a[v] * (r[v] + wprev[v] * zprev[v]);
  }
}

SR_SOLVER_CLONES void tl_backward_1(const double* __restrict w, const double* __restrict znext,
                                    const double* __restrict a, double* __restrict z, int n) {
  for (int v = 0; v < n; ++v) z[v] += a[v] * (w[v] * znext[v]);
}

}  // namespace

void WarpSolver::time_line_apply(const double* r, double* z) const {
  const int ev = eyes_ * nv_;
  const double* w = tl_w_.data();
  const double* a = tl_a_.data();
  const double* b = tl_b_.data();
  const double* c = tl_c_.data();
  // Only the window's frames are written below: the rest (pads, frames past
  // a short window) must read as zero.
  std::fill(z, z + pad_, 0.0);
  std::fill(z + x_index(frames_, 0, 0), z + y_index(0, 0), 0.0);
  std::fill(z + y_index(frames_, 0), z + length_, 0.0);
  // Forward: w_f = S_f^-1 (r_f + T_{f-1} w_{f-1}), kept in z.
  for (int f = 0; f < frames_; ++f) {
    const int x0 = x_index(f, 0, 0), y0 = y_index(f, 0);
    if (eyes_ == 2)
      tl_forward_x2(r + x0, w + x0 - ev, z + x0 - ev, a + x0, b + x0, c + x0, z + x0, nv_, f == 0);
    else
      tl_forward_1(r + x0, w + x0 - ev, z + x0 - ev, a + x0, z + x0, nv_, f == 0);
    tl_forward_1(r + y0, w + y0 - nv_, z + y0 - nv_, a + y0, z + y0, nv_, f == 0);
  }
  // Backward: z_f = w_f + S_f^-1 T_f z_{f+1}.
  for (int f = frames_ - 2; f >= 0; --f) {
    const int x0 = x_index(f, 0, 0), y0 = y_index(f, 0);
    if (eyes_ == 2)
      tl_backward_x2(w + x0, z + x0 + ev, a + x0, b + x0, c + x0, z + x0, nv_);
    else
      tl_backward_1(w + x0, z + x0 + ev, a + x0, z + x0, nv_);
    tl_backward_1(w + y0, z + y0 + nv_, a + y0, z + y0, nv_);
  }
}

// The matrix the time-line preconditioner inverts, applied plainly (for the
// kernel-versus-reference test).
void WarpSolver::apply_time_line_matrix(const double* z, double* out) const {
  const int ev = eyes_ * nv_;
  const double* fr = free_.data();
  for (int i = 0; i < length_; ++i) out[i] = 0;
  for (int f = 0; f < frames_; ++f) {
    for (int e = 0; e < eyes_; ++e)
      for (int v = 0; v < nv_; ++v) {
        const int n = x_index(f, e, v);
        if (fr[n] == 0) {
          out[n] = z[n];
          continue;
        }
        double s = diag_[n] * z[n];
        if (f > 0) s -= w_t_[n - ev] * fr[n - ev] * z[n - ev];
        if (f + 1 < frames_) s -= w_t_[n] * fr[n + ev] * z[n + ev];
        if (eyes_ == 2) s -= e == 0 ? w_e_[n] * fr[n + nv_] * z[n + nv_] : w_e_[n - nv_] * fr[n - nv_] * z[n - nv_];
        out[n] = s;
      }
    for (int v = 0; v < nv_; ++v) {
      const int m = y_index(f, v);
      if (fr[m] == 0) {
        out[m] = z[m];
        continue;
      }
      double s = diag_[m] * z[m];
      if (f > 0) s -= w_t_[m - nv_] * fr[m - nv_] * z[m - nv_];
      if (f + 1 < frames_) s -= w_t_[m] * fr[m + nv_] * z[m + nv_];
      out[m] = s;
    }
  }
}

// P' A_s P x by its definition: prolong, the stencil product, restrict (for
// the kernel-versus-reference test of the banded Cholesky and its solves).
void WarpSolver::apply_coarse_reference(const double* x, double* out) const {
  std::vector<double> fine(length_, 0.0), prod(length_, 0.0);
  std::vector<int> live(coarse_n_, 0);
  const double* fr = free_.data();
  for (int i = 0; i < length_; ++i)
    if (node_agg_[i] >= 0 && fr[i] != 0) {
      fine[i] = x[node_agg_[i]];
      live[node_agg_[i]] = 1;
    }
  apply_local(fine.data(), prod.data());
  for (int a = 0; a < coarse_n_; ++a) out[a] = live[a] ? 0.0 : x[a];
  for (int i = 0; i < length_; ++i)
    if (node_agg_[i] >= 0 && fr[i] != 0) out[node_agg_[i]] += prod[i];
}

// The plain forms (the code before the kernels above): the time-line
// block-tridiagonal solve with the masks multiplied in, and the cycle with
// separate stencil, residual, restriction and prolongation loops.
void WarpSolver::apply_two_level_reference(const double* r, double* z) const {
  const int n = length_, ev = eyes_ * nv_;
  const double* fr = free_.data();
  const double* wt = w_t_.data();
  const double* a = tl_a_.data();
  const double* b = tl_b_.data();
  const double* c = tl_c_.data();
  auto line = [&](const double* rr, double* zz) {
    for (int i = 0; i < n; ++i) zz[i] = 0;
    for (int f = 0; f < frames_; ++f) {
      for (int v = 0; v < nv_; ++v) {
        const int n0 = x_index(f, 0, v);
        if (eyes_ == 2) {
          const int n1 = n0 + nv_;
          double y0 = rr[n0] * fr[n0], y1 = rr[n1] * fr[n1];
          if (f > 0) {
            y0 += wt[n0 - ev] * fr[n0 - ev] * fr[n0] * zz[n0 - ev];
            y1 += wt[n1 - ev] * fr[n1 - ev] * fr[n1] * zz[n1 - ev];
          }
          zz[n0] = a[n0] * y0 + b[n0] * y1;
          zz[n1] = b[n0] * y0 + c[n0] * y1;
        } else {
          double y0 = rr[n0] * fr[n0];
          if (f > 0) y0 += wt[n0 - ev] * fr[n0 - ev] * fr[n0] * zz[n0 - ev];
          zz[n0] = a[n0] * y0;
        }
      }
      for (int v = 0; v < nv_; ++v) {
        const int m = y_index(f, v);
        double y0 = rr[m] * fr[m];
        if (f > 0) y0 += wt[m - nv_] * fr[m - nv_] * fr[m] * zz[m - nv_];
        zz[m] = a[m] * y0;
      }
    }
    for (int f = frames_ - 2; f >= 0; --f) {
      for (int v = 0; v < nv_; ++v) {
        const int n0 = x_index(f, 0, v);
        if (eyes_ == 2) {
          const int n1 = n0 + nv_;
          const double s0 = wt[n0] * fr[n0] * fr[n0 + ev] * zz[n0 + ev];
          const double s1 = wt[n1] * fr[n1] * fr[n1 + ev] * zz[n1 + ev];
          zz[n0] += a[n0] * s0 + b[n0] * s1;
          zz[n1] += b[n0] * s0 + c[n0] * s1;
        } else {
          zz[n0] += a[n0] * (wt[n0] * fr[n0] * fr[n0 + ev] * zz[n0 + ev]);
        }
      }
      for (int v = 0; v < nv_; ++v) {
        const int m = y_index(f, v);
        zz[m] += a[m] * (wt[m] * fr[m] * fr[m + nv_] * zz[m + nv_]);
      }
    }
    for (int i = 0; i < n; ++i) zz[i] *= fr[i];
  };
  std::vector<double> t(n), z2(n), cv(coarse_n_, 0.0);
  line(r, z);
  apply_local(z, t.data());
  for (int i = 0; i < n; ++i)
    if (node_agg_[i] >= 0) cv[node_agg_[i]] += fr[i] * (r[i] - t[i]);
  coarse_solve(cv.data());
  for (int i = 0; i < n; ++i)
    if (node_agg_[i] >= 0) z[i] += fr[i] * cv[node_agg_[i]];
  apply_local(z, t.data());
  for (int i = 0; i < n; ++i) t[i] = fr[i] * (r[i] - t[i]);
  line(t.data(), z2.data());
  for (int i = 0; i < n; ++i) z[i] += z2[i];
}

}  // namespace sr
