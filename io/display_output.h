#pragma once
// `-o display`: an SDL2 window that shows the frames at the source frame rate,
// letterboxed at their display aspect, with the input's audio played and the
// video kept on the audio clock (docs/DISPLAY.md).
//
// Thread safety: one thread at a time, and it must be the thread that called
// open() (SDL's window and renderer belong to that thread on every platform).
// The audio device's callback runs on SDL's audio thread; it only touches the
// fixed ring inside the Impl, under a mutex.
//
// Memory: every buffer (textures, the frame queue, the audio ring, the
// resample scratch) is sized in open() (set_frame_size() rebuilds the texture
// and the queue, after a resize only). show() and write_audio_packet() do not allocate in our code;
// what SDL and libav do inside is listed in docs/DISPLAY.md.
//
// Time: pts are in DisplaySettings::time_base, audio packets in
// audio_time_base. No call waits unboundedly: a due time more than
// kMaxWaitSeconds away is clamped, and a paused player keeps answering its
// events (quit included) with timed waits.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "io/media_types.h"
#include "platform/stereo_layout.h"
#include "platform/image.h"
#include "platform/status.h"

struct AVCodecParameters;
struct AVPacket;

namespace sr {

struct DisplaySettings {
  Size frame_size;       // stored size of the frames given to show()
  Size frame_display;    // their display size (differs for half-packed frames): the window shows this aspect
  // The source picture for the "original" toggle (key o); 0x0: no toggle.
  Size original_size, original_display;
  Rational frame_rate{25, 1};
  Rational time_base{1, 25};  // of the pts given to show()
  bool fullscreen = false;
  std::string title = "stereoretarget";
  // The input's audio stream (nullptr: none); its packets come to
  // write_audio_packet(). Only read during open().
  const AVCodecParameters* audio = nullptr;
  Rational audio_time_base{1, 48000};
  bool pace = true;  // false: show each frame at once (tests, benchmarks)
  // Seconds of decoded audio the ring holds; audio that arrives before the
  // first frame is shown (the retargeter's latency) waits there.
  double audio_buffer_seconds = 4.0;
  // Frames show() may hold before presenting them (copied into buffers
  // sized at open). -1: automatic, 0 without audio (show() presents
  // synchronously), about 0.2 s of frames (3 to 16) with audio, so that
  // audio is decoded ahead of its video. Always 0 without pace.
  int queue_frames = -1;
  // Where the one-line warnings go ("no audio device ..."); empty: standard
  // error as `stereoretarget: warning: <message>`.
  std::function<void(const std::string&)> warn;
};

struct DisplayStats {
  int64_t frames_shown = 0;
  // Frames whose due time had already passed by more than half a frame
  // period when their wait began; they are shown at once.
  int64_t late_frames = 0;
  // Times the device ran dry mid-stream: the ring was empty after audio had
  // played, and more audio came later (the end of the stream is not one).
  int64_t audio_underruns = 0;
  // Decoded audio samples dropped: arrived later than the clock had passed
  // them, or the ring was full before playback started.
  int64_t audio_dropped_samples = 0;
  int64_t audio_decode_errors = 0;  // packets or frames the decoder rejected (skipped)
  // Presentation lateness (clock after SDL_RenderPresent minus the frame's
  // due time, seconds; negative values count as 0), over paced frames.
  double lateness_sum_s = 0, lateness_max_s = 0;
  int64_t paced_frames = 0;
  // Wall seconds from the first presented frame to the last.
  double present_span_s = 0;
  bool audio_clock = false;  // the audio device paces the video
};

class DisplayOutput {
 public:
  static constexpr double kMaxWaitSeconds = 2.0;

  DisplayOutput();
  ~DisplayOutput();
  DisplayOutput(const DisplayOutput&) = delete;
  DisplayOutput& operator=(const DisplayOutput&) = delete;

  // Initialises SDL (video, audio, events), opens a resizable window (the
  // frame's display size, shrunk to fit the screen; the whole screen with
  // `fullscreen`), a renderer (accelerated when there is one, else software)
  // and an IYUV streaming texture per picture. With `audio`: a libavcodec
  // decoder, libswresample to the device's format and an SDL audio device fed
  // from a fixed ring by its callback. No audio device (SDL_AUDIODRIVER unset
  // on a headless machine): warns once and paces by the monotonic clock.
  // Errors: no display (DISPLAY unset, no X server), bad sizes, no decoder.
  Status open(const DisplaySettings& settings);

  // Window pixels now (the screen's when fullscreen).
  Size drawable_size() const;
  // SDL's name of the renderer in use ("opengl", "software", ...); "" when closed.
  std::string renderer_name() const;

  // Waits until `pts` is due (the audio clock when audio plays, else the
  // monotonic clock started at the first frame), then presents `frame`
  // (frame_size) letterboxed at frame_display's aspect inside the window, or
  // `original` (original_size; may be nullptr) when the user toggled to it.
  // Handles events while waiting: space pauses (audio too; the call returns
  // only when resumed or quit), q / Escape / closing the window quits, o
  // toggles original and retargeted. After a quit it returns ok at once
  // without presenting: check quit_requested(). Late frames are shown at once
  // and counted.
  // With a frame queue (queue_frames, automatic with audio) the frame is
  // copied in and show() returns; it blocks (as above) only while the queue
  // is full, presenting the oldest frame when due. The clock starts when the
  // queue first fills (or at close()), so the audio has its lead from the
  // first frame. The caller may reuse `frame` and `original` on return.
  Status show(const Image420& frame, const Image420* original, int64_t pts);

  // Decodes one packet of the audio stream (pts in audio_time_base),
  // resamples it to the device's format and queues it in the ring. `packet`
  // stays the caller's (libavcodec references or copies its data). When the
  // ring is full, waits (timed, handling events) for the device to play some
  // of it. Without an audio device it does nothing. A packet the decoder
  // rejects is skipped and counted (audio_decode_errors), not an error.
  Status write_audio_packet(AVPacket* packet);

  bool quit_requested() const;
  // True once after each window resize, with the new drawable size.
  bool take_resize(Size* drawable);
  // The frames change size (the caller retargets to the window's new aspect):
  // rebuilds the texture. Allocates; call it after take_resize() only.
  Status set_frame_size(Size stored, Size display);

  // Presents the queued frames at their times, lets the queued audio play
  // out (bounded by the ring's length; a quit cuts both short), then closes
  // the device, the window and SDL. Idempotent.
  Status close();
  const DisplayStats& stats() const;
  // Bytes of the buffers open() sized (frame queue, audio ring), for the
  // caller's memory accounting.
  std::size_t memory_bytes() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sr
