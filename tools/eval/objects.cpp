#include "tools/eval/objects.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

namespace sr::eval {

namespace {

using json = nlohmann::json;

// Validation reads the document through these, so every message names the
// file and the place ("'f.json': objects[1].keys[0].box: ...").
struct Reader {
  const std::string& name;
  Status error(const std::string& where, const std::string& what) const {
    return invalid_argument("'" + name + "': " + (where.empty() ? what : where + ": " + what));
  }
};

const char* type_name(const json& v) { return v.type_name(); }

// Keys of `obj` outside `allowed` are an error: a misspelt key would
// otherwise be ignored without a word.
Status only_keys(const Reader& r, const json& obj, const std::string& where,
                 std::initializer_list<const char*> allowed) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    bool ok = false;
    for (const char* a : allowed) ok = ok || it.key() == a;
    if (!ok) {
      std::string list;
      for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
      return r.error(where, "unknown key \"" + it.key() + "\" (expected " + list + ")");
    }
  }
  return Status::ok();
}

Status need(const Reader& r, const json& obj, const std::string& where, const char* key, const json** out) {
  const auto it = obj.find(key);
  if (it == obj.end()) return r.error(where, std::string("missing \"") + key + "\"");
  *out = &*it;
  return Status::ok();
}

std::string join(const std::string& where, const std::string& key) { return where.empty() ? key : where + "." + key; }

Status get_int(const Reader& r, const json& v, const std::string& where, int* out) {
  if (!v.is_number_integer()) return r.error(where, std::string("expected an integer, got ") + type_name(v));
  const int64_t x = v.get<int64_t>();
  if (x < std::numeric_limits<int>::min() || x > std::numeric_limits<int>::max())
    return r.error(where, "integer out of range");
  *out = static_cast<int>(x);
  return Status::ok();
}

Status get_string(const Reader& r, const json& v, const std::string& where, std::string* out) {
  if (!v.is_string()) return r.error(where, std::string("expected a string, got ") + type_name(v));
  *out = v.get<std::string>();
  return Status::ok();
}

std::string number_text(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

Status parse_box(const Reader& r, const json& v, const std::string& where, std::optional<ObjectBox>* out) {
  if (v.is_null()) {
    out->reset();
    return Status::ok();
  }
  if (!v.is_array() || v.size() != 4) return r.error(where, "expected [x, y, w, h] or null");
  double b[4];
  for (int i = 0; i < 4; ++i) {
    if (!v[static_cast<std::size_t>(i)].is_number())
      return r.error(where, "expected [x, y, w, h] of numbers, got a " +
                                std::string(type_name(v[static_cast<std::size_t>(i)])));
    b[i] = v[static_cast<std::size_t>(i)].get<double>();
    if (!std::isfinite(b[i])) return r.error(where, "not a finite number");
  }
  if (b[2] <= 0 || b[3] <= 0)
    return r.error(where, "the box has no area (w " + number_text(b[2]) + ", h " + number_text(b[3]) + ")");
  *out = ObjectBox{b[0], b[1], b[2], b[3]};
  return Status::ok();
}

Status parse_track(const Reader& r, const json& o, const std::string& where, int frames, ObjectTrack* t) {
  if (!o.is_object()) return r.error(where, std::string("expected an object, got ") + type_name(o));
  SR_RETURN_IF_ERROR(only_keys(r, o, where, {"id", "label", "kind", "keys"}));
  const json* v = nullptr;
  SR_RETURN_IF_ERROR(need(r, o, where, "id", &v));
  SR_RETURN_IF_ERROR(get_int(r, *v, join(where, "id"), &t->id));
  SR_RETURN_IF_ERROR(need(r, o, where, "label", &v));
  SR_RETURN_IF_ERROR(get_string(r, *v, join(where, "label"), &t->label));
  SR_RETURN_IF_ERROR(need(r, o, where, "kind", &v));
  SR_RETURN_IF_ERROR(get_string(r, *v, join(where, "kind"), &t->kind));
  if (t->kind != "person" && t->kind != "face" && t->kind != "vehicle" && t->kind != "object")
    return r.error(join(where, "kind"), "\"" + t->kind + "\" is not person, face, vehicle or object");
  SR_RETURN_IF_ERROR(need(r, o, where, "keys", &v));
  const std::string kw = join(where, "keys");
  if (!v->is_array()) return r.error(kw, std::string("expected an array, got ") + type_name(*v));
  if (v->empty()) return r.error(kw, "an object needs at least one key");
  t->keys.clear();
  for (std::size_t i = 0; i < v->size(); ++i) {
    const json& k = (*v)[i];
    const std::string at = kw + "[" + std::to_string(i) + "]";
    if (!k.is_object()) return r.error(at, std::string("expected {\"frame\": F, \"box\": ...}, got ") + type_name(k));
    SR_RETURN_IF_ERROR(only_keys(r, k, at, {"frame", "box"}));
    ObjectKey key;
    const json* f = nullptr;
    SR_RETURN_IF_ERROR(need(r, k, at, "frame", &f));
    SR_RETURN_IF_ERROR(get_int(r, *f, join(at, "frame"), &key.frame));
    if (key.frame < 0 || key.frame >= frames)
      return r.error(join(at, "frame"),
                     std::to_string(key.frame) + " is outside the clip's frames 0.." + std::to_string(frames - 1));
    if (!t->keys.empty() && key.frame <= t->keys.back().frame)
      return r.error(join(at, "frame"), std::to_string(key.frame) + " is not after the previous key's frame " +
                                            std::to_string(t->keys.back().frame) + " (keys go in increasing frame order)");
    const json* b = nullptr;
    SR_RETURN_IF_ERROR(need(r, k, at, "box", &b));
    SR_RETURN_IF_ERROR(parse_box(r, *b, join(at, "box"), &key.box));
    t->keys.push_back(key);
  }
  return Status::ok();
}

Status parse_document(const Reader& r, const json& j, ObjectsFile* out) {
  if (!j.is_object()) return r.error("", "not a JSON object");
  const json* v = nullptr;
  SR_RETURN_IF_ERROR(need(r, j, "", "format", &v));
  if (!v->is_string() || v->get<std::string>() != "stereoretarget-objects")
    return r.error("format", "not a boxes file (expected \"stereoretarget-objects\")");
  SR_RETURN_IF_ERROR(need(r, j, "", "version", &v));
  if (!v->is_number_integer() || v->get<int64_t>() != 1) return r.error("version", "only version 1 is known");
  SR_RETURN_IF_ERROR(only_keys(r, j, "",
                               {"format", "version", "clip", "source", "eye_size", "frames", "watched", "note", "cuts",
                                "objects"}));
  ObjectsFile f;
  SR_RETURN_IF_ERROR(need(r, j, "", "clip", &v));
  SR_RETURN_IF_ERROR(get_string(r, *v, "clip", &f.clip));
  if (j.contains("source")) SR_RETURN_IF_ERROR(get_string(r, j["source"], "source", &f.source));
  if (j.contains("note")) SR_RETURN_IF_ERROR(get_string(r, j["note"], "note", &f.note));
  SR_RETURN_IF_ERROR(need(r, j, "", "eye_size", &v));
  if (!v->is_array() || v->size() != 2) return r.error("eye_size", "expected [width, height]");
  SR_RETURN_IF_ERROR(get_int(r, (*v)[0], "eye_size[0]", &f.eye_size.width));
  SR_RETURN_IF_ERROR(get_int(r, (*v)[1], "eye_size[1]", &f.eye_size.height));
  if (f.eye_size.width <= 0 || f.eye_size.height <= 0) return r.error("eye_size", "width and height must be > 0");
  SR_RETURN_IF_ERROR(need(r, j, "", "frames", &v));
  SR_RETURN_IF_ERROR(get_int(r, *v, "frames", &f.frames));
  if (f.frames <= 0) return r.error("frames", "must be > 0");
  SR_RETURN_IF_ERROR(need(r, j, "", "watched", &v));
  if (!v->is_boolean()) return r.error("watched", std::string("expected true or false, got ") + type_name(*v));
  f.watched = v->get<bool>();
  if (j.contains("cuts")) {
    const json& c = j["cuts"];
    if (!c.is_array()) return r.error("cuts", std::string("expected an array of frames, got ") + type_name(c));
    for (std::size_t i = 0; i < c.size(); ++i) {
      const std::string at = "cuts[" + std::to_string(i) + "]";
      int cut = 0;
      SR_RETURN_IF_ERROR(get_int(r, c[i], at, &cut));
      if (cut < 1 || cut >= f.frames)
        return r.error(at, std::to_string(cut) + " is not a first frame of a new scene in 1.." +
                               std::to_string(f.frames - 1));
      if (!f.cuts.empty() && cut <= f.cuts.back()) return r.error(at, "cuts go in increasing order");
      f.cuts.push_back(cut);
    }
  }
  SR_RETURN_IF_ERROR(need(r, j, "", "objects", &v));
  if (!v->is_array()) return r.error("objects", std::string("expected an array, got ") + type_name(*v));
  std::set<int> ids;
  for (std::size_t i = 0; i < v->size(); ++i) {
    ObjectTrack t;
    const std::string at = "objects[" + std::to_string(i) + "]";
    SR_RETURN_IF_ERROR(parse_track(r, (*v)[i], at, f.frames, &t));
    if (!ids.insert(t.id).second) return r.error(join(at, "id"), "id " + std::to_string(t.id) + " is used twice");
    f.objects.push_back(std::move(t));
  }
  if (!f.watched) {
    if (!f.objects.empty())
      return r.error("objects", "a clip with \"watched\": false has no objects (it is left out of the object figures)");
    if (f.note.empty()) return r.error("note", "a clip with \"watched\": false needs a note saying why");
  }
  *out = std::move(f);
  return Status::ok();
}

}  // namespace

Status parse_objects(std::string_view text, const std::string& name, ObjectsFile* out) {
  json j;
  try {
    j = json::parse(text.begin(), text.end());
  } catch (const json::exception& e) {
    return invalid_argument("'" + name + "': not JSON: " + e.what());
  }
  return parse_document(Reader{name}, j, out);
}

Status load_objects(const std::string& path, ObjectsFile* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return io_error("cannot read the boxes file '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return io_error("cannot read the boxes file '" + path + "'");
  return parse_objects(ss.str(), path, out);
}

std::optional<ObjectBox> box_at(const ObjectTrack& o, int frame) {
  // The last key at or before the frame.
  const auto next = std::upper_bound(o.keys.begin(), o.keys.end(), frame,
                                     [](int f, const ObjectKey& k) { return f < k.frame; });
  if (next == o.keys.begin()) return std::nullopt;  // before the first key: absent
  const ObjectKey& k = *(next - 1);
  if (!k.box) return std::nullopt;
  if (next == o.keys.end() || !next->box || k.frame == frame) return k.box;  // held
  const double t = static_cast<double>(frame - k.frame) / (next->frame - k.frame);
  const ObjectBox& a = *k.box;
  const ObjectBox& b = *next->box;
  return ObjectBox{a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t, a.width + (b.width - a.width) * t,
                   a.height + (b.height - a.height) * t};
}

ObjectBox scale_box(const ObjectBox& b, Size from, Size to) {
  const double fx = static_cast<double>(to.width) / from.width, fy = static_cast<double>(to.height) / from.height;
  return ObjectBox{b.x * fx, b.y * fy, b.width * fx, b.height * fy};
}

std::optional<ObjectBox> box_at(const ObjectsFile& file, const ObjectTrack& object, int frame, Size eye) {
  const std::optional<ObjectBox> b = box_at(object, frame);
  if (!b) return std::nullopt;
  return scale_box(*b, file.eye_size, eye);
}

std::optional<ObjectBox> clip_box(const ObjectBox& b, Size eye) {
  const double x0 = std::max(0.0, b.x), y0 = std::max(0.0, b.y);
  const double x1 = std::min<double>(eye.width, b.x + b.width), y1 = std::min<double>(eye.height, b.y + b.height);
  if (x1 <= x0 || y1 <= y0) return std::nullopt;
  return ObjectBox{x0, y0, x1 - x0, y1 - y0};
}

std::vector<Point> object_lattice(const ObjectBox& box, Size eye) {
  std::vector<Point> pts;
  const std::optional<ObjectBox> c = clip_box(box, eye);
  if (!c) return pts;
  pts.reserve(kObjectLattice * kObjectLattice);
  for (int j = 0; j < kObjectLattice; ++j)
    for (int i = 0; i < kObjectLattice; ++i)
      pts.push_back(Point{c->x + (i + 0.5) * c->width / kObjectLattice, c->y + (j + 0.5) * c->height / kObjectLattice});
  return pts;
}

std::optional<ObjectFit> fit_object(const WarpMesh& mesh, Size source_eye, const ObjectBox& box) {
  const std::vector<Point> lattice = object_lattice(box, source_eye);
  if (lattice.empty()) return std::nullopt;
  std::vector<Point> src, dst;
  int kept = 0;
  for (const Point& p : lattice) {
    const std::optional<Point> q = map_to_output(mesh, p);
    if (!q) continue;
    src.push_back(p);
    dst.push_back(*q);
    if (q->x >= 0 && q->x <= mesh.crop.width && q->y >= 0 && q->y <= mesh.crop.height) ++kept;
  }
  if (src.size() < 3) return std::nullopt;
  // Least squares q = A p + t: with centred points P and Q,
  // A = (sum Q P^T) (sum P P^T)^-1.
  Point ms, md;
  for (std::size_t i = 0; i < src.size(); ++i) ms.x += src[i].x, ms.y += src[i].y, md.x += dst[i].x, md.y += dst[i].y;
  const double n = static_cast<double>(src.size());
  ms.x /= n, ms.y /= n, md.x /= n, md.y /= n;
  double sxx = 0, sxy = 0, syy = 0, qxpx = 0, qxpy = 0, qypx = 0, qypy = 0;
  for (std::size_t i = 0; i < src.size(); ++i) {
    const double px = src[i].x - ms.x, py = src[i].y - ms.y, qx = dst[i].x - md.x, qy = dst[i].y - md.y;
    sxx += px * px, sxy += px * py, syy += py * py;
    qxpx += qx * px, qxpy += qx * py, qypx += qy * px, qypy += qy * py;
  }
  const double det = sxx * syy - sxy * sxy;
  // Collinear (or coincident) points leave one direction of A unknown; the
  // guard is relative, as a thin box has small sums that are still sound.
  if (!(det > 1e-12 * (sxx + syy) * (sxx + syy))) return std::nullopt;
  const double a00 = (qxpx * syy - qxpy * sxy) / det, a01 = (qxpy * sxx - qxpx * sxy) / det;
  const double a10 = (qypx * syy - qypy * sxy) / det, a11 = (qypy * sxx - qypx * sxy) / det;
  ObjectFit f;
  f.sx = std::hypot(a00, a10);
  f.sy = std::hypot(a01, a11);
  if (!(f.sx > 0) || !(f.sy > 0)) return std::nullopt;  // an axis collapsed: no aspect to speak of
  f.aspect = std::fabs(std::log(f.sx / f.sy));
  f.scale = std::sqrt(f.sx * f.sy);
  f.kept = static_cast<double>(kept) / static_cast<double>(lattice.size());
  return f;
}

std::vector<std::optional<Point>> box_outline(const WarpMesh* mesh, Size eye, const ObjectBox& box, int per_side) {
  std::vector<std::optional<Point>> out;
  const std::optional<ObjectBox> c = clip_box(box, eye);
  if (!c || per_side < 1) return out;
  // Points a hair inside the box, so its right and bottom edges on the eye's
  // border still fall in a source triangle.
  const double x0 = c->x, y0 = c->y, x1 = c->x + c->width - 1e-6, y1 = c->y + c->height - 1e-6;
  const Point corners[5] = {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}, {x0, y0}};
  for (int side = 0; side < 4; ++side)
    for (int k = 0; k < per_side + (side == 3 ? 1 : 0); ++k) {
      const double t = static_cast<double>(k) / per_side;
      const Point p{corners[side].x + (corners[side + 1].x - corners[side].x) * t,
                    corners[side].y + (corners[side + 1].y - corners[side].y) * t};
      if (!mesh) out.emplace_back(p);
      else out.push_back(map_to_output(*mesh, p));
    }
  return out;
}

std::vector<ObjectSample> object_samples(const ObjectsFile& objects, const WarpFile& warp, Size source_eye) {
  std::vector<ObjectSample> out;
  for (const WarpFrame& f : warp.frames) {
    const WarpMesh* m = f.eye_for_source(0);
    if (!m) continue;
    const int frame = static_cast<int>(f.frame);
    for (const ObjectTrack& o : objects.objects) {
      const std::optional<ObjectBox> b = box_at(objects, o, frame, source_eye);
      if (!b) continue;
      const std::optional<ObjectBox> c = clip_box(*b, source_eye);
      if (!c) continue;
      const std::optional<ObjectFit> fit = fit_object(*m, source_eye, *c);
      if (!fit) continue;
      out.push_back(ObjectSample{frame, o.id, *c, *fit});
    }
  }
  return out;
}

std::optional<double> quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nullopt;
  std::sort(v.begin(), v.end());
  const double pos = std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(v.size() - 1, lo + 1);
  return v[lo] + (v[hi] - v[lo]) * (pos - static_cast<double>(lo));
}

ObjectFigures object_figures(const std::vector<ObjectSample>& samples) {
  ObjectFigures f;
  f.samples = static_cast<int>(samples.size());
  if (samples.empty()) return f;
  std::vector<double> aspects;
  double aspect = 0, scale = 0, kept = 0, scale_min = samples[0].fit.scale, kept_min = samples[0].fit.kept;
  for (const ObjectSample& s : samples) {
    aspects.push_back(s.fit.aspect);
    aspect += s.fit.aspect, scale += s.fit.scale, kept += s.fit.kept;
    scale_min = std::min(scale_min, s.fit.scale);
    kept_min = std::min(kept_min, s.fit.kept);
  }
  const double n = static_cast<double>(samples.size());
  f.aspect_mean = aspect / n;
  f.aspect_p95 = quantile(aspects, 0.95);
  f.scale_mean = scale / n;
  f.scale_min = scale_min;
  f.kept_mean = kept / n;
  f.kept_min = kept_min;
  return f;
}

std::optional<double> mean_vertex_move(const WarpMesh& a, const WarpMesh& b) {
  if (a.output.size() != b.output.size() || a.output.empty()) return std::nullopt;
  double sum = 0;
  for (std::size_t i = 0; i < a.output.size(); ++i)
    sum += std::hypot((static_cast<double>(b.output[i].x) - b.crop.x) - (static_cast<double>(a.output[i].x) - a.crop.x),
                      (static_cast<double>(b.output[i].y) - b.crop.y) - (static_cast<double>(a.output[i].y) - a.crop.y));
  return sum / static_cast<double>(a.output.size());
}

std::optional<double> jump_px(const WarpFile& warp, const std::vector<int>& cuts) {
  std::optional<double> worst;
  for (std::size_t t = 1; t < warp.frames.size(); ++t) {
    const WarpFrame& prev = warp.frames[t - 1];
    const WarpFrame& cur = warp.frames[t];
    if (std::find(cuts.begin(), cuts.end(), static_cast<int>(cur.frame)) != cuts.end()) continue;
    for (int eye = 0; eye < 2; ++eye) {
      const WarpMesh* a = prev.eye_for_source(eye);
      const WarpMesh* b = cur.eye_for_source(eye);
      if (!a || !b) continue;
      const std::optional<double> move = mean_vertex_move(*a, *b);
      if (move && (!worst || *move > *worst)) worst = move;
    }
  }
  return worst;
}

}  // namespace sr::eval
