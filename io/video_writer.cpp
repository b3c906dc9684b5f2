#include "io/video_writer.h"

#include <poll.h>
#include <sys/uio.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstring>
#include <string_view>
#include <vector>

#include "io/av_util.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/channel_layout.h>
#include <libavutil/opt.h>
#include <libavutil/stereo3d.h>
#include <libswscale/swscale.h>
}

namespace sr {

namespace {

enum class Container { kMkv, kMp4, kMov, kNut, kY4m, kPng };

struct ContainerChoice {
  Container container;
  const char* format;  // libav muxer name
};

bool ends_with(std::string_view s, std::string_view suffix) {
  if (s.size() < suffix.size()) return false;
  for (size_t i = 0; i < suffix.size(); ++i) {
    char c = s[s.size() - suffix.size() + i];
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
    if (c != suffix[i]) return false;
  }
  return true;
}

std::optional<ContainerChoice> container_of(const std::string& path) {
  if (path == "-") return ContainerChoice{Container::kY4m, "yuv4mpegpipe"};
  if (ends_with(path, ".mkv")) return ContainerChoice{Container::kMkv, "matroska"};
  if (ends_with(path, ".mp4")) return ContainerChoice{Container::kMp4, "mp4"};
  if (ends_with(path, ".mov")) return ContainerChoice{Container::kMov, "mov"};
  if (ends_with(path, ".nut")) return ContainerChoice{Container::kNut, "nut"};
  if (ends_with(path, ".y4m")) return ContainerChoice{Container::kY4m, "yuv4mpegpipe"};
  if (ends_with(path, ".png")) return ContainerChoice{Container::kPng, "image2"};
  return std::nullopt;
}

std::string dims(Size s) { return std::to_string(s.width) + "x" + std::to_string(s.height); }

}  // namespace

struct VideoWriter::Impl {
  WriterSettings settings;
  Container container = Container::kMkv;
  std::string final_path;
  std::string temp_path;  // what libav writes
  bool renames = true;    // false for "-" and image sequences written in place
  bool open = false;
  bool header_written = false;

  AVFormatContext* fc = nullptr;
  AVCodecContext* venc = nullptr;
  AVStream* vst = nullptr;
  AVFrame* vframe = nullptr;  // encoder input, reused
  SwsContext* sws = nullptr;  // yuv420p -> rgb24 for PNG
  AVPacket* pkt = nullptr;
  int64_t last_video_pts = AV_NOPTS_VALUE;
  int64_t video_frame_duration = 0;  // in venc->time_base; 0 = unknown

  AVStream* copy_st = nullptr;  // audio stream copy
  AVCodecContext* aenc = nullptr;
  AVStream* ast = nullptr;
  AVFrame* aframe = nullptr;  // doubles as the sample FIFO: fill up to frame_size
  int afill = 0;
  int64_t audio_samples_sent = 0;

  // "-" (y4m to standard output): libav writes the stream header, then each
  // frame goes out by writev straight from the caller's planes. Through the
  // muxer a 1080p frame was copied twice (into vframe, then into avio's
  // buffer: 2% of a floating run's CPU, on the caller's thread) and written
  // 32 KB at a time. The bytes are the muxer's (tests/test_cli.cpp).
  int direct_fd = -1;
  std::vector<iovec> iov;  // "FRAME\n" and a row or a plane each; sized at open

  ~Impl() { release(true); }

  Status write_direct(const Image420& frame);

  // Frees everything; removes the partial output when `remove_partial`.
  void release(bool remove_partial) {
    sws_freeContext(sws);
    sws = nullptr;
    av_frame_free(&vframe);
    av_frame_free(&aframe);
    av_packet_free(&pkt);
    avcodec_free_context(&venc);
    avcodec_free_context(&aenc);
    if (fc) {
      if (fc->pb && !(fc->oformat->flags & AVFMT_NOFILE)) avio_closep(&fc->pb);
      avformat_free_context(fc);
      fc = nullptr;
    }
    vst = ast = copy_st = nullptr;
    if (remove_partial && open && renames) std::remove(temp_path.c_str());
    open = false;
    header_written = false;
    last_video_pts = AV_NOPTS_VALUE;
    video_frame_duration = 0;
    afill = 0;
    audio_samples_sent = 0;
    direct_fd = -1;
  }

  Status libav_error(const std::string& what, int err) const {
    return internal_error(what + " for '" + final_path + "': " + av::error_string(err));
  }

  // Writes every packet the encoder has ready; `enc` flushed when frame is null.
  Status send_and_write(AVCodecContext* enc, AVStream* st, const AVFrame* f) {
    int ret = avcodec_send_frame(enc, f);
    if (ret < 0) return libav_error("cannot encode", ret);
    for (;;) {
      ret = avcodec_receive_packet(enc, pkt);
      if (ret == AVERROR(EAGAIN) || ret == AVERROR_EOF) return Status::ok();
      if (ret < 0) return libav_error("cannot encode", ret);
      // Matroska takes a stream's end from the last packet's duration.
      if (enc == venc && pkt->duration == 0) pkt->duration = video_frame_duration;
      pkt->stream_index = st->index;
      av_packet_rescale_ts(pkt, enc->time_base, st->time_base);
      ret = av_interleaved_write_frame(fc, pkt);
      if (ret < 0) return io_error("cannot write '" + final_path + "': " + av::error_string(ret));
    }
  }

  Status open_video_encoder();
  Status open_audio_encoder();
};

Status VideoWriter::Impl::open_video_encoder() {
  const Size size = settings.size;
  const AVCodec* codec = nullptr;
  AVPixelFormat pix = AV_PIX_FMT_YUV420P;
  bool needs_even = false;
  switch (container) {
    // yuv4mpegpipe in 5.1 takes only wrapped AVFrames (no rawvideo packets).
    case Container::kY4m: codec = avcodec_find_encoder(AV_CODEC_ID_WRAPPED_AVFRAME); break;
    case Container::kPng:
      codec = avcodec_find_encoder(AV_CODEC_ID_PNG);
      pix = AV_PIX_FMT_RGB24;
      break;
    default:
      codec = avcodec_find_encoder_by_name("libx264");
      needs_even = true;
      if (!codec) {
        const bool ffv1 = container == Container::kMkv || container == Container::kNut;
        codec = avcodec_find_encoder(ffv1 ? AV_CODEC_ID_FFV1 : AV_CODEC_ID_MPEG4);
        needs_even = !ffv1;
      }
  }
  if (!codec) return unsupported("no video encoder for '" + final_path + "' in this libav build");
  if (needs_even && (size.width % 2 || size.height % 2))
    return invalid_argument("the " + std::string(codec->name) + " encoder needs an even frame size, got " +
                            dims(size) + " for '" + final_path + "'");

  venc = avcodec_alloc_context3(codec);
  if (!venc) return {StatusCode::kNoMemory, "out of memory opening '" + final_path + "'"};
  venc->width = size.width;
  venc->height = size.height;
  venc->pix_fmt = pix;
  venc->time_base = {settings.time_base.num, settings.time_base.den};
  // MPEG-4 part 2 cannot code a time base denominator above 65535 (e.g. 1/90000).
  if (codec->id == AV_CODEC_ID_MPEG4 && venc->time_base.den > 65535)
    venc->time_base = av_inv_q({settings.frame_rate.num, settings.frame_rate.den});
  venc->framerate = {settings.frame_rate.num, settings.frame_rate.den};
  venc->sample_aspect_ratio = {1, 1};
  if (pix == AV_PIX_FMT_YUV420P) venc->color_range = AVCOL_RANGE_MPEG;  // Image420 is limited range
  venc->thread_count = std::max(1, settings.encode_threads);
  if (fc->oformat->flags & AVFMT_GLOBALHEADER) venc->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  if (codec->id == AV_CODEC_ID_MPEG4) {
    venc->flags |= AV_CODEC_FLAG_QSCALE;
    venc->global_quality = FF_QP2LAMBDA * 2;
  }
  if (std::string_view(codec->name) == "libx264") {
    av_opt_set_int(venc->priv_data, "crf", settings.crf, 0);
    if (settings.x264_preset) av_opt_set(venc->priv_data, "preset", settings.x264_preset, 0);
  }
  int ret = avcodec_open2(venc, codec, nullptr);
  if (ret < 0)
    return invalid_argument("cannot open the " + std::string(codec->name) + " encoder at " + dims(size) +
                            " for '" + final_path + "': " + av::error_string(ret));

  vst = avformat_new_stream(fc, nullptr);
  if (!vst) return {StatusCode::kNoMemory, "out of memory opening '" + final_path + "'"};
  ret = avcodec_parameters_from_context(vst->codecpar, venc);
  if (ret < 0) return libav_error("cannot set up the video stream", ret);
  const AVRational fps = venc->framerate;
  // yuv4mpeg writes its F header from the stream time base; the others treat
  // it as a hint and may pick their own in avformat_write_header().
  vst->time_base = container == Container::kY4m ? av_inv_q(fps) : venc->time_base;
  vst->avg_frame_rate = fps;
  vst->r_frame_rate = fps;
  video_frame_duration = fps.num > 0 ? av_rescale_q(1, av_inv_q(fps), venc->time_base) : 0;

  if (settings.layout != StereoLayout::kMono) {
    size_t s3d_size = 0;
    AVStereo3D* s3d = av_stereo3d_alloc();
    s3d_size = sizeof(AVStereo3D);
    if (!s3d) return {StatusCode::kNoMemory, "out of memory opening '" + final_path + "'"};
    s3d->type = is_side_by_side(settings.layout) ? AV_STEREO3D_SIDEBYSIDE : AV_STEREO3D_TOPBOTTOM;
    ret = av_stream_add_side_data(vst, AV_PKT_DATA_STEREO3D, reinterpret_cast<uint8_t*>(s3d), s3d_size);
    if (ret < 0) {
      av_free(s3d);
      return libav_error("cannot add stereo3d side data", ret);
    }
  }
  // Our tag: stereo3d cannot tell half from full.
  av_dict_set(&vst->metadata, "stereo_layout", stereo_layout_name(settings.layout), 0);
  av_dict_set(&fc->metadata, "stereo_layout", stereo_layout_name(settings.layout), 0);

  vframe = av_frame_alloc();
  if (!vframe) return {StatusCode::kNoMemory, "out of memory opening '" + final_path + "'"};
  vframe->format = pix;
  vframe->width = size.width;
  vframe->height = size.height;
  ret = av_frame_get_buffer(vframe, 0);
  if (ret < 0) return {StatusCode::kNoMemory, "cannot allocate a frame for '" + final_path + "'"};
  if (container == Container::kPng) {
    sws = sws_getContext(size.width, size.height, AV_PIX_FMT_YUV420P, size.width, size.height, AV_PIX_FMT_RGB24,
                         SWS_BICUBIC | SWS_FULL_CHR_H_INT | SWS_ACCURATE_RND, nullptr, nullptr, nullptr);
    if (!sws) return internal_error("cannot set up yuv420p to rgb24 conversion for '" + final_path + "'");
  }
  return Status::ok();
}

Status VideoWriter::Impl::open_audio_encoder() {
  const AVCodec* codec = avcodec_find_encoder_by_name("aac");
  if (!codec) return unsupported("no aac encoder in this libav build");
  const int rate = settings.audio_encode_sample_rate;
  const int channels = settings.audio_encode_channels;
  if (channels < 1 || channels > 8)
    return invalid_argument("cannot encode " + std::to_string(channels) + " audio channels");
  aenc = avcodec_alloc_context3(codec);
  if (!aenc) return {StatusCode::kNoMemory, "out of memory opening '" + final_path + "'"};
  aenc->sample_fmt = AV_SAMPLE_FMT_FLTP;
  aenc->sample_rate = rate;
  av_channel_layout_default(&aenc->ch_layout, channels);
  aenc->bit_rate = 64000 * channels;
  aenc->time_base = {1, rate};
  if (fc->oformat->flags & AVFMT_GLOBALHEADER) aenc->flags |= AV_CODEC_FLAG_GLOBAL_HEADER;
  int ret = avcodec_open2(aenc, codec, nullptr);
  if (ret < 0)
    return invalid_argument("cannot open the aac encoder at " + std::to_string(rate) + " Hz for '" + final_path +
                            "': " + av::error_string(ret));
  ast = avformat_new_stream(fc, nullptr);
  if (!ast) return {StatusCode::kNoMemory, "out of memory opening '" + final_path + "'"};
  ret = avcodec_parameters_from_context(ast->codecpar, aenc);
  if (ret < 0) return libav_error("cannot set up the audio stream", ret);
  ast->time_base = aenc->time_base;

  aframe = av_frame_alloc();
  if (!aframe) return {StatusCode::kNoMemory, "out of memory opening '" + final_path + "'"};
  aframe->format = aenc->sample_fmt;
  aframe->sample_rate = rate;
  aframe->nb_samples = aenc->frame_size > 0 ? aenc->frame_size : 1024;
  ret = av_channel_layout_copy(&aframe->ch_layout, &aenc->ch_layout);
  if (ret >= 0) ret = av_frame_get_buffer(aframe, 0);
  if (ret < 0) return {StatusCode::kNoMemory, "cannot allocate an audio frame for '" + final_path + "'"};
  return Status::ok();
}

VideoWriter::VideoWriter() : impl_(std::make_unique<Impl>()) {}
VideoWriter::~VideoWriter() = default;  // ~Impl removes an unclosed partial file

const std::string& VideoWriter::temporary_path() const { return impl_->temp_path; }

Status VideoWriter::open(const WriterSettings& settings) {
  abort();
  Impl& m = *impl_;
  m.settings = settings;
  m.final_path = settings.path;
  const auto choice = container_of(settings.path);
  if (!choice)
    return invalid_argument("cannot tell the container from '" + settings.path +
                            "' (use .mkv, .mp4, .mov, .nut, .y4m, .png or -)");
  m.container = choice->container;
  if (settings.size.width <= 0 || settings.size.height <= 0)
    return invalid_argument("bad output frame size " + dims(settings.size) + " for '" + settings.path + "'");
  if (settings.frame_rate.num <= 0 || settings.frame_rate.den <= 0 || settings.time_base.num <= 0 ||
      settings.time_base.den <= 0)
    return invalid_argument("bad frame rate or time base for '" + settings.path + "'");
  if (settings.audio_copy && settings.audio_encode_sample_rate > 0)
    return invalid_argument("audio stream copy and audio encoding are exclusive for '" + settings.path + "'");

  const bool pattern = m.container == Container::kPng && settings.path.find('%') != std::string::npos;
  m.renames = settings.path != "-" && !pattern;
  m.temp_path = m.renames ? settings.path + ".partial" : settings.path;
  const std::string url = settings.path == "-" ? std::string("pipe:1") : m.temp_path;

  // The format is named explicitly: libav would not recognise "<path>.partial".
  int ret = avformat_alloc_output_context2(&m.fc, nullptr, choice->format, url.c_str());
  if (ret < 0 || !m.fc) {
    m.fc = nullptr;
    return internal_error("cannot set up the " + std::string(choice->format) + " muxer for '" + settings.path +
                          "': " + av::error_string(ret));
  }
  // Same input, same bytes: no random Matroska UIDs, no library version strings.
  m.fc->flags |= AVFMT_FLAG_BITEXACT;

  auto fail = [&](Status s) {
    abort();
    return s;
  };

  // Open the file now so that an unwritable path fails here, not at the first
  // frame. image2 opens its files itself (AVFMT_NOFILE): probe with a test open.
  if (!(m.fc->oformat->flags & AVFMT_NOFILE)) {
    ret = avio_open(&m.fc->pb, url.c_str(), AVIO_FLAG_WRITE);
  } else {
    std::string probe = url;
    if (pattern) {
      char name[4096];
      probe = av_get_frame_filename2(name, sizeof(name), url.c_str(), 1, 0) < 0 ? url : std::string(name);
    }
    AVIOContext* pb = nullptr;
    ret = avio_open(&pb, probe.c_str(), AVIO_FLAG_WRITE);
    if (ret >= 0) {
      avio_closep(&pb);
      if (pattern) std::remove(probe.c_str());
    }
  }
  if (ret < 0) {
    m.fc->pb = nullptr;
    return fail(io_error("cannot write '" + settings.path + "': " + av::error_string(ret)));
  }
  m.open = true;  // from here on the partial file exists and abort() removes it

  m.pkt = av_packet_alloc();
  if (!m.pkt) return fail({StatusCode::kNoMemory, "out of memory opening '" + settings.path + "'"});
  if (Status s = m.open_video_encoder(); !s.is_ok()) return fail(s);

  const bool has_audio_stream = m.container != Container::kY4m && m.container != Container::kPng;
  if (has_audio_stream && settings.audio_copy) {
    const int q = avformat_query_codec(m.fc->oformat, settings.audio_copy->codec_id, FF_COMPLIANCE_NORMAL);
    if (q == 0)
      return fail(unsupported("the audio codec " + std::string(avcodec_get_name(settings.audio_copy->codec_id)) +
                              " cannot be stored in '" + settings.path + "'"));
    m.copy_st = avformat_new_stream(m.fc, nullptr);
    if (!m.copy_st) return fail({StatusCode::kNoMemory, "out of memory opening '" + settings.path + "'"});
    ret = avcodec_parameters_copy(m.copy_st->codecpar, settings.audio_copy);
    if (ret < 0) return fail(m.libav_error("cannot copy the audio parameters", ret));
    m.copy_st->codecpar->codec_tag = 0;  // the input container's tag may mean nothing here
    m.copy_st->time_base = {settings.audio_copy_time_base.num, settings.audio_copy_time_base.den};
  }
  if (has_audio_stream && settings.audio_encode_sample_rate > 0) {
    Status s = m.open_audio_encoder();
    if (!s.is_ok()) return fail(s);
  }

  AVDictionary* opts = nullptr;
  if (m.container == Container::kMp4 || m.container == Container::kMov) {
    // movenc writes st3d only for MP4 and only at strict=unofficial; custom
    // format tags (our stereo_layout) need use_metadata_tags.
    m.fc->strict_std_compliance = FF_COMPLIANCE_UNOFFICIAL;
    av_dict_set(&opts, "movflags", "+use_metadata_tags", 0);
  }
  if (m.container == Container::kPng && !pattern) av_dict_set(&opts, "update", "1", 0);
  ret = avformat_write_header(m.fc, &opts);
  av_dict_free(&opts);
  if (ret < 0) return fail(io_error("cannot write the header of '" + settings.path + "': " + av::error_string(ret)));
  m.header_written = true;
  if (m.container == Container::kY4m && settings.path == "-" && !m.sws) {
    avio_flush(m.fc->pb);
    if (m.fc->pb->error < 0)
      return fail(io_error("cannot write the header of '" + settings.path + "': " + av::error_string(m.fc->pb->error)));
    m.direct_fd = STDOUT_FILENO;
    m.iov.resize(1 + static_cast<std::size_t>(settings.size.height) + 2 * ((settings.size.height + 1) / 2));
  }
  return Status::ok();
}

// yuv4mpegpipe's packet as it writes it: "FRAME\n", then the rows of Y, U
// and V (plane width bytes each), one writev per IOV_MAX pieces; partial
// writes and EINTR resume where they stopped.
Status VideoWriter::Impl::write_direct(const Image420& frame) {
  static const char kFrameTag[] = "FRAME\n";
  std::size_t n = 0;
  iov[n++] = iovec{const_cast<char*>(kFrameTag), sizeof(kFrameTag) - 1};
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const int w = frame.plane_width(p), h = frame.plane_height(p);
    if (frame.stride(p) == w) {  // one piece for the whole plane
      iov[n++] = iovec{const_cast<uint8_t*>(frame.data(p)), static_cast<std::size_t>(w) * h};
    } else {
      for (int r = 0; r < h; ++r) iov[n++] = iovec{const_cast<uint8_t*>(frame.row(p, r)), static_cast<std::size_t>(w)};
    }
  }
  iovec* piece = iov.data();
  std::size_t left = n;
  while (left > 0) {
    const int count = static_cast<int>(std::min<std::size_t>(left, IOV_MAX));
    const ssize_t wrote = ::writev(direct_fd, piece, count);
    if (wrote < 0) {
      if (errno == EINTR) continue;
      if (errno == EAGAIN || errno == EWOULDBLOCK) {
        // A non-blocking standard output (set by whoever shares it): wait
        // until the reader takes some, as libav's pipe protocol does.
        pollfd pfd{direct_fd, POLLOUT, 0};
        ::poll(&pfd, 1, 100);
        continue;
      }
      return io_error("cannot write '" + final_path + "': " + std::strerror(errno));
    }
    // Skip what was written: whole pieces, then into the next.
    std::size_t done = static_cast<std::size_t>(wrote);
    while (left > 0 && done >= piece->iov_len) {
      done -= piece->iov_len;
      ++piece;
      --left;
    }
    if (left > 0 && done > 0) {
      piece->iov_base = static_cast<char*>(piece->iov_base) + done;
      piece->iov_len -= done;
    }
  }
  return Status::ok();
}

Status VideoWriter::write_video(const Image420& frame, int64_t pts) {
  Impl& m = *impl_;
  if (!m.open) return invalid_argument("write_video: the writer is not open");
  if (frame.width() != m.settings.size.width || frame.height() != m.settings.size.height)
    return invalid_argument("write_video: the frame is " + std::to_string(frame.width()) + "x" +
                            std::to_string(frame.height()) + ", the output " + dims(m.settings.size));
  if (m.last_video_pts != AV_NOPTS_VALUE && pts <= m.last_video_pts)
    return invalid_argument("write_video: pts " + std::to_string(pts) + " does not increase (previous " +
                            std::to_string(m.last_video_pts) + ")");
  if (m.direct_fd >= 0) {
    m.last_video_pts = pts;
    return m.write_direct(frame);
  }
  // Allocates only if the encoder still holds the previous picture.
  int ret = av_frame_make_writable(m.vframe);
  if (ret < 0) return {StatusCode::kNoMemory, "cannot get a writable frame for '" + m.final_path + "'"};
  if (m.sws) {
    const uint8_t* src[4] = {frame.data(0), frame.data(1), frame.data(2), nullptr};
    const int src_stride[4] = {frame.stride(0), frame.stride(1), frame.stride(2), 0};
    sws_scale(m.sws, src, src_stride, 0, frame.height(), m.vframe->data, m.vframe->linesize);
  } else {
    for (int p = 0; p < Image420::kPlanes; ++p)
      for (int r = 0; r < frame.plane_height(p); ++r)
        std::memcpy(m.vframe->data[p] + static_cast<std::ptrdiff_t>(r) * m.vframe->linesize[p], frame.row(p, r),
                    frame.plane_width(p));
  }
  m.vframe->pts = av_rescale_q(pts, {m.settings.time_base.num, m.settings.time_base.den}, m.venc->time_base);
  m.last_video_pts = pts;
  return m.send_and_write(m.venc, m.vst, m.vframe);
}

Status VideoWriter::write_audio_packet(AVPacket* packet) {
  Impl& m = *impl_;
  if (!m.open) return invalid_argument("write_audio_packet: the writer is not open");
  if (!m.settings.audio_copy) return invalid_argument("write_audio_packet: no audio_copy in the writer settings");
  if (!m.copy_st) {  // y4m / png: no audio
    av_packet_unref(packet);
    return Status::ok();
  }
  packet->stream_index = m.copy_st->index;
  packet->pos = -1;
  av_packet_rescale_ts(packet, {m.settings.audio_copy_time_base.num, m.settings.audio_copy_time_base.den},
                       m.copy_st->time_base);
  const int ret = av_interleaved_write_frame(m.fc, packet);
  if (ret < 0) return io_error("cannot write '" + m.final_path + "': " + av::error_string(ret));
  return Status::ok();
}

Status VideoWriter::write_audio_samples(const float* interleaved, int sample_count) {
  Impl& m = *impl_;
  if (!m.open) return invalid_argument("write_audio_samples: the writer is not open");
  if (m.settings.audio_encode_sample_rate <= 0)
    return invalid_argument("write_audio_samples: audio_encode_sample_rate is 0 in the writer settings");
  if (!m.aenc) return Status::ok();  // y4m / png: no audio
  const int channels = m.aenc->ch_layout.nb_channels;
  const int frame_size = m.aframe->nb_samples;
  while (sample_count > 0) {
    if (m.afill == 0) {
      const int ret = av_frame_make_writable(m.aframe);
      if (ret < 0) return {StatusCode::kNoMemory, "cannot get a writable audio frame for '" + m.final_path + "'"};
    }
    const int n = std::min(sample_count, frame_size - m.afill);
    for (int c = 0; c < channels; ++c) {
      float* dst = reinterpret_cast<float*>(m.aframe->data[c]) + m.afill;
      for (int i = 0; i < n; ++i) dst[i] = interleaved[static_cast<std::ptrdiff_t>(i) * channels + c];
    }
    interleaved += static_cast<std::ptrdiff_t>(n) * channels;
    sample_count -= n;
    m.afill += n;
    if (m.afill == frame_size) {
      m.aframe->pts = m.audio_samples_sent;
      m.audio_samples_sent += frame_size;
      m.afill = 0;
      SR_RETURN_IF_ERROR(m.send_and_write(m.aenc, m.ast, m.aframe));
    }
  }
  return Status::ok();
}

Status VideoWriter::close() {
  Impl& m = *impl_;
  if (!m.open) return invalid_argument("close: the writer is not open");
  auto fail = [&](Status s) {
    abort();
    return s;
  };
  if (m.aenc) {
    if (m.afill > 0) {  // the last, short frame
      const int full = m.aframe->nb_samples;
      m.aframe->nb_samples = m.afill;
      m.aframe->pts = m.audio_samples_sent;
      m.audio_samples_sent += m.afill;
      Status s = m.send_and_write(m.aenc, m.ast, m.aframe);
      m.aframe->nb_samples = full;
      m.afill = 0;
      if (!s.is_ok()) return fail(s);
    }
    Status s = m.send_and_write(m.aenc, m.ast, nullptr);
    if (!s.is_ok()) return fail(s);
  }
  Status s = m.send_and_write(m.venc, m.vst, nullptr);
  if (!s.is_ok()) return fail(s);
  int ret = av_write_trailer(m.fc);
  if (ret < 0) return fail(io_error("cannot finish '" + m.final_path + "': " + av::error_string(ret)));
  if (m.fc->pb && !(m.fc->oformat->flags & AVFMT_NOFILE)) {
    ret = avio_closep(&m.fc->pb);
    if (ret < 0) return fail(io_error("cannot write '" + m.final_path + "': " + av::error_string(ret)));
  }
  if (m.renames && std::rename(m.temp_path.c_str(), m.final_path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    return fail(io_error("cannot rename '" + m.temp_path + "' to '" + m.final_path + "': " + why));
  }
  m.release(false);
  return Status::ok();
}

void VideoWriter::abort() { impl_->release(true); }

}  // namespace sr
