// The decode stage: its own thread or inline, the same frames, timestamps
// and audio packets in the same order; a full ring holds the decoder back;
// stop() never hangs, wherever the peer is. Run under the thread sanitizer
// by tools/test-tsan.sh.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <thread>
#include <tuple>
#include <vector>

extern "C" {
#include <libavcodec/packet.h>
}

#include "platform/stop_signal.h"
#include "runtime/decode_stage.h"
#include "tests/test_support.h"

namespace sr {
namespace {

struct Decoded {
  std::vector<uint32_t> frame_sums;
  std::vector<int64_t> pts;
  std::vector<int64_t> audio_pts;
  Status end;
};

int run_shell(const std::string& command) { return test::run(command).exit_code; }

uint32_t checksum(const Image420& image) {
  uint32_t sum = 0;
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int r = 0; r < image.plane_height(p); ++r)
      for (int c = 0; c < image.plane_width(p); ++c) sum = sum * 31 + image.row(p, r)[c];
  return sum;
}

Decoded decode_all(const std::string& path, bool threaded, int depth) {
  Decoded d;
  VideoReader reader;
  EXPECT_TRUE(reader.open(path).is_ok());
  DecodeStage stage;
  EXPECT_TRUE(stage.open(&reader, 1, threaded, depth).is_ok());
  AVPacket* packet = av_packet_alloc();
  auto take_audio = [&] {
    while (stage.next_audio_packet(packet).is_ok()) {
      d.audio_pts.push_back(packet->pts);
      av_packet_unref(packet);
    }
  };
  for (;;) {
    const DecodeStage::Frame* frame = nullptr;
    const Status s = stage.next(&frame);
    if (!s.is_ok()) {
      d.end = s;
      break;
    }
    d.frame_sums.push_back(checksum(frame->image[0]));
    d.pts.push_back(frame->pts);
    stage.release();
    take_audio();
  }
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (!stage.audio_complete() && std::chrono::steady_clock::now() < deadline) take_audio();
  take_audio();
  stage.stop();
  av_packet_free(&packet);
  return d;
}

TEST(DecodeStage, ThreadedAndInlineHandOutTheSameFramesAndAudio) {
  const std::string dir = test::scratch_dir();
  const std::string clip = test::make_sample(dir, "--size 320x180 --frames 40 --fps 30 --layout sbs --audio --pan 1");
  const Decoded inline_run = decode_all(clip, false, 4);
  ASSERT_EQ(inline_run.frame_sums.size(), 40u);
  EXPECT_TRUE(inline_run.end.is_eof()) << inline_run.end.message();
  EXPECT_GT(inline_run.audio_pts.size(), 50u);  // 1.33 s of 1024-sample packets at 48 kHz: 63
  for (int depth : {1, 2, 4}) {
    SCOPED_TRACE(depth);
    const Decoded threaded = decode_all(clip, true, depth);
    EXPECT_EQ(threaded.frame_sums, inline_run.frame_sums);
    EXPECT_EQ(threaded.pts, inline_run.pts);
    EXPECT_EQ(threaded.audio_pts, inline_run.audio_pts);
    EXPECT_TRUE(threaded.end.is_eof()) << threaded.end.message();
  }
}

// A lending stage: the consumer holds up to `lend` frames at once, gives
// them back out of order, and still gets every frame of the inline run, in
// order, read in the decoder's own pictures (no conversion storage); the
// decoder runs at most depth + lend frames ahead.
TEST(DecodeStage, LendsFramesThatComeBackInAnyOrder) {
  const std::string dir = test::scratch_dir();
  const std::string clip = test::make_sample(dir, "--size 320x180 --frames 40 --fps 30 --layout sbs");
  const Decoded inline_run = decode_all(clip, false, 4);
  ASSERT_EQ(inline_run.frame_sums.size(), 40u);
  VideoReader reader;
  ASSERT_TRUE(reader.open(clip).is_ok());
  ASSERT_TRUE(reader.info().native_420);
  DecodeStage stage;
  const int lend = 5;
  ASSERT_TRUE(stage.open(&reader, 1, true, 2, lend).is_ok());
  const Size size = reader.info().size;  // both eyes, side by side
  EXPECT_EQ(stage.pool_bytes(), 7 * Image420::storage_bytes_for(size.width, size.height));
  std::vector<uint32_t> sums;
  std::vector<const DecodeStage::Frame*> held;
  for (;;) {
    const DecodeStage::Frame* frame = nullptr;
    const Status s = stage.next(&frame);
    if (!s.is_ok()) {
      EXPECT_TRUE(s.is_eof()) << s.message();
      break;
    }
    EXPECT_EQ(frame->storage[0].storage_bytes(), 0u) << "a yuv420p frame is read in place";
    sums.push_back(checksum(frame->image[0]));
    held.push_back(frame);
    if (static_cast<int>(held.size()) == lend) {
      // Back newest first: the ring frees them only once the oldest is back.
      for (auto it = held.rbegin(); it != held.rend(); ++it)
        DecodeStage::release_frame(const_cast<DecodeStage::Frame*>(*it));
      held.clear();
    }
  }
  for (const DecodeStage::Frame* f : held) DecodeStage::release_frame(const_cast<DecodeStage::Frame*>(f));
  EXPECT_EQ(sums, inline_run.frame_sums);
  stage.stop();

  // The decoder cannot run past the ring while frames are lent: 2 + 5
  // slots, and the frame it may be inside when the ring filled.
  VideoReader reader2;
  ASSERT_TRUE(reader2.open(clip).is_ok());
  DecodeStage stage2;
  ASSERT_TRUE(stage2.open(&reader2, 1, true, 2, lend).is_ok());
  std::vector<const DecodeStage::Frame*> lent;
  for (int i = 0; i < lend; ++i) {
    const DecodeStage::Frame* frame = nullptr;
    ASSERT_TRUE(stage2.next(&frame).is_ok());
    lent.push_back(frame);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  stage2.stop();  // the decoder's thread ends: its count is read after
  EXPECT_LE(reader2.frames_decoded(), lend + 2 + 1);
  EXPECT_GE(reader2.frames_decoded(), lend + 2);
  for (const DecodeStage::Frame* f : lent) DecodeStage::release_frame(const_cast<DecodeStage::Frame*>(f));
}

// A size change mid-stream: the stage hands out every frame of the old size,
// then says kReconfigure; after the reader accepts the new size, resume()
// resizes the ring and the rest comes at the new size. Threaded, inline and lending
// give the same frames; audio queued before the change is not lost.
TEST(DecodeStage, ResumesAfterASizeChange) {
  const std::string dir = test::scratch_dir();
  const auto made = run_shell("cd " + dir +
                              " && ffmpeg -v error -y -f lavfi -i testsrc2=size=64x48:rate=25 -f lavfi -i "
                              "sine=frequency=440:sample_rate=48000 -frames:v 6 -c:v mpeg2video -q:v 2 -c:a mp2 "
                              "-shortest a.ts && ffmpeg -v error -y -f lavfi -i testsrc2=size=96x64:rate=25 -frames:v 6 "
                              "-c:v mpeg2video -q:v 2 b.ts && cat a.ts b.ts > ab.ts");
  ASSERT_EQ(made, 0);
  // Inline, threaded, and threaded lending 5 frames (whose reserve of the
  // decoder's pictures starts again at the new size: the spares of the old
  // one are dropped, never handed out).
  std::vector<uint32_t> sums[3];
  int audio[3] = {0, 0, 0};
  for (int threaded = 0; threaded < 3; ++threaded) {
    SCOPED_TRACE(threaded);
    VideoReader reader;
    ASSERT_TRUE(reader.open(dir + "/ab.ts").is_ok());
    reader.report_size_changes(true);
    DecodeStage stage;
    ASSERT_TRUE(stage.open(&reader, 1, threaded >= 1, 2, threaded == 2 ? 5 : 0).is_ok());
    EXPECT_EQ(stage.resume().code(), StatusCode::kInternal);  // nothing to resume from
    AVPacket* packet = av_packet_alloc();
    int reconfigures = 0;
    for (;;) {
      const DecodeStage::Frame* frame = nullptr;
      const Status s = stage.next(&frame);
      if (s.code() == StatusCode::kReconfigure) {
        ++reconfigures;
        EXPECT_EQ(reader.pending_size(), (Size{96, 64}));
        reader.accept_new_size();
        ASSERT_TRUE(stage.resume().is_ok());
        continue;
      }
      if (!s.is_ok()) {
        EXPECT_TRUE(s.is_eof()) << s.message();
        break;
      }
      EXPECT_EQ(frame->image[0].width(), reconfigures == 0 ? 64 : 96);
      sums[threaded].push_back(checksum(frame->image[0]));
      stage.release();
      while (stage.next_audio_packet(packet).is_ok()) {
        ++audio[threaded];
        av_packet_unref(packet);
      }
    }
    while (!stage.audio_complete()) {
      while (stage.next_audio_packet(packet).is_ok()) {
        ++audio[threaded];
        av_packet_unref(packet);
      }
    }
    stage.stop();
    av_packet_free(&packet);
    EXPECT_EQ(reconfigures, 1);
    EXPECT_EQ(reader.decoder_reserves_started(), threaded == 2 ? 2 : 0);  // lending: at open and at the new size
    EXPECT_GE(sums[threaded].size(), 11u);  // MPEG-2 in TS may lose the frame at the join
  }
  EXPECT_EQ(sums[0], sums[1]);
  EXPECT_EQ(sums[0], sums[2]);
  EXPECT_GT(audio[0], 0);
  EXPECT_EQ(audio[0], audio[1]);
  EXPECT_EQ(audio[0], audio[2]);
}

// The decoder's pictures made ahead (VideoReader::reserve_pictures): they
// exist before anything is decoded, the decoder takes them instead of making
// its own (the count made is the larger of the reserve and what it needs),
// and the frames are the same bits. A reader closed while its reserve runs
// ends it (the sanitizer builds check that nothing leaks).
TEST(DecodeStage, DecoderPicturesMadeAheadAreTheOnesItUses) {
  const std::string dir = test::scratch_dir();
  const std::string clip = test::make_sample(dir, "--size 320x180 --frames 40 --fps 30 --layout sbs");
  const Decoded plain = decode_all(clip, false, 4);
  int needed = 0;  // what the inline stage's decoder makes by itself
  {
    VideoReader reader;
    ASSERT_TRUE(reader.open(clip).is_ok());
    DecodeStage stage;
    ASSERT_TRUE(stage.open(&reader, 1, false, 4).is_ok());
    const DecodeStage::Frame* frame = nullptr;
    while (stage.next(&frame).is_ok()) stage.release();
    needed = reader.decoder_pictures_created();
  }
  ASSERT_GT(needed, 1);
  for (const int ahead : {needed - 1, needed + 5}) {
    SCOPED_TRACE(ahead);
    VideoReader reader;
    ASSERT_TRUE(reader.open(clip).is_ok());
    reader.reserve_pictures(ahead);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (reader.decoder_pictures_created() < ahead && std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    EXPECT_EQ(reader.decoder_pictures_created(), ahead);
    EXPECT_EQ(reader.frames_decoded(), 0);
    DecodeStage stage;
    ASSERT_TRUE(stage.open(&reader, 1, false, 4).is_ok());
    std::vector<uint32_t> sums;
    const DecodeStage::Frame* frame = nullptr;
    while (stage.next(&frame).is_ok()) {
      sums.push_back(checksum(frame->image[0]));
      stage.release();
    }
    EXPECT_EQ(sums, plain.frame_sums);
    EXPECT_EQ(reader.decoder_pictures_created(), std::max(ahead, needed));
  }
  // A lending stage reserves its ring (2 + 5), or the stream's frame count
  // if fewer (40 here; 3 for a stage of 30 + 2 on a 3-frame clip); a stage
  // that does not lend reserves nothing.
  const std::string short_clip = test::make_sample(dir, "--size 320x180 --frames 3 --fps 30 --layout sbs", "short.mkv");
  for (const auto& [path, lend, reserved] : {std::tuple{clip, 5, 7}, {short_clip, 30, 3}, {clip, 0, 0}}) {
    SCOPED_TRACE(lend);
    VideoReader reader;
    ASSERT_TRUE(reader.open(path).is_ok());
    DecodeStage stage;
    ASSERT_TRUE(stage.open(&reader, 1, true, 2, lend).is_ok());
    EXPECT_EQ(reader.decoder_reserves_started(), reserved > 0 ? 1 : 0);
    EXPECT_EQ(reader.decoder_last_reserve_count(), reserved);
    stage.stop();
  }
  VideoReader closing;
  ASSERT_TRUE(closing.open(clip).is_ok());
  closing.reserve_pictures(1000);  // ~170 MB: closed long before that
  closing.close();  // joins the reserve thread and frees its pictures
}

// The stage's thread and the picture reserve's carry names while they run.
TEST(DecodeStage, ItsThreadsAreNamed) {
  const std::string dir = test::scratch_dir();
  const std::string clip = test::make_sample(dir, "--size 320x180 --frames 10 --fps 30 --layout sbs");
  auto count = [](const std::string& name) {
    const std::vector<std::string> names = test::thread_names();
    return std::count(names.begin(), names.end(), name);
  };
  VideoReader reader;
  ASSERT_TRUE(reader.open(clip).is_ok());
  reader.reserve_pictures(1000);  // ~170 MB at 320x360: still making them below
  EXPECT_EQ(count("sr-reserve"), 1);
  reader.close();
  EXPECT_EQ(count("sr-reserve"), 0);
  ASSERT_TRUE(reader.open(clip).is_ok());
  DecodeStage stage;
  ASSERT_TRUE(stage.open(&reader, 1, true, 2).is_ok());
  EXPECT_EQ(count("sr-decode"), 1);
  stage.stop();
  EXPECT_EQ(count("sr-decode"), 0);
}

// A consumer that takes nothing: the decoder fills the ring and waits (it
// cannot run ahead), and stop() still ends it at once.
TEST(DecodeStage, FullRingHoldsTheDecoderAndStopEndsIt) {
  const std::string dir = test::scratch_dir();
  const std::string clip = test::make_sample(dir, "--size 320x180 --frames 60 --fps 30 --layout sbs");
  VideoReader reader;
  ASSERT_TRUE(reader.open(clip).is_ok());
  DecodeStage stage;
  ASSERT_TRUE(stage.open(&reader, 1, true, 3).is_ok());
  const DecodeStage::Frame* frame = nullptr;
  ASSERT_TRUE(stage.next(&frame).is_ok());  // holds one slot
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const auto t0 = std::chrono::steady_clock::now();
  stage.stop();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(1));
  // The ring of 3 bounds what was decoded: the 3 slots, and one frame the
  // decoder may have been inside when the ring filled is not kept.
  EXPECT_LE(reader.frames_decoded(), 4);
}

// A stop request while the consumer waits for a frame: next() returns kAgain
// promptly instead of waiting for the decoder.
TEST(DecodeStage, StopSignalWakesAWaitingConsumer) {
  const std::string dir = test::scratch_dir();
  const std::string clip = test::make_sample(dir, "--size 320x180 --frames 10 --fps 30 --layout sbs");
  VideoReader reader;
  ASSERT_TRUE(reader.open(clip).is_ok());
  DecodeStage stage;
  ASSERT_TRUE(stage.open(&reader, 1, true, 2).is_ok());
  platform::request_stop(2);
  const DecodeStage::Frame* frame = nullptr;
  Status s;
  // Frames already decoded may still come; then kAgain, never a hang.
  for (int i = 0; i < 12 && (s = stage.next(&frame)).is_ok(); ++i) stage.release();
  platform::clear_stop();
  EXPECT_TRUE(s.is_again() || s.is_eof()) << s.message();
  stage.stop();
}

}  // namespace
}  // namespace sr
