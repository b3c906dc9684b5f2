// The C interface (stereoretarget.h) over the Retargeter.
#include <algorithm>
#include <cstring>
#include <exception>
#include <memory>
#include <new>
#include <string>

#include "runtime/retargeter.h"
#include "runtime/stereoretarget.h"

struct sr_context {
  sr::Retargeter retargeter;
  std::string error;
  bool warp = false;  // the method analyses the frames (sr_frame_significance)
};

namespace {

thread_local std::string g_open_error;

int to_code(const sr::Status& s) {
  switch (s.code()) {
    case sr::StatusCode::kOk: return SR_OK;
    case sr::StatusCode::kAgain: return SR_EAGAIN;
    case sr::StatusCode::kEof: return SR_EOF;
    case sr::StatusCode::kNoMemory: return SR_ENOMEM;
    case sr::StatusCode::kInternal: return SR_EINTERNAL;
    default: return SR_EINVAL;
  }
}

int fail(sr_context* ctx, const sr::Status& s) {
  if (ctx && !s.is_again() && !s.is_eof()) ctx->error = s.message();
  return to_code(s);
}

bool copy_picture(const sr_picture& in, sr::Image420& out) {
  if (!in.data[0] || !in.data[1] || !in.data[2] || in.width != out.width() || in.height != out.height()) return false;
  for (int p = 0; p < sr::Image420::kPlanes; ++p)
    for (int r = 0; r < out.plane_height(p); ++r)
      std::memcpy(out.row(p, r), in.data[p] + static_cast<std::ptrdiff_t>(r) * in.stride[p], out.plane_width(p));
  return true;
}

void to_picture(sr::Image420& image, int64_t pts, sr_picture* out) {
  for (int p = 0; p < sr::Image420::kPlanes; ++p) {
    out->data[p] = image.data(p);
    out->stride[p] = image.stride(p);
  }
  out->width = image.width();
  out->height = image.height();
  out->pts = pts;
}

// No exception may cross the C interface (a C caller cannot catch it, and
// unwinding through C frames is undefined): every entry point runs its body
// here. Out of memory becomes SR_ENOMEM, anything else SR_EINTERNAL, with
// the message kept where sr_error_message / sr_open_error read it.
template <typename Body>
int guarded(std::string* error, Body&& body) noexcept {
  try {
    return body();
  } catch (const std::bad_alloc&) {
    try {
      if (error) *error = "out of memory";
    } catch (...) {
    }
    return SR_ENOMEM;
  } catch (const std::exception& e) {
    try {
      if (error) *error = std::string("internal error: ") + e.what();
    } catch (...) {
    }
    return SR_EINTERNAL;
  } catch (...) {
    try {
      if (error) *error = "internal error: unknown exception";
    } catch (...) {
    }
    return SR_EINTERNAL;
  }
}

int no_context() { return SR_EINVAL; }

}  // namespace

extern "C" {

void sr_default_settings(sr_settings* settings) {
  std::memset(settings, 0, sizeof(*settings));
  settings->eyes = 2;
}

// The library's settings from the C ones; SR_OK, or an error code with
// g_open_error saying why.
static int retarget_settings_from(const sr_settings* settings, sr::RetargetSettings* out) {
  g_open_error.clear();
  if (!settings || settings->eyes < 1 || settings->eyes > 2) {
    g_open_error = "settings.eyes must be 1 or 2";
    return SR_EINVAL;
  }
  sr::RetargetSettings rs;
  rs.eyes = settings->eyes;
  rs.source_eye.stored = {settings->eye_width, settings->eye_height};
  rs.source_eye.display = {settings->display_width ? settings->display_width : settings->eye_width,
                           settings->display_height ? settings->display_height : settings->eye_height};
  if (rs.source_eye.stored.width < 32 || rs.source_eye.stored.height < 32) {
    g_open_error = "each eye must be at least 32x32 pixels";
    return SR_EINVAL;
  }
  if (settings->target_width > 0) {
    rs.target_eye_display = {settings->target_width, settings->target_height};
    if (settings->target_width < 32 || settings->target_height < 32 || settings->target_width % 2 ||
        settings->target_height % 2) {
      g_open_error = "the target eye must be even and at least 32x32 pixels";
      return SR_EINVAL;
    }
  } else {
    const sr::Status s = sr::target_size_from_aspect(rs.source_eye.display, settings->aspect_w, settings->aspect_h,
                                                     &rs.target_eye_display);
    if (!s.is_ok()) {
      g_open_error = s.message();
      return to_code(s);
    }
  }
  const auto method = sr::parse_method(settings->method ? settings->method : "linear");
  if (!method) {
    g_open_error = std::string("unknown method '") + settings->method + "'";
    return SR_EINVAL;
  }
  rs.method = *method;
  const auto layout = sr::parse_out_layout(settings->out_layout ? settings->out_layout : "same");
  if (!layout) {
    g_open_error = std::string("unknown out_layout '") + settings->out_layout + "'";
    return SR_EINVAL;
  }
  rs.out_layout = *layout;
  rs.same_layout = sr::StereoLayout::kSbs;
  if (settings->same_layout) {
    const auto same = sr::parse_stereo_layout(settings->same_layout);
    if (!same) {
      g_open_error = std::string("unknown same_layout '") + settings->same_layout +
                     "' (sbs, sbs-half, tab, tab-half, mono)";
      return SR_EINVAL;
    }
    rs.same_layout = *same;
  }
  if (settings->frame_rate < 0 || settings->grid_cols < 0 || settings->grid_rows < 0 || settings->window < 0 ||
      settings->stride < 0 || settings->debug_every < 0 || settings->protect_count < 0 || settings->threads < 0 ||
      settings->threads > 2 || (settings->protect_count > 0 && !settings->protect)) {
    g_open_error = "a negative setting, threads over 2, or protect_count without protect";
    return SR_EINVAL;
  }
  if (settings->frame_rate > 0) rs.frame_rate = settings->frame_rate;
  rs.grid_cols = settings->grid_cols;
  rs.grid_rows = settings->grid_rows;
  if (settings->window > 0) rs.window = settings->window;
  if (settings->stride > 0) rs.stride = settings->stride;
  rs.solver_cold = settings->solver_cold != 0;
  rs.solver_check = settings->solver_check != 0;
  for (int i = 0; i < settings->protect_count; ++i) {
    const sr_protect_region& p = settings->protect[i];
    rs.protect.push_back(sr::ProtectRegion{p.t0, p.t1, p.x, p.y, p.width, p.height});
  }
  if (settings->debug_dir) rs.debug_dir = settings->debug_dir;
  if (settings->debug_every > 0) rs.debug_every = settings->debug_every;
  rs.threads = settings->threads > 0 ? settings->threads : 1;
  rs.borrowed_input = settings->borrowed_input != 0;
  *out = std::move(rs);
  return SR_OK;
}

static int open_unguarded(const sr_settings* settings, sr_context** out) {
  *out = nullptr;
  sr::RetargetSettings rs;
  if (const int code = retarget_settings_from(settings, &rs); code != SR_OK) return code;
  // Owned here until the open succeeds: Retargeter::open may also throw
  // (std::bad_alloc from a stage's arrays), which guarded() turns into
  // SR_ENOMEM, and the context must not leak on that path either (the
  // allocation-failure fuzzer found that leak).
  std::unique_ptr<sr_context> ctx(new (std::nothrow) sr_context);
  if (!ctx) {
    g_open_error = "out of memory";
    return SR_ENOMEM;
  }
  const sr::Status s = ctx->retargeter.open(rs);
  if (!s.is_ok()) {
    g_open_error = s.message();
    return to_code(s);
  }
  ctx->warp = sr::is_warp_method(rs.method);
  *out = ctx.release();
  return SR_OK;
}

int sr_open(const sr_settings* settings, sr_context** out) {
  if (!out) return SR_EINVAL;
  *out = nullptr;
  return guarded(&g_open_error, [&] { return open_unguarded(settings, out); });
}

const char* sr_open_error(void) { return g_open_error.c_str(); }

void sr_output_size(const sr_context* ctx, int* width, int* height, int* eye_width, int* eye_height) {
  if (!ctx) return;
  const sr::OutputGeometry& g = ctx->retargeter.output_geometry();
  if (width) *width = g.packed.width;
  if (height) *height = g.packed.height;
  if (eye_width) *eye_width = g.eye.stored.width;
  if (eye_height) *eye_height = g.eye.stored.height;
}

void sr_get_output_info(const sr_context* ctx, sr_output_info* info) {
  if (!ctx || !info) return;
  const sr::OutputGeometry& g = ctx->retargeter.output_geometry();
  *info = sr_output_info{};
  info->width = g.packed.width;
  info->height = g.packed.height;
  // Half packings store each eye squeezed; shown, the frame is two display eyes.
  sr::Size display = g.eye.display;
  if (g.packing == sr::StereoLayout::kSbs || g.packing == sr::StereoLayout::kSbsHalf) display.width *= 2;
  if (g.packing == sr::StereoLayout::kTab || g.packing == sr::StereoLayout::kTabHalf) display.height *= 2;
  info->display_width = display.width;
  info->display_height = display.height;
  info->eye_width = g.eye.stored.width;
  info->eye_height = g.eye.stored.height;
  info->eye_display_width = g.eye.display.width;
  info->eye_display_height = g.eye.display.height;
  info->packing = sr::stereo_layout_name(g.packing);
  info->eyes = g.eyes;
  info->anaglyph = g.anaglyph ? 1 : 0;
  info->eye_source[0] = g.eye_source[0];
  info->eye_source[1] = g.eye_source[1];
}

int sr_latency_frames(const sr_context* ctx) { return ctx ? ctx->retargeter.latency_frames() : 0; }

const char* sr_warning(const sr_context* ctx) {
  if (!ctx || ctx->retargeter.warning().empty()) return nullptr;
  return ctx->retargeter.warning().c_str();
}

int sr_send_frame(sr_context* ctx, const sr_picture* left, const sr_picture* right) {
  if (!ctx) return no_context();
  return guarded(&ctx->error, [&] {
    sr::Image420 *l = nullptr, *r = nullptr;
    const sr::Status s = ctx->retargeter.input_slot(&l, &r);
    if (!s.is_ok()) return fail(ctx, s);
    if (!left || !copy_picture(*left, *l) || (r && (!right || !copy_picture(*right, *r))))
      return fail(ctx, sr::invalid_argument("a picture is missing or does not have the eye size given at open"));
    return fail(ctx, ctx->retargeter.commit_input(left->pts));
  });
}

int sr_send_frame_borrowed(sr_context* ctx, const sr_picture* left, const sr_picture* right, sr_release_fn release,
                           void* opaque) {
  if (!ctx) return no_context();
  return guarded(&ctx->error, [&] {
    // Views of the caller's planes (no allocation, no copy).
    sr::Image420 eyes[2];
    const sr_picture* pictures[2] = {left, right};
    for (int e = 0; e < 2; ++e) {
      const sr_picture* p = pictures[e];
      if (!p) continue;  // commit_borrowed says which eye a source needs
      if (!p->data[0] || !p->data[1] || !p->data[2])
        return fail(ctx, sr::invalid_argument("a borrowed picture is missing a plane"));
      eyes[e].wrap(p->width, p->height, p->data, p->stride);
    }
    if (!left) return fail(ctx, sr::invalid_argument("a borrowed picture is missing"));
    return fail(ctx, ctx->retargeter.commit_borrowed(eyes[0], right ? &eyes[1] : nullptr, left->pts, release, opaque));
  });
}

int sr_borrowed_frames_max(const sr_context* ctx) {
  return ctx && ctx->retargeter.borrows_input() ? ctx->retargeter.borrowed_frames_max() : 0;
}

int sr_borrowed_frames_for(const sr_settings* settings) {
  sr::RetargetSettings rs;
  int frames = 0;
  guarded(&g_open_error, [&] {
    const int code = retarget_settings_from(settings, &rs);
    // The ring of Retargeter::open, and the frame last received.
    if (code == SR_OK && rs.borrowed_input) frames = sr::Retargeter::ring_frames_for(rs) + 1;
    return code;
  });
  return frames;
}

int sr_input_pictures(sr_context* ctx, sr_picture* left, sr_picture* right) {
  if (!ctx || !left) return no_context();
  return guarded(&ctx->error, [&] {
    sr::Image420 *l = nullptr, *r = nullptr;
    const sr::Status s = ctx->retargeter.input_slot(&l, &r);
    if (!s.is_ok()) return fail(ctx, s);
    to_picture(*l, 0, left);
    if (r && right) to_picture(*r, 0, right);
    return SR_OK;
  });
}

int sr_commit_input(sr_context* ctx, int64_t pts) {
  if (!ctx) return no_context();
  return guarded(&ctx->error, [&] { return fail(ctx, ctx->retargeter.commit_input(pts)); });
}

int sr_frame_mesh(const sr_context* ctx, int output_eye, sr_mesh* mesh) {
  if (!ctx || !mesh || output_eye < 0 || output_eye > 1) return SR_EINVAL;
  const sr::WarpMesh& m = ctx->retargeter.mesh(output_eye);
  // sr_vertex and Vec2f are both two floats, x then y.
  static_assert(sizeof(sr_vertex) == sizeof(sr::Vec2f) && alignof(sr_vertex) == alignof(sr::Vec2f));
  mesh->cols = m.cols;
  mesh->rows = m.rows;
  mesh->source = reinterpret_cast<const sr_vertex*>(m.source.data());
  mesh->output = reinterpret_cast<const sr_vertex*>(m.output.data());
  mesh->crop_x = m.crop.x;
  mesh->crop_y = m.crop.y;
  mesh->crop_width = m.crop.width;
  mesh->crop_height = m.crop.height;
  return SR_OK;
}

int sr_frame_significance(sr_context* ctx, int output_eye, float* out, int count) {
  if (!ctx) return no_context();
  return guarded(&ctx->error, [&] {
    // The baselines never run the analysis: a status of its own, so a caller
    // (the warp export) can tell "nothing to give" from a mistake.
    if (!ctx->warp) {
      ctx->error = "the method has no significance (only floating and fixed analyse the frames)";
      return SR_ENODATA;
    }
    const sr::OutputGeometry& g = ctx->retargeter.output_geometry();
    if (output_eye < 0 || output_eye >= g.eyes)
      return fail(ctx, sr::invalid_argument("sr_frame_significance: output eye " + std::to_string(output_eye) +
                                            " of an output of " + std::to_string(g.eyes) + " eye(s)"));
    const std::vector<float>* q = ctx->retargeter.significance(output_eye);
    if (!q) return fail(ctx, sr::Status::again());
    if (!out || count != static_cast<int>(q->size()))
      return fail(ctx, sr::invalid_argument("sr_frame_significance: count must be cols * rows = " +
                                            std::to_string(q->size()) + ", got " + std::to_string(count)));
    std::copy(q->begin(), q->end(), out);
    return SR_OK;
  });
}

int sr_source_picture(const sr_context* ctx, sr_picture* out) {
  if (!ctx || !out) return SR_EINVAL;
  const sr::Image420* source = ctx->retargeter.pulled_source();
  if (!source) return SR_EAGAIN;
  // Read-only for the caller, as a received picture.
  to_picture(*const_cast<sr::Image420*>(source), 0, out);
  return SR_OK;
}

int sr_change_target(sr_context* ctx, int target_width, int target_height) {
  if (!ctx) return no_context();
  return guarded(&ctx->error,
                 [&] { return fail(ctx, ctx->retargeter.change_target(sr::Size{target_width, target_height})); });
}

int sr_change_source(sr_context* ctx, int eye_width, int eye_height, int display_width, int display_height) {
  if (!ctx) return no_context();
  return guarded(&ctx->error, [&] {
    sr::EyeGeometry eye;
    eye.stored = {eye_width, eye_height};
    eye.display = {display_width ? display_width : eye_width, display_height ? display_height : eye_height};
    return fail(ctx, ctx->retargeter.change_source(eye));
  });
}

size_t sr_pool_bytes(const sr_context* ctx) { return ctx ? ctx->retargeter.pool_bytes() : 0; }

size_t sr_pool_bytes_for_source(const sr_context* ctx, int eye_width, int eye_height) {
  return ctx ? ctx->retargeter.pool_bytes_for_source(sr::Size{eye_width, eye_height}) : 0;
}

void sr_get_stats(const sr_context* ctx, sr_stats* out) {
  if (!ctx || !out) return;
  const sr::RetargetStats& s = ctx->retargeter.stats();
  *out = sr_stats{};
  out->frames_in = s.frames_in;
  out->frames_out = s.frames_out;
  out->analysis_seconds = s.analysis_seconds;
  out->solve_seconds = s.solve_seconds;
  out->render_seconds = s.render_seconds;
  out->uncovered_pixels = s.uncovered_pixels;
  out->scene_cuts = s.scene_cuts;
  out->windows = s.windows;
  out->fallback_windows = s.fallback_windows;
  out->degenerate_windows = s.degenerate_windows;
  out->nonconverged_windows = s.nonconverged_windows;
  out->nan_windows = s.nan_windows;
  out->fold_windows = s.fold_windows;
  out->coverage_windows = s.coverage_windows;
  out->iterations_total = s.iterations_total;
  out->iterations_max = s.iterations_max;
  out->residual_max = s.residual_max;
  out->error_px_max = s.error_px_max;
  out->fold_repairs = s.fold_repairs;
  out->coverage_repairs = s.coverage_repairs;
  out->fold_spreads = s.fold_spreads;
  out->fold_spread_px_max = s.fold_spread_px_max;
  out->regions_total = s.regions_total;
  out->degenerate_frames_uniform = s.degenerate_frames_uniform;
  out->degenerate_frames_filled = s.degenerate_frames_filled;
  static_assert(SR_MAX_FALLBACK_RECORDS == sr::RetargetStats::kMaxFallbackRecords);
  out->fallback_records_kept = s.fallback_records_kept;
  for (int i = 0; i < s.fallback_records_kept; ++i)
    out->fallback_records[i] = sr_fallback{s.fallback_records[i].first_frame, s.fallback_records[i].frames,
                                           s.fallback_records[i].reason};
}

int sr_receive_frame(sr_context* ctx, sr_picture* out) {
  if (!ctx || !out) return no_context();
  return guarded(&ctx->error, [&] {
    const sr::Image420* frame = nullptr;
    int64_t pts = 0;
    const sr::Status s = ctx->retargeter.pull(&frame, &pts);
    if (!s.is_ok()) return fail(ctx, s);
    // The picture is read-only for the caller; the C struct has no const.
    to_picture(*const_cast<sr::Image420*>(frame), pts, out);
    return SR_OK;
  });
}

int sr_flush(sr_context* ctx) {
  if (!ctx) return no_context();
  return guarded(&ctx->error, [&] { return fail(ctx, ctx->retargeter.flush()); });
}

void sr_reset(sr_context* ctx) {
  if (!ctx) return;
  guarded(&ctx->error, [&] {
    ctx->retargeter.reset();
    return SR_OK;
  });
}

void sr_close(sr_context** ctx) {
  if (!ctx || !*ctx) return;
  delete *ctx;
  *ctx = nullptr;
}

const char* sr_error_message(const sr_context* ctx) { return ctx ? ctx->error.c_str() : ""; }

const char* sr_version(void) { return SR_VERSION_STRING; }

}  // extern "C"
