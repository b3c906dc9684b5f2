// Golden replay: per-frame hashes of every method on synthetic clips, kept in
// tests/ref/*.framecrc. Regenerate them after an intended change of output:
//   SR_REGENERATE_REFS=1 ctest --test-dir build -R Replay
// and review the diff of tests/ref/ in the commit.
#include <gtest/gtest.h>

#include <cstdlib>

#include "tests/test_support.h"

namespace sr {
namespace {

struct ReplayCase {
  const char* name;
  const char* sample_args;
  const char* retarget_args;
};

const ReplayCase kCases[] = {
    {"sbs_linear", "--size 320x180 --frames 12 --layout sbs --objects 3 --pan 1.5 --seed 3", "--in-layout sbs --aspect 4:3 --method linear"},
    {"sbs_crop", "--size 320x180 --frames 12 --layout sbs --objects 3 --pan 1.5 --seed 3", "--in-layout sbs --aspect 4:3 --method crop"},
    {"sbs_letterbox", "--size 320x180 --frames 12 --layout sbs --objects 3 --pan 1.5 --seed 3", "--in-layout sbs --aspect 4:3 --method letterbox"},
    {"tabhalf_linear_wide", "--size 320x180 --frames 8 --layout tab-half --objects 2 --seed 4", "--in-layout tab-half --aspect 21:9 --method linear"},
    {"sbshalf_crop_right", "--size 320x180 --frames 8 --layout sbs-half --objects 2 --cuts 1 --seed 5", "--in-layout sbs-half --aspect 1:1 --method crop --out-layout right"},
    {"sbs_nonlinear", "--size 320x180 --frames 12 --layout sbs --objects 3 --pan 1.5 --seed 3", "--in-layout sbs --aspect 4:3 --method nonlinear"},
    {"sbs_widezoom", "--size 320x180 --frames 12 --layout sbs --objects 3 --pan 1.5 --seed 3", "--in-layout sbs --aspect 4:3 --method widezoom"},
    // The warps: several windows (W = 30, S = 8) and a scene cut, so the
    // warm start, the anchor and a cold restart are all in the bits.
    {"sbs_floating", "--size 320x180 --frames 48 --layout sbs --objects 3 --pan 1.5 --cuts 1 --seed 3", "--in-layout sbs --aspect 4:3 --method floating"},
    {"sbs_fixed", "--size 320x180 --frames 48 --layout sbs --objects 3 --pan 1.5 --cuts 1 --seed 3", "--in-layout sbs --aspect 4:3 --method fixed"},
    {"tab_floating_wide", "--size 320x180 --frames 40 --layout tab --objects 2 --seed 4", "--in-layout tab --aspect 21:9 --method floating"},
};

std::string make_clip(const std::string& dir, const ReplayCase& c) {
  const std::string clip = dir + "/" + c.name + ".y4m";
  const auto r = test::run(test::bin("stereoretarget-sample") + " -o " + clip + " --truth " + dir + "/truth.json " +
                           c.sample_args);
  EXPECT_EQ(r.exit_code, 0) << r.stderr_text;
  return clip;
}

class Replay : public ::testing::TestWithParam<ReplayCase> {};

TEST_P(Replay, MatchesTheGoldenHashes) {
  const ReplayCase& c = GetParam();
  const std::string dir = test::scratch_dir();
  const std::string clip = make_clip(dir, c);
  const std::string ref = std::string(SR_SOURCE_DIR) + "/tests/ref/" + c.name + ".framecrc";
  const char* regenerate = std::getenv("SR_REGENERATE_REFS");
  const std::string mode = regenerate && *regenerate == '1' ? " --record " + ref : " --verify " + ref;
  const auto r = test::run(test::bin("stereoretarget") + " -i " + clip + " " + c.retarget_args + " -o " + dir +
                           "/out.y4m --quiet" + mode);
  EXPECT_EQ(r.exit_code, 0) << r.stderr_text;
}

INSTANTIATE_TEST_SUITE_P(Methods, Replay, ::testing::ValuesIn(kCases),
                         [](const ::testing::TestParamInfo<ReplayCase>& info) { return std::string(info.param.name); });

TEST(Replay, VerifyNamesTheFirstDifferingFrame) {
  const std::string dir = test::scratch_dir();
  const std::string clip = make_clip(dir, kCases[0]);
  const std::string bin = test::bin("stereoretarget") + " -i " + clip + " --in-layout sbs --aspect 4:3 -o " + dir +
                          "/out.y4m --quiet";
  ASSERT_EQ(test::run(bin + " --record " + dir + "/ref.framecrc").exit_code, 0);
  // Corrupt the hash of frame 5, right eye.
  std::string text = test::read_file(dir + "/ref.framecrc");
  const std::size_t at = text.find("\n5, right,");
  ASSERT_NE(at, std::string::npos);
  const std::size_t hex = text.find("0x", at);
  text[hex + 2] = text[hex + 2] == '0' ? '1' : '0';
  test::write_text(dir + "/bad.framecrc", text);
  const auto r = test::run(bin + " --verify " + dir + "/bad.framecrc");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.stderr_text.find("frame 5 (right eye) differs"), std::string::npos) << r.stderr_text;
}

TEST(Replay, RunsAndThreadCountsGiveTheSameBits) {
  const std::string dir = test::scratch_dir();
  const std::string clip = make_clip(dir, kCases[0]);
  std::string hashes[4];
  const char* threads[4] = {"1", "1", "1", "2"};
  for (int i = 0; i < 4; ++i) {
    const std::string crc = dir + "/run" + std::to_string(i) + ".framecrc";
    const auto r = test::run(test::bin("stereoretarget") + " -i " + clip + " --in-layout sbs --aspect 4:3 --threads " +
                             threads[i] + " -o " + dir + "/out.mkv --quiet --record " + crc);
    ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
    hashes[i] = test::read_file(crc);
    EXPECT_GT(hashes[i].size(), 100u);
  }
  EXPECT_EQ(hashes[0], hashes[1]);
  EXPECT_EQ(hashes[0], hashes[2]);
  EXPECT_EQ(hashes[0], hashes[3]);
}

}  // namespace
}  // namespace sr
