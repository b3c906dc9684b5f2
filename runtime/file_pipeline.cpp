#include "runtime/file_pipeline.h"

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <new>
#include <limits>

extern "C" {
#include <libavcodec/packet.h>
#include <libavutil/avutil.h>
}
#include <nlohmann/json.hpp>

#include "io/video_reader.h"
#include "platform/alloc_counter.h"
#include "platform/fault_injection.h"
#include "platform/process_stats.h"
#include "platform/stop_signal.h"
#include "runtime/decode_stage.h"
#include "runtime/frame_hash.h"
#include "runtime/output_sink.h"
#include "runtime/sequence_worker.h"
#include "runtime/methods.h"
#include "runtime/stereoretarget.h"
#include "runtime/warp_export.h"

namespace sr {

namespace {

void warn(const std::string& message) { std::fprintf(stderr, "stereoretarget: warning: %s\n", message.c_str()); }

std::string size_text(Size s) { return std::to_string(s.width) + "x" + std::to_string(s.height); }

// Frames after which the pipeline is in its steady state: every pool has
// been touched and the encoder has seen its first frames.
constexpr int64_t kWarmupFrames = 2;
// The soak's bound: peak RSS over a long stream stays within 2 MiB of its value here.
constexpr int64_t kRssCheckpointFrame = 300;

struct StageClock {
  double decode = 0, output = 0;
};

// One line on a terminal, rewritten in place at most 4 times a second.
class Progress {
 public:
  Progress(bool enabled, int64_t total) : enabled_(enabled), total_(total) {}
  void update(int64_t frames, double elapsed, bool final_line) {
    if (!enabled_ || (!final_line && elapsed - last_ < 0.25)) return;
    last_ = elapsed;
    const double fps = elapsed > 0 ? frames / elapsed : 0;
    if (total_ > 0 && fps > 0 && !final_line)
      std::fprintf(stderr, "\rframe %lld/%lld  %.1f fps  ETA %.1f s   ", static_cast<long long>(frames),
                   static_cast<long long>(total_), fps, std::max(0.0, (total_ - frames) / fps));
    else
      std::fprintf(stderr, "\rframe %lld  %.1f fps   ", static_cast<long long>(frames), fps);
    if (final_line) std::fputc('\n', stderr);
  }

 private:
  bool enabled_;
  int64_t total_;
  double last_ = -1;
};

Status write_stats_json(const std::string& path, const nlohmann::json& stats) {
  const std::string partial = path + ".partial";
  {
    std::ofstream out(partial);
    if (!out) return io_error("cannot write '" + path + "'");
    out << stats.dump(2) << "\n";
    if (!out.good()) return io_error("cannot write '" + path + "'");
  }
  if (std::rename(partial.c_str(), path.c_str()) != 0) return io_error("cannot write '" + path + "'");
  return Status::ok();
}

// A status from a code of the C interface and its message.
Status from_code(int code, const std::string& message) {
  switch (code) {
    case SR_OK: return Status::ok();
    case SR_EAGAIN: return Status::again();
    case SR_EOF: return Status::eof();
    case SR_ENOMEM: return Status(StatusCode::kNoMemory, message);
    case SR_EINTERNAL: return Status(StatusCode::kInternal, message);
    default: return invalid_argument(message);
  }
}

// The run retargets through the C interface a player links (runtime/
// stereoretarget.h): this is its RAII holder.
struct Context {
  sr_context* ctx = nullptr;
  ~Context() { sr_close(&ctx); }
  Status status(int code) const { return from_code(code, sr_error_message(ctx)); }
};

// The output geometry of the C interface, with the packing as our enum.
struct Geometry {
  sr_output_info info{};
  StereoLayout packing = StereoLayout::kMono;
  Size packed, packed_display, eye_stored, eye_display;
};
Geometry output_geometry(const sr_context* ctx) {
  Geometry g;
  sr_get_output_info(ctx, &g.info);
  g.packing = parse_stereo_layout(g.info.packing).value_or(StereoLayout::kMono);
  g.packed = {g.info.width, g.info.height};
  g.packed_display = {g.info.display_width, g.info.display_height};
  g.eye_stored = {g.info.eye_width, g.info.eye_height};
  g.eye_display = {g.info.eye_display_width, g.info.eye_display_height};
  return g;
}

// A picture of the C interface as an Image420 view (no copy).
void view_of(const sr_picture& picture, Image420* view) {
  view->wrap(picture.width, picture.height, picture.data, picture.stride);
}

// --aspect display: a window of a new shape retargets to that shape (the
// target keeps the source's height when the window is wider, its width when
// it is narrower). `wanted` holds a shape not yet applied: the retargeter
// takes one change at a time.
Status follow_display(OutputSink& sink, Size source_display, Size* wanted, const Context& context) {
  Size drawable;
  if (sink.take_resize(&drawable)) *wanted = drawable;
  if (wanted->width < 16 || wanted->height < 16) return Status::ok();  // none, or minimised
  Size target;
  SR_RETURN_IF_ERROR(target_size_from_aspect(source_display, wanted->width, wanted->height, &target));
  const Status s = context.status(sr_change_target(context.ctx, target.width, target.height));
  if (s.is_again()) return Status::ok();
  *wanted = {};
  return s;
}

}  // namespace

namespace {

// The body of run_file_pipeline; it may throw std::bad_alloc.
Status run_file_pipeline_throwing(const CommandLine& cl) {
  const double start = platform::monotonic_seconds();
  const bool two_files = cl.inputs.size() == 2;

  // --- inputs
  // The decoder's own threads: only those beyond the two the retargeter
  // fills. With --threads 2 the decoder runs on the decode stage's thread
  // alone: the run is CPU-bound on both cores (1080p sbs floating), so
  // libav's frame threads on top add no overlap, only their hand-offs and
  // per-thread contexts (peak RSS 442 -> 438 MiB without them).
  const int decoder_threads = std::max(1, cl.threads - 2);
  VideoReader readers[2];
  SR_RETURN_IF_ERROR(readers[0].open(cl.inputs[0], decoder_threads));
  const VideoStreamInfo& info = readers[0].info();
  StereoLayout layout = StereoLayout::kMono;
  if (two_files) {
    SR_RETURN_IF_ERROR(readers[1].open(cl.inputs[1], decoder_threads));
    const VideoStreamInfo& right = readers[1].info();
    if (!(right.size == info.size))
      return invalid_argument("the left and right inputs differ in size (" + size_text(info.size) + " and " +
                              size_text(right.size) + ")");
    if (!info.is_image && !(right.frame_rate == info.frame_rate))
      return invalid_argument("the left and right inputs differ in frame rate (" +
                              std::to_string(info.frame_rate.to_double()) + " and " +
                              std::to_string(right.frame_rate.to_double()) + " fps)");
  } else if (cl.in_layout) {
    layout = *cl.in_layout;
  } else if (info.signalled_layout) {
    layout = *info.signalled_layout;
  } else {
    warn("'" + cl.inputs[0] + "' does not say how its eyes are packed; treating it as mono (use --in-layout)");
  }
  EyeGeometry source_eye;  // follows a mid-stream size or layout change (reopen_for_change)
  SR_RETURN_IF_ERROR(eye_geometry(layout, info.size, &source_eye));
  // A single input reports a size change so that it can be reopened for,
  // and a change of the layout its frames signal, unless --in-layout says it.
  const bool follow_layout = !two_files && !cl.in_layout;
  if (!two_files) readers[0].report_size_changes(true);
  if (follow_layout) readers[0].report_layout_changes(layout);
  const Size first_input_size = info.size;

  // --- target and method
  Size target = cl.size;
  if (cl.aspect_w > 0) SR_RETURN_IF_ERROR(target_size_from_aspect(source_eye.display, cl.aspect_w, cl.aspect_h, &target));
  // --aspect display: the window opens at the source's shape; its drawable
  // size, read once it is open, decides the first target.
  if (cl.aspect_from_display) target = source_eye.display;
  const std::optional<Method> method = parse_method(cl.method);
  if (!method)
    return invalid_argument("unknown --method '" + cl.method +
                            "' (floating, fixed, linear, crop, letterbox, nonlinear, widezoom)");

  sr_settings settings;
  sr_default_settings(&settings);
  settings.eyes = two_files || layout != StereoLayout::kMono ? 2 : 1;
  settings.eye_width = source_eye.stored.width;
  settings.eye_height = source_eye.stored.height;
  settings.display_width = source_eye.display.width;
  settings.display_height = source_eye.display.height;
  settings.target_width = target.width;
  settings.target_height = target.height;
  settings.method = cl.method.c_str();
  settings.out_layout = out_layout_name(cl.out_layout);
  settings.same_layout = stereo_layout_name(two_files ? StereoLayout::kSbs : layout);
  settings.frame_rate = info.frame_rate.to_double();
  settings.solver_cold = cl.solver_cold;
  settings.solver_check = cl.solver_check;
  settings.grid_cols = cl.grid_cols;
  settings.grid_rows = cl.grid_rows;
  settings.window = cl.window;
  settings.stride = cl.stride;
  std::vector<sr_protect_region> protect;
  for (const ProtectRegion& p : cl.protect) protect.push_back({p.t0, p.t1, p.x, p.y, p.width, p.height});
  settings.protect = protect.data();
  settings.protect_count = static_cast<int>(protect.size());
  settings.debug_dir = cl.debug_dir.empty() ? nullptr : cl.debug_dir.c_str();
  settings.debug_every = cl.debug_every;
  settings.threads = std::min(cl.threads, 2);
  // With two threads or more, the decoder's pictures go to the retargeter as
  // they are (sr_send_frame_borrowed): it reads each eye in place, as a view
  // into the packed frame, until it gives the frame back. That saves the copy
  // of every frame (6 MB at 1080p sbs) and the retargeter's own ring of
  // pictures (~240 MB for a warp); the decode stage lends as many frames as
  // the retargeter may hold, from the decoder's picture pool (huge pages:
  // io/decoder_picture_pool.h). Only a stream that
  // decodes to yuv420p: any other is converted, into the copying path's
  // storage. (The bits are the same either way: a view of an eye starts
  // where copy_rect would copy from.)
  const bool lend = cl.threads >= 2 && info.native_420 && (!two_files || readers[1].info().native_420);
  settings.borrowed_input = lend ? 1 : 0;
  // With two threads or more, decoding runs on a thread of its own. It
  // starts before the retargeter opens, so the first frames decode (and the
  // decoder's pool of pictures is made and faulted in) on the other core
  // while the retargeter's pools are made: a third of a short run's time.
  // A lending stage holds as many more frames as the retargeter may keep.
  const int lent_frames = lend ? sr_borrowed_frames_for(&settings) : 0;
  if (lend && lent_frames <= 0) return from_code(SR_EINVAL, sr_open_error());
  DecodeStage decode;
  SR_RETURN_IF_ERROR(decode.open(readers, two_files ? 2 : 1, cl.threads >= 2, 4, lent_frames));
  Context context;
  if (const int code = sr_open(&settings, &context.ctx); code != SR_OK) return from_code(code, sr_open_error());
  sr_context* const ctx = context.ctx;
  if (const char* w = sr_warning(ctx); w != nullptr && !cl.quiet) warn(w);
  Geometry geometry = output_geometry(ctx);

  // --- outputs
  SinkSettings sink_settings;
  sink_settings.frame_size = geometry.packed;
  sink_settings.frame_display = geometry.packed_display;
  sink_settings.layout = geometry.packing;
  sink_settings.original_size = source_eye.stored;
  sink_settings.original_display = source_eye.display;
  sink_settings.frame_rate = info.frame_rate;
  sink_settings.time_base = info.time_base;
  sink_settings.audio = readers[0].audio_parameters();
  sink_settings.audio_time_base = readers[0].audio_time_base();
  sink_settings.encode_threads = cl.threads;
  std::unique_ptr<OutputSink> sink;
  SR_RETURN_IF_ERROR(open_output_sink(cl, sink_settings, &sink));
  // Closes a sink that did not finish: a file's partial output is removed.
  struct SinkGuard {
    std::unique_ptr<OutputSink>* sink;
    bool done = false;
    ~SinkGuard() {
      if (!done && *sink) (*sink)->abort();
    }
  } sink_guard{&sink};
  Size display_wanted = cl.aspect_from_display ? sink->drawable_size() : Size{};
  WarpExporter exporter;
  bool export_significance = false;  // the method has one (floating, fixed)
  if (!cl.export_warp.empty())
  {
    sr_mesh grid{};
    SR_RETURN_IF_ERROR(context.status(sr_frame_mesh(ctx, 0, &grid)));
    SR_RETURN_IF_ERROR(exporter.open(cl.export_warp, cl.method, source_eye.display, geometry.eye_display, grid.cols,
                                     grid.rows, geometry.info.eyes));
    // Before the first frame: SR_EAGAIN for a method that analyses, SR_ENODATA for a baseline.
    export_significance = sr_frame_significance(ctx, 0, nullptr, 0) != SR_ENODATA;
  }
  FrameRecorder recorder;
  FrameVerifier verifier;
  const std::string hash_header = "output " + size_text(geometry.packed) + " " + stereo_layout_name(geometry.packing) +
                                  " eye " + size_text(geometry.eye_stored) + " method " + cl.method;
  if (!cl.record.empty()) SR_RETURN_IF_ERROR(recorder.open(cl.record, hash_header));
  if (!cl.verify.empty()) SR_RETURN_IF_ERROR(verifier.open(cl.verify));
  AVPacket* audio_packet = av_packet_alloc();
  if (!audio_packet) return Status(StatusCode::kNoMemory, "out of memory");
  struct PacketFree {
    AVPacket** p;
    ~PacketFree() { av_packet_free(p); }
  } packet_free{&audio_packet};

  const double pool_mib = static_cast<double>(sr_pool_bytes(ctx) + decode.pool_bytes()) / (1024.0 * 1024.0);
  if (cl.max_memory_mib > 0 && pool_mib > cl.max_memory_mib) {
    char text[160];
    std::snprintf(text, sizeof(text), "the frame pools need %.1f MiB, over --max-memory %d MiB", pool_mib,
                  cl.max_memory_mib);
    return Status(StatusCode::kNoMemory, text);
  }

  StageClock clock;
  Progress progress(!cl.quiet && platform::is_terminal(2), info.frame_count);
  int64_t frames_out = 0;
  double peak_rss_at_checkpoint = -1;  // at output frame kRssCheckpointFrame
  platform::HeapStats heap_at_checkpoint, heap_at_last_frame;
  bool input_done = false;
  // Audio goes out in step with the video: a packet waits (held here, one
  // at a time) until the video written reaches its time, plus the sink's
  // lead (a display plays audio ahead of the picture it queues). So an
  // interrupted run's file ends its audio with its video; at the end of the
  // input every remaining packet is written (until = infinity).
  const double audio_tb = sink_settings.audio_time_base.to_double();
  const double video_tb = info.time_base.to_double();
  const double frame_seconds = info.frame_rate.num > 0 ? 1.0 / info.frame_rate.to_double() : 0.04;
  bool audio_held = false;
  auto copy_audio = [&](double until_seconds) -> Status {
    for (;;) {
      if (!audio_held) {
        const Status s = decode.next_audio_packet(audio_packet);
        if (s.is_again()) return Status::ok();
        SR_RETURN_IF_ERROR(s);
        audio_held = true;
      }
      if (audio_packet->pts != AV_NOPTS_VALUE && audio_packet->pts * audio_tb >= until_seconds) return Status::ok();
      SR_RETURN_IF_ERROR(sink->write_audio_packet(audio_packet));
      av_packet_unref(audio_packet);
      audio_held = false;
    }
  };
  constexpr double kAllAudio = std::numeric_limits<double>::infinity();
  Image420 frame_view, original_view;
  // Writes up to `limit` retargeted frames (all that are final by default).
  // While input flows the loop takes one frame per frame it feeds: the
  // retargeter's analysis thread then works on the new frame while this one
  // renders, instead of idling through a burst of a window's frames.
  auto drain_output = [&](int64_t limit = std::numeric_limits<int64_t>::max()) -> Status {
    for (int64_t taken = 0; taken < limit; ++taken) {
      sr_picture picture{};
      Status s;
      {
        platform::ProjectScope scope;
        s = context.status(sr_receive_frame(ctx, &picture));
      }
      if (s.is_again() || s.is_eof()) return Status::ok();
      SR_RETURN_IF_ERROR(s);
      const int64_t pts = picture.pts;
      const double t0 = platform::monotonic_seconds();
      if (frames_out == kWarmupFrames) platform::alloc_counter_arm();
      if (!(Size{picture.width, picture.height} == geometry.packed)) {
        // The target followed a resized window (--aspect display).
        geometry = output_geometry(ctx);
        SR_RETURN_IF_ERROR(sink->set_frame_size(geometry.packed, geometry.packed_display));
      }
      view_of(picture, &frame_view);
      if (recorder.is_open() || verifier.is_open()) {
        platform::ProjectScope scope;
        for (int e = 0; e < (geometry.info.anaglyph ? 1 : geometry.info.eyes); ++e) {
          EyeHash h = hash_eye(frame_view, eye_rect(geometry.packing, geometry.packed, e));
          h.frame = frames_out;
          h.eye = geometry.info.eye_source[e];
          h.pts = pts;
          if (recorder.is_open()) SR_RETURN_IF_ERROR(recorder.add(h));
          if (verifier.is_open()) SR_RETURN_IF_ERROR(verifier.check(h));
        }
      }
      // After a size change the source no longer has the size the sink's
      // "original" view was opened with: that view goes (display only).
      const Image420* original = nullptr;
      sr_picture source{};
      if (sr_source_picture(ctx, &source) == SR_OK && source.width == sink_settings.original_size.width &&
          source.height == sink_settings.original_size.height) {
        view_of(source, &original_view);
        original = &original_view;
      }
      SR_RETURN_IF_ERROR(sink->write_video(frame_view, original, pts));
      if (exporter.is_open()) {
        platform::ProjectScope scope;
        sr_mesh meshes[2];
        SR_RETURN_IF_ERROR(context.status(sr_frame_mesh(ctx, 0, &meshes[0])));
        SR_RETURN_IF_ERROR(context.status(sr_frame_mesh(ctx, geometry.info.eyes - 1, &meshes[1])));
        const float* significance[2] = {nullptr, nullptr};
        for (int e = 0; e < geometry.info.eyes && export_significance; ++e) {
          SR_RETURN_IF_ERROR(
              context.status(sr_frame_significance(ctx, e, exporter.significance_buffer(e), exporter.quads())));
          significance[e] = exporter.significance_buffer(e);
        }
        SR_RETURN_IF_ERROR(exporter.write_frame(frames_out, pts, meshes, geometry.info.eye_source, geometry.info.eyes,
                                                significance));
      }
      const double video_end_seconds = pts * video_tb + frame_seconds;
      SR_RETURN_IF_ERROR(copy_audio(video_end_seconds + sink->audio_lead_seconds()));
      clock.output += platform::monotonic_seconds() - t0;
      if (frames_out == kRssCheckpointFrame) {
        peak_rss_at_checkpoint = platform::peak_rss_mib();
        heap_at_checkpoint = platform::heap_stats();  // no allocation: mallinfo2 reads the arenas
      }
      if (frames_out == platform::fault_plan().signal_after_frame) std::raise(platform::fault_plan().signal);
      ++frames_out;
      progress.update(frames_out, platform::monotonic_seconds() - start, false);
    }
    return Status::ok();
  };

  // The stream changed frame size or stereo layout (readers[0] reports it;
  // two eye files are fitted instead). What was held goes out under the old
  // source; then the retargeter and the decode ring are reopened for the new
  // one, and the output keeps its size and target. When the reopen cannot be
  // done (the new size is not a valid frame of the layout, the pools would
  // exceed --max-memory, --export-warp describes one source size, a change
  // between mono and stereo), the old state stays: this and every later
  // frame is fitted into the old size and unpacked in the old layout.
  int64_t reopened = 0, layout_changes = 0;
  std::string refused_why, layout_refused;
  auto reopen_for_change = [&]() -> Status {
    const Size old_size = readers[0].info().size, new_size = readers[0].pending_size();
    const StereoLayout new_layout = follow_layout ? readers[0].pending_layout() : layout;
    const bool size_changed = !(new_size == old_size), layout_changed = new_layout != layout;
    SR_RETURN_IF_ERROR(context.status(sr_flush(ctx)));
    SR_RETURN_IF_ERROR(drain_output());
    EyeGeometry eye;
    Status s = eye_geometry(new_layout, new_size, &eye);
    const bool same_eye = s.is_ok() && eye.stored == source_eye.stored && eye.display == source_eye.display;
    if (s.is_ok() && exporter.is_open() && !same_eye) s = unsupported("--export-warp describes one source size");
    if (s.is_ok() && (new_layout == StereoLayout::kMono) != (layout == StereoLayout::kMono))
      s = unsupported(std::string("a change between mono and stereo (") + stereo_layout_name(layout) + " to " +
                      stereo_layout_name(new_layout) + ")");
    if (s.is_ok() && cl.max_memory_mib > 0) {
      const double mib =
          static_cast<double>(decode.pool_bytes_for(new_size) +
                              sr_pool_bytes_for_source(ctx, eye.stored.width, eye.stored.height)) /
          (1024.0 * 1024.0);
      if (mib > cl.max_memory_mib) {
        char text[160];
        std::snprintf(text, sizeof(text), "the frame pools would need %.1f MiB, over --max-memory %d MiB", mib,
                      cl.max_memory_mib);
        s = Status(StatusCode::kNoMemory, text);
      }
    }
    if (s.is_ok() && !same_eye)
      s = context.status(
          sr_change_source(ctx, eye.stored.width, eye.stored.height, eye.display.width, eye.display.height));
    if (s.is_ok()) {
      if (size_changed) {
        readers[0].accept_new_size();
        ++reopened;
      }
      if (layout_changed) {
        readers[0].accept_new_layout();
        layout = new_layout;
        ++layout_changes;
      }
      source_eye = eye;
      // Flushed: take input again (sr_change_source did that for a new eye).
      // It also gives back the frame last received, which a lending decode
      // stage needs before it resumes.
      if (same_eye) sr_reset(ctx);
    } else {
      if (size_changed) {
        readers[0].fit_new_size();
        if (refused_why.empty()) refused_why = s.message();
      }
      if (layout_changed) {
        readers[0].keep_layout();
        layout_refused = std::string("the stereo layout changed mid-stream to ") + stereo_layout_name(new_layout) +
                         "; kept " + stereo_layout_name(layout) + " (no reopen: " + s.message() + ")";
      }
      sr_reset(ctx);  // flushed: take input again, under the old source
    }
    return decode.resume();
  };

  // Why the input loop ended before the input did: a signal, the user's quit
  // key, or an error. The frames held are still drained and the output is
  // finalised, so a file keeps everything written up to that point.
  int stop_signal = 0;
  bool user_quit = false;
  Status loop_error;
  // With two threads the decoded frame is copied into the context's input
  // pictures on a thread of its own while this one writes out a frame: the
  // copy (6 MB a frame at 1080p sbs, into the cold ring) was 3% of the CPU,
  // on this thread, which is the busiest. The lent pictures stay valid
  // across sr_receive_frame until sr_commit_input.
  struct InputCopy {
    const DecodeStage::Frame* decoded = nullptr;
    Image420 left, right;
  } input_copy;
  auto copy_input = [&] {
    const DecodeStage::Frame& d = *input_copy.decoded;
    if (two_files) {
      copy_rect(d.image[0], ImageRect{0, 0, info.size.width, info.size.height}, input_copy.left);
      copy_rect(d.image[1], ImageRect{0, 0, info.size.width, info.size.height}, input_copy.right);
    } else {
      unpack_eyes(d.image[0], layout, input_copy.left,
                  layout == StereoLayout::kMono ? input_copy.left : input_copy.right);
    }
  };
  const bool copy_beside = cl.threads >= 2 && !lend;
  SequenceWorker input_copier;
  if (copy_beside) SR_RETURN_IF_ERROR(input_copier.start("sr-input-copy", [&](int64_t) { copy_input(); }));
  // A lending run: the decoded frame waiting for room in the retargeter.
  const DecodeStage::Frame* lent = nullptr;
  // The eyes of a decoded frame as pictures of the C interface: views.
  auto eye_pictures = [&](const DecodeStage::Frame& d, sr_picture* left, sr_picture* right) {
    auto view = [](const Image420& image, const ImageRect& r, sr_picture* out) {
      for (int p = 0; p < Image420::kPlanes; ++p) {
        const int shift = p == 0 ? 0 : 1;  // as copy_rect: chroma from (x >> 1, y >> 1)
        const std::ptrdiff_t offset = static_cast<std::ptrdiff_t>(r.y >> shift) * image.stride(p) + (r.x >> shift);
        out->data[p] = const_cast<uint8_t*>(image.data(p)) + offset;
        out->stride[p] = image.stride(p);
      }
      out->width = r.width;
      out->height = r.height;
      out->pts = 0;
    };
    const Size packed{d.image[0].width(), d.image[0].height()};
    if (two_files) {
      view(d.image[0], ImageRect{0, 0, packed.width, packed.height}, left);
      view(d.image[1], ImageRect{0, 0, packed.width, packed.height}, right);
    } else {
      view(d.image[0], eye_rect(layout, packed, 0), left);
      if (layout != StereoLayout::kMono) view(d.image[0], eye_rect(layout, packed, 1), right);
    }
    left->pts = d.pts;
  };
  // One step of a lending run: decode a frame (unless one waits), lend it.
  auto lend_input = [&]() -> Status {
    if (!lent) {
      const double t0 = platform::monotonic_seconds();
      Status s;
      {
        platform::ProjectScope scope;
        s = decode.next(&lent);
      }
      clock.decode += platform::monotonic_seconds() - t0;
      if (!s.is_ok()) {
        lent = nullptr;
        if (s.code() == StatusCode::kReconfigure) return reopen_for_change();
        if (s.is_again()) return Status::ok();  // a stop request while waiting for the decoder
        if (s.is_eof()) {
          input_done = true;
          return Status::ok();
        }
        return s;
      }
    }
    sr_picture left_picture{}, right_picture{};
    eye_pictures(*lent, &left_picture, &right_picture);
    int rc;
    {
      platform::ProjectScope scope;
      rc = sr_send_frame_borrowed(ctx, &left_picture, settings.eyes == 2 ? &right_picture : nullptr,
                                  &DecodeStage::release_frame, const_cast<DecodeStage::Frame*>(lent));
    }
    if (rc == SR_EAGAIN) return drain_output(1);  // full: the same frame again after
    // Refused pictures were not taken: they go back here.
    if (rc == SR_EINVAL) DecodeStage::release_frame(const_cast<DecodeStage::Frame*>(lent));
    lent = nullptr;
    SR_RETURN_IF_ERROR(context.status(rc));
    return drain_output(1);
  };
  auto run_input = [&]() -> Status {
  while (!input_done) {
    if ((stop_signal = platform::stop_signal()) != 0) return Status::ok();
    if ((user_quit = sink->quit_requested())) return Status::ok();
    if (cl.aspect_from_display)
      SR_RETURN_IF_ERROR(follow_display(*sink, source_eye.display, &display_wanted, context));
    if (lend) {
      SR_RETURN_IF_ERROR(lend_input());
      continue;
    }
    sr_picture left_picture{}, right_picture{};
    Status s = context.status(sr_input_pictures(ctx, &left_picture, &right_picture));
    if (s.is_again()) {
      SR_RETURN_IF_ERROR(drain_output(1));
      continue;
    }
    SR_RETURN_IF_ERROR(s);
    const double t0 = platform::monotonic_seconds();
    const DecodeStage::Frame* decoded = nullptr;
    s = decode.next(&decoded);
    int64_t pts = 0;
    Status drained;
    if (s.is_ok()) {
      {
        platform::ProjectScope scope;
        pts = decoded->pts;
        input_copy.decoded = decoded;
        view_of(left_picture, &input_copy.left);
        if (settings.eyes == 2) view_of(right_picture, &input_copy.right);
        if (copy_beside) input_copier.post();
        else copy_input();
      }
      clock.decode += platform::monotonic_seconds() - t0;
      if (copy_beside) {
        // Outside the scope: the sink's libav calls are not project code.
        drained = drain_output(1);  // no return before the wait: the copy uses the views
        const double t1 = platform::monotonic_seconds();
        input_copier.wait_for(input_copier.posted() - 1);
        clock.decode += platform::monotonic_seconds() - t1;
      }
      platform::ProjectScope scope;
      decode.release();
    } else {
      clock.decode += platform::monotonic_seconds() - t0;
    }
    SR_RETURN_IF_ERROR(drained);
    if (s.code() == StatusCode::kReconfigure) {
      SR_RETURN_IF_ERROR(reopen_for_change());
      continue;
    }
    if (s.is_again()) continue;  // a stop request while waiting for the decoder
    if (s.is_eof()) {
      input_done = true;
      break;
    }
    SR_RETURN_IF_ERROR(s);
    SR_RETURN_IF_ERROR(context.status(sr_commit_input(ctx, pts)));
    if (!copy_beside) SR_RETURN_IF_ERROR(drain_output(1));
  }
  return Status::ok();
  };
  loop_error = run_input();
  if (!loop_error.is_ok() && frames_out == 0) return loop_error;
  if (user_quit) {
    // The viewer is gone: nothing held is worth showing.
    decode.stop();
    sink_guard.done = true;
    return sink->close();
  }
  if (Status s = context.status(sr_flush(ctx)); !s.is_ok() && loop_error.is_ok()) loop_error = s;
  if (loop_error.is_ok() || loop_error.code() != StatusCode::kIoError)
    if (Status s = drain_output(); !s.is_ok() && loop_error.is_ok()) loop_error = s;
  if (!loop_error.is_ok() || stop_signal != 0) {
    // Keep what was written: finalise the output (a file gets its trailer
    // and its final name), then report why the run ended early.
    decode.stop();
    std::string why = stop_signal != 0 ? std::string("interrupted by ") + platform::signal_name(stop_signal)
                                       : loop_error.message();
    const bool named_file = cl.output_kind == OutputKind::kFile && cl.output != "-";
    if (frames_out == 0) {
      // A container with no frame is not a playable file: leave none.
      if (named_file) why += "; no frame was written, so there is no '" + cl.output + "'";
    } else {
      sink_guard.done = true;
      const Status closed = sink->close();
      if (named_file)
        why += closed.is_ok() ? "; '" + cl.output + "' holds its first " + std::to_string(frames_out) + " frames"
                              : "; could not finalise '" + cl.output + "': " + closed.message();
    }
    return Status(loop_error.is_ok() ? StatusCode::kCancelled : loop_error.code(), why);
  }
  // Steady state ends with the input; flushing the encoders may allocate.
  const int64_t steady_state_allocations = platform::alloc_counter_count();
  platform::alloc_counter_disarm();
  if (verifier.is_open()) SR_RETURN_IF_ERROR(verifier.finish());
  SR_RETURN_IF_ERROR(recorder.close());
  if (frames_out == 0) return invalid_argument("'" + cl.inputs[0] + "' holds no video frame that decodes");
  // The audio after the last video frame.
  while (!decode.audio_complete()) SR_RETURN_IF_ERROR(copy_audio(kAllAudio));
  SR_RETURN_IF_ERROR(copy_audio(kAllAudio));
  decode.stop();
  if (decode.right_ended_first()) warn("the right input ended before the left one; stopped there");
  {
    const double t0 = platform::monotonic_seconds();
    sink_guard.done = true;
    heap_at_last_frame = platform::heap_stats();
    SR_RETURN_IF_ERROR(sink->close());
    clock.output += platform::monotonic_seconds() - t0;
  }
  SR_RETURN_IF_ERROR(exporter.close());
  const double wall = platform::monotonic_seconds() - start;
  progress.update(frames_out, wall, true);
  int64_t decode_errors = 0, refitted_frames = 0;
  for (int i = 0; i < (two_files ? 2 : 1); ++i) {
    decode_errors += readers[i].decode_errors();
    refitted_frames += readers[i].refitted_frames();
  }
  if (decode_errors > 0)
    warn(std::to_string(decode_errors) + " packets or frames failed to decode and were skipped (timestamps kept)");
  if (reopened > 0)
    warn("the frame size changed " + std::to_string(reopened) + " time(s) mid-stream; reopened for each");
  if (layout_changes > 0)
    warn("the stereo layout changed " + std::to_string(layout_changes) + " time(s) mid-stream (to " +
         stereo_layout_name(layout) + " last); reopened for each");
  if (!layout_refused.empty()) warn(layout_refused);
  if (refitted_frames > 0)
    warn(std::to_string(refitted_frames) + " frames changed size mid-stream and were fitted into " +
         size_text(info.size) +
         (refused_why.empty() ? std::string() : " (no reopen: " + refused_why + ")"));
  if (readers[0].dropped_audio_packets() > 0)
    warn(std::to_string(readers[0].dropped_audio_packets()) + " audio packets were dropped");
  if (readers[0].restamped_audio() > 0)
    warn("the audio timestamps stepped back " + std::to_string(readers[0].restamped_audio()) +
         " time(s); the audio after each step was shifted to follow on");

  if (!cl.stats_json.empty()) {
    sr_stats rs;
    sr_get_stats(ctx, &rs);
    const double per_frame = 1000.0 / static_cast<double>(frames_out);
    nlohmann::json stats;
    stats["frames"] = frames_out;
    stats["wall_s"] = wall;
    stats["fps"] = wall > 0 ? frames_out / wall : 0.0;
    stats["stage_ms_per_frame"] = {{"decode", clock.decode * per_frame},
                                   {"analysis", rs.analysis_seconds * per_frame},
                                   {"solve", rs.solve_seconds * per_frame},
                                   {"render", rs.render_seconds * per_frame},
                                   {"output", clock.output * per_frame}};
    stats["peak_rss_mib"] = platform::peak_rss_mib();
    if (peak_rss_at_checkpoint >= 0) stats["peak_rss_mib_at_frame_300"] = peak_rss_at_checkpoint;
    // The C library's heap at frame 300 and after the last frame (before the
    // outputs close): an RSS growth with no growth in use is fragmentation
    // (platform::configure_heap_for_streaming).
    auto heap_json = [](const platform::HeapStats& h) {
      return nlohmann::json{{"arena_mib", h.arena_mib}, {"in_use_mib", h.in_use_mib}, {"free_mib", h.free_mib}};
    };
    if (peak_rss_at_checkpoint >= 0) stats["heap_at_frame_300"] = heap_json(heap_at_checkpoint);
    stats["heap_at_last_frame"] = heap_json(heap_at_last_frame);
    stats["pool_mib"] = pool_mib;
    stats["method"] = cl.method;
    stats["latency_frames"] = sr_latency_frames(ctx);
    stats["input"] = {{"size", {first_input_size.width, first_input_size.height}},
                      {"eye_size", {source_eye.display.width, source_eye.display.height}},
                      {"layout", two_files ? "two-files" : stereo_layout_name(layout)},
                      {"fps", info.frame_rate.to_double()},
                      {"decode_errors", decode_errors},
                      {"refitted_frames", refitted_frames},
                      {"reopened", reopened},
                      {"layout_changes", layout_changes},
                      {"restamped_audio", readers[0].restamped_audio()},
                      {"frame_rate", {info.frame_rate.num, info.frame_rate.den}}};
    stats["output"] = {{"size", {geometry.packed.width, geometry.packed.height}},
                       {"eye_size", {geometry.eye_display.width, geometry.eye_display.height}},
                       {"layout", geometry.info.anaglyph ? out_layout_name(cl.out_layout)
                                  : geometry.packing != StereoLayout::kMono ? stereo_layout_name(geometry.packing)
                                  : geometry.info.eye_source[0] == 0      ? "left"
                                                                          : "right"}};
    stats["render"] = {{"uncovered_pixels", rs.uncovered_pixels}};
    stats["scene_cuts"] = rs.scene_cuts;
    if (is_warp_method(*method)) {
      const double windows = static_cast<double>(std::max<int64_t>(1, rs.windows));
      stats["analysis"] = {{"regions_per_frame", static_cast<double>(rs.regions_total) / frames_out},
                           {"fallback_windows", rs.degenerate_windows},
                           {"degenerate_frames_uniform", rs.degenerate_frames_uniform},
                           {"degenerate_frames_filled", rs.degenerate_frames_filled}};
      stats["solver"] = {{"windows", rs.windows},
                         {"iterations_mean", rs.iterations_total / windows},
                         {"iterations_max", rs.iterations_max},
                         {"residual_max", rs.residual_max},
                         {"fallback_windows", rs.fallback_windows},
                         {"fallback_no_convergence", rs.nonconverged_windows},
                         {"fallback_nan", rs.nan_windows},
                         {"fallback_fold", rs.fold_windows},
                         {"fallback_coverage", rs.coverage_windows},
                         {"fallback_degenerate", rs.degenerate_windows},
                         {"fold_repairs", rs.fold_repairs},
                         {"fold_spreads", rs.fold_spreads},
                         {"fold_spread_px_max", rs.fold_spread_px_max},
                         {"coverage_repairs", rs.coverage_repairs}};
      if (cl.solver_check) stats["solver"]["error_px_max"] = rs.error_px_max;
      nlohmann::json records = nlohmann::json::array();
      for (int i = 0; i < rs.fallback_records_kept; ++i)
        records.push_back({{"first_frame", rs.fallback_records[i].first_frame},
                           {"frames", rs.fallback_records[i].frames},
                           {"reason", rs.fallback_records[i].reason}});
      stats["solver"]["fallback_list"] = std::move(records);
    }
    // Counted from frame kWarmupFrames to the end of the input (platform/alloc_counter.h).
    stats["steady_state_allocations"] = steady_state_allocations;
    stats["allocation_counting"] = platform::alloc_counter_counts_malloc() ? "operator new and malloc"
                                                                            : "operator new";
    SR_RETURN_IF_ERROR(write_stats_json(cl.stats_json, stats));
  }
  return Status::ok();
}

}  // namespace

// Our strings, vectors and pools allocate with operator new, which throws
// std::bad_alloc when memory runs out; escaping, it would abort the program
// (tests/fuzz: fuzz_pipeline_allocfail). Unwinding has run every destructor
// (readers, writer and its partial file, the decode thread's join), so
// exhaustion ends the run as any other error. "out of memory" fits
// std::string's inline buffer: building this Status allocates nothing.
Status run_file_pipeline(const CommandLine& cl) {
  try {
    return run_file_pipeline_throwing(cl);
  } catch (const std::bad_alloc&) {
    return Status(StatusCode::kNoMemory, "out of memory");
  }
}

}  // namespace sr
