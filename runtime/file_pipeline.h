#pragma once
// The command-line program's run: read (one packed input, or two eye files),
// retarget through the Retargeter, write (file or pipe), export warps and
// stats. Everything sized at open; the frame loop only moves pixels.
#include "runtime/options.h"
#include "platform/status.h"

namespace sr {

// Runs one retargeting job. Warnings go to standard error as
// "stereoretarget: warning: ..."; a returned error is reported by the caller.
Status run_file_pipeline(const CommandLine& command_line);

}  // namespace sr
