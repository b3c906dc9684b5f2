#include "runtime/methods.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>

namespace sr {

std::optional<Method> parse_method(std::string_view name) {
  if (name == "linear") return Method::kLinear;
  if (name == "crop") return Method::kCrop;
  if (name == "letterbox") return Method::kLetterbox;
  if (name == "floating") return Method::kFloating;
  if (name == "fixed") return Method::kFixed;
  if (name == "nonlinear") return Method::kNonlinear;
  if (name == "widezoom") return Method::kWidezoom;
  return std::nullopt;
}

const char* method_name(Method method) {
  switch (method) {
    case Method::kLinear: return "linear";
    case Method::kCrop: return "crop";
    case Method::kLetterbox: return "letterbox";
    case Method::kFloating: return "floating";
    case Method::kFixed: return "fixed";
    case Method::kNonlinear: return "nonlinear";
    case Method::kWidezoom: return "widezoom";
  }
  return "linear";
}

namespace {

constexpr int kMinEyeSize = 32;

// round_to_even(num / den) = 2 * lround(num / (2 den)) for num >= 0, den > 0,
// in exact integer arithmetic: 2 * floor((num + den) / (2 den)); ties
// (num / den an odd integer) round up, as lround rounds halves away from 0.
int round_to_even(int64_t num, int64_t den) { return static_cast<int>(2 * ((num + den) / (2 * den))); }

std::string dims(Size s) { return std::to_string(s.width) + "x" + std::to_string(s.height); }

}  // namespace

Status target_size_from_aspect(Size source_display, int aspect_w, int aspect_h, Size* out) {
  if (aspect_w <= 0 || aspect_h <= 0)
    return invalid_argument("the target aspect must be positive, got " + std::to_string(aspect_w) + ":" +
                            std::to_string(aspect_h));
  if (source_display.width < kMinEyeSize || source_display.height < kMinEyeSize)
    return invalid_argument("the source eye " + dims(source_display) + " is smaller than " +
                            std::to_string(kMinEyeSize) + " px");
  const int64_t w = source_display.width, h = source_display.height;
  // Compare aw/ah with W/H exactly: aw * H against ah * W.
  const int64_t target = int64_t{aspect_w} * h, source = int64_t{aspect_h} * w;
  Size result;
  if (target < source) {  // narrower: keep the height, shrink the width
    result = {round_to_even(h * aspect_w, aspect_h), round_to_even(h, 1)};
  } else if (target > source) {  // wider: keep the width, shrink the height
    result = {round_to_even(w, 1), round_to_even(w * aspect_h, aspect_w)};
  } else {
    result = {round_to_even(w, 1), round_to_even(h, 1)};
  }
  if (result.width < kMinEyeSize || result.height < kMinEyeSize)
    return invalid_argument("the target aspect " + std::to_string(aspect_w) + ":" + std::to_string(aspect_h) +
                            " makes the eye " + dims(source_display) + " " + dims(result) +
                            ", smaller than " + std::to_string(kMinEyeSize) + " px");
  *out = result;
  return Status::ok();
}

double nonlinear_axis_map(double x, double length, double target_length) {
  const double r = target_length / length;
  const double a = std::min(1.0 / r, kNonlinearMaxCentreGain);
  const double half = length / 2, target_half = target_length / 2;
  const double u = (x - half) / half;
  return target_half + target_half * (a * u + (1 - a) * u * u * u);
}

void make_baseline_mesh(Method method, Size source_display, Size target_display, WarpMesh* mesh) {
  set_regular_source_grid(source_display, mesh);
  const double w = source_display.width, h = source_display.height;
  const double tw = target_display.width, th = target_display.height;
  const double sx = tw / w, sy = th / h;
  mesh->crop = CropWindow{0, 0, target_display.width, target_display.height};
  switch (method) {
    case Method::kCrop: {
      // The viewer sees the centre of the picture at its own proportions,
      // scaled just enough to fill the target; what sticks out along the
      // shrunk axis (the sides for 16:9 -> 4:3) is cut off.
      const double s = std::max(sx, sy);
      for (std::size_t i = 0; i < mesh->source.size(); ++i)
        mesh->output[i] = Vec2f{static_cast<float>(s * mesh->source[i].x), static_cast<float>(s * mesh->source[i].y)};
      mesh->crop.x = static_cast<float>((s * w - tw) / 2);
      mesh->crop.y = static_cast<float>((s * h - th) / 2);
      return;
    }
    case Method::kLetterbox: {
      // The viewer sees the whole picture at its own proportions, scaled to
      // fit, with black bars along the shrunk axis' other side (top and bottom
      // for 16:9 -> 4:3): the bars are left uncovered by the mesh.
      const double s = std::min(sx, sy);
      const double ox = (tw - s * w) / 2, oy = (th - s * h) / 2;
      for (std::size_t i = 0; i < mesh->source.size(); ++i)
        mesh->output[i] = Vec2f{static_cast<float>(s * mesh->source[i].x + ox),
                                static_cast<float>(s * mesh->source[i].y + oy)};
      return;
    }
    case Method::kNonlinear: {
      // Content-blind but kind to the centre: the middle keeps its proportions
      // (scale r a ~ 1) and the edges take the squeeze. A narrower target
      // (sx < sy) bends x, a wider one bends y; the other axis is linear.
      const bool bend_x = sx < sy;
      for (std::size_t i = 0; i < mesh->source.size(); ++i) {
        const double x = mesh->source[i].x, y = mesh->source[i].y;
        mesh->output[i] = bend_x ? Vec2f{static_cast<float>(nonlinear_axis_map(x, w, tw)), static_cast<float>(y * th / h)}
                                 : Vec2f{static_cast<float>(x * tw / w), static_cast<float>(nonlinear_axis_map(y, h, th))};
      }
      return;
    }
    case Method::kWidezoom: {
      // Half of the aspect change in the log domain each: scale factors
      // multiply, so crop sqrt(r) and stretch sqrt(r) give r. The kept axis
      // fills the target; the shrunk one is stretched by its kept-axis scale
      // times sqrt(r) and its centre is cropped to the target.
      if (sx < sy) {
        const double r = sx / sy, k = sy * std::sqrt(r);
        for (std::size_t i = 0; i < mesh->source.size(); ++i)
          mesh->output[i] = Vec2f{static_cast<float>(mesh->source[i].x * k), static_cast<float>(mesh->source[i].y * th / h)};
        mesh->crop.x = static_cast<float>((k * w - tw) / 2);
      } else {
        const double r = sy / sx, k = sx * std::sqrt(r);
        for (std::size_t i = 0; i < mesh->source.size(); ++i)
          mesh->output[i] = Vec2f{static_cast<float>(mesh->source[i].x * tw / w), static_cast<float>(mesh->source[i].y * k)};
        mesh->crop.y = static_cast<float>((k * h - th) / 2);
      }
      return;
    }
    case Method::kLinear:
    default: {
      // The viewer sees the whole picture filling the target, squeezed along
      // the shrunk axis: everything, circles included, is distorted alike.
      // x * W' / W rather than x * (W' / W), so the far edge lands exactly on W'.
      for (std::size_t i = 0; i < mesh->source.size(); ++i)
        mesh->output[i] = Vec2f{static_cast<float>(mesh->source[i].x * tw / w),
                                static_cast<float>(mesh->source[i].y * th / h)};
      return;
    }
  }
}

}  // namespace sr
