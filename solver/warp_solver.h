#pragma once
// The volumetric warp of Lin et al. (Section III-B, Eq. 2-6 minimised as
// Eq. 9) over a sliding window of W frames, both eyes, solved by our own
// preconditioned conjugate gradient. docs/SOLVER.md describes the energy as
// implemented, the unknown layout, the eliminations and the preconditioner.
//
// Coordinates: display pixels of one eye (platform/mesh.h). Internally the
// solver works in the "shrink frame": the source eye with only the shrunk axis
// changed (ALGORITHM.md clarification 8: a target of another aspect is a
// shrink of one axis, then a uniform scale s); get_mesh() applies s.
//
// Memory: open() sizes everything; solve(), advance(), begin_scene() and
// get_mesh() (on an allocated mesh) never allocate (tests/test_solver.cpp
// counts operator new). Thread safety: none; one solver per thread.
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "platform/huge_pages.h"
#include "platform/mesh.h"
#include "platform/status.h"
#include "solver/grid_significance.h"

namespace sr {

struct WarpSolverSettings {
  GridSpec grid;  // cells over the source eye, display pixels
  int target_width = 0, target_height = 0;  // output eye, display pixels (critical region [0,W'] x [0,H'])
  int eyes = 2;                             // 1 for mono
  int window = 30, stride = 8;              // W and S (ALGORITHM.md clarification 7)
  enum class Mode { kFloating, kFixed } mode = Mode::kFloating;
  double alpha = 0.5, k_max = 100;  // Eq. 4
  // Stopping rule, two tests; CG stops at the first that holds.
  // (1) The residual floor: the Jacobi-scaled residual ||D^-1/2 (b - A x)||
  // relative to that of the uniform scale (the cold start), D = diag A, over
  // the free unknowns, falls below tolerance * q^1.5, q = min(1, 640 /
  // max(target_width, target_height)). The measure is relative, and the
  // uniform scale's residual grows with the frame, so the error it leaves in
  // output pixels grows with the output size: the factor keeps the pixel
  // bound above 640 px (docs/SOLVER.md).
  // (2) The error estimate: every 6 iterations, the largest vertex move over
  // them, m, and the residual's ratio over them, g (a proxy for the error's
  // decay): the error left is about m g / (1 - g) (CG's error is the sum of
  // the steps still to come, decaying geometrically), in output pixels; below
  // stop_error_px, with the residual within 64x of the floor, the window
  // stops. m is over the vertices of the frames solve() emits, not the whole
  // window: the later ones are solved again before they are shown
  // (docs/SOLVER.md, "The stop measures the emitted frames").
  // Why both: a relative residual does not say pixels. A single relative
  // rule (2.5e-5) left errors from 0.0004 px (a real office clip) to 0.059 px
  // (a fast synthetic pan, over the 0.05 bound), so most windows ran too long
  // and a few stopped too early (docs/SOLVER.md, "Error-based stop").
  // stop_error_px = 0 leaves the floor alone (--solver-check's reference).
  double tolerance = 6.25e-6;
  double stop_error_px = 0.015;
  int max_iterations = 1000;  // CG iterations per window, summed over active-set and repair rounds
  bool cold_start = false;   // --solver-cold: every window starts from the uniform scale (anchor kept)
  bool check = false;        // --solver-check: also solve to 1e-10 and report error_px
  // The preconditioner, so tests and benchmarks can compare them. kTwoLevel
  // is the shipped one.
  enum class Preconditioner { kJacobi, kTimeLine, kTwoLevel } preconditioner = Preconditioner::kTwoLevel;
  // kFixed only: the hard-boundary warp goes to this fraction of the way from
  // the source size to the target size on the shrunk axis; a target-size crop
  // placed by significance is then cut out of it (docs/SOLVER.md).
  double fixed_warp_fraction = 0.5;
  // beta: every finite Eq. 6 weight enters the energy as beta * lambda (hard
  // ones, kHardBoundary or lambda >= 1e8, stay eliminated; the 1e8 test is on
  // the unscaled lambda). Units: Eq. 8's lambda tends to 1 far from content
  // and Eq. 6 charges it once per boundary vertex for that vertex's whole
  // displacement (px^2); Eq. 2 charges w alpha in [0.05, 0.5] per edge for
  // the change of that edge (px^2), and with the unshrunk axis held at the
  // source's scale (clarification 11) every quad that is squeezed pays for
  // it. Floating a side out by d costs beta lambda d^2 per vertex of the
  // side; squeezing the interior by the same d costs roughly w alpha
  // (d ch / W)^2 per vertical edge. At 1e-4 a side far from significant
  // content floats most of the width cut (a corridor shot with a person in
  // the middle: the sides go out by 75-150 px of 160 at 640 -> 480), and
  // near content lambda(d) grows fast (185 at d = 20 px, 4e5 at 10 px), so
  // those vertices hold; content that still reaches the crop's edge is held
  // by an active set (docs/SOLVER.md). Smaller values turn the method into a
  // crop wherever the significance misses an object (1e-5 cut two parked
  // cars of a street still); larger ones squeeze the interior, the people in
  // it too. Dimensionless and resolution-free (both terms are px^2), tuned
  // for the grid of ALGORITHM.md (about 32 x 18 cells).
  double boundary_weight_scale = 1e-4;
};

struct WindowReport {
  bool fallback = false;            // the window was replaced by the linear method
  const char* fallback_reason = "";  // static string: "degenerate", "no convergence", "nan", "fold", "coverage"
  bool converged = false;
  int iterations = 0;               // CG iterations, all rounds
  double relative_residual = 0;     // of the last round, the stopping measure above (before the size factor)
  int fold_repairs = 0;             // rounds that stiffened folded quads
  // 1 when the folds left after the repairs were spread apart instead of
  // falling back (spread_folds()), with how far that changed the map inside
  // the crop, in output pixels (at most kFoldSpreadMaxPx = 2, else the
  // window falls back).
  int fold_spreads = 0;
  double fold_spread_px = 0;
  int coverage_repairs = 0;         // boundary vertices clamped to the crop edge (clarification 3)
  // Rounds x sides where significant content (w >= T_s) had left the crop
  // (Section III-C's promise): that side's Eq. 6 weights were raised (x30 per
  // round, then a clamp to the edge). Included in coverage_repairs.
  int content_clamps = 0;
  double error_px = 0;              // with check: max vertex distance to the converged solution, emitted frames
  double solve_ms = 0;
};

class WarpSolver {
 public:
  WarpSolver() = default;
  WarpSolver(const WarpSolver&) = delete;
  WarpSolver& operator=(const WarpSolver&) = delete;

  // Checks the settings and allocates everything (stencil, work vectors,
  // object tables). kInvalidArgument on bad settings.
  Status open(const WarpSolverSettings& settings);
  // The next window starts cold from the uniform scale, nothing anchored.
  void begin_scene();
  // Solves the current window of `frames` frames (1..window). sig[f * eyes + e]
  // is frame f of the window, eye e, each allocated for settings.grid; the
  // pointers are only read during the call. A failed window is not an error:
  // it falls back to linear and says so in *report. kInvalidArgument only for
  // bad arguments. No allocation. `emitted`: how many of the window's first
  // frames the caller will take from it before advance() (-1: all). The no-fold
  // guarantee (clarification 4) is checked, and repaired, on those: the later
  // frames are provisional, solved again by the next windows before they are
  // shown, and a fold there (a boundary that has just started to retract at
  // the window's end) is not worth a repair round or a fallback.
  Status solve(const GridSignificance* const* sig, int frames, WindowReport* report, int emitted = -1);
  // Window frame f (0..frames-1), eye e, as a mesh: source = the regular grid
  // over the source eye, output = solved vertices in the warped frame, crop =
  // {0, 0, W', H'} for kFloating, a per-frame crop for kFixed; the linear
  // baseline mesh on a fallback window. `mesh` should be allocated for the grid
  // (otherwise it is allocated here, once).
  void get_mesh(int f, int e, WarpMesh* mesh) const;
  // Frames [0, count) are final. The next window's frame 0 is today's frame
  // `count`; frame count-1 (x as emitted, y as solved: the emitted rows are
  // levelled) becomes the anchor the next window's first frame is tied to by
  // an Eq. 3 z-edge; the warm start is the solution shifted by `count`, new
  // frames filled from the last known one.
  void advance(int count);

  // Telemetry of the last CG solve, in the shape of Eigen's iterative solvers.
  Eigen::ComputationInfo info() const { return info_; }
  int iterations() const { return last_iterations_; }
  double error() const { return last_error_; }

  // ---- For tests and benchmarks (the kernels and their plain references) ----
  // Unknown vector length (padded layout, docs/SOLVER.md).
  int vector_length() const { return length_; }
  // out = A u (matrix-free stencil + object terms), not masked.
  void apply_operator(const double* u, double* out) const;
  // The same product with Eq. 2's gather and scatter written edge by edge
  // (the plain reference of apply_operator's run-length kernels: the same
  // bits). Allocates.
  void apply_operator_reference(const double* u, double* out) const;
  // The same operator assembled as a sparse matrix term by term (allocates),
  // with b and the constant c0 so that energy(u) = u'Au - 2b'u + c0.
  void build_reference(Eigen::SparseMatrix<double>* a, Eigen::VectorXd* b, double* c0) const;
  // Eq. 9 evaluated as u'Au - 2b'u + c0 with the fast operator.
  double energy(const double* u) const;
  const double* solution() const { return u_.data(); }
  const double* rhs() const { return b_.data(); }
  const double* free_mask() const { return free_.data(); }
  // z = M^-1 r with the configured preconditioner, and, for the test, the
  // product of the matrix that preconditioner inverts exactly (time-line).
  void apply_preconditioner(const double* r, double* z);
  void apply_time_line_matrix(const double* z, double* out) const;
  // The two-level coarse level: its size, the banded Cholesky solve in place,
  // and, plainly, the matrix it inverts: P' A_s P over the free unknowns
  // (P: piecewise constant on the aggregates), identity rows for aggregates
  // without a free unknown. Allocates (test only).
  int coarse_size() const { return coarse_n_; }
  void solve_coarse(double* x) const { coarse_solve(x); }
  // The same solve done plainly: the band assembled again, factored and
  // solved row by row over the whole band, not as two interleaved halves
  // (the reference for solve_coarse: the same bits). Allocates.
  void solve_coarse_reference(double* x) const;
  void apply_coarse_reference(const double* x, double* out) const;
  // The two-level cycle written plainly (masks multiplied in, no fused or
  // vectorised kernels): the reference for apply_preconditioner. Allocates.
  void apply_two_level_reference(const double* r, double* z) const;
  // Index of vertex v of window frame f, eye e: x and y in the vector.
  int x_index(int f, int e, int v) const { return pad_ + (f * eyes_ + e) * nv_ + v; }
  int y_index(int f, int v) const { return 2 * pad_ + nx_ + f * nv_ + v; }
  bool horizontal() const { return horizontal_; }
  double shrink_width() const { return ws_; }
  double shrink_height() const { return hs_; }

 private:
  void assemble(const GridSignificance* const* sig);
  void uniform_start(int f_begin);
  int cg(double tolerance, double stop_px, int budget, double* residual, bool* nan, bool* converged);
  void relax_representative_edges(const double* r);  // u += B^-1 r on every C's unknowns (warp_cg.cpp)
  void precond_setup();
  void precondition(const double* r, double* z, double* rz);  // z = M^-1 r; with rz also r'z
  void restrict_block(double* cv, const double* t) const;
  void time_line_setup();
  void time_line_apply(const double* r, double* z) const;
  void coarse_setup();
  void coarse_assemble(double* band) const;
  void coarse_solve(double* rc) const;
  int coarse_index(int i) const;  // aggregate of node i (padded index), -1 if none
  void apply_local(const double* u, double* out) const;
  void local_residual(const double* u, const double* r, double* out) const;  // fr (r - A_s u)
  template <bool kResidual>
  void stencil(const double* u, const double* r, double* out) const;
  void apply_objects(const double* u, double* out) const;
  void apply_masked(const double* u, double* out) const;
  int enforce_coverage(const GridSignificance* const* sig, int* content_clamps);
  int find_folds();
  double z_weight(bool y, int v) const;
  bool spread_folds(double* visible_px);
  void level_rows();
  void smooth_and_snap();
  void place_fixed_crops(const GridSignificance* const* sig);
  void make_fallback(const char* reason, WindowReport* report);
  void blend_from_shown(int f, int e, WarpMesh* mesh) const;
  int object_slot(int32_t id);
  int object_find(int32_t id) const;

  WarpSolverSettings s_;
  bool open_ = false;
  // Geometry.
  int nc_ = 0, nr_ = 0, nv_ = 0, nq_ = 0, eyes_ = 2, window_ = 0;
  int nx_ = 0, ny_ = 0, pad_ = 0, length_ = 0;
  bool horizontal_ = true;      // the width shrinks (else the height)
  double scale_ = 1;            // uniform scale from the shrink frame to the output
  double ws_ = 0, hs_ = 0;      // shrink-frame size: the critical region before the scale
  double wsrc_ = 0, hsrc_ = 0;  // source eye
  double cw_ = 0, ch_ = 0;      // source cell size
  double edge_lo_ = 0, edge_hi_ = 0;  // boundary targets on the floating axis (0 and ws_ or hs_)

  // Window state.
  int frames_ = 0;  // frames of the current window
  int emitted_ = 0;  // of them, the first frames the caller takes (solve())
  bool fallback_ = false;
  bool has_anchor_ = false;
  int known_frames_ = 0;  // frames of u_ holding a usable warm start
  HugePageVector<double> anchor_x_, anchor_y_;  // eye-major x, then y, of the last emitted frame
  // The last emitted frame as get_mesh() gave it (output pixels, per eye
  // x, y per vertex, and the crop offset on the shrunk axis), and whether it
  // was the linear fallback: a switch is blended from it (blend_from_shown()).
  static constexpr int kSwitchBlendFrames = 8;
  HugePageVector<float> shown_, shown_crop_;
  bool has_shown_ = false, shown_fallback_ = false;
  WarpMesh scratch_mesh_;

  // Stencil (padded index space): for each node the coupling to its +1 (c),
  // +nc (r), +time and (x only) +eye neighbour; diag; linear term b; free mask.
  HugePageVector<double> w_c_, w_r_, w_t_, w_e_, diag_, b_, free_, extra_;
  HugePageVector<double> lambda_, lambda_target_;  // Eq. 6 weights and targets (for the reference)
  HugePageVector<uint8_t> hard_;     // eliminated: hard boundary, fixed pair, clamp
  HugePageVector<double> fixed_val_;  // value of eliminated nodes
  HugePageVector<float> stiff_;       // per (frame, eye, quad) fold-repair multiplier
  bool relax_faces_ = false;        // a fold repair relaxed the z-edges along the faces (z_weight())
  HugePageVector<float> content_boost_;  // per (frame, low/high side): Eq. 6 multiplier while content is past the crop

  // Objects of the window (Eq. 2).
  struct Object {
    int32_t id;
    double sum_x, sum_y, sum_t, count;  // pivot: centre (x, y) and frame (t); count of quads in the window
    int f_first, f_last, pivot_f;       // frames of the window the object appears in; the pivot frame
    int rep_x;         // x index of the representative edge's first vertex
    int rep_dir;       // 0: along c (+1), 1: along r (+nc)
    double best_d2;
    double ph, qh, pv, qv;  // T for edges along c and along r: [p -q; q p]
  };
  HugePageVector<Object> objects_;
  int object_count_ = 0;
  HugePageVector<int32_t> hash_key_, hash_slot_;
  HugePageVector<uint32_t> hash_gen_;
  uint32_t gen_ = 0;
  HugePageVector<int32_t> quad_slot_;           // per (frame, eye, quad)
  // Representative edges of this window by slot, and of the previous window.
  HugePageVector<int32_t> rep_id_, rep_frame_, rep_eye_, rep_v_, rep_dir_;
  HugePageVector<int32_t> prev_id_, prev_frame_, prev_eye_, prev_v_, prev_dir_;
  int prev_count_ = 0, prev_shift_ = 0;
  HugePageVector<int32_t> edge_obj_c_, edge_obj_r_;  // per x node: owner of the edge to +1 / +nc (dummy slot if none)
  // The same owners as runs, per (frame, eye) block b: run k of the edges
  // along c covers vertices [obj_run_c_[o + 2k], obj_run_c_[o + 2k + 2]) and
  // belongs to obj_run_c_[o + 2k + 1], o = b * 2 (nv + 1); a run ends where
  // the owner changes, the list with v = nv. Likewise along r. Built by
  // assemble(), read by apply_objects() (the scatter of w_j T_j C as
  // broadcast products, vectorised, instead of one indexed read per edge).
  HugePageVector<int32_t> obj_run_c_, obj_run_r_;
  HugePageVector<double> edge_w_c_, edge_w_r_;  // Eq. 2 weight of that edge (Eq. 4 factor included, 0 for C)
  double c0_ = 0;
  mutable HugePageVector<double> energy_tmp_;
  // Product scratch, per object slot (+ the dummy).
  mutable HugePageVector<double> obj_scratch_;
  // Eq. 2 scatter scratch: per (frame, eye) block the four edge values per
  // vertex (x and y of T_h C and T_v C times w), each after nc zeros.
  mutable HugePageVector<double> obj_pull_;

  // CG vectors.
  HugePageVector<double> uniform_;  // the uniform scale, every frame of the window
  HugePageVector<double> u_, r_, z_, p_, q_, inv_sqrt_diag_, u_ref_, post_, u_prev_, u_snap_;
  // Time-line preconditioner: per node the factored 2x2 (x) or scalar (y) pivots.
  // tl_w_: the z-edge coupling to the next frame, zero if either end is eliminated.
  HugePageVector<double> tl_a_, tl_b_, tl_c_, tl_w_;
  // Two-level preconditioner: aggregates of about 4x4 vertices per frame (x:
  // both eyes together), the Galerkin coarse operator in band storage,
  // factored by banded Cholesky.
  HugePageVector<int> agg_c_, agg_r_, node_agg_, v_agg_;  // v_agg_: aggregate of vertex v within its frame
  HugePageVector<int> agg_col_start_;  // first column of each column aggregate, then nc (agg_c_ is monotone)
  int nac_ = 0, nar_ = 0, coarse_n_ = 0, coarse_bw_ = 0;
  HugePageVector<double> coarse_band_, coarse_v_, tl_t_, tl_z_;
  // Fixed mode: per frame crop offset on the shrunk axis (shrink frame).
  HugePageVector<double> crop_off_, crop_raw_;
  double anchor_crop_ = 0;

  double tol_ = 0;  // tolerance with the output-size factor (settings)
  double stop_px_ = 0;  // stop_error_px in shrink-frame pixels
  Eigen::ComputationInfo info_ = Eigen::Success;
  int last_iterations_ = 0;
  double last_error_ = 0;
};

}  // namespace sr
