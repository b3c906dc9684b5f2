#pragma once
// Faults injected on purpose, for the reliability tests (docs/FAULTS.md).
// Read once from the environment variable STEREORETARGET_FAULTS, a comma-
// separated list; unset (the normal case) injects nothing:
//   sigint@N, sigterm@N     raise the signal after output frame N is written
//   nan@N                   NaN in the significance of input frame N
//   solver-iterations=K     cap the solver at K iterations a window, so
//                           windows do not converge and fall back
// Real signals are raised (the handler runs as for a Ctrl-C), so what is
// tested is the path a user's interrupt takes, at an exact frame.
#include <cstdint>

namespace sr::platform {

struct FaultPlan {
  int signal = 0;                 // SIGINT or SIGTERM, or 0
  int64_t signal_after_frame = -1;
  int64_t nan_significance_frame = -1;
  int solver_iterations = 0;      // 0: the configured budget
};

// The plan parsed from the environment at first use (unknown items are
// reported once on stderr and ignored).
const FaultPlan& fault_plan();

}  // namespace sr::platform
