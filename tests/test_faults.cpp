// The fault table of docs/FAULTS.md, end to end through the stereoretarget
// program: every row runs the real binary and checks what the table
// promises (exit status, the one error or warning line, and that any output
// left behind is valid and holds what the message says).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <cctype>

#include "tests/test_support.h"

namespace sr {
namespace {

using nlohmann::json;
using test::bin;
using test::run;

constexpr double kFps = 30;

test::CommandResult retarget(const std::string& env, const std::string& args) {
  return run(env + " " + bin("stereoretarget") + " --quiet " + args);
}

json read_json(const std::string& path) { return json::parse(test::read_file(path)); }

// DIR/ab.h264: the samples of `sample_a` (DIR/a.mkv) then `sample_b`
// (DIR/b.mkv), as H.264 whose frame-packing SEI (x264 sends it with each
// keyframe; libav gives it as stereo3d frame side data) says `packing_a`,
// then `packing_b` (3: side by side, 4: top and bottom); -bf 0: no
// reordering across the join. Also DIR/a.h264, b.h264.
test::CommandResult join_with_packing_switch(const std::string& dir, const std::string& sample_a, int packing_a,
                                             const std::string& sample_b, int packing_b) {
  test::make_sample(dir, sample_a, "a.mkv");
  test::make_sample(dir, sample_b, "b.mkv");
  return run("cd " + dir + " && ffmpeg -v error -y -i a.mkv -c:v libx264 -bf 0 -crf 10 -x264-params frame-packing=" +
             std::to_string(packing_a) + " a.h264 && ffmpeg -v error -y -i b.mkv -c:v libx264 -bf 0 -crf 10 " +
             "-x264-params frame-packing=" + std::to_string(packing_b) + " b.h264 && cat a.h264 b.h264 > ab.h264");
}

// The linear method (frame by frame) on DIR/CLIP with `extra` options,
// --out-layout sbs (one packing for all: by default the output keeps the
// packing of the first layout): the hash column of every output eye line
// of its --record file. Its stats go to DIR/CLIP.json, its stderr to *err.
std::vector<std::string> linear_hashes(const std::string& dir, const std::string& clip, const std::string& extra,
                                       std::string* err) {
  const std::string rec = dir + "/" + clip + ".txt";
  const auto r = retarget("", "-i " + dir + "/" + clip + " --aspect 4:3 --method linear --out-layout sbs -o " + dir +
                                  "/" + clip + ".mkv --record " + rec + " --stats-json " + dir + "/" + clip + ".json" +
                                  extra);
  EXPECT_EQ(r.exit_code, 0) << r.stderr_text;
  if (err) *err = r.stderr_text;
  std::vector<std::string> out;
  std::istringstream lines(test::read_file(rec));
  for (std::string line; std::getline(lines, line);)
    if (!line.empty() && line[0] != '#') out.push_back(line.substr(line.rfind(',') + 2));
  return out;
}

// The K of "... holds its first K frames" (-1 if absent).
// (No std::regex: GCC 12 under the sanitizers warns inside <regex>.)
int64_t frames_claimed(const std::string& stderr_text) {
  const std::string key = "holds its first ";
  const std::size_t at = stderr_text.find(key);
  if (at == std::string::npos) return -1;
  std::size_t end = at + key.size();
  while (end < stderr_text.size() && std::isdigit(static_cast<unsigned char>(stderr_text[end]))) ++end;
  if (end == at + key.size() || stderr_text.compare(end, 7, " frames") != 0) return -1;
  return std::stoll(stderr_text.substr(at + key.size(), end - at - key.size()));
}

// One stderr line, starting with the program's prefix.
void expect_one_error_line(const std::string& stderr_text, const std::string& needle) {
  EXPECT_EQ(std::count(stderr_text.begin(), stderr_text.end(), '\n'), 1) << stderr_text;
  EXPECT_EQ(stderr_text.rfind("stereoretarget: error: ", 0), 0u) << stderr_text;
  EXPECT_NE(stderr_text.find(needle), std::string::npos) << stderr_text;
}

// A file finalised after an interruption: it decodes, holds `frames`
// video frames, and its audio ends with its video (within one video frame
// and one audio packet of 1024 samples at 48 kHz).
void expect_valid_truncated_file(const std::string& path, int64_t frames) {
  EXPECT_TRUE(test::file_exists(path));
  EXPECT_FALSE(test::file_exists(path + ".partial"));
  EXPECT_EQ(test::probe_video_frames(path), frames);
  const double audio_end = test::probe_audio_seconds(path);
  EXPECT_NEAR(audio_end, frames / kFps, 1 / kFps + 1024 / 48000.0) << path;
  // The whole file decodes without an error.
  const auto decode = run("ffmpeg -v error -xerror -i '" + path + "' -f null - 2>&1");
  EXPECT_EQ(decode.exit_code, 0) << decode.stdout_text;
  EXPECT_EQ(decode.stdout_text, "");
}

struct SignalCase {
  const char* method;
  const char* signal;  // sigint / sigterm
  int exit_code;
};

class SignalAtFrame : public ::testing::TestWithParam<SignalCase> {};

// SIGINT / SIGTERM raised for real after output frame 40: the run stops
// reading, drains the frames it holds (a warp holds up to its latency),
// writes the trailer, and says how many frames the file holds.
TEST_P(SignalAtFrame, LeavesAValidFileOfWhatWasWritten) {
  const SignalCase c = GetParam();
  const std::string dir = test::scratch_dir();
  const std::string in = test::make_sample(dir, "--size 320x180 --frames 150 --fps 30 --layout sbs --audio --pan 1");
  const std::string out = dir + "/out.mkv";
  const auto r = retarget(std::string("STEREORETARGET_FAULTS=") + c.signal + "@40",
                          "-i " + in + " --aspect 4:3 --method " + c.method + " -o " + out +
                              // The warp runs decode on its own thread (tools/test-tsan.sh runs these);
                              // linear on one thread holds nothing.
                              (std::string(c.method) == "floating" ? " --threads 2" : " --threads 1"));
  EXPECT_EQ(r.exit_code, c.exit_code) << r.stderr_text;
  expect_one_error_line(r.stderr_text, std::string("interrupted by ") + (c.exit_code == 130 ? "SIGINT" : "SIGTERM"));
  const int64_t frames = frames_claimed(r.stderr_text);
  if (std::string(c.method) == "linear") {
    EXPECT_EQ(frames, 41);  // nothing is held: exactly the frames out so far
  } else {
    EXPECT_GE(frames, 41);
    // What it holds: up to the latency, W + S = 38 with the analysis thread
    // of --threads 2 (W - 1 = 29 without).
    EXPECT_LE(frames, 41 + 38);
  }
  expect_valid_truncated_file(out, frames);
}

INSTANTIATE_TEST_SUITE_P(Faults, SignalAtFrame,
                         ::testing::Values(SignalCase{"linear", "sigint", 130}, SignalCase{"linear", "sigterm", 143},
                                           SignalCase{"floating", "sigint", 130},
                                           SignalCase{"floating", "sigterm", 143}),
                         [](const ::testing::TestParamInfo<SignalCase>& info) {
                           return std::string(info.param.method) + "_" + info.param.signal;
                         });

// A signal from outside, at moments drawn from a fixed seed: whenever it
// lands, the run ends with 130 and a valid file of what it says, or (if it
// lands before the output is open) with 130 and no file at all.
TEST(Faults, SignalsAtRandomMomentsLeaveValidFiles) {
  const std::string dir = test::scratch_dir();
  const std::string in = test::make_sample(dir, "--size 320x180 --frames 300 --fps 30 --layout sbs --audio --pan 1");
  std::mt19937 rng(20261213);
  std::uniform_real_distribution<double> delay(0.05, 1.5);
  for (int i = 0; i < 4; ++i) {
    const std::string out = dir + "/out" + std::to_string(i) + ".mkv";
    char seconds[32];
    std::snprintf(seconds, sizeof(seconds), "%.3f", delay(rng));
    SCOPED_TRACE(seconds);
    const auto r = run("timeout --preserve-status -s INT " + std::string(seconds) + " " + bin("stereoretarget") +
                       " --quiet -i " + in + " --aspect 4:3 --method floating --threads 2 -o " + out);
    if (r.exit_code == 0) {  // finished first: a complete file
      EXPECT_EQ(test::probe_video_frames(out), 300);
      continue;
    }
    EXPECT_EQ(r.exit_code, 130) << r.stderr_text;
    EXPECT_FALSE(test::file_exists(out + ".partial"));
    if (r.stderr_text.empty()) {
      // It landed before main() installed the handler: killed, nothing opened.
      EXPECT_FALSE(test::file_exists(out));
      continue;
    }
    EXPECT_NE(r.stderr_text.find("interrupted by SIGINT"), std::string::npos) << r.stderr_text;
    const int64_t frames = frames_claimed(r.stderr_text);
    if (frames < 0) {
      EXPECT_NE(r.stderr_text.find("no frame was written"), std::string::npos) << r.stderr_text;
      EXPECT_FALSE(test::file_exists(out));
    } else {
      expect_valid_truncated_file(out, frames);
    }
  }
}

// One interrupt delivered twice (the terminal or timeout(1) signals the
// process and its group) is still one clean stop, not a kill.
TEST(Faults, SignalDeliveredTwiceIsStillACleanStop) {
  const std::string dir = test::scratch_dir();
  const std::string in = test::make_sample(dir, "--size 320x180 --frames 300 --fps 30 --layout sbs --audio --pan 1");
  const std::string out = dir + "/out.mkv";
  // A 6-frame window: frames are out early (with the default 30 the first
  // needs 30 frames analysed and a solve), and 5 are still held. The signals
  // go when the output holds some frames (its growing file passes 20 kB),
  // not after a fixed sleep: under load a 2 s sleep once came before the
  // first frame.
  const auto r = run(bin("stereoretarget") + " --quiet -i " + in + " --aspect 4:3 --method floating --window 6 "
                     "--stride 3 -o " + out + " & p=$!; for i in $(seq 300); do "
                     "s=$(cat " + out + ".partial " + out + " 2>/dev/null | wc -c); [ \"$s\" -gt 20000 ] && break; "
                     "sleep 0.1; done; kill -INT $p; kill -INT $p; wait $p");
  EXPECT_EQ(r.exit_code, 130) << r.stderr_text;
  expect_one_error_line(r.stderr_text, "interrupted by SIGINT");
  const int64_t frames = frames_claimed(r.stderr_text);
  EXPECT_GT(frames, 0) << r.stderr_text;
  expect_valid_truncated_file(out, frames);
}

// NaN in one frame's significance: the windows holding it fall back to the
// linear method, the others are solved, every frame comes out.
TEST(Faults, NanSignificanceFallsBackForItsWindowsOnly) {
  const std::string dir = test::scratch_dir();
  const std::string in = test::make_sample(dir, "--size 320x180 --frames 60 --fps 30 --layout sbs --pan 1");
  const auto r = retarget("STEREORETARGET_FAULTS=nan@10",
                          "-i " + in + " --aspect 4:3 --method floating -o " + dir + "/out.mkv --stats-json " + dir +
                              "/stats.json");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const json stats = read_json(dir + "/stats.json");
  EXPECT_EQ(stats["frames"], 60);
  // W = 30, S = 8: frame 10 is in the windows that start at 0 and 8.
  EXPECT_EQ(stats["solver"]["fallback_nan"], 2);
  EXPECT_EQ(stats["solver"]["fallback_windows"], 2);
  EXPECT_GT(stats["solver"]["windows"].get<int>(), 2);
  EXPECT_EQ(test::probe_video_frames(dir + "/out.mkv"), 60);
}

// A solver capped at 2 iterations converges nowhere: every window falls
// back to the linear method, counted, and the output is the linear method's
// frame for frame.
TEST(Faults, WindowsThatDoNotConvergeFallBackToLinear) {
  const std::string dir = test::scratch_dir();
  const std::string in = test::make_sample(dir, "--size 320x180 --frames 40 --fps 30 --layout sbs --pan 1");
  const auto r = retarget("STEREORETARGET_FAULTS=solver-iterations=2",
                          "-i " + in + " --aspect 4:3 --method floating -o " + dir + "/out.nut --record " + dir +
                              "/floating.framecrc --stats-json " + dir + "/stats.json");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const json stats = read_json(dir + "/stats.json");
  EXPECT_EQ(stats["frames"], 40);
  EXPECT_GT(stats["solver"]["windows"].get<int>(), 0);
  EXPECT_EQ(stats["solver"]["fallback_no_convergence"], stats["solver"]["windows"]);
  // Each fallback window is listed with where it starts: 40 frames, W = 30,
  // S = 8: windows at 0, 8 and the final one at 16 (24 frames).
  const json& list = stats["solver"]["fallback_list"];
  ASSERT_EQ(list.size(), 3u) << list.dump();
  EXPECT_EQ(list[0]["first_frame"], 0);
  EXPECT_EQ(list[0]["frames"], 30);
  EXPECT_EQ(list[1]["first_frame"], 8);
  EXPECT_EQ(list[2]["first_frame"], 16);
  EXPECT_EQ(list[2]["frames"], 24);
  EXPECT_EQ(list[2]["reason"], "no convergence");
  const auto linear = retarget("", "-i " + in + " --aspect 4:3 --method linear -o " + dir + "/linear.nut --record " +
                                       dir + "/linear.framecrc");
  ASSERT_EQ(linear.exit_code, 0) << linear.stderr_text;
  // Same hashes line for line, after the header (which names the method).
  auto body = [](const std::string& text) { return text.substr(text.find("\n0,")); };
  EXPECT_EQ(body(test::read_file(dir + "/floating.framecrc")), body(test::read_file(dir + "/linear.framecrc")));
}

// A broadcast that switches its frame packing mid-stream (here sbs-half to
// tab-half at the same 640x360 frame, told by H.264 frame-packing SEI, as
// libav's stereo3d frame side data): the frames after the switch are
// unpacked in the new layout, so every frame comes out exactly as from the
// clip of its own layout alone (the linear method retargets frame by
// frame). Before, the tab-half frames were split as side-by-side halves.
TEST(Faults, StereoLayoutChangeMidStreamUnpacksTheNewLayout) {
  const std::string dir = test::scratch_dir();
  const auto made = join_with_packing_switch(dir, "--size 640x360 --frames 12 --layout sbs-half --objects 2 --seed 3", 3,
                                             "--size 640x360 --frames 12 --layout tab-half --objects 2 --seed 4", 4);
  ASSERT_EQ(made.exit_code, 0) << made.stderr_text;
  std::string err;
  const std::vector<std::string> a = linear_hashes(dir, "a.h264", "", nullptr);
  const std::vector<std::string> b = linear_hashes(dir, "b.h264", "", nullptr);
  const std::vector<std::string> ab = linear_hashes(dir, "ab.h264", "", &err);
  ASSERT_EQ(a.size(), 24u);
  ASSERT_EQ(b.size(), 24u);
  ASSERT_EQ(ab.size(), 48u);
  EXPECT_TRUE(std::equal(a.begin(), a.end(), ab.begin()));
  EXPECT_TRUE(std::equal(b.begin(), b.end(), ab.begin() + 24));
  EXPECT_EQ(err, "stereoretarget: warning: the stereo layout changed 1 time(s) mid-stream (to tab-half last); "
                 "reopened for each\n");
  const json stats = read_json(dir + "/ab.h264.json");
  EXPECT_EQ(stats["input"]["layout_changes"], 1);
  EXPECT_EQ(stats["input"]["reopened"], 0);
  EXPECT_EQ(stats["output"]["eye_size"], json::array({480, 360}));
  // --in-layout says the layout: the side data is not followed.
  const std::vector<std::string> forced = linear_hashes(dir, "ab.h264", " --in-layout sbs-half", &err);
  ASSERT_EQ(forced.size(), 48u);
  EXPECT_TRUE(std::equal(a.begin(), a.end(), forced.begin()));
  EXPECT_FALSE(std::equal(b.begin(), b.end(), forced.begin() + 24));
  EXPECT_EQ(err, "");
}

// A switch from side by side to top and bottom at the same eye size (a
// 256x72 sbs frame, then 128x144 tab: each eye 128x72): the frame size and
// the layout change at once, and nothing that depends on the eye size does.
// The context is flushed and reset, not reopened, and takes input again:
// before, it stayed flushed and refused the next frame. Both the copying
// (--threads 1) and the lending input (--threads 2, whose decode stage
// needs the frame last received back before it resumes) give every frame
// as from the clip of its own layout alone.
TEST(Faults, LayoutChangeAtTheSameEyeSizeResetsAndGoesOn) {
  const std::string dir = test::scratch_dir();
  const auto made = join_with_packing_switch(dir, "--size 128x72 --frames 10 --layout sbs --objects 2 --seed 5", 3,
                                             "--size 128x72 --frames 10 --layout tab --objects 2 --seed 6", 4);
  ASSERT_EQ(made.exit_code, 0) << made.stderr_text;
  auto hashes_of = [&](const std::string& clip, int threads, std::string* err) {
    return linear_hashes(dir, clip, " --threads " + std::to_string(threads), err);
  };
  const std::vector<std::string> a = hashes_of("a.h264", 1, nullptr), b = hashes_of("b.h264", 1, nullptr);
  ASSERT_EQ(a.size(), 20u);
  ASSERT_EQ(b.size(), 20u);
  for (int threads : {1, 2}) {
    SCOPED_TRACE("threads " + std::to_string(threads));
    std::string err;
    const std::vector<std::string> ab = hashes_of("ab.h264", threads, &err);
    ASSERT_EQ(ab.size(), 40u) << err;
    EXPECT_TRUE(std::equal(a.begin(), a.end(), ab.begin()));
    EXPECT_TRUE(std::equal(b.begin(), b.end(), ab.begin() + 20));
    EXPECT_EQ(err,
              "stereoretarget: warning: the frame size changed 1 time(s) mid-stream; reopened for each\n"
              "stereoretarget: warning: the stereo layout changed 1 time(s) mid-stream (to tab last); reopened for "
              "each\n");
    const json stats = read_json(dir + "/ab.h264.json");
    EXPECT_EQ(stats["frames"], 20);
    EXPECT_EQ(stats["input"]["layout_changes"], 1);
    EXPECT_EQ(stats["input"]["reopened"], 1);
    EXPECT_EQ(stats["input"]["eye_size"], json::array({128, 72}));
  }
}

// A stream whose frame size changes (two MPEG-2 TS joined: 2x320x180 sbs,
// then 2x400x180): the retargeter and the decode ring are reopened for the
// new size, the output keeps its size, every frame is retargeted at its own
// shape (no bars), and --threads 1 and 2 give the same bits. When the reopen
// is refused (the new pools would exceed --max-memory) the old state stays
// and the new frames are fitted into the old size, with bars.
TEST(Faults, FrameSizeChangeReopensTheStages) {
  const std::string dir = test::scratch_dir();
  const auto made = run("cd " + dir +
                        " && ffmpeg -v error -y -f lavfi -i testsrc2=size=640x180:rate=25 -frames:v 20 -c:v mpeg2video "
                        "-q:v 2 a.ts && ffmpeg -v error -y -f lavfi -i testsrc2=size=800x180:rate=25 -frames:v 20 "
                        "-c:v mpeg2video -q:v 2 b.ts && ffmpeg -v error -y -f lavfi -i "
                        "testsrc2=size=2400x1080:rate=25 -frames:v 5 -c:v mpeg2video -q:v 2 c.ts && cat a.ts b.ts > "
                        "ab.ts && cat a.ts c.ts > ac.ts");
  ASSERT_EQ(made.exit_code, 0) << made.stderr_text;
  // Rows of the output frame `n` (gray, 480 wide) as text of 0/1: 1 where a
  // row is black bar (every pixel at Y 16 +- 2).
  auto bar_rows = [&](const std::string& file, int n) {
    const auto r = run("ffmpeg -v error -i " + file + " -vf \"select='eq(n," + std::to_string(n) +
                       ")',format=gray\" -frames:v 1 -f rawvideo - | od -An -v -tu1 -w480 | "
                       "awk '{bar=1; for (i=1;i<=NF;i++) if ($i>18) bar=0; printf \"%d\", bar}'");
    return r.stdout_text;
  };
  // Pixels brighter than a bar in the 8 leftmost columns of frame `n`.
  auto lit_left_pixels = [&](const std::string& file, int64_t n) {
    const auto r = run("ffmpeg -v error -i " + file + " -vf \"select='eq(n," + std::to_string(n) +
                       ")',format=gray,crop=8:180:0:0\" -frames:v 1 -f rawvideo - | od -An -v -tu1 | "
                       "tr -s ' ' '\\n' | awk 'NF && $1>18' | wc -l");
    return std::stoi(r.stdout_text);
  };
  std::string hashes[2];
  for (int threads : {1, 2}) {
    const std::string out = dir + "/out" + std::to_string(threads) + ".mkv";
    const std::string record = dir + "/rec" + std::to_string(threads) + ".txt";
    const auto r = retarget("", "-i " + dir + "/ab.ts --in-layout sbs --aspect 4:3 --method floating --threads " +
                                    std::to_string(threads) + " -o " + out + " --stats-json " + dir +
                                    "/s.json --record " + record);
    ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
    EXPECT_EQ(r.stderr_text, "stereoretarget: warning: the frame size changed 1 time(s) mid-stream; reopened for each\n");
    const json stats = read_json(dir + "/s.json");
    EXPECT_EQ(stats["input"]["reopened"], 1);
    EXPECT_EQ(stats["input"]["refitted_frames"], 0);
    EXPECT_EQ(stats["input"]["size"], json::array({640, 180}));
    EXPECT_EQ(stats["input"]["eye_size"], json::array({400, 180}));
    EXPECT_EQ(stats["solver"]["fallback_windows"], 0);
    const int64_t frames = test::probe_video_frames(out);
    EXPECT_GE(frames, 39);  // MPEG-2 in TS may lose the frame at the join
    EXPECT_EQ(stats["frames"], frames);
    const std::string sizes = run("ffprobe -v error -show_entries frame=width,height -of csv=p=0 " + out +
                                  " | grep -o '^[0-9]*,[0-9]*' | sort -u").stdout_text;
    EXPECT_EQ(sizes, "480,180\n");
    EXPECT_EQ(bar_rows(out, static_cast<int>(frames) - 1), std::string(180, '0'));
    EXPECT_GT(lit_left_pixels(out, frames - 1), 1000);  // of 1440: the picture reaches the left edge
    // The retargeted frames' hashes (--record), not the encoded file's: the
    // encoder runs on --threads threads too, and libx264 with 2 threads was
    // seen to code the last frames of this clip a byte apart (its frame
    // threads' rate control) from identical input frames.
    hashes[threads - 1] = test::read_file(record);
  }
  EXPECT_FALSE(hashes[0].empty());
  EXPECT_EQ(hashes[0], hashes[1]);

  // 2x1200x1080 needs ~190 MiB of frame pools: refused under --max-memory 32.
  const std::string out = dir + "/fitted.mkv";
  const auto r = run(bin("stereoretarget") + " -i " + dir + "/ac.ts --in-layout sbs --aspect 4:3 --method floating " +
                     "--max-memory 32 -o " + out + " --stats-json " + dir + "/s.json");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("frames changed size mid-stream and were fitted into 640x180 (no reopen: the frame "
                               "pools would need "),
            std::string::npos)
      << r.stderr_text;
  const json stats = read_json(dir + "/s.json");
  EXPECT_EQ(stats["input"]["reopened"], 0);
  EXPECT_EQ(stats["input"]["refitted_frames"], 5);
  const int64_t frames = test::probe_video_frames(out);
  // 1200x1080 per eye is 10:9, narrower than 16:9: fitted with bars left and
  // right, so no row is all bar but the columns at the sides are.
  EXPECT_EQ(bar_rows(out, static_cast<int>(frames) - 1), std::string(180, '0'));
  EXPECT_EQ(lit_left_pixels(out, frames - 1), 0);
}

// A full disk (RLIMIT_FSIZE, with SIGXFSZ ignored by the program): the
// write fails, the error is reported, and nothing that looks complete stays.
TEST(Faults, FullDiskIsAnErrorAndLeavesNoFile) {
  const std::string dir = test::scratch_dir();
  const std::string in = test::make_sample(dir, "--size 320x180 --frames 60 --fps 30 --layout sbs --audio --pan 2");
  const std::string out = dir + "/out.nut";
  // 64 KiB: the header fits, the frames (ffv1 in .nut) do not.
  const auto r = run("ulimit -f 64; " + bin("stereoretarget") + " --quiet -i " + in + " --aspect 4:3 -o " + out +
                     " --crf 0");
  EXPECT_EQ(r.exit_code, 1) << r.stderr_text;
  expect_one_error_line(r.stderr_text, "File too large");
  EXPECT_FALSE(test::file_exists(out));
  EXPECT_FALSE(test::file_exists(out + ".partial"));
}

}  // namespace
}  // namespace sr

namespace sr {
namespace {

struct InputCase {
  const char* name;
  const char* make;    // shell that makes IN (in $D) from the sample $S
  const char* args;    // extra stereoretarget options
  int exit_code;
  int64_t frames;      // frames expected in the output (-1: none, 0: any > 0)
  const char* stderr_needle;  // "" when stderr must be empty
  const char* ext = "mkv";    // of $D/in.EXT
};

class BadInputRow : public ::testing::TestWithParam<InputCase> {};

// Rows of docs/FAULTS.md about inputs: what each gets, checked for real.
TEST_P(BadInputRow, GetsWhatTheTableSays) {
  const InputCase c = GetParam();
  const std::string dir = test::scratch_dir();
  const std::string sample = test::make_sample(dir, "--size 320x180 --frames 30 --fps 30 --layout sbs --audio --pan 1");
  const auto made = run("D=" + dir + " S=" + sample + "; " + c.make);
  ASSERT_EQ(made.exit_code, 0) << made.stderr_text;
  const std::string out = dir + "/out.mkv";
  const auto r = retarget("", "-i " + dir + "/in." + c.ext + " --aspect 4:3 " + c.args + " -o " + out +
                                  " --stats-json " + dir + "/stats.json");
  EXPECT_EQ(r.exit_code, c.exit_code) << r.stderr_text;
  if (*c.stderr_needle) {
    EXPECT_NE(r.stderr_text.find(c.stderr_needle), std::string::npos) << r.stderr_text;
    EXPECT_EQ(std::count(r.stderr_text.begin(), r.stderr_text.end(), '\n'), 1) << r.stderr_text;
  } else {
    EXPECT_EQ(r.stderr_text, "");
  }
  if (c.frames < 0) {
    EXPECT_FALSE(test::file_exists(out));
    EXPECT_FALSE(test::file_exists(out + ".partial"));
  } else if (c.frames == 0) {
    EXPECT_GT(test::probe_video_frames(out), 0);
  } else {
    EXPECT_EQ(test::probe_video_frames(out), c.frames);
  }
  if (std::string(c.name) == "audio_timestamps_go_back") {
    // Both halves of the audio are there, one after the other, increasing.
    const auto times = run("ffprobe -v error -select_streams a:0 -show_entries packet=pts_time -of csv=p=0 " + out);
    std::istringstream lines(times.stdout_text);
    double last = -1, t = 0;
    int packets = 0;
    while (lines >> t) {
      EXPECT_GT(t, last) << "packet " << packets;
      last = t;
      ++packets;
    }
    const auto in_packets = run("ffprobe -v error -select_streams a:0 -show_entries packet=pts_time -of csv=p=0 " +
                                dir + "/in.ts | grep -c '^[0-9]'");  // (packets with side data add a blank line)
    EXPECT_EQ(packets, std::stoi(in_packets.stdout_text));
    EXPECT_EQ(read_json(dir + "/stats.json")["input"]["restamped_audio"], 1);
  }
  if (std::string(c.name) == "variable_frame_rate") {
    // Every frame keeps its time.
    const std::string times = "ffprobe -v error -select_streams v:0 -show_entries packet=pts_time -of csv=p=0 ";
    const auto in_times = run(times + dir + "/in.mkv | sort -n"), out_times = run(times + out + " | sort -n");
    EXPECT_EQ(in_times.stdout_text, out_times.stdout_text);
    // The gaps are there: 0.067 -> 0.133 skips 0.100.
    EXPECT_NE(in_times.stdout_text.find("0.133"), std::string::npos) << in_times.stdout_text;
    EXPECT_EQ(in_times.stdout_text.find("0.100"), std::string::npos) << in_times.stdout_text;
  }
}

// ffmpeg re-encodes of the 30-frame 640x180 sbs sample ($S) into $D/in.mkv.
#define FF "ffmpeg -v error -y -i $S "
INSTANTIATE_TEST_SUITE_P(
    Faults, BadInputRow,
    ::testing::Values(
        InputCase{"ten_bit", FF "-c:v ffv1 -pix_fmt yuv420p10le -c:a copy $D/in.mkv", "", 0, 30, ""},
        InputCase{"yuv444", FF "-c:v ffv1 -pix_fmt yuv444p -c:a copy $D/in.mkv", "", 0, 30, ""},
        InputCase{"rgb", FF "-c:v ffv1 -pix_fmt bgr0 -c:a copy $D/in.mkv", "", 0, 30, ""},
        // Variable frame rate: every third frame dropped, the others keep
        // their times (gaps of 1/30 and 2/30 s).
        InputCase{"variable_frame_rate",
                  FF "-vf \"select='not(eq(mod(n,3),2))'\" -fps_mode vfr -c:v ffv1 -an $D/in.mkv", "", 0, 20, ""},
        InputCase{"zero_frames", FF "-frames:v 0 -c:v ffv1 -an $D/in.mkv", "", 1, -1, "in.mkv"},
        InputCase{"audio_only", FF "-vn -c:a copy $D/in.mkv", "", 1, -1, "no video stream"},
        // A mono picture said to be sbs: split in halves, run as a pair.
        InputCase{"mono_declared_sbs", FF "-vf crop=320:180:0:0 -c:v ffv1 -an $D/in.mkv", "--in-layout sbs", 0, 30, ""},
        // 2 x 322x182 per eye: not a multiple of any grid cell.
        InputCase{"size_not_divisible_by_grid", FF "-vf scale=644:182 -c:v ffv1 -an $D/in.mkv", "--method floating",
                  0, 30, ""},
        InputCase{"over_max_memory",
                  "ffmpeg -v error -f lavfi -i color=size=3840x2160 -frames:v 1 -c:v ffv1 $D/in.mkv",
                  "--in-layout mono --max-memory 16",
                  1, -1, "over --max-memory 16 MiB"},
        // The same 4 KiB of text over the middle of the x264 stream.
        InputCase{"corrupt_middle",
                  "cp $S $D/in.mkv && size=$(stat -c %s $D/in.mkv) && yes 'not video' | head -c 4096 | "
                  "dd of=$D/in.mkv bs=1 seek=$((size / 2)) conv=notrunc status=none",
                  "", 0, 0, ""},
        // Two TS whose clocks both start at 0: time goes back mid-stream. A
        // frame whose time does not increase takes the next frame's slot.
        InputCase{"timestamps_go_back",
                  FF "-frames:v 15 -c:v libx264 -an -f mpegts $D/a.ts && cat $D/a.ts $D/a.ts > $D/in.ts",
                  "--in-layout sbs", 0, 30, "", "ts"},
        // The same with audio: its clock steps back too. The audio after the
        // step is shifted to follow on (one warning), so the muxer takes it.
        InputCase{"audio_timestamps_go_back",
                  FF "-frames:v 15 -c:v libx264 -c:a aac -f mpegts $D/a.ts && cat $D/a.ts $D/a.ts > $D/in.ts",
                  "--in-layout sbs", 0, 30, "the audio timestamps stepped back 1 time(s)", "ts"},
        // Cut at 60 %: what decodes comes out, the run ends normally.
        InputCase{"truncated_middle",
                  "size=$(stat -c %s $S) && head -c $((size * 6 / 10)) $S > $D/in.mkv", "", 0, 0, ""}),
    [](const ::testing::TestParamInfo<InputCase>& info) { return std::string(info.param.name); });
#undef FF

}  // namespace
}  // namespace sr
