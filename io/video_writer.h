#pragma once
// Encode + mux with libav. The container comes from the extension (.mkv,
// .mp4, .mov, .nut, .y4m, .png); "-" writes yuv4mpeg to standard output.
// Video: libx264 when present (crf settable), else another encoder libav has
// (ffv1 / mpeg4 / rawvideo for y4m, png for .png). The file is written under
// "<path>.partial" and renamed to `path` only by a successful close(), so a
// failed or interrupted run never leaves a file that looks complete.
#include <memory>
#include <string>

#include "io/media_types.h"
#include "platform/image.h"
#include "platform/status.h"

struct AVPacket;
struct AVCodecParameters;

namespace sr {

struct WriterSettings {
  std::string path;               // file, or "-" for y4m on stdout
  Size size;                      // packed output frame size
  Rational frame_rate{25, 1};
  Rational time_base{1, 25};      // of the pts given to write_video()
  StereoLayout layout = StereoLayout::kMono;  // written as stereo3d side data + tag
  int crf = 18;                   // libx264 quality
  const char* x264_preset = "veryfast";
  int encode_threads = 1;
  // Stream copy of an input audio stream (nullptr: none).
  const AVCodecParameters* audio_copy = nullptr;
  Rational audio_copy_time_base{1, 48000};
  // Encoded audio from samples (the sample generator's tone): 0 = none.
  int audio_encode_sample_rate = 0;
  int audio_encode_channels = 2;
};

class VideoWriter {
 public:
  VideoWriter();
  ~VideoWriter();  // an unclosed writer aborts: the partial file is removed
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  // Errors: unknown extension, unwritable path (kIoError), bad size.
  Status open(const WriterSettings& settings);
  // `frame` has settings.size; `pts` in settings.time_base, increasing.
  Status write_video(const Image420& frame, int64_t pts);
  // Copies one packet of the input audio stream; pts in audio_copy_time_base.
  Status write_audio_packet(AVPacket* packet);
  // Encodes interleaved float samples in [-1, 1] (audio_encode_* settings).
  Status write_audio_samples(const float* interleaved, int sample_count);
  // Flushes the encoders, writes the trailer, renames into place.
  Status close();
  // Stops without renaming and removes the partial file.
  void abort();
  // The name being written now ("<path>.partial"; "-" for stdout).
  const std::string& temporary_path() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sr
