#include "runtime/retargeter.h"

#include <algorithm>
#include <exception>
#include <filesystem>
#include <limits>
#include <system_error>
#include <thread>
#include <utility>

#include "platform/fault_injection.h"
#include "platform/process_stats.h"
#include "platform/thread_name.h"

namespace sr {

namespace {

int round_up_to(int value, int multiple) { return (value + multiple - 1) / multiple * multiple; }

}  // namespace

Status resolve_output_geometry(const RetargetSettings& s, OutputGeometry* out) {
  OutputGeometry g;
  Size display = s.target_eye_display;
  OutLayout layout = s.out_layout;
  if (layout == OutLayout::kSame) {
    layout = s.eyes == 1 ? OutLayout::kLeft : [&] {
      switch (s.same_layout) {
        case StereoLayout::kSbsHalf: return OutLayout::kSbsHalf;
        case StereoLayout::kTab: return OutLayout::kTab;
        case StereoLayout::kTabHalf: return OutLayout::kTabHalf;
        default: return OutLayout::kSbs;
      }
    }();
  }
  switch (layout) {
    case OutLayout::kLeft: g.packing = StereoLayout::kMono; g.eyes = 1; g.eye_source = {0, 0}; break;
    case OutLayout::kRight: g.packing = StereoLayout::kMono; g.eyes = 1; g.eye_source = {1, 1}; break;
    case OutLayout::kSbs: g.packing = StereoLayout::kSbs; g.eyes = 2; break;
    case OutLayout::kSbsHalf: g.packing = StereoLayout::kSbsHalf; g.eyes = 2; break;
    case OutLayout::kTab: g.packing = StereoLayout::kTab; g.eyes = 2; break;
    case OutLayout::kTabHalf: g.packing = StereoLayout::kTabHalf; g.eyes = 2; break;
    case OutLayout::kAnaglyph:
    case OutLayout::kAnaglyphDubois:
      g.packing = StereoLayout::kMono;
      g.eyes = 2;
      g.anaglyph = true;
      g.anaglyph_kind = layout == OutLayout::kAnaglyph ? AnaglyphKind::kColour : AnaglyphKind::kDubois;
      break;
    case OutLayout::kSame: break;
  }
  if (s.eyes == 1 && (g.eyes == 2 || g.eye_source[0] == 1))
    return invalid_argument(std::string("the input is mono: --out-layout ") + out_layout_name(s.out_layout) +
                            " needs two eyes (use same or left)");
  if (g.packing == StereoLayout::kSbsHalf) display.width = round_up_to(display.width, 4);
  if (g.packing == StereoLayout::kTabHalf) display.height = round_up_to(display.height, 4);
  g.eye.display = display;
  g.eye.stored = stored_eye_size(g.packing, display);
  g.packed = packed_size(g.packing, display);
  *out = g;
  return Status::ok();
}

Retargeter::Retargeter() = default;
Retargeter::~Retargeter() {
  // The workers' threads are joined after this body (they are members), so
  // they are drained here, before the borrowed pictures they read go back.
  drop_render_ahead();
  if (analysis_worker_) analysis_worker_->drain_and_restart();
  release_borrowed();
}

void Retargeter::release_slot(Slot& slot) {
  if (!slot.release) return;
  const ReleaseFn release = std::exchange(slot.release, nullptr);
  void* opaque = std::exchange(slot.release_opaque, nullptr);
  for (Image420& eye : slot.eye) eye = Image420();  // no view of pictures given back
  release(opaque);
}

void Retargeter::release_pulled() {
  if (pulled_slot_ < 0) return;
  last_source_ = nullptr;  // pull() pointed it into this slot
  release_slot(ring_[std::exchange(pulled_slot_, -1)]);
}

void Retargeter::release_borrowed() {
  release_pulled();
  for (int i = 0; i < ring_count_; ++i) release_slot(slot_at(i));
  // A slot past the held ones may have been filled by a commit that failed
  // before the frame was queued; commit_borrowed() gave those back already.
}

int Retargeter::ring_frames_for(const RetargetSettings& settings) {
  if (!is_warp_method(settings.method)) return 2;
  return settings.window + 1 + (settings.threads == 2 ? settings.stride : 0);
}

Status Retargeter::open(const RetargetSettings& settings) {
  drop_render_ahead();
  settings_ = settings;
  SR_RETURN_IF_ERROR(resolve_output_geometry(settings, &geometry_));
  const bool warp = is_warp_method(settings.method);
  const GridSpec grid = grid_spec();
  const int cols = grid.cols, rows = grid.rows;
  // A grid asked for (--grid) with cells under 4 display pixels is refused:
  // the analysis (about 320 px on the long side) would have less than one
  // sample per cell. (The default grid of a tiny eye is finer, and works.)
  if (settings.grid_cols > 0 &&
      (cols * 4 > settings.source_eye.display.width || rows * 4 > settings.source_eye.display.height))
    return invalid_argument("a grid of " + std::to_string(cols) + "x" + std::to_string(rows) +
                            " cells is too fine for an eye of " + std::to_string(settings.source_eye.display.width) +
                            "x" + std::to_string(settings.source_eye.display.height) +
                            " (cells of at least 4 pixels; see --grid)");
  change_pending_ = false;
  generation_ = geometry_generation_ = 0;
  last_source_ = nullptr;
  if (settings.threads < 1 || settings.threads > 2)
    return invalid_argument("the retargeter renders on 1 or 2 threads, not " + std::to_string(settings.threads));
  // Eye 1's render on a thread of its own: each eye's pixels depend only on
  // its source, mesh and Renderer (which may run on different threads), so
  // the bits are the same at any thread count.
  if (settings.threads == 2 && !render_worker_) {
    render_worker_ = std::make_unique<SequenceWorker>();
    SR_RETURN_IF_ERROR(render_worker_->start("sr-render", [this](int64_t) {
      render_job_.stats = RenderStats{};
      render_job_.status = renderers_[1].render(*render_job_.source, settings_.source_eye.display,
                                                *render_job_.mesh, *render_job_.out, &render_job_.stats);
    }));
  } else if (settings.threads == 1) {
    render_worker_.reset();
  }
  // The analysis thread only idles between items, and open() is never
  // called while it works (reset() below, and change_source() needs nothing
  // held), so it may outlive a reopen; jobs_ is resized while it idles.
  // The same holds for the solve thread (its jobs use the ring and the
  // solver, both remade below).
  if (analysis_worker_) analysis_worker_->drain_and_restart();
  if (solve_worker_) solve_worker_->drain_and_restart();
  // Nothing reads the ring now: borrowed pictures go back before it is remade.
  release_borrowed();
  ring_count_ = 0;
  analysis_seq_ = 0;
  analysing_ = 0;
  solve_seq_ = 0;
  solving_jobs_ = 0;
  if (settings.threads == 2 && warp && !analysis_worker_) {
    analysis_worker_ = std::make_unique<SequenceWorker>();
    SR_RETURN_IF_ERROR(analysis_worker_->start("sr-analysis", [this](int64_t n) { analyse(jobs_[n % jobs_.size()]); }));
  } else if (settings.threads == 1 || !warp) {
    analysis_worker_.reset();
  }
  // The window solves on a thread of their own: the caller renders and
  // writes out the frames of the windows before meanwhile (before, the
  // solve stopped that for 13% of the CPU, and the second core idled).
  if (settings.threads == 2 && warp && !solve_worker_) {
    solve_worker_ = std::make_unique<SequenceWorker>();
    SR_RETURN_IF_ERROR(solve_worker_->start("sr-solve", [this](int64_t n) { run_solve(solve_jobs_[n % solve_jobs_.size()]); }));
  } else if (settings.threads == 1 || !warp) {
    solve_worker_.reset();
  }

  if (warp && (settings.window < 2 || settings.stride < 1 || settings.stride > settings.window))
    return invalid_argument("the solver window needs 2 <= W and 1 <= S <= W, got W = " +
                            std::to_string(settings.window) + ", S = " + std::to_string(settings.stride));

  ring_.clear();
  ring_.resize(ring_frames_for(settings));
  jobs_.assign(ring_.size(), AnalysisJob{});
  solve_jobs_.assign(ring_.size(), SolveJob{});
  // The ring's pictures are most of the memory (~240 MB at 1080p sbs), and
  // most of open()'s time is the kernel zeroing their pages. With two
  // threads, a thread of open()'s own does that while this one opens the
  // analyser and the solver (whose buffers are the rest). Nothing else
  // touches ring_ until the join; a std::bad_alloc there is rethrown here.
  auto allocate_ring_pictures = [this, &settings] {
    if (settings.borrowed_input) return;  // the caller's pictures, by commit_borrowed()
    for (Slot& slot : ring_)
      for (int e = 0; e < settings.eyes; ++e)
        slot.eye[e].allocate_unfilled(settings.source_eye.stored.width, settings.source_eye.stored.height);
  };
  std::exception_ptr ring_failure;
  std::thread ring_thread;
  if (settings.threads == 2) {
    try {
      ring_thread = platform::start_named_thread("sr-ring", [&] {
        try {
          allocate_ring_pictures();
        } catch (...) {
          ring_failure = std::current_exception();
        }
      });
    } catch (const std::system_error&) {
      // No thread to be had (memory, limits): the pictures are made below,
      // on this thread, and a failure there is the caller's bad_alloc.
    }
  }
  struct Join {
    std::thread* t;
    ~Join() {
      if (t->joinable()) t->join();
    }
  } join_ring{&ring_thread};

  if (warp) {
    SR_RETURN_IF_ERROR(open_warp_stages());
    window_significance_.assign(static_cast<std::size_t>(settings.window) * settings.eyes, nullptr);
    if (!settings.debug_dir.empty()) {
      std::error_code ec;
      std::filesystem::create_directories(settings.debug_dir, ec);
      if (ec) return io_error("cannot create the debug folder '" + settings.debug_dir + "': " + ec.message());
    }
  } else {
    analyzer_.reset();
    solver_.reset();
  }

  for (int e = 0; e < 2; ++e) baseline_meshes_[e].allocate(cols, rows);
  SR_RETURN_IF_ERROR(open_output_images());
  if (ring_thread.joinable()) {
    ring_thread.join();
    if (ring_failure) std::rethrow_exception(ring_failure);
  } else {
    allocate_ring_pictures();
  }
  if (warp)
    for (Slot& slot : ring_)
      for (int e = 0; e < settings.eyes; ++e) {
        slot.significance[e].allocate(grid);
        slot.mesh[e].allocate(cols, rows);
      }
  for (std::vector<float>& q : last_significance_) q.assign(warp ? grid.quad_count() : 0, 0.1f);
  significance_pulled_ = false;
  for (int e = 0; e < 2; ++e) last_meshes_[e] = &baseline_meshes_[0];
  reset();
  stats_ = RetargetStats{};
  return Status::ok();
}

Status Retargeter::change_source(const EyeGeometry& source_eye) {
  if (ring_count_ > 0) return internal_error("change_source: frames are still held (flush and drain first)");
  const RetargetSettings old_settings = settings_;
  const RetargetStats stats = stats_;
  RetargetSettings next = settings_;
  next.source_eye = source_eye;
  // The target stays (settings_ holds the one in force; a display resize
  // asked for but not yet applied still applies).
  if (change_pending_) next.target_eye_display = pending_target_;
  const int64_t frame_index = frame_index_;
  Status s = open(next);
  if (!s.is_ok()) {
    const Status back = open(old_settings);
    if (!back.is_ok()) return back;
  }
  stats_ = stats;
  frame_index_ = frame_index;  // frames keep counting from the stream's start
  return s;
}

GridSpec Retargeter::grid_spec() const {
  int cols = settings_.grid_cols, rows = settings_.grid_rows;
  if (cols <= 0 || rows <= 0) default_grid(settings_.source_eye.display, &cols, &rows);
  GridSpec grid;
  grid.cols = cols;
  grid.rows = rows;
  grid.source_width = settings_.source_eye.display.width;
  grid.source_height = settings_.source_eye.display.height;
  return grid;
}

// The analyzer and the solver depend on the target; a resize reopens them.
Status Retargeter::open_warp_stages() {
  const GridSpec grid = grid_spec();
  AnalysisSettings as;
  as.grid = grid;
  as.eyes = settings_.eyes;
  as.stored_width = settings_.source_eye.stored.width;
  as.stored_height = settings_.source_eye.stored.height;
  as.target_width = settings_.target_eye_display.width;
  as.target_height = settings_.target_eye_display.height;
  as.analysis_long_side = settings_.analysis_long_side;
  as.protect = settings_.protect;
  as.frame_rate = settings_.frame_rate;
  analyzer_ = std::make_unique<SignificanceAnalyzer>();
  SR_RETURN_IF_ERROR(analyzer_->open(as));

  WarpSolverSettings ws;
  ws.grid = grid;
  ws.target_width = settings_.target_eye_display.width;
  ws.target_height = settings_.target_eye_display.height;
  ws.eyes = settings_.eyes;
  ws.window = settings_.window;
  ws.stride = settings_.stride;
  ws.mode = settings_.method == Method::kFixed ? WarpSolverSettings::Mode::kFixed
                                              : WarpSolverSettings::Mode::kFloating;
  ws.cold_start = settings_.solver_cold;
  if (platform::fault_plan().solver_iterations > 0) ws.max_iterations = platform::fault_plan().solver_iterations;
  ws.check = settings_.solver_check;
  solver_ = std::make_unique<WarpSolver>();
  SR_RETURN_IF_ERROR(solver_->open(ws));
  return Status::ok();
}

std::size_t Retargeter::output_bytes() const {
  std::size_t bytes = 0;
  for (const OutputFrame& out : outputs_) {
    bytes += out.packed.storage_bytes();
    for (const Image420& eye : out.eye) bytes += eye.storage_bytes();  // 0 for views into packed
  }
  return bytes;
}

std::size_t Retargeter::pool_bytes() const {
  std::size_t bytes = output_bytes();
  for (const Slot& slot : ring_)
    for (const Image420& eye : slot.eye) bytes += eye.storage_bytes();
  return bytes;
}

std::size_t Retargeter::pool_bytes_for_source(Size stored) const {
  if (settings_.borrowed_input) return output_bytes();
  return output_bytes() + ring_.size() * static_cast<std::size_t>(settings_.eyes) *
                                      Image420::storage_bytes_for(stored.width, stored.height);
}

void Retargeter::reset() {
  // The analysis thread finishes what it was given (bounded work); its
  // results are dropped with the frames, and so is an eye rendered ahead.
  drop_render_ahead();
  if (analysis_worker_) analysis_worker_->drain_and_restart();
  // The windows solved count in the stats, as they did when solved inline.
  if (solve_worker_) {
    solve_worker_->drain_and_restart();
    for (int64_t seq = solve_seq_ - solving_jobs_; seq < solve_seq_; ++seq)
      record_solve(solve_jobs_[seq % solve_jobs_.size()]);
  }
  release_borrowed();
  analysis_seq_ = 0;
  analysing_ = 0;
  solve_seq_ = 0;
  solving_jobs_ = 0;
  begin_scene_pending_ = false;
  ring_head_ = 0;
  ring_count_ = 0;
  ready_ = 0;
  solving_ = 0;
  unsolved_ = 0;
  slot_open_ = false;
  flushing_ = false;
  cuts_.reset();
  if (analyzer_) analyzer_->begin_scene();
  if (solver_) solver_->begin_scene();
}

Status Retargeter::change_target(Size target_eye_display) {
  if (ring_.empty()) return internal_error("retargeter used before open()");
  if (change_pending_ || generation_ != geometry_generation_) return Status::again();
  if (target_eye_display == settings_.target_eye_display) return Status::ok();
  RetargetSettings next = settings_;
  next.target_eye_display = target_eye_display;
  SR_RETURN_IF_ERROR(resolve_output_geometry(next, &next_geometry_));
  pending_target_ = target_eye_display;
  change_pending_ = true;
  return Status::ok();
}

Status Retargeter::apply_pending_target() {
  change_pending_ = false;
  if (is_warp_method(settings_.method)) {
    // What is held was solved for the old target: it ends as a window of its
    // own, like the last window of a scene; the new target starts the next.
    SR_RETURN_IF_ERROR(take_analysed(Take::kAll));
    if (unsolved_ > 0) SR_RETURN_IF_ERROR(solve_window(true));
    while (solving_jobs_ > 0) SR_RETURN_IF_ERROR(take_solved(true));  // the solver is remade
    settings_.target_eye_display = pending_target_;
    SR_RETURN_IF_ERROR(open_warp_stages());
  } else {
    settings_.target_eye_display = pending_target_;
  }
  ++generation_;
  return Status::ok();
}

Status Retargeter::switch_output_geometry(int generation) {
  geometry_ = next_geometry_;
  geometry_generation_ = generation;
  return open_output_images();
}

// The packed frame, the output eyes and their renderers, for geometry_.
// Where the packing puts each eye in a rectangle of the frame (every layout
// but anaglyph), the eyes are views of those rectangles: the renderers
// write the packed frame and nothing is copied per frame (pack_eyes moved
// 4.7 MB a frame at 1080p sbs, about 1 ms on the caller's thread).
Status Retargeter::open_output_images() {
  drop_render_ahead();
  const Size packed = geometry_.packed;
  eyes_in_packed_ = !geometry_.anaglyph;
  for (int e = 0; e < geometry_.eyes; ++e) {
    const ImageRect r = eye_rect(geometry_.packing, packed, e);
    // (Chroma at half resolution: the rectangle's corner must be even.)
    eyes_in_packed_ = eyes_in_packed_ && r.x % 2 == 0 && r.y % 2 == 0 && r.width == geometry_.eye.stored.width &&
                      r.height == geometry_.eye.stored.height;
  }
  for (OutputFrame& out : outputs_) {
    out.packed.allocate(packed.width, packed.height);
    for (int e = 0; e < geometry_.eyes; ++e) {
      if (eyes_in_packed_) {
        const ImageRect r = eye_rect(geometry_.packing, packed, e);
        uint8_t* planes[Image420::kPlanes];
        int strides[Image420::kPlanes];
        for (int p = 0; p < Image420::kPlanes; ++p) {
          const int sx = p == 0 ? 0 : 1;
          strides[p] = out.packed.stride(p);
          planes[p] = out.packed.row(p, r.y >> sx) + (r.x >> sx);
        }
        out.eye[e].wrap(r.width, r.height, planes, strides);
      } else {
        out.eye[e].allocate(geometry_.eye.stored.width, geometry_.eye.stored.height);
      }
    }
  }
  output_next_ = 0;
  for (int e = 0; e < geometry_.eyes; ++e) {
    SR_RETURN_IF_ERROR(renderers_[e].open(settings_.source_eye.stored, geometry_.eye.stored));
    // The baselines' meshes depend on the geometry only.
    if (!is_warp_method(settings_.method))
      make_baseline_mesh(settings_.method, settings_.source_eye.display, geometry_.eye.display, &baseline_meshes_[e]);
  }
  return Status::ok();
}

void Retargeter::post_eye1_render(const Slot& slot, OutputFrame& out) {
  const int source = geometry_.eye_source[1];
  render_job_.source = &slot.eye[source];
  render_job_.mesh = is_warp_method(settings_.method) ? &slot.mesh[source] : &baseline_meshes_[1];
  render_job_.out = &out.eye[1];
  render_worker_->post();
}

void Retargeter::drop_render_ahead() {
  if (!render_ahead_) return;
  render_worker_->wait_for(render_worker_->posted() - 1);
  render_ahead_ = false;
}

Status Retargeter::input_slot(Image420** left, Image420** right) {
  if (ring_.empty()) return internal_error("retargeter used before open()");
  if (settings_.borrowed_input) return invalid_argument("this retargeter takes borrowed frames only (commit_borrowed)");
  if (flushing_) return invalid_argument("input after flush(): reset() first");
  if (ring_count_ == static_cast<int>(ring_.size())) return Status::again();
  Slot& slot = slot_at(ring_count_);
  *left = &slot.eye[0];
  *right = settings_.eyes == 2 ? &slot.eye[1] : nullptr;
  slot_open_ = true;
  return Status::ok();
}

Status Retargeter::commit_input(int64_t pts) {
  if (!slot_open_) return internal_error("commit_input() without input_slot()");
  slot_open_ = false;
  if (change_pending_) SR_RETURN_IF_ERROR(apply_pending_target());
  Slot& slot = slot_at(ring_count_);
  slot.pts = pts;
  slot.generation = generation_;
  ++stats_.frames_in;
  const int64_t index = frame_index_++;

  if (!is_warp_method(settings_.method)) {
    ++ring_count_;
    ++ready_;
    return Status::ok();
  }

  // The analysis (scene cut, significance) runs on the analysis thread when
  // there is one, else here; either way in commit order. Its results are
  // taken in that order by take_analysed(), which solves the windows.
  ++ring_count_;
  AnalysisJob& job = jobs_[analysis_seq_ % jobs_.size()];
  job.slot = &slot;
  job.index = index;
  ++analysis_seq_;
  ++analysing_;
  if (analysis_worker_) {
    analysis_worker_->post();
    return Status::ok();
  }
  analyse(job);
  return take_analysed(Take::kAll);
}

Status Retargeter::commit_borrowed(const Image420& left, const Image420* right, int64_t pts, ReleaseFn release,
                                   void* opaque) {
  if (ring_.empty()) return internal_error("retargeter used before open()");
  if (!settings_.borrowed_input)
    return invalid_argument("this retargeter copies its input: borrowed frames need settings.borrowed_input");
  if (flushing_) return invalid_argument("input after flush(): reset() first");
  if (!release) return invalid_argument("a borrowed frame needs a release function");
  const Size stored = settings_.source_eye.stored;
  const Image420* eyes[2] = {&left, settings_.eyes == 2 ? right : nullptr};
  for (int e = 0; e < settings_.eyes; ++e) {
    if (!eyes[e]) return invalid_argument("a stereo source needs both eyes");
    if (eyes[e]->width() != stored.width || eyes[e]->height() != stored.height)
      return invalid_argument("a borrowed eye is " + std::to_string(eyes[e]->width()) + "x" +
                              std::to_string(eyes[e]->height()) + ", the source eye " + std::to_string(stored.width) +
                              "x" + std::to_string(stored.height));
  }
  if (ring_count_ == static_cast<int>(ring_.size())) return Status::again();
  // The frame last pulled is no longer pulled_source() once input arrives;
  // its slot may be the one this frame takes.
  release_pulled();
  Slot& slot = slot_at(ring_count_);
  for (int e = 0; e < settings_.eyes; ++e) {
    // Read only: the const is the caller's promise to us, kept.
    uint8_t* planes[Image420::kPlanes];
    int strides[Image420::kPlanes];
    for (int p = 0; p < Image420::kPlanes; ++p) {
      planes[p] = const_cast<uint8_t*>(eyes[e]->data(p));
      strides[p] = eyes[e]->stride(p);
    }
    slot.eye[e].wrap(stored.width, stored.height, planes, strides);
  }
  slot.release = release;
  slot.release_opaque = opaque;
  slot_open_ = true;
  const int held = ring_count_;
  const Status s = commit_input(pts);
  // Not queued (a target change failed before it): given back now.
  if (ring_count_ == held && !s.is_ok()) release_slot(slot);
  return s;
}

// On the analysis thread (or inline): everything of a frame that depends on
// the frames before it only, never on the solver.
void Retargeter::analyse(AnalysisJob& job) {
  const double t0 = platform::monotonic_seconds();
  Slot& slot = *job.slot;
  // Clarification 7: a cut ends the scene (take_analysed solves what is
  // held as its last window); the analysis starts afresh from this frame.
  // The cut is decided on the left eye as the analyser scales it (prepare:
  // ~58 k pixels a plane instead of the stored frame), before the rest of
  // the analysis, which begin_scene() must precede.
  job.cut = false;
  job.stats = AnalysisFrameStats{};
  job.status = analyzer_->prepare(slot.eye[0], settings_.eyes == 2 ? &slot.eye[1] : nullptr);
  if (job.status.is_ok()) {
    CutPlanes left;
    for (int p = 0; p < 3; ++p) {
      left.data[p] = analyzer_->analysis_plane(0, p);
      left.stride[p] = analyzer_->analysis_width();
    }
    left.width = analyzer_->analysis_width();
    left.height = analyzer_->analysis_height();
    job.cut = cuts_.push(left);
    if (job.cut) analyzer_->begin_scene();
    job.status = analyzer_->analyze_prepared(job.index, &slot.significance[0],
                                             settings_.eyes == 2 ? &slot.significance[1] : nullptr, &job.stats);
  }
  if (job.status.is_ok() && job.index == platform::fault_plan().nan_significance_frame) {
    // Injected fault (docs/FAULTS.md): the solver must notice and fall back.
    slot.significance[0].quad_significance[0] = std::numeric_limits<float>::quiet_NaN();
  }
  if (job.status.is_ok() && !settings_.debug_dir.empty() && settings_.debug_every > 0 &&
      job.index % settings_.debug_every == 0)
    job.status = analyzer_->write_debug_images(settings_.debug_dir, job.index);
  job.seconds = platform::monotonic_seconds() - t0;
}

// On the caller's thread: takes the analyses in commit order and solves
// (or posts the solve of) each window once it is complete: the same
// windows, in the same order, as without a worker. kAll waits for every
// analysis posted; kUntilReady waits only until a frame is final or a
// window is being solved (later analyses go on beside the solve);
// kFinished takes what the worker has finished and never waits.
Status Retargeter::take_analysed(Take take) {
  while (analysing_ > 0) {
    if (take == Take::kUntilReady && (ready_ > 0 || solving_jobs_ > 0)) break;
    const int64_t seq = analysis_seq_ - analysing_;
    if (analysis_worker_ && analysis_worker_->done() <= seq) {
      if (take == Take::kFinished) break;
      analysis_worker_->wait_for(seq);
    }
    AnalysisJob& job = jobs_[seq % jobs_.size()];
    --analysing_;
    SR_RETURN_IF_ERROR(job.status);
    stats_.analysis_seconds += job.seconds;
    stats_.regions_total += job.stats.regions;
    stats_.degenerate_frames_uniform += job.stats.uniform ? 1 : 0;
    stats_.degenerate_frames_filled += job.stats.filled ? 1 : 0;
    if (job.cut) {
      ++stats_.scene_cuts;
      // The scene's last window begins the next scene; with nothing
      // unsolved, the next window does that first (the solver may be busy).
      if (unsolved_ > 0) SR_RETURN_IF_ERROR(solve_window(true));
      else begin_scene_pending_ = true;
    }
    ++unsolved_;
    if (unsolved_ == settings_.window) SR_RETURN_IF_ERROR(solve_window(false));
  }
  return Status::ok();
}

Status Retargeter::solve_window(bool final_window) {
  SolveJob& job = solve_jobs_[solve_seq_ % solve_jobs_.size()];
  const int frames = unsolved_;
  job.first = (ring_head_ + ready_ + solving_) % static_cast<int>(ring_.size());
  job.frames = frames;
  job.emit = final_window ? frames : std::min(settings_.stride, frames);
  job.final_window = final_window;
  job.begin_scene_first = begin_scene_pending_;
  begin_scene_pending_ = false;
  // The ring holds ring_count_ frames from its head; the window starts at
  // the first frame neither ready nor being solved.
  job.first_frame = frame_index_ - ring_count_ + ready_ + solving_;
  unsolved_ -= job.emit;
  solving_ += job.emit;
  ++solve_seq_;
  ++solving_jobs_;
  if (solve_worker_) {
    solve_worker_->post();
    return Status::ok();
  }
  run_solve(job);
  return take_solved(false);
}

// On the solve thread (or inline). The window's slots are neither pulled
// nor reused before take_solved() has seen the job finish; their
// significance was complete when the job was posted.
void Retargeter::run_solve(SolveJob& job) {
  const double t0 = platform::monotonic_seconds();
  const int eyes = settings_.eyes;
  const int ring = static_cast<int>(ring_.size());
  if (job.begin_scene_first) solver_->begin_scene();
  for (int f = 0; f < job.frames; ++f)
    for (int e = 0; e < eyes; ++e) window_significance_[f * eyes + e] = &ring_[(job.first + f) % ring].significance[e];
  job.report = WindowReport{};
  job.status = solver_->solve(window_significance_.data(), job.frames, &job.report, job.emit);
  if (job.status.is_ok()) {
    for (int f = 0; f < job.emit; ++f)
      for (int e = 0; e < eyes; ++e) solver_->get_mesh(f, e, &ring_[(job.first + f) % ring].mesh[e]);
    if (job.final_window) solver_->begin_scene();
    else solver_->advance(job.emit);
  }
  job.seconds = platform::monotonic_seconds() - t0;
}

Status Retargeter::take_solved(bool wait) {
  while (solving_jobs_ > 0) {
    const int64_t seq = solve_seq_ - solving_jobs_;
    if (solve_worker_ && solve_worker_->done() <= seq) {
      if (!wait) break;
      solve_worker_->wait_for(seq);
    }
    wait = false;
    const SolveJob& job = solve_jobs_[seq % solve_jobs_.size()];
    --solving_jobs_;
    SR_RETURN_IF_ERROR(job.status);
    record_solve(job);
    ready_ += job.emit;
    solving_ -= job.emit;
  }
  return Status::ok();
}

void Retargeter::record_solve(const SolveJob& job) {
  if (!job.status.is_ok()) return;
  const WindowReport& report = job.report;
  ++stats_.windows;
  if (report.fallback) ++stats_.fallback_windows;
  if (report.fallback) {
    const std::string_view reason = report.fallback_reason;
    if (reason == "degenerate") ++stats_.degenerate_windows;
    if (reason == "no convergence") ++stats_.nonconverged_windows;
    if (reason == "nan") ++stats_.nan_windows;
    if (reason == "fold") ++stats_.fold_windows;
    if (reason == "coverage") ++stats_.coverage_windows;
    if (stats_.fallback_records_kept < RetargetStats::kMaxFallbackRecords) {
      FallbackRecord& record = stats_.fallback_records[stats_.fallback_records_kept++];
      record.first_frame = job.first_frame;
      record.frames = job.frames;
      record.reason = report.fallback_reason;
    }
  }
  stats_.iterations_total += report.iterations;
  stats_.iterations_max = std::max<int64_t>(stats_.iterations_max, report.iterations);
  stats_.residual_max = std::max(stats_.residual_max, report.relative_residual);
  stats_.error_px_max = std::max(stats_.error_px_max, report.error_px);
  stats_.fold_repairs += report.fold_repairs;
  stats_.fold_spreads += report.fold_spreads;
  stats_.fold_spread_px_max = std::max(stats_.fold_spread_px_max, report.fold_spread_px);
  stats_.coverage_repairs += report.coverage_repairs;
  stats_.solve_seconds += job.seconds;
}

Status Retargeter::collect_final_frames() {
  // The finished work first, whatever is ready: a window complete starts
  // its solve now, beside this thread's render of the frames before it.
  SR_RETURN_IF_ERROR(take_solved(false));
  if (analysing_ > 0) SR_RETURN_IF_ERROR(take_analysed(Take::kFinished));
  SR_RETURN_IF_ERROR(take_solved(false));
  if (ready_ > 0) return Status::ok();
  // Nothing final. With room in the ring, do not wait: "feed me" keeps the
  // workers busy, and the frames come out a little later. With the ring
  // full (or flushing: no more input), wait until a window is final.
  const bool full = ring_count_ == static_cast<int>(ring_.size());
  if (!full && !flushing_) return Status::ok();
  if (analysing_ > 0) SR_RETURN_IF_ERROR(take_analysed(Take::kUntilReady));
  if (ready_ == 0) SR_RETURN_IF_ERROR(take_solved(true));
  return Status::ok();
}

Status Retargeter::flush() {
  if (flushing_) return Status::ok();
  SR_RETURN_IF_ERROR(take_analysed(Take::kAll));
  flushing_ = true;
  if (is_warp_method(settings_.method) && unsolved_ > 0) return solve_window(true);
  return Status::ok();
}

Status Retargeter::pull(const Image420** frame, int64_t* pts) {
  if (is_warp_method(settings_.method)) SR_RETURN_IF_ERROR(collect_final_frames());
  if (ready_ == 0) return flushing_ && ring_count_ == 0 ? Status::eof() : Status::again();
  Slot& slot = ring_[ring_head_];
  if (slot.generation != geometry_generation_) SR_RETURN_IF_ERROR(switch_output_geometry(slot.generation));

  const double t0 = platform::monotonic_seconds();
  const bool warp = is_warp_method(settings_.method);
  for (int e = 0; e < geometry_.eyes; ++e) {
    const int source = geometry_.eye_source[e];
    if (warp) {
      last_meshes_[e] = &slot.mesh[source];
      const std::vector<float>& q = slot.significance[source].quad_significance;
      std::copy(q.begin(), q.end(), last_significance_[e].begin());  // same size: both from grid_spec()
      significance_pulled_ = true;
    } else {
      last_meshes_[e] = &baseline_meshes_[e];
    }
  }
  const double t1 = platform::monotonic_seconds();
  OutputFrame& out = outputs_[output_next_];
  // With a render thread, eye 1 renders there while eye 0 renders here:
  // posted now, or already by the last pull (render_ahead_).
  const bool parallel = render_worker_ && geometry_.eyes == 2;
  if (parallel && !render_ahead_) post_eye1_render(slot, out);
  render_ahead_ = false;
  Status rendered;
  for (int e = 0; e < (parallel ? 1 : geometry_.eyes) && rendered.is_ok(); ++e) {
    // No fill per frame: open() left the eyes black and pixels no mesh covers
    // (letterbox bars) are never written, so they stay black. A pixel a warp
    // failed to cover keeps the value of two frames before (the output frames
    // alternate) and is counted in uncovered_pixels.
    RenderStats render_stats;
    rendered = renderers_[e].render(slot.eye[geometry_.eye_source[e]], settings_.source_eye.display,
                                    *last_meshes_[e], out.eye[e], &render_stats);
    stats_.uncovered_pixels += render_stats.uncovered_pixels;
  }
  if (parallel) {
    // Always waited for, even after an error here: the job uses our buffers.
    render_worker_->wait_for(render_worker_->posted() - 1);
    stats_.uncovered_pixels += render_job_.stats.uncovered_pixels;
    if (rendered.is_ok()) rendered = std::move(render_job_.status);
  }
  SR_RETURN_IF_ERROR(rendered);
  if (geometry_.anaglyph) {
    // BT.709: the matrix of HD sources; the mix is a display convenience.
    SR_RETURN_IF_ERROR(make_anaglyph(out.eye[0], out.eye[1], geometry_.anaglyph_kind, YuvMatrix::kBt709, out.packed));
  } else if (!eyes_in_packed_) {
    pack_eyes(out.eye[0], out.eye[geometry_.eyes - 1], geometry_.packing, out.packed);
  }

  *frame = &out.packed;
  *pts = slot.pts;
  release_pulled();  // the frame pulled before this one (no worker reads it)
  last_source_ = &slot.eye[geometry_.eye_source[0]];
  if (slot.release) pulled_slot_ = ring_head_;
  ring_head_ = (ring_head_ + 1) % static_cast<int>(ring_.size());
  --ring_count_;
  --ready_;
  ++stats_.frames_out;
  output_next_ ^= 1;
  // The next frame's eye 1, into the other output frame, if that frame is
  // final and under the same geometry: the render thread draws it while this
  // thread writes the frame out, takes input and renders the next eye 0
  // (before, this thread waited for it: 1 s in 10 at 1080p).
  if (parallel && ready_ > 0 && ring_[ring_head_].generation == geometry_generation_) {
    post_eye1_render(ring_[ring_head_], outputs_[output_next_]);
    render_ahead_ = true;
  }
  const double t2 = platform::monotonic_seconds();
  stats_.solve_seconds += t1 - t0;
  stats_.render_seconds += t2 - t1;
  return Status::ok();
}

const std::string& Retargeter::warning() const {
  static const std::string kNone;
  return analyzer_ ? analyzer_->warning() : kNone;
}

}  // namespace sr
