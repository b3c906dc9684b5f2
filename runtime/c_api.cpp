// The C interface (stereoretarget.h) over the Retargeter.
#include <cstring>
#include <exception>
#include <new>
#include <string>

#include "runtime/retargeter.h"
#include "runtime/stereoretarget.h"

struct sr_context {
  sr::Retargeter retargeter;
  std::string error;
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

static int open_unguarded(const sr_settings* settings, sr_context** out) {
  *out = nullptr;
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
  sr_context* ctx = new (std::nothrow) sr_context;
  if (!ctx) {
    g_open_error = "out of memory";
    return SR_ENOMEM;
  }
  const sr::Status s = ctx->retargeter.open(rs);
  if (!s.is_ok()) {
    g_open_error = s.message();
    delete ctx;
    return to_code(s);
  }
  *out = ctx;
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

int sr_latency_frames(const sr_context* ctx) { return ctx ? ctx->retargeter.latency_frames() : 0; }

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

int sr_receive_frame(sr_context* ctx, sr_picture* out) {
  if (!ctx || !out) return no_context();
  return guarded(&ctx->error, [&] {
    const sr::Image420* frame = nullptr;
    int64_t pts = 0;
    const sr::Status s = ctx->retargeter.pull(&frame, &pts);
    if (!s.is_ok()) return fail(ctx, s);
    // The picture is read-only for the caller; the C struct has no const.
    auto* image = const_cast<sr::Image420*>(frame);
    for (int p = 0; p < sr::Image420::kPlanes; ++p) {
      out->data[p] = image->data(p);
      out->stride[p] = image->stride(p);
    }
    out->width = frame->width();
    out->height = frame->height();
    out->pts = pts;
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
