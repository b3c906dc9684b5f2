#include "runtime/output_sink.h"

#include "io/video_writer.h"

#include "io/display_output.h"
#include "io/v4l2_output.h"

namespace sr {

namespace {

class FileSink final : public OutputSink {
 public:
  Status open(const CommandLine& cl, const SinkSettings& s) {
    WriterSettings ws;
    ws.path = cl.output;
    ws.size = s.frame_size;
    ws.frame_rate = s.frame_rate;
    ws.time_base = s.time_base;
    ws.layout = s.layout;
    ws.crf = cl.crf;
    ws.encode_threads = s.encode_threads;
    ws.audio_copy = s.audio;
    ws.audio_copy_time_base = s.audio_time_base;
    return writer_.open(ws);
  }
  Status write_video(const Image420& frame, const Image420*, int64_t pts) override {
    return writer_.write_video(frame, pts);
  }
  Status write_audio_packet(AVPacket* packet) override { return writer_.write_audio_packet(packet); }
  Status close() override { return writer_.close(); }
  void abort() override { writer_.abort(); }
  const char* kind() const override { return "file"; }

 private:
  VideoWriter writer_;
};

// A webcam has no audio track: the audio packets are dropped.
class V4l2Sink final : public OutputSink {
 public:
  Status open(const CommandLine& cl, const SinkSettings& s) {
    V4l2Settings vs;
    vs.device = cl.v4l2_device;
    vs.size = s.frame_size;
    vs.frame_rate = s.frame_rate;
    vs.time_base = s.time_base;
    const auto format = V4l2Output::parse_format(cl.v4l2_format);
    if (!format) return invalid_argument("unknown --v4l2-format '" + cl.v4l2_format + "'");
    vs.format = *format;
    vs.pace = cl.pace;
    return output_.open(vs);
  }
  Status write_video(const Image420& frame, const Image420*, int64_t pts) override {
    return output_.write_video(frame, pts);
  }
  Status write_audio_packet(AVPacket*) override { return Status::ok(); }
  Status close() override { return output_.close(); }
  void abort() override { output_.close(); }
  const char* kind() const override { return "v4l2"; }

 private:
  V4l2Output output_;
};

class DisplaySink final : public OutputSink {
 public:
  Status open(const CommandLine& cl, const SinkSettings& s) {
    DisplaySettings ds;
    ds.frame_size = s.frame_size;
    ds.frame_display = s.frame_display;
    ds.original_size = s.original_size;
    ds.original_display = s.original_display;
    ds.frame_rate = s.frame_rate;
    ds.time_base = s.time_base;
    ds.fullscreen = cl.fullscreen;
    ds.title = "stereoretarget: " + cl.inputs[0];
    ds.audio = s.audio;
    ds.audio_time_base = s.audio_time_base;
    ds.pace = cl.pace;
    return display_.open(ds);
  }
  Status write_video(const Image420& frame, const Image420* original, int64_t pts) override {
    return display_.show(frame, original, pts);
  }
  Status write_audio_packet(AVPacket* packet) override { return display_.write_audio_packet(packet); }
  Status close() override { return display_.close(); }
  void abort() override { display_.close(); }
  bool quit_requested() const override { return display_.quit_requested(); }
  bool take_resize(Size* drawable) override { return display_.take_resize(drawable); }
  Status set_frame_size(Size stored, Size display) override { return display_.set_frame_size(stored, display); }
  Size drawable_size() const override { return display_.drawable_size(); }
  // The device plays from its ring (4 s) while the frames wait in their
  // queue: a second of audio ahead keeps it from running dry.
  double audio_lead_seconds() const override { return 1.0; }
  const char* kind() const override { return "display"; }

 private:
  DisplayOutput display_;
};

template <typename Sink>
Status open_sink(const CommandLine& cl, const SinkSettings& s, std::unique_ptr<OutputSink>* out) {
  auto sink = std::make_unique<Sink>();
  SR_RETURN_IF_ERROR(sink->open(cl, s));
  *out = std::move(sink);
  return Status::ok();
}

}  // namespace

Status open_output_sink(const CommandLine& cl, const SinkSettings& settings, std::unique_ptr<OutputSink>* out) {
  switch (cl.output_kind) {
    case OutputKind::kFile: return open_sink<FileSink>(cl, settings, out);
    case OutputKind::kDisplay: return open_sink<DisplaySink>(cl, settings, out);
    case OutputKind::kV4l2: return open_sink<V4l2Sink>(cl, settings, out);
  }
  return internal_error("unknown output kind");
}

}  // namespace sr
