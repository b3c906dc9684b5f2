#include "tools/sample/boxes.h"

#include <optional>
#include <vector>

#include <nlohmann/json.hpp>

namespace sr::sample {

namespace {

std::string quoted(const std::string& s) { return nlohmann::json(s).dump(); }

std::string box_text(const Box& b) {
  return "[" + std::to_string(b.x) + ", " + std::to_string(b.y) + ", " + std::to_string(b.width) + ", " +
         std::to_string(b.height) + "]";
}

bool same_step(const Box& a, const Box& b, const Box& c) {
  return b.x - a.x == c.x - b.x && b.y - a.y == c.y - b.y && b.width - a.width == c.width - b.width &&
         b.height - a.height == c.height - b.height;
}

}  // namespace

std::string boxes_to_json(const TruthFile& truth, const std::string& clip, const std::string& source) {
  const int n = static_cast<int>(truth.per_frame.size());
  std::string objects;
  int written = 0;
  for (const TruthObject& o : truth.objects) {
    std::vector<std::optional<Box>> seq(static_cast<std::size_t>(n));
    bool any = false;
    for (int f = 0; f < n; ++f)
      if (const EyeObject* e = truth.per_frame[static_cast<std::size_t>(f)].eyes[0].find(o.id)) {
        seq[static_cast<std::size_t>(f)] = e->bbox;
        any = true;
      }
    if (!any) continue;  // never visible in the left eye: nothing to box
    auto at = [&](int f) -> const std::optional<Box>& { return seq[static_cast<std::size_t>(f)]; };
    std::string keys;
    auto key = [&](int f, const std::string& box) {
      keys += std::string(keys.empty() ? "" : ",\n") + "       {\"frame\": " + std::to_string(f) + ", \"box\": " + box +
              "}";
    };
    for (int f = 0; f < n; ++f) {
      const bool here = at(f).has_value(), before = f > 0 && at(f - 1), after = f + 1 < n && at(f + 1);
      if (!here) {
        if (before) key(f, "null");  // left the picture (or its scene ended)
        continue;
      }
      // The first and last frame of a visible stretch, and wherever the
      // step changes: linear interpolation between these is exact.
      if (!before || !after || !same_step(*at(f - 1), *at(f), *at(f + 1))) key(f, box_text(*at(f)));
    }
    const std::string label = o.shape + ", " + o.motion + ", disparity " + std::to_string(o.disparity);
    objects += std::string(written ? ",\n" : "") + "    {\"id\": " + std::to_string(o.id) + ", \"label\": " +
               quoted(label) + ", \"kind\": \"object\",\n     \"keys\": [\n" + keys + "]}";
    ++written;
  }
  std::string cuts;
  for (int c : truth.cuts) cuts += std::string(cuts.empty() ? "" : ", ") + std::to_string(c);
  const std::string note =
      written ? "stereoretarget-sample (seed " + std::to_string(truth.seed) +
                    "): each foreground object's box is the tight box of its visible mask in the left eye, from the "
                    "ground truth; keys where the motion changes, null where the object has no visible pixel"
              : "stereoretarget-sample (seed " + std::to_string(truth.seed) + "): no foreground object is ever visible";
  return std::string("{\n  \"format\": \"stereoretarget-objects\",\n  \"version\": 1,\n") +
         "  \"clip\": " + quoted(clip) + ",\n  \"source\": " + quoted(source) + ",\n  \"eye_size\": [" +
         std::to_string(truth.eye_size.width) + ", " + std::to_string(truth.eye_size.height) + "],\n  \"frames\": " +
         std::to_string(n) + ",\n  \"watched\": " + (written ? "true" : "false") + ",\n  \"note\": " + quoted(note) +
         ",\n  \"cuts\": [" + cuts + "],\n  \"objects\": [" + (written ? "\n" + objects + "\n  " : std::string()) +
         "]\n}\n";
}

Status save_boxes(const TruthFile& truth, const std::string& clip, const std::string& source, const std::string& path) {
  return write_text_file(path, boxes_to_json(truth, clip, source));
}

}  // namespace sr::sample
