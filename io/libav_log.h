#pragma once
// libav prints its own diagnostics on standard error, which would break the
// project's promise of one `stereoretarget: error: ...` line. Programs call
// this once at start: libav stays quiet unless the environment variable
// STEREORETARGET_LIBAV_LOG names a level (quiet, error, warning, info, debug).
namespace sr {
void configure_libav_logging();
}  // namespace sr
