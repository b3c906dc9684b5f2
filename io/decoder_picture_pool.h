#pragma once
// The decoder's yuv420p pictures in the project's picture memory
// (platform/huge_pages.h: 2 MB huge pages, faulted in at once) instead of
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
//
// reserve() makes the pictures a stage will hold ahead of the decoder's
// need, on a thread of the pool's own: at 1080p sbs they are ~250 MB that
// the kernel zeroes (0.3 s of this VM's CPU), which otherwise held up the
// decode thread, and with it the whole pipeline, through its first ~40
// frames while a core sat half idle.
// Thread safety: get_buffer2 may be called from the decoder's threads, and
// beside the reserve thread.
#include <atomic>
#include <cstddef>
#include <mutex>
#include <thread>
#include <vector>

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
  // After `dec` (attached) is open: until `count` pictures exist, makes
  // them in the background for the stream's size and format as `dec` gives
  // them now; the decoder takes those first. Nothing when the format is not
  // the pool's. The pictures are the same bits either way (zeroed).
  void reserve(const AVCodecContext* dec, int count);
  // Ends the reserve thread, if any (idempotent; the destructor calls it).
  void stop_reserve();
  // reserve() calls that started a reserve, and the count of the last one
  // (for tests).
  int reserves_started() const { return reserves_started_; }
  int last_reserve_count() const { return last_reserve_count_; }
  // Pictures made for the current size so far, by the decoder or the
  // reserve thread (for tests).
  int pictures_created() {
    std::lock_guard<std::mutex> lock(spare_mutex_);
    return created_;
  }

 private:
  struct Spare {
    unsigned char* data;
    void* base;  // std::free(base) frees it
  };
  static int get_buffer2(AVCodecContext* dec, AVFrame* frame, int flags);
  static AVBufferRef* make_picture(void* opaque, std::size_t size);
  // Sets pool_ up for pictures of (width, height, format) when it is not
  // (under mutex_); false when out of memory.
  bool ensure_layout(const AVCodecContext* dec, int width, int height, int format);
  void reserve_main(std::size_t bytes, int count);
  void drop_spares();  // under spare_mutex_

  std::mutex mutex_;
  AVBufferPool* pool_ = nullptr;  // for pictures of the layout below
  int aligned_width_ = 0, aligned_height_ = 0, format_ = -1;
  std::size_t picture_bytes_ = 0;
  int linesize_[3] = {0, 0, 0};
  std::size_t offset_[3] = {0, 0, 0};
  int reserves_started_ = 0, last_reserve_count_ = 0;  // the caller's thread only

  // Pictures the reserve thread made and the decoder has not taken yet:
  // space for all of them is reserved before the thread starts. Guarded by
  // spare_mutex_, as are the counts.
  std::mutex spare_mutex_;
  std::vector<Spare> spares_;
  std::size_t spare_bytes_ = 0;  // their size; 0: none wanted (another layout)
  int created_ = 0;              // pictures of the current layout, made or being made
  int64_t layout_generation_ = 0;  // +1 at each change of layout (created_ restarts)
  std::atomic<bool> reserve_stopping_{false};
  std::thread reserve_thread_;
};

}  // namespace sr
