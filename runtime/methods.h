#pragma once
// The retargeting methods and the baseline ones that need no analysis. A
// method only produces meshes (mesh.h); the renderer (render.h) draws them.
// All geometry here is per eye, in display pixels (ALGORITHM.md,
// clarification 9).
#include <optional>
#include <string_view>

#include "platform/stereo_layout.h"
#include "platform/mesh.h"
#include "platform/status.h"

namespace sr {

enum class Method {
  kLinear,     // non-uniform rescale of the whole eye to the target size
  kCrop,       // uniform scale to fill the target, centred, the rest cut off
  kLetterbox,  // uniform scale to fit inside the target, black bars
  kFloating,   // the paper: volumetric warp with floating boundaries (solver/)
  kFixed,      // the foil: hard-boundary warp, then a significance-placed crop
  kNonlinear,  // Kodi's "Stretch 16:9 Nonlinear": scale ~1 at the centre, squeezing more towards the edges
  kWidezoom,   // Kodi's "Wide Zoom": half of the aspect change by a centred crop, half by a linear stretch
};

// True for the methods that need the significance stage and the solver.
inline bool is_warp_method(Method m) { return m == Method::kFloating || m == Method::kFixed; }

// "linear", "crop", "letterbox", "floating", "fixed", "nonlinear", "widezoom".
std::optional<Method> parse_method(std::string_view name);
const char* method_name(Method method);

// Output eye display size for a target aspect aw:ah (ALGORITHM.md,
// clarification 8: one axis shrinks). A target narrower than the source keeps
// the height and shrinks the width, W' = round_to_even(H * aw / ah); a wider
// one keeps the width, H' = round_to_even(W * ah / aw); an equal aspect keeps
// the size. round_to_even(x) = 2 * lround(x / 2), the nearest even integer;
// the kept axis goes through it too (a no-op for the usual even sizes), so
// every output size is even, as 4:2:0 encoders require. Examples: 640x360 to
// 4:3 is 480x360, to 21:9 is 640x274; 1920x1080 to 4:3 is 1440x1080.
// kInvalidArgument for a non-positive aspect, or a source or result smaller
// than 32 px on either axis.
Status target_size_from_aspect(Size source_display, int aspect_w, int aspect_h, Size* out);

// Fills the allocated `mesh` (cols, rows and the vertex arrays set; every
// method uses the same grid) with the baseline warp `method` from an eye of
// `source_display` to one of `target_display`: mesh.source is the regular
// grid over the source, mesh.output and mesh.crop as described per method in
// methods.cpp. `method` must be kLinear, kCrop, kLetterbox, kNonlinear or
// kWidezoom. The last two are separable, so the grid mesh carries them exactly
// at its vertices (and piecewise linearly in between).
//
// kNonlinear: along the shrunk axis (x for a narrower target, y for a wider
// one), with u = (x - W/2) / (W/2) in [-1, 1] and r = W'/W,
//   x' = W'/2 + (W'/2) * (a u + (1 - a) u^3),  a = min(1 / r, kNonlinearMaxCentreGain),
// so the edges stay on 0 and W', the centre scale is dx'/dx = r a (1 when
// 1/r <= 1.4, e.g. 16:9 -> 4:3 and 16:9 -> 21:9), the edge scale r (3 - 2a),
// and dx'/du > 0 (monotone) since a < 1.5. The other axis scales linearly.
// kWidezoom: with the aspect change r = (W'/H') / (W/H) < 1 (narrower) the
// height fills (s = H'/H), x is scaled by s sqrt(r) and the centre W' of it is
// kept: crop factor sqrt(r) times stretch factor sqrt(r) = r. A wider target
// (r > 1) does the same on y with 1/r.
void make_baseline_mesh(Method method, Size source_display, Size target_display, WarpMesh* mesh);

// The largest centre gain a of kNonlinear (1.5 would make the edge scale 0).
inline constexpr double kNonlinearMaxCentreGain = 1.4;
// kNonlinear's profile on one axis: source coordinate `x` of an axis of
// `length` to the output axis of `target_length` (see above).
double nonlinear_axis_map(double x, double length, double target_length);

}  // namespace sr
