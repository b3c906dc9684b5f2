#include "runtime/warp_export.h"

#include <cerrno>
#include <cstdlib>
#include <cstring>

namespace sr {

WarpExporter::~WarpExporter() {
  if (file_) {
    std::fclose(file_);
    std::remove(partial_.c_str());
  }
}

Status WarpExporter::open(const std::string& path, const std::string& method, Size source_eye, Size output_eye,
                          int cols, int rows, int eyes) {
  path_ = path;
  for (std::vector<float>& q : significance_) q.assign(static_cast<std::size_t>(cols) * rows, 0.0f);
  partial_ = path + ".partial";
  file_ = std::fopen(partial_.c_str(), "w");
  if (!file_) return io_error("cannot write '" + path + "': " + std::strerror(errno));
  std::fprintf(file_,
               "{\"format\":\"stereoretarget-warp\",\"version\":1,\"method\":\"%s\","
               "\"coordinates\":\"display pixels; pixel i spans [i,i+1)\","
               "\"source_eye\":[%d,%d],\"output_eye\":[%d,%d],\"grid\":[%d,%d],\"eyes\":%d,"
               "\"vertex_order\":\"row-major, (cols+1)*(rows+1) vertices\"}\n",
               method.c_str(), source_eye.width, source_eye.height, output_eye.width, output_eye.height, cols, rows,
               eyes);
  return Status::ok();
}

namespace {
void write_points(std::FILE* f, const sr_vertex* points, std::size_t count) {
  std::fputc('[', f);
  for (std::size_t i = 0; i < count; ++i)
    // %.9g round-trips a float exactly.
    std::fprintf(f, i ? ",%.9g,%.9g" : "%.9g,%.9g", static_cast<double>(points[i].x),
                 static_cast<double>(points[i].y));
  std::fputc(']', f);
}
// The shortest of 6..9 significant digits that restores the float exactly
// (9 always does): the floor 0.1f prints as 0.1, not 0.100000001.
void write_values(std::FILE* f, const float* values, std::size_t count) {
  std::fputc('[', f);
  char text[32];
  for (std::size_t i = 0; i < count; ++i) {
    const double v = values[i];
    for (int digits = 6; digits <= 9; ++digits) {
      std::snprintf(text, sizeof(text), "%.*g", digits, v);
      if (digits == 9 || std::strtof(text, nullptr) == values[i]) break;
    }
    if (i) std::fputc(',', f);
    std::fputs(text, f);
  }
  std::fputc(']', f);
}
}  // namespace

Status WarpExporter::write_frame(int64_t frame, int64_t pts, const sr_mesh* meshes, const int* source_eye,
                                 int eyes, const float* const* significance) {
  std::fprintf(file_, "{\"frame\":%lld,\"pts\":%lld,\"eyes\":[", static_cast<long long>(frame),
               static_cast<long long>(pts));
  for (int e = 0; e < eyes; ++e) {
    const sr_mesh& m = meshes[e];
    const std::size_t vertices = static_cast<std::size_t>(m.cols + 1) * (m.rows + 1);
    std::fprintf(file_, "%s{\"eye\":\"%s\",\"source_eye\":%d,\"crop\":[%.9g,%.9g,%d,%d],\"source\":", e ? "," : "",
                 source_eye[e] == 0 ? "left" : "right", source_eye[e], static_cast<double>(m.crop_x),
                 static_cast<double>(m.crop_y), m.crop_width, m.crop_height);
    write_points(file_, m.source, vertices);
    std::fputs(",\"output\":", file_);
    write_points(file_, m.output, vertices);
    if (significance && significance[e]) {
      std::fputs(",\"significance\":", file_);
      write_values(file_, significance[e], static_cast<std::size_t>(m.cols) * m.rows);
    }
    std::fputc('}', file_);
  }
  std::fputs("]}\n", file_);
  if (std::ferror(file_)) return io_error("cannot write '" + path_ + "': " + std::strerror(errno));
  return Status::ok();
}

Status WarpExporter::close() {
  if (!file_) return Status::ok();
  const bool failed = std::fflush(file_) != 0 || std::ferror(file_);
  const int saved = errno;
  std::fclose(file_);
  file_ = nullptr;
  if (failed) {
    std::remove(partial_.c_str());
    return io_error("cannot write '" + path_ + "': " + std::strerror(saved));
  }
  if (std::rename(partial_.c_str(), path_.c_str()) != 0)
    return io_error("cannot rename '" + partial_ + "' to '" + path_ + "': " + std::strerror(errno));
  return Status::ok();
}

}  // namespace sr
