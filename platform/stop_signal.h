#pragma once
// SIGINT and SIGTERM as a request to stop cleanly: the handler only records
// the signal (an atomic store is async-signal-safe), the frame loop polls it,
// stops reading, drains what it holds and finalises its output. A second
// signal restores the default action and re-raises it, so a process that is
// stuck somewhere can still be killed by pressing Ctrl-C twice.
namespace sr::platform {

void install_stop_signals();
// The signal number that asked to stop, or 0.
int stop_signal();
// For tests and for a user's quit key: behave as if `signal` arrived.
void request_stop(int signal);
void clear_stop();
const char* signal_name(int signal);

}  // namespace sr::platform
