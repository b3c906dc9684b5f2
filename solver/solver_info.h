#pragma once
// Placeholder interface of the warp solver library. The floating-boundary
// energy (Eq. 2-6 of the paper) and its conjugate-gradient solver land here
// with the solver issue; until then no method uses this library.
namespace sr::solver {
// Version of the solver interface, bumped when the exported warp changes.
int interface_version();
}  // namespace sr::solver
