// stereoretarget: plays a stereoscopic video at another aspect ratio.
#include <csignal>
#include <cstdio>

#include "io/libav_log.h"
#include "runtime/file_pipeline.h"
#include "runtime/options.h"

int main(int argc, char** argv) {
  // A closed pipe must be an error value (EPIPE), not a silent death.
  std::signal(SIGPIPE, SIG_IGN);
  sr::configure_libav_logging();
  sr::CommandLine command_line;
  const sr::Status parsed = sr::parse_command_line(argc, argv, &command_line);
  if (!parsed.is_ok()) {
    std::fprintf(stderr, "stereoretarget: error: %s\n", parsed.message().c_str());
    return 2;
  }
  if (command_line.help) {
    std::fputs(sr::usage_text(), stdout);
    return 0;
  }
  const sr::Status status = sr::run_file_pipeline(command_line);
  if (!status.is_ok()) {
    std::fprintf(stderr, "stereoretarget: error: %s\n", status.message().c_str());
    return 1;
  }
  return 0;
}
