#pragma once
// The decoder's yuv420p pictures in the project's picture memory
// (runtime/huge_pages.h: 2 MB huge pages, faulted in at once) instead of
// libav's default pool (4 kB pages from malloc, each faulted in on its first
// write). A lending decode stage (runtime/decode_stage.h) keeps a
// retargeter's window of the decoder's pictures alive, ~45 frames at 1080p
// sbs, and their page faults by the 4 kB page cost more than the copy they
// replace: 99 k faults a 600-frame run against 40 k with our own ring.
//
// A pool of whole pictures, one buffer each (the planes 64-byte aligned
// inside it), made when the decoder first needs more and reused after: the
// frame loop allocates nothing once the window is full. Other formats, and
// decoders without direct rendering, keep libav's default.
// Thread safety: get_buffer2 may be called from the decoder's threads.
#include <cstddef>
#include <mutex>

struct AVBufferPool;
struct AVBufferRef;
struct AVCodecContext;
struct AVFrame;

namespace sr {

class DecoderPicturePool {
 public:
  DecoderPicturePool() = default;
  ~DecoderPicturePool();
  DecoderPicturePool(const DecoderPicturePool&) = delete;
  DecoderPicturePool& operator=(const DecoderPicturePool&) = delete;

  // Makes `dec` (not yet opened) take its pictures from this pool, which
  // must outlive the decoder (the pictures may outlive both).
  void attach(AVCodecContext* dec);
  // Pictures made so far (for tests).
  int pictures_made() const { return made_; }

 private:
  static int get_buffer2(AVCodecContext* dec, AVFrame* frame, int flags);
  static AVBufferRef* make_picture(void* opaque, std::size_t size);

  std::mutex mutex_;
  AVBufferPool* pool_ = nullptr;  // for pictures of the layout below
  int width_ = 0, height_ = 0, format_ = -1;
  int linesize_[3] = {0, 0, 0};
  std::size_t offset_[3] = {0, 0, 0};
  int made_ = 0;
};

}  // namespace sr
