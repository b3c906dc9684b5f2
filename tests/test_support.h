#pragma once
// Shared helpers of the test programs: a scratch folder per test, running the
// project's programs, and probing files with ffprobe.
#include <random>
#include <string>
#include <vector>

#include "platform/image.h"

namespace sr::test {

// A fresh empty folder under the build tree for the calling test
// (<build>/test-scratch/<suite>.<test>), removed and recreated on each call.
std::string scratch_dir();

// Whether the allocation counter (platform/alloc_counter.h, linked into the
// test program) counts an allocation made in project scope: the proof that a
// count of 0 around the code under test means something (as Eigen's
// nomalloc test first checks its hook).
bool alloc_counter_fires();

struct CommandResult {
  int exit_code = -1;      // exit status, or 128 + signal
  std::string stdout_text;
  std::string stderr_text;
};
// Runs `command` with /bin/sh -c, capturing both streams (through files, so
// large outputs cannot deadlock). A 240 s timeout kills it (exit 124).
CommandResult run(const std::string& command);

// Path of a built program, e.g. bin("stereoretarget").
std::string bin(const std::string& program);

// ffprobe -v error ... -of json; returns the JSON text ("" on failure).
std::string ffprobe_json(const std::string& path);

bool file_exists(const std::string& path);
std::string read_file(const std::string& path);

}  // namespace sr::test

namespace sr::test {
void write_text(const std::string& path, const std::string& text);
}  // namespace sr::test

namespace sr::test {
// Every visible sample of every plane from `rng` (padding untouched).
void fill_random(Image420& image, std::mt19937& rng);
}  // namespace sr::test

namespace sr::test {
// Makes a clip with the project's sample generator in `dir` (its truth in
// dir/truth.json); `args` are stereoretarget-sample options. Returns its path.
std::string make_sample(const std::string& dir, const std::string& args, const std::string& name = "sample.mkv");
// Video frames, and audio duration in seconds, of a file ffprobe reads
// (-1 when it cannot read it).
int64_t probe_video_frames(const std::string& path);
double probe_audio_seconds(const std::string& path);
}  // namespace sr::test

namespace sr::test {
// The names of this process's threads (/proc/self/task/*/comm), sorted.
std::vector<std::string> thread_names();
}  // namespace sr::test
