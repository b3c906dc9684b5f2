#pragma once
// Deterministic replay: per-frame, per-eye hashes of the retargeted pictures
// in a framecrc-style text file (FFmpeg's tests/fate-run.sh, dav1d's
// --verify). The file has a short header of '#' lines, then one line per
// frame and eye:
//   #stereoretarget-framecrc 1
//   #output 960x360 sbs eye 480x360
//   #frame, eye, pts, bytes, adler32
//   0, left, 0, 259200, 0x1c3fe2a1
// The hash is Adler-32 (libavutil) over the visible pixels of the eye's Y, U
// and V planes, row by row: independent of strides and padding.
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "platform/image.h"
#include "platform/status.h"

namespace sr {

struct EyeHash {
  int64_t frame = 0;
  int eye = 0;  // 0 left, 1 right (the source eye the picture shows)
  int64_t pts = 0;
  int64_t bytes = 0;
  uint32_t adler32 = 0;
  bool operator==(const EyeHash&) const = default;
};

// Hashes the region `rect` (luma coordinates, even offsets) of `image`.
EyeHash hash_eye(const Image420& image, const ImageRect& rect);

std::string format_hash_line(const EyeHash& h);

// --record FILE: writes the header and a line per frame and eye; the file
// is written as FILE.partial and renamed by close().
class FrameRecorder {
 public:
  ~FrameRecorder();
  Status open(const std::string& path, const std::string& header_line);
  Status add(const EyeHash& h);
  Status close();
  bool is_open() const { return file_ != nullptr; }

 private:
  std::FILE* file_ = nullptr;
  std::string path_, partial_;
};

// --verify FILE: loads the reference at open (all allocation there), then
// checks each hash in order; the first mismatch is an error naming the frame.
class FrameVerifier {
 public:
  Status open(const std::string& path);
  Status check(const EyeHash& h);
  // After the run: fails when the reference has frames the run did not make.
  Status finish() const;
  bool is_open() const { return !path_.empty(); }

 private:
  std::string path_;
  std::vector<EyeHash> reference_;
  std::size_t next_ = 0;
};

}  // namespace sr
