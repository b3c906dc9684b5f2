#pragma once
// Where the retargeted frames go, behind one interface so the pipeline's
// loop is the same for every output: a file or pipe (io/video_writer.h), an
// SDL window (io/display_output.h) or a V4L2 output device
// (io/v4l2_output.h). Each sink is sized at open; write_video never
// allocates in our code.
#include <cstddef>
#include <cstdint>
#include <memory>

#include "io/media_types.h"
#include "platform/image.h"
#include "runtime/options.h"
#include "platform/status.h"

struct AVPacket;
struct AVCodecParameters;

namespace sr {

struct SinkSettings {
  Size frame_size;                 // stored size of the packed frames
  Size frame_display;              // their display size (half packings differ)
  StereoLayout layout = StereoLayout::kMono;
  Size original_size, original_display;  // the source eye the display may toggle to
  Rational frame_rate{25, 1};
  Rational time_base{1, 25};       // of the pts given to write_video
  const AVCodecParameters* audio = nullptr;
  Rational audio_time_base{1, 48000};
  int encode_threads = 1;
};

class OutputSink {
 public:
  virtual ~OutputSink() = default;
  // `original` is the source eye of the same instant (display toggle), or nullptr.
  virtual Status write_video(const Image420& frame, const Image420* original, int64_t pts) = 0;
  virtual Status write_audio_packet(AVPacket* packet) = 0;
  // Finalises (a file: flush, trailer, rename into place).
  virtual Status close() = 0;
  // Gives up: a file's partial output is removed.
  virtual void abort() = 0;
  // The user closed the window or pressed q.
  virtual bool quit_requested() const { return false; }
  // The window changed shape: its new drawable size, once.
  virtual bool take_resize(Size* /*drawable*/) { return false; }
  // The frames change size from the next write_video (after a resize).
  virtual Status set_frame_size(Size /*stored*/, Size /*display*/) {
    return internal_error("this output cannot change its frame size");
  }
  // How far ahead of the video written the audio is sent (seconds).
  virtual double audio_lead_seconds() const { return 0; }
  // The drawable size now (display only; 0x0 elsewhere).
  virtual Size drawable_size() const { return {}; }
  // A file keeps what was written when closed after an error or a signal;
  // what it is called then, for the message.
  virtual const char* kind() const = 0;
};

// Opens the sink the command line asks for.
Status open_output_sink(const CommandLine& cl, const SinkSettings& settings, std::unique_ptr<OutputSink>* out);

}  // namespace sr
