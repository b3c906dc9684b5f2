// The C interface (runtime/stereoretarget.h) as a C caller sees it: codes,
// messages, and no exception or crash crossing it, whatever it is given.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "runtime/stereoretarget.h"

namespace {

// One eye picture of w x h, 4:2:0, filled with a value per plane.
struct Picture {
  std::vector<uint8_t> planes[3];
  sr_picture pic{};
  Picture(int w, int h, uint8_t y, int64_t pts) {
    const int cw = (w + 1) / 2, ch = (h + 1) / 2;
    planes[0].assign(static_cast<size_t>(w) * h, y);
    planes[1].assign(static_cast<size_t>(cw) * ch, 128);
    planes[2].assign(static_cast<size_t>(cw) * ch, 128);
    for (int p = 0; p < 3; ++p) pic.data[p] = planes[p].data();
    pic.stride[0] = w;
    pic.stride[1] = pic.stride[2] = cw;
    pic.width = w;
    pic.height = h;
    pic.pts = pts;
  }
};

sr_settings settings_for(int w, int h, const char* method) {
  sr_settings s;
  sr_default_settings(&s);
  s.eye_width = w;
  s.eye_height = h;
  s.aspect_w = 4;
  s.aspect_h = 3;
  s.method = method;
  return s;
}

TEST(CApi, NullArgumentsAreErrorsNotCrashes) {
  EXPECT_EQ(sr_open(nullptr, nullptr), SR_EINVAL);
  sr_context* ctx = reinterpret_cast<sr_context*>(1);
  EXPECT_EQ(sr_open(nullptr, &ctx), SR_EINVAL);
  EXPECT_EQ(ctx, nullptr);
  EXPECT_STREQ(sr_open_error(), "settings.eyes must be 1 or 2");
  Picture left(64, 64, 16, 0);
  EXPECT_EQ(sr_send_frame(nullptr, &left.pic, &left.pic), SR_EINVAL);
  sr_picture out{};
  EXPECT_EQ(sr_receive_frame(nullptr, &out), SR_EINVAL);
  EXPECT_EQ(sr_flush(nullptr), SR_EINVAL);
  sr_reset(nullptr);
  sr_close(nullptr);
  sr_context* none = nullptr;
  sr_close(&none);
  EXPECT_STREQ(sr_error_message(nullptr), "");
  EXPECT_EQ(sr_latency_frames(nullptr), 0);
  int w = -1;
  sr_output_size(nullptr, &w, nullptr, nullptr, nullptr);
  EXPECT_EQ(w, -1);
}

TEST(CApi, FramesGoThroughInOrderWithTheirTimes) {
  const sr_settings s = settings_for(96, 54, "linear");
  sr_context* ctx = nullptr;
  ASSERT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
  int width = 0, height = 0, eye_w = 0, eye_h = 0;
  sr_output_size(ctx, &width, &height, &eye_w, &eye_h);
  EXPECT_EQ(eye_h, 54);
  EXPECT_EQ(eye_w, 72);  // 54 * 4 / 3
  EXPECT_EQ(width, 2 * eye_w);  // default out_layout "same" of an sbs pair
  EXPECT_EQ(height, eye_h);
  int received = 0;
  for (int i = 0; i < 5; ++i) {
    Picture left(96, 54, static_cast<uint8_t>(20 + 10 * i), 100 + i), right(96, 54, 200, 100 + i);
    ASSERT_EQ(sr_send_frame(ctx, &left.pic, &right.pic), SR_OK) << sr_error_message(ctx);
    sr_picture out{};
    while (sr_receive_frame(ctx, &out) == SR_OK) {
      EXPECT_EQ(out.pts, 100 + received);
      EXPECT_EQ(out.width, width);
      // A flat eye stays flat through the linear scale: left eye's luma.
      EXPECT_EQ(out.data[0][0], 20 + 10 * received);
      EXPECT_EQ(out.data[0][out.width - 1], 200);
      ++received;
    }
  }
  EXPECT_EQ(sr_flush(ctx), SR_OK);
  sr_picture out{};
  while (sr_receive_frame(ctx, &out) == SR_OK) ++received;
  EXPECT_EQ(received, 5);
  EXPECT_EQ(sr_receive_frame(ctx, &out), SR_EOF);
  sr_close(&ctx);
  EXPECT_EQ(ctx, nullptr);
}

TEST(CApi, AWrongPictureSizeIsRefusedWithAMessage) {
  const sr_settings s = settings_for(96, 54, "linear");
  sr_context* ctx = nullptr;
  ASSERT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
  Picture small(64, 54, 16, 0);
  EXPECT_EQ(sr_send_frame(ctx, &small.pic, &small.pic), SR_EINVAL);
  EXPECT_STREQ(sr_error_message(ctx), "a picture is missing or does not have the eye size given at open");
  EXPECT_EQ(sr_send_frame(ctx, nullptr, nullptr), SR_EINVAL);
  sr_close(&ctx);
}

// Memory running out inside sr_open (here: an address-space limit far below
// what the pools of 8K eyes need) is SR_ENOMEM with a message, not an
// exception through C frames (which terminates the caller). In a child
// process, so the limit does not touch the test runner.
TEST(CApi, OutOfMemoryInOpenIsENOMEM) {
#if SR_SANITIZED
  GTEST_SKIP() << "an address-space limit breaks the sanitizer's shadow memory";
#endif
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    rlimit limit{};
    limit.rlim_cur = limit.rlim_max = 768ull << 20;
    setrlimit(RLIMIT_AS, &limit);
    const sr_settings s = settings_for(7680, 4320, "floating");
    sr_context* ctx = nullptr;
    const int rc = sr_open(&s, &ctx);
    _exit(rc == SR_ENOMEM && std::strcmp(sr_open_error(), "out of memory") == 0 && ctx == nullptr ? 0 : 10 - rc);
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status)) << "the child died of signal " << WTERMSIG(status);
  EXPECT_EQ(WEXITSTATUS(status), 0);
}

}  // namespace
