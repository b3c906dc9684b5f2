#pragma once
// The decode stage of the file pipeline: demux + decode of one packed input
// or of two eye files, optionally on its own thread, handing frames over a
// fixed ring of `depth` decoded frames (backpressure: the decoder waits for a
// free slot; nothing is queued without bound). Audio packets of the first
// input travel over a fixed ring too, in demux order.
//
// Memory: every frame slot and audio packet is allocated in open() (a
// lending stage's conversion storage only when a frame first needs it).
// Threads: with `threaded`, one decoder thread is the only user of the
// readers; the caller's thread is the only consumer. Without it, next()
// decodes inline. The frames handed out are the same bits either way.
// Waiting: every wait is a timed wait on a condition variable that also
// watches stop(), so a stopped stage never hangs its peer.
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <thread>
#include <vector>

#include "io/video_reader.h"
#include "platform/image.h"
#include "platform/status.h"

struct AVPacket;
struct AVFrame;

namespace sr {

class DecodeStage {
 public:
  struct Frame {
    // What the consumer reads: image[1] only with two inputs (the right
    // eye). Views, either of the decoder's own picture (ref, no copy: the
    // usual case) or of storage (a frame that had to be converted).
    Image420 image[2];
    int64_t pts = 0;
    Image420 storage[2];               // allocated at open (a lending stage: when first needed)
    AVFrame* ref[2] = {nullptr, nullptr};  // released by release()
    DecodeStage* stage = nullptr;          // release_frame() finds its stage
    bool released = false;
  };

  DecodeStage() = default;
  ~DecodeStage();
  DecodeStage(const DecodeStage&) = delete;
  DecodeStage& operator=(const DecodeStage&) = delete;

  // `readers[0..count)` are open (count 1 or 2); the stage uses them until
  // stop(). Frames are sized from readers[0].info().size.
  // `lend` > 0 (threaded only): the consumer may hold up to `lend` frames at
  // once, each until its release(frame), for a retargeter that reads them in
  // place (sr_send_frame_borrowed); the ring then holds depth + lend frames,
  // in the decoder's pool (its pictures), and no conversion storage until a
  // frame needs converting (a stream that is not yuv420p: none, for which
  // the caller does not lend).
  Status open(VideoReader* readers, int count, bool threaded, int depth = 4, int lend = 0);
  // The next decoded frame (valid until released), kEof after the last, or
  // the decode error that ended the input.
  Status next(const Frame** frame);
  // Gives back the oldest frame held.
  void release();
  // Gives back `frame` (frames held may come back in any order; the ring
  // frees them in the order decoded). An sr_release_fn: opaque is a Frame*.
  static void release_frame(void* opaque);
  // The oldest audio packet demuxed so far; kAgain when none is waiting.
  Status next_audio_packet(AVPacket* dst);
  // After next() said kEof: true once every audio packet of the input has
  // been queued (the caller keeps taking them with next_audio_packet).
  bool audio_complete();
  // After next() returned kReconfigure (the stream changed size, and the
  // reader has accepted or refused the new size): resizes the frame ring to
  // readers[0].info().size when that changed (this allocates) and decodes on.
  // Audio packets queued so far stay queued.
  Status resume();
  // Ends the thread (if any); idempotent.
  void stop();
  // Bytes of the decoded-frame ring (a lending stage: of the decoder's
  // pictures it may hold, one per slot).
  std::size_t pool_bytes() const {
    if (lend_ > 0) return pool_bytes_for(readers_[0].info().size);
    std::size_t bytes = 0;
    for (const Frame& f : ring_) bytes += f.storage[0].storage_bytes() + f.storage[1].storage_bytes();
    return bytes;
  }
  // What pool_bytes() becomes when resume() resizes the ring to `size`.
  std::size_t pool_bytes_for(Size size) const {
    return ring_.size() * static_cast<std::size_t>(count_) * Image420::storage_bytes_for(size.width, size.height);
  }
  // Warnings the decoder had (the right input ended first).
  bool right_ended_first() const { return right_ended_first_; }

 private:
  void thread_main();
  // Has the readers make a lending stage's pictures ahead (at open, and at
  // the new size after a resize).
  void reserve_decoder_pictures();
  void free_released();
  // Decodes into `frame`; called by the thread or inline.
  Status decode_one(Frame* frame);
  // Moves the reader's queued audio into the audio ring (waits for room).
  bool move_audio();
  Status drain_remaining_audio();

  VideoReader* readers_ = nullptr;
  int count_ = 1;
  bool threaded_ = false;
  std::vector<Frame> ring_;
  std::vector<AVPacket*> audio_ring_;
  std::mutex mutex_;
  std::condition_variable changed_;
  // Guarded by mutex_ when threaded.
  int lend_ = 0;
  int head_ = 0, filled_ = 0;   // frames ready: [head_, head_ + filled_)
  int held_ = 0;                // the consumer holds the first held_ of them
  int audio_head_ = 0, audio_count_ = 0;
  bool done_ = false, audio_done_ = false, stopping_ = false;
  Status end_status_;
  bool right_ended_first_ = false;
  AVPacket* scratch_packet_ = nullptr;
  std::thread thread_;
};

}  // namespace sr
