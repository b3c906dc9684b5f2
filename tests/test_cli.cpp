// End to end: the sample clip through the stereoretarget program, read back
// with ffprobe; and every bad input, which must give one error line, a
// non-zero exit and no output file.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "tests/test_support.h"

namespace sr {
namespace {

using nlohmann::json;
using test::bin;
using test::run;

struct Probe {
  int width = 0, height = 0;
  int64_t frames = 0;
  bool audio = false;
  std::string stereo_type;  // from the Stereo 3D side data, "" if none
  std::string frame_rate;
};

Probe probe(const std::string& path) {
  Probe p;
  const std::string text = test::ffprobe_json(path);
  if (text.empty()) return p;
  const json j = json::parse(text);
  for (const json& s : j["streams"]) {
    if (s["codec_type"] == "video") {
      p.width = s["width"];
      p.height = s["height"];
      p.frames = std::stoll(s.value("nb_read_frames", std::string("0")));
      p.frame_rate = s.value("r_frame_rate", "");
      if (s.contains("side_data_list"))
        for (const json& sd : s["side_data_list"])
          if (sd.value("side_data_type", "") == "Stereo 3D") p.stereo_type = sd.value("type", "");
    } else if (s["codec_type"] == "audio") {
      p.audio = true;
    }
  }
  return p;
}

using test::make_sample;

test::CommandResult retarget(const std::string& args) { return run(bin("stereoretarget") + " " + args); }

class EveryMethod : public ::testing::TestWithParam<const char*> {};

TEST_P(EveryMethod, SampleToFourThreeKeepsFramesAudioAndStereoTag) {
  const std::string dir = test::scratch_dir();
  const std::string in = make_sample(dir, "--size 640x360 --frames 20 --fps 30 --layout sbs --audio --pan 1");
  const std::string out = dir + "/out.mkv";
  const auto r = retarget("-i " + in + " --aspect 4:3 --method " + std::string(GetParam()) + " -o " + out +
                          " --stats-json " + dir + "/stats.json --export-warp " + dir + "/warp.jsonl");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const Probe p = probe(out);
  EXPECT_EQ(p.width, 960);
  EXPECT_EQ(p.height, 360);
  EXPECT_EQ(p.frames, 20);
  EXPECT_TRUE(p.audio);
  EXPECT_EQ(p.stereo_type, "side by side");
  EXPECT_EQ(p.frame_rate, "30/1");

  const json stats = json::parse(test::read_file(dir + "/stats.json"));
  EXPECT_EQ(stats["frames"], 20);
  EXPECT_EQ(stats["method"], GetParam());
  for (const char* key : {"wall_s", "fps", "peak_rss_mib"}) EXPECT_GT(stats[key].get<double>(), 0.0) << key;
  for (const char* stage : {"decode", "render", "output"}) EXPECT_TRUE(stats["stage_ms_per_frame"].contains(stage));
  // The C heap after the last frame (glibc): the arenas hold what is in use
  // and what is free, and the pipeline's own allocations are in use then.
  // (AddressSanitizer owns malloc: glibc's arenas then read as zeros.)
  const json heap = stats["heap_at_last_frame"];
  for (const char* key : {"arena_mib", "in_use_mib", "free_mib"}) EXPECT_TRUE(heap.contains(key)) << key;
#if !defined(__SANITIZE_ADDRESS__)
  EXPECT_GT(heap["in_use_mib"].get<double>(), 0.0);
  EXPECT_NEAR(heap["arena_mib"].get<double>(), heap["in_use_mib"].get<double>() + heap["free_mib"].get<double>(),
              0.01);
#endif
  EXPECT_FALSE(stats.contains("heap_at_frame_300"));  // 20 frames: no checkpoint
  EXPECT_EQ(stats["input"]["layout"], "sbs");
  EXPECT_EQ(stats["input"]["size"], json({1280, 360}));
  EXPECT_EQ(stats["output"]["size"], json({960, 360}));
  EXPECT_EQ(stats["output"]["eye_size"], json({480, 360}));
  const int64_t uncovered = stats["render"]["uncovered_pixels"];
  if (std::string(GetParam()) == "letterbox") EXPECT_EQ(uncovered, 20 * 2 * 480 * (360 - 270));
  else EXPECT_EQ(uncovered, 0);

  // One header line, then one line per frame with both eyes.
  const std::string warp = test::read_file(dir + "/warp.jsonl");
  std::istringstream lines(warp);
  std::string line;
  std::getline(lines, line);
  const json header = json::parse(line);
  EXPECT_EQ(header["format"], "stereoretarget-warp");
  EXPECT_EQ(header["output_eye"], json({480, 360}));
  int frames = 0;
  while (std::getline(lines, line)) {
    const json f = json::parse(line);
    EXPECT_EQ(f["frame"], frames);
    ASSERT_EQ(f["eyes"].size(), 2u);
    const int vertices = (header["grid"][0].get<int>() + 1) * (header["grid"][1].get<int>() + 1);
    EXPECT_EQ(f["eyes"][1]["source"].size(), 2u * vertices);
    EXPECT_EQ(f["eyes"][1]["output"].size(), 2u * vertices);
    ++frames;
  }
  EXPECT_EQ(frames, 20);
  EXPECT_FALSE(test::file_exists(out + ".partial"));
}

INSTANTIATE_TEST_SUITE_P(Methods, EveryMethod, ::testing::Values("floating", "fixed", "linear", "crop", "letterbox"));

// The steady state makes no allocation of the project's own at either thread
// count, into an encoder with audio; libav's and x264's own (the sink's
// writes, which at --threads 2 happen while the input copy runs) are not
// charged to the project.
TEST(Cli, NoSteadyStateAllocationAtOneOrTwoThreads) {
  const std::string dir = test::scratch_dir();
  // More frames than the latency (W + S = 38), so frames are written while
  // the input still flows.
  const std::string in = make_sample(dir, "--size 320x180 --frames 80 --fps 30 --layout sbs --audio --pan 1");
  for (const char* threads : {"1", "2"}) {
    const auto r = retarget("-i " + in + " --aspect 4:3 --method floating --threads " + threads + " -o " + dir +
                            "/out.mkv --stats-json " + dir + "/stats.json");
    ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
    const json stats = json::parse(test::read_file(dir + "/stats.json"));
    EXPECT_EQ(stats["frames"], 80);
    EXPECT_EQ(stats["steady_state_allocations"], 0) << "threads " << threads;
  }
}

TEST(Cli, OutputSizesFollowTheAspectRules) {
  const std::string dir = test::scratch_dir();
  const std::string in = make_sample(dir, "--size 640x360 --frames 3 --layout sbs");
  struct Case {
    std::string args;
    int width, height;
  };
  const std::vector<Case> cases = {
      {"--aspect 4:3", 960, 360},
      {"--aspect 21:9", 1280, 274},
      {"--size 320x240", 640, 240},
      {"--aspect 4:3 --out-layout tab", 480, 720},
      {"--aspect 4:3 --out-layout sbs-half", 480, 360},
      {"--aspect 4:3 --out-layout tab-half", 480, 360},
      {"--aspect 4:3 --out-layout left", 480, 360},
      {"--aspect 4:3 --out-layout right", 480, 360},
      {"--aspect 4:3 --out-layout anaglyph", 480, 360},
      {"--aspect 4:3 --out-layout anaglyph-dubois", 480, 360},
  };
  for (const Case& c : cases) {
    const std::string out = dir + "/out.mkv";
    const auto r = retarget("-i " + in + " " + c.args + " -o " + out);
    ASSERT_EQ(r.exit_code, 0) << c.args << ": " << r.stderr_text;
    const Probe p = probe(out);
    EXPECT_EQ(p.width, c.width) << c.args;
    EXPECT_EQ(p.height, c.height) << c.args;
    EXPECT_EQ(p.frames, 3) << c.args;
  }
}

TEST(Cli, HalfLayoutInputIsRetargetedInDisplayGeometry) {
  const std::string dir = test::scratch_dir();
  // 640x360 per eye stored as 320x360: the display aspect is still 16:9, so
  // 4:3 is 480x360 per eye on the display and 240x360 stored.
  const std::string in = make_sample(dir, "--size 640x360 --frames 4 --layout sbs-half");
  const std::string out = dir + "/out.mp4";
  const auto r = retarget("-i " + in + " --aspect 4:3 -o " + out + " --stats-json " + dir + "/s.json");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const Probe p = probe(out);
  EXPECT_EQ(p.width, 480);
  EXPECT_EQ(p.height, 360);
  EXPECT_EQ(p.stereo_type, "side by side");
  const json stats = json::parse(test::read_file(dir + "/s.json"));
  EXPECT_EQ(stats["input"]["layout"], "sbs-half");
  EXPECT_EQ(stats["output"]["eye_size"], json({480, 360}));
}

TEST(Cli, Y4mPipeReadsBackInFfprobe) {
  const std::string dir = test::scratch_dir();
  const std::string in = make_sample(dir, "--size 640x360 --frames 6 --layout tab");
  const auto r = run(bin("stereoretarget") + " -i " + in + " --aspect 4:3 -o - --quiet > " + dir + "/pipe.y4m");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_TRUE(r.stderr_text.empty()) << r.stderr_text;
  const auto p = run("cat " + dir + "/pipe.y4m | ffprobe -v error -count_frames -show_streams -of json -");
  ASSERT_EQ(p.exit_code, 0) << p.stderr_text;
  const json j = json::parse(p.stdout_text);
  EXPECT_EQ(j["streams"][0]["codec_name"], "rawvideo");
  EXPECT_EQ(j["streams"][0]["width"], 480);
  EXPECT_EQ(j["streams"][0]["height"], 720);
  EXPECT_EQ(j["streams"][0]["nb_read_frames"], "6");
  // The pipe is written by writev from the frame's planes (io/video_writer.cpp),
  // a file through libav's muxer: the same bytes. 480 px: rows one by one
  // (padded chroma stride); 1536 px: whole planes.
  auto r2 = retarget("-i " + in + " --aspect 4:3 -o " + dir + "/file.y4m --quiet");
  ASSERT_EQ(r2.exit_code, 0) << r2.stderr_text;
  EXPECT_EQ(run("cmp " + dir + "/pipe.y4m " + dir + "/file.y4m").exit_code, 0);
  const std::string wide = make_sample(dir, "--size 1024x576 --frames 3 --layout sbs", "wide.mkv");
  r2 = run(bin("stereoretarget") + " -i " + wide + " --aspect 4:3 --method floating -o - --quiet > " + dir + "/wpipe.y4m");
  ASSERT_EQ(r2.exit_code, 0) << r2.stderr_text;
  r2 = retarget("-i " + wide + " --aspect 4:3 --method floating -o " + dir + "/wfile.y4m --quiet");
  ASSERT_EQ(r2.exit_code, 0) << r2.stderr_text;
  EXPECT_EQ(run("cmp " + dir + "/wpipe.y4m " + dir + "/wfile.y4m").exit_code, 0);
  EXPECT_EQ(run("head -c 10 " + dir + "/wpipe.y4m").stdout_text, "YUV4MPEG2 ");
  // A reader that goes away: one error line and a failure, not a silent end.
  // (Built in two steps: GCC 12 at -O3 warns falsely, -Wrestrict, on "(" + a temporary.)
  const std::string closing_reader = bin("stereoretarget") + " -i " + in + " --aspect 4:3 -o - --quiet; echo $? > " + dir + "/rc";
  r2 = run("(" + closing_reader + ") | head -c 100 > /dev/null");
  EXPECT_EQ(run("cat " + dir + "/rc").stdout_text, "1\n");
  EXPECT_EQ(r2.stderr_text, "stereoretarget: error: cannot write '-': Broken pipe\n");
}

TEST(Cli, StandardInputIsAnInput) {
  const std::string dir = test::scratch_dir();
  const std::string in = make_sample(dir, "--size 640x360 --frames 5 --layout sbs", "sample.nut");
  const auto r = run("cat " + in + " | " + bin("stereoretarget") + " -i - --in-layout sbs --aspect 4:3 -o " + dir +
                     "/out.mkv");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_EQ(probe(dir + "/out.mkv").frames, 5);
}

TEST(Cli, TwoEyeFilesAndImagePairs) {
  const std::string dir = test::scratch_dir();
  const std::string in = make_sample(dir, "--size 640x360 --frames 4 --layout sbs");
  ASSERT_EQ(run("ffmpeg -v error -i " + in + " -vf crop=640:360:0:0 -c:v ffv1 " + dir + "/left.mkv").exit_code, 0);
  ASSERT_EQ(run("ffmpeg -v error -i " + in + " -vf crop=640:360:640:0 -c:v ffv1 " + dir + "/right.mkv").exit_code, 0);
  auto r = retarget("-i " + dir + "/left.mkv -i " + dir + "/right.mkv --aspect 4:3 -o " + dir + "/out.mkv");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  Probe p = probe(dir + "/out.mkv");
  EXPECT_EQ(p.width, 960);  // two files come out side by side
  EXPECT_EQ(p.frames, 4);

  ASSERT_EQ(run("ffmpeg -v error -i " + dir + "/left.mkv -frames:v 1 " + dir + "/l.png").exit_code, 0);
  ASSERT_EQ(run("ffmpeg -v error -i " + dir + "/right.mkv -frames:v 1 " + dir + "/r.png").exit_code, 0);
  r = retarget("-i " + dir + "/l.png -i " + dir + "/r.png --aspect 4:3 -o " + dir + "/pair.png");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  p = probe(dir + "/pair.png");
  EXPECT_EQ(p.width, 960);
  EXPECT_EQ(p.height, 360);
}

// --- bad input: one line, non-zero exit, nothing under the output name.
void expect_clean_failure(const test::CommandResult& r, const std::string& out, const std::string& message_part) {
  EXPECT_NE(r.exit_code, 0);
  EXPECT_LT(r.exit_code, 128) << "crashed: " << r.stderr_text;
  EXPECT_EQ(r.stderr_text.rfind("stereoretarget: error: ", 0), 0u) << r.stderr_text;
  EXPECT_EQ(std::count(r.stderr_text.begin(), r.stderr_text.end(), '\n'), 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find(message_part), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(test::file_exists(out)) << out;
  EXPECT_FALSE(test::file_exists(out + ".partial")) << out;
}

TEST(BadInput, EachGetsOneErrorLineAndNoOutput) {
  const std::string dir = test::scratch_dir();
  const std::string good = make_sample(dir, "--size 640x360 --frames 4 --layout sbs");
  const std::string out = dir + "/out.mkv";
  // Fixtures.
  test::write_text(dir + "/notvideo.mp4", "this is not a video\n");
  ASSERT_EQ(run("ffmpeg -v error -f lavfi -i sine=frequency=440:duration=1 " + dir + "/audio_only.mka").exit_code, 0);
  ASSERT_EQ(run("head -c 2000 " + good + " > " + dir + "/truncated.mkv").exit_code, 0);
  ASSERT_EQ(run("ffmpeg -v error -f lavfi -i testsrc=size=642x360:rate=25 -frames:v 2 -pix_fmt yuv420p " + dir +
                "/odd_eye.y4m").exit_code, 0);
  ASSERT_EQ(run("ffmpeg -v error -f lavfi -i testsrc=size=60x40:rate=25 -frames:v 2 -pix_fmt yuv420p " + dir +
                "/tiny.y4m").exit_code, 0);
  ASSERT_EQ(run("ffmpeg -v error -f lavfi -i testsrc=size=640x360:rate=25 -frames:v 2 -c:v ffv1 " + dir +
                "/a640.mkv").exit_code, 0);
  ASSERT_EQ(run("ffmpeg -v error -f lavfi -i testsrc=size=320x180:rate=25 -frames:v 2 -c:v ffv1 " + dir +
                "/a320.mkv").exit_code, 0);
  ASSERT_EQ(run("ffmpeg -v error -f lavfi -i testsrc=size=640x360:rate=30 -frames:v 2 -c:v ffv1 " + dir +
                "/a640_30.mkv").exit_code, 0);

  struct Case {
    std::string args, out, message;
  };
  const std::vector<Case> cases = {
      {"-i " + dir + "/missing.mkv --aspect 4:3 -o " + out, out, "missing.mkv"},
      {"-i " + dir + "/notvideo.mp4 --aspect 4:3 -o " + out, out, "notvideo.mp4"},
      {"-i " + dir + "/audio_only.mka --aspect 4:3 -o " + out, out, "no video stream"},
      {"-i " + dir + "/truncated.mkv --in-layout sbs --aspect 4:3 -o " + out, out, "truncated.mkv"},
      {"-i " + dir + "/odd_eye.y4m --in-layout sbs --aspect 4:3 -o " + out, out, "even eye width"},
      {"-i " + dir + "/tiny.y4m --in-layout sbs --aspect 4:3 -o " + out, out, "32x32"},
      {"-i " + good + " --size 16x16 -o " + out, out, "under 32"},
      {"-i " + dir + "/a640.mkv -i " + dir + "/a320.mkv --aspect 4:3 -o " + out, out, "differ in size"},
      {"-i " + dir + "/a640.mkv -i " + dir + "/a640_30.mkv --aspect 4:3 -o " + out, out, "differ in frame rate"},
      {"-i " + good + " --aspect 4-3 -o " + out, out, "malformed --aspect"},
      {"-i " + good + " --size 480*360 -o " + out, out, "malformed --size"},
      // Root may write anywhere on disk, but not create files in /proc.
      {"-i " + good + " --aspect 4:3 -o /proc/self/out.mkv", "/proc/self/out.mkv", "cannot write"},
      {"-i " + good + " --aspect 4:3 -o " + dir + "/no/such/dir/out.mkv", dir + "/no/such/dir/out.mkv", "cannot write"},
      {"-i " + good + " --aspect 4:3 -o " + dir + "/out.xyz", dir + "/out.xyz", "container"},
      {"-i " + good + " --aspect 4:3 --method wobble -o " + out, out, "--method"},
      {"-i " + good + " --aspect 4:3 --max-memory 1 -o " + out, out, "over --max-memory 1 MiB"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.args);
    expect_clean_failure(retarget(c.args), c.out, c.message);
  }
}

}  // namespace
}  // namespace sr

namespace sr {
namespace {

TEST(Cli, FloatingWritesDebugPicturesAndSolverStats) {
  const std::string dir = test::scratch_dir();
  const std::string in = make_sample(dir, "--size 320x180 --frames 12 --layout sbs --pan 1");
  const auto r = retarget("-i " + in + " --aspect 4:3 --method floating --protect 0-0.2:10,10,60,40 --debug-dir " +
                          dir + "/debug --debug-every 5 --solver-check --threads 1 -o " + dir +
                          "/out.mkv --stats-json " + dir + "/s.json");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  for (const char* kind : {"saliency", "segments", "significance", "overlay"})
    for (const char* frame : {"000000", "000005", "000010"})
      EXPECT_TRUE(test::file_exists(dir + "/debug/" + frame + "_left_" + kind + ".png")) << frame << kind;
  EXPECT_FALSE(test::file_exists(dir + "/debug/000001_left_overlay.png"));
  const json stats = json::parse(test::read_file(dir + "/s.json"));
  EXPECT_EQ(stats["latency_frames"], 29);  // W - 1 on one thread (W + S with the analysis thread)
  EXPECT_EQ(stats["solver"]["windows"], 1);  // 12 frames: one window, at flush
  EXPECT_LE(stats["solver"]["error_px_max"].get<double>(), 0.05);
  EXPECT_TRUE(stats["analysis"].contains("regions_per_frame"));
  EXPECT_TRUE(stats["stage_ms_per_frame"].contains("analysis"));
}

// --window/--stride/--grid reach the solver: a 12-frame window has a latency
// of 11 frames on one thread; 40 frames at W = 12, S = 4 are solved as
// windows at 0, 4, ..., 28 and a final one at 32 (8 frames): 9 windows; the
// exported meshes have the grid asked for. A grid too fine for the eye is one
// error line.
TEST(Cli, WindowStrideAndGridAreOptions) {
  const std::string dir = test::scratch_dir();
  const std::string in = make_sample(dir, "--size 320x180 --frames 40 --layout sbs --pan 1");
  const auto r = retarget("-i " + in + " --aspect 4:3 --method floating --window 12 --stride 4 --grid 16x9" +
                          " --threads 1 -o " + dir + "/out.nut --stats-json " + dir + "/s.json --export-warp " + dir +
                          "/w.jsonl");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const json stats = json::parse(test::read_file(dir + "/s.json"));
  EXPECT_EQ(stats["frames"], 40);
  EXPECT_EQ(stats["latency_frames"], 11);
  EXPECT_EQ(stats["solver"]["windows"], 9);
  EXPECT_EQ(stats["solver"]["fallback_windows"], 0);
  const std::string warp = test::read_file(dir + "/w.jsonl");
  const json header = json::parse(warp.substr(0, warp.find('\n')));
  EXPECT_EQ(header["grid"], json::array({16, 9}));

  const auto fine = retarget("-i " + in + " --aspect 4:3 --method floating --grid 100x50 -o " + dir + "/fine.nut");
  EXPECT_EQ(fine.exit_code, 1);
  EXPECT_EQ(fine.stderr_text,
            "stereoretarget: error: a grid of 100x50 cells is too fine for an eye of 320x180 (cells of at least 4 "
            "pixels; see --grid)\n");
  EXPECT_FALSE(test::file_exists(dir + "/fine.nut"));
}

TEST(Cli, MalformedProtectIsABadCommandLine) {
  const auto r = retarget("-i x.mkv --aspect 4:3 --protect 3-1:0,0,10,10 -o y.mkv");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.stderr_text.rfind("stereoretarget: error: --protect", 0), 0u) << r.stderr_text;
}

// The soak lost windows to "fold": a floating boundary retracting
// while the columns beside it lag. This clip (seed 12, a slow pan) had one
// such window before the fix (fallback_windows 1, fold_repairs 3; docs/
// SOLVER.md, "Fold repairs that run out"); now every window stays warped and
// the stats say how the folds were handled.
TEST(Cli, FloatingWindowsOfThePanningSampleDoNotFallBack) {
  const std::string dir = test::scratch_dir();
  const std::string in = make_sample(dir, "--size 320x180 --frames 120 --layout sbs --pan 0.5 --seed 12");
  const auto r = retarget("-i " + in + " --aspect 4:3 --method floating -o " + dir + "/out.nut --stats-json " + dir +
                          "/s.json");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const json stats = json::parse(test::read_file(dir + "/s.json"));
  EXPECT_EQ(stats["frames"], 120);
  EXPECT_EQ(stats["solver"]["fallback_windows"], 0) << stats["solver"].dump();
  EXPECT_EQ(stats["solver"]["fallback_list"].size(), 0u);
  EXPECT_LE(stats["solver"]["fold_spread_px_max"].get<double>(), 0.5);
}

}  // namespace
}  // namespace sr
