// stereoretarget: plays a stereoscopic video at another aspect ratio.
#include <csignal>
#include <cstdio>

#include "io/libav_log.h"
#include "platform/process_stats.h"
#include "platform/stop_signal.h"
#include "runtime/file_pipeline.h"
#include "runtime/options.h"

int main(int argc, char** argv) {
  // Before any thread exists: bounds the heap's fragmentation over a long
  // stream (platform/process_stats.h says why and what it measured).
  sr::platform::configure_heap_for_streaming();
  // A closed pipe must be an error value (EPIPE), not a silent death.
  std::signal(SIGPIPE, SIG_IGN);
  // A file over RLIMIT_FSIZE must be an error value (EFBIG), not a kill.
  std::signal(SIGXFSZ, SIG_IGN);
  sr::platform::install_stop_signals();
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
    // The shell's convention for a run a signal ended: 128 + its number.
    const int signal = sr::platform::stop_signal();
    return signal != 0 ? 128 + signal : 1;
  }
  return 0;
}
