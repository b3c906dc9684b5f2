#pragma once
// SIGINT and SIGTERM as a request to stop cleanly: the handler only records
// the signal (an atomic store is async-signal-safe), the frame loop polls it,
// stops reading, drains what it holds and finalises its output. The fourth
// signal restores the default action and re-raises it (as ffmpeg does), so a
// process stuck somewhere can still be killed from the keyboard, while one
// signal delivered twice (to the process and to its group) stays a clean stop.
namespace sr::platform {

void install_stop_signals();
// The signal number that asked to stop, or 0.
int stop_signal();
// For tests and for a user's quit key: behave as if `signal` arrived.
void request_stop(int signal);
void clear_stop();
const char* signal_name(int signal);

}  // namespace sr::platform
