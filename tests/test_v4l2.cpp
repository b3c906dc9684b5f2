// V4l2Output against the real drivers, inside the test VM
// (tools/v4l2-vm/run-test.sh; ctest -R v4l2). It expects the devices that
// tools/v4l2-vm/vm-init.sh creates:
//   /dev/video0  v4l2loopback, output and capture announced, max 1920x1080
//   /dev/video1  v4l2loopback, exclusive_caps=1 (the mode browsers need)
//   /dev/video2  the same, left unusable by one test on purpose
//   /dev/video8  vivid capture, /dev/video9 vivid output
// and FAILS (does not skip) anywhere else. Frames go out through V4l2Output
// (write()), come back on the capture side with mmap streaming (REQBUFS,
// QBUF, STREAMON, poll, DQBUF, all with timeouts) in lockstep, so no frame
// can be missed, and are compared byte for byte with the reference
// conversion. The vivid disconnect test unregisters vivid for the rest of the
// run: it is defined last (gtest runs tests in definition order).
#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <signal.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "io/v4l2_output.h"
#include "platform/alloc_counter.h"
#include "tests/test_support.h"

namespace sr {
namespace {

constexpr const char* kLoop = "/dev/video0";
constexpr const char* kExclusive = "/dev/video1";
constexpr const char* kExclusiveSpare = "/dev/video2";
constexpr const char* kVividCapture = "/dev/video8";
constexpr const char* kVividOutput = "/dev/video9";
constexpr int kPollMs = 5000;

int xioctl(int fd, unsigned long request, void* arg) {
  int r;
  do {
    r = ioctl(fd, request, arg);
  } while (r < 0 && errno == EINTR);
  return r;
}

bool is_char_device(const char* path) {
  struct stat st{};
  return ::stat(path, &st) == 0 && S_ISCHR(st.st_mode);
}

int64_t monotonic_us() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000 + ts.tv_nsec / 1000;
}

uint32_t device_caps(int fd) {
  v4l2_capability cap{};
  if (xioctl(fd, VIDIOC_QUERYCAP, &cap) < 0) return 0;
  return (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
}

// The webcam consumer's side: mmap streaming on VIDEO_CAPTURE.
class Capture {
 public:
  ~Capture() { stop(); }

  // Empty string on success, else what failed.
  std::string start(const char* device) {
    fd_ = ::open(device, O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) return std::string("open: ") + std::strerror(errno);
    const uint32_t caps = device_caps(fd_);
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE) || !(caps & V4L2_CAP_STREAMING)) return "no VIDEO_CAPTURE|STREAMING";
    format_.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(fd_, VIDIOC_G_FMT, &format_) < 0) return std::string("G_FMT: ") + std::strerror(errno);
    v4l2_requestbuffers rb{};
    rb.count = 4;
    rb.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    rb.memory = V4L2_MEMORY_MMAP;
    if (xioctl(fd_, VIDIOC_REQBUFS, &rb) < 0) return std::string("REQBUFS: ") + std::strerror(errno);
    if (rb.count < 1) return "REQBUFS gave no buffer";
    for (uint32_t i = 0; i < rb.count; ++i) {
      v4l2_buffer vb{};
      vb.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      vb.memory = V4L2_MEMORY_MMAP;
      vb.index = i;
      if (xioctl(fd_, VIDIOC_QUERYBUF, &vb) < 0) return std::string("QUERYBUF: ") + std::strerror(errno);
      void* p = mmap(nullptr, vb.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, vb.m.offset);
      if (p == MAP_FAILED) return std::string("mmap: ") + std::strerror(errno);
      maps_.push_back({p, vb.length});
      if (xioctl(fd_, VIDIOC_QBUF, &vb) < 0) return std::string("QBUF: ") + std::strerror(errno);
    }
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(fd_, VIDIOC_STREAMON, &type) < 0) return std::string("STREAMON: ") + std::strerror(errno);
    streaming_ = true;
    return "";
  }

  // The next frame: its bytes (bytesused of them), sequence and timestamp.
  std::string next(std::vector<uint8_t>* bytes, v4l2_buffer* info, int timeout_ms = kPollMs) {
    const int64_t deadline = monotonic_us() + int64_t{timeout_ms} * 1000;
    for (;;) {
      const int left_ms = static_cast<int>((deadline - monotonic_us()) / 1000);
      if (left_ms <= 0) return "no frame within " + std::to_string(timeout_ms) + " ms";
      pollfd pfd{fd_, POLLIN, 0};
      const int r = ::poll(&pfd, 1, left_ms);
      if (r < 0 && errno == EINTR) continue;
      if (r < 0) return std::string("poll: ") + std::strerror(errno);
      if (r == 0) continue;
      v4l2_buffer vb{};
      vb.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      vb.memory = V4L2_MEMORY_MMAP;
      if (xioctl(fd_, VIDIOC_DQBUF, &vb) < 0) {
        if (errno == EAGAIN) continue;
        return std::string("DQBUF: ") + std::strerror(errno);
      }
      if (vb.index >= maps_.size()) return "DQBUF index out of range";
      const auto* p = static_cast<const uint8_t*>(maps_[vb.index].first);
      bytes->assign(p, p + std::min<std::size_t>(vb.bytesused, maps_[vb.index].second));
      *info = vb;
      if (xioctl(fd_, VIDIOC_QBUF, &vb) < 0) return std::string("QBUF: ") + std::strerror(errno);
      return "";
    }
  }

  void stop() {
    if (fd_ < 0) return;
    if (streaming_) {
      v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      xioctl(fd_, VIDIOC_STREAMOFF, &type);
    }
    for (auto& [p, len] : maps_) munmap(p, len);
    maps_.clear();
    ::close(fd_);
    fd_ = -1;
    streaming_ = false;
  }

  int fd() const { return fd_; }
  const v4l2_pix_format& pix() const { return format_.fmt.pix; }

 private:
  int fd_ = -1;
  bool streaming_ = false;
  v4l2_format format_{};
  std::vector<std::pair<void*, std::size_t>> maps_;
};

std::vector<uint8_t> expected_bytes(const Image420& frame, V4l2PixelFormat format, uint32_t bpl) {
  std::vector<uint8_t> out(V4l2Output::frame_bytes(format, {frame.width(), frame.height()}, bpl), 0);
  if (format == V4l2PixelFormat::kYuyv)
    yuv420_to_yuyv_reference(frame, out.data(), bpl);
  else
    yuv420_to_yu12(frame, out.data(), bpl);
  return out;
}

// "" when equal, else where they first differ.
std::string first_difference(const std::vector<uint8_t>& got, const std::vector<uint8_t>& want) {
  if (got.size() != want.size())
    return "size " + std::to_string(got.size()) + " != " + std::to_string(want.size());
  for (std::size_t i = 0; i < got.size(); ++i)
    if (got[i] != want[i])
      return "byte " + std::to_string(i) + ": " + std::to_string(got[i]) + " != " + std::to_string(want[i]);
  return "";
}

V4l2Settings settings_for(const char* device, Size size, V4l2PixelFormat format, bool pace = false) {
  V4l2Settings s;
  s.device = device;
  s.size = size;
  s.format = format;
  s.pace = pace;
  return s;
}

class V4l2Device : public ::testing::Test {
 protected:
  void SetUp() override {
    // Outside the VM there is no device: fail, never skip.
    ASSERT_TRUE(is_char_device(kLoop)) << kLoop
                                       << " is missing: this program runs inside the test VM "
                                          "(tools/v4l2-vm/run-test.sh BUILD_DIR, or ctest -R v4l2)";
  }
};

// ---------------------------------------------------------------- round trips

struct RoundTripCase {
  const char* device;
  Size size;
  V4l2PixelFormat format;
  int frames;
};

class V4l2RoundTrip : public V4l2Device, public ::testing::WithParamInterface<RoundTripCase> {};

// Runs `command` with /bin/sh -c in a child process; its pid (-1 on failure).
pid_t spawn_shell(const std::string& command) {
  const pid_t pid = fork();
  if (pid == 0) {
    execl("/bin/sh", "sh", "-c", command.c_str(), static_cast<char*>(nullptr));
    _exit(127);
  }
  return pid;
}

TEST_P(V4l2RoundTrip, EveryFrameComesBackExactInOrderWithoutAllocating) {
  const RoundTripCase c = GetParam();
  std::mt19937 rng(static_cast<unsigned>(c.size.width * 31 + c.size.height + c.frames));
  std::vector<Image420> frames(c.frames);
  for (Image420& f : frames) {
    f.allocate(c.size.width, c.size.height);
    test::fill_random(f, rng);
  }
  V4l2Output out;
  const Status opened = out.open(settings_for(c.device, c.size, c.format));
  ASSERT_TRUE(opened.is_ok()) << opened.message();
  EXPECT_EQ(out.pool_bytes(), V4l2Output::frame_bytes(c.format, c.size, out.bytes_per_line()));
  // The capture side exists once the first frame is written.
  ASSERT_TRUE(out.write_video(frames[0], 0).is_ok());
  Capture cap;
  const std::string started = cap.start(c.device);
  ASSERT_EQ(started, "");
  EXPECT_EQ(cap.pix().width, static_cast<uint32_t>(c.size.width));
  EXPECT_EQ(cap.pix().height, static_cast<uint32_t>(c.size.height));
  EXPECT_EQ(cap.pix().pixelformat, c.format == V4l2PixelFormat::kYuyv ? V4L2_PIX_FMT_YUYV : V4L2_PIX_FMT_YUV420);
  EXPECT_EQ(cap.pix().bytesperline, out.bytes_per_line());

  int64_t allocations = 0;
  uint32_t first_sequence = 0;
  for (int i = 0; i < c.frames; ++i) {
    if (i > 0) {
      platform::alloc_counter_arm();
      Status s;
      {
        platform::ProjectScope scope;
        s = out.write_video(frames[i], i);
      }
      platform::alloc_counter_disarm();
      allocations += platform::alloc_counter_count();
      ASSERT_TRUE(s.is_ok()) << s.message();
    }
    std::vector<uint8_t> got;
    v4l2_buffer info{};
    const std::string r = cap.next(&got, &info);
    ASSERT_EQ(r, "") << "frame " << i;
    if (i == 0) first_sequence = info.sequence;
    EXPECT_EQ(info.sequence, first_sequence + static_cast<uint32_t>(i)) << "frame " << i << " missed or repeated";
    ASSERT_EQ(first_difference(got, expected_bytes(frames[i], c.format, out.bytes_per_line())), "") << "frame " << i;
  }
  EXPECT_EQ(out.frames_written(), c.frames);
  ASSERT_TRUE(platform::alloc_counter_linked());
  EXPECT_EQ(allocations, 0) << "write_video() allocated in the steady state";
  EXPECT_TRUE(out.close().is_ok());
}

INSTANTIATE_TEST_SUITE_P(
    Loopback, V4l2RoundTrip,
    ::testing::Values(RoundTripCase{kLoop, {640, 480}, V4l2PixelFormat::kYuyv, 30},
                      RoundTripCase{kLoop, {640, 480}, V4l2PixelFormat::kYuv420, 30},
                      RoundTripCase{kLoop, {322, 182}, V4l2PixelFormat::kYuyv, 10},  // width not a multiple of 16
                      RoundTripCase{kLoop, {1920, 1080}, V4l2PixelFormat::kYuyv, 6},
                      RoundTripCase{kExclusive, {1280, 720}, V4l2PixelFormat::kYuv420, 10},
                      RoundTripCase{kExclusive, {640, 360}, V4l2PixelFormat::kYuyv, 10}),
    [](const auto& info) {
      const RoundTripCase& c = info.param;
      return std::string(c.device == kLoop ? "Loop" : "Exclusive") + std::to_string(c.size.width) + "x" +
             std::to_string(c.size.height) + (c.format == V4l2PixelFormat::kYuyv ? "Yuyv" : "Yu12");
    });

// ---------------------------------------------------------------- pacing and timestamps

TEST_F(V4l2Device, PacingHoldsFramesToTheirPtsAndTheConsumerSeesWriteTimeOnTheMonotonicClock) {
  constexpr int kFrames = 6;
  constexpr int64_t kStepMs = 100;
  V4l2Settings s = settings_for(kLoop, {320, 240}, V4l2PixelFormat::kYuyv, /*pace=*/true);
  s.time_base = {1, 1000};
  s.frame_rate = {30000, 1001};
  V4l2Output out;
  ASSERT_TRUE(out.open(s).is_ok());
  Image420 frame;
  frame.allocate(320, 240);
  // The consumer starts before the first frame: a capture REQBUFS restamps
  // the frames already written (v4l2loopback's init_buffers) with its own time.
  Capture cap;
  ASSERT_EQ(cap.start(kLoop), "");
  std::vector<int64_t> before(kFrames), after(kFrames), stamp(kFrames);
  for (int i = 0; i < kFrames; ++i) {
    frame.fill(static_cast<uint8_t>(16 + i), 128, 128);
    before[i] = monotonic_us();
    ASSERT_TRUE(out.write_video(frame, 5000 + kStepMs * i).is_ok());  // pts need not start at 0
    after[i] = monotonic_us();
    std::vector<uint8_t> got;
    v4l2_buffer info{};
    ASSERT_EQ(cap.next(&got, &info), "") << "frame " << i;
    ASSERT_EQ(got[0], 16 + i);
    stamp[i] = static_cast<int64_t>(info.timestamp.tv_sec) * 1'000'000 + info.timestamp.tv_usec;
  }
  for (int i = 0; i < kFrames; ++i) {
    // v4l2loopback stamps the buffer with ktime_get_ts64 (CLOCK_MONOTONIC)
    // inside write(): the stamp lies within the write_video() call.
    EXPECT_GE(stamp[i], before[i] - 1) << i;
    EXPECT_LE(stamp[i], after[i] + 1) << i;
    // ... and pacing held frame i until i pts steps after the first
    // write_video() began (the pacing clock starts there). Measured from the
    // first stamp instead, a first write() that the emulated VM delays by a
    // few ms makes every later gap look that much short (seen in CI: 96.7
    // ms for 100).
    EXPECT_GE(stamp[i] - before[0], i * kStepMs * 1000 - 1000) << i;
  }
  // S_PARM on the output is what the consumer reads with G_PARM.
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  ASSERT_EQ(xioctl(cap.fd(), VIDIOC_G_PARM, &parm), 0) << std::strerror(errno);
  EXPECT_EQ(parm.parm.capture.timeperframe.numerator, 1001u);
  EXPECT_EQ(parm.parm.capture.timeperframe.denominator, 30000u);
}

TEST_F(V4l2Device, PacingRestartsItsClockOnAPtsJumpInsteadOfSleeping) {
  V4l2Settings s = settings_for(kLoop, {320, 240}, V4l2PixelFormat::kYuyv, /*pace=*/true);
  s.time_base = {1, 1000};
  V4l2Output out;
  ASSERT_TRUE(out.open(s).is_ok());
  Image420 frame;
  frame.allocate(320, 240);
  const int64_t t0 = monotonic_us();
  ASSERT_TRUE(out.write_video(frame, 0).is_ok());
  ASSERT_TRUE(out.write_video(frame, 3'600'000).is_ok());  // one hour later
  ASSERT_TRUE(out.write_video(frame, 3'600'040).is_ok());  // 40 ms after that
  const int64_t t1 = monotonic_us();
  EXPECT_GE(t1 - t0, 39'000);
  EXPECT_LT(t1 - t0, static_cast<int64_t>(V4l2Output::kMaxPaceWaitSeconds * 1e6));
}

TEST_F(V4l2Device, UnpacedWritesDoNotWait) {
  V4l2Output out;
  ASSERT_TRUE(out.open(settings_for(kLoop, {320, 240}, V4l2PixelFormat::kYuyv, /*pace=*/false)).is_ok());
  Image420 frame;
  frame.allocate(320, 240);
  const int64_t t0 = monotonic_us();
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(out.write_video(frame, i * 25).is_ok());  // pts 1 s apart
  EXPECT_LT(monotonic_us() - t0, 1'000'000);
}

// ---------------------------------------------------------------- errors

Status open_error(const V4l2Settings& s) {
  V4l2Output out;
  return out.open(s);
}

TEST_F(V4l2Device, MissingDevice) {
  const Status s = open_error(settings_for("/dev/video7", {640, 480}, V4l2PixelFormat::kYuyv));
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_EQ(s.message(), "'/dev/video7' does not exist");
}

TEST_F(V4l2Device, NotAV4l2Device) {
  EXPECT_EQ(open_error(settings_for("/dev/null", {640, 480}, V4l2PixelFormat::kYuyv)).message(),
            "'/dev/null' is not a V4L2 device");
  EXPECT_EQ(open_error(settings_for("/dev", {640, 480}, V4l2PixelFormat::kYuyv)).message(),
            "'/dev' is not a character device (not a V4L2 device)");
}

TEST_F(V4l2Device, CaptureOnlyDeviceIsNotAnOutputDevice) {
  ASSERT_TRUE(is_char_device(kVividCapture));
  EXPECT_EQ(open_error(settings_for(kVividCapture, {640, 480}, V4l2PixelFormat::kYuyv)).message(),
            "'/dev/video8' is not a V4L2 output device (it offers video capture)");
}

uint32_t video_caps_of(const char* device) {
  const int fd = ::open(device, O_RDWR | O_NONBLOCK);
  if (fd < 0) return 0xffffffff;
  const uint32_t caps = device_caps(fd) & (V4L2_CAP_VIDEO_OUTPUT | V4L2_CAP_VIDEO_CAPTURE);
  ::close(fd);
  return caps;
}

TEST_F(V4l2Device, ExclusiveCapsDeviceIsCaptureOnlyWhileWeWriteAndAnOutputAgainAfterClose) {
  // exclusive_caps=1: OUTPUT only until a writer attaches, then CAPTURE only.
  EXPECT_EQ(video_caps_of(kExclusive), uint32_t{V4L2_CAP_VIDEO_OUTPUT});
  {
    V4l2Output first;
    const Status opened = first.open(settings_for(kExclusive, {640, 480}, V4l2PixelFormat::kYuyv));
    ASSERT_TRUE(opened.is_ok()) << opened.message();
    EXPECT_EQ(video_caps_of(kExclusive), uint32_t{V4L2_CAP_VIDEO_CAPTURE});
    Image420 frame;
    frame.allocate(640, 480);
    ASSERT_TRUE(first.write_video(frame, 0).is_ok());
    EXPECT_EQ(video_caps_of(kExclusive), uint32_t{V4L2_CAP_VIDEO_CAPTURE});
    EXPECT_EQ(open_error(settings_for(kExclusive, {640, 480}, V4l2PixelFormat::kYuyv)).message(),
              "'/dev/video1' is not a V4L2 output device (it offers video capture; with v4l2loopback "
              "exclusive_caps=1 this means another program is writing to it)");
  }
  // Our STREAMON made us v4l2loopback's writer, so closing handed the output back.
  EXPECT_EQ(video_caps_of(kExclusive), uint32_t{V4L2_CAP_VIDEO_OUTPUT});
  V4l2Output second;
  const Status reopened = second.open(settings_for(kExclusive, {320, 240}, V4l2PixelFormat::kYuv420));
  EXPECT_TRUE(reopened.is_ok()) << reopened.message();
}

TEST_F(V4l2Device, ExclusiveCapsDeviceLeftByAWriteOnlyWriterIsReportedAsSuch) {
  // What `ffmpeg -f v4l2` does (S_FMT, write(), close, no STREAMON): with
  // v4l2loopback 0.12.7 the device then announces neither output nor capture.
  // Done on the spare device, which stays that way for the rest of the run.
  const int fd = ::open(kExclusiveSpare, O_RDWR);
  ASSERT_GE(fd, 0) << std::strerror(errno);
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
  ASSERT_EQ(xioctl(fd, VIDIOC_G_FMT, &fmt), 0);
  fmt.fmt.pix.width = 320;
  fmt.fmt.pix.height = 240;
  fmt.fmt.pix.pixelformat = V4L2_PIX_FMT_YUYV;
  fmt.fmt.pix.bytesperline = 640;
  fmt.fmt.pix.sizeimage = 640 * 240;
  ASSERT_EQ(xioctl(fd, VIDIOC_S_FMT, &fmt), 0);
  std::vector<uint8_t> bytes(640 * 240, 16);
  ASSERT_EQ(::write(fd, bytes.data(), bytes.size()), static_cast<ssize_t>(bytes.size()));
  ::close(fd);
  EXPECT_EQ(video_caps_of(kExclusiveSpare), 0u);
  EXPECT_EQ(open_error(settings_for(kExclusiveSpare, {320, 240}, V4l2PixelFormat::kYuyv)).message(),
            "'/dev/video2' is not a V4L2 output device (it offers none usable; with v4l2loopback exclusive_caps=1 "
            "this means a writer that used only write() (such as ffmpeg) left it so: reload the module)");
}

TEST_F(V4l2Device, SizeAboveTheModulesMaximumIsRefused) {
  const Status s = open_error(settings_for(kLoop, {2048, 1080}, V4l2PixelFormat::kYuyv));
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_EQ(s.message(), "'/dev/video0' refuses 2048x1080 YUYV (it offers 1920x1080 YUYV)");
}

TEST_F(V4l2Device, SecondWriterWithAnotherFormatIsRefused) {
  V4l2Output first;
  ASSERT_TRUE(first.open(settings_for(kLoop, {640, 480}, V4l2PixelFormat::kYuyv)).is_ok());
  Image420 frame;
  frame.allocate(640, 480);
  ASSERT_TRUE(first.write_video(frame, 0).is_ok());
  // Once frames flow, v4l2loopback keeps the first writer's format.
  EXPECT_EQ(open_error(settings_for(kLoop, {320, 240}, V4l2PixelFormat::kYuyv)).message(),
            "'/dev/video0' refuses 320x240 YUYV (it offers 640x480 YUYV)");
  EXPECT_EQ(open_error(settings_for(kLoop, {640, 480}, V4l2PixelFormat::kYuv420)).message(),
            "'/dev/video0' refuses 640x480 YU12 (it offers 640x480 YUYV)");
}

// Sets a v4l2loopback device's max_openers (sysfs) and restores 10, the default.
class MaxOpeners {
 public:
  explicit MaxOpeners(int n) { ok_ = set(n); }
  ~MaxOpeners() { set(10); }
  bool ok() const { return ok_; }

 private:
  static bool set(int n) {
    std::ofstream f("/sys/devices/virtual/video4linux/video0/max_openers");
    f << n << "\n";
    f.flush();
    return static_cast<bool>(f);
  }
  bool ok_ = false;
};

TEST_F(V4l2Device, BusyDevice) {
  MaxOpeners limit(1);
  ASSERT_TRUE(limit.ok());
  const int holder = ::open(kLoop, O_RDWR);
  ASSERT_GE(holder, 0) << std::strerror(errno);
  const Status s = open_error(settings_for(kLoop, {640, 480}, V4l2PixelFormat::kYuyv));
  ::close(holder);
  EXPECT_EQ(s.code(), StatusCode::kIoError);
  EXPECT_EQ(s.message(), "'/dev/video0' is busy (another program holds it)");
}

TEST_F(V4l2Device, OddSizeIsRefused) {
  EXPECT_EQ(open_error(settings_for(kLoop, {641, 480}, V4l2PixelFormat::kYuyv)).message(),
            "v4l2 output '/dev/video0' needs an even width and height, got 641x480");
}

TEST_F(V4l2Device, WrongFrameSizeIsAnErrorNotAWrite) {
  V4l2Output out;
  ASSERT_TRUE(out.open(settings_for(kLoop, {640, 480}, V4l2PixelFormat::kYuyv)).is_ok());
  Image420 frame;
  frame.allocate(320, 240);
  const Status s = out.write_video(frame, 0);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "v4l2 output: frame is 320x240, the device was set to 640x480");
  EXPECT_EQ(out.frames_written(), 0);
}

// vivid's output node as the format that it holds (its S-Video output has
// fixed TV sizes).
V4l2Settings vivid_output_settings() {
  V4l2Settings s = settings_for(kVividOutput, {0, 0}, V4l2PixelFormat::kYuyv);
  const int fd = ::open(kVividOutput, O_RDWR | O_NONBLOCK);
  if (fd < 0) return s;
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_OUTPUT;
  if (xioctl(fd, VIDIOC_G_FMT, &fmt) == 0)
    s.size = {static_cast<int>(fmt.fmt.pix.width), static_cast<int>(fmt.fmt.pix.height)};
  ::close(fd);
  return s;
}

TEST_F(V4l2Device, DriverThatRejectsWriteGivesAnErrorValue) {
  // vivid's vb2 write() emulation rejects the frame (EINVAL): a real driver
  // failing write() mid-stream must come back as a value, not a crash or hang.
  const V4l2Settings s = vivid_output_settings();
  ASSERT_GT(s.size.width, 0);
  V4l2Output out;
  const Status opened = out.open(s);
  ASSERT_TRUE(opened.is_ok()) << opened.message();
  Image420 frame;
  frame.allocate(s.size.width, s.size.height);
  const int64_t t0 = monotonic_us();
  const Status w = out.write_video(frame, 0);
  EXPECT_LT(monotonic_us() - t0, (V4l2Output::kWriteTimeoutMs + 1000) * 1000);
  EXPECT_EQ(w.code(), StatusCode::kIoError);
  EXPECT_EQ(w.message(), "writing a frame to '/dev/video9' failed: Invalid argument");
  // The failure sticks: a dead stream is not retried frame after frame.
  EXPECT_EQ(out.write_video(frame, 1).message(), w.message());
  EXPECT_TRUE(out.close().is_ok());
}

// ---------------------------------------------------------------- the CLI

std::string run_ok(const std::string& command) {
  const test::CommandResult r = test::run(command);
  return r.exit_code == 0 ? "" : "exit " + std::to_string(r.exit_code) + ": " + r.stderr_text;
}

// The frames of a 4:2:0 yuv4mpeg file.
std::vector<Image420> read_y4m(const std::string& path) {
  std::vector<Image420> frames;
  const std::string data = test::read_file(path);
  const std::size_t header_end = data.find('\n');
  if (data.rfind("YUV4MPEG2 ", 0) != 0 || header_end == std::string::npos) return frames;
  std::istringstream header(data.substr(0, header_end));
  std::string token;
  int w = 0, h = 0;
  while (header >> token) {
    if (token[0] == 'W') w = std::stoi(token.substr(1));
    if (token[0] == 'H') h = std::stoi(token.substr(1));
    if (token[0] == 'C' && token.rfind("C420", 0) != 0) return frames;
  }
  std::size_t pos = header_end + 1;
  while (pos < data.size()) {
    const std::size_t line_end = data.find('\n', pos);
    if (line_end == std::string::npos || data.compare(pos, 5, "FRAME") != 0) break;
    pos = line_end + 1;
    Image420 f;
    f.allocate(w, h);
    for (int p = 0; p < Image420::kPlanes; ++p)
      for (int y = 0; y < f.plane_height(p); ++y) {
        if (pos + f.plane_width(p) > data.size()) return {};
        std::memcpy(f.row(p, y), data.data() + pos, f.plane_width(p));
        pos += f.plane_width(p);
      }
    frames.push_back(std::move(f));
  }
  return frames;
}

bool cli_has_v4l2() {
  const test::CommandResult help = test::run(test::bin("stereoretarget") + " --help");
  return (help.stdout_text + help.stderr_text).find("v4l2") != std::string::npos;
}

struct CliCase {
  const char* format_option;  // "" = default (YUYV)
  V4l2PixelFormat format;
};

class V4l2Cli : public V4l2Device, public ::testing::WithParamInterface<CliCase> {};

TEST_P(V4l2Cli, CapturedFramesEqualTheY4mOfTheSameCommand) {
  ASSERT_TRUE(cli_has_v4l2()) << "stereoretarget --help does not mention v4l2";
  const CliCase c = GetParam();
  const std::string dir = test::scratch_dir();
  const std::string clip = dir + "/clip.mkv";
  constexpr int kFrames = 8;
  // 5 fps: the CLI paces at the source rate, 200 ms between frames, so the
  // reader (which cannot run in lockstep with another process) never falls
  // behind v4l2loopback's 4 buffers even under software emulation; the
  // sequence numbers prove that no frame was dropped.
  ASSERT_EQ(run_ok(test::bin("stereoretarget-sample") + " -o " + clip + " --truth " + dir +
                   "/truth.json --size 320x180 --frames " + std::to_string(kFrames) + " --fps 5 --layout sbs --pan 2"),
            "");
  const std::string args = "-i " + clip + " --aspect 4:3 --method linear --quiet " + c.format_option;
  ASSERT_EQ(run_ok(test::bin("stereoretarget") + " " + args + " -o " + dir + "/ref.y4m"), "");
  const std::vector<Image420> want = read_y4m(dir + "/ref.y4m");
  ASSERT_EQ(want.size(), static_cast<std::size_t>(kFrames));

  const std::string command = test::bin("stereoretarget") + " " + args + " -o v4l2:" + kLoop + " > " + dir +
                              "/out.txt 2> " + dir + "/err.txt";
  const pid_t pid = spawn_shell(command);
  ASSERT_GE(pid, 0);
  // The capture side appears with the CLI's first frame.
  Capture cap;
  std::string started = "not started";
  const int64_t give_up = monotonic_us() + 120'000'000;
  while (monotonic_us() < give_up) {
    const int fd = ::open(kLoop, O_RDWR | O_NONBLOCK);
    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    const bool ready = fd >= 0 && xioctl(fd, VIDIOC_G_FMT, &fmt) == 0 && fmt.fmt.pix.width > 0 &&
                       (device_caps(fd) & V4L2_CAP_VIDEO_CAPTURE);
    if (fd >= 0) ::close(fd);
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) {
      ADD_FAILURE() << "the CLI ended before a frame was captured: " << test::read_file(dir + "/err.txt");
      return;
    }
    if (ready) {
      started = cap.start(kLoop);
      break;
    }
    usleep(2000);
  }
  std::vector<std::vector<uint8_t>> got;
  std::vector<uint32_t> sequence;
  if (started.empty()) {
    for (int i = 0; i < kFrames; ++i) {
      std::vector<uint8_t> bytes;
      v4l2_buffer info{};
      if (!cap.next(&bytes, &info, 10'000).empty()) break;
      got.push_back(std::move(bytes));
      sequence.push_back(info.sequence);
    }
  }
  const uint32_t bpl = started.empty() ? cap.pix().bytesperline : 0;
  cap.stop();
  int status = 0;
  const int64_t wait_until = monotonic_us() + 60'000'000;
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (monotonic_us() > wait_until) {
      kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      ADD_FAILURE() << "the CLI did not finish";
      break;
    }
    usleep(10000);
  }
  ASSERT_EQ(started, "");
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << test::read_file(dir + "/err.txt");
  ASSERT_EQ(got.size(), want.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(sequence[i], sequence[0] + i) << "frame " << i << " dropped";
    EXPECT_EQ(first_difference(got[i], expected_bytes(want[i], c.format, bpl)), "") << "frame " << i;
  }
}

INSTANTIATE_TEST_SUITE_P(Formats, V4l2Cli,
                         ::testing::Values(CliCase{"", V4l2PixelFormat::kYuyv},
                                           CliCase{"--v4l2-format yuv420", V4l2PixelFormat::kYuv420}),
                         [](const auto& info) {
                           return std::string(info.param.format == V4l2PixelFormat::kYuyv ? "Yuyv" : "Yu12");
                         });

TEST_F(V4l2Device, CliStopsCleanlyOnSigintAndFreesTheDevice) {
  ASSERT_TRUE(cli_has_v4l2()) << "stereoretarget --help does not mention v4l2";
  const std::string dir = test::scratch_dir();
  const std::string clip = dir + "/clip.mkv";
  ASSERT_EQ(run_ok(test::bin("stereoretarget-sample") + " -o " + clip + " --truth " + dir +
                   "/truth.json --size 320x180 --frames 50 --fps 5 --layout sbs"),
            "");
  // exec: the signal goes to the CLI itself, not to a shell.
  const std::string command = "exec " + test::bin("stereoretarget") + " -i " + clip +
                              " --aspect 4:3 --method linear -o v4l2:" + kLoop + " > " + dir + "/out.txt 2> " + dir +
                              "/err.txt";
  const pid_t pid = spawn_shell(command);
  ASSERT_GE(pid, 0);
  // Wait for the CLI's frames to flow (its output makes the capture side ready).
  Capture cap;
  std::string started = "not started";
  for (const int64_t give_up = monotonic_us() + 120'000'000; monotonic_us() < give_up; usleep(5000)) {
    const int fd = ::open(kLoop, O_RDWR | O_NONBLOCK);
    const bool ready = fd >= 0 && (device_caps(fd) & V4L2_CAP_VIDEO_CAPTURE);
    if (fd >= 0) ::close(fd);
    if (ready && (started = cap.start(kLoop)).empty()) break;
    cap.stop();
  }
  std::vector<uint8_t> bytes;
  v4l2_buffer info{};
  const std::string got_frame = started.empty() ? cap.next(&bytes, &info, 60'000) : started;
  cap.stop();
  const int64_t signalled = monotonic_us();
  kill(pid, SIGINT);
  int status = 0;
  bool exited = false;
  for (const int64_t give_up = signalled + 20'000'000; monotonic_us() < give_up; usleep(10000))
    if (waitpid(pid, &status, WNOHANG) == pid) {
      exited = true;
      break;
    }
  const int64_t stop_us = monotonic_us() - signalled;
  if (!exited) {
    kill(pid, SIGKILL);
    waitpid(pid, &status, 0);
  }
  ASSERT_EQ(got_frame, "");
  ASSERT_TRUE(exited) << "the CLI did not stop within 20 s of SIGINT";
  // 50 frames at 5 fps would take 10 s: it stopped early, promptly.
  EXPECT_LT(stop_us, 3'000'000);
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 128 + SIGINT);
  EXPECT_EQ(test::read_file(dir + "/err.txt"), "stereoretarget: error: interrupted by SIGINT\n");
  // The device is free again: a new writer may even change the format.
  V4l2Output again;
  const Status reopened = again.open(settings_for(kLoop, {320, 240}, V4l2PixelFormat::kYuv420));
  EXPECT_TRUE(reopened.is_ok()) << reopened.message();
}

TEST_F(V4l2Device, CliReportsAMissingDeviceOnOneLine) {
  ASSERT_TRUE(cli_has_v4l2()) << "stereoretarget --help does not mention v4l2";
  const std::string dir = test::scratch_dir();
  const std::string clip = dir + "/clip.mkv";
  ASSERT_EQ(run_ok(test::bin("stereoretarget-sample") + " -o " + clip + " --truth " + dir +
                   "/truth.json --size 320x180 --frames 2 --fps 5 --layout sbs"),
            "");
  const test::CommandResult r =
      test::run(test::bin("stereoretarget") + " -i " + clip + " --aspect 4:3 --method linear -o v4l2:/dev/video7");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.stderr_text, "stereoretarget: error: '/dev/video7' does not exist\n");
}

// ---------------------------------------------------------------- last: vivid goes away

int find_control(int fd, const char* name) {
  v4l2_queryctrl q{};
  q.id = V4L2_CTRL_FLAG_NEXT_CTRL;
  while (xioctl(fd, VIDIOC_QUERYCTRL, &q) == 0) {
    if (std::strcmp(reinterpret_cast<const char*>(q.name), name) == 0) return static_cast<int>(q.id);
    q.id |= V4L2_CTRL_FLAG_NEXT_CTRL;
  }
  return -1;
}

TEST_F(V4l2Device, ZzDeviceThatDisappearsMidStreamGivesAnErrorValue) {
  const V4l2Settings s = vivid_output_settings();
  ASSERT_GT(s.size.width, 0);
  V4l2Output out;
  const Status opened = out.open(s);
  ASSERT_TRUE(opened.is_ok()) << opened.message();
  // vivid's "Disconnect" button unregisters its nodes as an unplugged USB
  // device would: every later call on an open fd gets ENODEV.
  const int control_fd = ::open(kVividOutput, O_RDWR | O_NONBLOCK);
  ASSERT_GE(control_fd, 0);
  const int id = find_control(control_fd, "Disconnect");
  ASSERT_GE(id, 0) << "vivid has no Disconnect control";
  v4l2_control ctrl{static_cast<uint32_t>(id), 1};
  ASSERT_EQ(xioctl(control_fd, VIDIOC_S_CTRL, &ctrl), 0) << std::strerror(errno);
  ::close(control_fd);
  Image420 frame;
  frame.allocate(s.size.width, s.size.height);
  const int64_t t0 = monotonic_us();
  const Status w = out.write_video(frame, 0);
  EXPECT_LT(monotonic_us() - t0, (V4l2Output::kWriteTimeoutMs + 1000) * 1000);
  EXPECT_EQ(w.code(), StatusCode::kIoError);
  EXPECT_EQ(w.message(), "'/dev/video9' went away while writing (No such device)");
  EXPECT_TRUE(out.close().is_ok());
}

}  // namespace
}  // namespace sr
