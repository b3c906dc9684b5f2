#pragma once
// Synthetic stereo clips with exact ground truth (docs/TRUTH.md).
//
// A scene is a far, textured, periodic background that a camera pans across
// (sub-pixel pan: linear interpolation) plus K textured foreground objects at
// integer disparities, moving on integer positions, drawn far to near with
// hard edges. Because objects are pasted at integer positions without
// blending, a left-eye object pixel at (x, y) equals the right-eye pixel at
// (x - d, y) exactly, and the visible masks in the truth are exact. Scene
// cuts switch to a new background and new objects (new ids).
//
// Each eye is rendered at its full display size in 4:4:4, subsampled to
// 4:2:0 (2x2 mean), squeezed by 2 for half layouts ([1 3 3 1]/8, i.e. a
// [1 2 1]/4 prefilter then a 2-tap box) and packed with pack_eyes.
//
// Determinism: only integer arithmetic and IEEE +-*/ and sqrt (no libm
// transcendental, no std::*_distribution), seeded std::mt19937 per scene;
// the same settings give the same bytes.
// Memory: open() allocates everything; render() never allocates.
// Thread safety: one thread at a time per generator.
#include <cstdint>
#include <memory>
#include <optional>
#include <string_view>
#include <vector>

#include "io/media_types.h"
#include "platform/stereo_layout.h"
#include "platform/image.h"
#include "platform/status.h"
#include "tools/sample/truth.h"

namespace sr::sample {

inline constexpr int kMaxObjects = 16;
inline constexpr int kMinEyeSize = 32;
inline constexpr int kMaxEyeSize = 8192;
inline constexpr int kMaxFrames = 1000000;
inline constexpr double kMaxPan = 1000.0;

struct SampleSettings {
  Size eye_size{640, 360};  // display pixels per eye (even, >= 32)
  int frames = 90;
  Rational frame_rate{30, 1};
  StereoLayout layout = StereoLayout::kSbs;  // not mono
  int objects = 3;               // per scene, 0..kMaxObjects
  double pan_px_per_frame = 0;   // camera pan, display pixels per frame; > 0 pans right
  int cuts = 0;                  // scene cuts, 0..frames-1
  uint32_t seed = 1;
};

// kInvalidArgument with a one-line message naming the option when a setting
// is out of range.
Status validate(const SampleSettings& settings);

// First frames of scenes 1..cuts: floor((i + 1) * frames / (cuts + 1)),
// strictly increasing in [1, frames - 1] when cuts < frames.
std::vector<int> cut_frames(int frames, int cuts);

// "30", "29.97" (-> 30000/1001), "23.976" (-> 24000/1001), "12.5" (-> 25/2),
// "30000/1001". Decimals within 0.005 of n * 1000/1001 become n*1000/1001.
// Fails unless 1 <= rate <= 1000.
Status parse_frame_rate(std::string_view text, Rational* out);

// Audio of the clip (--audio): a 440 Hz sine at 0.2 amplitude, the same on
// both channels, at kAudioRate. Samples of frame t are
// [audio_sample_start(t), audio_sample_start(t + 1)), so the total matches
// the video duration exactly (to the sample, rounding down).
inline constexpr int kAudioRate = 48000;
int64_t audio_sample_start(int64_t frame, Rational frame_rate);

class SampleGenerator {
 public:
  SampleGenerator();
  ~SampleGenerator();
  SampleGenerator(const SampleGenerator&) = delete;
  SampleGenerator& operator=(const SampleGenerator&) = delete;

  // Validates the settings, builds every scene's description and allocates
  // all buffers.
  Status open(const SampleSettings& settings);
  const SampleSettings& settings() const;

  Size packed_size() const;
  Size stored_eye_size() const;
  int background_disparity() const;  // display pixels, even
  const std::vector<int>& cuts() const;
  int scene_count() const;
  int scene_of(int frame) const;
  const std::vector<TruthObject>& objects() const;  // all scenes, by id
  // Camera position at `frame`, display pixels: a multiple of 1/256 (the
  // interpolation precision), round(pan * frame * 256) / 256.
  double camera_x(int frame) const;

  // Renders frame `frame` (any order; a new scene rebuilds its textures in
  // place, so in-order rendering is cheapest). No heap allocation.
  Status render(int frame);
  int rendered_frame() const;  // -1 before the first render

  // Results of the last render(), valid until the next render().
  const Image420& eye(int eye) const;         // display size, 0 = left
  const Image420& stored_eye(int eye) const;  // stored size (the same as eye() for full layouts)
  const Image420& packed() const;             // packed_size(), what the file gets
  // Visible object per display pixel of `eye`: 0 for background, else the id.
  int object_at(int eye, int x, int y) const;
  // Truth of the last rendered frame; reuses `out`'s storage.
  void frame_truth(FrameTruth* out) const;
  // The clip-level part of the truth (everything but per_frame).
  TruthFile truth_header() const;

  // Audio samples of `frame`, interleaved stereo, written to `out` (room for
  // 2 * audio_frame_capacity() floats); returns the sample count per channel.
  int audio_samples(int frame, float* out) const;
  int audio_frame_capacity() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sr::sample
