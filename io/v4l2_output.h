#pragma once
// Writes frames to a V4L2 *output* device, the way `ffmpeg -f v4l2` does:
// VIDIOC_QUERYCAP, VIDIOC_G_FMT / VIDIOC_S_FMT on V4L2_BUF_TYPE_VIDEO_OUTPUT,
// then one write() of a whole frame per frame. The target is v4l2loopback
// (a virtual webcam for OBS, browsers and video calls); docs/V4L2.md.
//
// Memory: the one frame buffer (bytesperline x rows, as the driver reports)
// is allocated by open(); write_video() converts into it and never allocates.
// Blocking: the fd is non-blocking; a write that cannot proceed waits in
// poll() for at most kWriteTimeoutMs, then fails. Pacing sleeps at most
// kMaxPaceWaitSeconds per frame.
// Timestamps: v4l2loopback's write() path takes no timestamp; the capture
// side sees the kernel's clock at the moment of write(). Pacing (on by
// default) holds each frame until its pts, so those timestamps follow the
// source's frame spacing.
// Sizes: width and height must be even (YUYV carries one chroma pair per two
// pixels, and v4l2loopback sizes YU12 as w*h*3/2); odd sizes are refused at
// open() with a message.
// Not thread safe: one thread calls open / write_video / close.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "io/media_types.h"
#include "platform/image.h"
#include "platform/status.h"

namespace sr {

enum class V4l2PixelFormat { kYuyv, kYuv420 };  // V4L2_PIX_FMT_YUYV (default), V4L2_PIX_FMT_YUV420

struct V4l2Settings {
  std::string device;          // "/dev/video0"
  Size size;                   // the packed output frame size (even width and height)
  Rational frame_rate{25, 1};  // of the source; used when pts do not say more
  Rational time_base{1, 25};   // of the pts given to write_video()
  V4l2PixelFormat format = V4l2PixelFormat::kYuyv;
  bool pace = true;            // hold each frame until its pts on a monotonic clock started at the first frame
};

class V4l2Output {
 public:
  // A write that the driver does not accept within this time fails (a hung
  // or vanished consumer must not hang the player).
  static constexpr int kWriteTimeoutMs = 2000;
  // Pacing never sleeps longer than this for one frame: a pts jump forward
  // (or backward, or a stall of more than kMaxLateSeconds) restarts the
  // pacing clock at that frame instead of waiting or bursting.
  static constexpr double kMaxPaceWaitSeconds = 2.0;
  static constexpr double kMaxLateSeconds = 1.0;

  V4l2Output() = default;
  ~V4l2Output();  // closes the fd
  V4l2Output(const V4l2Output&) = delete;
  V4l2Output& operator=(const V4l2Output&) = delete;

  // Opens settings.device, checks it is a V4L2 device with
  // V4L2_CAP_VIDEO_OUTPUT, sets the format and checks what the driver took
  // (pixel format and size exactly; bytesperline and sizeimage are honoured
  // as returned). Allocates the frame buffer. Errors are one line naming the
  // device: missing, not a character device, not a V4L2 device, not an
  // output device, busy, refuses the format, odd size.
  Status open(const V4l2Settings& settings);
  // `frame` has settings.size; `pts` in settings.time_base. Converts into the
  // preallocated buffer, paces (settings.pace), writes the whole frame.
  // Never allocates. A device that went away (ENODEV, EIO) or a write that
  // times out is an error value; the output stays usable only for close().
  Status write_video(const Image420& frame, int64_t pts);
  // Closes the fd. Idempotent.
  Status close();

  // Bytes of the frame buffer (for the pipeline's memory accounting).
  std::size_t pool_bytes() const { return buffer_.capacity(); }
  // What the driver took at open() (for tests and diagnostics).
  uint32_t bytes_per_line() const { return bytes_per_line_; }
  uint32_t size_image() const { return size_image_; }
  int64_t frames_written() const { return frames_written_; }

  // "yuyv" -> kYuyv, "yuv420" (also "yu12", "i420") -> kYuv420.
  static std::optional<V4l2PixelFormat> parse_format(const std::string& name);
  static const char* format_name(V4l2PixelFormat format);  // "YUYV", "YU12"
  // Bytes of one frame laid out with `bytes_per_line` (luma rows for YU12;
  // its chroma rows are bytes_per_line / 2, as V4L2 defines YUV420).
  static std::size_t frame_bytes(V4l2PixelFormat format, Size size, uint32_t bytes_per_line);

 private:
  Status pace(int64_t pts);
  Status write_all();

  V4l2Settings settings_;
  int fd_ = -1;
  uint32_t bytes_per_line_ = 0;
  uint32_t size_image_ = 0;
  std::vector<uint8_t> buffer_;  // size_image_ bytes, the driver's layout
  bool clock_started_ = false;
  double clock_origin_s_ = 0.0;  // monotonic time at which clock_origin_pts_ is due
  int64_t clock_origin_pts_ = 0;
  int64_t frames_written_ = 0;
  Status failure_;  // the first write error; later writes return it
};

// The conversion kernels (exposed for the tests and the benchmark).
// 4:2:0 -> YUYV: each YUYV row takes its luma row and the chroma row of its
// pair (row y uses chroma row y / 2, repeated for both lines of the pair):
// exact samples, no filtering. `dst` has `bytes_per_line` >= 2 * width per
// row, height rows; padding bytes beyond 2 * width are left untouched.
// `src` has an even width.
void yuv420_to_yuyv_reference(const Image420& src, uint8_t* dst, std::size_t bytes_per_line);
// Same bytes, 16 pixels at a time with SSE2 where the compiler targets it.
void yuv420_to_yuyv(const Image420& src, uint8_t* dst, std::size_t bytes_per_line);
// 4:2:0 -> V4L2 YU12 (planar Y, U, V): luma rows at `bytes_per_line`,
// chroma rows at bytes_per_line / 2, planes back to back.
void yuv420_to_yu12(const Image420& src, uint8_t* dst, std::size_t bytes_per_line);

}  // namespace sr
