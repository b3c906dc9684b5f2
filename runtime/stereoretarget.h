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
 * Ownership: sr_send_frame copies the caller's planes; the caller keeps them.
 * A picture from sr_receive_frame belongs to the context and stays valid
 * until the next sr_receive_frame, sr_reset or sr_close.
 * Memory: every buffer is allocated in sr_open; send and receive never
 * allocate. Thread safety: one context per thread at a time.
 * Units: sizes in pixels; display sizes are the eye as shown (a half-width
 * eye is displayed at twice its stored width); pts is the caller's.
 */
#ifndef STEREORETARGET_H
#define STEREORETARGET_H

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

typedef struct sr_context sr_context;

typedef struct sr_settings {
  int eyes;                     /* 2 for stereo, 1 for mono */
  int eye_width, eye_height;    /* each source eye as stored */
  int display_width, display_height; /* each source eye as shown (0: as stored) */
  int target_width, target_height;   /* each output eye as shown; or 0 and an aspect: */
  int aspect_w, aspect_h;            /* target aspect, e.g. 4:3 (used when target_width is 0) */
  const char *method;           /* "linear" (default), "crop", "letterbox" */
  const char *out_layout;       /* "sbs" (default for stereo), "sbs-half", "tab", "tab-half", "left", "right" */
} sr_settings;

typedef struct sr_picture {
  uint8_t *data[3];
  int stride[3];
  int width, height;
  int64_t pts;
} sr_picture;

/* Fills `settings` with the defaults (zeros and NULLs are defaults too). */
SR_API void sr_default_settings(sr_settings *settings);
/* On failure *out is NULL and the return value says why; sr_open_error()
 * holds the message of the last failed sr_open on this thread. */
SR_API int sr_open(const sr_settings *settings, sr_context **out);
SR_API const char *sr_open_error(void);
/* The output frame size and per-eye size (stored pixels). */
SR_API void sr_output_size(const sr_context *ctx, int *width, int *height, int *eye_width, int *eye_height);
/* Frames between a send and the receive that returns it. */
SR_API int sr_latency_frames(const sr_context *ctx);
SR_API int sr_send_frame(sr_context *ctx, const sr_picture *left, const sr_picture *right);
SR_API int sr_receive_frame(sr_context *ctx, sr_picture *out);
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
