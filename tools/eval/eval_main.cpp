// stereoretarget-eval: runs every method through the built stereoretarget
// program, reads the exported warps (docs/WARP_FORMAT.md) and reports the
// metrics of docs/EVAL.md per clip, as JSON, a markdown table and plots.
//
//   stereoretarget-eval -i IN [-i IN_RIGHT] [--in-layout L] [--truth TRUTH.json]
//       [--objects BOXES.json] (--aspect W:H | --size WxH) [--methods a,b,...]
//       --json OUT.json [--markdown OUT.md] [--plots DIR] [--sheets DIR]
//       [--name CLIP] [--keep-temp]
//   stereoretarget-eval --summarize OUT.md [--title T] RESULT.json...
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "platform/stereo_layout.h"
#include "io/video_reader.h"
#include "io/video_writer.h"
#include "platform/image.h"
#include "tools/eval/features.h"
#include "tools/eval/metrics.h"
#include "tools/eval/objects.h"
#include "tools/eval/plot.h"
#include "tools/sample/truth.h"

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

namespace sr::eval {
namespace {

const char* const kAllMethods = "floating,fixed,linear,crop,letterbox,nonlinear,widezoom";
const char* const kMetricKeys[] = {"ccef_t",
                                   "ccef_d",
                                   "shape_distortion",
                                   "salient_kept",
                                   "shape_distortion_texture",
                                   "salient_kept_texture",
                                   "vertical_disparity_max",
                                   "vertical_disparity_mean",
                                   "jitter",
                                   "uncovered_pixels"};
// The headline figures, on the object boxes (docs/EVAL.md), and how
// --summarize folds them over the clips with watched objects.
enum class Fold { kMean, kMin, kMax };
struct HeadlineKey {
  const char* key;
  Fold fold;
};
const HeadlineKey kHeadlineKeys[] = {{"object_aspect_mean", Fold::kMean}, {"object_aspect_p95", Fold::kMax},
                                     {"object_scale_mean", Fold::kMean},  {"object_scale_min", Fold::kMin},
                                     {"object_kept_mean", Fold::kMean},   {"object_kept_min", Fold::kMin},
                                     {"jump_px", Fold::kMax}};

struct Options {
  std::vector<std::string> inputs;
  std::string in_layout, truth, objects, aspect, size, json_out, markdown, plots, sheets, name;
  std::vector<std::string> methods;
  bool keep_temp = false;
  // --summarize
  std::string summarize, title;
  std::vector<std::string> results;
};

[[noreturn]] void usage_error(const std::string& m) {
  std::fprintf(stderr, "stereoretarget-eval: error: %s\n", m.c_str());
  std::exit(2);
}
[[noreturn]] void fail(const std::string& m) {
  std::fprintf(stderr, "stereoretarget-eval: error: %s\n", m.c_str());
  std::exit(1);
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, sep))
    if (!item.empty()) out.push_back(item);
  return out;
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) usage_error(a + " needs a value");
      return argv[++i];
    };
    if (a == "-i") o.inputs.push_back(value());
    else if (a == "--in-layout") o.in_layout = value();
    else if (a == "--truth") o.truth = value();
    else if (a == "--objects") o.objects = value();
    else if (a == "--aspect") o.aspect = value();
    else if (a == "--size") o.size = value();
    else if (a == "--methods") o.methods = split(value(), ',');
    else if (a == "--json") o.json_out = value();
    else if (a == "--markdown") o.markdown = value();
    else if (a == "--plots") o.plots = value();
    else if (a == "--sheets") o.sheets = value();
    else if (a == "--name") o.name = value();
    else if (a == "--keep-temp") o.keep_temp = true;
    else if (a == "--summarize") o.summarize = value();
    else if (a == "--title") o.title = value();
    else if (!a.empty() && a[0] != '-' && !o.summarize.empty()) o.results.push_back(a);
    else usage_error("unknown option '" + a + "'");
  }
  if (!o.summarize.empty()) {
    if (o.results.empty()) usage_error("--summarize needs result JSON files");
    return o;
  }
  if (o.inputs.empty() || o.inputs.size() > 2) usage_error("give -i IN or -i LEFT -i RIGHT");
  if (o.aspect.empty() == o.size.empty()) usage_error("give exactly one of --aspect W:H and --size WxH");
  if (o.json_out.empty()) usage_error("--json OUT.json is required");
  if (o.methods.empty()) o.methods = split(kAllMethods, ',');
  for (const std::string& m : o.methods)
    if ((std::string(",") + kAllMethods + ",").find("," + m + ",") == std::string::npos)
      usage_error("unknown method '" + m + "' (" + std::string(kAllMethods) + ")");
  if (o.name.empty()) o.name = fs::path(o.truth.empty() ? o.inputs[0] : o.inputs[0]).stem().string();
  return o;
}

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::string self_dir() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string(".") : p.parent_path().string();
}

// ---- what is measured on the source, independent of the method

struct SourceTrajectory {
  int eye = 0;
  std::vector<int> frames;
  std::vector<Point> points;
};
struct SourceCorrespondence {
  int frame = 0;
  Point left, right;
};
struct SalientFrame {
  int frame = 0, eye = 0;
  std::vector<float> weights;  // source display eye size
};
struct SourceMeasure {
  Size eye;  // display
  int frames = 0;
  bool from_truth = false;
  std::vector<int> cuts;  // the truth's scene cuts (synthetic clips)
  std::vector<SourceTrajectory> trajectories;
  std::vector<SourceCorrespondence> correspondences;
  // With truth: the foreground masks (salient_kept, shape_distortion).
  // Without: the texture proxy (salient_kept_texture, ...texture).
  std::vector<SalientFrame> salient;
  // Without truth: the floating run's significance as weights, on the eye
  // frames of `salient` whose significance is not all at the floor
  // (salient_kept, shape_distortion); the others are counted, and skipped.
  std::vector<SalientFrame> significance;
  int significance_degenerate = 0;
};

SourceMeasure measure_truth(const sample::TruthFile& t) {
  SourceMeasure m;
  m.eye = t.eye_size;
  m.frames = t.frames;
  m.from_truth = true;
  m.cuts = t.cuts;
  const int w = t.eye_size.width, h = t.eye_size.height;
  // Trajectories: object centres per eye and id (ids are unique per scene).
  std::map<std::pair<int, int>, SourceTrajectory> by_id;
  for (const sample::FrameTruth& f : t.per_frame)
    for (int e = 0; e < 2; ++e)
      for (const sample::EyeObject& o : f.eyes[e].objects) {
        SourceTrajectory& tr = by_id[{e, o.id}];
        tr.eye = e;
        tr.frames.push_back(f.frame);
        tr.points.push_back(Point{o.center_x, o.center_y});
      }
  for (auto& [key, tr] : by_id) m.trajectories.push_back(std::move(tr));
  // Correspondences: a grid over the left eye; a point is the background
  // (its disparity) or the object whose mask holds it; kept when the same
  // label is visible at x - d in the right eye.
  const int step = std::max(4, w / 64);
  std::vector<int> label[2];
  std::vector<uint8_t> bitmap;
  for (const sample::FrameTruth& f : t.per_frame) {
    for (int e = 0; e < 2; ++e) {
      label[e].assign(static_cast<std::size_t>(w) * h, 0);
      for (const sample::EyeObject& o : f.eyes[e].objects)
        for (const sample::MaskRun& r : o.runs)
          for (int x = std::max(0, r.x); x < std::min(w, r.x + r.length); ++x)
            if (r.y >= 0 && r.y < h) label[e][static_cast<std::size_t>(r.y) * w + x] = o.id;
    }
    for (int y = step / 2; y < h; y += step)
      for (int x = step / 2; x < w; x += step) {
        const int id = label[0][static_cast<std::size_t>(y) * w + x];
        const sample::EyeObject* o = id ? f.eyes[0].find(id) : nullptr;
        const int d = o ? o->disparity : t.background_disparity;
        const int xr = x - d;
        if (xr < 0 || xr >= w || label[1][static_cast<std::size_t>(y) * w + xr] != id) continue;
        m.correspondences.push_back({f.frame, Point{x + 0.5, y + 0.5}, Point{xr + 0.5, y + 0.5}});
      }
    // Salient: the foreground masks, every third frame.
    if (f.frame % 3 == 0)
      for (int e = 0; e < 2; ++e) {
        SalientFrame s{f.frame, e, std::vector<float>(static_cast<std::size_t>(w) * h, 0.0f)};
        for (std::size_t i = 0; i < s.weights.size(); ++i) s.weights[i] = label[e][i] ? 1.0f : 0.0f;
        m.salient.push_back(std::move(s));
      }
  }
  return m;
}

Gray luma(const Image420& img, const ImageRect& r) {
  Gray g;
  g.width = r.width;
  g.height = r.height;
  g.v.resize(static_cast<std::size_t>(r.width) * r.height);
  for (int y = 0; y < r.height; ++y) {
    const uint8_t* row = img.row(0, r.y + y) + r.x;
    for (int x = 0; x < r.width; ++x) g.v[static_cast<std::size_t>(y) * r.width + x] = row[x];
  }
  return g;
}

// Nearest-neighbour resampling of stored-eye weights to the display eye.
std::vector<float> to_display(const std::vector<float>& w, Size stored, Size display) {
  std::vector<float> out(static_cast<std::size_t>(display.width) * display.height);
  for (int y = 0; y < display.height; ++y)
    for (int x = 0; x < display.width; ++x)
      out[static_cast<std::size_t>(y) * display.width + x] =
          w[static_cast<std::size_t>(y * stored.height / display.height) * stored.width + x * stored.width / display.width];
  return out;
}

struct SourceReader {
  VideoReader readers[2];
  int files = 1;
  StereoLayout layout = StereoLayout::kMono;
  EyeGeometry eye;
  Image420 packed[2];
  Status open(const Options& o) {
    files = static_cast<int>(o.inputs.size());
    for (int i = 0; i < files; ++i) SR_RETURN_IF_ERROR(readers[i].open(o.inputs[i]));
    const VideoStreamInfo& info = readers[0].info();
    if (files == 2) layout = StereoLayout::kMono;
    else if (!o.in_layout.empty() && o.in_layout != "auto") {
      const auto l = parse_stereo_layout(o.in_layout);
      if (!l) return invalid_argument("unknown --in-layout '" + o.in_layout + "'");
      layout = *l;
    } else if (info.signalled_layout) layout = *info.signalled_layout;
    SR_RETURN_IF_ERROR(eye_geometry(layout, info.size, &eye));
    for (int i = 0; i < files; ++i) packed[i].allocate(readers[i].info().size.width, readers[i].info().size.height);
    return Status::ok();
  }
  // Next frame's eyes as luma of the stored eye; false at the end.
  bool next(Gray* left, Gray* right) {
    int64_t pts = 0;
    for (int i = 0; i < files; ++i)
      if (!readers[i].read_video(packed[i], &pts).is_ok()) return false;
    const Size p{packed[0].width(), packed[0].height()};
    if (files == 2) {
      *left = luma(packed[0], {0, 0, p.width, p.height});
      *right = luma(packed[1], {0, 0, packed[1].width(), packed[1].height()});
    } else if (layout == StereoLayout::kMono) {
      *left = luma(packed[0], {0, 0, p.width, p.height});
      *right = *left;
    } else {
      *left = luma(packed[0], eye_rect(layout, p, 0));
      *right = luma(packed[0], eye_rect(layout, p, 1));
    }
    return true;
  }
};

// Without truth: KLT trajectories on the left eye, block-matched
// correspondences at the tracked points every 5th frame, texture saliency of
// both eyes every 10th frame (at most 12 frames).
Status measure_source(const Options& o, SourceMeasure* m) {
  SourceReader src;
  SR_RETURN_IF_ERROR(src.open(o));
  m->eye = src.eye.display;
  const double fx = static_cast<double>(src.eye.display.width) / src.eye.stored.width;
  const double fy = static_cast<double>(src.eye.display.height) / src.eye.stored.height;
  auto disp = [&](Point p) { return Point{p.x * fx, p.y * fy}; };
  Gray prev, left, right;
  std::vector<Point> pts;
  std::vector<int> traj_of;
  std::vector<SourceTrajectory> open_trajs;
  constexpr int kFeatures = 80;
  int frame = 0;
  while (src.next(&left, &right)) {
    if (frame > 0 && !pts.empty()) {
      std::vector<Point> next;
      std::vector<bool> ok;
      track_points(prev, left, pts, &next, &ok);
      std::vector<Point> kept;
      std::vector<int> kept_traj;
      for (std::size_t i = 0; i < pts.size(); ++i)
        if (ok[i]) {
          kept.push_back(next[i]);
          kept_traj.push_back(traj_of[i]);
          open_trajs[static_cast<std::size_t>(traj_of[i])].frames.push_back(frame);
          open_trajs[static_cast<std::size_t>(traj_of[i])].points.push_back(disp(next[i]));
        }
      pts = kept;
      traj_of = kept_traj;
    }
    if (static_cast<int>(pts.size()) < kFeatures / 2) {
      const double min_distance = std::max(8.0, left.width / 40.0);
      for (const Point& p : detect_corners(left, kFeatures, 0.02, min_distance)) {
        bool near = false;
        for (const Point& q : pts) near = near || std::hypot(p.x - q.x, p.y - q.y) < min_distance;
        if (near || static_cast<int>(pts.size()) >= kFeatures) continue;
        pts.push_back(p);
        traj_of.push_back(static_cast<int>(open_trajs.size()));
        open_trajs.push_back(SourceTrajectory{0, {frame}, {disp(p)}});
      }
    }
    if (frame % 5 == 0)
      for (const Point& p : pts) {
        Point q;
        if (match_right(left, right, p, &q)) m->correspondences.push_back({frame, disp(p), disp(q)});
      }
    if (frame % 10 == 0 && frame < 120) {
      m->salient.push_back({frame, 0, to_display(texture_saliency(left), src.eye.stored, src.eye.display)});
      m->salient.push_back({frame, 1, to_display(texture_saliency(right), src.eye.stored, src.eye.display)});
    }
    prev = std::move(left);
    left = Gray{};
    ++frame;
  }
  m->frames = frame;
  for (SourceTrajectory& t : open_trajs)
    if (t.frames.size() >= 2 || frame == 1) m->trajectories.push_back(std::move(t));
  return Status::ok();
}

// ---- per method

json num(const std::optional<double>& v) { return v && std::isfinite(*v) ? json(*v) : json(nullptr); }

struct MethodResult {
  json metrics;
  std::vector<Trajectory> trajectories;  // for the plots
  std::vector<ObjectSample> object_samples;  // for the sheets
  WarpFile warp;                             // kept for the sheets only
  std::string output_video, output_layout;
  Size output_eye;
};

// The headline figures: what the method does to the boxed objects (left
// eye), and the largest mean move of the mesh between frames (both eyes).
void evaluate_objects(const SourceMeasure& sm, const WarpFile& wf, const ObjectsFile* objects, MethodResult* r,
                      json* j) {
  r->object_samples.clear();
  if (objects && objects->watched) r->object_samples = object_samples(*objects, wf, sm.eye);
  const ObjectFigures f = object_figures(r->object_samples);
  const bool measured = objects && objects->watched;
  auto fig = [&](const std::optional<double>& v) { return measured ? num(v) : json(nullptr); };
  (*j)["object_aspect_mean"] = fig(f.aspect_mean);
  (*j)["object_aspect_p95"] = fig(f.aspect_p95);
  (*j)["object_scale_mean"] = fig(f.scale_mean);
  (*j)["object_scale_min"] = fig(f.scale_min);
  (*j)["object_kept_mean"] = fig(f.kept_mean);
  (*j)["object_kept_min"] = fig(f.kept_min);
  std::vector<int> cuts = sm.cuts;
  if (objects) cuts.insert(cuts.end(), objects->cuts.begin(), objects->cuts.end());
  (*j)["jump_px"] = num(jump_px(wf, cuts));
  (*j)["object_samples"] = f.samples;
}

Status evaluate_method(const SourceMeasure& sm, const WarpFile& wf, int64_t uncovered, const ObjectsFile* objects,
                       MethodResult* r) {
  const double sx = static_cast<double>(wf.output_eye.width) / sm.eye.width;
  const double sy = static_cast<double>(wf.output_eye.height) / sm.eye.height;
  auto mesh_at = [&](int frame, int eye) -> const WarpMesh* {
    if (frame < 0 || frame >= static_cast<int>(wf.frames.size())) return nullptr;
    return wf.frames[static_cast<std::size_t>(frame)].eye_for_source(eye);
  };
  r->trajectories.clear();
  for (const SourceTrajectory& st : sm.trajectories) {
    Trajectory t;
    for (std::size_t i = 0; i < st.frames.size(); ++i) {
      const WarpMesh* m = mesh_at(st.frames[i], st.eye);
      if (!m) continue;
      const std::optional<Point> q = map_to_output(*m, st.points[i]);
      if (!q) continue;
      t.frames.push_back(st.frames[i]);
      t.source.push_back(st.points[i]);
      t.mapped.push_back(*q);
      std::array<double, 4> j{};
      triangle_jacobian(*m, locate_triangle(*m, st.points[i]), j.data());
      t.jacobian.push_back(j);
    }
    if (!t.frames.empty()) r->trajectories.push_back(std::move(t));
  }
  std::vector<Correspondence> cs;
  for (const SourceCorrespondence& c : sm.correspondences) {
    const WarpMesh* ml = mesh_at(c.frame, 0);
    const WarpMesh* mr = mesh_at(c.frame, 1);
    if (!ml || !mr) continue;
    const std::optional<Point> l = map_to_output(*ml, c.left), rr = map_to_output(*mr, c.right);
    if (!l || !rr) continue;
    double j[4];
    triangle_jacobian(*ml, locate_triangle(*ml, c.left), j);
    cs.push_back(Correspondence{c.left, c.right, *l, *rr, j[3]});
  }
  // The salient set: the truth foreground, else our significance;
  // the texture proxy stays beside it as an independent check.
  auto salient = [&](const std::vector<SalientFrame>& frames) {
    SalientAccumulator acc;
    for (const SalientFrame& s : frames)
      if (const WarpMesh* m = mesh_at(s.frame, s.eye)) accumulate_salient(*m, sm.eye, s.weights, &acc);
    return acc;
  };
  const SalientAccumulator acc = salient(sm.from_truth ? sm.salient : sm.significance);
  const SalientAccumulator texture = sm.from_truth ? SalientAccumulator{} : salient(sm.salient);
  const VerticalDisparity vd = vertical_disparity(cs, sy);
  json& j = r->metrics;
  j = json::object();
  evaluate_objects(sm, wf, objects, r, &j);
  j["ccef_t"] = num(ccef_t(r->trajectories));
  j["ccef_d"] = num(ccef_d(cs));
  j["shape_distortion"] = num(acc.shape_distortion());
  j["salient_kept"] = num(acc.salient_kept());
  j["shape_distortion_texture"] = num(texture.shape_distortion());  // null with truth: not measured
  j["salient_kept_texture"] = num(texture.salient_kept());
  j["vertical_disparity_max"] = cs.empty() ? json(nullptr) : json(vd.max);
  j["vertical_disparity_mean"] = cs.empty() ? json(nullptr) : json(vd.mean);
  j["jitter"] = num(jitter(r->trajectories, sx, sy));
  j["uncovered_pixels"] = uncovered;
  j["feature_points"] = r->trajectories.size();
  j["correspondences"] = cs.size();
  j["frames"] = wf.frames.size();
  return Status::ok();
}

std::string cell(const json& v, int digits) {
  if (v.is_null()) return "n/a";
  if (v.is_number_integer()) return std::to_string(v.get<int64_t>());
  char b[32];
  std::snprintf(b, sizeof(b), "%.*f", digits, v.get<double>());
  return b;
}

// The object columns come first: they are the headline, measured on boxes
// that know nothing of the method. "shape distortion" / "salient kept" are
// measured on the significance (the truth foreground when given);
// "(texture)" on the texture proxy.
std::string table_header() {
  return "| method | obj. aspect | obj. aspect p95 | obj. scale | obj. scale min | obj. kept | obj. kept min "
         "| jump (px) | CCef_T | CCef_D | shape distortion | salient kept | shape dist. (texture) | kept (texture) "
         "| vert. disp. max (px) | vert. disp. mean (px) | jitter (px) | uncovered px |\n"
         "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
}
std::string table_row(const std::string& method, const json& m) {
  // Results written before a key existed read it as n/a.
  auto at = [&](const char* key) { return m.contains(key) ? m[key] : json(nullptr); };
  return "| " + method + " | " + cell(at("object_aspect_mean"), 3) + " | " + cell(at("object_aspect_p95"), 3) +
         " | " + cell(at("object_scale_mean"), 3) + " | " + cell(at("object_scale_min"), 3) + " | " +
         cell(at("object_kept_mean"), 3) + " | " + cell(at("object_kept_min"), 3) + " | " + cell(at("jump_px"), 2) +
         " | " + cell(at("ccef_t"), 3) + " | " + cell(at("ccef_d"), 3) + " | " +
         cell(at("shape_distortion"), 3) + " | " + cell(at("salient_kept"), 3) + " | " +
         cell(at("shape_distortion_texture"), 3) + " | " + cell(at("salient_kept_texture"), 3) + " | " +
         cell(at("vertical_disparity_max"), 2) + " | " + cell(at("vertical_disparity_mean"), 3) + " | " +
         cell(at("jitter"), 3) + " | " + cell(at("uncovered_pixels"), 0) + " |\n";
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream f(path);
  f << text;
  if (!f) fail("cannot write '" + path + "'");
}

int summarize(const Options& o) {
  // Averages every metric per method over the clips that define it; the
  // headline figures only over the clips with watched objects, folded as
  // kHeadlineKeys says (the mean of the means, the smallest minimum, the
  // largest p95 and jump).
  std::vector<std::string> order;
  std::map<std::string, std::map<std::string, std::pair<double, int>>> sums;
  std::map<std::string, std::map<std::string, std::optional<double>>> folded;
  std::string per_clip;
  int watched_clips = 0;
  for (const std::string& path : o.results) {
    std::ifstream f(path);
    json j;
    try {
      f >> j;
    } catch (const json::exception& e) {
      fail("cannot read '" + path + "': " + e.what());
    }
    const bool watched = j.contains("objects") && j["objects"].is_object() && j["objects"].value("watched", false);
    watched_clips += watched;
    per_clip += "\n#### " + j.value("clip", path) + "\n\n" + table_header();
    for (auto& [method, m] : j["methods"].items()) {
      if (std::find(order.begin(), order.end(), method) == order.end()) order.push_back(method);
      per_clip += table_row(method, m);
      for (const char* k : kMetricKeys)
        if (m.contains(k) && m[k].is_number()) {
          sums[method][k].first += m[k].get<double>();
          sums[method][k].second += 1;
        }
      if (!watched) continue;
      for (const HeadlineKey& h : kHeadlineKeys) {
        if (!m.contains(h.key) || !m[h.key].is_number()) continue;
        const double v = m[h.key].get<double>();
        if (h.fold == Fold::kMean) {
          sums[method][h.key].first += v;
          sums[method][h.key].second += 1;
          continue;
        }
        std::optional<double>& acc = folded[method][h.key];
        acc = !acc ? v : h.fold == Fold::kMin ? std::min(*acc, v) : std::max(*acc, v);
      }
    }
  }
  std::string md = "### " + (o.title.empty() ? std::string("Average") : o.title) + " (" +
                   std::to_string(o.results.size()) +
                   " clips, mean over the clips that define each metric; the object columns and jump over the " +
                   std::to_string(watched_clips) +
                   " with watched objects: means averaged, minimums the smallest, p95 and jump the largest)\n\n" +
                   table_header();
  for (const std::string& method : order) {
    json m;
    for (const HeadlineKey& h : kHeadlineKeys) {
      if (h.fold == Fold::kMean) {
        const auto& s = sums[method][h.key];
        m[h.key] = s.second ? json(s.first / s.second) : json(nullptr);
      } else {
        m[h.key] = num(folded[method][h.key]);
      }
    }
    for (const char* k : kMetricKeys) {
      const auto& s = sums[method][k];
      m[k] = s.second ? json(s.first / s.second) : json(nullptr);
    }
    m["uncovered_pixels"] = sums[method]["uncovered_pixels"].second
                                ? json(static_cast<int64_t>(std::llround(sums[method]["uncovered_pixels"].first /
                                                                         sums[method]["uncovered_pixels"].second)))
                                : json(nullptr);
    md += table_row(method, m);
  }
  md += "\n<details><summary>per clip</summary>\n" + per_clip + "\n</details>\n";
  write_text(o.summarize, md);
  return 0;
}

// A frame of a video (the `index`-th, or the last one if shorter).
bool read_frame(const std::string& path, int index, Image420* out) {
  VideoReader r;
  if (!r.open(path).is_ok()) return false;
  out->allocate(r.info().size.width, r.info().size.height);
  int64_t pts = 0;
  bool any = false;
  for (int i = 0; i <= index; ++i) {
    if (!r.read_video(*out, &pts).is_ok()) break;
    any = true;
  }
  return any;
}

// The frames of `wanted` (indices) of a video, read in one pass.
void read_frames(const std::string& path, const std::set<int>& wanted, std::map<int, Image420>* out) {
  out->clear();
  VideoReader r;
  if (wanted.empty() || !r.open(path).is_ok()) return;
  const Size size = r.info().size;
  Image420 img;
  img.allocate(size.width, size.height);
  int64_t pts = 0;
  for (int i = 0; i <= *wanted.rbegin(); ++i) {
    if (!r.read_video(img, &pts).is_ok()) break;
    if (!wanted.count(i)) continue;
    (*out)[i] = std::move(img);
    img = Image420();
    img.allocate(size.width, size.height);
  }
}

// Nearest-neighbour resampling (a half-width stored eye to its display size).
Image420 resized(const Image420& src, Size size) {
  Image420 out;
  out.allocate(size.width, size.height);
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const int sw = src.plane_width(p), sh = src.plane_height(p), dw = out.plane_width(p), dh = out.plane_height(p);
    for (int y = 0; y < dh; ++y) {
      const uint8_t* in = src.row(p, std::min(sh - 1, y * sh / dh));
      uint8_t* row = out.row(p, y);
      for (int x = 0; x < dw; ++x) row[x] = in[std::min(sw - 1, x * sw / dw)];
    }
  }
  return out;
}

// The left eye of a decoded frame (`rect` of it) at the display size.
Image420 left_eye(const Image420& packed, const ImageRect& rect, Size display) {
  Image420 eye;
  eye.allocate(rect.width, rect.height);
  copy_rect(packed, rect, eye);
  if (rect.width == display.width && rect.height == display.height) return eye;
  return resized(eye, display);
}

// Where the left eye is in the decoded frames of the source and of a
// method's video.
ImageRect source_left_rect(const SourceReader& src, Size packed) {
  return src.files == 2 || src.layout == StereoLayout::kMono ? ImageRect{0, 0, packed.width, packed.height}
                                                             : eye_rect(src.layout, packed, 0);
}
ImageRect output_left_rect(const std::string& output_layout, Size packed) {
  const auto layout = parse_stereo_layout(output_layout);
  return layout && *layout != StereoLayout::kMono ? eye_rect(*layout, packed, 0)
                                                  : ImageRect{0, 0, packed.width, packed.height};
}

// A folder the program will write into, made and tried before any method
// runs, so a bad path fails in a second and not after the runs.
Status prepare_output_dir(const std::string& option, const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (!fs::is_directory(dir)) {
    return io_error("cannot create the " + option + " folder '" + dir + "'" +
                    (ec ? ": " + ec.message() : std::string(": a file is in the way")));
  }
  const std::string probe = dir + "/.stereoretarget-eval-probe";
  {
    std::ofstream f(probe);
    f << "probe\n";
    if (!f) return io_error("cannot write into the " + option + " folder '" + dir + "'");
  }
  fs::remove(probe, ec);
  return Status::ok();
}

std::string fixed(double v, int digits) {
  char b[32];
  std::snprintf(b, sizeof(b), "%.*f", digits, v);
  return b;
}

const WarpMesh* left_mesh_at(const WarpFile& wf, int frame) {
  if (frame >= 0 && frame < static_cast<int>(wf.frames.size()) && wf.frames[static_cast<std::size_t>(frame)].frame == frame)
    return wf.frames[static_cast<std::size_t>(frame)].eye_for_source(0);
  for (const WarpFrame& f : wf.frames)
    if (f.frame == frame) return f.eye_for_source(0);
  return nullptr;
}

// The frames of a clip's sheets: those where the objects fare worst under
// the floating warp (the largest mean object_aspect over the frame's
// objects; the first method when floating is not run), at least
// max(1, N / 12) frames apart, at most kSheetFrames. Without a box, frames
// spread from the first one.
constexpr int kSheetFrames = 6;
std::set<int> sheet_frames(const Options& o, const SourceMeasure& sm,
                           const std::map<std::string, MethodResult>& results) {
  const std::string scorer = results.count("floating") ? std::string("floating") : o.methods.front();
  std::map<int, std::pair<double, int>> per_frame;
  for (const ObjectSample& s : results.at(scorer).object_samples) {
    per_frame[s.frame].first += s.fit.aspect;
    per_frame[s.frame].second += 1;
  }
  std::vector<std::pair<double, int>> candidates;  // (score, frame)
  if (per_frame.empty())
    for (int f = 0; f < sm.frames; ++f) candidates.emplace_back(0.0, f);
  for (const auto& [f, sum] : per_frame) candidates.emplace_back(sum.first / sum.second, f);
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  const int gap = std::max(1, sm.frames / 12);
  std::set<int> chosen;
  for (const auto& [score, f] : candidates) {
    if (static_cast<int>(chosen.size()) >= kSheetFrames) break;
    bool far = true;
    for (int g : chosen) far = far && std::abs(f - g) >= gap;
    if (far) chosen.insert(f);
  }
  return chosen;
}

// One PNG per chosen frame: the source left eye with the boxes, then every
// method's output left eye with each box mapped through its mesh.
void make_sheets(const Options& o, const SourceMeasure& sm, const ObjectsFile* objects,
                 const std::map<std::string, MethodResult>& results) {
  const std::set<int> frames = sheet_frames(o, sm, results);
  std::map<int, Image420> source_frames;
  SourceReader src;
  const bool have_source = src.open(o).is_ok();
  if (have_source) read_frames(o.inputs[0], frames, &source_frames);
  std::map<std::string, std::map<int, Image420>> method_frames;
  for (const std::string& method : o.methods) read_frames(results.at(method).output_video, frames, &method_frames[method]);
  // The boxes present in a frame, on the evaluated eye, clipped to it.
  auto boxes_at = [&](int frame) {
    std::vector<std::pair<int, ObjectBox>> out;  // (object id, box)
    if (!objects) return out;
    for (const ObjectTrack& t : objects->objects)
      if (const std::optional<ObjectBox> b = box_at(*objects, t, frame, sm.eye))
        if (const std::optional<ObjectBox> c = clip_box(*b, sm.eye)) out.emplace_back(t.id, *c);
    return out;
  };
  for (const int frame : frames) {
    const std::vector<std::pair<int, ObjectBox>> boxes = boxes_at(frame);
    std::vector<SheetPanel> panels;
    auto outlines = [&](const WarpMesh* mesh, SheetPanel* panel) {
      for (std::size_t i = 0; i < boxes.size(); ++i)
        panel->lines.push_back(SheetPolyline{box_outline(mesh, sm.eye, boxes[i].second), static_cast<int>(i),
                                             std::to_string(boxes[i].first)});
    };
    if (const auto it = source_frames.find(frame); it != source_frames.end()) {
      SheetPanel p;
      p.title = "source, left eye";
      p.subtitle = std::to_string(sm.eye.width) + "x" + std::to_string(sm.eye.height) + ", " +
                   std::to_string(boxes.size()) + (boxes.size() == 1 ? " box" : " boxes");
      const Size packed{it->second.width(), it->second.height()};
      p.image = left_eye(it->second, source_left_rect(src, packed), sm.eye);
      outlines(nullptr, &p);
      panels.push_back(std::move(p));
    }
    for (const std::string& method : o.methods) {
      const MethodResult& r = results.at(method);
      const auto it = method_frames[method].find(frame);
      if (it == method_frames[method].end()) {
        std::fprintf(stderr, "stereoretarget-eval: warning: no frame %d in %s's video for the sheet\n", frame,
                     method.c_str());
        continue;
      }
      double aspect = 0, kept = 0;
      int n = 0;
      for (const ObjectSample& s : r.object_samples)
        if (s.frame == frame) aspect += s.fit.aspect, kept += s.fit.kept, ++n;
      SheetPanel p;
      p.title = method;
      p.subtitle = n ? "aspect " + fixed(aspect / n, 3) + "  kept " + fixed(kept / n, 2) : "no object";
      const Size packed{it->second.width(), it->second.height()};
      p.image = left_eye(it->second, output_left_rect(r.output_layout, packed), r.output_eye);
      outlines(left_mesh_at(r.warp, frame), &p);
      panels.push_back(std::move(p));
    }
    const std::string path = o.sheets + "/" + o.name + "_f" + std::to_string(frame) + ".png";
    const std::string title = o.name + "  frame " + std::to_string(frame) + " of " + std::to_string(sm.frames) +
                              "  to " + (o.aspect.empty() ? o.size : o.aspect);
    const Status s = write_contact_sheet(path, title, panels);
    if (!s.is_ok()) fail("cannot write the sheet '" + path + "': " + s.message());
  }
}

void make_plots(const Options& o, const SourceMeasure& sm, const std::map<std::string, MethodResult>& results) {
  for (const auto& [method, r] : results) {
    const Status s = write_trajectory_plot(o.plots + "/trajectories_" + method + ".png", sm.eye, r.output_eye,
                                           r.trajectories);
    if (!s.is_ok()) std::fprintf(stderr, "stereoretarget-eval: warning: %s\n", s.message().c_str());
  }
  // One frame of each method's left eye next to the source left eye.
  const int frame = sm.frames / 2;
  std::vector<std::pair<std::string, Image420>> panels;
  {
    SourceReader src;
    if (src.open(o).is_ok()) {
      Image420 packed;
      if (read_frame(o.inputs[0], frame, &packed)) {
        const Size p{packed.width(), packed.height()};
        const ImageRect rect = src.files == 2 || src.layout == StereoLayout::kMono ? ImageRect{0, 0, p.width, p.height}
                                                                                    : eye_rect(src.layout, p, 0);
        Image420 eye;
        eye.allocate(rect.width, rect.height);
        copy_rect(packed, rect, eye);
        panels.emplace_back("source", std::move(eye));
      }
    }
  }
  for (const auto& [method, r] : results) {
    Image420 packed;
    if (r.output_video.empty() || !read_frame(r.output_video, frame, &packed)) continue;
    const Size p{packed.width(), packed.height()};
    const auto layout = parse_stereo_layout(r.output_layout);
    const ImageRect rect = layout && *layout != StereoLayout::kMono ? eye_rect(*layout, p, 0)
                                                                     : ImageRect{0, 0, p.width, p.height};
    Image420 eye;
    eye.allocate(rect.width, rect.height);
    copy_rect(packed, rect, eye);
    panels.emplace_back(method, std::move(eye));
  }
  const Status s = write_side_by_side(o.plots + "/frames.png", panels);
  if (!s.is_ok()) std::fprintf(stderr, "stereoretarget-eval: warning: %s\n", s.message().c_str());
}

// One method through the stereoretarget next to this program: its warp
// export and --stats-json (and its video, for the plots).
struct MethodRun {
  WarpFile warp;
  json stats;
  std::string video;
};
MethodRun run_method(const Options& o, const std::string& tmp, const std::string& method, bool with_video) {
  const std::string program = self_dir() + "/stereoretarget";
  const std::string warp = tmp + "/" + method + ".warp.jsonl", stats = tmp + "/" + method + ".stats.json";
  MethodRun run;
  run.video = with_video ? tmp + "/" + method + ".nut" : std::string();
  std::string cmd = quote(program);
  for (const std::string& in : o.inputs) cmd += " -i " + quote(in);
  if (!o.in_layout.empty()) cmd += " --in-layout " + quote(o.in_layout);
  cmd += o.aspect.empty() ? " --size " + quote(o.size) : " --aspect " + quote(o.aspect);
  cmd += " --method " + method + " --quiet --export-warp " + quote(warp) + " --stats-json " + quote(stats);
  cmd += run.video.empty() ? std::string(" -o - > /dev/null") : " -o " + quote(run.video) + " --crf 12";
  cmd += " 2> " + quote(tmp + "/" + method + ".log");
  if (std::system(cmd.c_str()) != 0) {
    std::ifstream log(tmp + "/" + method + ".log");
    std::stringstream ss;
    ss << log.rdbuf();
    fail("method " + method + " failed: " + ss.str());
  }
  const Status s = load_warp_file(warp, &run.warp);
  if (!s.is_ok()) fail(s.message());
  std::ifstream f(stats);
  try {
    f >> run.stats;
  } catch (const json::exception& e) {
    fail("cannot read '" + stats + "': " + e.what());
  }
  return run;
}

// The significance of the floating export as weights on the eye frames the
// texture proxy samples (every 10th of the first 120, both eyes). An eye
// frame whose quads are all at the floor has no weight: counted and skipped.
void significance_salient(const WarpFile& wf, SourceMeasure* sm) {
  sm->significance.clear();
  sm->significance_degenerate = 0;
  for (const SalientFrame& t : sm->salient) {
    if (t.frame >= static_cast<int>(wf.frames.size())) continue;
    const WarpFrame& f = wf.frames[static_cast<std::size_t>(t.frame)];
    const WarpMesh* m = f.eye_for_source(t.eye);
    if (!m) continue;  // a one-eye output (mono source): no such eye, as for the texture proxy
    const std::vector<float>* q = f.significance_for_source(t.eye);
    if (!q) fail("the floating export has no significance for frame " + std::to_string(t.frame));
    std::vector<float> w = significance_weights(*q, m->cols, m->rows, sm->eye);
    if (w.empty()) {
      ++sm->significance_degenerate;
      continue;
    }
    sm->significance.push_back(SalientFrame{t.frame, t.eye, std::move(w)});
  }
}

int run(const Options& o) {
  // Everything that can fail on the user's input fails before the runs.
  std::optional<ObjectsFile> objects;
  if (!o.objects.empty()) {
    objects.emplace();
    const Status s = load_objects(o.objects, &*objects);
    if (!s.is_ok()) fail(s.message());
  }
  for (const auto& [option, dir] : {std::pair{"--plots", o.plots}, std::pair{"--sheets", o.sheets}})
    if (!dir.empty())
      if (const Status s = prepare_output_dir(option, dir); !s.is_ok()) fail(s.message());
  const bool with_video = !o.plots.empty() || !o.sheets.empty();
  SourceMeasure sm;
  if (!o.truth.empty()) {
    sample::TruthFile truth;
    const Status s = sample::load_truth(o.truth, &truth);
    if (!s.is_ok()) fail(s.message());
    sm = measure_truth(truth);
  } else {
    const Status s = measure_source(o, &sm);
    if (!s.is_ok()) fail(s.message());
  }
  char tmpl[] = "/tmp/stereoretarget-eval-XXXXXX";
  if (!mkdtemp(tmpl)) fail("cannot create a temporary folder");
  const std::string tmp = tmpl;
  std::map<std::string, MethodResult> results;
  json doc;
  doc["clip"] = o.name;
  doc["inputs"] = o.inputs;
  doc["target"] = o.aspect.empty() ? o.size : o.aspect;
  doc["features_from"] = sm.from_truth ? "truth" : "klt+block-matching";
  doc["salient_from"] = sm.from_truth ? "truth" : "floating significance";
  doc["source_eye"] = {sm.eye.width, sm.eye.height};
  if (objects) {
    const ObjectsFile& f = *objects;
    doc["objects"] = {{"file", o.objects}, {"clip", f.clip}, {"watched", f.watched},
                      {"objects", f.objects.size()}, {"eye_size", {f.eye_size.width, f.eye_size.height}}};
    // Boxes are scaled to the evaluated eye; a different shape means the
    // file was drawn on another picture.
    const double file_aspect = static_cast<double>(f.eye_size.width) / f.eye_size.height;
    const double eye_aspect = static_cast<double>(sm.eye.width) / sm.eye.height;
    if (std::fabs(file_aspect / eye_aspect - 1) > 0.02)
      std::fprintf(stderr, "stereoretarget-eval: warning: '%s' boxes a %dx%d eye, the clip's eye is %dx%d\n",
                   o.objects.c_str(), f.eye_size.width, f.eye_size.height, sm.eye.width, sm.eye.height);
  } else {
    doc["objects"] = nullptr;
  }
  // Without truth the salient set is our own significance: the floating
  // run's export, read before any method is measured (run for it alone when
  // --methods leaves floating out).
  MethodRun floating;
  const bool floating_listed = std::find(o.methods.begin(), o.methods.end(), "floating") != o.methods.end();
  if (!sm.from_truth) {
    floating = run_method(o, tmp, "floating", floating_listed && with_video);
    significance_salient(floating.warp, &sm);
    doc["significance_eye_frames"] = {{"used", sm.significance.size()},
                                      {"degenerate", sm.significance_degenerate}};
  }
  doc["methods"] = json::object();
  for (const std::string& method : o.methods) {
    MethodRun run = method == "floating" && !sm.from_truth ? std::move(floating)
                                                           : run_method(o, tmp, method, with_video);
    MethodResult& r = results[method];
    const Status s = evaluate_method(sm, run.warp, run.stats["render"].value("uncovered_pixels", int64_t{0}),
                                     objects ? &*objects : nullptr, &r);
    if (!s.is_ok()) fail(s.message());
    if (!o.sheets.empty()) r.warp = std::move(run.warp);
    r.output_video = run.video;
    r.output_eye = run.warp.output_eye;
    r.output_layout = run.stats["output"].value("layout", "sbs");
    doc["output_eye"] = {run.warp.output_eye.width, run.warp.output_eye.height};
    doc["methods"][method] = r.metrics;
    std::fprintf(stderr, "stereoretarget-eval: %s %s done\n", o.name.c_str(), method.c_str());
  }
  if (!o.plots.empty()) make_plots(o, sm, results);
  if (!o.sheets.empty()) make_sheets(o, sm, objects ? &*objects : nullptr, results);
  write_text(o.json_out, doc.dump(2) + "\n");
  if (!o.markdown.empty()) {
    std::string md = "### " + o.name + " (" + doc["target"].get<std::string>() + ", features from " +
                     doc["features_from"].get<std::string>() + ", salient from " +
                     doc["salient_from"].get<std::string>() + ")\n\n" + table_header();
    for (const std::string& method : o.methods) md += table_row(method, doc["methods"][method]);
    write_text(o.markdown, md);
  }
  if (!o.keep_temp) fs::remove_all(tmp);
  return 0;
}

}  // namespace
}  // namespace sr::eval

int main(int argc, char** argv) {
  const sr::eval::Options o = sr::eval::parse(argc, argv);
  if (!o.summarize.empty()) return sr::eval::summarize(o);
  return sr::eval::run(o);
}
