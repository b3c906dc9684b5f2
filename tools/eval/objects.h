#pragma once
// Object truth independent of the method (docs/EVAL.md, "The object boxes
// file"): boxes on the left source eye, boxed by hand for real clips or
// written by stereoretarget-sample for synthetic ones, and the figures the
// evaluation takes on them through a method's mesh (how much an object's
// aspect and size change, how much of it stays in the picture, how far the
// mesh jumps between frames).
//
// Thread safety: plain functions on values; not used in any frame loop, so
// they allocate freely.
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "platform/mesh.h"
#include "platform/status.h"
#include "tools/eval/metrics.h"

namespace sr::eval {

// [x, y, w, h] in display pixels of an eye (pixel i spans [i, i+1)).
struct ObjectBox {
  double x = 0, y = 0, width = 0, height = 0;
};

struct ObjectKey {
  int frame = 0;
  std::optional<ObjectBox> box;  // nullopt: "box": null, not visible from here to the next key with a box
};

struct ObjectTrack {
  int id = 0;
  std::string label, kind;     // kind: person, face, vehicle or object
  std::vector<ObjectKey> keys;  // strictly increasing frames, at least one
};

struct ObjectsFile {
  std::string clip, source, note;
  Size eye_size;  // the eye the boxes are drawn on (the clip's original eye)
  int frames = 0;
  bool watched = true;     // false: nothing a viewer would watch; left out of the object figures
  std::vector<int> cuts;   // first frames of new scenes, increasing, in [1, frames - 1]
  std::vector<ObjectTrack> objects;
};

// Reads and validates a boxes file. kIoError when it cannot be read,
// kInvalidArgument naming the file and what is wrong (a missing or unknown
// key, a wrong type, a bad kind, keys out of order or outside the clip, a
// box without area, a duplicate id, watched:false with objects).
Status load_objects(const std::string& path, ObjectsFile* out);
// The same on text; `name` stands for the file in the messages.
Status parse_objects(std::string_view text, const std::string& name, ObjectsFile* out);

// The object's box at `frame`, in the file's eye_size: nullopt before its
// first key and from a null key up to the next key with a box; linear in
// each of x, y, w, h between two keys with boxes; held after the last key
// (and from a key with a box up to a null key that follows it).
std::optional<ObjectBox> box_at(const ObjectTrack& object, int frame);
// A box of an eye of size `from` on an eye of size `to` (x and w by
// to.w / from.w, y and h by to.h / from.h).
ObjectBox scale_box(const ObjectBox& box, Size from, Size to);
// box_at scaled from the file's eye_size to the evaluated eye `eye`.
std::optional<ObjectBox> box_at(const ObjectsFile& file, const ObjectTrack& object, int frame, Size eye);

// The box intersected with [0, W] x [0, H] of `eye`; nullopt when nothing
// of it is left.
std::optional<ObjectBox> clip_box(const ObjectBox& box, Size eye);

// The lattice of an object: the cell centres of a kObjectLattice x
// kObjectLattice split of the box clipped to the source eye (row-major,
// empty when nothing of the box is on the eye).
inline constexpr int kObjectLattice = 9;
std::vector<Point> object_lattice(const ObjectBox& box, Size source_eye);

// What one method did to one object in one frame. The lattice is mapped
// through the mesh (map_to_output) and the least-squares affine map A
// (2x2 plus translation) from the lattice to the mapped points is fitted:
// sx = |A e_x|, sy = |A e_y|.
struct ObjectFit {
  double aspect = 0;  // |ln(sx / sy)|: 0 when the object keeps its proportions
  double scale = 0;   // sqrt(sx sy): 1 when it keeps its size in output pixels
  double kept = 0;    // share of the lattice whose mapped point lies in [0, W'] x [0, H']
  double sx = 0, sy = 0;
};
// nullopt when fewer than 3 non-collinear lattice points map (the sample is
// skipped), or when the box is off the source eye.
std::optional<ObjectFit> fit_object(const WarpMesh& mesh, Size source_eye, const ObjectBox& box);

// The outline of `box` (clipped to the source eye) as `per_side` points a
// side, clockwise from the top-left corner and back to it, mapped through
// `mesh` to output pixels (nullptr: left on the source eye). A point that
// maps nowhere is nullopt. Empty when the box is off the eye.
std::vector<std::optional<Point>> box_outline(const WarpMesh* mesh, Size source_eye, const ObjectBox& box,
                                              int per_side = 32);

// One (object, frame) of a clip through one method.
struct ObjectSample {
  int frame = 0, object_id = 0;
  ObjectBox box;  // on the evaluated eye, clipped to it
  ObjectFit fit;
};
// Every (object, frame) of `objects` whose box is present, on the left eye
// (source eye 0) of the warp file's frames, the boxes scaled to `source_eye`.
std::vector<ObjectSample> object_samples(const ObjectsFile& objects, const WarpFile& warp, Size source_eye);

// The clip's figures over its samples; all nullopt without a sample.
struct ObjectFigures {
  std::optional<double> aspect_mean, aspect_p95, scale_mean, scale_min, kept_mean, kept_min;
  int samples = 0;
};
ObjectFigures object_figures(const std::vector<ObjectSample>& samples);

// The q-quantile (0..1) of `values` by linear interpolation between the
// sorted values (numpy's default); nullopt when empty.
std::optional<double> quantile(std::vector<double> values, double q);

// Mean over the vertices of |p_b - p_a|, p = output position minus the crop
// origin (output pixels); nullopt when the meshes differ in size.
std::optional<double> mean_vertex_move(const WarpMesh& a, const WarpMesh& b);
// jump_px: the largest mean_vertex_move between consecutive frames of the
// file, each source eye on its own, leaving out the steps into the frames of
// `cuts` (a new scene may move everything). nullopt without any such step.
std::optional<double> jump_px(const WarpFile& warp, const std::vector<int>& cuts);

}  // namespace sr::eval
