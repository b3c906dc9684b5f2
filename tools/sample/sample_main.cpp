// stereoretarget-sample: writes a synthetic stereo clip and its ground truth
// (docs/TRUTH.md). Other tools and tests call it by these option names.
#include <charconv>
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

#include "io/libav_log.h"
#include "io/video_writer.h"
#include "tools/sample/boxes.h"
#include "tools/sample/sample_generator.h"
#include "tools/sample/truth.h"

namespace {

constexpr const char* kUsage =
    "usage: stereoretarget-sample -o OUT --truth TRUTH.json [options]\n"
    "  -o OUT            output video (.mkv .mp4 .mov .nut .y4m, - for y4m on stdout)\n"
    "  --truth PATH      ground-truth JSON (docs/TRUTH.md)\n"
    "  --boxes PATH      also the objects' left-eye boxes for stereoretarget-eval --objects (docs/EVAL.md)\n"
    "  --size WxH        display size of each eye (default 640x360; even, >= 32)\n"
    "  --frames N        frame count (default 90)\n"
    "  --fps F           30, 29.97, 23.976, 30000/1001... (default 30)\n"
    "  --layout L        sbs | sbs-half | tab | tab-half (default sbs)\n"
    "  --objects K       foreground objects per scene, 0..16 (default 3)\n"
    "  --pan P           camera pan in display pixels per frame, may be fractional or negative (default 0)\n"
    "  --cuts K          scene cuts, evenly spread (default 0)\n"
    "  --audio           add a 440 Hz stereo tone at 48 kHz\n"
    "  --seed S          0..4294967295 (default 1)\n";

struct UsageError {
  std::string message;
};

int fail(int code, const std::string& message) {
  std::fprintf(stderr, "stereoretarget-sample: error: %s\n", message.c_str());
  return code;
}

template <typename T>
bool parse_integer(std::string_view s, T* out) {
  if (s.empty() || s[0] == '+') return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

bool parse_size(std::string_view s, sr::Size* out) {
  const auto x = s.find('x');
  if (x == std::string_view::npos) return false;
  return parse_integer(s.substr(0, x), &out->width) && parse_integer(s.substr(x + 1), &out->height);
}

bool parse_double(std::string_view s, double* out) {
  if (s.empty() || s[0] == '+') return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

std::string lower_extension(const std::string& path) {
  const auto slash = path.find_last_of('/');
  const auto dot = path.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  std::string ext = path.substr(dot + 1);
  for (char& c : ext) c = static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c);
  return ext;
}

std::string base_name(const std::string& path) {
  const auto slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

std::string stem(const std::string& name) {
  const auto dot = name.find_last_of('.');
  return dot == std::string::npos || dot == 0 ? name : name.substr(0, dot);
}

struct Options {
  std::string output, truth, boxes;
  bool audio = false;
  sr::sample::SampleSettings settings;
};

// Returns 0 when parsed, 1 after --help, else fills `error`.
int parse(int argc, char** argv, Options* o, std::string* error) {
  std::vector<std::string_view> args(argv + 1, argv + argc);
  for (std::size_t i = 0; i < args.size(); ++i) {
    std::string_view name = args[i];
    std::string_view value;
    bool has_inline = false;
    if (name.starts_with("--")) {
      if (const auto eq = name.find('='); eq != std::string_view::npos) {
        value = name.substr(eq + 1);
        name = name.substr(0, eq);
        has_inline = true;
      }
    }
    if (name == "-h" || name == "--help") return 1;
    if (name == "--audio") {
      if (has_inline) return *error = "--audio takes no value", -1;
      o->audio = true;
      continue;
    }
    static constexpr std::string_view kValued[] = {"-o", "--output", "--truth", "--boxes", "--size", "--frames",
                                                  "--fps", "--layout", "--objects", "--pan", "--cuts", "--seed"};
    bool known = false;
    for (std::string_view k : kValued) known = known || name == k;
    if (!known) return *error = "unknown option \"" + std::string(args[i]) + "\" (see --help)", -1;
    if (!has_inline) {
      if (i + 1 >= args.size()) return *error = std::string(name) + " needs a value", -1;
      value = args[++i];
    }
    const std::string v(value);
    auto bad = [&](const char* what) { *error = std::string(name) + ": expected " + what + ", got \"" + v + "\""; };
    if (name == "-o" || name == "--output") {
      if (v.empty()) return *error = "-o needs a file name", -1;
      o->output = v;
    } else if (name == "--truth") {
      if (v.empty()) return *error = "--truth needs a file name", -1;
      o->truth = v;
    } else if (name == "--boxes") {
      if (v.empty()) return *error = "--boxes needs a file name", -1;
      o->boxes = v;
    } else if (name == "--size") {
      if (!parse_size(value, &o->settings.eye_size)) return bad("WxH, e.g. 640x360"), -1;
    } else if (name == "--frames") {
      if (!parse_integer(value, &o->settings.frames)) return bad("an integer"), -1;
    } else if (name == "--fps") {
      const sr::Status s = sr::sample::parse_frame_rate(value, &o->settings.frame_rate);
      if (!s.is_ok()) return *error = s.message(), -1;
    } else if (name == "--layout") {
      const auto layout = sr::parse_stereo_layout(value);
      if (!layout || *layout == sr::StereoLayout::kMono) return bad("sbs, sbs-half, tab or tab-half"), -1;
      o->settings.layout = *layout;
    } else if (name == "--objects") {
      if (!parse_integer(value, &o->settings.objects)) return bad("an integer"), -1;
    } else if (name == "--pan") {
      if (!parse_double(value, &o->settings.pan_px_per_frame)) return bad("a number"), -1;
    } else if (name == "--cuts") {
      if (!parse_integer(value, &o->settings.cuts)) return bad("an integer"), -1;
    } else if (name == "--seed") {
      if (!parse_integer(value, &o->settings.seed)) return bad("an integer 0..4294967295"), -1;
    }
  }
  if (o->output.empty()) return *error = "missing -o OUT", -1;
  if (o->truth.empty()) return *error = "missing --truth TRUTH.json", -1;
  if (o->truth == o->output) return *error = "-o and --truth name the same file", -1;
  if (!o->boxes.empty() && (o->boxes == o->output || o->boxes == o->truth))
    return *error = "--boxes names the same file as " + std::string(o->boxes == o->output ? "-o" : "--truth"), -1;
  const sr::Status s = sr::sample::validate(o->settings);
  if (!s.is_ok()) return *error = s.message(), -1;
  if (o->audio) {
    const std::string ext = lower_extension(o->output);
    if (o->output == "-" || ext == "y4m" || ext == "png" || ext.empty())
      return *error = "--audio needs a container that holds audio (.mkv, .mp4, .mov or .nut), not " + o->output, -1;
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  std::string error;
  const int parsed = parse(argc, argv, &opt, &error);
  if (parsed == 1) {
    std::fputs(kUsage, stdout);
    return 0;
  }
  if (parsed != 0) return fail(2, error);

  // Success prints one line; libav's encoder chatter would bury it.
  sr::configure_libav_logging();
  sr::sample::SampleGenerator gen;
  sr::Status s = gen.open(opt.settings);
  if (!s.is_ok()) return fail(2, s.message());

  const sr::sample::SampleSettings& st = opt.settings;
  sr::WriterSettings ws;
  ws.path = opt.output;
  ws.size = gen.packed_size();
  ws.frame_rate = st.frame_rate;
  ws.time_base = sr::Rational{st.frame_rate.den, st.frame_rate.num};  // pts = frame index
  ws.layout = st.layout;
  ws.encode_threads = 1;  // one thread: the same bytes on every run
  if (opt.audio) {
    ws.audio_encode_sample_rate = sr::sample::kAudioRate;
    ws.audio_encode_channels = 2;
  }
  sr::VideoWriter writer;
  s = writer.open(ws);
  if (!s.is_ok()) return fail(1, s.message());

  sr::sample::TruthFile truth = gen.truth_header();
  truth.per_frame.resize(st.frames);
  std::vector<float> audio(2 * static_cast<std::size_t>(gen.audio_frame_capacity() + 1));
  for (int t = 0; t < st.frames; ++t) {
    s = gen.render(t);
    if (s.is_ok()) s = writer.write_video(gen.packed(), t);
    if (s.is_ok() && opt.audio) {
      const int n = gen.audio_samples(t, audio.data());
      if (n > 0) s = writer.write_audio_samples(audio.data(), n);
    }
    if (!s.is_ok()) {
      writer.abort();
      return fail(1, s.message());
    }
    gen.frame_truth(&truth.per_frame[t]);
  }
  s = writer.close();
  if (!s.is_ok()) return fail(1, s.message());
  s = sr::sample::save_truth(truth, opt.truth);
  if (!s.is_ok()) return fail(1, s.message());
  if (!opt.boxes.empty()) {
    // The boxes name the clip after its video, as the evaluation does (--name).
    const std::string source = opt.output == "-" ? std::string("-") : base_name(opt.output);
    s = sr::sample::save_boxes(truth, opt.output == "-" ? std::string("sample") : stem(source), source, opt.boxes);
    if (!s.is_ok()) return fail(1, s.message());
  }
  std::fprintf(stderr, "wrote %s (%d frames, %dx%d per eye, %s) and %s%s%s\n", opt.output.c_str(), st.frames,
               st.eye_size.width, st.eye_size.height, sr::stereo_layout_name(st.layout), opt.truth.c_str(),
               opt.boxes.empty() ? "" : " and ", opt.boxes.c_str());
  return 0;
}
