#include "tools/sample/truth.h"

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

namespace sr::sample {

using nlohmann::json;
using ojson = nlohmann::ordered_json;

const EyeObject* EyeTruth::find(int id) const {
  for (const EyeObject& o : objects)
    if (o.id == id) return &o;
  return nullptr;
}

const TruthObject* TruthFile::object(int id) const {
  for (const TruthObject& o : objects)
    if (o.id == id) return &o;
  return nullptr;
}

namespace {

ojson box_json(const Box& b) { return ojson::array({b.x, b.y, b.width, b.height}); }

ojson eye_object_json(const EyeObject& o) {
  ojson runs = ojson::array();
  for (const MaskRun& r : o.runs) runs.push_back(ojson::array({r.y, r.x, r.length}));
  return ojson{{"id", o.id},
              {"center", ojson::array({o.center_x, o.center_y})},
              {"bbox", box_json(o.bbox)},
              {"area", o.area},
              {"disparity", o.disparity},
              {"shape_bbox", box_json(o.shape_bbox)},
              {"mask_rle", std::move(runs)}};
}

// The reader reports the first field that does not fit, by its JSON path, so
// a hand-edited or foreign file fails with a message a user can act on.
class Reader {
 public:
  Status error;

  bool fail(const std::string& where, const std::string& what) {
    if (error.is_ok()) error = invalid_argument("truth: " + where + ": " + what);
    return false;
  }
  const json* field(const json& obj, const char* key, const std::string& where) {
    if (!obj.is_object()) {
      fail(where, "not an object");
      return nullptr;
    }
    auto it = obj.find(key);
    if (it == obj.end()) {
      fail(where, std::string("missing \"") + key + "\"");
      return nullptr;
    }
    return &*it;
  }
  bool get_int(const json& obj, const char* key, const std::string& where, int64_t* out) {
    const json* v = field(obj, key, where);
    if (!v) return false;
    if (!v->is_number_integer()) return fail(where + "." + key, "not an integer");
    *out = v->is_number_unsigned() ? static_cast<int64_t>(v->get<uint64_t>()) : v->get<int64_t>();
    return true;
  }
  bool get_int(const json& obj, const char* key, const std::string& where, int* out) {
    int64_t v = 0;
    if (!get_int(obj, key, where, &v)) return false;
    if (v < INT32_MIN || v > INT32_MAX) return fail(where + "." + key, "out of range");
    *out = static_cast<int>(v);
    return true;
  }
  bool get_double(const json& obj, const char* key, const std::string& where, double* out) {
    const json* v = field(obj, key, where);
    if (!v) return false;
    if (!v->is_number()) return fail(where + "." + key, "not a number");
    *out = v->get<double>();
    return true;
  }
  bool get_string(const json& obj, const char* key, const std::string& where, std::string* out) {
    const json* v = field(obj, key, where);
    if (!v) return false;
    if (!v->is_string()) return fail(where + "." + key, "not a string");
    *out = v->get<std::string>();
    return true;
  }
  // An array of exactly n integers (n < 0: any length).
  bool get_ints(const json& v, int n, const std::string& where, std::vector<int64_t>* out) {
    if (!v.is_array() || (n >= 0 && static_cast<int>(v.size()) != n))
      return fail(where, n >= 0 ? "not an array of " + std::to_string(n) + " integers" : "not an array");
    out->clear();
    for (const json& e : v) {
      if (!e.is_number_integer()) return fail(where, "holds a non-integer");
      out->push_back(e.get<int64_t>());
    }
    return true;
  }
  bool get_box(const json& obj, const char* key, const std::string& where, Box* out) {
    const json* v = field(obj, key, where);
    std::vector<int64_t> a;
    if (!v || !get_ints(*v, 4, where + "." + key, &a)) return false;
    *out = Box{static_cast<int>(a[0]), static_cast<int>(a[1]), static_cast<int>(a[2]), static_cast<int>(a[3])};
    return true;
  }

  bool eye_object(const json& j, const std::string& where, EyeObject* o) {
    if (!get_int(j, "id", where, &o->id) || !get_int(j, "area", where, &o->area) ||
        !get_int(j, "disparity", where, &o->disparity) || !get_box(j, "bbox", where, &o->bbox) ||
        !get_box(j, "shape_bbox", where, &o->shape_bbox))
      return false;
    const json* c = field(j, "center", where);
    if (!c) return false;
    if (!c->is_array() || c->size() != 2 || !(*c)[0].is_number() || !(*c)[1].is_number())
      return fail(where + ".center", "not an array of 2 numbers");
    o->center_x = (*c)[0].get<double>();
    o->center_y = (*c)[1].get<double>();
    const json* runs = field(j, "mask_rle", where);
    if (!runs) return false;
    if (!runs->is_array()) return fail(where + ".mask_rle", "not an array");
    o->runs.clear();
    o->runs.reserve(runs->size());
    std::vector<int64_t> a;
    for (std::size_t i = 0; i < runs->size(); ++i) {
      if (!get_ints((*runs)[i], 3, where + ".mask_rle[" + std::to_string(i) + "]", &a)) return false;
      o->runs.push_back(MaskRun{static_cast<int>(a[0]), static_cast<int>(a[1]), static_cast<int>(a[2])});
    }
    return true;
  }
};

}  // namespace

std::string truth_to_json(const TruthFile& t) {
  ojson objects = ojson::array();
  for (const TruthObject& o : t.objects)
    objects.push_back(ojson{{"id", o.id},
                           {"scene", o.scene},
                           {"disparity", o.disparity},
                           {"shape", o.shape},
                           {"motion", o.motion},
                           {"size", ojson::array({o.size.width, o.size.height})}});
  ojson frames = ojson::array();
  for (const FrameTruth& f : t.per_frame) {
    ojson eyes = ojson::array();
    for (int e = 0; e < 2; ++e) {
      ojson list = ojson::array();
      for (const EyeObject& o : f.eyes[e].objects) list.push_back(eye_object_json(o));
      eyes.push_back(ojson{{"eye", e == 0 ? "left" : "right"}, {"objects", std::move(list)}});
    }
    frames.push_back(ojson{{"frame", f.frame}, {"scene", f.scene}, {"camera_x", f.camera_x}, {"eyes", std::move(eyes)}});
  }
  // ordered_json keeps the documented key order (docs/TRUTH.md); the output
  // depends only on the values, so equal truths give equal bytes.
  ojson doc{{"format", t.format},
           {"version", t.version},
           {"eye_size", ojson::array({t.eye_size.width, t.eye_size.height})},
           {"layout", stereo_layout_name(t.layout)},
           {"fps", ojson::array({t.fps.num, t.fps.den})},
           {"frames", t.frames},
           {"seed", t.seed},
           {"pan_px_per_frame", t.pan_px_per_frame},
           {"background_disparity", t.background_disparity},
           {"cuts", t.cuts},
           {"objects", std::move(objects)},
           {"per_frame", std::move(frames)}};
  return doc.dump() + "\n";
}

Status parse_truth(std::string_view text, TruthFile* out) {
  const json doc = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) return invalid_argument("truth: not valid JSON");
  Reader r;
  TruthFile t;
  std::vector<int64_t> a;
  int64_t seed = 0;
  std::string layout;
  const std::string top = "truth";
  if (!r.get_string(doc, "format", top, &t.format)) return r.error;
  if (t.format != "stereoretarget-truth") return invalid_argument("truth: format is \"" + t.format + "\", not stereoretarget-truth");
  if (!r.get_int(doc, "version", top, &t.version)) return r.error;
  if (t.version != 1) return unsupported("truth: version " + std::to_string(t.version) + " (this reader knows 1)");
  const json* v = nullptr;
  if (!(v = r.field(doc, "eye_size", top)) || !r.get_ints(*v, 2, "eye_size", &a)) return r.error;
  t.eye_size = Size{static_cast<int>(a[0]), static_cast<int>(a[1])};
  if (!r.get_string(doc, "layout", top, &layout)) return r.error;
  const auto parsed_layout = parse_stereo_layout(layout);
  if (!parsed_layout) return invalid_argument("truth: layout: unknown \"" + layout + "\"");
  t.layout = *parsed_layout;
  if (!(v = r.field(doc, "fps", top)) || !r.get_ints(*v, 2, "fps", &a)) return r.error;
  t.fps = Rational{static_cast<int>(a[0]), static_cast<int>(a[1])};
  if (!r.get_int(doc, "frames", top, &t.frames) || !r.get_int(doc, "seed", top, &seed) ||
      !r.get_double(doc, "pan_px_per_frame", top, &t.pan_px_per_frame) ||
      !r.get_int(doc, "background_disparity", top, &t.background_disparity))
    return r.error;
  if (seed < 0 || seed > UINT32_MAX) return invalid_argument("truth: seed out of range");
  t.seed = static_cast<uint32_t>(seed);
  if (!(v = r.field(doc, "cuts", top)) || !r.get_ints(*v, -1, "cuts", &a)) return r.error;
  for (int64_t c : a) t.cuts.push_back(static_cast<int>(c));

  if (!(v = r.field(doc, "objects", top))) return r.error;
  if (!v->is_array()) return invalid_argument("truth: objects: not an array");
  for (std::size_t i = 0; i < v->size(); ++i) {
    const json& j = (*v)[i];
    const std::string where = "objects[" + std::to_string(i) + "]";
    TruthObject o;
    const json* size = nullptr;
    if (!r.get_int(j, "id", where, &o.id) || !r.get_int(j, "scene", where, &o.scene) ||
        !r.get_int(j, "disparity", where, &o.disparity) || !r.get_string(j, "shape", where, &o.shape) ||
        !r.get_string(j, "motion", where, &o.motion) || !(size = r.field(j, "size", where)) ||
        !r.get_ints(*size, 2, where + ".size", &a))
      return r.error;
    o.size = Size{static_cast<int>(a[0]), static_cast<int>(a[1])};
    t.objects.push_back(std::move(o));
  }

  if (!(v = r.field(doc, "per_frame", top))) return r.error;
  if (!v->is_array()) return invalid_argument("truth: per_frame: not an array");
  t.per_frame.resize(v->size());
  for (std::size_t i = 0; i < v->size(); ++i) {
    const json& j = (*v)[i];
    const std::string where = "per_frame[" + std::to_string(i) + "]";
    FrameTruth& f = t.per_frame[i];
    if (!r.get_int(j, "frame", where, &f.frame) || !r.get_int(j, "scene", where, &f.scene) ||
        !r.get_double(j, "camera_x", where, &f.camera_x))
      return r.error;
    const json* eyes = r.field(j, "eyes", where);
    if (!eyes) return r.error;
    if (!eyes->is_array() || eyes->size() != 2) return invalid_argument("truth: " + where + ".eyes: not an array of 2 eyes");
    for (int e = 0; e < 2; ++e) {
      const std::string ew = where + ".eyes[" + std::to_string(e) + "]";
      std::string name;
      if (!r.get_string((*eyes)[e], "eye", ew, &name)) return r.error;
      if (name != (e == 0 ? "left" : "right")) return invalid_argument("truth: " + ew + ".eye: expected " + (e == 0 ? "left" : "right"));
      const json* objs = r.field((*eyes)[e], "objects", ew);
      if (!objs) return r.error;
      if (!objs->is_array()) return invalid_argument("truth: " + ew + ".objects: not an array");
      f.eyes[e].objects.resize(objs->size());
      for (std::size_t k = 0; k < objs->size(); ++k)
        if (!r.eye_object((*objs)[k], ew + ".objects[" + std::to_string(k) + "]", &f.eyes[e].objects[k]))
          return r.error;
    }
  }
  *out = std::move(t);
  return Status::ok();
}

Status load_truth(const std::string& path, TruthFile* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return io_error("cannot open truth file " + path);
  std::stringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return io_error("cannot read truth file " + path);
  Status s = parse_truth(ss.str(), out);
  if (!s.is_ok()) return Status(s.code(), path + ": " + s.message());
  return s;
}

Status write_text_file(const std::string& path, const std::string& text) {
  const std::string partial = path + ".partial";
  {
    std::ofstream out(partial, std::ios::binary | std::ios::trunc);
    if (!out) return io_error("cannot write " + partial);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    out.flush();
    if (!out) {
      out.close();
      std::remove(partial.c_str());
      return io_error("cannot write " + partial);
    }
  }
  if (std::rename(partial.c_str(), path.c_str()) != 0) {
    std::remove(partial.c_str());
    return io_error("cannot rename " + partial + " to " + path);
  }
  return Status::ok();
}

Status save_truth(const TruthFile& truth, const std::string& path) { return write_text_file(path, truth_to_json(truth)); }

void decode_mask(const std::vector<MaskRun>& runs, Size size, std::vector<uint8_t>* bitmap) {
  bitmap->assign(static_cast<std::size_t>(size.width) * size.height, 0);
  for (const MaskRun& r : runs) {
    if (r.y < 0 || r.y >= size.height) continue;
    const int x0 = r.x < 0 ? 0 : r.x;
    const int x1 = r.x + r.length > size.width ? size.width : r.x + r.length;
    for (int x = x0; x < x1; ++x) (*bitmap)[static_cast<std::size_t>(r.y) * size.width + x] = 1;
  }
}

std::vector<uint8_t> decode_mask(const std::vector<MaskRun>& runs, Size size) {
  std::vector<uint8_t> bitmap;
  decode_mask(runs, size, &bitmap);
  return bitmap;
}

}  // namespace sr::sample
