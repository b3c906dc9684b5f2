#pragma once
// Demux + decode with libav. Any input libav opens ("-" is standard input),
// including still images through the image2 demuxer. Every decoded frame is
// converted once to the internal 8-bit YUV 4:2:0, whatever its pixel format.
//
// Thread safety: one thread at a time. Ownership: the reader owns its libav
// contexts; audio packets handed out by next_audio_packet() belong to the
// caller's AVPacket.
#include <memory>
#include <string>

#include "io/media_types.h"
#include "platform/stereo_layout.h"
#include "platform/image.h"
#include "platform/status.h"

struct AVPacket;
struct AVFrame;
struct AVCodecParameters;

namespace sr {

class VideoReader {
 public:
  VideoReader();
  ~VideoReader();
  VideoReader(const VideoReader&) = delete;
  VideoReader& operator=(const VideoReader&) = delete;

  // Whether open() runs libavformat's stream probe (avformat_find_stream_info,
  // which decodes the first frames). kWhenNeeded skips it for a Matroska or
  // MP4/MOV file with one video stream whose header describes it (the size,
  // the codec's configuration, a constant frame rate), and either no audio
  // or one audio stream of a common codec in a seekable file, whose
  // parameters then come from decoding its first frame alone; the info(),
  // the frames and the audio packets are the same either way.
  enum class StreamProbe { kWhenNeeded, kAlways };

  // Opens `path` and its best video stream; `decode_threads` >= 1.
  // Errors: file missing or unreadable (kIoError), not a media file, no video
  // stream, no decoder (kInvalidArgument / kUnsupported), each with a message
  // that names the path.
  Status open(const std::string& path, int decode_threads = 1, StreamProbe probe = StreamProbe::kWhenNeeded);
  const VideoStreamInfo& info() const;
  // Whether open() ran the stream probe.
  bool probed_streams() const;

  // Decodes the next frame into `out`, which must be allocated at
  // info().size; `pts` is in info().time_base (frames without a timestamp get
  // one extrapolated from the frame rate). Returns kEof after the last frame,
  // or an error (a truncated or corrupt stream that decodes nothing more).
  // Audio packets met while demuxing are kept in a fixed ring (see below).
  Status read_video(Image420& out, int64_t* pts);
  // The same without the copy when the frame is already yuv420p at
  // info().size (what a decoder of such a stream gives): the decoded frame's
  // reference moves into `keep` (unreferenced first) and `view` wraps its
  // planes, valid until `keep` is unreferenced. Any other frame is
  // converted into `out` as read_video does, and `view` wraps `out`. `out`
  // may be empty then: it is allocated when a frame first needs converting.
  Status read_video(Image420& out, int64_t* pts, AVFrame* keep, Image420* view);

  // Frame size changes. By default a frame of another size than the first is
  // fitted into info().size (refitted_frames). With report_size_changes(true)
  // read_video() returns kReconfigure instead and holds that frame: the
  // caller reopens what depends on the size, then calls accept_new_size()
  // (info().size becomes pending_size(), the held frame comes next at it) or,
  // if its reopen failed, fit_new_size() (the held frame and every later one
  // are fitted into info().size, as by default).
  void report_size_changes(bool on);
  Size pending_size() const;
  void accept_new_size();
  void fit_new_size();
  // Stereo layout changes mid-stream (stereo3d side data on a frame that
  // says another layout than `current`, e.g. a broadcast that switches from
  // side-by-side to top-bottom): with report_layout_changes(current),
  // read_video() returns kReconfigure and holds that frame, as for a size
  // change (both may change at once). The caller reopens, then calls
  // accept_new_layout() (pending_layout() is in force from the held frame
  // on) or, if its reopen failed, keep_layout() (no more layout reports).
  void report_layout_changes(StereoLayout current);
  StereoLayout pending_layout() const;
  void accept_new_layout();
  void keep_layout();

  // Audio stream copy: the codec parameters and time base of the first audio
  // stream (nullptr if none), and its packets in demux order.
  const AVCodecParameters* audio_parameters() const;
  Rational audio_time_base() const;
  // Moves the oldest queued audio packet into `dst`; kAgain when none is
  // queued. The ring holds up to 512 packets; when it is full the oldest is
  // dropped and counted in dropped_audio_packets().
  Status next_audio_packet(AVPacket* dst);
  // Reads and queues the remaining audio after the video has ended.
  // Returns ok when all of it is queued (the input is at its end), kAgain
  // when the ring filled first: move the packets out and call it again.
  // It never drops a packet.
  Status drain_audio();
  int64_t dropped_audio_packets() const;
  // Times the audio timestamps repeated or stepped back and were shifted to
  // follow on from the last packet (the shift stays for the rest).
  int64_t restamped_audio() const;
  // Packets or frames the decoder rejected and read_video() skipped.
  int64_t decode_errors() const;
  // Frames the decoder has handed out so far.
  int64_t frames_decoded() const;
  // Frames whose size differed from the first frame's: fitted into that size
  // with their shape kept (black bars), since every pool was sized for it.
  int64_t refitted_frames() const;

  // A consumer that will hold up to `count` decoded frames at once (a
  // lending decode stage): makes that many of the decoder's pictures now, in
  // the background (DecoderPicturePool::reserve), instead of one by one as
  // the decoder first needs them. Changes no bits.
  void reserve_pictures(int count);
  // The decoder's pictures made so far, ahead or on demand; the reserves
  // started and the last one's count (for tests).
  int decoder_pictures_created() const;
  int decoder_reserves_started() const;
  int decoder_last_reserve_count() const;

  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace sr
