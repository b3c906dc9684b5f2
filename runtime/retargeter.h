#pragma once
// The retargeting core a player embeds: decoded eye pairs in, retargeted and
// packed frames out, with "feed me / drain me" on both sides (the shape of
// dav1d_send_data / dav1d_get_picture).
//
//   Retargeter r;  r.open(settings);
//   loop: r.input_slot(&l, &r) -> kAgain means pull first; write the eyes;
//         r.commit_input(pts);
//         while (r.pull(&frame, &pts).is_ok()) show(frame);
//   r.flush(); drain pull() until kEof.
//
// Baseline methods (linear, crop, letterbox) emit a frame as soon as it is
// committed. The warp methods (floating, fixed) analyse each frame when it is
// committed (significance stage), detect scene cuts, and solve a window of W
// frames once W are held (ALGORITHM.md, clarification 7): the first S frames
// of the window are then final and can be pulled, the solver slides by S.
// A scene cut, or flush(), solves what is held as the scene's last window.
// So a frame waits at most W - 1 commits: latency_frames() (W + S with the
// analysis thread of threads = 2, whose ring holds S more frames).
//
// Memory: every buffer (the input ring of W + 1 frame pairs, + S with
// threads = 2, their
// significance and meshes, the output eyes and the packed output) is
// allocated in open(); commit and pull never allocate (tests/test_alloc.cpp).
// Thread safety: one thread at a time calls it. With threads = 2 it renders
// eye 1 on a thread of its own, analyses the committed frames on another and
// solves the windows on a third (runtime/sequence_worker.h), each in order:
// the same bits.
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "platform/stereo_layout.h"
#include "runtime/analysis/significance.h"
#include "runtime/anaglyph.h"
#include "platform/image.h"
#include "platform/mesh.h"
#include "runtime/methods.h"
#include "runtime/out_layout.h"
#include "runtime/render.h"
#include "runtime/sequence_worker.h"
#include "runtime/scene_cut.h"
#include "platform/status.h"
#include "solver/grid_significance.h"
#include "solver/warp_solver.h"

namespace sr {

struct RetargetSettings {
  int eyes = 2;                   // 1 for a mono source
  EyeGeometry source_eye;         // stored and display size of each source eye
  Size target_eye_display;        // per-eye output, display geometry
  Method method = Method::kLinear;
  OutLayout out_layout = OutLayout::kSame;
  StereoLayout same_layout = StereoLayout::kSbs;  // what kSame resolves to
  int grid_cols = 0, grid_rows = 0;               // 0: default_grid()
  double frame_rate = 30;                         // frames per second (--protect times)
  // Warp methods only.
  int window = 30, stride = 8;                    // W and S
  bool solver_cold = false;                       // --solver-cold
  bool solver_check = false;                      // --solver-check
  int analysis_long_side = 320;
  std::vector<ProtectRegion> protect;
  std::string debug_dir;                          // --debug-dir (empty: none)
  int debug_every = 30;                           // --debug-every
  int threads = 1;                                // 2: the eyes render on two threads
  // Frames arrive by commit_borrowed() only: the ring holds views of the
  // caller's pictures and allocates none of its own (at 1080p sbs, the
  // ~240 MB of a warp's ring, and the copy into it).
  bool borrowed_input = false;
};

// What an output frame looks like, resolved from the settings.
struct OutputGeometry {
  StereoLayout packing = StereoLayout::kMono;  // kMono for one-eye and anaglyph outputs
  int eyes = 1;                                // eyes rendered (2 for anaglyph)
  bool anaglyph = false;                       // the two eyes mixed into one picture
  AnaglyphKind anaglyph_kind = AnaglyphKind::kColour;
  std::array<int, 2> eye_source = {0, 1};      // which source eye feeds output eye i
  EyeGeometry eye;                             // stored and display size of an output eye
  Size packed;                                 // the frame handed out
};

// Resolves --out-layout against the source. Half layouts need an even stored
// eye, so their display axis is rounded to a multiple of 4 (a change of at
// most 2 pixels of the requested size). Fails for a stereo output of a mono
// source, or `right` of a mono source.
Status resolve_output_geometry(const RetargetSettings& settings, OutputGeometry* out);

// One window that fell back to the linear method: where, how long, why.
struct FallbackRecord {
  int64_t first_frame = 0;  // input frame index of the window's first frame
  int frames = 0;
  const char* reason = "";  // WindowReport::fallback_reason (a static string)
};

struct RetargetStats {
  int64_t frames_in = 0, frames_out = 0;
  double analysis_seconds = 0;  // significance stage and scene cuts
  double solve_seconds = 0;     // producing the meshes (window solves)
  double render_seconds = 0;    // rendering and packing
  int64_t uncovered_pixels = 0;
  int64_t scene_cuts = 0;
  // Warp methods: per solved window.
  int64_t windows = 0, fallback_windows = 0, degenerate_windows = 0;
  int64_t nonconverged_windows = 0, nan_windows = 0;  // fallbacks by reason
  int64_t fold_windows = 0, coverage_windows = 0;
  int64_t iterations_total = 0, iterations_max = 0;
  double residual_max = 0, error_px_max = 0;
  int64_t fold_repairs = 0, coverage_repairs = 0;
  // Windows whose folds were spread apart after the repairs (WindowReport),
  // and the largest move of a shown vertex that took (output px).
  int64_t fold_spreads = 0;
  double fold_spread_px_max = 0;
  int64_t regions_total = 0;  // analysis regions summed over frames
  // Frames the analysis called degenerate (clarification 10), by reason.
  int64_t degenerate_frames_uniform = 0, degenerate_frames_filled = 0;
  // The first kMaxFallbackRecords fallback windows (fixed storage: the frame
  // loop does not allocate); fallback_windows counts all of them.
  static constexpr int kMaxFallbackRecords = 32;
  std::array<FallbackRecord, kMaxFallbackRecords> fallback_records{};
  int fallback_records_kept = 0;
};

class Retargeter {
 public:
  Retargeter();
  ~Retargeter();
  Retargeter(const Retargeter&) = delete;
  Retargeter& operator=(const Retargeter&) = delete;

  Status open(const RetargetSettings& settings);
  const OutputGeometry& output_geometry() const { return geometry_; }
  // One line when a cue of the analysis is off for want of its data (see
  // SignificanceAnalyzer::warning()); empty otherwise, and for the baselines.
  const std::string& warning() const;
  // Commits a frame may wait before pull() returns it.
  // W - 1; with the analysis thread (threads = 2) W + S: the ring holds S
  // more, and a frame may wait for them when the caller feeds before it pulls.
  int latency_frames() const {
    if (!is_warp_method(settings_.method)) return 0;
    return settings_.threads == 2 ? settings_.window + settings_.stride : settings_.window - 1;
  }

  // The next free input slot, sized at the source's stored eye size; the
  // caller writes the eyes there (right is nullptr for mono). kAgain when the
  // ring is full: pull() first.
  Status input_slot(Image420** left, Image420** right);
  Status commit_input(int64_t pts);

  // The next frame in the caller's own pictures, read in place (no copy;
  // settings.borrowed_input): the views must stay valid, unchanged, until
  // the retargeter calls release(opaque). It calls it once per frame, on
  // the caller's thread, inside a later pull(), commit_borrowed(), reset(),
  // change_source(), open() or the destructor, in commit order: when the
  // frame was pulled and the next frame arrived (until then it is
  // pulled_source()), or when it is dropped. kAgain (the ring is full: pull
  // first) and kInvalidArgument (pictures of the wrong size) take nothing;
  // after any other result release is owed, and may already have been
  // called (an error before the frame was queued).
  using ReleaseFn = void (*)(void* opaque);
  // The most borrowed frames held at once: the ring, and the frame last
  // pulled (a decoder that lends its pictures needs this many more).
  int borrowed_frames_max() const { return static_cast<int>(ring_.size()) + 1; }
  // The ring open(settings) makes: a baseline holds one frame while the next
  // is filled, a warp a window and one more, and with an analysis thread S
  // more (it analyses the next stride while the last is solved and
  // rendered). So a decoder can size its pool before the retargeter opens.
  static int ring_frames_for(const RetargetSettings& settings);
  bool borrows_input() const { return settings_.borrowed_input; }
  Status commit_borrowed(const Image420& left, const Image420* right, int64_t pts, ReleaseFn release, void* opaque);

  // The next retargeted frame, packed at output_geometry().packed. The
  // pointer stays valid until the next pull(). kAgain: feed more input;
  // kEof: flushed and drained.
  Status pull(const Image420** frame, int64_t* pts);
  // The meshes of the frame last pulled, per output eye.
  const WarpMesh& mesh(int output_eye) const { return *last_meshes_[output_eye]; }

  // The enhanced significance w (Eq. 1) per quad of the source eye behind
  // output eye `output_eye` of the frame last pulled, row-major. A copy made
  // at pull(): the slot's own is rewritten by the analysis as soon as the
  // slot is reused, which may be before the next pull. nullptr for the
  // baselines (no analysis) and before the first pull.
  const std::vector<float>* significance(int output_eye) const {
    return significance_pulled_ && output_eye < geometry_.eyes ? &last_significance_[output_eye] : nullptr;
  }

  // The source eye behind the frame last pulled (output eye 0's source); valid
  // until the next input_slot() or commit_borrowed(). The display's "original" toggle shows it.
  const Image420* pulled_source() const { return last_source_; }

  // Playback-time adaptation (--aspect display): a new per-eye target. Takes
  // effect at the next commit: the frames held are solved for the old target
  // as a window of their own, the next window uses the new one, and pull()
  // switches output_geometry() at the first frame of the new target (the
  // frame size changes then: compare before and after pull). Reopens the
  // analyzer, the solver and the output eyes: a resize allocates, the frames
  // between resizes do not. kAgain while an earlier change has not yet
  // reached the output: ask again later.
  Status change_target(Size target_eye_display);

  // The source changed size mid-stream: reopens everything sized from the
  // source (the frame ring, analysis, solver, renderers) for `source_eye`,
  // keeping the target, the output geometry and the stats. Only with nothing
  // held: flush() and drain first. On failure the old source size is opened
  // again (its state was empty anyway) and the error returned.
  Status change_source(const EyeGeometry& source_eye);

  // No more input: solves what is held; pull() drains it, then says kEof.
  Status flush();
  // Forgets held frames (a seek); keeps every allocation; the next frame
  // starts a scene.
  void reset();
  const RetargetStats& stats() const { return stats_; }
  // Bytes of the picture pools allocated at open (frames, output eyes,
  // packed output); the analysis and solver state is not counted here.
  std::size_t pool_bytes() const;
  // What pool_bytes() would be after change_source() to eyes of `stored` size.
  std::size_t pool_bytes_for_source(Size stored) const;

 private:
  struct Slot {
    Image420 eye[2];
    int64_t pts = 0;
    GridSignificance significance[2];
    WarpMesh mesh[2];  // per source eye
    int generation = 0;  // of the target it was committed under
    // A borrowed frame (commit_borrowed): eye[] are views of the caller's
    // pictures, given back by release(release_opaque).
    ReleaseFn release = nullptr;
    void* release_opaque = nullptr;
  };
  // Gives a slot's borrowed pictures back, if it has any.
  static void release_slot(Slot& slot);
  // Gives back every borrowed picture (the frame last pulled, then the held
  // ones in commit order). Only while no worker reads the ring.
  void release_borrowed();
  // The ring slot of the frame last pulled while its borrowed pictures are
  // still held (its pulled_source() is valid until the next input), or -1.
  int pulled_slot_ = -1;
  void release_pulled();
  Slot& slot_at(int i) { return ring_[(ring_head_ + i) % ring_.size()]; }
  // Solves the `unsolved_` frames after the ready and solving ones;
  // `final_window` emits all of them and ends the scene, else the first
  // `stride` are emitted and the solver slides. With a solve thread the
  // window is posted there; else it is solved here, now.
  Status solve_window(bool final_window);
  // A window solve: the solver's work, on the solve thread or inline, in
  // the order posted (the solver's warm start is the window before).
  struct SolveJob {
    int first = 0;                   // ring index of the window's first frame
    int frames = 0, emit = 0;
    bool final_window = false;
    bool begin_scene_first = false;  // a cut came with no frame unsolved
    int64_t first_frame = 0;         // input frame index of the first frame
    WindowReport report;
    Status status;
    double seconds = 0;
  };
  void run_solve(SolveJob& job);
  // Takes the finished solves in order: their emitted frames become ready
  // and their reports go into the stats. With `wait`, waits for the oldest
  // pending one if none has finished.
  Status take_solved(bool wait);
  void record_solve(const SolveJob& job);
  // Takes what the workers finished and, when the caller cannot feed more
  // (ring full, or flushing), waits until a frame is final.
  Status collect_final_frames();
  // A committed frame's analysis, in commit order (runtime/sequence_worker.h).
  struct AnalysisJob {
    Slot* slot = nullptr;
    int64_t index = 0;  // input frame index
    bool cut = false;   // a scene cut before this frame
    Status status;
    AnalysisFrameStats stats;
    double seconds = 0;
  };
  void analyse(AnalysisJob& job);
  enum class Take { kAll, kUntilReady, kFinished };
  Status take_analysed(Take take);
  GridSpec grid_spec() const;
  Status open_warp_stages();
  Status apply_pending_target();
  Status switch_output_geometry(int generation);
  Status open_output_images();

  RetargetSettings settings_;
  OutputGeometry geometry_;
  std::vector<Slot> ring_;
  int ring_head_ = 0, ring_count_ = 0;
  int ready_ = 0;     // frames at the head whose meshes are final
  int solving_ = 0;   // frames after those that posted solves will emit
  int unsolved_ = 0;  // frames after those, analysed, waiting for a window
  bool slot_open_ = false, flushing_ = false;
  int64_t frame_index_ = 0;
  const WarpMesh* last_meshes_[2] = {nullptr, nullptr};
  const Image420* last_source_ = nullptr;
  // significance(): sized at open() (quad_count() for a warp method).
  std::vector<float> last_significance_[2];
  bool significance_pulled_ = false;
  // Target changes: inputs are committed under generation_, the output is
  // rendered with geometry_ of geometry_generation_.
  bool change_pending_ = false;
  Size pending_target_;
  OutputGeometry next_geometry_;
  int generation_ = 0, geometry_generation_ = 0;
  WarpMesh baseline_meshes_[2];  // per output eye, made at open_output_images() (fixed per geometry)
  Renderer renderers_[2];
  // Two output frames, rendered into in turn (at any thread count, so the
  // bits are the same): the frame pull() returned stays valid until the next
  // pull() while the render thread draws eye 1 of the next final frame into
  // the other one (render_ahead_).
  struct OutputFrame {
    Image420 packed;
    Image420 eye[2];
  };
  OutputFrame outputs_[2];
  std::size_t output_bytes() const;  // both output frames' storage (pool_bytes())
  int output_next_ = 0;          // the one the next pull() renders into
  bool eyes_in_packed_ = false;  // the eyes are views into packed (open_output_images())
  SceneCutDetector cuts_;
  std::unique_ptr<SignificanceAnalyzer> analyzer_;
  std::unique_ptr<WarpSolver> solver_;
  std::vector<const GridSignificance*> window_significance_;
  RetargetStats stats_;
  // threads == 2: eye 1 renders on render_worker_, and the analysis of the
  // committed frames runs on analysis_worker_ (warp methods).
  std::vector<AnalysisJob> jobs_;  // one per ring slot, by analysis_seq_
  int64_t analysis_seq_ = 0;       // frames committed since reset()
  int analysing_ = 0;              // of those, not yet taken by take_analysed()
  // threads == 2, warp methods: the window solves run on solve_worker_.
  std::vector<SolveJob> solve_jobs_;  // one per ring slot: every job emits a frame at least
  int64_t solve_seq_ = 0;             // windows posted since reset()
  int solving_jobs_ = 0;              // of those, not yet taken by take_solved()
  bool begin_scene_pending_ = false;  // the next job begins a scene first
  // Last, so destroyed first: their threads are joined while everything
  // they use (jobs_, the ring, the analyzer, the renderers) still exists.
  struct RenderJob {  // eye 1 of the frame being (or next to be) pulled, on render_worker_
    const Image420* source = nullptr;
    const WarpMesh* mesh = nullptr;
    Image420* out = nullptr;
    RenderStats stats;
    Status status;
  };
  RenderJob render_job_;
  // The job posted by the last pull() for the frame now at the ring's head
  // (final, so its source and mesh do not change), into outputs_[output_next_].
  bool render_ahead_ = false;
  void post_eye1_render(const Slot& slot, OutputFrame& out);
  // Waits for an eye-1 render posted ahead and forgets it: before anything
  // its job uses (the ring, the output frames, renderers_[1]) changes.
  void drop_render_ahead();
  std::unique_ptr<SequenceWorker> render_worker_;
  std::unique_ptr<SequenceWorker> analysis_worker_;
  std::unique_ptr<SequenceWorker> solve_worker_;
};

}  // namespace sr
