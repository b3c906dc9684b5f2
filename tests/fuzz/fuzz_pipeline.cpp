// libFuzzer target: the whole pipeline (sr::run_file_pipeline: demux,
// decode, unpack, retarget, render, encode, mux) on a small mutated clip.
//
// Input: an 8-byte header, then the clip's bytes.
//   byte 0  method      linear floating fixed crop letterbox nonlinear widezoom, then
//                       baselines only (mod 16: kMethods)
//   byte 1  out layout  same sbs sbs-half tab tab-half left right anaglyph anaglyph-dubois (mod 9)
//   byte 2  target      --aspect 4:3 16:9 21:9 1:1 9:16 2.39:1, --size 64x48 48x64 (mod 8)
//   byte 3  in layout   auto sbs sbs-half tab tab-half mono (mod 8; 6, 7 are auto)
//   byte 4  bit 0: output .nut (else .y4m); bit 1: --threads 2; bit 2: the warps
//           run on an 8x4 grid (--grid 8x4), so they may take longer clips
//   byte 5-6            fuzz_pipeline_allocfail: which allocation fails (little endian, 0 = none)
//   byte 7  bit 0       fuzz_pipeline_allocfail: every allocation after it fails too
// The clip goes to a memfd read through /proc/self/fd/N; the output to
// $SR_FUZZ_SCRATCH (default /dev/shm), removed after each run. Any Status
// is a valid outcome; a crash, a sanitizer report, a leak, an escaping
// exception, a timeout or a broken output contract (below) is a bug.
//
// Caps, enforced here because the pipeline has no option for them (see
// docs/FUZZING.md): the clip is pre-probed with libavformat and refused
// (return -1: not added to the corpus) unless its video streams are at most
// kMaxSide pixels on each side and its best video stream has at most
// kMaxVideoPackets packets (kMaxWarpVideoPackets for the warps); libav
// allocations are capped at kMaxAllocBytes (av_max_alloc), so a mutated
// header that announces a huge frame fails in libav with ENOMEM instead of
// exhausting memory in a decoder's probe.
#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <string>
#include <vector>

extern "C" {
#include <libavformat/avformat.h>
#include <libavutil/log.h>
#include <libavutil/mem.h>
}

#include "runtime/file_pipeline.h"
#include "runtime/options.h"

#if SR_FUZZ_ALLOC_FAIL
#include "tests/fuzz/alloc_fail.h"
#endif

namespace {

constexpr std::size_t kHeaderBytes = 8;
constexpr int kMaxSide = 256;
constexpr int kMaxVideoPackets = 8;
// The warps solve a grid of 576 cells per frame whatever the frame size
// (default_grid); under the sanitizers that is seconds per frame, so their
// clips are shorter, unless the header asks for the 8x4 grid (32 cells).
// Either way they run with --window 6 --stride 3, so that a clip of a few
// frames still slides the window (warm starts, emitted-frame ties).
constexpr int kMaxWarpVideoPackets = 3;
constexpr int kMaxSmallGridWarpVideoPackets = 8;
// Packets of all streams the pre-probe reads before it gives up (audio-heavy
// clips): bounds the probe's own work.
constexpr int kMaxProbePackets = 256;
constexpr std::size_t kMaxAllocBytes = 16u << 20;

// The warps (floating, fixed) cost about a hundred times a baseline under the
// sanitizers (a window solve per clip), so they get 2 of the 16 entries: the
// demux, decode and render paths see many more inputs in the same time.
const char* const kMethods[] = {"linear", "floating", "fixed", "crop", "letterbox", "nonlinear", "widezoom", "linear",
                                "crop", "letterbox", "nonlinear", "widezoom", "linear", "crop", "letterbox", "nonlinear"};
const char* const kOutLayouts[] = {"same", "sbs", "sbs-half", "tab", "tab-half", "left", "right", "anaglyph", "anaglyph-dubois"};
const char* const kTargets[][2] = {{"--aspect", "4:3"},  {"--aspect", "16:9"},   {"--aspect", "21:9"},
                                   {"--aspect", "1:1"},  {"--aspect", "9:16"},   {"--aspect", "2.39:1"},
                                   {"--size", "64x48"},  {"--size", "48x64"}};
const char* const kInLayouts[] = {"auto", "sbs", "sbs-half", "tab", "tab-half", "mono", "auto", "auto"};

// True when the clip at `path` fits the caps. Reads with the same libav the
// pipeline uses, so what it refuses is what would have been too big there.
bool within_caps(const std::string& path, int max_video_packets) {
  AVFormatContext* fc = nullptr;
  if (avformat_open_input(&fc, path.c_str(), nullptr, nullptr) < 0) return true;  // the pipeline's error path
  bool ok = avformat_find_stream_info(fc, nullptr) >= 0;
  for (unsigned i = 0; ok && i < fc->nb_streams; ++i) {
    const AVCodecParameters* par = fc->streams[i]->codecpar;
    if (par->codec_type == AVMEDIA_TYPE_VIDEO) ok = par->width <= kMaxSide && par->height <= kMaxSide;
  }
  const int video = ok ? av_find_best_stream(fc, AVMEDIA_TYPE_VIDEO, -1, -1, nullptr, 0) : -1;
  if (ok && video >= 0) {
    AVPacket* pkt = av_packet_alloc();
    int video_packets = 0;
    for (int n = 0; pkt && ok && n < kMaxProbePackets && av_read_frame(fc, pkt) >= 0; ++n) {
      if (pkt->stream_index == video && ++video_packets > max_video_packets) ok = false;
      av_packet_unref(pkt);
    }
    av_packet_free(&pkt);
  }
  avformat_close_input(&fc);
  return ok;
}

// An anonymous in-memory file holding the clip; closed by the destructor.
class MemoryFile {
 public:
  MemoryFile(const uint8_t* data, std::size_t size) {
    fd_ = memfd_create("sr-fuzz-clip", MFD_CLOEXEC);
    if (fd_ < 0) return;
    std::size_t written = 0;
    while (written < size) {
      const ssize_t n = write(fd_, data + written, size - written);
      if (n <= 0) {
        close(fd_);
        fd_ = -1;
        return;
      }
      written += static_cast<std::size_t>(n);
    }
  }
  ~MemoryFile() {
    if (fd_ >= 0) close(fd_);
  }
  MemoryFile(const MemoryFile&) = delete;
  MemoryFile& operator=(const MemoryFile&) = delete;
  bool ok() const { return fd_ >= 0; }
  std::string path() const { return "/proc/self/fd/" + std::to_string(fd_); }

 private:
  int fd_ = -1;
};

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  av_log_set_level(AV_LOG_QUIET);
  av_max_alloc(kMaxAllocBytes);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  if (size < kHeaderBytes) return -1;
  const uint8_t* h = data;
  MemoryFile clip(data + kHeaderBytes, size - kHeaderBytes);
  if (!clip.ok()) __builtin_trap();  // the machine, not the input: stop loudly
  const std::string method = kMethods[h[0] % 16];
  const bool warp = method == "floating" || method == "fixed";
  const bool small_grid = warp && (h[4] & 4);
  const int max_packets = !warp ? kMaxVideoPackets : small_grid ? kMaxSmallGridWarpVideoPackets : kMaxWarpVideoPackets;
  if (!within_caps(clip.path(), max_packets)) return -1;

  const bool nut = h[4] & 1;
  // SR_FUZZ_SCRATCH: a directory of the caller's (tools/fuzz.sh removes it),
  // so that the output of a run that crashed does not stay behind.
  static const std::string scratch = std::getenv("SR_FUZZ_SCRATCH") ? std::getenv("SR_FUZZ_SCRATCH") : "/dev/shm";
  const std::string output = scratch + "/sr-fuzz-" + std::to_string(getpid()) + (nut ? ".nut" : ".y4m");
  bool threads2 = h[4] & 2;
#if SR_FUZZ_ALLOC_FAIL
  // One thread, so that the N-th allocation is the same one on every replay.
  threads2 = false;
#endif
  const char* const* target = kTargets[h[2] % 8];
  std::vector<const char*> argv = {"stereoretarget", "-i", nullptr, "--method", method.c_str(), "--out-layout",
                                   kOutLayouts[h[1] % 9], target[0], target[1], "--in-layout", kInLayouts[h[3] % 8],
                                   "--threads", threads2 ? "2" : "1", "--quiet", "-o", output.c_str()};
  const std::string input = clip.path();
  argv[2] = input.c_str();
  if (warp) argv.insert(argv.end(), {"--window", "6", "--stride", "3"});
  if (small_grid) argv.insert(argv.end(), {"--grid", "8x4"});
  sr::CommandLine command_line;
  const sr::Status parsed = sr::parse_command_line(static_cast<int>(argv.size()), argv.data(), &command_line);
  if (!parsed.is_ok()) __builtin_trap();  // every header maps to a valid command line

#if SR_FUZZ_ALLOC_FAIL
  const unsigned nth = h[5] | (h[6] << 8);
  // SR_FUZZ_VERBOSE: also the stack of the allocation made to fail.
  sr::fuzz::alloc_fail_trace(std::getenv("SR_FUZZ_VERBOSE") != nullptr);
  sr::fuzz::alloc_fail_arm(nth, h[7] & 1);
  // An exception escaping run_file_pipeline aborts the CLI: a crash, unless
  // SR_FUZZ_CATCH_BAD_ALLOC is set, which does what the fix proposed in
  // docs/FUZZING.md does (std::bad_alloc becomes kNoMemory) so that the
  // malloc-family failure paths can be fuzzed before that fix lands.
  static const bool catch_bad_alloc = std::getenv("SR_FUZZ_CATCH_BAD_ALLOC") != nullptr;
  sr::Status status;
  if (catch_bad_alloc) {
    try {
      status = sr::run_file_pipeline(command_line);
    } catch (const std::bad_alloc&) {
      status = sr::Status(sr::StatusCode::kNoMemory, "out of memory");
    }
  } else {
    status = sr::run_file_pipeline(command_line);
  }
  sr::fuzz::alloc_fail_disarm();
#else
  const sr::Status status = sr::run_file_pipeline(command_line);
#endif
  if (std::getenv("SR_FUZZ_VERBOSE")) {
    std::fprintf(stderr, "fuzz_pipeline: %s -> %s\n", method.c_str(), status.is_ok() ? "ok" : status.message().c_str());
#if SR_FUZZ_ALLOC_FAIL
    std::fprintf(stderr, "fuzz_pipeline: %llu allocations, failure %s\n",
                 static_cast<unsigned long long>(sr::fuzz::alloc_fail_seen()),
                 sr::fuzz::alloc_fail_fired() ? "injected" : "not reached");
#endif
  }
  // An error is one line (the CLI prints it after "stereoretarget: error: ").
  if (!status.is_ok() && (status.message().empty() || status.message().find('\n') != std::string::npos))
    __builtin_trap();
  // The output contract (file_pipeline.cpp): a run that succeeds leaves the
  // file; one that fails after writing frames finalises what it wrote and
  // says so ("... holds its first K frames"); any other failure leaves none.
  const bool kept = !status.is_ok() && status.message().find("' holds its first ") != std::string::npos;
  if ((access(output.c_str(), F_OK) == 0) != (status.is_ok() || kept)) __builtin_trap();
  std::remove(output.c_str());
  std::remove((output + ".partial").c_str());
  return 0;
}
