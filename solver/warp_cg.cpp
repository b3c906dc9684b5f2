// The conjugate gradient of the warp solver and its preconditioners.
#include <algorithm>
#include <cmath>

#include "solver/warp_solver.h"

namespace sr {

namespace {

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

}  // namespace

// Preconditioned CG on the free unknowns (the eliminated ones stay at their
// values: search directions are zero there, so this is CG on A_ff exactly).
// Stops when ||D^-1/2 r|| <= tol ||D^-1/2 r_uniform||: the Jacobi-scaled
// residual relative to that of the cold start. Returns the iterations used.
int WarpSolver::cg(double tol, int budget, double* residual, bool* nan) {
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
  if (res <= tol) return 0;
  apply_preconditioner(r, z);
  double rz = dot_n(r, z, n);
  for (int i = 0; i < n; ++i) p[i] = z[i];
  int it = 0;
  while (it < budget) {
    ++it;
    apply_masked(p, q);
    const double pq = dot_n(p, q, n);
    if (!(pq > 0) || !std::isfinite(pq)) {
      *nan = !std::isfinite(pq);
      break;
    }
    const double a = rz / pq;
    for (int i = 0; i < n; ++i) {
      u[i] += a * p[i];
      r[i] -= a * q[i];
    }
    res = std::sqrt(wnorm2(r, wd, n) / bn2);
    if (!std::isfinite(res)) {
      *nan = true;
      break;
    }
    if (res <= tol) break;
    apply_preconditioner(r, z);
    const double rz_new = dot_n(r, z, n);
    const double beta = rz_new / rz;
    rz = rz_new;
    for (int i = 0; i < n; ++i) p[i] = z[i] + beta * p[i];
  }
  *residual = res;
  return it;
}

void WarpSolver::precond_setup() {
  if (s_.preconditioner != WarpSolverSettings::Preconditioner::kJacobi) time_line_setup();
  if (s_.preconditioner == WarpSolverSettings::Preconditioner::kTwoLevel) coarse_setup();
}

void WarpSolver::apply_preconditioner(const double* r, double* z) {
  switch (s_.preconditioner) {
    case WarpSolverSettings::Preconditioner::kJacobi: {
      const double* wd = inv_sqrt_diag_.data();
      for (int i = 0; i < length_; ++i) z[i] = r[i] * wd[i];
      return;
    }
    case WarpSolverSettings::Preconditioner::kTimeLine:
      time_line_apply(r, z);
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
      apply_local(z, t);
      for (int i = 0; i < coarse_n_; ++i) cv[i] = 0;
      for (int i = 0; i < length_; ++i)
        if (node_agg_[i] >= 0) cv[node_agg_[i]] += fr[i] * (r[i] - t[i]);
      coarse_solve(cv);
      for (int i = 0; i < length_; ++i)
        if (node_agg_[i] >= 0) z[i] += fr[i] * cv[node_agg_[i]];
      apply_local(z, t);
      for (int i = 0; i < length_; ++i) t[i] = fr[i] * (r[i] - t[i]);
      double* z2 = tl_z_.data();
      time_line_apply(t, z2);
      for (int i = 0; i < length_; ++i) z[i] += z2[i];
      return;
    }
  }
}

// Galerkin coarse operator of the stencil part for piecewise-constant
// aggregates over the free unknowns: the coupling of two aggregates is minus
// the sum of the edge weights between them; an aggregate's diagonal is the
// sum of its diagonals minus twice its internal edges. Nearest-neighbour
// boxes, so it is banded with bandwidth one frame of aggregates.
void WarpSolver::coarse_setup() {
  const int bw = coarse_bw_, w1 = bw + 1;
  double* band = coarse_band_.data();
  std::fill(coarse_band_.begin(), coarse_band_.begin() + static_cast<std::size_t>(coarse_n_) * w1, 0.0);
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
  // Banded Cholesky in place: band[i*w1 + k] = L(i, i-k).
  for (int j = 0; j < coarse_n_; ++j) {
    double* lj = band + static_cast<std::size_t>(j) * w1;
    if (!(lj[0] > 0)) {  // an aggregate with no free unknown (or a frame past the window)
      for (int k = 1; k < w1; ++k) lj[k] = 0;
      lj[0] = 1;
    }
    double djj = lj[0];
    const int k0 = std::max(0, j - bw);
    for (int k = k0; k < j; ++k) djj -= lj[j - k] * lj[j - k];
    const double ljj = std::sqrt(std::max(djj, 1e-300));
    lj[0] = ljj;
    const int i1 = std::min(coarse_n_ - 1, j + bw);
    for (int i = j + 1; i <= i1; ++i) {
      double* li = band + static_cast<std::size_t>(i) * w1;
      double sum = li[i - j];
      const int kk0 = std::max(0, i - bw);
      for (int k = kk0; k < j; ++k) sum -= li[i - k] * lj[j - k];
      li[i - j] = sum / ljj;
    }
  }
}

void WarpSolver::coarse_solve(double* x) const {
  const int bw = coarse_bw_, w1 = bw + 1;
  const double* band = coarse_band_.data();
  for (int i = 0; i < coarse_n_; ++i) {
    const double* li = band + static_cast<std::size_t>(i) * w1;
    double s = x[i];
    for (int k = std::max(0, i - bw); k < i; ++k) s -= li[i - k] * x[k];
    x[i] = s / li[0];
  }
  for (int i = coarse_n_ - 1; i >= 0; --i) {
    double s = x[i];
    const int k1 = std::min(coarse_n_ - 1, i + bw);
    for (int k = i + 1; k <= k1; ++k) s -= band[static_cast<std::size_t>(k) * w1 + (k - i)] * x[k];
    x[i] = s / band[static_cast<std::size_t>(i) * w1];
  }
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
}

void WarpSolver::time_line_apply(const double* r, double* z) const {
  const int ev = eyes_ * nv_;
  const double* fr = free_.data();
  const double* wt = w_t_.data();
  const double* a = tl_a_.data();
  const double* b = tl_b_.data();
  const double* c = tl_c_.data();
  for (int i = 0; i < length_; ++i) z[i] = 0;
  // Forward: w_f = S_f^-1 (r_f + T_{f-1} w_{f-1}), kept in z.
  for (int f = 0; f < frames_; ++f) {
    const int x0 = x_index(f, 0, 0);
    if (eyes_ == 2) {
      for (int v = 0; v < nv_; ++v) {
        const int n0 = x0 + v, n1 = n0 + nv_;
        double y0 = r[n0] * fr[n0], y1 = r[n1] * fr[n1];
        if (f > 0) {
          y0 += wt[n0 - ev] * fr[n0 - ev] * fr[n0] * z[n0 - ev];
          y1 += wt[n1 - ev] * fr[n1 - ev] * fr[n1] * z[n1 - ev];
        }
        z[n0] = a[n0] * y0 + b[n0] * y1;
        z[n1] = b[n0] * y0 + c[n0] * y1;
      }
    } else {
      for (int v = 0; v < nv_; ++v) {
        const int n0 = x0 + v;
        double y0 = r[n0] * fr[n0];
        if (f > 0) y0 += wt[n0 - ev] * fr[n0 - ev] * fr[n0] * z[n0 - ev];
        z[n0] = a[n0] * y0;
      }
    }
    const int y0i = y_index(f, 0);
    for (int v = 0; v < nv_; ++v) {
      const int m = y0i + v;
      double y0 = r[m] * fr[m];
      if (f > 0) y0 += wt[m - nv_] * fr[m - nv_] * fr[m] * z[m - nv_];
      z[m] = a[m] * y0;
    }
  }
  // Backward: z_f = w_f + S_f^-1 T_f z_{f+1}.
  for (int f = frames_ - 2; f >= 0; --f) {
    const int x0 = x_index(f, 0, 0);
    if (eyes_ == 2) {
      for (int v = 0; v < nv_; ++v) {
        const int n0 = x0 + v, n1 = n0 + nv_;
        const double s0 = wt[n0] * fr[n0] * fr[n0 + ev] * z[n0 + ev];
        const double s1 = wt[n1] * fr[n1] * fr[n1 + ev] * z[n1 + ev];
        z[n0] += a[n0] * s0 + b[n0] * s1;
        z[n1] += b[n0] * s0 + c[n0] * s1;
      }
    } else {
      for (int v = 0; v < nv_; ++v) {
        const int n0 = x0 + v;
        z[n0] += a[n0] * (wt[n0] * fr[n0] * fr[n0 + ev] * z[n0 + ev]);
      }
    }
    const int y0i = y_index(f, 0);
    for (int v = 0; v < nv_; ++v) {
      const int m = y0i + v;
      z[m] += a[m] * (wt[m] * fr[m] * fr[m + nv_] * z[m + nv_]);
    }
  }
  for (int i = 0; i < length_; ++i) z[i] *= fr[i];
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

}  // namespace sr
