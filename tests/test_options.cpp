#include <gtest/gtest.h>
#include <sched.h>

#include <algorithm>
#include <vector>

#include "platform/process_stats.h"
#include "runtime/options.h"

namespace sr {
namespace {

Status parse(std::vector<const char*> args, CommandLine* cl) {
  args.insert(args.begin(), "stereoretarget");
  return parse_command_line(static_cast<int>(args.size()), args.data(), cl);
}

TEST(Options, FullCommandLine) {
  CommandLine cl;
  ASSERT_TRUE(parse({"-i", "a.mkv", "-i", "b.mkv", "--in-layout", "mono", "--aspect", "4:3", "--method", "crop",
                     "--out-layout", "tab-half", "-o", "out.mp4", "--threads", "2", "--stats-json", "s.json",
                     "--export-warp", "w.jsonl", "--quiet"},
                    &cl)
                  .is_ok());
  EXPECT_EQ(cl.inputs, (std::vector<std::string>{"a.mkv", "b.mkv"}));
  EXPECT_EQ(cl.aspect_w, 4);
  EXPECT_EQ(cl.aspect_h, 3);
  EXPECT_EQ(cl.method, "crop");
  EXPECT_EQ(cl.out_layout, OutLayout::kTabHalf);
  EXPECT_EQ(cl.output, "out.mp4");
  EXPECT_EQ(cl.threads, 2);
  EXPECT_EQ(cl.stats_json, "s.json");
  EXPECT_EQ(cl.export_warp, "w.jsonl");
  EXPECT_TRUE(cl.quiet);
}

// Without --threads the program uses the CPUs it may run on: its affinity
// mask, so a taskset (here: this thread pinned to one CPU) gives one thread.
TEST(Options, ThreadsDefaultToTheUsableCpus) {
  cpu_set_t saved;
  ASSERT_EQ(sched_getaffinity(0, sizeof saved, &saved), 0);
  CommandLine cl;
  ASSERT_TRUE(parse({"-i", "a", "-o", "b", "--aspect", "4:3"}, &cl).is_ok());
  EXPECT_EQ(cl.threads, std::min(CPU_COUNT(&saved), kDefaultThreadsMax));
  int first = 0;
  while (!CPU_ISSET(first, &saved)) ++first;
  cpu_set_t one;
  CPU_ZERO(&one);
  CPU_SET(first, &one);
  ASSERT_EQ(sched_setaffinity(0, sizeof one, &one), 0);
  EXPECT_EQ(platform::usable_cpu_count(), 1);
  ASSERT_TRUE(parse({"-i", "a", "-o", "b", "--aspect", "4:3"}, &cl).is_ok());
  EXPECT_EQ(cl.threads, 1);
  ASSERT_TRUE(parse({"-i", "a", "-o", "b", "--aspect", "4:3", "--threads", "2"}, &cl).is_ok());
  EXPECT_EQ(cl.threads, 2) << "an explicit --threads wins";
  ASSERT_EQ(sched_setaffinity(0, sizeof saved, &saved), 0);
}

TEST(Options, MeshAndWindow) {
  CommandLine cl;
  ASSERT_TRUE(parse({"-i", "a", "-o", "b", "--aspect", "4:3"}, &cl).is_ok());
  EXPECT_EQ(cl.grid_cols, 0);  // the default grid
  EXPECT_EQ(cl.window, 30);
  EXPECT_EQ(cl.stride, 8);
  ASSERT_TRUE(parse({"-i", "a", "-o", "b", "--aspect", "4:3", "--grid", "16x9", "--window", "12", "--stride", "12"}, &cl)
                  .is_ok());
  EXPECT_EQ(cl.grid_cols, 16);
  EXPECT_EQ(cl.grid_rows, 9);
  EXPECT_EQ(cl.window, 12);
  EXPECT_EQ(cl.stride, 12);
}

TEST(Options, AspectForms) {
  int w = 0, h = 0;
  ASSERT_TRUE(parse_aspect("16:9", &w, &h));
  EXPECT_EQ(w, 16);
  EXPECT_EQ(h, 9);
  ASSERT_TRUE(parse_aspect("2.39:1", &w, &h));
  EXPECT_EQ(w, 239);
  EXPECT_EQ(h, 100);
  ASSERT_TRUE(parse_aspect("8:6", &w, &h));
  EXPECT_EQ(w, 4);
  EXPECT_EQ(h, 3);
  for (const char* bad : {"", "4", "4:", ":3", "4:0", "0:3", "-4:3", "4:3:2", "a:b", "4.:3", "1:100", "4x3", "1.2345:1"})
    EXPECT_FALSE(parse_aspect(bad, &w, &h)) << bad;
}

TEST(Options, SizeForms) {
  Size s;
  ASSERT_TRUE(parse_size("480x360", &s));
  EXPECT_EQ(s, (Size{480, 360}));
  for (const char* bad : {"", "480", "480x", "x360", "480x-2", "480X360", "4 80x360", "99999999999x1"})
    EXPECT_FALSE(parse_size(bad, &s)) << bad;
}

TEST(Options, Errors) {
  CommandLine cl;
  struct Case {
    std::vector<const char*> args;
    const char* message_part;
  };
  const std::vector<Case> cases = {
      {{"-o", "x.mkv", "--aspect", "4:3"}, "no input"},
      {{"-i", "a", "--aspect", "4:3"}, "no output"},
      {{"-i", "a", "-o", "b"}, "exactly one of"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--size", "480x360"}, "exactly one of"},
      {{"-i", "a", "-o", "b", "--aspect", "four:3"}, "malformed --aspect"},
      {{"-i", "a", "-o", "b", "--size", "480by360"}, "malformed --size"},
      {{"-i", "a", "-o", "b", "--size", "16x16"}, "under 32"},
      {{"-i", "a", "-o", "b", "--size", "481x360"}, "even"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--in-layout", "sideways"}, "--in-layout"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--out-layout", "diagonal"}, "--out-layout"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--threads", "0"}, "--threads"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--bogus"}, "unknown option"},
      {{"-i", "a", "-o", "b", "--aspect"}, "needs a value"},
      {{"-i", "a", "-i", "b", "-i", "c", "-o", "d", "--aspect", "4:3"}, "at most two"},
      {{"-i", "a", "-i", "b", "--in-layout", "sbs", "-o", "d", "--aspect", "4:3"}, "two inputs"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--grid", "3x18"}, "--grid needs COLSxROWS, each from 4 to 256"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--grid", "32x300"}, "--grid needs"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--grid", "32"}, "--grid needs"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--window", "1"}, "--window needs a whole number of frames from 2"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--window", "121"}, "--window needs"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--stride", "0"}, "--stride needs"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--stride", "31"}, "--stride 31 is longer than the window of 30"},
      {{"-i", "a", "-o", "b", "--aspect", "4:3", "--window", "12", "--stride", "13"}, "--stride 13 is longer"},
  };
  for (const Case& c : cases) {
    const Status s = parse(c.args, &cl);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << c.message_part;
    EXPECT_NE(s.message().find(c.message_part), std::string::npos) << s.message();
    EXPECT_EQ(s.message().find('\n'), std::string::npos);
  }
}

}  // namespace
}  // namespace sr
