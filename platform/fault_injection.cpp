#include "platform/fault_injection.h"

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <string>

namespace sr::platform {

namespace {

bool parse_count(const std::string& text, int64_t* out) {
  if (text.empty() || text.size() > 12) return false;
  for (char c : text)
    if (c < '0' || c > '9') return false;
  *out = std::stoll(text);
  return true;
}

FaultPlan parse_plan(const char* text) {
  FaultPlan plan;
  if (text == nullptr) return plan;
  std::string all = text;
  std::size_t start = 0;
  while (start <= all.size()) {
    const std::size_t end = std::min(all.find(',', start), all.size());
    const std::string item = all.substr(start, end - start);
    start = end + 1;
    if (item.empty()) continue;
    int64_t n = 0;
    const std::size_t at = item.find('@'), eq = item.find('=');
    const std::string name = item.substr(0, std::min(at, eq));
    const std::string value = at != std::string::npos ? item.substr(at + 1)
                              : eq != std::string::npos ? item.substr(eq + 1) : "";
    bool ok = parse_count(value, &n);
    if (ok && (name == "sigint" || name == "sigterm")) {
      plan.signal = name == "sigint" ? SIGINT : SIGTERM;
      plan.signal_after_frame = n;
    } else if (ok && name == "nan") {
      plan.nan_significance_frame = n;
    } else if (ok && name == "solver-iterations" && n > 0 && n < 1000000) {
      plan.solver_iterations = static_cast<int>(n);
    } else {
      std::fprintf(stderr, "stereoretarget: warning: STEREORETARGET_FAULTS: ignored '%s'\n", item.c_str());
    }
  }
  return plan;
}

}  // namespace

const FaultPlan& fault_plan() {
  static const FaultPlan plan = parse_plan(std::getenv("STEREORETARGET_FAULTS"));
  return plan;
}

}  // namespace sr::platform
