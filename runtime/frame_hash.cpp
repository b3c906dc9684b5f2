#include "runtime/frame_hash.h"

#include <cerrno>
#include <cinttypes>
#include <cstring>
#include <fstream>

extern "C" {
#include <libavutil/adler32.h>
}

namespace sr {

EyeHash hash_eye(const Image420& image, const ImageRect& rect) {
  EyeHash h;
  AVAdler sum = 1;
  for (int p = 0; p < Image420::kPlanes; ++p) {
    const int shift = p == 0 ? 0 : 1;
    const int x0 = rect.x >> shift, y0 = rect.y >> shift;
    const int w = Image420::plane_width(rect.width, p), rows = Image420::plane_height(rect.height, p);
    for (int r = 0; r < rows; ++r) sum = av_adler32_update(sum, image.row(p, y0 + r) + x0, w);
    h.bytes += static_cast<int64_t>(w) * rows;
  }
  h.adler32 = static_cast<uint32_t>(sum);
  return h;
}

std::string format_hash_line(const EyeHash& h) {
  char line[128];
  std::snprintf(line, sizeof(line), "%" PRId64 ", %s, %" PRId64 ", %" PRId64 ", 0x%08" PRIx32, h.frame,
                h.eye == 0 ? "left" : "right", h.pts, h.bytes, h.adler32);
  return line;
}

FrameRecorder::~FrameRecorder() {
  if (file_) {
    std::fclose(file_);
    std::remove(partial_.c_str());
  }
}

Status FrameRecorder::open(const std::string& path, const std::string& header_line) {
  path_ = path;
  partial_ = path + ".partial";
  file_ = std::fopen(partial_.c_str(), "w");
  if (!file_) return io_error("cannot write '" + path + "': " + std::strerror(errno));
  std::fprintf(file_, "#stereoretarget-framecrc 1\n#%s\n#frame, eye, pts, bytes, adler32\n", header_line.c_str());
  return Status::ok();
}

Status FrameRecorder::add(const EyeHash& h) {
  // Formatted into a stack buffer: no allocation per frame.
  const char* eye = h.eye == 0 ? "left" : "right";
  if (std::fprintf(file_, "%" PRId64 ", %s, %" PRId64 ", %" PRId64 ", 0x%08" PRIx32 "\n", h.frame, eye, h.pts,
                   h.bytes, h.adler32) < 0)
    return io_error("cannot write '" + path_ + "': " + std::strerror(errno));
  return Status::ok();
}

Status FrameRecorder::close() {
  if (!file_) return Status::ok();
  const bool failed = std::fflush(file_) != 0 || std::ferror(file_);
  std::fclose(file_);
  file_ = nullptr;
  if (failed || std::rename(partial_.c_str(), path_.c_str()) != 0) {
    std::remove(partial_.c_str());
    return io_error("cannot write '" + path_ + "'");
  }
  return Status::ok();
}

Status FrameVerifier::open(const std::string& path) {
  std::ifstream in(path);
  if (!in) return io_error("cannot read the reference '" + path + "'");
  std::string line;
  int line_number = 0;
  reference_.clear();
  while (std::getline(in, line)) {
    ++line_number;
    if (line.empty() || line[0] == '#') continue;
    EyeHash h;
    char eye[16] = {0};
    unsigned int adler = 0;
    long long frame = 0, pts = 0, bytes = 0;
    if (std::sscanf(line.c_str(), "%lld, %15[a-z], %lld, %lld, 0x%x", &frame, eye, &pts, &bytes, &adler) != 5 ||
        (std::strcmp(eye, "left") != 0 && std::strcmp(eye, "right") != 0))
      return invalid_argument("the reference '" + path + "' is malformed at line " + std::to_string(line_number));
    h.frame = frame;
    h.eye = std::strcmp(eye, "left") == 0 ? 0 : 1;
    h.pts = pts;
    h.bytes = bytes;
    h.adler32 = adler;
    reference_.push_back(h);
  }
  path_ = path;
  next_ = 0;
  return Status::ok();
}

Status FrameVerifier::check(const EyeHash& h) {
  if (next_ >= reference_.size())
    return invalid_argument("frame " + std::to_string(h.frame) + " is not in the reference '" + path_ +
                            "', which ends after " + std::to_string(next_) + " entries");
  const EyeHash& want = reference_[next_++];
  if (!(want == h))
    return invalid_argument("frame " + std::to_string(h.frame) + " (" + (h.eye == 0 ? "left" : "right") +
                            " eye) differs from the reference '" + path_ + "': got " + format_hash_line(h) +
                            ", expected " + format_hash_line(want));
  return Status::ok();
}

Status FrameVerifier::finish() const {
  if (next_ != reference_.size())
    return invalid_argument("the run ended after " + std::to_string(next_) + " of the " +
                            std::to_string(reference_.size()) + " entries of the reference '" + path_ + "'");
  return Status::ok();
}

}  // namespace sr
