#pragma once
// The command line of `stereoretarget`, parsed into settings. Parsing is a
// pure function so it is unit tested and fuzzed without running anything.
#include <optional>
#include <string>
#include <vector>

#include "platform/status.h"
#include "platform/stereo_layout.h"
#include "runtime/analysis/significance.h"
#include "runtime/out_layout.h"

namespace sr {

// Where the frames go: a file or pipe (VideoWriter), an SDL window, or a
// V4L2 output device (a v4l2loopback webcam).
enum class OutputKind { kFile, kDisplay, kV4l2 };

// The most threads a run takes without --threads.
constexpr int kDefaultThreadsMax = 16;

struct CommandLine {
  std::vector<std::string> inputs;           // one (packed or mono) or two (left, right)
  std::optional<StereoLayout> in_layout;     // empty = auto
  // Exactly one of aspect / size is set.
  int aspect_w = 0, aspect_h = 0;
  Size size;                                 // per-eye display size
  std::string method = "linear";  // becomes "floating" once the warp is the default
  OutLayout out_layout = OutLayout::kSame;
  bool out_layout_given = false;            // the display defaults to one eye unless asked
  std::string output;                       // as given to -o
  OutputKind output_kind = OutputKind::kFile;
  std::string v4l2_device;                  // -o v4l2:/dev/videoN
  std::string v4l2_format = "yuyv";         // --v4l2-format yuyv|yuv420
  bool aspect_from_display = false;         // --aspect display (with -o display)
  bool fullscreen = false;                  // --fullscreen (with -o display)
  bool pace = true;                         // --no-pace: display/v4l2 frames as fast as they come
  // --threads N; without it, the CPUs this process may run on (at most
  // kDefaultThreadsMax), as ffmpeg does: a player uses the machine unless
  // told otherwise, and the output bits do not depend on it.
  int threads = 0;
  int crf = 18;
  std::string stats_json;
  std::string export_warp;
  std::string record;   // --record FILE: per-frame hashes (frame_hash.h)
  std::string verify;   // --verify FILE: check against such a file
  bool quiet = false;
  bool help = false;
  // Warp methods.
  bool solver_cold = false;   // --solver-cold: every window starts cold
  bool solver_check = false;  // --solver-check: also solve to convergence, report error_px_max
  int grid_cols = 0, grid_rows = 0;  // --grid COLSxROWS (0: about 576 square cells, mesh.h default_grid)
  int window = 30;            // --window W: frames per solve (the latency is W - 1 frames)
  int stride = 8;             // --stride S: frames emitted per solve, 1 <= S <= W
  std::vector<ProtectRegion> protect;  // --protect T0-T1:X,Y,W,H (repeatable)
  std::string debug_dir;      // --debug-dir DIR
  int debug_every = 30;       // --debug-every N
  int max_memory_mib = 0;     // --max-memory MiB: refuse at open when the pools need more (0: no limit)
};

// Parses argv[1..argc). On error the Status message is the text that
// follows "stereoretarget: error: ".
Status parse_command_line(int argc, const char* const* argv, CommandLine* out);
// "W:H" (positive integers, or decimals like 2.39:1) and "WxH".
bool parse_aspect(const std::string& text, int* w, int* h);
bool parse_size(const std::string& text, Size* size);

const char* usage_text();

}  // namespace sr
