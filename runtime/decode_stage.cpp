#include "runtime/decode_stage.h"

#include <algorithm>
#include <chrono>
#include <new>

#include "platform/stop_signal.h"
#include "platform/thread_name.h"

extern "C" {
#include <libavcodec/packet.h>
#include <libavutil/frame.h>
}

namespace sr {

namespace {
constexpr auto kWaitSlice = std::chrono::milliseconds(50);
constexpr int kAudioRing = 1024;
}  // namespace

DecodeStage::~DecodeStage() {
  stop();
  for (Frame& f : ring_)
    for (AVFrame*& r : f.ref) av_frame_free(&r);
  for (AVPacket*& p : audio_ring_) av_packet_free(&p);
  av_packet_free(&scratch_packet_);
}

Status DecodeStage::open(VideoReader* readers, int count, bool threaded, int depth, int lend) {
  if (lend > 0 && !threaded) return internal_error("decode: only a threaded stage lends its frames");
  readers_ = readers;
  count_ = count;
  threaded_ = threaded;
  lend_ = lend;
  const Size size = readers[0].info().size;
  for (Frame& f : ring_)
    for (AVFrame*& r : f.ref) av_frame_free(&r);
  ring_.clear();
  ring_.resize(threaded ? depth + lend : 1);
  // The decoder's pictures are held, not copied (VideoReader::read_video with
  // a keep frame): the ring's depth more of them live in libav's pool.
  for (Frame& f : ring_) {
    f.stage = this;
    for (int i = 0; i < count; ++i) {
      if (lend == 0) f.storage[i].allocate(size.width, size.height);
      if (!(f.ref[i] = av_frame_alloc())) return Status(StatusCode::kNoMemory, "out of memory");
    }
  }
  audio_ring_.assign(kAudioRing, nullptr);
  for (AVPacket*& p : audio_ring_)
    if (!(p = av_packet_alloc())) return Status(StatusCode::kNoMemory, "out of memory");
  if (!(scratch_packet_ = av_packet_alloc())) return Status(StatusCode::kNoMemory, "out of memory");
  head_ = filled_ = held_ = audio_head_ = audio_count_ = 0;
  done_ = audio_done_ = stopping_ = false;
  end_status_ = Status::ok();
  reserve_decoder_pictures();
  if (threaded) thread_ = platform::start_named_thread("sr-decode", &DecodeStage::thread_main, this);
  return Status::ok();
}

void DecodeStage::reserve_decoder_pictures() {
  // A lending stage's frames are the decoder's pictures: they are made at
  // once, beside the decode (VideoReader::reserve_pictures), as many as the
  // ring holds or the stream says it has frames (the decoder makes any more
  // it needs itself).
  if (lend_ == 0) return;
  const int64_t slots = static_cast<int64_t>(ring_.size());
  for (int i = 0; i < count_; ++i) {
    const int64_t frames = readers_[i].info().frame_count;
    readers_[i].reserve_pictures(static_cast<int>(frames > 0 ? std::min(frames, slots) : slots));
  }
}

Status DecodeStage::decode_one(Frame* frame) {
  Status s = readers_[0].read_video(frame->storage[0], &frame->pts, frame->ref[0], &frame->image[0]);
  if (s.is_ok() && count_ == 2) {
    int64_t right_pts = 0;
    s = readers_[1].read_video(frame->storage[1], &right_pts, frame->ref[1], &frame->image[1]);
    if (s.is_eof()) right_ended_first_ = true;
  }
  return s;
}

bool DecodeStage::move_audio() {
  // Called with the lock NOT held; takes it per packet.
  for (;;) {
    if (!readers_[0].next_audio_packet(scratch_packet_).is_ok()) return true;
    std::unique_lock<std::mutex> lock(mutex_, std::defer_lock);
    if (threaded_) lock.lock();
    while (audio_count_ == kAudioRing) {
      if (!threaded_) return false;  // inline: the consumer empties it before the next frame
      if (stopping_) return false;
      changed_.wait_for(lock, kWaitSlice);
    }
    AVPacket* slot = audio_ring_[(audio_head_ + audio_count_) % kAudioRing];
    av_packet_move_ref(slot, scratch_packet_);
    ++audio_count_;
    if (threaded_) changed_.notify_all();
  }
}

Status DecodeStage::drain_remaining_audio() {
  for (;;) {
    const Status s = readers_[0].drain_audio();
    if (!move_audio()) return Status::again();
    if (s.is_ok()) return Status::ok();
    if (!s.is_again()) return s;
  }
}

void DecodeStage::thread_main() {
  for (;;) {
    int slot = 0;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      // A free slot: not filled and not held by the consumer.
      // filled_ counts the slot the consumer holds, so this never overwrites it.
      while (filled_ >= static_cast<int>(ring_.size()) && !stopping_)
        changed_.wait_for(lock, kWaitSlice);
      if (stopping_) return;
      slot = (head_ + filled_) % static_cast<int>(ring_.size());
    }
    // An exception leaving a std::thread terminates the program: memory
    // exhaustion ends the stream here as a Status the consumer reads.
    Status s;
    try {
      s = decode_one(&ring_[slot]);
      move_audio();
    } catch (const std::bad_alloc&) {
      s = Status(StatusCode::kNoMemory, "out of memory");
    }
    std::unique_lock<std::mutex> lock(mutex_);
    if (!s.is_ok()) {
      end_status_ = s;
      done_ = true;
      changed_.notify_all();
      lock.unlock();
      const Status a = s.is_eof() ? drain_remaining_audio() : Status::ok();
      lock.lock();
      if (!a.is_ok() && !a.is_again() && end_status_.is_eof()) end_status_ = a;
      audio_done_ = true;
      changed_.notify_all();
      return;
    }
    ++filled_;
    changed_.notify_all();
  }
}

Status DecodeStage::next(const Frame** frame) {
  if (!threaded_) {
    if (done_) return end_status_;
    const Status s = decode_one(&ring_[0]);
    move_audio();
    if (!s.is_ok()) {
      done_ = true;
      end_status_ = s;
      return s;
    }
    *frame = &ring_[0];
    return Status::ok();
  }
  std::unique_lock<std::mutex> lock(mutex_);
  if (lend_ == 0 && held_ > 0) {  // the frame held, again (it is one at a time)
    *frame = &ring_[head_];
    return Status::ok();
  }
  if (held_ >= static_cast<int>(ring_.size()))
    return internal_error("decode: next() while every frame of the ring is held");
  while (filled_ == held_ && !done_) {
    // A stop request must reach the caller even if the decoder is stuck
    // (a stalled pipe): it says kAgain and looks at the signal.
    if (platform::stop_signal() != 0) return Status::again();
    changed_.wait_for(lock, kWaitSlice);
  }
  if (filled_ == held_) return end_status_;
  ++held_;  // free_released() left its flag false
  *frame = &ring_[(head_ + held_ - 1) % static_cast<int>(ring_.size())];
  return Status::ok();
}

void DecodeStage::release() {
  if (!threaded_) {
    // The decoder's picture goes back to its pool now, not at the next decode.
    for (AVFrame* r : ring_[0].ref)
      if (r) av_frame_unref(r);
    return;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  if (held_ == 0) return;
  ring_[head_].released = true;
  free_released();
}

void DecodeStage::release_frame(void* opaque) {
  Frame* f = static_cast<Frame*>(opaque);
  DecodeStage& stage = *f->stage;
  std::lock_guard<std::mutex> lock(stage.mutex_);
  f->released = true;
  stage.free_released();
}

// With mutex_ held: the released frames at the head go back to the decoder.
void DecodeStage::free_released() {
  bool freed = false;
  while (held_ > 0 && ring_[head_].released) {
    for (AVFrame* r : ring_[head_].ref)
      if (r) av_frame_unref(r);
    ring_[head_].released = false;
    head_ = (head_ + 1) % static_cast<int>(ring_.size());
    --filled_;
    --held_;
    freed = true;
  }
  if (freed) changed_.notify_all();
}

Status DecodeStage::next_audio_packet(AVPacket* dst) {
  std::unique_lock<std::mutex> lock(mutex_, std::defer_lock);
  if (threaded_) lock.lock();
  if (audio_count_ == 0) return Status::again();
  av_packet_move_ref(dst, audio_ring_[audio_head_]);
  audio_head_ = (audio_head_ + 1) % kAudioRing;
  --audio_count_;
  if (threaded_) changed_.notify_all();
  return Status::ok();
}

bool DecodeStage::audio_complete() {
  if (!threaded_) {
    // Inline: queue what is left, a ring-full at a time.
    if (audio_done_) return audio_count_ == 0;
    const Status s = drain_remaining_audio();
    if (s.is_ok() || (!s.is_again())) audio_done_ = true;
    return false;
  }
  std::unique_lock<std::mutex> lock(mutex_);
  if (!audio_done_ && audio_count_ == 0) changed_.wait_for(lock, kWaitSlice);
  return audio_done_ && audio_count_ == 0;
}

Status DecodeStage::resume() {
  {
    // Read under the lock: called too early, resume() meets a thread that
    // may be writing end_status_ (TSan saw it).
    std::unique_lock<std::mutex> lock(mutex_, std::defer_lock);
    if (threaded_) lock.lock();
    // The thread ended on the status (thread_main returns after any non-ok
    // one) and the consumer sees it only once the ring is empty: frames not
    // yet taken mean the change is not the consumer's yet.
    if (end_status_.code() != StatusCode::kReconfigure || filled_ > held_)
      return internal_error("decode: resume() without a pending size change");
    if (held_ > 0) return internal_error("decode: resume() while the consumer holds frames");
  }
  if (thread_.joinable()) thread_.join();
  const Size size = readers_[0].info().size;
  for (Frame& f : ring_)
    for (int i = 0; i < count_; ++i) {
      if (f.ref[i]) av_frame_unref(f.ref[i]);
      // A lending stage converts into storage made when needed (read_video).
      if (lend_ == 0 && (f.storage[i].width() != size.width || f.storage[i].height() != size.height))
        f.storage[i].allocate(size.width, size.height);
    }
  head_ = filled_ = held_ = 0;
  done_ = audio_done_ = stopping_ = false;
  end_status_ = Status::ok();
  reserve_decoder_pictures();  // at the new size (the frame held is one of them)
  if (threaded_) thread_ = platform::start_named_thread("sr-decode", &DecodeStage::thread_main, this);
  return Status::ok();
}

void DecodeStage::stop() {
  if (thread_.joinable()) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stopping_ = true;
      changed_.notify_all();
    }
    thread_.join();
  }
}

}  // namespace sr
