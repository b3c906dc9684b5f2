/* embed_example: how a player embeds libstereoretarget. It makes a moving
 * synthetic stereo pair itself (a player would hand over decoded frames),
 * retargets 16:9 eyes to 4:3 through the C interface, and prints one line per
 * output frame: its pts and a checksum of its luma.
 *   embed_example [FRAMES]
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <stereoretarget.h>

enum { W = 320, H = 180 };

static uint8_t planes[2][3][W * H];

static void make_eye(int eye, int frame) {
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) planes[eye][0][y * W + x] = (uint8_t)(16 + ((x + 3 * frame + 8 * eye) ^ y) % 220);
  memset(planes[eye][1], 128 - 40 * eye, W * H);
  memset(planes[eye][2], 128 + 40 * eye, W * H);
}

static void wrap(int eye, int64_t pts, sr_picture *p) {
  for (int i = 0; i < 3; ++i) {
    p->data[i] = planes[eye][i];
    p->stride[i] = i == 0 ? W : (W + 1) / 2;
  }
  p->width = W;
  p->height = H;
  p->pts = pts;
}

static int drain(sr_context *ctx, int *received) {
  sr_picture out;
  int rc;
  while ((rc = sr_receive_frame(ctx, &out)) == SR_OK) {
    uint32_t sum = 0;
    for (int y = 0; y < out.height; ++y)
      for (int x = 0; x < out.width; ++x) sum = sum * 31u + out.data[0][y * out.stride[0] + x];
    printf("frame pts=%lld size=%dx%d luma=%08x\n", (long long)out.pts, out.width, out.height, sum);
    ++*received;
  }
  return rc;
}

int main(int argc, char **argv) {
  const int frames = argc > 1 ? atoi(argv[1]) : 10;
  sr_settings settings;
  sr_default_settings(&settings);
  settings.eye_width = W;
  settings.eye_height = H;
  settings.aspect_w = 4;
  settings.aspect_h = 3;
  settings.method = "linear";
  sr_context *ctx = NULL;
  if (sr_open(&settings, &ctx) != SR_OK) {
    fprintf(stderr, "embed_example: error: %s\n", sr_open_error());
    return 1;
  }
  int width = 0, height = 0, eye_w = 0, eye_h = 0, received = 0;
  sr_output_size(ctx, &width, &height, &eye_w, &eye_h);
  printf("libstereoretarget %s: %dx%d per eye -> %dx%d per eye, frames %dx%d\n", sr_version(), W, H, eye_w, eye_h,
         width, height);
  for (int f = 0; f < frames; ++f) {
    sr_picture left, right;
    make_eye(0, f);
    make_eye(1, f);
    wrap(0, f, &left);
    wrap(1, f, &right);
    int rc;
    while ((rc = sr_send_frame(ctx, &left, &right)) == SR_EAGAIN) drain(ctx, &received);
    if (rc != SR_OK) {
      fprintf(stderr, "embed_example: error: %s\n", sr_error_message(ctx));
      sr_close(&ctx);
      return 1;
    }
    drain(ctx, &received);
  }
  sr_flush(ctx);
  const int rc = drain(ctx, &received);
  sr_close(&ctx);
  printf("received %d of %d frames (%s)\n", received, frames, rc == SR_EOF ? "eof" : "error");
  return rc == SR_EOF && received == frames ? 0 : 1;
}
