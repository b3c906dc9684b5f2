#include "runtime/file_pipeline.h"

#include <cmath>
#include <cstdio>
#include <fstream>

extern "C" {
#include <libavcodec/packet.h>
}
#include <nlohmann/json.hpp>

#include "io/video_reader.h"
#include "io/video_writer.h"
#include "platform/alloc_counter.h"
#include "platform/process_stats.h"
#include "runtime/decode_stage.h"
#include "runtime/frame_hash.h"
#include "runtime/retargeter.h"
#include "runtime/warp_export.h"

namespace sr {

namespace {

void warn(const std::string& message) { std::fprintf(stderr, "stereoretarget: warning: %s\n", message.c_str()); }

std::string size_text(Size s) { return std::to_string(s.width) + "x" + std::to_string(s.height); }

// Frames after which the pipeline is in its steady state: every pool has
// been touched and the encoder has seen its first frames.
constexpr int64_t kWarmupFrames = 2;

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

}  // namespace

Status run_file_pipeline(const CommandLine& cl) {
  const double start = platform::monotonic_seconds();
  const bool two_files = cl.inputs.size() == 2;

  // --- inputs
  VideoReader readers[2];
  SR_RETURN_IF_ERROR(readers[0].open(cl.inputs[0], cl.threads));
  const VideoStreamInfo& info = readers[0].info();
  StereoLayout layout = StereoLayout::kMono;
  if (two_files) {
    SR_RETURN_IF_ERROR(readers[1].open(cl.inputs[1], cl.threads));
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
  EyeGeometry source_eye;
  SR_RETURN_IF_ERROR(eye_geometry(layout, info.size, &source_eye));

  // --- target and method
  Size target = cl.size;
  if (cl.aspect_w > 0) SR_RETURN_IF_ERROR(target_size_from_aspect(source_eye.display, cl.aspect_w, cl.aspect_h, &target));
  const std::optional<Method> method = parse_method(cl.method);
  if (!method)
    return invalid_argument("unknown --method '" + cl.method +
                            "' (floating, fixed, linear, crop, letterbox, nonlinear, widezoom)");

  RetargetSettings settings;
  settings.eyes = two_files || layout != StereoLayout::kMono ? 2 : 1;
  settings.source_eye = source_eye;
  settings.target_eye_display = target;
  settings.method = *method;
  settings.out_layout = cl.out_layout;
  settings.same_layout = two_files ? StereoLayout::kSbs : layout;
  settings.frame_rate = info.frame_rate.to_double();
  settings.solver_cold = cl.solver_cold;
  settings.solver_check = cl.solver_check;
  settings.protect = cl.protect;
  settings.debug_dir = cl.debug_dir;
  settings.debug_every = cl.debug_every;
  Retargeter retargeter;
  SR_RETURN_IF_ERROR(retargeter.open(settings));
  const OutputGeometry& geometry = retargeter.output_geometry();

  // --- outputs
  WriterSettings ws;
  ws.path = cl.output;
  ws.size = geometry.packed;
  ws.frame_rate = info.frame_rate;
  ws.time_base = info.time_base;
  ws.layout = geometry.packing;
  ws.crf = cl.crf;
  ws.encode_threads = cl.threads;
  ws.audio_copy = readers[0].audio_parameters();
  ws.audio_copy_time_base = readers[0].audio_time_base();
  VideoWriter writer;
  SR_RETURN_IF_ERROR(writer.open(ws));
  WarpExporter exporter;
  if (!cl.export_warp.empty())
    SR_RETURN_IF_ERROR(exporter.open(cl.export_warp, cl.method, source_eye.display, geometry.eye.display,
                                     retargeter.mesh(0).cols, retargeter.mesh(0).rows, geometry.eyes));
  FrameRecorder recorder;
  FrameVerifier verifier;
  const std::string hash_header = "output " + size_text(geometry.packed) + " " + stereo_layout_name(geometry.packing) +
                                  " eye " + size_text(geometry.eye.stored) + " method " + cl.method;
  if (!cl.record.empty()) SR_RETURN_IF_ERROR(recorder.open(cl.record, hash_header));
  if (!cl.verify.empty()) SR_RETURN_IF_ERROR(verifier.open(cl.verify));
  AVPacket* audio_packet = av_packet_alloc();
  if (!audio_packet) return Status(StatusCode::kNoMemory, "out of memory");
  struct PacketFree {
    AVPacket** p;
    ~PacketFree() { av_packet_free(p); }
  } packet_free{&audio_packet};

  // With two threads or more, decoding runs on a thread of its own.
  DecodeStage decode;
  SR_RETURN_IF_ERROR(decode.open(readers, two_files ? 2 : 1, cl.threads >= 2));
  const double pool_mib = static_cast<double>(retargeter.pool_bytes() + decode.pool_bytes()) / (1024.0 * 1024.0);
  if (cl.max_memory_mib > 0 && pool_mib > cl.max_memory_mib) {
    char text[160];
    std::snprintf(text, sizeof(text), "the frame pools need %.1f MiB, over --max-memory %d MiB", pool_mib,
                  cl.max_memory_mib);
    return Status(StatusCode::kNoMemory, text);
  }

  StageClock clock;
  Progress progress(!cl.quiet && platform::is_terminal(2), info.frame_count);
  int64_t frames_out = 0;
  bool input_done = false;
  auto copy_audio = [&]() -> Status {
    for (;;) {
      const Status s = decode.next_audio_packet(audio_packet);
      if (s.is_again()) return Status::ok();
      SR_RETURN_IF_ERROR(s);
      SR_RETURN_IF_ERROR(writer.write_audio_packet(audio_packet));
    }
  };
  auto drain_output = [&]() -> Status {
    for (;;) {
      const Image420* frame = nullptr;
      int64_t pts = 0;
      Status s;
      {
        platform::ProjectScope scope;
        s = retargeter.pull(&frame, &pts);
      }
      if (s.is_again() || s.is_eof()) return Status::ok();
      SR_RETURN_IF_ERROR(s);
      const double t0 = platform::monotonic_seconds();
      if (frames_out == kWarmupFrames) platform::alloc_counter_arm();
      if (recorder.is_open() || verifier.is_open()) {
        platform::ProjectScope scope;
        for (int e = 0; e < (geometry.anaglyph ? 1 : geometry.eyes); ++e) {
          EyeHash h = hash_eye(*frame, eye_rect(geometry.packing, geometry.packed, e));
          h.frame = frames_out;
          h.eye = geometry.eye_source[e];
          h.pts = pts;
          if (recorder.is_open()) SR_RETURN_IF_ERROR(recorder.add(h));
          if (verifier.is_open()) SR_RETURN_IF_ERROR(verifier.check(h));
        }
      }
      SR_RETURN_IF_ERROR(writer.write_video(*frame, pts));
      if (exporter.is_open()) {
        platform::ProjectScope scope;
        const WarpMesh* meshes[2] = {&retargeter.mesh(0), &retargeter.mesh(geometry.eyes - 1)};
        SR_RETURN_IF_ERROR(exporter.write_frame(frames_out, pts, meshes, geometry.eye_source.data(), geometry.eyes));
      }
      SR_RETURN_IF_ERROR(copy_audio());
      clock.output += platform::monotonic_seconds() - t0;
      ++frames_out;
      progress.update(frames_out, platform::monotonic_seconds() - start, false);
    }
  };

  while (!input_done) {
    Image420 *left = nullptr, *right = nullptr;
    Status s = retargeter.input_slot(&left, &right);
    if (s.is_again()) {
      SR_RETURN_IF_ERROR(drain_output());
      continue;
    }
    SR_RETURN_IF_ERROR(s);
    const double t0 = platform::monotonic_seconds();
    const DecodeStage::Frame* decoded = nullptr;
    s = decode.next(&decoded);
    int64_t pts = 0;
    if (s.is_ok()) {
      platform::ProjectScope scope;
      pts = decoded->pts;
      if (two_files) {
        copy_rect(decoded->image[0], ImageRect{0, 0, info.size.width, info.size.height}, *left);
        copy_rect(decoded->image[1], ImageRect{0, 0, info.size.width, info.size.height}, *right);
      } else {
        unpack_eyes(decoded->image[0], layout, *left, layout == StereoLayout::kMono ? *left : *right);
      }
      decode.release();
    }
    clock.decode += platform::monotonic_seconds() - t0;
    if (s.is_eof()) {
      input_done = true;
      break;
    }
    SR_RETURN_IF_ERROR(s);
    SR_RETURN_IF_ERROR(retargeter.commit_input(pts));
    SR_RETURN_IF_ERROR(drain_output());
  }
  SR_RETURN_IF_ERROR(retargeter.flush());
  SR_RETURN_IF_ERROR(drain_output());
  // Steady state ends with the input; flushing the encoders may allocate.
  const int64_t steady_state_allocations = platform::alloc_counter_count();
  platform::alloc_counter_disarm();
  if (verifier.is_open()) SR_RETURN_IF_ERROR(verifier.finish());
  SR_RETURN_IF_ERROR(recorder.close());
  if (frames_out == 0) return invalid_argument("'" + cl.inputs[0] + "' holds no video frame that decodes");
  // The audio after the last video frame.
  while (!decode.audio_complete()) SR_RETURN_IF_ERROR(copy_audio());
  SR_RETURN_IF_ERROR(copy_audio());
  decode.stop();
  if (decode.right_ended_first()) warn("the right input ended before the left one; stopped there");
  {
    const double t0 = platform::monotonic_seconds();
    SR_RETURN_IF_ERROR(writer.close());
    clock.output += platform::monotonic_seconds() - t0;
  }
  SR_RETURN_IF_ERROR(exporter.close());
  const double wall = platform::monotonic_seconds() - start;
  progress.update(frames_out, wall, true);
  if (readers[0].dropped_audio_packets() > 0)
    warn(std::to_string(readers[0].dropped_audio_packets()) + " audio packets were dropped");

  if (!cl.stats_json.empty()) {
    const RetargetStats& rs = retargeter.stats();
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
    stats["pool_mib"] = pool_mib;
    stats["method"] = cl.method;
    stats["latency_frames"] = retargeter.latency_frames();
    stats["input"] = {{"size", {info.size.width, info.size.height}},
                      {"eye_size", {source_eye.display.width, source_eye.display.height}},
                      {"layout", two_files ? "two-files" : stereo_layout_name(layout)},
                      {"fps", info.frame_rate.to_double()},
                      {"frame_rate", {info.frame_rate.num, info.frame_rate.den}}};
    stats["output"] = {{"size", {geometry.packed.width, geometry.packed.height}},
                       {"eye_size", {geometry.eye.display.width, geometry.eye.display.height}},
                       {"layout", geometry.anaglyph ? out_layout_name(cl.out_layout)
                                  : geometry.packing != StereoLayout::kMono ? stereo_layout_name(geometry.packing)
                                  : geometry.eye_source[0] == 0           ? "left"
                                                                          : "right"}};
    stats["render"] = {{"uncovered_pixels", rs.uncovered_pixels}};
    stats["scene_cuts"] = rs.scene_cuts;
    if (is_warp_method(*method)) {
      const double windows = static_cast<double>(std::max<int64_t>(1, rs.windows));
      stats["analysis"] = {{"regions_per_frame", static_cast<double>(rs.regions_total) / frames_out},
                           {"fallback_windows", rs.degenerate_windows}};
      stats["solver"] = {{"windows", rs.windows},
                         {"iterations_mean", rs.iterations_total / windows},
                         {"iterations_max", rs.iterations_max},
                         {"residual_max", rs.residual_max},
                         {"fallback_windows", rs.fallback_windows},
                         {"fold_repairs", rs.fold_repairs},
                         {"coverage_repairs", rs.coverage_repairs}};
      if (cl.solver_check) stats["solver"]["error_px_max"] = rs.error_px_max;
    }
    // Counted from frame kWarmupFrames to the end of the input (platform/alloc_counter.h).
    stats["steady_state_allocations"] = steady_state_allocations;
    stats["allocation_counting"] = platform::alloc_counter_counts_malloc() ? "operator new and malloc"
                                                                            : "operator new";
    SR_RETURN_IF_ERROR(write_stats_json(cl.stats_json, stats));
  }
  return Status::ok();
}

}  // namespace sr
