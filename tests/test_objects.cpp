// The object boxes (docs/EVAL.md, "The object boxes file"): the loader's
// rules and errors, the object figures on hand-made meshes with known
// answers, jump_px, and stereoretarget-sample --boxes against the truth.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "runtime/methods.h"
#include "tests/test_support.h"
#include "tools/eval/metrics.h"
#include "tools/eval/objects.h"
#include "tools/sample/truth.h"

namespace sr::eval {
namespace {

// A document with `objects` (the inside of the "objects" array) and the
// other keys as given; the defaults make a valid file.
std::string doc(const std::string& objects, const std::string& extra = "", const std::string& eye = "[1280, 720]",
                const std::string& watched = "true") {
  return "{\"format\": \"stereoretarget-objects\", \"version\": 1, \"clip\": \"c\", \"source\": \"c.mp4\", "
         "\"eye_size\": " + eye + ", \"frames\": 100, \"watched\": " + watched + ", \"note\": \"n\"" + extra +
         ", \"objects\": [" + objects + "]}";
}

ObjectsFile parse_ok(const std::string& text) {
  ObjectsFile f;
  const Status s = parse_objects(text, "test.json", &f);
  EXPECT_TRUE(s.is_ok()) << s.message();
  return f;
}

void expect_box(const std::optional<ObjectBox>& b, double x, double y, double w, double h) {
  ASSERT_TRUE(b.has_value());
  EXPECT_NEAR(b->x, x, 1e-9);
  EXPECT_NEAR(b->y, y, 1e-9);
  EXPECT_NEAR(b->width, w, 1e-9);
  EXPECT_NEAR(b->height, h, 1e-9);
}

TEST(Objects, BoxesInterpolateBetweenKeysAndHoldAfterTheLast) {
  const ObjectsFile f = parse_ok(doc(
      "{\"id\": 1, \"label\": \"a\", \"kind\": \"person\", \"keys\": ["
      "{\"frame\": 3, \"box\": [0, 0, 10, 20]}, {\"frame\": 13, \"box\": [10, 20, 30, 40]},"
      "{\"frame\": 20, \"box\": [50, 60, 10, 10]}]}"));
  ASSERT_EQ(f.objects.size(), 1u);
  const ObjectTrack& t = f.objects[0];
  EXPECT_FALSE(box_at(t, 0));  // before the first key: absent
  EXPECT_FALSE(box_at(t, 2));
  expect_box(box_at(t, 3), 0, 0, 10, 20);
  expect_box(box_at(t, 8), 5, 10, 20, 30);  // halfway, each of x, y, w, h
  expect_box(box_at(t, 13), 10, 20, 30, 40);
  expect_box(box_at(t, 99), 50, 60, 10, 10);  // held after the last key
}

TEST(Objects, ANullKeyHidesTheObjectUntilTheNextBox) {
  const ObjectsFile f = parse_ok(doc(
      "{\"id\": 7, \"label\": \"car\", \"kind\": \"vehicle\", \"keys\": ["
      "{\"frame\": 0, \"box\": [0, 0, 10, 10]}, {\"frame\": 10, \"box\": null},"
      "{\"frame\": 20, \"box\": [100, 100, 10, 10]}, {\"frame\": 30, \"box\": null}]}"));
  const ObjectTrack& t = f.objects[0];
  expect_box(box_at(t, 5), 0, 0, 10, 10);  // held up to the null key: no interpolation towards it
  expect_box(box_at(t, 9), 0, 0, 10, 10);
  EXPECT_FALSE(box_at(t, 10));
  EXPECT_FALSE(box_at(t, 19));  // nor across it to the next box
  expect_box(box_at(t, 20), 100, 100, 10, 10);
  expect_box(box_at(t, 29), 100, 100, 10, 10);
  EXPECT_FALSE(box_at(t, 30));
  EXPECT_FALSE(box_at(t, 99));  // a null last key stays null
}

TEST(Objects, BoxesScaleFromTheFilesEyeToTheEvaluatedEye) {
  const ObjectsFile f = parse_ok(
      doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"face\", \"keys\": [{\"frame\": 0, \"box\": [612, 300, 24, 70]}]}",
          "", "[1280, 720]"));
  expect_box(box_at(f, f.objects[0], 0, Size{640, 360}), 306, 150, 12, 35);
  expect_box(box_at(f, f.objects[0], 50, Size{1280, 720}), 612, 300, 24, 70);
  // Each axis on its own (752x480 evaluated at 640x408).
  const ObjectBox b = scale_box(ObjectBox{376, 240, 94, 48}, Size{752, 480}, Size{640, 408});
  EXPECT_NEAR(b.x, 320, 1e-9);
  EXPECT_NEAR(b.y, 204, 1e-9);
  EXPECT_NEAR(b.width, 80, 1e-9);
  EXPECT_NEAR(b.height, 40.8, 1e-9);
}

TEST(Objects, TheOptionalKeysAndAnUnwatchedClipLoad) {
  ObjectsFile f = parse_ok(doc("", ", \"cuts\": [10, 50]", "[640, 360]", "false"));
  EXPECT_FALSE(f.watched);
  EXPECT_EQ(f.cuts, (std::vector<int>{10, 50}));
  EXPECT_EQ(f.eye_size.width, 640);
  EXPECT_EQ(f.frames, 100);
  EXPECT_EQ(f.clip, "c");
  // Without source, note and cuts.
  f = parse_ok("{\"format\": \"stereoretarget-objects\", \"version\": 1, \"clip\": \"c\", \"eye_size\": [64, 36], "
               "\"frames\": 1, \"watched\": true, \"objects\": []}");
  EXPECT_TRUE(f.cuts.empty());
  EXPECT_TRUE(f.objects.empty());
}

TEST(Objects, BadFilesSayWhichFileAndWhatIsWrong) {
  const std::string one = "{\"id\": 1, \"label\": \"a\", \"kind\": \"person\", \"keys\": [{\"frame\": 0, \"box\": [0, 0, 5, 5]}]}";
  struct Case {
    std::string text, expected;
  };
  const Case cases[] = {
      {"{nope", "not JSON"},
      {"[]", "not a JSON object"},
      {"{\"format\": \"stereoretarget-truth\", \"version\": 1}", "not a boxes file"},
      {doc(one).replace(doc(one).find("\"version\": 1"), 12, "\"version\": 2"), "only version 1"},
      {doc(one, ", \"colour\": 3"), "unknown key \"colour\""},
      {doc(one, "", "[1280]"), "eye_size: expected [width, height]"},
      {doc(one, "", "[0, 720]"), "width and height must be > 0"},
      {doc(one, "", "[1280, 720]", "\"yes\""), "watched: expected true or false"},
      {doc(one, ", \"cuts\": [0]"), "cuts[0]: 0 is not a first frame"},
      {doc(one, ", \"cuts\": [20, 10]"), "cuts go in increasing order"},
      {doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"animal\", \"keys\": [{\"frame\": 0, \"box\": null}]}"),
       "objects[0].kind: \"animal\" is not person, face, vehicle or object"},
      {doc("{\"id\": 1, \"kind\": \"face\", \"keys\": [{\"frame\": 0, \"box\": null}]}"), "objects[0]: missing \"label\""},
      {doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"face\", \"keys\": []}"), "at least one key"},
      {doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"face\", \"keys\": [{\"frame\": 5, \"box\": null},"
           " {\"frame\": 5, \"box\": null}]}"),
       "objects[0].keys[1].frame: 5 is not after the previous key's frame 5"},
      {doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"face\", \"keys\": [{\"frame\": 100, \"box\": null}]}"),
       "100 is outside the clip's frames 0..99"},
      {doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"face\", \"keys\": [{\"frame\": 0}]}"),
       "objects[0].keys[0]: missing \"box\""},
      {doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"face\", \"keys\": [{\"frame\": 0, \"bbox\": null}]}"),
       "unknown key \"bbox\""},
      {doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"face\", \"keys\": [{\"frame\": 0, \"box\": [0, 0, 0, 5]}]}"),
       "objects[0].keys[0].box: the box has no area"},
      {doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"face\", \"keys\": [{\"frame\": 0, \"box\": [0, 0, 5]}]}"),
       "expected [x, y, w, h] or null"},
      {doc("{\"id\": 1, \"label\": \"a\", \"kind\": \"face\", \"keys\": [{\"frame\": 0, \"box\": [0, \"0\", 5, 5]}]}"),
       "of numbers"},
      {doc(one + ", " + one), "objects[1].id: id 1 is used twice"},
      {doc(one, "", "[1280, 720]", "false"), "\"watched\": false has no objects"},
      {doc("", "", "[1280, 720]", "false").replace(doc("", "", "[1280, 720]", "false").find(", \"note\": \"n\""), 13, ""),
       "needs a note"},
  };
  for (const Case& c : cases) {
    ObjectsFile f;
    const Status s = parse_objects(c.text, "clip.json", &f);
    ASSERT_FALSE(s.is_ok()) << c.text;
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << c.text;
    EXPECT_NE(s.message().find("'clip.json'"), std::string::npos) << s.message();
    EXPECT_NE(s.message().find(c.expected), std::string::npos) << "expected \"" << c.expected << "\" in: " << s.message();
  }
  ObjectsFile f;
  const Status missing = load_objects(test::scratch_dir() + "/absent.json", &f);
  EXPECT_EQ(missing.code(), StatusCode::kIoError);
  EXPECT_NE(missing.message().find("absent.json"), std::string::npos);
}

TEST(Objects, LoadReadsAFile) {
  const std::string path = test::scratch_dir() + "/boxes.json";
  test::write_text(path, doc("{\"id\": 3, \"label\": \"a\", \"kind\": \"object\", \"keys\": [{\"frame\": 2, \"box\": [1, 2, 3, 4]}]}"));
  ObjectsFile f;
  const Status s = load_objects(path, &f);
  ASSERT_TRUE(s.is_ok()) << s.message();
  ASSERT_EQ(f.objects.size(), 1u);
  EXPECT_EQ(f.objects[0].id, 3);
  EXPECT_EQ(f.objects[0].kind, "object");
  expect_box(box_at(f.objects[0], 2), 1, 2, 3, 4);
}

// ---- the figures through a mesh

WarpMesh identity(Size src) {
  WarpMesh m;
  m.allocate(32, 18);
  set_regular_source_grid(src, &m);
  m.output = m.source;
  m.crop = CropWindow{0, 0, src.width, src.height};
  return m;
}

TEST(Objects, TheIdentityKeepsAspectScaleAndEverything) {
  const WarpMesh m = identity({640, 360});
  const std::optional<ObjectFit> f = fit_object(m, {640, 360}, ObjectBox{100, 120, 80, 60});
  ASSERT_TRUE(f);
  EXPECT_NEAR(f->aspect, 0.0, 1e-9);
  EXPECT_NEAR(f->scale, 1.0, 1e-9);
  EXPECT_EQ(f->kept, 1.0);
}

TEST(Objects, ALinearSqueezeChangesTheAspectByItsRatio) {
  // 16:9 -> 4:3: x by 0.75, y by 1.
  WarpMesh m;
  int cols = 0, rows = 0;
  default_grid({640, 360}, &cols, &rows);
  m.allocate(cols, rows);
  make_baseline_mesh(Method::kLinear, {640, 360}, {480, 360}, &m);
  for (const ObjectBox& b : {ObjectBox{100, 120, 80, 60}, ObjectBox{0, 0, 640, 360}, ObjectBox{601.5, 7.25, 30, 200}}) {
    const std::optional<ObjectFit> f = fit_object(m, {640, 360}, b);
    ASSERT_TRUE(f);
    EXPECT_NEAR(f->aspect, std::log(4.0 / 3.0), 1e-6);
    EXPECT_NEAR(f->scale, std::sqrt(0.75), 1e-6);
    EXPECT_NEAR(f->sx, 0.75, 1e-6);
    EXPECT_NEAR(f->sy, 1.0, 1e-6);
    EXPECT_EQ(f->kept, 1.0);
  }
}

TEST(Objects, AMeshShiftedHalfTheBoxOutOfTheCropKeepsHalf) {
  // The box spans x in [100, 190); the mesh moves everything 145 px left,
  // so its middle lands on the crop's left edge.
  WarpMesh m = identity({640, 360});
  for (Vec2f& v : m.output) v.x -= 145;
  const std::optional<ObjectFit> f = fit_object(m, {640, 360}, ObjectBox{100, 100, 90, 90});
  ASSERT_TRUE(f);
  EXPECT_NEAR(f->kept, 0.5, 1.0 / kObjectLattice);  // 5 of 9 columns
  EXPECT_NEAR(f->aspect, 0.0, 1e-9);                 // a shift bends nothing
  EXPECT_NEAR(f->scale, 1.0, 1e-9);
  // The same with the crop moved instead of the mesh.
  WarpMesh c = identity({640, 360});
  c.crop.x = 145;
  EXPECT_NEAR(fit_object(c, {640, 360}, ObjectBox{100, 100, 90, 90})->kept, 0.5, 1.0 / kObjectLattice);
}

TEST(Objects, TheLatticeIsClippedToTheSourceEye) {
  const WarpMesh m = identity({640, 360});
  // Half the box is left of the eye: the lattice covers what is on it.
  const std::vector<Point> pts = object_lattice(ObjectBox{-50, 10, 100, 90}, {640, 360});
  ASSERT_EQ(pts.size(), static_cast<std::size_t>(kObjectLattice * kObjectLattice));
  EXPECT_NEAR(pts[0].x, 50.0 / 18, 1e-9);
  EXPECT_NEAR(pts[0].y, 10 + 90.0 / 18, 1e-9);
  EXPECT_EQ(fit_object(m, {640, 360}, ObjectBox{-50, 10, 100, 90})->kept, 1.0);
  // Off the eye: no sample.
  EXPECT_FALSE(fit_object(m, {640, 360}, ObjectBox{700, 10, 50, 50}));
  EXPECT_TRUE(object_lattice(ObjectBox{-60, 10, 50, 50}, {640, 360}).empty());
}

TEST(Objects, AnAnisotropicMeshIsMeasuredAlongTheBoxAxes) {
  // x by 0.5, y by 2 around the origin: aspect ln 4, scale 1.
  WarpMesh m = identity({640, 360});
  for (Vec2f& v : m.output) v = Vec2f{v.x * 0.5f, v.y * 2.0f};
  m.crop = CropWindow{0, 0, 320, 720};
  const std::optional<ObjectFit> f = fit_object(m, {640, 360}, ObjectBox{200, 100, 50, 50});
  ASSERT_TRUE(f);
  EXPECT_NEAR(f->aspect, std::log(4.0), 1e-6);
  EXPECT_NEAR(f->scale, 1.0, 1e-6);
}

TEST(Objects, QuantileInterpolatesBetweenSortedValues) {
  EXPECT_NEAR(*quantile({5, 1, 3, 2, 4}, 0.95), 4.8, 1e-12);
  EXPECT_NEAR(*quantile({2}, 0.95), 2.0, 1e-12);
  EXPECT_FALSE(quantile({}, 0.95));
}

// A warp file with one frame per mesh, the left eye from `left`, the right
// from `right`.
WarpFile warp_of(const std::vector<WarpMesh>& left, const std::vector<WarpMesh>& right) {
  WarpFile wf;
  wf.method = "test";
  wf.source_eye = Size{640, 360};
  wf.output_eye = Size{left[0].crop.width, left[0].crop.height};
  for (std::size_t t = 0; t < left.size(); ++t) {
    WarpFrame f;
    f.frame = static_cast<int64_t>(t);
    f.pts = f.frame;
    f.eyes = {left[t], right[t]};
    f.source_eye = {0, 1};
    f.significance.resize(2);
    wf.frames.push_back(std::move(f));
  }
  return wf;
}

TEST(Objects, SamplesAndFiguresOverAClip) {
  // Frame 0 the identity, frame 1 the squeeze; object 1 on both frames,
  // object 2 only on frame 1 and half out of the picture there.
  WarpMesh squeeze;
  squeeze.allocate(32, 18);
  make_baseline_mesh(Method::kLinear, {640, 360}, {480, 360}, &squeeze);
  WarpMesh id = identity({640, 360});
  id.crop.width = 480;  // the same output eye for both frames
  const WarpFile wf = warp_of({id, squeeze}, {id, squeeze});
  const ObjectsFile objects = parse_ok(doc(
      "{\"id\": 1, \"label\": \"a\", \"kind\": \"person\", \"keys\": [{\"frame\": 0, \"box\": [200, 200, 100, 100]}]},"
      "{\"id\": 2, \"label\": \"b\", \"kind\": \"object\", \"keys\": [{\"frame\": 1, \"box\": [1180, 100, 200, 100]}]}",
      "", "[1280, 720]"));
  const std::vector<ObjectSample> samples = object_samples(objects, wf, {640, 360});
  ASSERT_EQ(samples.size(), 3u);
  EXPECT_EQ(samples[0].frame, 0);
  EXPECT_EQ(samples[0].object_id, 1);
  EXPECT_NEAR(samples[0].box.x, 100, 1e-9);  // scaled from 1280x720
  EXPECT_EQ(samples[2].object_id, 2);
  EXPECT_NEAR(samples[2].box.width, 50, 1e-9);  // 590..690 clipped to 590..640
  const ObjectFigures f = object_figures(samples);
  EXPECT_EQ(f.samples, 3);
  const double a = std::log(4.0 / 3.0);
  EXPECT_NEAR(*f.aspect_mean, 2 * a / 3, 1e-6);
  EXPECT_NEAR(*f.aspect_p95, a, 1e-6);
  EXPECT_NEAR(*f.scale_min, std::sqrt(0.75), 1e-6);
  EXPECT_NEAR(*f.scale_mean, (1 + 2 * std::sqrt(0.75)) / 3, 1e-6);
  EXPECT_EQ(*f.kept_min, 1.0);  // the squeeze keeps what is on the source eye
  EXPECT_EQ(*f.kept_mean, 1.0);
  EXPECT_FALSE(object_figures({}).aspect_mean);
}

TEST(Objects, JumpIsTheLargestMeanVertexMoveBetweenFrames) {
  const WarpMesh a = identity({640, 360});
  WarpMesh moved = a, crop_moved = a, far = a;
  for (Vec2f& v : moved.output) v = Vec2f{v.x + 3, v.y + 4};  // 5 px
  crop_moved = moved;
  crop_moved.crop.x = 3, crop_moved.crop.y = 4;  // the picture does not move
  for (Vec2f& v : far.output) v = Vec2f{v.x + 6, v.y + 8};    // 10 px
  EXPECT_NEAR(*mean_vertex_move(a, moved), 5.0, 1e-6);
  EXPECT_NEAR(*mean_vertex_move(a, crop_moved), 0.0, 1e-6);
  // Both eyes, each on its own: the right eye's move is the largest.
  EXPECT_NEAR(*jump_px(warp_of({a, moved}, {a, far}), {}), 10.0, 1e-6);
  EXPECT_NEAR(*jump_px(warp_of({a, moved, moved}, {a, a, a}), {}), 5.0, 1e-6);
  // The step into a cut does not count.
  EXPECT_NEAR(*jump_px(warp_of({a, moved, a}, {a, moved, a}), {2}), 5.0, 1e-6);
  EXPECT_FALSE(jump_px(warp_of({a, moved}, {a, moved}), {1}));
  EXPECT_FALSE(jump_px(warp_of({a}, {a}), {}));  // one frame: no step
  EXPECT_NEAR(*jump_px(warp_of({a, a, a}, {a, a, a}), {}), 0.0, 1e-12);
}

TEST(Objects, TheOutlineFollowsTheMesh) {
  WarpMesh m;
  m.allocate(32, 18);
  make_baseline_mesh(Method::kLinear, {640, 360}, {480, 360}, &m);
  const auto src = box_outline(nullptr, {640, 360}, ObjectBox{100, 40, 200, 80}, 4);
  const auto out = box_outline(&m, {640, 360}, ObjectBox{100, 40, 200, 80}, 4);
  ASSERT_EQ(src.size(), 17u);  // 4 a side and back to the start
  ASSERT_EQ(out.size(), 17u);
  EXPECT_NEAR(src[0]->x, 100, 1e-9);
  EXPECT_NEAR(src[4]->x, 300, 1e-5);
  EXPECT_NEAR(out[4]->x, 225, 1e-4);
  EXPECT_NEAR(out[8]->y, 120, 1e-4);
  EXPECT_NEAR(out[16]->x, 75, 1e-4);
}

// ---- stereoretarget-sample --boxes

TEST(Objects, SampleBoxesAreTheTruthsLeftEyeRects) {
  const std::string dir = test::scratch_dir();
  // A pan, a cut and objects near the edges: objects leave the picture and
  // a scene's objects end at the cut.
  const test::CommandResult r =
      test::run(test::bin("stereoretarget-sample") + " -o " + dir + "/clip.y4m --size 320x180 --frames 48 --objects 4" +
                " --pan 6 --cuts 1 --seed 11 --truth " + dir + "/truth.json --boxes " + dir + "/boxes.json");
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("boxes.json"), std::string::npos);
  sample::TruthFile truth;
  ASSERT_TRUE(sample::load_truth(dir + "/truth.json", &truth).is_ok());
  ObjectsFile boxes;
  const Status s = load_objects(dir + "/boxes.json", &boxes);
  ASSERT_TRUE(s.is_ok()) << s.message();
  EXPECT_EQ(boxes.clip, "clip");
  EXPECT_EQ(boxes.source, "clip.y4m");
  EXPECT_TRUE(boxes.watched);
  EXPECT_EQ(boxes.frames, 48);
  EXPECT_EQ(boxes.eye_size.width, 320);
  EXPECT_EQ(boxes.eye_size.height, 180);
  EXPECT_EQ(boxes.cuts, truth.cuts);
  ASSERT_EQ(boxes.cuts.size(), 1u);
  int present = 0, absent = 0;
  std::size_t keys = 0;
  for (const sample::TruthObject& o : truth.objects) {
    const ObjectTrack* track = nullptr;
    for (const ObjectTrack& t : boxes.objects)
      if (t.id == o.id) track = &t;
    bool ever = false;
    for (const sample::FrameTruth& f : truth.per_frame) ever = ever || f.eyes[0].find(o.id);
    if (!ever) {
      EXPECT_EQ(track, nullptr) << "object " << o.id << " is never visible";
      continue;
    }
    ASSERT_NE(track, nullptr) << "object " << o.id;
    EXPECT_EQ(track->kind, "object");
    keys += track->keys.size();
    for (const sample::FrameTruth& f : truth.per_frame) {
      const sample::EyeObject* e = f.eyes[0].find(o.id);
      const std::optional<ObjectBox> b = box_at(*track, f.frame);
      if (!e) {
        EXPECT_FALSE(b) << "object " << o.id << " frame " << f.frame;
        ++absent;
        continue;
      }
      ++present;
      ASSERT_TRUE(b) << "object " << o.id << " frame " << f.frame;
      EXPECT_NEAR(b->x, e->bbox.x, 1e-9) << "object " << o.id << " frame " << f.frame;
      EXPECT_NEAR(b->y, e->bbox.y, 1e-9) << "object " << o.id << " frame " << f.frame;
      EXPECT_NEAR(b->width, e->bbox.width, 1e-9) << "object " << o.id << " frame " << f.frame;
      EXPECT_NEAR(b->height, e->bbox.height, 1e-9) << "object " << o.id << " frame " << f.frame;
    }
  }
  EXPECT_GT(present, 0);
  EXPECT_GT(absent, 0);  // the second scene's objects before the cut, at least
  EXPECT_LT(keys, static_cast<std::size_t>(present));  // keys only where the motion changes

  // No objects: an unwatched clip, which the loader accepts.
  ASSERT_EQ(test::run(test::bin("stereoretarget-sample") + " -o " + dir + "/empty.y4m --size 64x36 --frames 3" +
                      " --objects 0 --truth " + dir + "/empty.json --boxes " + dir + "/empty.boxes.json")
                .exit_code,
            0);
  ObjectsFile empty;
  const Status se = load_objects(dir + "/empty.boxes.json", &empty);
  ASSERT_TRUE(se.is_ok()) << se.message();
  EXPECT_FALSE(empty.watched);
  EXPECT_TRUE(empty.objects.empty());
  // --boxes may not overwrite the other outputs.
  const test::CommandResult same = test::run(test::bin("stereoretarget-sample") + " -o " + dir +
                                             "/x.y4m --truth " + dir + "/x.json --boxes " + dir + "/x.json");
  EXPECT_EQ(same.exit_code, 2);
  EXPECT_NE(same.stderr_text.find("--boxes"), std::string::npos) << same.stderr_text;
}

}  // namespace
}  // namespace sr::eval
