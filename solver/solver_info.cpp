#include "solver/solver_info.h"
namespace sr::solver {
int interface_version() { return 0; }
}  // namespace sr::solver
