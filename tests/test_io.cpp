// VideoReader / VideoWriter round trips through every container, stereo
// signalling, audio copy and encode, and failure paths.
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <vector>

#include "io/video_reader.h"
#include "io/video_writer.h"
#include "tests/test_support.h"

extern "C" {
#include <libavcodec/codec_par.h>
#include <libavcodec/packet.h>
#include <libavutil/channel_layout.h>
#include <libavutil/log.h>
}

namespace sr {
namespace {

namespace fs = std::filesystem;

constexpr int kFrames = 12;

// x264 and aac print statistics at info level; keep the test log readable.
const int kQuietLibav = [] {
  av_log_set_level(AV_LOG_ERROR);
  return 0;
}();

// A deterministic picture that changes per frame: gradients, a moving block,
// isolated dots and a one-pixel line (odd features that a wrong stride, an
// off-by-one chroma size or a swapped plane would break).
void fill_pattern(Image420& img, int f) {
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int y = 0; y < img.plane_height(p); ++y)
      for (int x = 0; x < img.plane_width(p); ++x) {
        int v = p == 0 ? 16 + (x * 2 + y + f * 5) % 200 : 128 + ((p == 1 ? x : y) * 3 - 40 + f * 2) % 60;
        if (p == 0) {
          const int bx = (f * 4) % std::max(1, img.width() - 16), by = (f * 3) % std::max(1, img.height() - 12);
          if (x >= bx && x < bx + 16 && y >= by && y < by + 12) v = 220;
          if ((x * 7 + y * 13 + f) % 97 == 0) v = 30;
          if (x == img.width() - 1 || y == img.height() - 1) v = 200;  // the odd last column/row
        }
        img.row(p, y)[x] = static_cast<uint8_t>(v);
      }
}

// Smooth content: survives the YUV -> RGB -> YUV trip within rounding.
void fill_smooth(Image420& img) {
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int y = 0; y < img.plane_height(p); ++y)
      for (int x = 0; x < img.plane_width(p); ++x) {
        const int v = p == 0 ? 40 + x + y : (p == 1 ? 110 + x / 2 : 140 - y / 2);
        img.row(p, y)[x] = static_cast<uint8_t>(v);
      }
}

// Image420 keeps raw plane pointers: copy through pixels, not the object.
Image420 clone(const Image420& src) {
  Image420 dst;
  dst.allocate(src.width(), src.height());
  copy_rect(src, {0, 0, src.width(), src.height()}, dst);
  return dst;
}

double mean_abs_diff(const Image420& a, const Image420& b) {
  double sum = 0;
  int64_t n = 0;
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int y = 0; y < a.plane_height(p); ++y)
      for (int x = 0; x < a.plane_width(p); ++x, ++n) sum += std::abs(a.row(p, y)[x] - b.row(p, y)[x]);
  return n ? sum / static_cast<double>(n) : 0.0;
}

int max_abs_diff(const Image420& a, const Image420& b) {
  int m = 0;
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int y = 0; y < a.plane_height(p); ++y)
      for (int x = 0; x < a.plane_width(p); ++x) m = std::max(m, std::abs(a.row(p, y)[x] - b.row(p, y)[x]));
  return m;
}

WriterSettings settings_for(const std::string& path, Size size) {
  WriterSettings s;
  s.path = path;
  s.size = size;
  s.frame_rate = {30000, 1001};
  s.time_base = {1001, 30000};
  s.crf = 2;
  return s;
}

// Writes kFrames pattern frames; returns them in `frames` when given.
void write_clip(const WriterSettings& s, std::vector<Image420>* frames = nullptr) {
  VideoWriter w;
  Status st = w.open(s);
  ASSERT_TRUE(st.is_ok()) << st.message();
  Image420 img;
  img.allocate(s.size.width, s.size.height);
  for (int f = 0; f < kFrames; ++f) {
    fill_pattern(img, f);
    st = w.write_video(img, f);
    ASSERT_TRUE(st.is_ok()) << st.message();
    if (frames) frames->push_back(clone(img));
  }
  st = w.close();
  ASSERT_TRUE(st.is_ok()) << st.message();
}

// Reads every frame (bounded, so a reader bug cannot hang the test).
Status read_all(const std::string& path, std::vector<Image420>* frames, std::vector<int64_t>* pts,
                VideoStreamInfo* info_out = nullptr,
                VideoReader::StreamProbe probe = VideoReader::StreamProbe::kWhenNeeded, bool* probed = nullptr) {
  VideoReader r;
  SR_RETURN_IF_ERROR(r.open(path, 1, probe));
  if (info_out) *info_out = r.info();
  if (probed) *probed = r.probed_streams();
  Image420 img;
  img.allocate(r.info().size.width, r.info().size.height);
  for (int i = 0; i < 10000; ++i) {
    int64_t t = 0;
    Status st = r.read_video(img, &t);
    if (st.is_eof()) return Status::ok();
    if (!st.is_ok()) return st;
    frames->push_back(clone(img));
    pts->push_back(t);
  }
  return internal_error("reader did not stop");
}

TEST(VideoIo, Y4mRoundTripIsBitExact) {
  const std::string path = test::scratch_dir() + "/clip.y4m";
  std::vector<Image420> written, read;
  std::vector<int64_t> pts;
  write_clip(settings_for(path, {96, 64}), &written);
  VideoStreamInfo info;
  Status st = read_all(path, &read, &pts, &info);
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_EQ(info.size, (Size{96, 64}));
  EXPECT_EQ(info.frame_rate, (Rational{30000, 1001}));
  EXPECT_FALSE(info.is_image);
  ASSERT_EQ(read.size(), written.size());
  for (size_t i = 0; i < read.size(); ++i) EXPECT_TRUE(read[i].same_pixels(written[i])) << "frame " << i;
  for (size_t i = 1; i < pts.size(); ++i) EXPECT_GT(pts[i], pts[i - 1]);
}

TEST(VideoIo, OddSizeY4mRoundTripIsBitExact) {
  const std::string path = test::scratch_dir() + "/odd.y4m";
  std::vector<Image420> written, read;
  std::vector<int64_t> pts;
  write_clip(settings_for(path, {97, 65}), &written);
  VideoStreamInfo info;
  Status st = read_all(path, &read, &pts, &info);
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_EQ(info.size, (Size{97, 65}));
  ASSERT_EQ(read.size(), written.size());
  for (size_t i = 0; i < read.size(); ++i) EXPECT_TRUE(read[i].same_pixels(written[i])) << "frame " << i;
}

class EncodedRoundTrip : public ::testing::TestWithParam<const char*> {};

TEST_P(EncodedRoundTrip, KeepsFramesRateAndPixels) {
  const std::string path = test::scratch_dir() + "/clip." + GetParam();
  std::vector<Image420> written, read;
  std::vector<int64_t> pts;
  write_clip(settings_for(path, {96, 64}), &written);
  VideoStreamInfo info;
  Status st = read_all(path, &read, &pts, &info);
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_EQ(info.size, (Size{96, 64}));
  EXPECT_EQ(info.frame_rate, (Rational{30000, 1001}));
  // NUT has no frame count; its duration is an estimate.
  if (std::string(GetParam()) == "nut") {
    EXPECT_NEAR(static_cast<double>(info.frame_count), kFrames, 1.0);
  } else {
    EXPECT_EQ(info.frame_count, kFrames);
  }
  EXPECT_FALSE(info.has_audio);
  ASSERT_EQ(read.size(), written.size());
  for (size_t i = 0; i < read.size(); ++i) EXPECT_LT(mean_abs_diff(read[i], written[i]), 3.0) << "frame " << i;
  for (size_t i = 1; i < pts.size(); ++i) EXPECT_GT(pts[i], pts[i - 1]);
}

INSTANTIATE_TEST_SUITE_P(Containers, EncodedRoundTrip, ::testing::Values("mkv", "mp4", "mov", "nut"));

// Matroska and MP4/MOV files are opened without libavformat's
// stream probe (its decoder would decode the first frames once more): the
// info the reader gives, the pixel format the parser reads from the first
// packet (native_420) included, and every frame and timestamp are those of
// a probed open. A format without such a header (NUT), a file with a
// second video stream, and one whose audio stream has no packet (nothing
// for probe_audio_alone to decode) are still probed. (Audio that plays:
// AudioOfAnUnprobedFileIsTheProbedOne.)
TEST(VideoIo, HeaderDescribedStreamsAreNotProbedAndReadTheSame) {
  struct Case {
    const char* name;
    StereoLayout layout;
    bool audio;
    bool expect_probe;
    bool two_videos = false;  // the clip's video twice (ffmpeg -map 0 -map 0)
  };
  const Case cases[] = {{"sbs.mkv", StereoLayout::kSbs, false, false},  {"mono.mkv", StereoLayout::kMono, false, false},
                        {"tab.mp4", StereoLayout::kTab, false, false},   {"mono.mov", StereoLayout::kMono, false, false},
                        {"sbs.nut", StereoLayout::kSbs, false, true},    {"silent.mkv", StereoLayout::kSbs, true, true},
                        {"twice.mkv", StereoLayout::kSbs, false, true, true}};
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string path = test::scratch_dir() + "/probe_" + c.name;
    WriterSettings ws = settings_for(c.two_videos ? path + ".one.mkv" : path, {96, 64});
    ws.layout = c.layout;
    if (c.audio) {
      ws.audio_encode_sample_rate = 48000;
      ws.audio_encode_channels = 2;
    }
    write_clip(ws);
    if (c.two_videos) {
      const test::CommandResult r =
          test::run("ffmpeg -v error -y -i " + ws.path + " -map 0 -map 0 -c copy " + path);
      ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
    }
    std::vector<Image420> frames[2];
    std::vector<int64_t> pts[2];
    VideoStreamInfo info[2];
    bool probed[2] = {false, false};
    const VideoReader::StreamProbe policy[2] = {VideoReader::StreamProbe::kWhenNeeded,
                                                VideoReader::StreamProbe::kAlways};
    for (int i = 0; i < 2; ++i) {
      Status st = read_all(path, &frames[i], &pts[i], &info[i], policy[i], &probed[i]);
      ASSERT_TRUE(st.is_ok()) << st.message();
    }
    EXPECT_EQ(probed[0], c.expect_probe);
    EXPECT_TRUE(probed[1]);
    EXPECT_EQ(info[0].size, info[1].size);
    EXPECT_EQ(info[0].frame_rate, info[1].frame_rate);
    EXPECT_EQ(info[0].time_base, info[1].time_base);
    EXPECT_EQ(info[0].frame_count, info[1].frame_count);
    EXPECT_EQ(info[0].signalled_layout, info[1].signalled_layout);
    EXPECT_EQ(info[0].has_audio, c.audio);
    EXPECT_EQ(info[1].has_audio, c.audio);
    EXPECT_EQ(info[0].is_image, info[1].is_image);
    EXPECT_TRUE(info[0].native_420);  // read from the first packet when not probed
    EXPECT_TRUE(info[1].native_420);
    EXPECT_EQ(pts[0], pts[1]);
    ASSERT_EQ(frames[0].size(), static_cast<size_t>(kFrames));
    ASSERT_EQ(frames[1].size(), static_cast<size_t>(kFrames));
    for (int f = 0; f < kFrames; ++f) EXPECT_TRUE(frames[0][f].same_pixels(frames[1][f])) << "frame " << f;
  }
}

struct StereoCase {
  const char* ext;
  StereoLayout layout;
};

class StereoSignalling : public ::testing::TestWithParam<StereoCase> {};

TEST_P(StereoSignalling, LayoutRoundTrips) {
  const StereoCase c = GetParam();
  const std::string path = test::scratch_dir() + "/stereo." + c.ext;
  WriterSettings s = settings_for(path, {96, 64});
  s.layout = c.layout;
  write_clip(s);
  VideoReader r;
  Status st = r.open(path);
  ASSERT_TRUE(st.is_ok()) << st.message();
  ASSERT_TRUE(r.info().signalled_layout.has_value());
  EXPECT_EQ(*r.info().signalled_layout, c.layout);
  // libav's own stereo3d signalling, as other players see it (movenc writes
  // st3d for MP4 only, NUT has none: MOV and NUT carry just our tag).
  if (std::string(c.ext) == "mov" || std::string(c.ext) == "nut") return;
  const std::string probe = test::ffprobe_json(path);
  EXPECT_NE(probe.find("Stereo 3D"), std::string::npos) << probe;
  EXPECT_NE(probe.find(is_side_by_side(c.layout) ? "side by side" : "top and bottom"), std::string::npos) << probe;
}

INSTANTIATE_TEST_SUITE_P(Layouts, StereoSignalling,
                         ::testing::Values(StereoCase{"mkv", StereoLayout::kSbs},
                                           StereoCase{"mkv", StereoLayout::kTabHalf},
                                           StereoCase{"mp4", StereoLayout::kSbs},
                                           StereoCase{"mp4", StereoLayout::kTabHalf},
                                           StereoCase{"mov", StereoLayout::kSbsHalf},
                                           StereoCase{"nut", StereoLayout::kTab}));

TEST(VideoIo, MonoClipSignalsMono) {
  const std::string path = test::scratch_dir() + "/mono.mkv";
  write_clip(settings_for(path, {96, 64}));
  VideoReader r;
  ASSERT_TRUE(r.open(path).is_ok());
  ASSERT_TRUE(r.info().signalled_layout.has_value());
  EXPECT_EQ(*r.info().signalled_layout, StereoLayout::kMono);
}

// Without our tag only stereo3d speaks: 16:9 packed frames are taken as half.
TEST(VideoIo, SideDataAloneUsesTheAspectHeuristic) {
  const std::string dir = test::scratch_dir();
  struct Case {
    Size size;
    StereoLayout written, expected;
  };
  for (const Case& c : {Case{{128, 72}, StereoLayout::kSbs, StereoLayout::kSbsHalf},
                        Case{{96, 64}, StereoLayout::kSbsHalf, StereoLayout::kSbs},
                        Case{{128, 72}, StereoLayout::kTab, StereoLayout::kTabHalf}}) {
    WriterSettings s = settings_for(dir + "/tagged.mkv", c.size);
    s.layout = c.written;
    write_clip(s);
    const std::string untagged = dir + "/untagged.mkv";
    const test::CommandResult cmd = test::run("ffmpeg -v error -y -i " + s.path +
                                              " -map_metadata -1 -map_metadata:s:v -1 -c copy " + untagged);
    ASSERT_EQ(cmd.exit_code, 0) << cmd.stderr_text;
    VideoReader r;
    Status st = r.open(untagged);
    ASSERT_TRUE(st.is_ok()) << st.message();
    ASSERT_TRUE(r.info().signalled_layout.has_value());
    EXPECT_EQ(*r.info().signalled_layout, c.expected) << stereo_layout_name(c.written) << " at " << c.size.width;
  }
}

bool has_audio_stream(const std::string& path) {
  return test::ffprobe_json(path).find("\"codec_type\": \"audio\"") != std::string::npos;
}

void write_tone(VideoWriter& w, int64_t from, int count, int channels) {
  std::vector<float> buf(static_cast<size_t>(count) * channels);
  for (int i = 0; i < count; ++i)
    for (int c = 0; c < channels; ++c)
      buf[static_cast<size_t>(i) * channels + c] =
          0.3f * static_cast<float>(std::sin(2.0 * std::numbers::pi * 440.0 * static_cast<double>(from + i) / 48000.0));
  Status st = w.write_audio_samples(buf.data(), count);
  ASSERT_TRUE(st.is_ok()) << st.message();
}

// kFrames pattern frames with a 48 kHz stereo tone of the same length (AAC).
void write_tone_clip(const std::string& path) {
  WriterSettings s = settings_for(path, {96, 64});
  s.audio_encode_sample_rate = 48000;
  s.audio_encode_channels = 2;
  VideoWriter w;
  ASSERT_TRUE(w.open(s).is_ok());
  Image420 img;
  img.allocate(96, 64);
  int64_t samples = 0;
  for (int f = 0; f < kFrames; ++f) {
    fill_pattern(img, f);
    ASSERT_TRUE(w.write_video(img, f).is_ok());
    const int64_t until = (f + 1) * 48000LL * 1001 / 30000;
    write_tone(w, samples, static_cast<int>(until - samples), 2);
    samples = until;
  }
  Status st = w.close();
  ASSERT_TRUE(st.is_ok()) << st.message();
}

TEST(VideoIo, AudioEncodeThenStreamCopy) {
  const std::string dir = test::scratch_dir();
  const std::string first = dir + "/tone.mkv", second = dir + "/copy.mp4";
  write_tone_clip(first);
  if (HasFatalFailure()) return;
  EXPECT_TRUE(has_audio_stream(first));

  VideoReader r;
  ASSERT_TRUE(r.open(first).is_ok());
  EXPECT_TRUE(r.info().has_audio);
  ASSERT_NE(r.audio_parameters(), nullptr);
  WriterSettings s = settings_for(second, r.info().size);
  s.audio_copy = r.audio_parameters();
  s.audio_copy_time_base = r.audio_time_base();
  VideoWriter w;
  Status st = w.open(s);
  ASSERT_TRUE(st.is_ok()) << st.message();
  AVPacket* pkt = av_packet_alloc();
  int copied = 0;
  auto move_audio = [&] {
    while (r.next_audio_packet(pkt).is_ok()) {
      Status ws = w.write_audio_packet(pkt);
      ASSERT_TRUE(ws.is_ok()) << ws.message();
      ++copied;
    }
  };
  Image420 img;
  img.allocate(r.info().size.width, r.info().size.height);
  int frames = 0;
  int64_t pts = 0;
  while ((st = r.read_video(img, &pts)).is_ok()) {
    ASSERT_TRUE(w.write_video(img, frames).is_ok());
    ++frames;
    move_audio();
  }
  ASSERT_TRUE(st.is_eof()) << st.message();
  for (int i = 0; i < 100; ++i) {
    st = r.drain_audio();
    move_audio();
    if (!st.is_again()) break;
  }
  ASSERT_TRUE(st.is_ok()) << st.message();
  av_packet_free(&pkt);
  EXPECT_EQ(frames, kFrames);
  EXPECT_GT(copied, 10);  // ~19 AAC frames of 1024 samples
  EXPECT_EQ(r.dropped_audio_packets(), 0);
  st = w.close();
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_TRUE(has_audio_stream(second));
  VideoReader r2;
  ASSERT_TRUE(r2.open(second).is_ok());
  EXPECT_TRUE(r2.info().has_audio);
  EXPECT_EQ(r2.info().frame_count, kFrames);
}

// The audio of a file opened without the stream probe (its parameters from
// probe_audio_alone) is copied as the probe's: the same codec parameters
// (the frame size, from which every packet's duration comes, the sample
// format, profile and layout the probe's decoder sets) and the same packets,
// timestamps and durations, in Matroska and MP4.
TEST(VideoIo, AudioOfAnUnprobedFileIsTheProbedOne) {
  for (const char* ext : {"mkv", "mp4"}) {
    SCOPED_TRACE(ext);
    const std::string path = test::scratch_dir() + "/unprobed_audio." + ext;
    write_tone_clip(path);
    if (HasFatalFailure()) return;
    struct Copied {
      int64_t pts, dts, duration;
      std::vector<uint8_t> data;
      bool operator==(const Copied&) const = default;
    };
    std::vector<Copied> packets[2];
    VideoReader readers[2];
    const VideoReader::StreamProbe policy[2] = {VideoReader::StreamProbe::kWhenNeeded,
                                                VideoReader::StreamProbe::kAlways};
    AVPacket* pkt = av_packet_alloc();
    for (int i = 0; i < 2; ++i) {
      VideoReader& r = readers[i];
      ASSERT_TRUE(r.open(path, 1, policy[i]).is_ok());
      auto take = [&] {
        while (r.next_audio_packet(pkt).is_ok())
          packets[i].push_back({pkt->pts, pkt->dts, pkt->duration, std::vector<uint8_t>(pkt->data, pkt->data + pkt->size)});
      };
      Image420 img;
      img.allocate(r.info().size.width, r.info().size.height);
      int64_t pts = 0;
      Status st;
      for (int f = 0; f < 1000 && (st = r.read_video(img, &pts)).is_ok(); ++f) take();
      ASSERT_TRUE(st.is_eof()) << st.message();
      for (int k = 0; k < 100 && (st = r.drain_audio()).is_again(); ++k) take();
      ASSERT_TRUE(st.is_ok()) << st.message();
      take();
    }
    av_packet_free(&pkt);
    EXPECT_FALSE(readers[0].probed_streams());
    EXPECT_TRUE(readers[1].probed_streams());
    const AVCodecParameters* a = readers[0].audio_parameters();
    const AVCodecParameters* b = readers[1].audio_parameters();
    ASSERT_NE(a, nullptr);
    ASSERT_NE(b, nullptr);
    EXPECT_EQ(a->codec_id, b->codec_id);
    EXPECT_EQ(a->format, b->format);
    EXPECT_EQ(a->frame_size, b->frame_size);
    EXPECT_EQ(b->frame_size, 1024);  // AAC
    EXPECT_EQ(a->profile, b->profile);
    EXPECT_EQ(a->sample_rate, b->sample_rate);
    EXPECT_EQ(a->bit_rate, b->bit_rate);
    EXPECT_EQ(a->bits_per_coded_sample, b->bits_per_coded_sample);
    EXPECT_EQ(av_channel_layout_compare(&a->ch_layout, &b->ch_layout), 0);
    EXPECT_EQ(a->initial_padding, b->initial_padding);
    ASSERT_EQ(a->extradata_size, b->extradata_size);
    EXPECT_EQ(std::memcmp(a->extradata, b->extradata, a->extradata_size), 0);
    EXPECT_EQ(readers[0].audio_time_base(), readers[1].audio_time_base());
    EXPECT_GT(packets[1].size(), 10u);
    EXPECT_GT(packets[1].back().duration, 0);
    EXPECT_TRUE(packets[0] == packets[1]) << packets[0].size() << " packets against " << packets[1].size();
  }
}

// More than 512 audio packets: drain_audio() stops at a full ring (kAgain)
// instead of dropping; read_video() without draining drops the oldest.
TEST(VideoIo, AudioRingIsBounded) {
  const std::string path = test::scratch_dir() + "/long.mkv";
  {
    WriterSettings s = settings_for(path, {96, 64});
    s.frame_rate = {1, 1};
    s.time_base = {1, 1};
    s.audio_encode_sample_rate = 48000;
    VideoWriter w;
    ASSERT_TRUE(w.open(s).is_ok());
    Image420 img;
    img.allocate(96, 64);
    for (int f = 0; f < kFrames; ++f) {
      fill_pattern(img, f);
      ASSERT_TRUE(w.write_video(img, f).is_ok());
      write_tone(w, f * 48000LL, 48000, 2);
    }
    ASSERT_TRUE(w.close().is_ok());
  }
  AVPacket* pkt = av_packet_alloc();
  int64_t total = 0;
  {
    VideoReader r;
    ASSERT_TRUE(r.open(path).is_ok());
    Status st = r.drain_audio();
    EXPECT_TRUE(st.is_again()) << st.message();
    int queued = 0;
    while (r.next_audio_packet(pkt).is_ok()) ++queued;
    EXPECT_EQ(queued, 512);
    total = queued;
    st = r.drain_audio();
    EXPECT_TRUE(st.is_ok()) << st.message();
    while (r.next_audio_packet(pkt).is_ok()) ++total;
    EXPECT_EQ(r.dropped_audio_packets(), 0);
    EXPECT_GT(total, 560);  // 12 s at 48 kHz in 1024-sample frames
  }
  {
    VideoReader r;
    ASSERT_TRUE(r.open(path).is_ok());
    Image420 img;
    img.allocate(96, 64);
    int64_t pts = 0;
    int frames = 0;
    Status st;
    while ((st = r.read_video(img, &pts)).is_ok()) ++frames;
    EXPECT_TRUE(st.is_eof()) << st.message();
    EXPECT_EQ(frames, kFrames);
    ASSERT_TRUE(r.drain_audio().is_ok());
    int queued = 0;
    while (r.next_audio_packet(pkt).is_ok()) ++queued;
    EXPECT_EQ(queued, 512);
    EXPECT_EQ(r.dropped_audio_packets(), total - 512);
  }
  av_packet_free(&pkt);
}

TEST(VideoIo, UnwritablePathFailsAtOpen) {
  VideoWriter w;
  Status st = w.open(settings_for("/proc/nonexistent/x.mkv", {96, 64}));
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_NE(st.message().find("cannot write '/proc/nonexistent/x.mkv'"), std::string::npos) << st.message();

  if (geteuid() != 0) {  // root ignores directory permissions
    const std::string dir = test::scratch_dir() + "/locked";
    fs::create_directories(dir);
    chmod(dir.c_str(), 0500);
    st = w.open(settings_for(dir + "/x.mp4", {96, 64}));
    EXPECT_EQ(st.code(), StatusCode::kIoError);
    EXPECT_NE(st.message().find("Permission denied"), std::string::npos) << st.message();
    st = w.open(settings_for(dir + "/x.png", {96, 64}));
    EXPECT_EQ(st.code(), StatusCode::kIoError) << st.message();
    chmod(dir.c_str(), 0700);
  }
}

TEST(VideoIo, UnknownExtensionFails) {
  VideoWriter w;
  Status st = w.open(settings_for(test::scratch_dir() + "/x.avi", {96, 64}));
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("cannot tell the container"), std::string::npos) << st.message();
}

// x264 (and the mpeg4 fallback for .mp4) need even sizes.
TEST(VideoIo, OddSizeWithX264Fails) {
  VideoWriter w;
  const std::string path = test::scratch_dir() + "/x.mp4";
  Status st = w.open(settings_for(path, {97, 65}));
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << st.message();
  EXPECT_FALSE(test::file_exists(path + ".partial"));
}

// Two MPEG-2 TS of blue, 5 frames each, joined: 64x48 then 96x64.
std::string make_size_change_clip() {
  const std::string dir = test::scratch_dir();
  for (const char* size : {"64x48", "96x64"}) {
    const test::CommandResult cmd = test::run("ffmpeg -v error -y -f lavfi -i color=c=blue:size=" + std::string(size) +
                                              ":rate=25 -frames:v 5 -c:v mpeg2video -q:v 2 " + dir + "/" + size + ".ts");
    EXPECT_EQ(cmd.exit_code, 0) << cmd.stderr_text;
  }
  const std::string path = dir + "/both.ts";
  std::ofstream(path, std::ios::binary) << test::read_file(dir + "/64x48.ts") << test::read_file(dir + "/96x64.ts");
  return path;
}

// Every pool is sized from the first frame: a later frame of another size is
// fitted into that size with its shape kept and black bars.
TEST(VideoIo, FrameSizeChangeIsFittedIntoTheFirstSize) {
  const std::string path = make_size_change_clip();
  VideoReader r;
  ASSERT_TRUE(r.open(path).is_ok());
  ASSERT_EQ(r.info().size, (Size{64, 48}));
  Image420 img;
  img.allocate(64, 48);
  int64_t pts = 0;
  Status st;
  int frames = 0, first_size = 0;
  while ((st = r.read_video(img, &pts)).is_ok()) {
    ++frames;
    // Blue is Y 41 in limited-range BT.601; the bars are black, Y 16.
    EXPECT_NEAR(img.row(0, 24)[32], 41, 3) << "frame " << frames;
    if (r.refitted_frames() == frames - first_size) {
      // 96x64 is 3:2, wider than 4:3: 64x42 at row 2, bars above and below.
      EXPECT_EQ(img.row(0, 0)[32], 16) << "frame " << frames;
      EXPECT_EQ(img.row(0, 47)[32], 16) << "frame " << frames;
      EXPECT_NEAR(img.row(0, 3)[32], 41, 3) << "frame " << frames;
    } else {
      ++first_size;
      EXPECT_NEAR(img.row(0, 0)[32], 41, 3) << "frame " << frames;
    }
  }
  EXPECT_TRUE(st.is_eof()) << st.message();
  // MPEG-2 in TS may lose the frame at the join; the second clip is whole.
  EXPECT_GE(first_size, 4);
  EXPECT_EQ(r.refitted_frames(), 5);
  EXPECT_EQ(frames, first_size + 5);
}

// Asked to, the reader reports the size change instead (kReconfigure) and
// holds the frame: accepted, it comes next at its own size; refused, it and
// the rest are fitted as above.
TEST(VideoIo, FrameSizeChangeIsReportedWhenAsked) {
  const std::string path = make_size_change_clip();
  for (const bool accept : {true, false}) {
    VideoReader r;
    ASSERT_TRUE(r.open(path).is_ok());
    r.report_size_changes(true);
    Image420 img;
    img.allocate(64, 48);
    int64_t pts = 0, last_pts = -1;
    Status st;
    int first = 0, second = 0, reports = 0;
    for (;;) {
      st = r.read_video(img, &pts);
      if (st.code() == StatusCode::kReconfigure) {
        ++reports;
        ASSERT_EQ(r.pending_size(), (Size{96, 64}));
        // Not resolved yet: it says so again, and hands out nothing.
        ASSERT_EQ(r.read_video(img, &pts).code(), StatusCode::kReconfigure);
        if (accept) {
          r.accept_new_size();
          EXPECT_EQ(r.info().size, (Size{96, 64}));
          img.allocate(96, 64);
        } else {
          r.fit_new_size();
          EXPECT_EQ(r.info().size, (Size{64, 48}));
        }
        continue;
      }
      if (!st.is_ok()) break;
      EXPECT_GT(pts, last_pts);
      last_pts = pts;
      EXPECT_NEAR(img.row(0, img.height() / 2)[img.width() / 2], 41, 3);
      if (reports == 0) {
        ++first;
      } else {
        ++second;
        // Refused: bars above and below (3:2 into 4:3); accepted: none.
        EXPECT_NEAR(img.row(0, 0)[32], accept ? 41 : 16, accept ? 3 : 0) << "accept " << accept;
      }
    }
    EXPECT_TRUE(st.is_eof()) << st.message();
    EXPECT_EQ(reports, 1);
    EXPECT_GE(first, 4);
    EXPECT_EQ(second, 5);
    EXPECT_EQ(r.refitted_frames(), accept ? 0 : 5);
  }
}

// A stream whose pixel format changes (H.264 Annex B, 4:2:0 then 4:4:4, a
// new SPS mid-stream): every frame is converted on its own to 4:2:0.
TEST(VideoIo, PixelFormatChangeIsConvertedFrameByFrame) {
  const std::string dir = test::scratch_dir();
  for (const char* format : {"yuv420p", "yuv444p"}) {
    const test::CommandResult cmd =
        test::run("ffmpeg -v error -y -f lavfi -i color=c=red:size=64x48:rate=25 -frames:v 5 -pix_fmt " +
                  std::string(format) + " -c:v libx264 -qp 0 -f h264 " + dir + "/" + format + ".h264");
    ASSERT_EQ(cmd.exit_code, 0) << cmd.stderr_text;
  }
  const std::string path = dir + "/both.h264";
  std::ofstream(path, std::ios::binary) << test::read_file(dir + "/yuv420p.h264")
                                        << test::read_file(dir + "/yuv444p.h264");
  // The fixture really changes format mid-stream.
  const test::CommandResult formats =
      test::run("ffprobe -v error -show_entries frame=pix_fmt -of csv=p=0 " + path + " | sort | uniq -c");
  EXPECT_NE(formats.stdout_text.find("4 yuv444p"), std::string::npos) << formats.stdout_text;
  EXPECT_NE(formats.stdout_text.find("4 yuv420p"), std::string::npos) << formats.stdout_text;
  VideoReader r;
  ASSERT_TRUE(r.open(path).is_ok());
  Image420 img;
  img.allocate(64, 48);
  int64_t pts = 0;
  Status st;
  int frames = 0;
  while ((st = r.read_video(img, &pts)).is_ok()) {
    ++frames;
    // Red in limited-range BT.601: Y 81, Cb 90, Cr 240, in both halves.
    EXPECT_NEAR(img.row(0, 24)[32], 81, 3) << "frame " << frames;
    EXPECT_NEAR(img.row(1, 12)[16], 90, 3) << "frame " << frames;
    EXPECT_NEAR(img.row(2, 12)[16], 240, 3) << "frame " << frames;
  }
  EXPECT_TRUE(st.is_eof()) << st.message();
  EXPECT_GE(frames, 9);  // the decoder may drop the frame at the join
  EXPECT_EQ(r.refitted_frames(), 0);
}

TEST(VideoIo, PartialFileUntilClose) {
  const std::string dir = test::scratch_dir();
  const std::string path = dir + "/out.mkv";
  Image420 img;
  img.allocate(96, 64);
  {
    VideoWriter w;
    ASSERT_TRUE(w.open(settings_for(path, {96, 64})).is_ok());
    EXPECT_EQ(w.temporary_path(), path + ".partial");
    for (int f = 0; f < 3; ++f) {
      fill_pattern(img, f);
      ASSERT_TRUE(w.write_video(img, f).is_ok());
    }
    EXPECT_TRUE(test::file_exists(path + ".partial"));
    EXPECT_FALSE(test::file_exists(path));
    ASSERT_TRUE(w.close().is_ok());
    EXPECT_FALSE(test::file_exists(path + ".partial"));
    EXPECT_TRUE(test::file_exists(path));
  }
  const std::string aborted = dir + "/aborted.mp4";
  {
    VideoWriter w;
    ASSERT_TRUE(w.open(settings_for(aborted, {96, 64})).is_ok());
    ASSERT_TRUE(w.write_video(img, 0).is_ok());
    w.abort();
    EXPECT_FALSE(test::file_exists(aborted + ".partial"));
    EXPECT_FALSE(test::file_exists(aborted));
  }
  const std::string dropped = dir + "/dropped.y4m";
  {
    VideoWriter w;
    ASSERT_TRUE(w.open(settings_for(dropped, {96, 64})).is_ok());
    ASSERT_TRUE(w.write_video(img, 0).is_ok());
    EXPECT_TRUE(test::file_exists(dropped + ".partial"));
  }  // destroyed unclosed
  EXPECT_FALSE(test::file_exists(dropped + ".partial"));
  EXPECT_FALSE(test::file_exists(dropped));
}

TEST(VideoIo, MissingInputIsIoError) {
  const std::string path = test::scratch_dir() + "/missing.mp4";
  VideoReader r;
  Status st = r.open(path);
  EXPECT_EQ(st.code(), StatusCode::kIoError);
  EXPECT_NE(st.message().find(path), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("No such file or directory"), std::string::npos) << st.message();
}

TEST(VideoIo, TextFileIsAnError) {
  const std::string path = test::scratch_dir() + "/notes.mp4";
  std::ofstream(path) << "This is not a video, just some text.\nLine two.\n";
  VideoReader r;
  Status st = r.open(path);
  EXPECT_FALSE(st.is_ok());
  EXPECT_NE(st.message().find(path), std::string::npos) << st.message();
}

TEST(VideoIo, TruncatedFilesEndWithoutHanging) {
  const std::string dir = test::scratch_dir();
  for (const char* ext : {"mp4", "mkv"}) {
    const std::string full = dir + "/full." + ext, cut = dir + "/cut." + ext;
    write_clip(settings_for(full, {96, 64}));
    const std::string bytes = test::read_file(full);
    ASSERT_GT(bytes.size(), 3072u);
    std::ofstream(cut, std::ios::binary).write(bytes.data(), 3072);
    VideoReader r;
    Status st = r.open(cut);
    if (!st.is_ok()) {
      EXPECT_NE(st.message().find(cut), std::string::npos) << st.message();
      continue;
    }
    Image420 img;
    img.allocate(r.info().size.width, r.info().size.height);
    int frames = 0;
    int64_t pts = 0;
    while ((st = r.read_video(img, &pts)).is_ok()) ASSERT_LE(++frames, kFrames);
    if (!st.is_eof()) {
      EXPECT_NE(st.message().find(cut), std::string::npos) << st.message();
    }
    EXPECT_TRUE(r.read_video(img, &pts).code() == st.code());  // stays ended
  }
}

TEST(VideoIo, PngIsAOneFrameClip) {
  const std::string path = test::scratch_dir() + "/still.png";
  Image420 src;
  src.allocate(96, 64);
  fill_smooth(src);
  {
    VideoWriter w;
    ASSERT_TRUE(w.open(settings_for(path, {96, 64})).is_ok());
    ASSERT_TRUE(w.write_video(src, 0).is_ok());
    Status st = w.close();
    ASSERT_TRUE(st.is_ok()) << st.message();
  }
  ASSERT_TRUE(test::file_exists(path));
  EXPECT_FALSE(test::file_exists(path + ".partial"));
  VideoReader r;
  Status st = r.open(path);
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_TRUE(r.info().is_image);
  EXPECT_EQ(r.info().frame_count, 1);
  EXPECT_EQ(r.info().size, (Size{96, 64}));
  Image420 img;
  img.allocate(96, 64);
  int64_t pts = -1;
  st = r.read_video(img, &pts);
  ASSERT_TRUE(st.is_ok()) << st.message();
  EXPECT_LE(max_abs_diff(img, src), 3);
  EXPECT_TRUE(r.read_video(img, &pts).is_eof());
}

}  // namespace
}  // namespace sr
