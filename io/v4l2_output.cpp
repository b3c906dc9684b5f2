#include "io/v4l2_output.h"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <string>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace sr {
namespace {

int xioctl(int fd, unsigned long request, void* arg) {
  int r;
  do {
    r = ioctl(fd, request, arg);
  } while (r < 0 && errno == EINTR);
  return r;
}

std::string quoted(const std::string& device) { return "'" + device + "'"; }

uint32_t fourcc_of(V4l2PixelFormat format) {
  return format == V4l2PixelFormat::kYuyv ? V4L2_PIX_FMT_YUYV : V4L2_PIX_FMT_YUV420;
}

std::string fourcc_text(uint32_t fourcc) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((fourcc >> (8 * i)) & 0xff);
    s[i] = (c >= 32 && c < 127) ? c : '?';
  }
  return s;
}

std::string size_text(uint32_t w, uint32_t h) { return std::to_string(w) + "x" + std::to_string(h); }

std::string caps_text(uint32_t caps) {
  std::string s;
  auto add = [&](uint32_t bit, const char* name) {
    if (!(caps & bit)) return;
    if (!s.empty()) s += ", ";
    s += name;
  };
  add(V4L2_CAP_VIDEO_CAPTURE, "video capture");
  add(V4L2_CAP_VIDEO_CAPTURE_MPLANE, "multi-planar capture");
  add(V4L2_CAP_VIDEO_OUTPUT_MPLANE, "multi-planar output");
  add(V4L2_CAP_VIDEO_M2M | V4L2_CAP_VIDEO_M2M_MPLANE, "memory-to-memory");
  add(V4L2_CAP_META_CAPTURE, "metadata capture");
  return s.empty() ? "none usable" : s;
}

int64_t monotonic_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace

// ---------------------------------------------------------------- kernels

void yuv420_to_yuyv_reference(const Image420& src, uint8_t* dst, std::size_t bytes_per_line) {
  const int width = src.width();
  for (int y = 0; y < src.height(); ++y) {
    const uint8_t* luma = src.row(0, y);
    // Both lines of a pair take the pair's chroma row unchanged: exact
    // samples, no vertical filtering (the honest inverse of 4:2:0 siting).
    const uint8_t* cb = src.row(1, y / 2);
    const uint8_t* cr = src.row(2, y / 2);
    uint8_t* out = dst + static_cast<std::size_t>(y) * bytes_per_line;
    for (int i = 0; i < width / 2; ++i) {
      out[4 * i + 0] = luma[2 * i];
      out[4 * i + 1] = cb[i];
      out[4 * i + 2] = luma[2 * i + 1];
      out[4 * i + 3] = cr[i];
    }
  }
}

void yuv420_to_yuyv(const Image420& src, uint8_t* dst, std::size_t bytes_per_line) {
#if defined(__SSE2__)
  const int width = src.width();
  const int vector_pixels = width & ~15;
  for (int y = 0; y < src.height(); ++y) {
    const uint8_t* luma = src.row(0, y);
    const uint8_t* cb = src.row(1, y / 2);
    const uint8_t* cr = src.row(2, y / 2);
    uint8_t* out = dst + static_cast<std::size_t>(y) * bytes_per_line;
    int x = 0;
    for (; x < vector_pixels; x += 16) {
      // 16 luma + 8 Cb + 8 Cr -> 32 bytes Y0 U0 Y1 V0 ...: interleave Cb with
      // Cr, then luma with the chroma pairs (two byte unpacks, exact).
      const __m128i yv = _mm_loadu_si128(reinterpret_cast<const __m128i*>(luma + x));
      const __m128i uv = _mm_unpacklo_epi8(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(cb + x / 2)),
                                           _mm_loadl_epi64(reinterpret_cast<const __m128i*>(cr + x / 2)));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + 2 * x), _mm_unpacklo_epi8(yv, uv));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + 2 * x + 16), _mm_unpackhi_epi8(yv, uv));
    }
    for (; x < width; x += 2) {
      out[2 * x + 0] = luma[x];
      out[2 * x + 1] = cb[x / 2];
      out[2 * x + 2] = luma[x + 1];
      out[2 * x + 3] = cr[x / 2];
    }
  }
#else
  yuv420_to_yuyv_reference(src, dst, bytes_per_line);
#endif
}

void yuv420_to_yu12(const Image420& src, uint8_t* dst, std::size_t bytes_per_line) {
  const std::size_t chroma_bpl = bytes_per_line / 2;
  uint8_t* planes[3] = {dst, dst + bytes_per_line * src.height(), nullptr};
  planes[2] = planes[1] + chroma_bpl * src.plane_height(1);
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const std::size_t bpl = p == 0 ? bytes_per_line : chroma_bpl;
    const std::size_t row_bytes = static_cast<std::size_t>(src.plane_width(p));
    for (int y = 0; y < src.plane_height(p); ++y) std::memcpy(planes[p] + y * bpl, src.row(p, y), row_bytes);
  }
}

// ---------------------------------------------------------------- V4l2Output

std::optional<V4l2PixelFormat> V4l2Output::parse_format(const std::string& name) {
  if (name == "yuyv") return V4l2PixelFormat::kYuyv;
  if (name == "yuv420" || name == "yu12" || name == "i420") return V4l2PixelFormat::kYuv420;
  return std::nullopt;
}

const char* V4l2Output::format_name(V4l2PixelFormat format) {
  return format == V4l2PixelFormat::kYuyv ? "YUYV" : "YU12";
}

std::size_t V4l2Output::frame_bytes(V4l2PixelFormat format, Size size, uint32_t bytes_per_line) {
  const auto h = static_cast<std::size_t>(size.height);
  if (format == V4l2PixelFormat::kYuyv) return bytes_per_line * h;
  return bytes_per_line * h + 2 * (bytes_per_line / 2) * ((h + 1) / 2);
}

V4l2Output::~V4l2Output() { close(); }

Status V4l2Output::open(const V4l2Settings& settings) {
  close();
  settings_ = settings;
  clock_started_ = false;
  frames_written_ = 0;
  failure_ = Status::ok();
  const std::string dev = quoted(settings.device);
  const char* fmt_name = format_name(settings.format);
  const int w = settings.size.width, h = settings.size.height;
  if (w <= 0 || h <= 0) return invalid_argument("v4l2 output " + dev + ": no frame size");
  // YUYV holds one chroma pair per two pixels; v4l2loopback sizes YU12 as
  // w*h*3/2 (no room for a rounded-up chroma row): refuse rather than pad.
  if (w % 2 != 0 || h % 2 != 0)
    return invalid_argument("v4l2 output " + dev + " needs an even width and height, got " + size_text(w, h));
  if (settings.time_base.num <= 0 || settings.time_base.den <= 0)
    return invalid_argument("v4l2 output " + dev + ": bad time base");

  struct stat st{};
  if (::stat(settings.device.c_str(), &st) != 0) {
    if (errno == ENOENT) return io_error(dev + " does not exist");
    return io_error("cannot open " + dev + ": " + std::strerror(errno));
  }
  if (!S_ISCHR(st.st_mode)) return io_error(dev + " is not a character device (not a V4L2 device)");

  // O_NONBLOCK: a driver that cannot take a frame says EAGAIN and we wait in
  // poll() with a timeout instead of hanging in write().
  fd_ = ::open(settings.device.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd_ < 0) {
    const int e = errno;
    if (e == EBUSY) return io_error(dev + " is busy (another program holds it)");
    return io_error("cannot open " + dev + ": " + std::strerror(e));
  }
  auto fail = [&](Status s) {
    ::close(fd_);
    fd_ = -1;
    return s;
  };

  v4l2_capability cap{};
  if (xioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0) return fail(io_error(dev + " is not a V4L2 device"));
  const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  const bool loopback = std::strncmp(reinterpret_cast<const char*>(cap.driver), "v4l2 loopback", 13) == 0;
  if (!(caps & V4L2_CAP_VIDEO_OUTPUT)) {
    std::string hint;
    if (loopback && (caps & V4L2_CAP_VIDEO_CAPTURE))
      hint = "; with v4l2loopback exclusive_caps=1 this means another program is writing to it";
    else if (loopback)
      hint = "; with v4l2loopback exclusive_caps=1 this means a writer that used only write() (such as ffmpeg) "
             "left it so: reload the module";
    return fail(io_error(dev + " is not a V4L2 output device (it offers " + caps_text(caps) + hint + ")"));
  }
  if (!(caps & V4L2_CAP_READWRITE))
    return fail(unsupported(dev + " does not accept write() (no V4L2_CAP_READWRITE)"));

  // The order of libavdevice's v4l2 output: G_FMT, fill in, S_FMT.
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
  if (xioctl(fd_, VIDIOC_G_FMT, &fmt) < 0)
    return fail(io_error(dev + ": VIDIOC_G_FMT on the output failed: " + std::strerror(errno)));
  const uint32_t want_fourcc = fourcc_of(settings.format);
  fmt.fmt.pix.width = static_cast<uint32_t>(w);
  fmt.fmt.pix.height = static_cast<uint32_t>(h);
  fmt.fmt.pix.pixelformat = want_fourcc;
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  fmt.fmt.pix.bytesperline = settings.format == V4l2PixelFormat::kYuyv ? 2u * w : static_cast<uint32_t>(w);
  fmt.fmt.pix.sizeimage = static_cast<uint32_t>(frame_bytes(settings.format, settings.size, fmt.fmt.pix.bytesperline));
  fmt.fmt.pix.colorspace = V4L2_COLORSPACE_REC709;
  if (xioctl(fd_, VIDIOC_S_FMT, &fmt) < 0) {
    const int e = errno;
    if (e == EBUSY) return fail(io_error(dev + " is busy: it refuses a new format while another program uses it"));
    return fail(io_error(dev + " refuses " + size_text(w, h) + " " + fmt_name + ": " + std::strerror(e)));
  }
  if (fmt.fmt.pix.pixelformat != want_fourcc || fmt.fmt.pix.width != static_cast<uint32_t>(w) ||
      fmt.fmt.pix.height != static_cast<uint32_t>(h)) {
    // v4l2loopback keeps the format of a writer already attached, and clamps
    // to its max_width / max_height: both show up as a changed format.
    return fail(io_error(dev + " refuses " + size_text(w, h) + " " + fmt_name + " (it offers " +
                         size_text(fmt.fmt.pix.width, fmt.fmt.pix.height) + " " +
                         fourcc_text(fmt.fmt.pix.pixelformat) + ")"));
  }
  const uint32_t min_bpl = settings.format == V4l2PixelFormat::kYuyv ? 2u * w : static_cast<uint32_t>(w);
  // Drivers may pad rows; 0 means "packed" in old drivers.
  bytes_per_line_ = fmt.fmt.pix.bytesperline == 0 ? min_bpl : fmt.fmt.pix.bytesperline;
  if (bytes_per_line_ < min_bpl)
    return fail(io_error(dev + " reports bytesperline " + std::to_string(bytes_per_line_) + " for " +
                         size_text(w, h) + " " + fmt_name + ", less than a row"));
  const std::size_t bytes = frame_bytes(settings.format, settings.size, bytes_per_line_);
  size_image_ = fmt.fmt.pix.sizeimage;
  // v4l2loopback returns sizeimage rounded up to a page; the frame we write
  // is exactly the image (consumers such as libavdevice check bytesused).
  if (size_image_ != 0 && size_image_ < bytes)
    return fail(io_error(dev + " reports sizeimage " + std::to_string(size_image_) + ", less than a " +
                         size_text(w, h) + " " + fmt_name + " frame (" + std::to_string(bytes) + " bytes)"));

  // Tell consumers the source rate (browsers read it with G_PARM). Not every
  // output driver has S_PARM; its absence is not an error.
  if (settings.frame_rate.num > 0 && settings.frame_rate.den > 0) {
    v4l2_streamparm parm{};
    parm.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
    parm.parm.output.timeperframe.numerator = static_cast<uint32_t>(settings.frame_rate.den);
    parm.parm.output.timeperframe.denominator = static_cast<uint32_t>(settings.frame_rate.num);
    (void)xioctl(fd_, VIDIOC_S_PARM, &parm);
  }

  if (loopback) {
    // v4l2loopback (0.12.7) counts an opener as its writer only after
    // VIDIOC_STREAMON on the output; a writer that only calls write() never
    // becomes one, and with exclusive_caps=1 the device then stops announcing
    // VIDEO_OUTPUT for good once that writer closes. STREAMON (no buffers are
    // needed for it there) makes close() hand the output back, and makes the
    // capture side available from now on rather than from the first frame.
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
    if (xioctl(fd_, VIDIOC_STREAMON, &type) < 0)
      return fail(io_error(dev + ": VIDIOC_STREAMON on the output failed: " + std::strerror(errno)));
  }

  // Zeroed once: padding bytes beyond each row are never written again.
  buffer_.assign(bytes, 0);
  return Status::ok();
}

Status V4l2Output::pace(int64_t pts) {
  const double tb = static_cast<double>(settings_.time_base.num) / settings_.time_base.den;
  const int64_t now = monotonic_ns();
  if (!clock_started_) {
    clock_started_ = true;
    clock_origin_s_ = static_cast<double>(now) * 1e-9;
    clock_origin_pts_ = pts;
    return Status::ok();
  }
  const double due_s = clock_origin_s_ + static_cast<double>(pts - clock_origin_pts_) * tb;
  const double wait_s = due_s - static_cast<double>(now) * 1e-9;
  if (wait_s > kMaxPaceWaitSeconds || wait_s < -kMaxLateSeconds) {
    // A pts jump, a pts going back, or a stall upstream: restart the clock
    // here rather than sleep for long or send a burst of late frames.
    clock_origin_s_ = static_cast<double>(now) * 1e-9;
    clock_origin_pts_ = pts;
    return Status::ok();
  }
  if (wait_s <= 0) return Status::ok();
  const auto due_ns = static_cast<int64_t>(std::llround(due_s * 1e9));
  timespec until{};
  until.tv_sec = static_cast<time_t>(due_ns / 1'000'000'000);
  until.tv_nsec = static_cast<long>(due_ns % 1'000'000'000);
  // Absolute deadline: an interrupting signal (EINTR) resumes the same wait,
  // which is bounded by kMaxPaceWaitSeconds.
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &until, nullptr) == EINTR) {
  }
  return Status::ok();
}

Status V4l2Output::write_all() {
  // The device name is quoted only on an error path: the frame loop must not allocate.
  auto dev = [this] { return quoted(settings_.device); };
  const int64_t deadline = monotonic_ns() + static_cast<int64_t>(kWriteTimeoutMs) * 1'000'000;
  for (;;) {
    const ssize_t n = ::write(fd_, buffer_.data(), buffer_.size());
    if (n >= 0) {
      // One write() is one frame for v4l2loopback: a short write cannot be
      // completed by a second write (that would be a second, partial frame).
      if (static_cast<std::size_t>(n) != buffer_.size())
        return io_error("short write to " + dev() + " (" + std::to_string(n) + " of " +
                        std::to_string(buffer_.size()) + " bytes)");
      return Status::ok();
    }
    const int e = errno;
    if (e == EINTR) continue;
    if (e == EAGAIN) {
      const int64_t left_ms = (deadline - monotonic_ns()) / 1'000'000;
      if (left_ms <= 0)
        return io_error(dev() + " did not accept a frame within " + std::to_string(kWriteTimeoutMs) + " ms");
      pollfd pfd{fd_, POLLOUT, 0};
      const int r = ::poll(&pfd, 1, static_cast<int>(left_ms));
      if (r < 0 && errno != EINTR) return io_error("poll on " + dev() + " failed: " + std::strerror(errno));
      if (r > 0 && (pfd.revents & (POLLERR | POLLHUP | POLLNVAL)) && !(pfd.revents & POLLOUT))
        return io_error(dev() + " went away while writing (poll reports an error)");
      continue;
    }
    if (e == ENODEV || e == ENXIO || e == EIO)
      return io_error(dev() + " went away while writing (" + std::strerror(e) + ")");
    return io_error("writing a frame to " + dev() + " failed: " + std::strerror(e));
  }
}

Status V4l2Output::write_video(const Image420& frame, int64_t pts) {
  if (fd_ < 0) return internal_error("v4l2 output: write_video() before a successful open()");
  if (!failure_.is_ok()) return failure_;
  if (frame.width() != settings_.size.width || frame.height() != settings_.size.height)
    return invalid_argument("v4l2 output: frame is " + size_text(frame.width(), frame.height()) + ", the device was set to " +
                            size_text(settings_.size.width, settings_.size.height));
  if (settings_.format == V4l2PixelFormat::kYuyv)
    yuv420_to_yuyv(frame, buffer_.data(), bytes_per_line_);
  else
    yuv420_to_yu12(frame, buffer_.data(), bytes_per_line_);
  if (settings_.pace) SR_RETURN_IF_ERROR(pace(pts));
  Status s = write_all();
  if (!s.is_ok()) {
    failure_ = s;  // later frames fail the same way instead of retrying a dead device
    return s;
  }
  ++frames_written_;
  return Status::ok();
}

Status V4l2Output::close() {
  if (fd_ < 0) return Status::ok();
  const int r = ::close(fd_);
  fd_ = -1;
  if (r != 0 && errno != EINTR)
    return io_error("closing " + quoted(settings_.device) + " failed: " + std::strerror(errno));
  return Status::ok();
}

}  // namespace sr
