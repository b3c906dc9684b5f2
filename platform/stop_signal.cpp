#include "platform/stop_signal.h"

#include <atomic>
#include <csignal>

namespace sr::platform {

namespace {

std::atomic<int> g_stop_signal{0};
std::atomic<int> g_signals_received{0};
static_assert(std::atomic<int>::is_always_lock_free, "the signal handler needs a lock-free store");

// Signals before the default action is restored. One press of Ctrl-C can
// arrive twice (the terminal signals the process group; timeout(1) and
// process managers signal both the process and its group), so a second
// signal must not kill a clean stop; the fourth does, as in ffmpeg.
constexpr int kSignalsToKill = 4;

extern "C" void on_stop_signal(int signal) {
  const int received = g_signals_received.fetch_add(1) + 1;
  int expected = 0;
  g_stop_signal.compare_exchange_strong(expected, signal);
  if (received >= kSignalsToKill) {
    // The clean stop is taking too long for the user.
    std::signal(signal, SIG_DFL);
    std::raise(signal);
  }
}

}  // namespace

void install_stop_signals() {
  struct sigaction action = {};
  action.sa_handler = on_stop_signal;
  sigemptyset(&action.sa_mask);
  // SA_RESTART: a read or write the signal interrupts is resumed, so libav
  // and stdio never see EINTR; the loop notices the flag at the next frame.
  action.sa_flags = SA_RESTART;
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

int stop_signal() { return g_stop_signal.load(std::memory_order_relaxed); }
void request_stop(int signal) { g_stop_signal.store(signal, std::memory_order_relaxed); }
void clear_stop() {
  g_stop_signal.store(0, std::memory_order_relaxed);
  g_signals_received.store(0, std::memory_order_relaxed);
}

const char* signal_name(int signal) {
  switch (signal) {
    case SIGINT: return "SIGINT";
    case SIGTERM: return "SIGTERM";
    default: return "a signal";
  }
}

}  // namespace sr::platform
