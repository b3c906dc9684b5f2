// libFuzzer target: the command-line parser. The bytes are argv[1..]: one
// argument per run of bytes between NUL or newline separators (so a corpus
// file is readable as one option per line). parse_command_line must return a
// Status for any argv, and what it accepts must hold the invariants the
// pipeline relies on; a violated invariant traps, so libFuzzer reports it.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "runtime/options.h"

namespace {

// More arguments than any sensible command line: bounds the work per input.
constexpr std::size_t kMaxArguments = 64;

void check(bool condition) {
  if (!condition) __builtin_trap();
}

// What an accepted command line promises (options.h and the usage text).
void check_accepted(const sr::CommandLine& cl) {
  check(cl.inputs.size() <= 2);
  check(cl.threads >= 1 && cl.threads <= 64);
  check(cl.crf >= 0 && cl.crf <= 51);
  check(cl.max_memory_mib >= 0);
  check(cl.debug_every >= 1);
  if (cl.size.width != 0 || cl.size.height != 0) {
    check(cl.size.width >= 32 && cl.size.height >= 32);
    check(cl.size.width % 2 == 0 && cl.size.height % 2 == 0);
  }
  if (cl.aspect_w != 0 || cl.aspect_h != 0) {
    check(cl.aspect_w > 0 && cl.aspect_h > 0);
    // parse_aspect refuses anything beyond 16:1 either way.
    check(cl.aspect_w <= 16 * cl.aspect_h && cl.aspect_h <= 16 * cl.aspect_w);
  }
  for (const sr::ProtectRegion& p : cl.protect) {
    check(p.t0 >= 0 && p.t1 >= p.t0 && p.t1 <= 1e308);
    check(p.x >= 0 && p.y >= 0 && p.width > 0 && p.height > 0);
  }
  if (!cl.help) {
    // Without --help the parser insists on an input, an output and one target.
    check(!cl.inputs.empty() && !cl.output.empty());
  }
  check(sr::parse_out_layout(sr::out_layout_name(cl.out_layout)) == cl.out_layout);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  std::vector<std::string> arguments(1, "stereoretarget");
  std::string current;
  for (std::size_t i = 0; i < size; ++i) {
    const char ch = static_cast<char>(data[i]);
    if (ch == '\0' || ch == '\n') {
      arguments.push_back(current);
      current.clear();
      if (arguments.size() > kMaxArguments) return 0;
    } else {
      current.push_back(ch);
    }
  }
  if (!current.empty()) arguments.push_back(current);

  std::vector<const char*> argv;
  argv.reserve(arguments.size() + 1);
  for (const std::string& a : arguments) argv.push_back(a.c_str());
  argv.push_back(nullptr);  // as main() receives it

  sr::CommandLine cl;
  const sr::Status status = sr::parse_command_line(static_cast<int>(arguments.size()), argv.data(), &cl);
  if (status.is_ok()) {
    check_accepted(cl);
  } else {
    // The CLI prints the message after "stereoretarget: error: ": one line.
    check(!status.message().empty());
    check(status.message().find('\n') == std::string::npos);
  }
  return 0;
}
