#include "runtime/options.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>

#include "platform/process_stats.h"

namespace sr {

namespace {

bool parse_positive_int(const std::string& text, int* value) {
  if (text.empty() || text.size() > 9) return false;
  int v = 0;
  const auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || ptr != text.data() + text.size() || v <= 0) return false;
  *value = v;
  return true;
}

// A positive decimal with at most three fractional digits, as a multiple of
// 1/1000 (so "2.39" is 2390).
bool parse_milli(const std::string& text, long* milli) {
  const auto dot = text.find('.');
  const std::string whole = text.substr(0, dot);
  const std::string frac = dot == std::string::npos ? "" : text.substr(dot + 1);
  if (whole.empty() || frac.size() > 3 || (dot != std::string::npos && frac.empty())) return false;
  for (char ch : whole + frac)
    if (ch < '0' || ch > '9') return false;
  if (whole.size() > 6) return false;
  long v = std::atol(whole.c_str()) * 1000;
  long scale = 100;
  for (char ch : frac) {
    v += (ch - '0') * scale;
    scale /= 10;
  }
  if (v <= 0) return false;
  *milli = v;
  return true;
}

long gcd(long a, long b) { return b == 0 ? a : gcd(b, a % b); }

}  // namespace

bool parse_aspect(const std::string& text, int* w, int* h) {
  const auto colon = text.find(':');
  if (colon == std::string::npos) return false;
  long a = 0, b = 0;
  if (!parse_milli(text.substr(0, colon), &a) || !parse_milli(text.substr(colon + 1), &b)) return false;
  const long g = gcd(a, b);
  a /= g;
  b /= g;
  // Aspects beyond 16:1 either way are not a display.
  if (a > 16 * b || b > 16 * a) return false;
  *w = static_cast<int>(a);
  *h = static_cast<int>(b);
  return true;
}

bool parse_size(const std::string& text, Size* size) {
  const auto x = text.find('x');
  if (x == std::string::npos) return false;
  Size s;
  if (!parse_positive_int(text.substr(0, x), &s.width) || !parse_positive_int(text.substr(x + 1), &s.height))
    return false;
  *size = s;
  return true;
}

const char* usage_text() {
  return "usage: stereoretarget -i IN [-i IN_RIGHT] [--in-layout auto|sbs|sbs-half|tab|tab-half|mono]\n"
         "                      (--aspect W:H | --size WxH) [--method floating|fixed|linear|crop|letterbox|nonlinear|widezoom]\n"
         "                      [--out-layout same|sbs|sbs-half|tab|tab-half|left|right|anaglyph|anaglyph-dubois]\n"
         "                      -o OUT [--threads N] [--crf N] [--stats-json FILE] [--export-warp FILE]\n"
         "                      [--record FILE] [--verify FILE] [--quiet]\n"
         "                      [--protect T0-T1:X,Y,W,H]... [--debug-dir DIR [--debug-every N]]\n"
         "                      [--solver-cold] [--solver-check] [--grid COLSxROWS] [--window W] [--stride S]\n"
         "                      [--max-memory MiB]\n"
         "                      [--fullscreen] [--v4l2-format yuyv|yuv420] [--no-pace]\n"
         "  IN: a file, or - for standard input.\n"
         "  OUT: a file (.mkv .mp4 .mov .nut .y4m .png), - for yuv4mpeg on standard output,\n"
         "       display for a window (--aspect display follows its shape; keys: space pause,\n"
         "       o original/retargeted, q quit), or v4l2:/dev/videoN for a v4l2loopback webcam.\n"
         "  --aspect and --size are per eye, in display geometry.\n"
         "  --threads N: default, the CPUs this process may use (the output is the same bits).\n"
         "  --window W (default 30) frames are solved together and S (default 8) emitted\n"
         "  per solve; a frame waits at most W + S frames (W - 1 with --threads 1).\n"
         "  --grid: the mesh (default ~576 cells).\n";
}

Status parse_command_line(int argc, const char* const* argv, CommandLine* out) {
  CommandLine cl;
  bool have_aspect = false, have_size = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&](std::string* v) -> Status {
      if (i + 1 >= argc) return invalid_argument("option " + arg + " needs a value");
      *v = argv[++i];
      return Status::ok();
    };
    std::string v;
    if (arg == "-h" || arg == "--help") {
      cl.help = true;
    } else if (arg == "-i") {
      SR_RETURN_IF_ERROR(value(&v));
      if (cl.inputs.size() == 2) return invalid_argument("at most two -i inputs (left and right)");
      cl.inputs.push_back(v);
    } else if (arg == "--in-layout") {
      SR_RETURN_IF_ERROR(value(&v));
      if (v == "auto") {
        cl.in_layout.reset();
      } else {
        cl.in_layout = parse_stereo_layout(v);
        if (!cl.in_layout) return invalid_argument("unknown --in-layout '" + v + "' (auto, sbs, sbs-half, tab, tab-half, mono)");
      }
    } else if (arg == "--aspect") {
      SR_RETURN_IF_ERROR(value(&v));
      if (v == "display") {
        cl.aspect_from_display = true;
        cl.aspect_w = cl.aspect_h = 0;
      } else if (!parse_aspect(v, &cl.aspect_w, &cl.aspect_h))
        return invalid_argument("malformed --aspect '" + v + "' (expected W:H, e.g. 4:3, or display)");
      else
        cl.aspect_from_display = false;
      have_aspect = true;
    } else if (arg == "--size") {
      SR_RETURN_IF_ERROR(value(&v));
      if (!parse_size(v, &cl.size)) return invalid_argument("malformed --size '" + v + "' (expected WxH, e.g. 480x360)");
      if (cl.size.width < 32 || cl.size.height < 32)
        return invalid_argument("--size " + v + " is under 32 pixels on a side");
      if (cl.size.width % 2 || cl.size.height % 2)
        return invalid_argument("--size " + v + " must be even on both axes (4:2:0 output)");
      have_size = true;
    } else if (arg == "--method") {
      SR_RETURN_IF_ERROR(value(&cl.method));
    } else if (arg == "--out-layout") {
      SR_RETURN_IF_ERROR(value(&v));
      const auto l = parse_out_layout(v);
      if (!l) return invalid_argument("unknown --out-layout '" + v + "' (same, sbs, sbs-half, tab, tab-half, left, right, anaglyph, anaglyph-dubois)");
      cl.out_layout = *l;
      cl.out_layout_given = true;
    } else if (arg == "-o") {
      SR_RETURN_IF_ERROR(value(&cl.output));
    } else if (arg == "--v4l2-format") {
      SR_RETURN_IF_ERROR(value(&cl.v4l2_format));
      if (cl.v4l2_format != "yuyv" && cl.v4l2_format != "yuv420")
        return invalid_argument("unknown --v4l2-format '" + cl.v4l2_format + "' (yuyv, yuv420)");
    } else if (arg == "--fullscreen") {
      cl.fullscreen = true;
    } else if (arg == "--no-pace") {
      cl.pace = false;
    } else if (arg == "--threads") {
      SR_RETURN_IF_ERROR(value(&v));
      if (!parse_positive_int(v, &cl.threads) || cl.threads > 64)
        return invalid_argument("--threads needs a whole number from 1 to 64, not '" + v + "'");
    } else if (arg == "--crf") {
      SR_RETURN_IF_ERROR(value(&v));
      if (v == "0") cl.crf = 0;
      else if (!parse_positive_int(v, &cl.crf) || cl.crf > 51)
        return invalid_argument("--crf needs a whole number from 0 to 51, not '" + v + "'");
    } else if (arg == "--stats-json") {
      SR_RETURN_IF_ERROR(value(&cl.stats_json));
    } else if (arg == "--export-warp") {
      SR_RETURN_IF_ERROR(value(&cl.export_warp));
    } else if (arg == "--record") {
      SR_RETURN_IF_ERROR(value(&cl.record));
    } else if (arg == "--verify") {
      SR_RETURN_IF_ERROR(value(&cl.verify));
    } else if (arg == "--max-memory") {
      SR_RETURN_IF_ERROR(value(&v));
      if (!parse_positive_int(v, &cl.max_memory_mib))
        return invalid_argument("--max-memory needs a positive number of MiB, not '" + v + "'");
    } else if (arg == "--grid") {
      SR_RETURN_IF_ERROR(value(&v));
      Size grid;
      if (!parse_size(v, &grid) || grid.width < 4 || grid.height < 4 || grid.width > 256 || grid.height > 256)
        return invalid_argument("--grid needs COLSxROWS, each from 4 to 256 cells, not '" + v + "'");
      cl.grid_cols = grid.width;
      cl.grid_rows = grid.height;
    } else if (arg == "--window") {
      SR_RETURN_IF_ERROR(value(&v));
      if (!parse_positive_int(v, &cl.window) || cl.window < 2 || cl.window > 120)
        return invalid_argument("--window needs a whole number of frames from 2 to 120, not '" + v + "'");
    } else if (arg == "--stride") {
      SR_RETURN_IF_ERROR(value(&v));
      if (!parse_positive_int(v, &cl.stride) || cl.stride > 120)
        return invalid_argument("--stride needs a whole number of frames from 1 to 120, not '" + v + "'");
    } else if (arg == "--solver-cold") {
      cl.solver_cold = true;
    } else if (arg == "--solver-check") {
      cl.solver_check = true;
    } else if (arg == "--protect") {
      SR_RETURN_IF_ERROR(value(&v));
      ProtectRegion region;
      SR_RETURN_IF_ERROR(parse_protect(v, &region));
      cl.protect.push_back(region);
    } else if (arg == "--debug-dir") {
      SR_RETURN_IF_ERROR(value(&cl.debug_dir));
    } else if (arg == "--debug-every") {
      SR_RETURN_IF_ERROR(value(&v));
      if (!parse_positive_int(v, &cl.debug_every))
        return invalid_argument("--debug-every needs a positive whole number, not '" + v + "'");
    } else if (arg == "--quiet" || arg == "-q") {
      cl.quiet = true;
    } else {
      return invalid_argument("unknown option '" + arg + "' (see --help)");
    }
  }
  // At most 16 by default, libavcodec's own cap for its automatic thread
  // count: beyond the retargeter's two, the threads go to the decoder, whose
  // frame threads each hold pictures.
  if (cl.threads == 0) cl.threads = std::clamp(platform::usable_cpu_count(), 1, kDefaultThreadsMax);
  if (cl.help) {
    *out = cl;
    return Status::ok();
  }
  if (cl.inputs.empty()) return invalid_argument("no input: give -i IN");
  if (cl.output.empty()) return invalid_argument("no output: give -o OUT (a file, or - for standard output)");
  if (have_aspect == have_size) return invalid_argument("give exactly one of --aspect W:H and --size WxH");
  if (cl.stride > cl.window)
    return invalid_argument("--stride " + std::to_string(cl.stride) + " is longer than the window of " +
                            std::to_string(cl.window) + " frames (--window)");
  if (cl.output == "display") {
    cl.output_kind = OutputKind::kDisplay;
  } else if (cl.output.rfind("v4l2:", 0) == 0) {
    cl.output_kind = OutputKind::kV4l2;
    cl.v4l2_device = cl.output.substr(5);
    if (cl.v4l2_device.empty()) return invalid_argument("-o v4l2: needs a device, e.g. -o v4l2:/dev/video0");
  }
  if (cl.aspect_from_display && cl.output_kind != OutputKind::kDisplay)
    return invalid_argument("--aspect display needs -o display");
  if (cl.fullscreen && cl.output_kind != OutputKind::kDisplay) return invalid_argument("--fullscreen needs -o display");
  // A monitor shows one picture: one eye unless another layout is asked for.
  if (cl.output_kind == OutputKind::kDisplay && !cl.out_layout_given) cl.out_layout = OutLayout::kLeft;
  if (cl.inputs.size() == 2 && cl.in_layout && *cl.in_layout != StereoLayout::kMono)
    return invalid_argument("two inputs are the left and right eyes; --in-layout must be auto or mono");
  if (cl.inputs.size() == 2 && cl.inputs[0] == "-" && cl.inputs[1] == "-")
    return invalid_argument("standard input can feed only one of the two inputs");
  *out = cl;
  return Status::ok();
}

}  // namespace sr
