#include "tools/sample/sample_generator.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <numeric>
#include <random>
#include <string>

namespace sr::sample {

namespace {

enum Shape { kEllipse = 0, kRoundedRect, kStar, kBlob, kShapeCount };
enum Motion { kRoam = 0, kEdgeLeft, kEdgeRight };
enum Pattern { kChecker = 0, kStripes, kRings, kDots, kPatternCount };

const char* shape_name(int shape) {
  switch (shape) {
    case kEllipse: return "ellipse";
    case kRoundedRect: return "rounded-rect";
    case kStar: return "star";
    default: return "blob";
  }
}
const char* motion_name(int motion) {
  switch (motion) {
    case kEdgeLeft: return "edge-left";
    case kEdgeRight: return "edge-right";
    default: return "roam";
  }
}

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}
uint32_t hash3(uint32_t seed, uint32_t a, uint32_t b) {
  return static_cast<uint32_t>(splitmix64(splitmix64((static_cast<uint64_t>(a) << 32) | b) ^ seed) >> 32);
}

// Numbers from the engine's raw 32-bit output: std::*_distribution are
// implementation-defined and would make the clip depend on the library.
class Rng {
 public:
  explicit Rng(uint32_t seed) : engine_(seed) {}
  uint32_t next() { return static_cast<uint32_t>(engine_()); }
  double uniform() { return next() * (1.0 / 4294967296.0); }  // [0, 1)
  double range(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  int below(int n) { return static_cast<int>((static_cast<uint64_t>(next()) * static_cast<uint64_t>(n)) >> 32); }
  int between(int lo, int hi) { return lo + below(hi - lo + 1); }  // inclusive
  int sign() { return (next() & 1u) ? 1 : -1; }

 private:
  std::mt19937 engine_;
};

// cos(18 deg * m), from a table: the star's and blob's angles are multiples
// of 18 degrees, so shapes need no libm transcendental (whose last bit may
// differ between libm builds).
double cos18(int m) {
  static constexpr double c[6] = {1.0, 0.9510565162951535, 0.8090169943749475, 0.5877852522924731,
                                  0.30901699437494745, 0.0};
  m = ((m % 20) + 20) % 20;
  if (m <= 5) return c[m];
  if (m <= 10) return -c[10 - m];
  if (m <= 15) return -c[m - 10];
  return c[20 - m];
}
double sin18(int m) { return cos18(m - 5); }

struct Yuv {
  uint8_t y, u, v;
};
uint8_t clamp_u8(double v, int lo, int hi) {
  const long r = std::lround(v);
  return static_cast<uint8_t>(r < lo ? lo : r > hi ? hi : r);
}
// HSV (h in degrees) to BT.601 limited-range YUV.
Yuv hsv_to_yuv(double h, double s, double v) {
  h = std::fmod(h, 360.0);
  if (h < 0) h += 360.0;
  const int sector = static_cast<int>(h / 60.0) % 6;
  const double f = h / 60.0 - std::floor(h / 60.0);
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  double r = v, g = t, b = p;
  switch (sector) {
    case 0: r = v, g = t, b = p; break;
    case 1: r = q, g = v, b = p; break;
    case 2: r = p, g = v, b = t; break;
    case 3: r = p, g = q, b = v; break;
    case 4: r = t, g = p, b = v; break;
    default: r = v, g = p, b = q; break;
  }
  return Yuv{clamp_u8(16 + 65.481 * r + 128.553 * g + 24.966 * b, 16, 235),
             clamp_u8(128 - 37.797 * r - 74.203 * g + 112.0 * b, 16, 240),
             clamp_u8(128 + 112.0 * r - 93.786 * g - 18.214 * b, 16, 240)};
}

int64_t floor_div(int64_t a, int64_t b) {
  const int64_t q = a / b;
  return (a % b != 0 && ((a < 0) != (b < 0))) ? q - 1 : q;
}
int64_t floor_mod(int64_t a, int64_t b) { return a - floor_div(a, b) * b; }

// Linear motion with bounce between lo and hi (integer pixels), in 1/16 px
// steps: a triangle wave, so every position is an exact integer.
constexpr int kMotionQ = 16;
int bounce(int lo, int hi, int64_t start_q, int64_t velocity_q, int64_t t) {
  const int64_t span = static_cast<int64_t>(hi - lo) * kMotionQ;
  if (span <= 0) return lo;
  int64_t m = floor_mod(start_q - static_cast<int64_t>(lo) * kMotionQ + velocity_q * t, 2 * span);
  if (m > span) m = 2 * span - m;
  return lo + static_cast<int>((m + kMotionQ / 2) / kMotionQ);
}

struct ObjectDesc {
  int id = 0;
  int disparity = 0;
  int shape = kEllipse;
  int motion = kRoam;
  int w = 0, h = 0;  // sprite size
  Box tight;         // of the mask inside the sprite
  // Appearance.
  double hue = 0, saturation = 0.9;
  int pattern = kChecker;
  int pattern_cell = 4;
  double corner = 0.3;        // rounded-rect corner radius / min half-size
  double star_inner = 0.5;    // star inner / outer radius
  int star_turn = 0;          // 0: a point up; 2 (x 18 deg): a point down
  double blob_a2 = 0.1, blob_a3 = 0.1;
  int blob_p2 = 0, blob_p3 = 0;  // phases, multiples of 18 deg
  uint32_t grain_seed = 0;
  // Motion of the left-eye sprite's top-left corner.
  int x_lo = 0, x_hi = 0, y_lo = 0, y_hi = 0;
  int64_t x0_q = 0, y0_q = 0, vx_q = 0, vy_q = 0;
};

struct SceneDesc {
  int first_frame = 0, end_frame = 0;
  uint32_t seed = 0;
  // Background.
  int y_mean = 110, y_contrast = 40, terrace_step = 24, terrace_level = 150;
  Yuv colour0{}, colour1{}, colour2{};
  uint32_t noise_seed = 0;
  // Objects; draw_order is far to near.
  int count = 0;
  ObjectDesc objects[kMaxObjects];
  int draw_order[kMaxObjects] = {};
};

// The star's ten vertices (outer, inner, ...), once per rasterisation.
struct StarVertices {
  double x[10], y[10];
  explicit StarVertices(const ObjectDesc& o) {
    for (int k = 0; k < 10; ++k) {
      const double r = (k % 2 == 0) ? 1.0 : o.star_inner;
      x[k] = r * cos18(-5 + 2 * k + o.star_turn);
      y[k] = r * sin18(-5 + 2 * k + o.star_turn);
    }
  }
};

bool inside_shape(const ObjectDesc& o, const StarVertices& star, double px, double py) {
  // px, py: pixel centre in sprite pixels; n*: normalised to [-1, 1].
  const double a = o.w * 0.5, b = o.h * 0.5;
  const double dx = px - a, dy = py - b;
  const double nx = dx / a, ny = dy / b;
  switch (o.shape) {
    case kEllipse: return nx * nx + ny * ny <= 1.0;
    case kRoundedRect: {
      const double r = o.corner * std::min(a, b);
      const double ax = std::fabs(dx), ay = std::fabs(dy);
      if (ax > a || ay > b) return false;
      if (ax <= a - r || ay <= b - r) return true;
      const double cx = ax - (a - r), cy = ay - (b - r);
      return cx * cx + cy * cy <= r * r;
    }
    case kStar: {
      // Five points at -90 + 36k degrees (y down: the first points up); the
      // star spans y in [-1, cos 36], rescaled so it fills the sprite.
      // Turned by 36 degrees (star_turn 2) it points down and spans
      // [-cos 36, 1] instead.
      const double sx = nx * 0.9510565162951535;
      const double sy = ny * 0.9045084971874737 + (o.star_turn == 0 ? -0.09549150281252629 : 0.09549150281252629);
      bool in = false;
      const double* vx = star.x;
      const double* vy = star.y;
      for (int k = 0, j = 9; k < 10; j = k++) {
        if ((vy[k] > sy) != (vy[j] > sy) && sx < (vx[j] - vx[k]) * (sy - vy[k]) / (vy[j] - vy[k]) + vx[k]) in = !in;
      }
      return in;
    }
    default: {
      // Radial harmonics r(theta) = R (1 + a2 cos(2 theta - p2) + a3 cos(3 theta - p3)),
      // with cos/sin of n theta from the point itself (no atan2).
      const double rho2 = nx * nx + ny * ny;
      if (rho2 == 0) return true;
      const double rho = std::sqrt(rho2);
      const double c = nx / rho, s = ny / rho;
      const double c2 = c * c - s * s, s2 = 2 * c * s;
      const double c3 = 4 * c * c * c - 3 * c, s3 = 3 * s - 4 * s * s * s;
      const double r = 0.78 * (1 + o.blob_a2 * (c2 * cos18(o.blob_p2) + s2 * sin18(o.blob_p2)) +
                               o.blob_a3 * (c3 * cos18(o.blob_p3) + s3 * sin18(o.blob_p3)));
      return rho <= r;
    }
  }
}

// Rasterises the shape's mask (1 inside) into `mask` with row stride
// `stride`; returns the tight box.
Box shape_mask(const ObjectDesc& o, uint8_t* mask, int stride) {
  int x0 = o.w, y0 = o.h, x1 = -1, y1 = -1;
  const StarVertices star(o);
  for (int j = 0; j < o.h; ++j)
    for (int i = 0; i < o.w; ++i) {
      const bool in = inside_shape(o, star, i + 0.5, j + 0.5);
      mask[j * stride + i] = in ? 1 : 0;
      if (in) {
        x0 = std::min(x0, i), x1 = std::max(x1, i);
        y0 = std::min(y0, j), y1 = std::max(y1, j);
      }
    }
  if (x1 < 0) return Box{};
  return Box{x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}

int largest_power_of_two_at_most(int v) {
  int p = 1;
  while (p * 2 <= v) p *= 2;
  return p;
}

}  // namespace

// ---------------------------------------------------------------------------

int64_t audio_sample_start(int64_t frame, Rational fr) {
  return frame * kAudioRate * fr.den / fr.num;
}

std::vector<int> cut_frames(int frames, int cuts) {
  std::vector<int> out;
  for (int i = 0; i < cuts; ++i)
    out.push_back(static_cast<int>(static_cast<int64_t>(i + 1) * frames / (cuts + 1)));
  return out;
}

Status parse_frame_rate(std::string_view text, Rational* out) {
  const std::string shown(text);
  auto bad = [&] { return invalid_argument("--fps: expected a rate like 30, 29.97 or 30000/1001, got \"" + shown + "\""); };
  auto parse_int = [](std::string_view s, int64_t* v) {
    if (s.empty()) return false;
    const auto r = std::from_chars(s.data(), s.data() + s.size(), *v);
    return r.ec == std::errc() && r.ptr == s.data() + s.size();
  };
  int64_t num = 0, den = 1;
  if (const auto slash = text.find('/'); slash != std::string_view::npos) {
    if (!parse_int(text.substr(0, slash), &num) || !parse_int(text.substr(slash + 1), &den) || den <= 0) return bad();
  } else {
    const auto dot = text.find('.');
    const std::string_view ip = text.substr(0, dot);
    const std::string_view fp = dot == std::string_view::npos ? std::string_view() : text.substr(dot + 1);
    if (ip.empty() || ip.size() > 6 || fp.size() > 6) return bad();
    if (!parse_int(ip, &num) || num < 0 || ip[0] == '+' || ip[0] == '-') return bad();
    int64_t frac = 0;
    if (dot != std::string_view::npos && (fp.empty() || !parse_int(fp, &frac) || fp[0] == '+' || fp[0] == '-'))
      return bad();
    for (std::size_t i = 0; i < fp.size(); ++i) den *= 10;
    num = num * den + frac;
    if (frac != 0) {
      // NTSC rates are written rounded (29.97, 23.976, 59.94): snap to n*1000/1001.
      const double v = static_cast<double>(num) / den;
      const int64_t n = std::llround(v * 1.001);
      if (n > 0 && std::fabs(v - n * 1000.0 / 1001.0) < 0.005) num = n * 1000, den = 1001;
    }
  }
  if (num <= 0) return bad();
  const int64_t g = std::gcd(num, den);
  num /= g, den /= g;
  if (num < den || num > 1000 * den) return invalid_argument("--fps must be between 1 and 1000, got \"" + shown + "\"");
  *out = Rational{static_cast<int>(num), static_cast<int>(den)};
  return Status::ok();
}

Status validate(const SampleSettings& s) {
  const int w = s.eye_size.width, h = s.eye_size.height;
  const std::string dims = std::to_string(w) + "x" + std::to_string(h);
  if (w < kMinEyeSize || h < kMinEyeSize)
    return invalid_argument("--size " + dims + " is too small (each eye needs at least 32x32)");
  if (w > kMaxEyeSize || h > kMaxEyeSize) return invalid_argument("--size " + dims + " is too large (at most 8192x8192)");
  if (w % 2 != 0 || h % 2 != 0) return invalid_argument("--size " + dims + " must be even in both dimensions (4:2:0)");
  if (s.layout == StereoLayout::kMono) return invalid_argument("--layout must be sbs, sbs-half, tab or tab-half");
  if (s.layout == StereoLayout::kSbsHalf && w % 4 != 0)
    return invalid_argument("--size " + dims + ": sbs-half needs a width divisible by 4 (the squeezed eye must be even)");
  if (s.layout == StereoLayout::kTabHalf && h % 4 != 0)
    return invalid_argument("--size " + dims + ": tab-half needs a height divisible by 4 (the squeezed eye must be even)");
  if (s.layout == StereoLayout::kSbsHalf && w < 2 * kMinEyeSize)
    return invalid_argument("--size " + dims + ": sbs-half needs a width of at least 64 (each stored eye at least 32)");
  if (s.layout == StereoLayout::kTabHalf && h < 2 * kMinEyeSize)
    return invalid_argument("--size " + dims + ": tab-half needs a height of at least 64 (each stored eye at least 32)");
  if (s.frames < 1 || s.frames > kMaxFrames) return invalid_argument("--frames must be between 1 and 1000000");
  if (s.frame_rate.num <= 0 || s.frame_rate.den <= 0 || s.frame_rate.den > 1000000 || s.frame_rate.num < s.frame_rate.den ||
      s.frame_rate.num > 1000LL * s.frame_rate.den)
    return invalid_argument("--fps must be between 1 and 1000");
  if (s.objects < 0 || s.objects > kMaxObjects) return invalid_argument("--objects must be between 0 and 16");
  if (!std::isfinite(s.pan_px_per_frame) || std::fabs(s.pan_px_per_frame) > kMaxPan)
    return invalid_argument("--pan must be a number between -1000 and 1000");
  if (s.cuts < 0 || s.cuts >= s.frames)
    return invalid_argument("--cuts must be between 0 and frames - 1 (" + std::to_string(s.frames - 1) + ")");
  Size stored = stored_eye_size(s.layout, s.eye_size);
  EyeGeometry g;
  Status st = eye_geometry(s.layout, packed_size(s.layout, s.eye_size), &g);
  if (!st.is_ok() || !(g.stored == stored) || !(g.display == s.eye_size))
    return invalid_argument("--size " + dims + " does not fit layout " + stereo_layout_name(s.layout));
  return Status::ok();
}

// ---------------------------------------------------------------------------

struct SampleGenerator::Impl {
  SampleSettings settings;
  int W = 0, H = 0;
  Size stored;
  Size packed_sz;
  int bg_disparity = 0;
  std::vector<int> cuts;
  std::vector<SceneDesc> scenes;
  std::vector<TruthObject> objects;

  // Background texture: period P in x (a multiple of every noise cell), then
  // a wrapped copy of the first W + disparity + 1 columns so a row is read
  // without a modulo.
  int period = 0, tex_w = 0, cell0_shift = 0;
  std::vector<uint8_t> tex_y, tex_u, tex_v;
  std::vector<int32_t> acc_a, acc_b, acc_c, lat0, lat1;
  int smooth[257] = {};

  // Sprites of the current scene, one per slot, row stride sprite_stride.
  int sprite_stride = 0, sprite_rows = 0;
  std::vector<uint8_t> spr_y[kMaxObjects], spr_u[kMaxObjects], spr_v[kMaxObjects], spr_m[kMaxObjects];
  std::vector<uint8_t> scratch_mask;

  // Per eye: 4:4:4 chroma and labels (0 background, 1 + slot) at display
  // size; luma goes straight into eye[e].
  std::vector<uint8_t> work_u[2], work_v[2], labels[2];
  Image420 eye[2], stored_eye[2], packed;
  int built_scene = -1, rendered = -1, rendered_scene = -1;
  int placed_x[2][kMaxObjects] = {}, placed_y[kMaxObjects] = {};

  float sine[1200] = {};  // 440 Hz at 48 kHz repeats every 1200 samples (11 cycles)
  int audio_capacity = 0;

  void describe_scene(int s);
  void build_background(const SceneDesc& sc);
  void build_sprite(const ObjectDesc& o, int slot);
  void render_eye(const SceneDesc& sc, int e, int frame);
};

namespace {

// Adds weight * valuenoise(x, y) (0..255) for x in [0, period) to acc.
// Lattice values are hashed per (cell column mod period, cell row), so the
// texture tiles exactly with the period.
void octave_row(uint32_t seed, int shift, int period, int y, int weight, const int* smooth, int32_t* acc,
                int32_t* lat0, int32_t* lat1) {
  const int cell = 1 << shift;
  const int lw = period >> shift;
  const int j0 = y >> shift;
  for (int i = 0; i < lw; ++i) {
    lat0[i] = hash3(seed, static_cast<uint32_t>(i), static_cast<uint32_t>(j0)) & 255;
    lat1[i] = hash3(seed, static_cast<uint32_t>(i), static_cast<uint32_t>(j0 + 1)) & 255;
  }
  lat0[lw] = lat0[0];
  lat1[lw] = lat1[0];
  const int ty = smooth[((y & (cell - 1)) << 8) >> shift];
  for (int x = 0; x < period; ++x) {
    const int i0 = x >> shift;
    const int tx = smooth[((x & (cell - 1)) << 8) >> shift];
    const int top = lat0[i0] * (256 - tx) + lat0[i0 + 1] * tx;
    const int bottom = lat1[i0] * (256 - tx) + lat1[i0 + 1] * tx;
    const int v = static_cast<int>((static_cast<int64_t>(top) * (256 - ty) + static_cast<int64_t>(bottom) * ty + 32768) >> 16);
    acc[x] += weight * v;
  }
}

}  // namespace

void SampleGenerator::Impl::describe_scene(int s) {
  SceneDesc& sc = scenes[s];
  sc.seed = static_cast<uint32_t>(splitmix64((static_cast<uint64_t>(settings.seed) << 20) ^ static_cast<uint64_t>(s)));
  Rng rng(sc.seed);
  // Background: a muted palette so the saturated objects stand out.
  const double bg_hue = rng.range(0, 360), bg_sat = rng.range(0.15, 0.35);
  sc.colour0 = hsv_to_yuv(bg_hue, bg_sat, 0.55);
  sc.colour1 = hsv_to_yuv(bg_hue + rng.range(40, 120), bg_sat, 0.55);
  sc.colour2 = hsv_to_yuv(bg_hue + 180, std::min(1.0, bg_sat * 1.4), 0.55);
  sc.y_mean = rng.between(85, 135);
  sc.y_contrast = rng.between(45, 65);
  sc.terrace_step = rng.between(18, 30) * rng.sign();
  sc.terrace_level = rng.between(140, 165);
  sc.noise_seed = rng.next();

  const int K = settings.objects;
  sc.count = K;
  int shapes[kShapeCount] = {kEllipse, kRoundedRect, kStar, kBlob};
  for (int i = kShapeCount - 1; i > 0; --i) std::swap(shapes[i], shapes[rng.below(i + 1)]);
  // Distinct disparities while the range allows; nearer than the background.
  const int d_min = std::max(bg_disparity + 1, static_cast<int>(std::lround(6.0 * W / 640.0)));
  const int d_max = std::max(d_min + 3, static_cast<int>(std::lround(24.0 * W / 640.0)));
  std::vector<int> pool;
  for (int d = d_min; d <= d_max; ++d) pool.push_back(d);
  for (int i = static_cast<int>(pool.size()) - 1; i > 0; --i) std::swap(pool[i], pool[rng.below(i + 1)]);
  const double hue0 = rng.range(0, 360);
  // With two or more objects the last one keeps to a side of the frame, so
  // every such scene has salient content off-centre.
  const int edge_side = rng.sign();
  const int max_sprite = sprite_stride;
  for (int j = 0; j < K; ++j) {
    ObjectDesc& o = sc.objects[j];
    o.id = s * K + j + 1;
    o.disparity = pool[j % pool.size()];
    o.shape = shapes[j % kShapeCount];
    o.motion = (K >= 2 && j == K - 1) ? (edge_side < 0 ? kEdgeLeft : kEdgeRight) : kRoam;
    const double size = H * rng.range(0.12, 0.25);
    const double aspect = rng.range(0.9, 1.6);
    double w = size, h = size;
    switch (o.shape) {
      case kEllipse: case kRoundedRect: w = size * aspect; break;
      case kStar: w = h = size * 1.2; break;
      default: w = size * rng.range(1.0, 1.4), h = size * 1.05; break;
    }
    o.w = std::clamp(static_cast<int>(std::lround(w)), 4, max_sprite);
    o.h = std::clamp(static_cast<int>(std::lround(h)), 4, sprite_rows);
    o.hue = hue0 + j * 360.0 / K + rng.range(-8, 8);
    o.saturation = rng.range(0.8, 1.0);
    o.pattern = rng.below(kPatternCount);
    o.pattern_cell = std::max(2, static_cast<int>(std::lround(o.h * rng.range(0.14, 0.22))));
    o.corner = rng.range(0.25, 0.5);
    o.star_inner = rng.range(0.42, 0.55);
    o.star_turn = 2 * rng.below(2);
    o.blob_a2 = rng.range(0.07, 0.13);
    o.blob_a3 = rng.range(0.07, 0.13);
    o.blob_p2 = rng.below(20);
    o.blob_p3 = rng.below(20);
    o.grain_seed = rng.next();
    // Left-eye x range: the right eye is d further left, so both eyes stay
    // mostly (>= 5/6 of the width) inside the frame.
    int x_lo = o.disparity - o.w / 6, x_hi = W - o.w + o.w / 6;
    if (x_hi < x_lo) x_hi = x_lo;
    const int side_span = std::max(1, W / 10);
    if (o.motion == kEdgeLeft) x_hi = std::min(x_hi, x_lo + side_span);
    if (o.motion == kEdgeRight) x_lo = std::max(x_lo, x_hi - side_span);
    o.x_lo = x_lo, o.x_hi = x_hi;
    o.y_lo = -o.h / 8, o.y_hi = std::max(o.y_lo, H - o.h + o.h / 8);
    const double vx = (o.motion == kRoam ? rng.range(0.6, 2.5) : rng.range(0.2, 0.8)) * W / 640.0;
    const double vy = rng.range(0.2, 1.2) * H / 360.0;
    o.vx_q = rng.sign() * std::max<int64_t>(1, std::llround(vx * kMotionQ));
    o.vy_q = rng.sign() * std::max<int64_t>(1, std::llround(vy * kMotionQ));
    o.x0_q = static_cast<int64_t>(o.x_lo) * kMotionQ + rng.below((o.x_hi - o.x_lo) * kMotionQ + 1);
    o.y0_q = static_cast<int64_t>(o.y_lo) * kMotionQ + rng.below((o.y_hi - o.y_lo) * kMotionQ + 1);
    o.tight = shape_mask(o, scratch_mask.data(), sprite_stride);
  }
  // Far to near; equal disparities: the later slot on top.
  for (int j = 0; j < K; ++j) sc.draw_order[j] = j;
  std::stable_sort(sc.draw_order, sc.draw_order + K,
                   [&](int a, int b) { return sc.objects[a].disparity < sc.objects[b].disparity; });
}

void SampleGenerator::Impl::build_background(const SceneDesc& sc) {
  const int P = period;
  const int c0 = cell0_shift;
  for (int y = 0; y < H; ++y) {
    std::fill(acc_a.begin(), acc_a.end(), 0);
    std::fill(acc_b.begin(), acc_b.end(), 0);
    std::fill(acc_c.begin(), acc_c.end(), 0);
    // a: luma fBm, five octaves from H/2 down to H/32 cells, the fine ones
    // strong enough for block matching; b: the terrace field that cuts the
    // background into regions with hard edges; c: slow colour blend.
    static constexpr int kWeights[5] = {8, 6, 5, 4, 3};
    int wsum_a = 0;
    for (int o = 0; o < 5; ++o) {
      const int shift = std::max(1, c0 - o);
      octave_row(sc.noise_seed + o, shift, P, y, kWeights[o], smooth, acc_a.data(), lat0.data(), lat1.data());
      wsum_a += kWeights[o];
    }
    octave_row(sc.noise_seed + 11, c0, P, y, 2, smooth, acc_b.data(), lat0.data(), lat1.data());
    octave_row(sc.noise_seed + 12, std::max(1, c0 - 1), P, y, 1, smooth, acc_b.data(), lat0.data(), lat1.data());
    octave_row(sc.noise_seed + 21, c0, P, y, 1, smooth, acc_c.data(), lat0.data(), lat1.data());
    uint8_t* ty = tex_y.data() + static_cast<std::size_t>(y) * tex_w;
    uint8_t* tu = tex_u.data() + static_cast<std::size_t>(y) * tex_w;
    uint8_t* tv = tex_v.data() + static_cast<std::size_t>(y) * tex_w;
    for (int x = 0; x < P; ++x) {
      const int n = acc_a[x] / wsum_a;  // 0..255
      const bool terrace = acc_b[x] / 3 > sc.terrace_level;
      const int blend = acc_c[x];  // 0..255
      const int grain = static_cast<int>(hash3(sc.noise_seed ^ 0x5bd1e995u, static_cast<uint32_t>(x), static_cast<uint32_t>(y)) & 15) - 8;
      int Y = sc.y_mean + (n - 128) * sc.y_contrast / 128 + grain + (terrace ? sc.terrace_step : 0);
      int U = sc.colour0.u + (sc.colour1.u - sc.colour0.u) * blend / 255;
      int V = sc.colour0.v + (sc.colour1.v - sc.colour0.v) * blend / 255;
      if (terrace) U = (U + sc.colour2.u + 1) / 2, V = (V + sc.colour2.v + 1) / 2;
      ty[x] = static_cast<uint8_t>(std::clamp(Y, 16, 235));
      tu[x] = static_cast<uint8_t>(std::clamp(U, 16, 240));
      tv[x] = static_cast<uint8_t>(std::clamp(V, 16, 240));
    }
    for (int x = P; x < tex_w; ++x) ty[x] = ty[x - P], tu[x] = tu[x - P], tv[x] = tv[x - P];
  }
}

void SampleGenerator::Impl::build_sprite(const ObjectDesc& o, int slot) {
  const int st = sprite_stride;
  uint8_t* m = spr_m[slot].data();
  shape_mask(o, m, st);
  const Yuv light = hsv_to_yuv(o.hue, o.saturation, 0.95);
  const Yuv dark = hsv_to_yuv(o.hue + 25, o.saturation, 0.5);
  const Yuv outline = hsv_to_yuv(o.hue, o.saturation, 0.22);
  // A dark rim: strong edges against any background, for saliency and
  // segmentation.
  const int rim = std::max(1, H / 240);
  const int cell = o.pattern_cell;
  for (int j = 0; j < o.h; ++j)
    for (int i = 0; i < o.w; ++i) {
      const std::size_t k = static_cast<std::size_t>(j) * st + i;
      if (!m[k]) {
        spr_y[slot][k] = 16, spr_u[slot][k] = 128, spr_v[slot][k] = 128;
        continue;
      }
      bool edge = false;
      for (int dj = -rim; dj <= rim && !edge; ++dj)
        for (int di = -rim; di <= rim && !edge; ++di) {
          const int ii = i + di, jj = j + dj;
          edge = ii < 0 || jj < 0 || ii >= o.w || jj >= o.h || !m[static_cast<std::size_t>(jj) * st + ii];
        }
      bool alt = false;
      switch (o.pattern) {
        case kChecker: alt = ((i / cell) + (j / cell)) & 1; break;
        case kStripes: alt = ((i + j) / cell) & 1; break;
        case kRings: {
          const double nx = (i + 0.5 - o.w * 0.5) / (o.w * 0.5), ny = (j + 0.5 - o.h * 0.5) / (o.h * 0.5);
          alt = static_cast<int>(std::sqrt(nx * nx + ny * ny) * 4.0) & 1;
          break;
        }
        default: {
          const int ci = i % cell - cell / 2, cj = j % cell - cell / 2;
          alt = 9 * (ci * ci + cj * cj) < 2 * cell * cell;
          break;
        }
      }
      const Yuv c = edge ? outline : alt ? dark : light;
      const int grain = static_cast<int>(hash3(o.grain_seed, static_cast<uint32_t>(i), static_cast<uint32_t>(j)) % 13) - 6;
      spr_y[slot][k] = static_cast<uint8_t>(std::clamp(c.y + grain, 16, 235));
      spr_u[slot][k] = c.u;
      spr_v[slot][k] = c.v;
    }
}

void SampleGenerator::Impl::render_eye(const SceneDesc& sc, int e, int frame) {
  // Background: left-eye pixel x shows texel x + camera_x, the right eye
  // texel x + camera_x + bg_disparity, so a background point seen at x by the
  // left eye is at x - bg_disparity in the right. The same fraction in both
  // eyes keeps the correspondence exact.
  const int64_t cam_q = std::llround(settings.pan_px_per_frame * frame * 256.0);
  const int64_t ci = floor_div(cam_q, 256);
  const int f = static_cast<int>(cam_q - ci * 256);
  const int base = static_cast<int>(floor_mod(ci, period)) + (e == 1 ? bg_disparity : 0);
  Image420& img = eye[e];
  for (int y = 0; y < H; ++y) {
    const uint8_t* sy = tex_y.data() + static_cast<std::size_t>(y) * tex_w + base;
    const uint8_t* su = tex_u.data() + static_cast<std::size_t>(y) * tex_w + base;
    const uint8_t* sv = tex_v.data() + static_cast<std::size_t>(y) * tex_w + base;
    uint8_t* dy = img.row(0, y);
    uint8_t* du = work_u[e].data() + static_cast<std::size_t>(y) * W;
    uint8_t* dv = work_v[e].data() + static_cast<std::size_t>(y) * W;
    for (int x = 0; x < W; ++x) {
      dy[x] = static_cast<uint8_t>((sy[x] * (256 - f) + sy[x + 1] * f + 128) >> 8);
      du[x] = static_cast<uint8_t>((su[x] * (256 - f) + su[x + 1] * f + 128) >> 8);
      dv[x] = static_cast<uint8_t>((sv[x] * (256 - f) + sv[x + 1] * f + 128) >> 8);
    }
  }
  std::memset(labels[e].data(), 0, labels[e].size());
  // Objects far to near, pasted at integer positions without blending.
  for (int k = 0; k < sc.count; ++k) {
    const int slot = sc.draw_order[k];
    const ObjectDesc& o = sc.objects[slot];
    const int px = placed_x[e][slot], py = placed_y[slot];
    const int j0 = std::max(0, -py), j1 = std::min(o.h, H - py);
    const int i0 = std::max(0, -px), i1 = std::min(o.w, W - px);
    const uint8_t label = static_cast<uint8_t>(slot + 1);
    for (int j = j0; j < j1; ++j) {
      const std::size_t sk = static_cast<std::size_t>(j) * sprite_stride;
      const int y = py + j;
      uint8_t* dy = img.row(0, y);
      const std::size_t row = static_cast<std::size_t>(y) * W;
      for (int i = i0; i < i1; ++i) {
        if (!spr_m[slot][sk + i]) continue;
        const int x = px + i;
        dy[x] = spr_y[slot][sk + i];
        work_u[e][row + x] = spr_u[slot][sk + i];
        work_v[e][row + x] = spr_v[slot][sk + i];
        labels[e][row + x] = label;
      }
    }
  }
  // 4:4:4 -> 4:2:0: each chroma sample is the rounded mean of its 2x2 block.
  for (int cy = 0; cy < H / 2; ++cy) {
    const uint8_t* u0 = work_u[e].data() + static_cast<std::size_t>(2 * cy) * W;
    const uint8_t* v0 = work_v[e].data() + static_cast<std::size_t>(2 * cy) * W;
    uint8_t* du = img.row(1, cy);
    uint8_t* dv = img.row(2, cy);
    for (int cx = 0; cx < W / 2; ++cx) {
      const int x = 2 * cx;
      du[cx] = static_cast<uint8_t>((u0[x] + u0[x + 1] + u0[W + x] + u0[W + x + 1] + 2) >> 2);
      dv[cx] = static_cast<uint8_t>((v0[x] + v0[x + 1] + v0[W + x] + v0[W + x + 1] + 2) >> 2);
    }
  }
}

namespace {

// Halves the width: out[i] = (in[2i-1] + 3 in[2i] + 3 in[2i+1] + in[2i+2] + 4) / 8,
// edges clamped. [1 3 3 1]/8 is a [1 2 1]/4 prefilter followed by a 2-tap
// box, centred on the stored pixel (display pixels 2i and 2i+1).
void squeeze_horizontal(const Image420& src, Image420& dst) {
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const int wi = src.plane_width(p), wo = dst.plane_width(p);
    for (int r = 0; r < dst.plane_height(p); ++r) {
      const uint8_t* in = src.row(p, r);
      uint8_t* out = dst.row(p, r);
      for (int i = 0; i < wo; ++i) {
        const int a = std::max(0, 2 * i - 1), d = std::min(wi - 1, 2 * i + 2);
        out[i] = static_cast<uint8_t>((in[a] + 3 * in[2 * i] + 3 * in[2 * i + 1] + in[d] + 4) >> 3);
      }
    }
  }
}

void squeeze_vertical(const Image420& src, Image420& dst) {
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const int hi = src.plane_height(p), w = dst.plane_width(p);
    for (int r = 0; r < dst.plane_height(p); ++r) {
      const uint8_t* a = src.row(p, std::max(0, 2 * r - 1));
      const uint8_t* b = src.row(p, 2 * r);
      const uint8_t* c = src.row(p, 2 * r + 1);
      const uint8_t* d = src.row(p, std::min(hi - 1, 2 * r + 2));
      uint8_t* out = dst.row(p, r);
      for (int x = 0; x < w; ++x) out[x] = static_cast<uint8_t>((a[x] + 3 * b[x] + 3 * c[x] + d[x] + 4) >> 3);
    }
  }
}

}  // namespace

// ---------------------------------------------------------------------------

SampleGenerator::SampleGenerator() : impl_(std::make_unique<Impl>()) {}
SampleGenerator::~SampleGenerator() = default;

Status SampleGenerator::open(const SampleSettings& settings) {
  SR_RETURN_IF_ERROR(validate(settings));
  impl_ = std::make_unique<Impl>();
  Impl& m = *impl_;
  m.settings = settings;
  m.W = settings.eye_size.width;
  m.H = settings.eye_size.height;
  m.stored = sr::stored_eye_size(settings.layout, settings.eye_size);
  m.packed_sz = sr::packed_size(settings.layout, settings.eye_size);
  // A small constant background disparity (2 px at 640 wide), kept even so
  // chroma corresponds exactly too.
  m.bg_disparity = 2 * static_cast<int>(std::lround(m.W / 640.0));
  m.cuts = cut_frames(settings.frames, settings.cuts);

  for (int i = 0; i <= 256; ++i) m.smooth[i] = (i * i * (768 - 2 * i) + 32768) >> 16;  // smoothstep, 8.8
  // Largest noise cell: a power of two near H/3..H/2, so the background has
  // structure at the scale of the objects; the period (>= 2W) is a multiple.
  const int cell0 = std::max(2, largest_power_of_two_at_most(std::max(2, m.H / 2)));
  m.cell0_shift = 0;
  while ((1 << m.cell0_shift) < cell0) ++m.cell0_shift;
  m.period = (2 * m.W + cell0 - 1) / cell0 * cell0;
  m.tex_w = m.period + m.W + m.bg_disparity + 1;
  const std::size_t tex = static_cast<std::size_t>(m.tex_w) * m.H;
  m.tex_y.assign(tex, 0), m.tex_u.assign(tex, 0), m.tex_v.assign(tex, 0);
  m.acc_a.assign(m.period, 0), m.acc_b.assign(m.period, 0), m.acc_c.assign(m.period, 0);
  m.lat0.assign(m.period / 2 + 2, 0), m.lat1.assign(m.period / 2 + 2, 0);

  // Sprites: objects are at most 0.25 H * 1.6 wide and 0.25 H * 1.2 tall.
  m.sprite_stride = static_cast<int>(0.42 * m.H) + 4;
  m.sprite_rows = static_cast<int>(0.32 * m.H) + 4;
  const std::size_t spr = static_cast<std::size_t>(m.sprite_stride) * m.sprite_rows;
  m.scratch_mask.assign(spr, 0);
  for (int j = 0; j < settings.objects; ++j)
    m.spr_y[j].assign(spr, 0), m.spr_u[j].assign(spr, 0), m.spr_v[j].assign(spr, 0), m.spr_m[j].assign(spr, 0);

  const int scene_count = settings.cuts + 1;
  m.scenes.assign(scene_count, SceneDesc{});
  for (int s = 0; s < scene_count; ++s) {
    m.scenes[s].first_frame = s == 0 ? 0 : m.cuts[s - 1];
    m.scenes[s].end_frame = s == settings.cuts ? settings.frames : m.cuts[s];
    m.describe_scene(s);
    for (int j = 0; j < m.scenes[s].count; ++j) {
      const ObjectDesc& o = m.scenes[s].objects[j];
      m.objects.push_back(TruthObject{o.id, s, o.disparity, shape_name(o.shape), motion_name(o.motion),
                                      Size{o.tight.width, o.tight.height}});
    }
  }

  const std::size_t plane = static_cast<std::size_t>(m.W) * m.H;
  for (int e = 0; e < 2; ++e) {
    m.work_u[e].assign(plane, 128), m.work_v[e].assign(plane, 128), m.labels[e].assign(plane, 0);
    m.eye[e].allocate(m.W, m.H);
    if (is_half(settings.layout)) m.stored_eye[e].allocate(m.stored.width, m.stored.height);
  }
  m.packed.allocate(m.packed_sz.width, m.packed_sz.height);

  // Sine table by rotation (IEEE + and * only): 2 pi * 11 / 1200 per sample.
  const double c = 0.9983418166140283, s = 0.05756402695956727;
  double re = 1.0, im = 0.0;
  for (int n = 0; n < 1200; ++n) {
    m.sine[n] = static_cast<float>(0.2 * im);
    const double r2 = re * c - im * s;
    im = re * s + im * c;
    re = r2;
  }
  for (int64_t t = 0; t < settings.frames; ++t)
    m.audio_capacity = std::max<int>(
        m.audio_capacity,
        static_cast<int>(audio_sample_start(t + 1, settings.frame_rate) - audio_sample_start(t, settings.frame_rate)));
  return Status::ok();
}

const SampleSettings& SampleGenerator::settings() const { return impl_->settings; }
Size SampleGenerator::packed_size() const { return impl_->packed_sz; }
Size SampleGenerator::stored_eye_size() const { return impl_->stored; }
int SampleGenerator::background_disparity() const { return impl_->bg_disparity; }
const std::vector<int>& SampleGenerator::cuts() const { return impl_->cuts; }
int SampleGenerator::scene_count() const { return static_cast<int>(impl_->scenes.size()); }
int SampleGenerator::scene_of(int frame) const {
  return static_cast<int>(std::upper_bound(impl_->cuts.begin(), impl_->cuts.end(), frame) - impl_->cuts.begin());
}
const std::vector<TruthObject>& SampleGenerator::objects() const { return impl_->objects; }
double SampleGenerator::camera_x(int frame) const {
  return static_cast<double>(std::llround(impl_->settings.pan_px_per_frame * frame * 256.0)) / 256.0;
}
int SampleGenerator::rendered_frame() const { return impl_->rendered; }
const Image420& SampleGenerator::eye(int e) const { return impl_->eye[e]; }
const Image420& SampleGenerator::stored_eye(int e) const {
  return is_half(impl_->settings.layout) ? impl_->stored_eye[e] : impl_->eye[e];
}
const Image420& SampleGenerator::packed() const { return impl_->packed; }

Status SampleGenerator::render(int frame) {
  Impl& m = *impl_;
  if (m.scenes.empty()) return invalid_argument("sample generator: render() before open()");
  if (frame < 0 || frame >= m.settings.frames) return invalid_argument("sample generator: frame out of range");
  const int s = scene_of(frame);
  const SceneDesc& sc = m.scenes[s];
  if (m.built_scene != s) {
    m.build_background(sc);
    for (int j = 0; j < sc.count; ++j) m.build_sprite(sc.objects[j], j);
    m.built_scene = s;
  }
  const int t = frame - sc.first_frame;
  for (int j = 0; j < sc.count; ++j) {
    const ObjectDesc& o = sc.objects[j];
    m.placed_x[0][j] = bounce(o.x_lo, o.x_hi, o.x0_q, o.vx_q, t);
    m.placed_x[1][j] = m.placed_x[0][j] - o.disparity;  // the right eye sees a near object further left
    m.placed_y[j] = bounce(o.y_lo, o.y_hi, o.y0_q, o.vy_q, t);
  }
  for (int e = 0; e < 2; ++e) m.render_eye(sc, e, frame);
  if (m.settings.layout == StereoLayout::kSbsHalf)
    for (int e = 0; e < 2; ++e) squeeze_horizontal(m.eye[e], m.stored_eye[e]);
  if (m.settings.layout == StereoLayout::kTabHalf)
    for (int e = 0; e < 2; ++e) squeeze_vertical(m.eye[e], m.stored_eye[e]);
  pack_eyes(stored_eye(0), stored_eye(1), m.settings.layout, m.packed);
  m.rendered = frame;
  m.rendered_scene = s;
  return Status::ok();
}

int SampleGenerator::object_at(int e, int x, int y) const {
  const Impl& m = *impl_;
  if (m.rendered < 0 || x < 0 || y < 0 || x >= m.W || y >= m.H) return 0;
  const int label = m.labels[e][static_cast<std::size_t>(y) * m.W + x];
  return label == 0 ? 0 : m.scenes[m.rendered_scene].objects[label - 1].id;
}

void SampleGenerator::frame_truth(FrameTruth* out) const {
  const Impl& m = *impl_;
  out->frame = m.rendered;
  out->scene = m.rendered_scene;
  out->camera_x = camera_x(m.rendered);
  if (m.rendered < 0) {
    out->eyes[0].objects.clear(), out->eyes[1].objects.clear();
    return;
  }
  const SceneDesc& sc = m.scenes[m.rendered_scene];
  for (int e = 0; e < 2; ++e) {
    std::vector<EyeObject>& list = out->eyes[e].objects;
    list.resize(sc.count);
    int64_t sum_x[kMaxObjects] = {}, sum_y[kMaxObjects] = {};  // sums of 2x+1, 2y+1: exact integers
    int x0[kMaxObjects], y0[kMaxObjects], x1[kMaxObjects], y1[kMaxObjects];
    for (int j = 0; j < sc.count; ++j) {
      list[j].runs.clear();
      list[j].area = 0;
      x0[j] = y0[j] = INT32_MAX, x1[j] = y1[j] = -1;
    }
    for (int y = 0; y < m.H; ++y) {
      const uint8_t* row = m.labels[e].data() + static_cast<std::size_t>(y) * m.W;
      for (int x = 0; x < m.W;) {
        const int label = row[x];
        int end = x + 1;
        while (end < m.W && row[end] == label) ++end;
        if (label != 0) {
          const int j = label - 1;
          const int len = end - x;
          list[j].runs.push_back(MaskRun{y, x, len});
          list[j].area += len;
          sum_x[j] += static_cast<int64_t>(len) * (2 * x + len);  // sum over the run of (2x' + 1)
          sum_y[j] += static_cast<int64_t>(len) * (2 * y + 1);
          x0[j] = std::min(x0[j], x), x1[j] = std::max(x1[j], end - 1);
          y0[j] = std::min(y0[j], y), y1[j] = std::max(y1[j], y);
        }
        x = end;
      }
    }
    for (int j = 0; j < sc.count; ++j) {
      const ObjectDesc& o = sc.objects[j];
      EyeObject& r = list[j];
      r.id = o.id;
      r.disparity = o.disparity;
      r.shape_bbox = Box{m.placed_x[e][j] + o.tight.x, m.placed_y[j] + o.tight.y, o.tight.width, o.tight.height};
      if (r.area > 0) {
        r.center_x = static_cast<double>(sum_x[j]) / (2.0 * static_cast<double>(r.area));
        r.center_y = static_cast<double>(sum_y[j]) / (2.0 * static_cast<double>(r.area));
        r.bbox = Box{x0[j], y0[j], x1[j] - x0[j] + 1, y1[j] - y0[j] + 1};
      } else {
        r.center_x = r.center_y = 0;
        r.bbox = Box{};
      }
    }
    // Only visible objects are listed (ids increase with the slot).
    list.erase(std::remove_if(list.begin(), list.end(), [](const EyeObject& o) { return o.area == 0; }), list.end());
  }
}

TruthFile SampleGenerator::truth_header() const {
  const Impl& m = *impl_;
  TruthFile t;
  t.eye_size = m.settings.eye_size;
  t.layout = m.settings.layout;
  t.fps = m.settings.frame_rate;
  t.frames = m.settings.frames;
  t.seed = m.settings.seed;
  t.pan_px_per_frame = m.settings.pan_px_per_frame;
  t.background_disparity = m.bg_disparity;
  t.cuts = m.cuts;
  t.objects = m.objects;
  return t;
}

int SampleGenerator::audio_samples(int frame, float* out) const {
  const Impl& m = *impl_;
  const int64_t start = audio_sample_start(frame, m.settings.frame_rate);
  const int64_t end = audio_sample_start(frame + 1, m.settings.frame_rate);
  for (int64_t n = start; n < end; ++n) {
    const float v = m.sine[n % 1200];
    out[2 * (n - start)] = v;
    out[2 * (n - start) + 1] = v;
  }
  return static_cast<int>(end - start);
}

int SampleGenerator::audio_frame_capacity() const { return impl_->audio_capacity; }

}  // namespace sr::sample
