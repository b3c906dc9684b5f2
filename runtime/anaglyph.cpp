#include "runtime/anaglyph.h"

#include <algorithm>
#include <array>
#include <cmath>

namespace sr {
namespace {

// E. Dubois, "Conversion of a Stereo Pair to Anaglyph with the
// Least-Squares Projection Method", March 2009 (the red-cyan matrices of
// http://www.site.uottawa.ca/~edubois/anaglyph/, which follow his ICASSP
// 2001 paper "A projection method to generate anaglyph stereo images").
// Rows give linear R, G, B of the anaglyph; columns weigh the eye's linear
// R, G, B. Each column sum over both matrices is 1 to within 0.001, so
// grey maps to grey.
constexpr double kDuboisLeft[3][3] = {
    {0.437, 0.449, 0.164},
    {-0.062, -0.062, -0.024},
    {-0.048, -0.050, -0.017},
};
constexpr double kDuboisRight[3][3] = {
    {-0.011, -0.032, -0.007},
    {0.377, 0.761, 0.009},
    {-0.026, -0.093, 1.234},
};

struct Coefficients {
  double kr, kb, kg;
};
Coefficients coefficients(YuvMatrix m) {
  return m == YuvMatrix::kBt601 ? Coefficients{0.299, 0.114, 0.587} : Coefficients{0.2126, 0.0722, 0.7152};
}

struct Rgb {
  double r, g, b;  // gamma-encoded R'G'B' in [0, 1] (clamped)
};

Rgb to_rgb(const Coefficients& c, uint8_t y, uint8_t u, uint8_t v) {
  const double ly = (y - 16) / 219.0, cb = (u - 128) / 224.0, cr = (v - 128) / 224.0;
  const double r = ly + 2 * (1 - c.kr) * cr;
  const double b = ly + 2 * (1 - c.kb) * cb;
  const double g = (ly - c.kr * r - c.kb * b) / c.kg;
  return {std::clamp(r, 0.0, 1.0), std::clamp(g, 0.0, 1.0), std::clamp(b, 0.0, 1.0)};
}

uint8_t code(double v) { return static_cast<uint8_t>(std::clamp(std::floor(v + 0.5), 0.0, 255.0)); }

// sRGB transfer (Dubois' how-to works in sRGB's linear light), both ways.
double to_linear(double v) { return v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4); }
double to_gamma(double v) { return v <= 0.0031308 ? v * 12.92 : 1.055 * std::pow(v, 1 / 2.4) - 0.055; }

// Both transfers through 4096-entry tables of the value quantised to
// 1/4095 (finer than the 8-bit codes on either side): a lookup instead of a
// pow per channel. Built once, thread-safe (static initialisation), no heap.
const std::array<double, 4096>& linear_table() {
  static const std::array<double, 4096> table = [] {
    std::array<double, 4096> t{};
    for (int i = 0; i < 4096; ++i) t[i] = to_linear(i / 4095.0);
    return t;
  }();
  return table;
}
const std::array<double, 4096>& gamma_table() {
  static const std::array<double, 4096> table = [] {
    std::array<double, 4096> t{};
    for (int i = 0; i < 4096; ++i) t[i] = to_gamma(i / 4095.0);
    return t;
  }();
  return table;
}
double lookup(const std::array<double, 4096>& t, double v) {
  return t[static_cast<int>(std::floor(std::clamp(v, 0.0, 1.0) * 4095 + 0.5))];
}

Rgb combine(AnaglyphKind kind, const Rgb& l, const Rgb& r) {
  if (kind == AnaglyphKind::kColour) return {l.r, r.g, r.b};
  const auto& lin = linear_table();
  const double el[3] = {lookup(lin, l.r), lookup(lin, l.g), lookup(lin, l.b)};
  const double er[3] = {lookup(lin, r.r), lookup(lin, r.g), lookup(lin, r.b)};
  double o[3];
  for (int i = 0; i < 3; ++i) {
    double s = 0;
    for (int j = 0; j < 3; ++j) s += kDuboisLeft[i][j] * el[j] + kDuboisRight[i][j] * er[j];
    o[i] = lookup(gamma_table(), s);
  }
  return {o[0], o[1], o[2]};
}

}  // namespace

Status make_anaglyph(const Image420& left, const Image420& right, AnaglyphKind kind, YuvMatrix matrix,
                     Image420& out) {
  if (left.empty() || left.width() != right.width() || left.height() != right.height() ||
      out.width() != left.width() || out.height() != left.height())
    return invalid_argument("anaglyph: the eyes and the output must be allocated at one size");
  const Coefficients c = coefficients(matrix);
  const int w = left.width(), h = left.height();
  for (int k = 0; k < left.plane_height(1); ++k)
    for (int j = 0; j < left.plane_width(1); ++j) {
      const uint8_t lu = left.row(1, k)[j], lv = left.row(2, k)[j];
      const uint8_t ru = right.row(1, k)[j], rv = right.row(2, k)[j];
      double sum_cb = 0, sum_cr = 0;
      int n = 0;
      for (int y = 2 * k; y < std::min(2 * k + 2, h); ++y)
        for (int x = 2 * j; x < std::min(2 * j + 2, w); ++x) {
          const Rgb a = combine(kind, to_rgb(c, left.row(0, y)[x], lu, lv), to_rgb(c, right.row(0, y)[x], ru, rv));
          const double ly = c.kr * a.r + c.kg * a.g + c.kb * a.b;
          out.row(0, y)[x] = code(16 + 219 * ly);
          sum_cb += (a.b - ly) / (2 * (1 - c.kb));
          sum_cr += (a.r - ly) / (2 * (1 - c.kr));
          ++n;
        }
      out.row(1, k)[j] = code(128 + 224 * sum_cb / n);
      out.row(2, k)[j] = code(128 + 224 * sum_cr / n);
    }
  return Status::ok();
}

}  // namespace sr
