#include "io/video_reader.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <string_view>

#include "io/av_util.h"
#include "io/decoder_picture_pool.h"
#include "io/layout_signal.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/imgutils.h>
#include <libavutil/time.h>
#include <libswscale/swscale.h>
}

namespace sr {

namespace {

constexpr int kAudioRing = 512;
// Bounds on retries so that no loop can spin forever on a stubborn input.
constexpr int kMaxAgainRetries = 1000;
constexpr int kMaxFlushErrors = 64;

bool is_image_demuxer(const char* name) {
  const std::string_view n = name ? name : "";
  return n.find("image2") != std::string_view::npos || n.find("_pipe") != std::string_view::npos;
}

// Whether the container's header already says what avformat_find_stream_info
// would find for the video, so that the probe can be skipped (as mpv does
// for these two formats). The probe decodes the first frames on one
// thread, in a decoder of its own, before anything else can start (0.15 s
// at 1080p sbs, with the other core idle), and the decoder decodes them
// again. Matroska and MP4/MOV headers give the size, the codec's
// configuration (extradata), the frame rate and the duration; what they
// lack is the pixel format, which the codec's parser reads from the first
// packet (first_video_packet). Anything less (a variable or unknown frame
// rate, no extradata) is probed, as is a file with another video stream
// (below), and every other format. Audio: probe_audio_alone.
bool header_describes_streams(const AVFormatContext* fc, int video_index) {
  const std::string_view name = fc->iformat->name;
  if (name != "matroska,webm" && name != "mov,mp4,m4a,3gp,3g2,mj2") return false;
  if (fc->ctx_flags & AVFMTCTX_NOHEADER) return false;
  const AVStream* v = fc->streams[video_index];
  const AVCodecParameters* vp = v->codecpar;
  // A constant rate the header states: av_guess_frame_rate then returns it
  // with or without the probe.
  const bool constant_rate = v->avg_frame_rate.num > 0 && v->avg_frame_rate.den > 0 &&
                             av_cmp_q(v->avg_frame_rate, v->r_frame_rate) == 0;
  if (vp->width <= 0 || vp->height <= 0 || vp->extradata_size <= 0 || !constant_rate) return false;
  // One video stream (a cover picture counts): av_find_best_stream ranks
  // several by the frames the probe decoded, so without it the choice
  // could differ.
  for (unsigned i = 0; i < fc->nb_streams; ++i)
    if (fc->streams[i]->codecpar->codec_type == AVMEDIA_TYPE_VIDEO && static_cast<int>(i) != video_index) return false;
  return true;
}

// The audio stream's parameters as the probe would set them, without
// decoding any video: the probe's decoder (one thread) decodes the stream's
// first audio frame (a codec whose decoder can tell its channels only from
// the stream, AV_CODEC_CAP_CHANNEL_CONF) and gives its frame size, sample
// format, profile, channel layout and bit rate to the stream. The frame size
// is what libavformat gives each packet its duration from; without it a
// stream copy of AAC from Matroska lost its last packet in MP4 and had its
// track one frame short in Matroska. The packets come from a second
// demuxer of the same file with every other stream discarded, so the
// first one's packets are all still to be read. Only for a seekable file
// with no stream but its video and this audio, and for audio codecs whose
// copies were checked byte for byte against the probe's; false otherwise
// (the caller probes).
bool probe_audio_alone(const std::string& url, AVFormatContext* fc, int audio_index) {
  if (fc->nb_streams != 2 || !fc->pb || !(fc->pb->seekable & AVIO_SEEKABLE_NORMAL)) return false;
  AVCodecParameters* par = fc->streams[audio_index]->codecpar;
  switch (par->codec_id) {
    // (Not AC-3 or E-AC-3: with the same parameters and packets, their
    // copies into MOV lost the 'chan' box and into NUT got another frame
    // code table, for a reason not found.)
    case AV_CODEC_ID_AAC:
    case AV_CODEC_ID_OPUS:
    case AV_CODEC_ID_MP3:
    case AV_CODEC_ID_FLAC:
    case AV_CODEC_ID_VORBIS:
    case AV_CODEC_ID_PCM_S16LE:
      break;
    default:
      return false;
  }
  const AVCodec* codec = avcodec_find_decoder(par->codec_id);
  if (!codec) return false;
  AVFormatContext* other = nullptr;
  if (avformat_open_input(&other, url.c_str(), fc->iformat, nullptr) < 0) return false;
  AVCodecContext* dec = avcodec_alloc_context3(codec);
  AVPacket* packet = av_packet_alloc();
  AVFrame* frame = av_frame_alloc();
  bool ok = other->nb_streams == fc->nb_streams && dec && packet && frame &&
            other->streams[audio_index]->codecpar->codec_id == par->codec_id &&
            avcodec_parameters_to_context(dec, other->streams[audio_index]->codecpar) >= 0;
  if (ok) {
    for (unsigned i = 0; i < other->nb_streams; ++i)
      if (static_cast<int>(i) != audio_index) other->streams[i]->discard = AVDISCARD_ALL;
    dec->thread_count = 1;
    dec->pkt_timebase = other->streams[audio_index]->time_base;
    ok = avcodec_open2(dec, codec, nullptr) >= 0;
  }
  // What the probe asks of an audio stream (has_codec_parameters in
  // libavformat/demux.c): a sample format, rate and channels, and for MPEG
  // audio a frame size.
  auto complete = [&] {
    const bool mpeg = dec->codec_id == AV_CODEC_ID_MP1 || dec->codec_id == AV_CODEC_ID_MP2 ||
                      dec->codec_id == AV_CODEC_ID_MP3;
    return dec->sample_fmt != AV_SAMPLE_FMT_NONE && dec->sample_rate > 0 && dec->ch_layout.nb_channels > 0 &&
           (!mpeg || dec->frame_size > 0);
  };
  const bool decode_one = ok && (codec->capabilities & AV_CODEC_CAP_CHANNEL_CONF);
  int frames = 0;
  for (int packets = 0; ok && (!complete() || (decode_one && frames == 0)); ++packets) {
    if (packets > 256 || av_read_frame(other, packet) < 0) {
      ok = false;
      break;
    }
    if (packet->stream_index == audio_index && avcodec_send_packet(dec, packet) >= 0)
      while (avcodec_receive_frame(dec, frame) >= 0) ++frames;
    av_packet_unref(packet);
  }
  if (ok) {
    if (!dec->bits_per_coded_sample) dec->bits_per_coded_sample = av_get_bits_per_sample(dec->codec_id);
    ok = avcodec_parameters_from_context(par, dec) >= 0;
  }
  av_frame_free(&frame);
  av_packet_free(&packet);
  avcodec_free_context(&dec);
  avformat_close_input(&other);
  return ok;
}

}  // namespace

struct VideoReader::Impl {
  std::string path;
  // Before dec: the decoder's pictures come from it, so it outlives dec.
  DecoderPicturePool pictures;
  AVFormatContext* fc = nullptr;
  AVCodecContext* dec = nullptr;
  AVPacket* pkt = nullptr;
  AVFrame* frame = nullptr;
  SwsContext* sws = nullptr;
  int video_index = -1;
  int audio_index = -1;
  VideoStreamInfo info;

  std::array<AVPacket*, kAudioRing> ring{};
  int ring_head = 0, ring_count = 0;
  int64_t dropped_audio = 0;
  // Audio timestamps that repeat or step back (two streams spliced, a clock
  // reset) are shifted to follow on from the last packet: every later packet
  // keeps that shift, so the audio stays contiguous, as the video does.
  int64_t audio_shift = 0;
  int64_t audio_last_dts = AV_NOPTS_VALUE;
  int64_t audio_last_duration = 0;
  int64_t restamped_audio = 0;  // times the shift changed

  int64_t decode_errors = 0;
  int64_t refitted_frames = 0;  // frames of another size than the first, fitted into it
  int64_t frames_decoded = 0;
  std::string first_error;  // first demux/decode error, reported if nothing decoded
  bool probed = false;          // avformat_find_stream_info ran (header_describes_streams)
  bool packet_pending = false;  // pkt holds a video packet not yet sent (refused with EAGAIN, or the first)
  bool input_done = false;      // demuxer reached its end (or failed)
  bool flushing = false;        // null packet sent to the decoder
  bool video_done = false;      // decoder returned EOF
  int64_t last_pts = AV_NOPTS_VALUE;
  bool report_size_changes = false;
  bool frame_held = false;  // `frame` holds a decoded frame of pending_size, not yet handed out
  Size pending_size;
  // Layout changes (report_layout_changes): the layout in force, and the one
  // a held frame's stereo3d side data says.
  bool report_layout_changes = false;
  StereoLayout layout = StereoLayout::kMono, pending_layout = StereoLayout::kMono;

  // A change the caller asked to hear about, between the stream's state and
  // the held frame.
  bool reconfigure_pending() const {
    return (report_size_changes && !(pending_size == info.size)) ||
           (report_layout_changes && pending_layout != layout);
  }
  int64_t frame_duration = 1;   // one frame in time_base

  ~Impl() { release(); }
  Status next_frame();
  void first_video_packet();

  void release() {
    sws_freeContext(sws);
    sws = nullptr;
    av_frame_free(&frame);
    av_packet_free(&pkt);
    for (AVPacket*& p : ring) av_packet_free(&p);
    ring_head = ring_count = 0;
    avcodec_free_context(&dec);
    avformat_close_input(&fc);
  }

  void note_error(const std::string& what) {
    if (first_error.empty()) first_error = what;
  }

  void restamp_audio(AVPacket* p) {
    if (p->dts == AV_NOPTS_VALUE) p->dts = p->pts;
    if (p->dts == AV_NOPTS_VALUE) return;
    int64_t dts = p->dts + audio_shift;
    if (audio_last_dts != AV_NOPTS_VALUE && dts <= audio_last_dts) {
      const int64_t next = audio_last_dts + std::max<int64_t>(1, audio_last_duration);
      audio_shift += next - dts;
      dts = next;
      ++restamped_audio;
    }
    if (p->pts != AV_NOPTS_VALUE) p->pts += audio_shift;
    p->dts = dts;
    audio_last_dts = dts;
    audio_last_duration = p->duration;
  }

  void queue_audio(AVPacket* p) {
    restamp_audio(p);
    if (ring_count == kAudioRing) {
      av_packet_unref(ring[ring_head]);
      ring_head = (ring_head + 1) % kAudioRing;
      --ring_count;
      ++dropped_audio;
    }
    av_packet_move_ref(ring[(ring_head + ring_count) % kAudioRing], p);
    ++ring_count;
  }

  // Reads one packet into pkt. Returns 0 with a packet, AVERROR_EOF at the end.
  // Any read error other than EAGAIN ends the input, as ffmpeg does: a
  // truncated or corrupt tail must not make us loop.
  int demux() {
    if (input_done) return AVERROR_EOF;
    for (int tries = 0;; ++tries) {
      const int ret = av_read_frame(fc, pkt);
      if (ret >= 0) return 0;
      if (ret == AVERROR(EAGAIN) && tries < kMaxAgainRetries) {
        av_usleep(1000);
        continue;
      }
      if (ret != AVERROR_EOF) note_error(av::error_string(ret));
      input_done = true;
      return AVERROR_EOF;
    }
  }

  Status convert(Image420& out) {
    const AVFrame* f = frame;
    const auto fmt = static_cast<AVPixelFormat>(f->format);
    const bool same_size = f->width == info.size.width && f->height == info.size.height;
    if (same_size && (fmt == AV_PIX_FMT_YUV420P || fmt == AV_PIX_FMT_YUVJ420P)) {
      // Already our layout: copy, bit exact.
      for (int p = 0; p < Image420::kPlanes; ++p) {
        const int w = out.plane_width(p), h = out.plane_height(p);
        for (int r = 0; r < h; ++r)
          std::memcpy(out.row(p, r), f->data[p] + static_cast<std::ptrdiff_t>(r) * f->linesize[p], w);
      }
      return Status::ok();
    }
    // Every pool downstream was sized for the stream's first frame size. A
    // frame of another size is fitted into that size, its shape kept, with
    // black bars (counted in refitted_frames), so memory stays fixed.
    ImageRect fit{0, 0, out.width(), out.height()};
    if (!same_size) {
      if (f->width <= 0 || f->height <= 0) return invalid_argument("a frame of '" + path + "' has no size");
      ++refitted_frames;
      const int64_t w = f->width, h = f->height;
      if (w * out.height() > h * out.width()) {  // wider: bars above and below
        fit.height = static_cast<int>(std::max<int64_t>(2, (h * out.width() / w) & ~int64_t{1}));
        fit.y = ((out.height() - fit.height) / 2) & ~1;
      } else {
        fit.width = static_cast<int>(std::max<int64_t>(2, (w * out.height() / h) & ~int64_t{1}));
        fit.x = ((out.width() - fit.width) / 2) & ~1;
      }
      out.fill();
    }
    const AVPixFmtDescriptor* desc = av_pix_fmt_desc_get(fmt);
    int flags = SWS_BICUBIC | SWS_ACCURATE_RND;
    // Chroma from full resolution RGB is more accurate than from pre-subsampled.
    if (desc && (desc->flags & AV_PIX_FMT_FLAG_RGB)) flags |= SWS_FULL_CHR_H_INP;
    sws = sws_getCachedContext(sws, f->width, f->height, fmt, fit.width, fit.height, AV_PIX_FMT_YUV420P, flags,
                               nullptr, nullptr, nullptr);
    if (!sws)
      return unsupported("cannot convert pixel format " + std::string(desc ? desc->name : "?") + " of '" + path +
                         "' to yuv420p");
    uint8_t* dst[4] = {out.row(0, fit.y) + fit.x, out.row(1, fit.y / 2) + fit.x / 2,
                       out.row(2, fit.y / 2) + fit.x / 2, nullptr};
    int dst_stride[4] = {out.stride(0), out.stride(1), out.stride(2), 0};
    const int rows = sws_scale(sws, f->data, f->linesize, 0, f->height, dst, dst_stride);
    if (rows <= 0) return internal_error("swscale failed on a frame of '" + path + "'");
    return Status::ok();
  }

  // Hands m.frame out: its reference into `keep` when it is already ours
  // (yuv420p at the stream's size, positive strides), else converted into
  // `out`; stamps its pts.
  Status deliver(Image420& out, int64_t* pts, AVFrame* keep, Image420* view) {
    const AVPixelFormat fmt = static_cast<AVPixelFormat>(frame->format);
    if (keep && frame->width == info.size.width && frame->height == info.size.height &&
        (fmt == AV_PIX_FMT_YUV420P || fmt == AV_PIX_FMT_YUVJ420P) && frame->linesize[0] > 0 &&
        frame->linesize[1] > 0 && frame->linesize[2] > 0) {
      stamp(pts);
      av_frame_unref(keep);
      av_frame_move_ref(keep, frame);
      view->wrap(info.size.width, info.size.height, keep->data, keep->linesize);  // planes 0-2
      return Status::ok();
    }
    // A frame that needs converting into an image not made for it yet (a
    // lender's stage allocates none until a frame needs it): made now, once.
    if (out.width() != info.size.width || out.height() != info.size.height)
      out.allocate_unfilled(info.size.width, info.size.height);
    Status s = convert(out);
    if (s.is_ok()) stamp(pts);
    av_frame_unref(frame);
    if (view) {
      uint8_t* planes[Image420::kPlanes] = {out.data(0), out.data(1), out.data(2)};
      const int strides[Image420::kPlanes] = {out.stride(0), out.stride(1), out.stride(2)};
      view->wrap(out.width(), out.height(), planes, strides);
    }
    return s;
  }

  void stamp(int64_t* pts) {
    int64_t t = frame->best_effort_timestamp;
    if (t == AV_NOPTS_VALUE) t = last_pts == AV_NOPTS_VALUE ? 0 : last_pts + frame_duration;
    // A corrupt or spliced stream may repeat or step back a timestamp; the
    // writer needs them increasing, so such a frame takes the next slot.
    else if (last_pts != AV_NOPTS_VALUE && t <= last_pts) t = last_pts + frame_duration;
    last_pts = t;
    if (pts) *pts = t;
  }
};

VideoReader::VideoReader() : impl_(std::make_unique<Impl>()) {}
VideoReader::~VideoReader() = default;

const VideoStreamInfo& VideoReader::info() const { return impl_->info; }
bool VideoReader::probed_streams() const { return impl_->probed; }

Status VideoReader::open(const std::string& path, int decode_threads, StreamProbe probe) {
  close();
  Impl& m = *impl_;
  m.path = path;
  const std::string url = path == "-" ? "pipe:0" : path;

  int ret = avformat_open_input(&m.fc, url.c_str(), nullptr, nullptr);
  if (ret < 0) {
    m.fc = nullptr;
    if (ret == AVERROR_INVALIDDATA)
      return invalid_argument("'" + path + "' is not a media file (" + av::error_string(ret) + ")");
    return io_error("cannot open '" + path + "': " + av::error_string(ret));
  }
  // Without the probe, the streams are the header's; av_find_best_stream
  // picks among them as it would after it.
  const AVCodec* codec = nullptr;
  ret = av_find_best_stream(m.fc, AVMEDIA_TYPE_VIDEO, -1, -1, &codec, 0);
  m.probed = probe == StreamProbe::kAlways || ret < 0 || !header_describes_streams(m.fc, ret);
  if (!m.probed) {
    // The audio's parameters without the probe, or the probe after all (also
    // for an audio stream without a decoder: av_find_best_stream's error).
    const int audio = av_find_best_stream(m.fc, AVMEDIA_TYPE_AUDIO, -1, -1, nullptr, 0);
    if (audio >= 0) m.probed = !probe_audio_alone(url, m.fc, audio);
    else
      for (unsigned i = 0; i < m.fc->nb_streams; ++i)
        m.probed = m.probed || m.fc->streams[i]->codecpar->codec_type == AVMEDIA_TYPE_AUDIO;
  }
  if (m.probed) {
    ret = avformat_find_stream_info(m.fc, nullptr);
    if (ret < 0) {
      const Status s = invalid_argument("cannot read '" + path + "': " + av::error_string(ret));
      close();
      return s;
    }
    codec = nullptr;
    ret = av_find_best_stream(m.fc, AVMEDIA_TYPE_VIDEO, -1, -1, &codec, 0);
  }
  if (ret < 0) {
    Status s = ret == AVERROR_DECODER_NOT_FOUND
                   ? unsupported("'" + path + "': no decoder for its video codec")
                   : invalid_argument("'" + path + "' is not a video file (no video stream)");
    if (ret == AVERROR_DECODER_NOT_FOUND) {
      // Name the codec: find the stream av_find_best_stream rejected.
      for (unsigned i = 0; i < m.fc->nb_streams; ++i)
        if (m.fc->streams[i]->codecpar->codec_type == AVMEDIA_TYPE_VIDEO) {
          s = unsupported("'" + path + "': no decoder for video codec " +
                          avcodec_get_name(m.fc->streams[i]->codecpar->codec_id));
          break;
        }
    }
    close();
    return s;
  }
  m.video_index = ret;
  AVStream* st = m.fc->streams[m.video_index];

  for (unsigned i = 0; i < m.fc->nb_streams; ++i) {
    AVStream* s = m.fc->streams[i];
    if (s->codecpar->codec_type == AVMEDIA_TYPE_AUDIO && m.audio_index < 0) m.audio_index = static_cast<int>(i);
    m.info.has_audio |= s->codecpar->codec_type == AVMEDIA_TYPE_AUDIO;
  }
  for (unsigned i = 0; i < m.fc->nb_streams; ++i)
    if (static_cast<int>(i) != m.video_index && static_cast<int>(i) != m.audio_index)
      m.fc->streams[i]->discard = AVDISCARD_ALL;

  auto fail = [&](Status s) {
    close();
    return s;
  };
  m.pkt = av_packet_alloc();
  m.frame = av_frame_alloc();
  bool alloc_ok = m.pkt && m.frame;
  for (AVPacket*& p : m.ring) alloc_ok = alloc_ok && (p = av_packet_alloc()) != nullptr;
  if (!alloc_ok) return fail({StatusCode::kNoMemory, "out of memory opening '" + path + "'"});
  if (!m.probed) m.first_video_packet();

  m.dec = avcodec_alloc_context3(codec);
  if (!m.dec) return fail({StatusCode::kNoMemory, "out of memory opening '" + path + "'"});
  ret = avcodec_parameters_to_context(m.dec, st->codecpar);
  if (ret < 0) return fail(internal_error("cannot set up the decoder of '" + path + "': " + av::error_string(ret)));
  m.dec->thread_count = decode_threads < 1 ? 1 : decode_threads;
  m.dec->pkt_timebase = st->time_base;
  m.pictures.attach(m.dec);
  ret = avcodec_open2(m.dec, codec, nullptr);
  if (ret < 0)
    return fail(unsupported("cannot open the " + std::string(codec->name) + " decoder for '" + path +
                            "': " + av::error_string(ret)));

  VideoStreamInfo& info = m.info;
  info.size = {st->codecpar->width, st->codecpar->height};
  info.native_420 = st->codecpar->format == AV_PIX_FMT_YUV420P || st->codecpar->format == AV_PIX_FMT_YUVJ420P;
  if (info.size.width <= 0 || info.size.height <= 0)
    return fail(unsupported("'" + path + "': the video size is unknown"));
  const AVRational fr = av_guess_frame_rate(m.fc, st, nullptr);
  info.frame_rate = fr.num > 0 && fr.den > 0 ? Rational{fr.num, fr.den} : Rational{25, 1};
  info.time_base = {st->time_base.num, st->time_base.den};
  const AVRational fps{info.frame_rate.num, info.frame_rate.den};
  m.frame_duration = std::max<int64_t>(1, av_rescale_q(1, av_inv_q(fps), st->time_base));

  if (st->nb_frames > 0) {
    info.frame_count = st->nb_frames;
  } else if (st->duration != AV_NOPTS_VALUE && st->duration > 0) {
    info.frame_count = std::llround(static_cast<double>(st->duration) * av_q2d(st->time_base) * av_q2d(fps));
  } else if (m.fc->duration != AV_NOPTS_VALUE && m.fc->duration > 0) {
    info.frame_count = std::llround(static_cast<double>(m.fc->duration) / AV_TIME_BASE * av_q2d(fps));
  } else {
    info.frame_count = -1;
  }

  const AVCodecID cid = st->codecpar->codec_id;
  const bool image_codec = cid == AV_CODEC_ID_PNG || cid == AV_CODEC_ID_MJPEG;
  info.is_image = is_image_demuxer(m.fc->iformat->name) || (image_codec && info.frame_count == 1);
  if (info.is_image && info.frame_count <= 0) info.frame_count = 1;

  // Our own tag wins: it tells half from full, which stereo3d cannot.
  size_t stereo3d_size = 0;
  const uint8_t* stereo3d = av_stream_get_side_data(st, AV_PKT_DATA_STEREO3D, &stereo3d_size);
  info.signalled_layout = signalled_layout(st->metadata, m.fc->metadata, stereo3d, stereo3d_size, info.size);
  if (!info.signalled_layout && !info.is_image) {
    // Nothing in the container: an elementary stream (H.264 in TS or raw)
    // may say it in its first frame's frame-packing SEI. Decode that frame
    // now and hold it for the first read_video().
    if (m.next_frame().is_ok()) {
      m.frame_held = true;
      m.pending_size =
          m.frame->width > 0 && m.frame->height > 0 ? Size{m.frame->width, m.frame->height} : info.size;
      if (const AVFrameSideData* sd = av_frame_get_side_data(m.frame, AV_FRAME_DATA_STEREO3D))
        info.signalled_layout = layout_from_stereo3d(sd->data, sd->size, info.size);
    }
  }
  return Status::ok();
}

Status VideoReader::read_video(Image420& out, int64_t* pts) { return read_video(out, pts, nullptr, nullptr); }

Status VideoReader::read_video(Image420& out, int64_t* pts, AVFrame* keep, Image420* view) {
  Impl& m = *impl_;
  if (!m.fc) return invalid_argument("read_video: the reader is not open");
  // With a keep frame `out` may be empty (or of an older size): it is
  // (re)allocated only if a frame has to be converted (deliver).
  if (!keep && (out.width() != m.info.size.width || out.height() != m.info.size.height))
    return invalid_argument("read_video: the image is " + std::to_string(out.width()) + "x" +
                            std::to_string(out.height()) + ", the stream " + std::to_string(m.info.size.width) +
                            "x" + std::to_string(m.info.size.height));
  if (m.frame_held) {
    if (m.reconfigure_pending()) return Status(StatusCode::kReconfigure, "frame size or stereo layout changed");
    m.frame_held = false;
    return m.deliver(out, pts, keep, view);
  }
  const Status next = m.next_frame();
  if (!next.is_ok()) return next;
  m.pending_size = m.frame->width > 0 && m.frame->height > 0 ? Size{m.frame->width, m.frame->height} : m.info.size;
  // Stereo3d side data on a frame (an H.264 frame-packing SEI, sent with
  // keyframes) says the layout from this frame on; frames without it keep
  // the layout in force.
  m.pending_layout = m.layout;
  if (const AVFrameSideData* sd = av_frame_get_side_data(m.frame, AV_FRAME_DATA_STEREO3D))
    m.pending_layout = layout_from_stereo3d(sd->data, sd->size, m.pending_size).value_or(m.layout);
  if (m.reconfigure_pending()) {
    m.frame_held = true;
    return Status(StatusCode::kReconfigure, "frame size or stereo layout changed");
  }
  return m.deliver(out, pts, keep, view);
}

// Without the probe: reads up to the first video packet (queueing the audio
// before it) and leaves it in pkt for next_frame to send first. The codec's
// parser reads the pixel format from it, as the probe's decoder would have
// (the H.264 and HEVC parsers do, from the slice's parameter sets); a codec
// whose parser does not leaves it unknown, and the stream is then treated as
// one to convert (info.native_420 false): slower, the same frames.
void VideoReader::Impl::first_video_packet() {
  for (;;) {
    if (demux() == AVERROR_EOF) return;  // next_frame reports a stream without video
    if (pkt->stream_index == audio_index) {
      queue_audio(pkt);
      continue;
    }
    if (pkt->stream_index == video_index && pkt->size > 0) break;
    av_packet_unref(pkt);
  }
  packet_pending = true;
  AVCodecParameters* par = fc->streams[video_index]->codecpar;
  AVCodecParserContext* parser = av_parser_init(par->codec_id);
  AVCodecContext* header = avcodec_alloc_context3(nullptr);
  if (parser && header && avcodec_parameters_to_context(header, par) >= 0) {
    parser->flags |= PARSER_FLAG_COMPLETE_FRAMES;
    uint8_t* out = nullptr;
    int out_size = 0;
    av_parser_parse2(parser, header, &out, &out_size, pkt->data, pkt->size, pkt->pts, pkt->dts, pkt->pos);
    if (parser->format >= 0 && parser->width == par->width && parser->height == par->height) par->format = parser->format;
  }
  avcodec_free_context(&header);
  av_parser_close(parser);
}

// Decodes until m.frame holds the next frame (counted in frames_decoded):
// ok, kEof after the last, or the error that nothing decoded.
Status VideoReader::Impl::next_frame() {
  Impl& m = *this;
  int flush_errors = 0;
  for (;;) {
    if (m.video_done) {
      if (m.frames_decoded == 0)
        return invalid_argument("cannot decode '" + m.path + "': " +
                                (m.first_error.empty() ? std::string("no frame in the video stream") : m.first_error));
      return Status::eof();
    }
    int ret = avcodec_receive_frame(m.dec, m.frame);
    if (ret >= 0) {
      ++m.frames_decoded;
      return Status::ok();
    }
    if (ret == AVERROR_EOF) {
      m.video_done = true;
      continue;
    }
    if (ret != AVERROR(EAGAIN)) {
      // A frame that failed to decode: skip it.
      ++m.decode_errors;
      m.note_error(av::error_string(ret));
      if (m.flushing && ++flush_errors > kMaxFlushErrors) m.video_done = true;
      continue;
    }
    if (m.flushing) {  // EAGAIN after a flush should not happen; do not wait for it
      m.video_done = true;
      continue;
    }
    // The decoder wants input.
    if (!m.packet_pending) {
      if (m.demux() == AVERROR_EOF) {
        avcodec_send_packet(m.dec, nullptr);
        m.flushing = true;
        continue;
      }
      if (m.pkt->stream_index == m.audio_index) {
        m.queue_audio(m.pkt);
        continue;
      }
      if (m.pkt->stream_index != m.video_index || m.pkt->size == 0) {  // empty = flush to libav
        av_packet_unref(m.pkt);
        continue;
      }
    }
    ret = avcodec_send_packet(m.dec, m.pkt);
    if (ret == AVERROR(EAGAIN)) {
      m.packet_pending = true;  // retry after the decoder hands out a frame
      continue;
    }
    m.packet_pending = false;
    if (ret < 0) {
      ++m.decode_errors;
      m.note_error(av::error_string(ret));
    }
    av_packet_unref(m.pkt);
  }
}

const AVCodecParameters* VideoReader::audio_parameters() const {
  const Impl& m = *impl_;
  return m.fc && m.audio_index >= 0 ? m.fc->streams[m.audio_index]->codecpar : nullptr;
}

Rational VideoReader::audio_time_base() const {
  const Impl& m = *impl_;
  if (!m.fc || m.audio_index < 0) return {1, 48000};
  const AVRational tb = m.fc->streams[m.audio_index]->time_base;
  return {tb.num, tb.den};
}

Status VideoReader::next_audio_packet(AVPacket* dst) {
  Impl& m = *impl_;
  if (m.ring_count == 0) return Status::again();
  av_packet_unref(dst);
  av_packet_move_ref(dst, m.ring[m.ring_head]);
  m.ring_head = (m.ring_head + 1) % kAudioRing;
  --m.ring_count;
  return Status::ok();
}

Status VideoReader::drain_audio() {
  Impl& m = *impl_;
  if (!m.fc) return invalid_argument("drain_audio: the reader is not open");
  if (m.audio_index < 0) return Status::ok();
  if (m.packet_pending) {  // a video packet nobody will decode now
    av_packet_unref(m.pkt);
    m.packet_pending = false;
  }
  for (;;) {
    if (m.input_done) return Status::ok();
    if (m.ring_count == kAudioRing) return Status::again();
    if (m.demux() == AVERROR_EOF) return Status::ok();
    if (m.pkt->stream_index == m.audio_index)
      m.queue_audio(m.pkt);
    else
      av_packet_unref(m.pkt);
  }
}

int64_t VideoReader::dropped_audio_packets() const { return impl_->dropped_audio; }
int64_t VideoReader::restamped_audio() const { return impl_->restamped_audio; }

void VideoReader::report_size_changes(bool on) { impl_->report_size_changes = on; }
Size VideoReader::pending_size() const { return impl_->pending_size; }
void VideoReader::accept_new_size() {
  Impl& m = *impl_;
  if (m.frame_held) m.info.size = m.pending_size;
}
void VideoReader::fit_new_size() { impl_->report_size_changes = false; }
void VideoReader::report_layout_changes(StereoLayout current) {
  impl_->report_layout_changes = true;
  impl_->layout = impl_->pending_layout = current;
}
StereoLayout VideoReader::pending_layout() const { return impl_->pending_layout; }
void VideoReader::accept_new_layout() { impl_->layout = impl_->pending_layout; }
void VideoReader::keep_layout() { impl_->report_layout_changes = false; }

int64_t VideoReader::decode_errors() const { return impl_->decode_errors; }
int64_t VideoReader::refitted_frames() const { return impl_->refitted_frames; }
int64_t VideoReader::frames_decoded() const { return impl_->frames_decoded; }

void VideoReader::reserve_pictures(int count) {
  if (impl_->dec) impl_->pictures.reserve(impl_->dec, count);
}

int VideoReader::decoder_pictures_created() const { return impl_->pictures.pictures_created(); }
int VideoReader::decoder_reserves_started() const { return impl_->pictures.reserves_started(); }
int VideoReader::decoder_last_reserve_count() const { return impl_->pictures.last_reserve_count(); }

void VideoReader::close() { impl_ = std::make_unique<Impl>(); }

}  // namespace sr
