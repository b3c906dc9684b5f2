/* libstereoretarget: the C interface a player links.
 *
 * Decoded eye pairs go in, retargeted packed frames come out, with "feed me /
 * drain me" on both sides (the shape of dav1d_send_data / dav1d_get_picture):
 *
 *   sr_context *ctx;  sr_open(&settings, &ctx);
 *   for each decoded pair:
 *     while (sr_send_frame(ctx, &left, &right) == SR_EAGAIN)
 *       drain: while (sr_receive_frame(ctx, &out) == SR_OK) show(&out);
 *     while (sr_receive_frame(ctx, &out) == SR_OK) show(&out);
 *   at the end or at a seek: sr_flush(ctx), then receive until SR_EOF;
 *   after a seek, sr_reset(ctx) drops what is held and keeps the memory.
 *   sr_close(&ctx);
 *
 * Pictures are 8-bit planar YUV 4:2:0 (chroma ceil(w/2) x ceil(h/2)).
 * Ownership: sr_send_frame copies the caller's planes; the caller keeps them
 * (sr_send_frame_borrowed lends them instead, until a release callback).
 * A picture from sr_receive_frame belongs to the context and stays valid
 * until the next sr_receive_frame, sr_reset or sr_close.
 * Memory: every buffer is allocated in sr_open; send and receive never
 * allocate. Thread safety: one context per thread at a time.
 * Units: sizes in pixels; display sizes are the eye as shown (a half-width
 * eye is displayed at twice its stored width); pts is the caller's.
 */
#ifndef STEREORETARGET_H
#define STEREORETARGET_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#if defined(__GNUC__)
#define SR_API __attribute__((visibility("default")))
#else
#define SR_API
#endif

#define SR_OK 0
#define SR_EAGAIN 1     /* not now: drain (send) or feed (receive) first */
#define SR_EOF 2        /* flushed and drained */
#define SR_EINVAL (-1)  /* bad settings or picture; sr_error_message() says which */
#define SR_ENOMEM (-2)
#define SR_EINTERNAL (-3)
#define SR_ENODATA (-4) /* the method has no such data (sr_frame_significance of a baseline method) */

typedef struct sr_context sr_context;

typedef struct sr_protect_region {
  double t0, t1;                /* seconds of the stream (pts / frame_rate) */
  int x, y, width, height;      /* display pixels of the source eye */
} sr_protect_region;

/* Fields may be added at the end in later versions: fill with
 * sr_default_settings, then set what you need. */
typedef struct sr_settings {
  int eyes;                     /* 2 for stereo, 1 for mono */
  int eye_width, eye_height;    /* each source eye as stored */
  int display_width, display_height; /* each source eye as shown (0: as stored) */
  int target_width, target_height;   /* each output eye as shown; or 0 and an aspect: */
  int aspect_w, aspect_h;            /* target aspect, e.g. 4:3 (used when target_width is 0) */
  const char *method;           /* "floating", "fixed", "linear" (default), "crop", "letterbox",
                                   "nonlinear", "widezoom" */
  const char *out_layout;       /* "same" (default), "sbs", "sbs-half", "tab", "tab-half", "left", "right",
                                   "anaglyph", "anaglyph-dubois" */
  const char *same_layout;      /* what "same" packs as: the input's "sbs" (default), "sbs-half", "tab",
                                   "tab-half", "mono" */
  double frame_rate;            /* frames per second of the pts (protect times); 0: 30 */
  /* The warp methods (floating, fixed): */
  int grid_cols, grid_rows;     /* mesh cells per eye (0: about 32 x 18) */
  int window, stride;           /* frames solved together, and by how many the window slides (0: 30, 8) */
  int solver_cold;              /* nonzero: start every window cold (to measure the warm start) */
  int solver_check;             /* nonzero: also solve every window to convergence (sr_stats.error_px_max) */
  const sr_protect_region *protect; /* content the user marks as significant (copied at open) */
  int protect_count;
  const char *debug_dir;        /* PNG images of the analysis every debug_every frames (NULL: none) */
  int debug_every;              /* 0: 30 */
  int threads;                  /* 1 (default) or 2: the eyes render in parallel, and the warps analyse and solve on threads of their own */
  int borrowed_input;           /* nonzero: frames come by sr_send_frame_borrowed only, read in place; the
                                   context allocates no input pictures (at 1080p sbs, ~240 MB for a warp) */
} sr_settings;

typedef struct sr_picture {
  uint8_t *data[3];
  int stride[3];
  int width, height;
  int64_t pts;
} sr_picture;

/* What an output frame is. */
typedef struct sr_output_info {
  int width, height;                 /* the packed frame, stored pixels */
  int display_width, display_height; /* the packed frame as shown (half packings are stored squeezed) */
  int eye_width, eye_height;         /* an output eye, stored */
  int eye_display_width, eye_display_height; /* an output eye as shown */
  const char *packing;               /* "sbs", "sbs-half", "tab", "tab-half", or "mono" (one eye, anaglyph) */
  int eyes;                          /* eyes rendered (2 for a stereo packing and for anaglyph) */
  int anaglyph;                      /* nonzero: both eyes mixed into one picture */
  int eye_source[2];                 /* the source eye (0 left, 1 right) of output eye i */
} sr_output_info;

/* The warp of one output eye of a frame: output pixel (u, v) shows the warped
 * point (crop_x + u + 0.5, crop_y + v + 0.5); the warped frame maps to the
 * source eye through the mesh, vertex by vertex. Display pixels of the eye
 * (pixel i spans [i, i + 1)); vertex (c, r) at index r * (cols + 1) + c. */
typedef struct sr_vertex {
  float x, y;
} sr_vertex;
typedef struct sr_mesh {
  int cols, rows;               /* cells; (cols + 1) x (rows + 1) vertices */
  const sr_vertex *source;      /* the vertices on the source eye */
  const sr_vertex *output;      /* the same vertices in the warped frame */
  float crop_x, crop_y;         /* the critical region shown, in warped coordinates */
  int crop_width, crop_height;
} sr_mesh;

/* One window that fell back to the linear method. */
typedef struct sr_fallback {
  int64_t first_frame;          /* input frame index of the window's first frame */
  int frames;
  const char *reason;           /* "degenerate", "nan", "no convergence", "fold", "coverage" (static) */
} sr_fallback;

#define SR_MAX_FALLBACK_RECORDS 32
typedef struct sr_stats {
  int64_t frames_in, frames_out;
  double analysis_seconds, solve_seconds, render_seconds; /* time spent in each stage */
  int64_t uncovered_pixels, scene_cuts;
  /* The warp methods, per solved window: */
  int64_t windows, fallback_windows;
  int64_t degenerate_windows, nonconverged_windows, nan_windows, fold_windows, coverage_windows; /* by reason */
  int64_t iterations_total, iterations_max;
  double residual_max, error_px_max;  /* error_px_max with solver_check only: largest distance of an emitted
                                         vertex from its window solved to convergence, output px */
  int64_t fold_repairs, coverage_repairs, fold_spreads;
  double fold_spread_px_max;          /* largest shown vertex move of a fold spread, output px */
  int64_t regions_total;              /* analysis regions summed over frames */
  int64_t degenerate_frames_uniform, degenerate_frames_filled;
  int fallback_records_kept;          /* the first SR_MAX_FALLBACK_RECORDS fallback windows */
  sr_fallback fallback_records[SR_MAX_FALLBACK_RECORDS];
} sr_stats;

/* Fills `settings` with the defaults (zeros and NULLs are defaults too). */
SR_API void sr_default_settings(sr_settings *settings);
/* On failure *out is NULL and the return value says why; sr_open_error()
 * holds the message of the last failed sr_open on this thread. */
SR_API int sr_open(const sr_settings *settings, sr_context **out);
SR_API const char *sr_open_error(void);
/* The output frame size and per-eye size (stored pixels). */
SR_API void sr_output_size(const sr_context *ctx, int *width, int *height, int *eye_width, int *eye_height);
/* All of the output geometry. It changes after sr_change_target, at the
 * first frame of the new target: compare after each receive. */
SR_API void sr_get_output_info(const sr_context *ctx, sr_output_info *info);
/* Frames between a send and the receive that returns it. */
SR_API int sr_latency_frames(const sr_context *ctx);
/* One line when the context works with less than it could (the warps' people
 * cue is off because Debian's opencv-data cascades are absent), for the player
 * to show; NULL when there is nothing to say. Owned by the context, valid
 * until the next sr_open, sr_change_source or sr_close on it. */
SR_API const char *sr_warning(const sr_context *ctx);
SR_API int sr_send_frame(sr_context *ctx, const sr_picture *left, const sr_picture *right);
/* Without the copy of sr_send_frame: the context's next input eyes, to be
 * written by the caller (right untouched for mono), then committed with
 * their pts. SR_EAGAIN when full: receive first. Receiving between the two
 * is allowed (the pictures stay valid and are not the frame received nor its
 * sr_source_picture), so another thread may write them meanwhile. */
SR_API int sr_input_pictures(sr_context *ctx, sr_picture *left, sr_picture *right);
SR_API int sr_commit_input(sr_context *ctx, int64_t pts);
/* No copy at all (a context opened with borrowed_input): the context reads
 * the caller's own planes in place, and they must stay valid and unchanged
 * until it calls release(opaque). It does so once per frame, in send order,
 * on the caller's thread, inside a later call on this context (receive,
 * send, sr_reset, sr_change_source, sr_close): once the frame was received
 * and the next one sent (until then it is sr_source_picture), or when it is
 * dropped. So up to sr_borrowed_frames_max frames are held at once.
 * SR_EAGAIN (full: receive first) and SR_EINVAL take nothing: release is not
 * called for them. After any other result release is owed, and may already
 * have been called. pts is left->pts. */
typedef void (*sr_release_fn)(void *opaque);
SR_API int sr_send_frame_borrowed(sr_context *ctx, const sr_picture *left, const sr_picture *right,
                                  sr_release_fn release, void *opaque);
/* The most frames a borrowed_input context holds at once (0 otherwise). */
SR_API int sr_borrowed_frames_max(const sr_context *ctx);
/* What sr_borrowed_frames_max will be for a context opened with these
 * settings (0 when they do not ask for borrowed_input, or are not valid:
 * sr_open_error then says why), so that a decoder can size its pool of
 * pictures and start before the context opens. */
SR_API int sr_borrowed_frames_for(const sr_settings *settings);
SR_API int sr_receive_frame(sr_context *ctx, sr_picture *out);
/* The warp of the frame last received, for output eye 0 or 1 (baselines too:
 * every method is a mesh; before the first frame, its grid is still right).
 * Valid until the next receive. */
SR_API int sr_frame_mesh(const sr_context *ctx, int output_eye, sr_mesh *mesh);
/* The significance the warp protects in the frame last received, for output
 * eye 0 or 1: the enhanced significance w in [0.1, 1] (Eq. 1 of the paper;
 * 0.1 is the floor of content no object claims) of each quad of the source
 * eye that output eye shows, row-major (quad (c, r) at r * cols + c, the
 * cols x rows of sr_frame_mesh). Copies `count` = cols * rows floats to out.
 * Only the warp methods (floating, fixed) analyse frames: SR_ENODATA for the
 * baselines; SR_EAGAIN before the first frame; SR_EINVAL for a wrong count
 * or an output eye the output does not have. Never allocates. */
SR_API int sr_frame_significance(sr_context *ctx, int output_eye, float *out, int count);
/* The source eye behind the frame last received (output eye 0's), as the
 * context holds it; valid until the next sr_input_pictures / sr_send_frame. */
SR_API int sr_source_picture(const sr_context *ctx, sr_picture *out);
/* A new per-eye target (display geometry), e.g. the window was resized. The
 * frames held are finished for the old target. SR_EAGAIN while an earlier
 * change has not reached the output yet: ask again later. A resize
 * allocates; the frames between resizes do not. */
SR_API int sr_change_target(sr_context *ctx, int target_width, int target_height);
/* The source eyes changed size mid-stream: flush and drain first. Reopens
 * what is sized from the source and keeps the target, the output and the
 * stats; on failure the old size stays open. */
SR_API int sr_change_source(sr_context *ctx, int eye_width, int eye_height, int display_width, int display_height);
/* Bytes of the picture pools allocated at open, and what they would be
 * after sr_change_source to eyes of that stored size. */
SR_API size_t sr_pool_bytes(const sr_context *ctx);
SR_API size_t sr_pool_bytes_for_source(const sr_context *ctx, int eye_width, int eye_height);
SR_API void sr_get_stats(const sr_context *ctx, sr_stats *stats);
SR_API int sr_flush(sr_context *ctx);
SR_API void sr_reset(sr_context *ctx);
SR_API void sr_close(sr_context **ctx);
/* The message of the last error on this context ("" if none). */
SR_API const char *sr_error_message(const sr_context *ctx);
/* "MAJOR.MINOR.PATCH" */
SR_API const char *sr_version(void);

#ifdef __cplusplus
}
#endif

#endif /* STEREORETARGET_H */
