#include "tests/test_support.h"

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "platform/alloc_counter.h"

namespace sr::test {

bool alloc_counter_fires() {
  platform::alloc_counter_arm();
  {
    platform::ProjectScope scope;
    std::vector<int>* volatile v = new std::vector<int>(3);
    delete v;
  }
  platform::alloc_counter_disarm();
  return platform::alloc_counter_count() >= 1;
}

namespace fs = std::filesystem;

std::string scratch_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "no-test";
  for (char& ch : name)
    if (ch == '/') ch = '_';
  const fs::path dir = fs::path(SR_BIN_DIR).parent_path() / "test-scratch" / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir.string();
}

CommandResult run(const std::string& command) {
  static int counter = 0;
  const fs::path base = fs::path(SR_BIN_DIR).parent_path() / "test-scratch" /
                        ("cmd-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  const std::string out = base.string() + ".out", err = base.string() + ".err";
  fs::create_directories(base.parent_path());
  const std::string full = "timeout -k 5 240 /bin/sh -c '" + [&] {
    std::string escaped;
    for (char ch : command) escaped += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
    return escaped;
  }() + "' >" + out + " 2>" + err + " </dev/null";
  const int status = std::system(full.c_str());
  CommandResult result;
  if (WIFEXITED(status)) result.exit_code = WEXITSTATUS(status);
  else if (WIFSIGNALED(status)) result.exit_code = 128 + WTERMSIG(status);
  result.stdout_text = read_file(out);
  result.stderr_text = read_file(err);
  fs::remove(out);
  fs::remove(err);
  return result;
}

std::string bin(const std::string& program) { return std::string(SR_BIN_DIR) + "/" + program; }

std::string ffprobe_json(const std::string& path) {
  const CommandResult r =
      run("ffprobe -v error -show_streams -show_format -count_frames -of json '" + path + "'");
  return r.exit_code == 0 ? r.stdout_text : std::string();
}

bool file_exists(const std::string& path) { return fs::exists(path); }

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace sr::test

namespace sr::test {
void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}
}  // namespace sr::test

namespace sr::test {
void fill_random(Image420& image, std::mt19937& rng) {
  for (int p = 0; p < Image420::kPlanes; ++p)
    for (int r = 0; r < image.plane_height(p); ++r)
      for (int c = 0; c < image.plane_width(p); ++c) image.row(p, r)[c] = static_cast<uint8_t>(rng());
}
}  // namespace sr::test

namespace sr::test {

std::string make_sample(const std::string& dir, const std::string& args, const std::string& name) {
  const std::string path = dir + "/" + name;
  const CommandResult r = run(bin("stereoretarget-sample") + " -o " + path + " --truth " + dir + "/truth.json " + args);
  EXPECT_EQ(r.exit_code, 0) << r.stderr_text;
  return path;
}

int64_t probe_video_frames(const std::string& path) {
  const CommandResult r = run("ffprobe -v error -select_streams v:0 -count_frames -show_entries stream=nb_read_frames "
                              "-of default=nw=1:nk=1 '" + path + "'");
  if (r.exit_code != 0 || r.stdout_text.empty()) return -1;
  return std::stoll(r.stdout_text);
}

double probe_audio_seconds(const std::string& path) {
  // The end of the last audio packet: its pts plus its duration.
  const CommandResult r = run("ffprobe -v error -select_streams a:0 -show_entries packet=pts_time,duration_time "
                              "-of csv=p=0 '" + path + "' | tail -n 1");
  if (r.exit_code != 0 || r.stdout_text.empty()) return -1;
  const auto comma = r.stdout_text.find(',');
  if (comma == std::string::npos) return -1;
  return std::stod(r.stdout_text.substr(0, comma)) + std::stod(r.stdout_text.substr(comma + 1));
}

}  // namespace sr::test

namespace sr::test {
std::vector<std::string> thread_names() {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task", ec)) {
    std::string name = read_file(task.path().string() + "/comm");  // "" if the thread ended meanwhile
    while (!name.empty() && name.back() == '\n') name.pop_back();
    names.push_back(name);
  }
  std::sort(names.begin(), names.end());
  return names;
}
}  // namespace sr::test
