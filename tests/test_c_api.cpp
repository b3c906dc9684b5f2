// The C interface (runtime/stereoretarget.h) as a C caller sees it: codes,
// messages, and no exception or crash crossing it, whatever it is given.
#include <gtest/gtest.h>
#include <malloc.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <memory>
#include <algorithm>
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
  EXPECT_EQ(sr_borrowed_frames_for(nullptr), 0);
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

// Bytes the C heap holds: its arenas' chunks in use and its mmap'd ones
// (the stages' large arrays are posix_memalign'd, so mostly the latter).
std::size_t heap_bytes_in_use() {
  const struct mallinfo2 mi = mallinfo2();
  return mi.uordblks + mi.hblkhd;
}

// Memory running out inside sr_open (here: an address-space limit far below
// what the pools of 8K eyes need) is SR_ENOMEM with a message, not an
// exception through C frames (which terminates the caller), and what open
// had made is freed: the heap holds less than 1 MiB more after the failed
// open than before it. (Before, a std::bad_alloc thrown inside the
// retargeter's open leaked the context and every stage array made so far,
// 11 MB in the allocation-failure fuzzer's case.) In a child process, so
// the limit does not touch the test runner.
TEST(CApi, OutOfMemoryInOpenIsENOMEM) {
#if SR_SANITIZED
  GTEST_SKIP() << "an address-space limit breaks the sanitizer's shadow memory";
#endif
  // With two threads the ring's pictures are made on a thread of open()'s
  // own, beside the analyser: whichever runs out first, open() says ENOMEM.
  for (const int threads : {1, 2}) {
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      rlimit limit{};
      limit.rlim_cur = limit.rlim_max = 768ull << 20;
      setrlimit(RLIMIT_AS, &limit);
      sr_settings s = settings_for(7680, 4320, "floating");
      s.threads = threads;
      sr_context* ctx = nullptr;
      const std::size_t before = heap_bytes_in_use();
      const int rc = sr_open(&s, &ctx);
      if (heap_bytes_in_use() > before + (std::size_t{1} << 20)) _exit(20);
      _exit(rc == SR_ENOMEM && std::strcmp(sr_open_error(), "out of memory") == 0 && ctx == nullptr ? 0 : 10 - rc);
    }
    int status = 0;
    ASSERT_EQ(waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFEXITED(status)) << "threads " << threads << ": the child died of signal " << WTERMSIG(status);
    EXPECT_EQ(WEXITSTATUS(status), 0) << "threads " << threads << (WEXITSTATUS(status) == 20 ? ": open leaked" : "");
  }
}

// A textured eye that moves: a bright square over a gradient, shifted by
// `shift` pixels, so the warp methods have content to find.
void paint(sr_picture& pic, int shift, uint8_t square) {
  for (int y = 0; y < pic.height; ++y)
    for (int x = 0; x < pic.width; ++x) {
      const bool inside = x >= 20 + shift && x < 44 + shift && y >= 16 && y < 40;
      pic.data[0][y * pic.stride[0] + x] = inside ? square : static_cast<uint8_t>(40 + (x * 3 + y) % 90);
    }
  for (int p = 1; p < 3; ++p)
    for (int y = 0; y < (pic.height + 1) / 2; ++y)
      for (int x = 0; x < (pic.width + 1) / 2; ++x) pic.data[p][y * pic.stride[p] + x] = static_cast<uint8_t>(100 + p * 20);
}

// Runs `frames` moving frames through a context, by sr_send_frame (a copy)
// or by writing into sr_input_pictures (no copy; with receive_between, the
// frames that are final are received between sr_input_pictures and the
// writing, as the command-line program does while another thread writes);
// returns every output luma byte, in order.
std::vector<uint8_t> run_frames(const sr_settings& s, int frames, bool zero_copy, sr_stats* stats = nullptr,
                                bool receive_between = false) {
  sr_context* ctx = nullptr;
  EXPECT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
  if (!ctx) return {};
  std::vector<uint8_t> luma;
  auto take = [&] {
    sr_picture out{};
    while (sr_receive_frame(ctx, &out) == SR_OK)
      for (int y = 0; y < out.height; ++y) luma.insert(luma.end(), out.data[0] + y * out.stride[0], out.data[0] + y * out.stride[0] + out.width);
  };
  for (int i = 0; i < frames; ++i) {
    if (zero_copy) {
      sr_picture left{}, right{};
      int rc;
      while ((rc = sr_input_pictures(ctx, &left, &right)) == SR_EAGAIN) take();
      EXPECT_EQ(rc, SR_OK) << sr_error_message(ctx);
      if (receive_between) take();
      EXPECT_EQ(left.width, s.eye_width);
      paint(left, i, 230);
      paint(right, i + 3, 230);
      EXPECT_EQ(sr_commit_input(ctx, 1000 + i), SR_OK) << sr_error_message(ctx);
    } else {
      Picture left(s.eye_width, s.eye_height, 0, 1000 + i), right(s.eye_width, s.eye_height, 0, 1000 + i);
      paint(left.pic, i, 230);
      paint(right.pic, i + 3, 230);
      int rc;
      while ((rc = sr_send_frame(ctx, &left.pic, &right.pic)) == SR_EAGAIN) take();
      EXPECT_EQ(rc, SR_OK) << sr_error_message(ctx);
    }
    take();
  }
  EXPECT_EQ(sr_flush(ctx), SR_OK);
  take();
  if (stats) sr_get_stats(ctx, stats);
  sr_close(&ctx);
  return luma;
}

// The warp methods are reachable from C with the window settings, and the
// no-copy input gives the same bits as the copying one.
TEST(CApi, FloatingWithWindowSettingsAndTheNoCopyInputGiveTheSameBits) {
  sr_settings s = settings_for(128, 72, "floating");
  s.window = 8;
  s.stride = 4;
  s.grid_cols = 8;
  s.grid_rows = 4;
  sr_stats copied{}, direct{};
  const std::vector<uint8_t> a = run_frames(s, 20, false, &copied);
  const std::vector<uint8_t> b = run_frames(s, 20, true, &direct);
  const std::size_t frame_luma = static_cast<std::size_t>(2 * 96) * 72;
  ASSERT_EQ(a.size(), 20 * frame_luma);
  EXPECT_TRUE(a == b);
  EXPECT_EQ(copied.frames_in, 20);
  EXPECT_EQ(copied.frames_out, 20);
  // W 8, S 4 over 20 frames: a window is solved whenever 8 frames are held
  // (frames 0-7, 4-11, 8-15, 12-19; each emits its first 4), and the flush
  // solves the last 4 (16-19) as the scene's final window.
  EXPECT_EQ(copied.windows, 5);
  EXPECT_EQ(copied.fallback_windows, 0);
  EXPECT_GT(copied.iterations_total, 0);
  EXPECT_EQ(direct.windows, copied.windows);
  EXPECT_EQ(direct.iterations_total, copied.iterations_total);
  // Receiving while the lent pictures are being written changes nothing.
  EXPECT_TRUE(run_frames(s, 20, true, nullptr, true) == a);
  // Two threads render the eyes (eye 1 of the next final frame ahead, into
  // the other output frame): the same bits.
  s.threads = 2;
  EXPECT_TRUE(run_frames(s, 20, true) == a);
  EXPECT_TRUE(run_frames(s, 20, true, nullptr, true) == a);
  EXPECT_TRUE(run_frames(s, 20, false) == a);
  // The linear method differs from the warp on this content.
  s.method = "linear";
  EXPECT_FALSE(run_frames(s, 20, true) == a);
}

// The lender's side of sr_send_frame_borrowed: a pool of eye pairs, each
// lent until its release. A released pair is overwritten at once, so a
// context that read a frame after giving it back would change the output.
struct Lender {
  struct Pair {
    Picture left, right;
    bool lent = false;
    int64_t frame = -1;
    Lender* owner = nullptr;
    Pair(int w, int h) : left(w, h, 0, 0), right(w, h, 0, 0) {}
  };
  std::vector<std::unique_ptr<Pair>> pairs;
  std::vector<int64_t> released;  // frame numbers, in the order given back
  int lent = 0, most_lent = 0;
  Lender(int w, int h, int count) {
    for (int i = 0; i < count; ++i) {
      pairs.push_back(std::make_unique<Pair>(w, h));
      pairs.back()->owner = this;
    }
  }
  static void release(void* opaque) {
    Pair* p = static_cast<Pair*>(opaque);
    EXPECT_TRUE(p->lent) << "frame " << p->frame << " released twice";
    p->lent = false;
    --p->owner->lent;
    p->owner->released.push_back(p->frame);
    for (Picture* pic : {&p->left, &p->right})
      for (auto& plane : pic->planes) std::fill(plane.begin(), plane.end(), 7);
  }
  Pair* free_pair() {
    for (auto& p : pairs)
      if (!p->lent) return p.get();
    return nullptr;
  }
};

// Frames lent by sr_send_frame_borrowed give the bits of the copying input,
// at either thread count and for a warp and a baseline; each is given back
// once, in send order, with at most sr_borrowed_frames_max lent at a time;
// and the context owns no input pictures.
TEST(CApi, BorrowedFramesGiveTheSameBitsAndComeBackOnceInOrder) {
  for (const char* method : {"floating", "linear"})
    for (int threads : {1, 2}) {
      SCOPED_TRACE(std::string(method) + ", threads " + std::to_string(threads));
      sr_settings s = settings_for(128, 72, method);
      s.window = 8;
      s.stride = 4;
      s.grid_cols = 8;
      s.grid_rows = 4;
      s.threads = threads;
      const std::vector<uint8_t> copied = run_frames(s, 20, false);
      ASSERT_FALSE(copied.empty());
      sr_context* copying = nullptr;
      ASSERT_EQ(sr_open(&s, &copying), SR_OK);
      const size_t copying_pool = sr_pool_bytes(copying);
      EXPECT_EQ(sr_borrowed_frames_max(copying), 0);
      EXPECT_EQ(sr_borrowed_frames_for(&s), 0);
      sr_close(&copying);

      s.borrowed_input = 1;
      const int max_before_open = sr_borrowed_frames_for(&s);
      sr_context* ctx = nullptr;
      ASSERT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
      const int max_lent = sr_borrowed_frames_max(ctx);
      EXPECT_EQ(max_before_open, max_lent) << "a decoder sizes its pool by it before the open";
      // The ring (W + 1, + S with two threads; 2 for a baseline) and the
      // frame last received.
      const bool warp = std::string(method) == "floating";
      EXPECT_EQ(max_lent, warp ? 8 + 1 + (threads == 2 ? 4 : 0) + 1 : 3);
      // The ring's pictures are gone from the pools: 2 eyes of 128 x 72
      // (+ alignment) per slot.
      const size_t eye_bytes = 128 * 72 + 2 * 64 * 36 + 64;
      EXPECT_EQ(copying_pool - sr_pool_bytes(ctx), static_cast<size_t>(max_lent - 1) * 2 * eye_bytes);
      Lender lender(128, 72, max_lent + 1);
      std::vector<uint8_t> luma;
      auto take = [&] {
        sr_picture out{};
        while (sr_receive_frame(ctx, &out) == SR_OK)
          for (int y = 0; y < out.height; ++y)
            luma.insert(luma.end(), out.data[0] + y * out.stride[0], out.data[0] + y * out.stride[0] + out.width);
      };
      for (int i = 0; i < 20; ++i) {
        Lender::Pair* pair = lender.free_pair();
        ASSERT_NE(pair, nullptr) << "frame " << i << ": every picture is lent";
        paint(pair->left.pic, i, 230);
        paint(pair->right.pic, i + 3, 230);
        pair->left.pic.pts = 1000 + i;
        pair->frame = i;
        int rc, tries = 0;
        while ((rc = sr_send_frame_borrowed(ctx, &pair->left.pic, &pair->right.pic, &Lender::release, pair)) ==
                   SR_EAGAIN &&
               ++tries < 100) {  // a receive frees a slot: one try is enough
          EXPECT_LE(lender.lent, max_lent);
          take();
        }
        ASSERT_EQ(rc, SR_OK) << sr_error_message(ctx);
        pair->lent = true;
        lender.most_lent = std::max(lender.most_lent, ++lender.lent);
        take();
      }
      EXPECT_LE(lender.most_lent, max_lent);
      ASSERT_EQ(sr_flush(ctx), SR_OK);
      take();
      // The frame last received stays lent (sr_source_picture shows it).
      EXPECT_EQ(lender.lent, 1);
      sr_picture source{};
      EXPECT_EQ(sr_source_picture(ctx, &source), SR_OK);
      for (auto& p : lender.pairs)
        if (p->frame == 19) {
          EXPECT_EQ(source.data[0], p->left.pic.data[0]) << "the source is read in place";
        }
      sr_close(&ctx);
      EXPECT_EQ(lender.lent, 0);
      std::vector<int64_t> in_order(20);
      for (int i = 0; i < 20; ++i) in_order[i] = i;
      EXPECT_EQ(lender.released, in_order);
      EXPECT_TRUE(luma == copied);
    }
}

// What a borrowed context refuses takes nothing; a reset gives back every
// frame held, and the copying calls are refused by name.
TEST(CApi, BorrowedFramesAreGivenBackAtAResetAndRefusalsTakeNothing) {
  sr_settings s = settings_for(128, 72, "floating");
  s.window = 8;
  s.stride = 4;
  Lender lender(128, 72, 12);
  sr_context* copying = nullptr;
  ASSERT_EQ(sr_open(&s, &copying), SR_OK);
  Lender::Pair* pair = lender.free_pair();
  EXPECT_EQ(sr_send_frame_borrowed(copying, &pair->left.pic, &pair->right.pic, &Lender::release, pair), SR_EINVAL);
  EXPECT_NE(std::string(sr_error_message(copying)).find("borrowed"), std::string::npos) << sr_error_message(copying);
  sr_close(&copying);
  EXPECT_TRUE(lender.released.empty());

  s.borrowed_input = 1;
  sr_context* ctx = nullptr;
  ASSERT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
  sr_picture l{}, r{};
  EXPECT_EQ(sr_input_pictures(ctx, &l, &r), SR_EINVAL);
  EXPECT_EQ(sr_send_frame(ctx, &pair->left.pic, &pair->right.pic), SR_EINVAL);
  EXPECT_NE(std::string(sr_error_message(ctx)).find("borrowed"), std::string::npos) << sr_error_message(ctx);
  Picture small(64, 72, 0, 0);
  EXPECT_EQ(sr_send_frame_borrowed(ctx, &small.pic, &small.pic, &Lender::release, pair), SR_EINVAL);
  EXPECT_EQ(sr_send_frame_borrowed(ctx, &pair->left.pic, nullptr, &Lender::release, pair), SR_EINVAL);
  EXPECT_EQ(sr_send_frame_borrowed(ctx, &pair->left.pic, &pair->right.pic, nullptr, pair), SR_EINVAL);
  EXPECT_TRUE(lender.released.empty());
  // Five frames held (a window is 8: none is final yet), then a seek.
  for (int i = 0; i < 5; ++i) {
    Lender::Pair* p = lender.free_pair();
    paint(p->left.pic, i, 230);
    paint(p->right.pic, i, 230);
    p->frame = i;
    ASSERT_EQ(sr_send_frame_borrowed(ctx, &p->left.pic, &p->right.pic, &Lender::release, p), SR_OK)
        << sr_error_message(ctx);
    p->lent = true;
    ++lender.lent;
  }
  sr_picture out{};
  EXPECT_EQ(sr_receive_frame(ctx, &out), SR_EAGAIN);
  EXPECT_TRUE(lender.released.empty());
  sr_reset(ctx);
  EXPECT_EQ(lender.released, (std::vector<int64_t>{0, 1, 2, 3, 4}));
  EXPECT_EQ(lender.lent, 0);
  sr_close(&ctx);
  EXPECT_EQ(lender.released.size(), 5u);
}

// sr_frame_significance: the emitted frame's significance, per output eye,
// in [0.1, 1], kept as it was until the next receive even though the slot
// it came from is refilled (and analysed) by the sends in between.
TEST(CApi, TheSignificanceOfTheFrameReceivedStaysUntilTheNextReceive) {
  for (int threads : {1, 2}) {
    sr_settings s = settings_for(128, 72, "floating");
    s.window = 8;
    s.stride = 4;
    s.grid_cols = 8;
    s.grid_rows = 4;
    s.threads = threads;
    sr_context* ctx = nullptr;
    ASSERT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
    std::vector<float> held[2], now(32, -1.0f);
    EXPECT_EQ(sr_frame_significance(ctx, 0, now.data(), 32), SR_EAGAIN);  // nothing received yet
    int checked = 0, received = 0;
    bool varies = false, significant = false;
    std::vector<float> first;
    auto receive = [&] {
      sr_picture out{};
      const int rc = sr_receive_frame(ctx, &out);
      if (rc != SR_OK) return rc;
      ++received;
      for (int e = 0; e < 2; ++e) {
        held[e].assign(32, -1.0f);
        EXPECT_EQ(sr_frame_significance(ctx, e, held[e].data(), 32), SR_OK) << sr_error_message(ctx);
        for (float v : held[e]) {
          EXPECT_GE(v, 0.1f);
          EXPECT_LE(v, 1.0f);
          significant = significant || v > 0.1f;
        }
      }
      if (first.empty()) first = held[0];
      varies = varies || held[0] != first;
      return rc;
    };
    for (int i = 0; i < 30; ++i) {
      Picture left(128, 72, 0, i), right(128, 72, 0, i);
      paint(left.pic, 2 * i, 230);
      paint(right.pic, 2 * i + 3, 230);
      int rc;
      while ((rc = sr_send_frame(ctx, &left.pic, &right.pic)) == SR_EAGAIN) {
        if (received > 0)
          for (int e = 0; e < 2; ++e) {
            ASSERT_EQ(sr_frame_significance(ctx, e, now.data(), 32), SR_OK);
            EXPECT_EQ(now, held[e]) << "threads " << threads << ", eye " << e << ", after frame " << received;
            ++checked;
          }
        ASSERT_EQ(receive(), SR_OK) << sr_error_message(ctx);
      }
      ASSERT_EQ(rc, SR_OK) << sr_error_message(ctx);
    }
    ASSERT_EQ(sr_flush(ctx), SR_OK);
    while (receive() == SR_OK) {
    }
    EXPECT_EQ(received, 30);
    EXPECT_GT(checked, 10);
    EXPECT_TRUE(significant);  // the square is found
    EXPECT_TRUE(varies);       // and it moves: a stale copy would show
    EXPECT_EQ(sr_frame_significance(ctx, 0, now.data(), 31), SR_EINVAL);
    EXPECT_STREQ(sr_error_message(ctx), "sr_frame_significance: count must be cols * rows = 32, got 31");
    EXPECT_EQ(sr_frame_significance(ctx, 0, nullptr, 32), SR_EINVAL);
    EXPECT_EQ(sr_frame_significance(ctx, 2, now.data(), 32), SR_EINVAL);
    EXPECT_EQ(sr_frame_significance(ctx, -1, now.data(), 32), SR_EINVAL);
    sr_close(&ctx);
  }
  EXPECT_EQ(sr_frame_significance(nullptr, 0, nullptr, 0), SR_EINVAL);
}

// The baselines run no analysis: SR_ENODATA, before and after a frame, with a
// message, and the buffer untouched.
TEST(CApi, ABaselineHasNoSignificance) {
  for (const char* method : {"linear", "crop", "letterbox", "nonlinear", "widezoom"}) {
    const sr_settings s = settings_for(128, 72, method);
    sr_context* ctx = nullptr;
    ASSERT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
    sr_mesh mesh{};
    ASSERT_EQ(sr_frame_mesh(ctx, 0, &mesh), SR_OK);
    const int quads = mesh.cols * mesh.rows;
    std::vector<float> out(static_cast<std::size_t>(quads), -1.0f);
    EXPECT_EQ(sr_frame_significance(ctx, 0, out.data(), quads), SR_ENODATA) << method;
    Picture left(128, 72, 50, 0), right(128, 72, 60, 0);
    ASSERT_EQ(sr_send_frame(ctx, &left.pic, &right.pic), SR_OK);
    sr_picture pic{};
    ASSERT_EQ(sr_receive_frame(ctx, &pic), SR_OK);
    EXPECT_EQ(sr_frame_significance(ctx, 0, out.data(), quads), SR_ENODATA) << method;
    EXPECT_STREQ(sr_error_message(ctx), "the method has no significance (only floating and fixed analyse the frames)");
    EXPECT_EQ(out, std::vector<float>(static_cast<std::size_t>(quads), -1.0f));
    sr_close(&ctx);
  }
}

TEST(CApi, LatencyOutputInfoAndMeshDescribeTheRun) {
  sr_settings s = settings_for(128, 72, "floating");
  s.window = 12;
  s.stride = 4;
  s.out_layout = "sbs-half";
  sr_context* ctx = nullptr;
  ASSERT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
  EXPECT_EQ(sr_latency_frames(ctx), 11);
  sr_output_info info{};
  sr_get_output_info(ctx, &info);
  // 4:3 of a 128x72 eye is 96x72; sbs-half stores each eye at half width.
  EXPECT_EQ(info.eye_display_width, 96);
  EXPECT_EQ(info.eye_display_height, 72);
  EXPECT_EQ(info.eye_width, 48);
  EXPECT_EQ(info.width, 96);
  EXPECT_EQ(info.height, 72);
  EXPECT_EQ(info.display_width, 192);
  EXPECT_EQ(info.display_height, 72);
  EXPECT_STREQ(info.packing, "sbs-half");
  EXPECT_EQ(info.eyes, 2);
  EXPECT_EQ(info.anaglyph, 0);
  EXPECT_EQ(info.eye_source[0], 0);
  EXPECT_EQ(info.eye_source[1], 1);
  EXPECT_GT(sr_pool_bytes(ctx), 13u * 2 * 128 * 72 * 3 / 2);  // at least the ring of W + 1 pairs
  EXPECT_GT(sr_pool_bytes_for_source(ctx, 256, 144), sr_pool_bytes(ctx));
  sr_close(&ctx);

  // A linear mesh scales every vertex by the target over the source, exactly.
  s = settings_for(128, 72, "linear");
  ASSERT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
  Picture left(128, 72, 50, 7), right(128, 72, 60, 7);
  ASSERT_EQ(sr_send_frame(ctx, &left.pic, &right.pic), SR_OK);
  sr_picture out{};
  ASSERT_EQ(sr_receive_frame(ctx, &out), SR_OK);
  sr_mesh mesh{};
  ASSERT_EQ(sr_frame_mesh(ctx, 1, &mesh), SR_OK);
  EXPECT_EQ(sr_frame_mesh(ctx, 2, &mesh), SR_EINVAL);
  ASSERT_EQ(sr_frame_mesh(ctx, 0, &mesh), SR_OK);
  ASSERT_GT(mesh.cols, 0);
  EXPECT_EQ(mesh.crop_width, 96);
  EXPECT_EQ(mesh.crop_height, 72);
  for (int i = 0; i < (mesh.cols + 1) * (mesh.rows + 1); ++i) {
    EXPECT_FLOAT_EQ(mesh.output[i].x, mesh.source[i].x * 0.75f);
    EXPECT_FLOAT_EQ(mesh.output[i].y, mesh.source[i].y);
  }
  EXPECT_FLOAT_EQ(mesh.source[mesh.cols].x, 128.0f);
  sr_picture source{};
  ASSERT_EQ(sr_source_picture(ctx, &source), SR_OK);
  EXPECT_EQ(source.width, 128);
  EXPECT_EQ(source.data[0][0], 50);  // output eye 0 shows the left eye
  sr_close(&ctx);
}

TEST(CApi, ATargetChangeReachesTheOutputAtALaterFrame) {
  sr_settings s = settings_for(128, 72, "linear");
  sr_context* ctx = nullptr;
  ASSERT_EQ(sr_open(&s, &ctx), SR_OK) << sr_open_error();
  std::vector<int> widths;
  for (int i = 0; i < 4; ++i) {
    if (i == 2) {
      ASSERT_EQ(sr_change_target(ctx, 64, 72), SR_OK) << sr_error_message(ctx);
    }
    Picture left(128, 72, 50, i), right(128, 72, 60, i);
    ASSERT_EQ(sr_send_frame(ctx, &left.pic, &right.pic), SR_OK);
    sr_picture out{};
    while (sr_receive_frame(ctx, &out) == SR_OK) widths.push_back(out.width);
  }
  EXPECT_EQ(widths, (std::vector<int>{192, 192, 128, 128}));
  sr_output_info info{};
  sr_get_output_info(ctx, &info);
  EXPECT_EQ(info.eye_display_width, 64);
  sr_close(&ctx);
}

TEST(CApi, BadNewSettingsAreRefusedWithAMessage) {
  sr_settings s = settings_for(128, 72, "floating");
  s.threads = 3;
  sr_context* ctx = nullptr;
  EXPECT_EQ(sr_open(&s, &ctx), SR_EINVAL);
  EXPECT_STREQ(sr_open_error(), "a negative setting, threads over 2, or protect_count without protect");
  s.threads = 0;
  s.protect_count = 1;
  EXPECT_EQ(sr_open(&s, &ctx), SR_EINVAL);
  s.protect_count = 0;
  s.same_layout = "diagonal";
  EXPECT_EQ(sr_open(&s, &ctx), SR_EINVAL);
  EXPECT_STREQ(sr_open_error(), "unknown same_layout 'diagonal' (sbs, sbs-half, tab, tab-half, mono)");
  s.same_layout = nullptr;
  s.method = "squash";
  EXPECT_EQ(sr_open(&s, &ctx), SR_EINVAL);
  EXPECT_EQ(ctx, nullptr);
}

}  // namespace
