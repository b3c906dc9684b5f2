// The fault table of docs/FAULTS.md, end to end through the stereoretarget
// program: every row runs the real binary and checks what the table
// promises (exit status, the one error or warning line, and that any output
// left behind is valid and holds what the message says).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <regex>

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

// The K of "... holds its first K frames" (-1 if absent).
int64_t frames_claimed(const std::string& stderr_text) {
  std::smatch m;
  if (!std::regex_search(stderr_text, m, std::regex("holds its first ([0-9]+) frames"))) return -1;
  return std::stoll(m[1]);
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
// reading, drains the frames it holds (a warp holds up to W - 1 = 29),
// writes the trailer, and says how many frames the file holds.
TEST_P(SignalAtFrame, LeavesAValidFileOfWhatWasWritten) {
  const SignalCase c = GetParam();
  const std::string dir = test::scratch_dir();
  const std::string in = test::make_sample(dir, "--size 320x180 --frames 150 --fps 30 --layout sbs --audio --pan 1");
  const std::string out = dir + "/out.mkv";
  const auto r = retarget(std::string("STEREORETARGET_FAULTS=") + c.signal + "@40",
                          "-i " + in + " --aspect 4:3 --method " + c.method + " -o " + out);
  EXPECT_EQ(r.exit_code, c.exit_code) << r.stderr_text;
  expect_one_error_line(r.stderr_text, std::string("interrupted by ") + (c.exit_code == 130 ? "SIGINT" : "SIGTERM"));
  const int64_t frames = frames_claimed(r.stderr_text);
  if (std::string(c.method) == "linear") {
    EXPECT_EQ(frames, 41);  // nothing is held: exactly the frames out so far
  } else {
    EXPECT_GE(frames, 41);
    EXPECT_LE(frames, 41 + 29);
  }
  expect_valid_truncated_file(out, frames);
}

INSTANTIATE_TEST_SUITE_P(Faults, SignalAtFrame,
                         ::testing::Values(SignalCase{"linear", "sigint", 130}, SignalCase{"linear", "sigterm", 143},
                                           SignalCase{"floating", "sigint", 130},
                                           SignalCase{"floating", "sigterm", 143}));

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
    const auto r = run("timeout --preserve-status -s INT " + std::string(seconds) + " " + bin("stereoretarget") + " --quiet -i " + in +
                       " --aspect 4:3 --method floating -o " + out);
    if (r.exit_code == 0) {  // finished first: a complete file
      EXPECT_EQ(test::probe_video_frames(out), 300);
      continue;
    }
    EXPECT_EQ(r.exit_code, 130) << r.stderr_text;
    EXPECT_NE(r.stderr_text.find("interrupted by SIGINT"), std::string::npos) << r.stderr_text;
    EXPECT_FALSE(test::file_exists(out + ".partial"));
    const int64_t frames = frames_claimed(r.stderr_text);
    if (frames < 0) {
      EXPECT_NE(r.stderr_text.find("no frame was written"), std::string::npos) << r.stderr_text;
      EXPECT_FALSE(test::file_exists(out));
    } else {
      expect_valid_truncated_file(out, frames);
    }
  }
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
  const auto linear = retarget("", "-i " + in + " --aspect 4:3 --method linear -o " + dir + "/linear.nut --record " +
                                       dir + "/linear.framecrc");
  ASSERT_EQ(linear.exit_code, 0) << linear.stderr_text;
  // Same hashes line for line, after the header (which names the method).
  auto body = [](const std::string& text) { return text.substr(text.find("\n0,")); };
  EXPECT_EQ(body(test::read_file(dir + "/floating.framecrc")), body(test::read_file(dir + "/linear.framecrc")));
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
