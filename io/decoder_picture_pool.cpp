#include "io/decoder_picture_pool.h"

#include <cstdlib>
#include <new>

#include "platform/thread_name.h"
#include "platform/huge_pages.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavutil/buffer.h>
}

namespace sr {

namespace {
constexpr int kAlign = 64;  // >= libav's STRIDE_ALIGN (64 with AVX-512)
std::size_t align_up(std::size_t v, std::size_t a) { return (v + a - 1) / a * a; }
void free_picture(void* base, uint8_t*) { std::free(base); }
bool is_pool_format(int format) { return format == AV_PIX_FMT_YUV420P || format == AV_PIX_FMT_YUVJ420P; }
}  // namespace

DecoderPicturePool::~DecoderPicturePool() {
  stop_reserve();
  {
    std::lock_guard<std::mutex> lock(spare_mutex_);
    drop_spares();
  }
  // Pictures still referenced keep the pool alive until they come back.
  av_buffer_pool_uninit(&pool_);
}

void DecoderPicturePool::attach(AVCodecContext* dec) {
  if (!dec->codec || !(dec->codec->capabilities & AV_CODEC_CAP_DR1)) return;
  dec->opaque = this;
  dec->get_buffer2 = &DecoderPicturePool::get_buffer2;
#if FF_API_THREAD_SAFE_CALLBACKS
  // libavcodec < 60 warns at open when frame threads meet a custom
  // get_buffer2 not marked thread safe (it calls it from them either way).
  // It is: the pool's state is under mutex_.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wdeprecated-declarations"
  dec->thread_safe_callbacks = 1;
#pragma GCC diagnostic pop
#endif
}

void DecoderPicturePool::drop_spares() {
  for (const Spare& s : spares_) std::free(s.base);
  spares_.clear();
}

void DecoderPicturePool::reserve(const AVCodecContext* dec, int count) {
  stop_reserve();
  if (count <= 0 || dec->opaque != this || dec->get_buffer2 != &DecoderPicturePool::get_buffer2 ||
      !is_pool_format(dec->pix_fmt) || dec->width <= 0 || dec->height <= 0)
    return;
  std::size_t bytes = 0;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    // The decoder's frames are max(width, coded_width) wide (ff_get_buffer):
    // both align to the same layout.
    if (!ensure_layout(dec, dec->width, dec->height, dec->pix_fmt)) return;
    bytes = picture_bytes_;
  }
  {
    std::lock_guard<std::mutex> lock(spare_mutex_);
    if (spare_bytes_ != bytes) {  // (none are left of another size: ensure_layout dropped them)
      drop_spares();
      spare_bytes_ = bytes;
    }
    try {
      spares_.reserve(static_cast<std::size_t>(count));
    } catch (const std::bad_alloc&) {
      return;  // the decoder makes its own, as without a reserve
    }
  }
  reserve_stopping_ = false;
  ++reserves_started_;
  last_reserve_count_ = count;
  try {
    reserve_thread_ = platform::start_named_thread("sr-reserve", &DecoderPicturePool::reserve_main, this, bytes, count);
  } catch (const std::system_error&) {
    // No thread: the decoder makes its pictures itself.
  }
}

void DecoderPicturePool::reserve_main(std::size_t bytes, int count) {
  while (!reserve_stopping_.load(std::memory_order_relaxed)) {
    int64_t generation = 0;
    {
      std::lock_guard<std::mutex> lock(spare_mutex_);
      if (spare_bytes_ != bytes || created_ >= count || spares_.size() == spares_.capacity()) break;
      ++created_;  // claimed: the decoder does not make this one too
      generation = layout_generation_;
    }
    Spare s{};
    try {
      s.data = allocate_zeroed_huge_page_memory(bytes, &s.base);
    } catch (const std::bad_alloc&) {
      s.data = nullptr;  // the decoder meets the shortage itself, with a status
    }
    std::lock_guard<std::mutex> lock(spare_mutex_);
    if (generation != layout_generation_) {  // another layout since: created_ restarted without it
      std::free(s.base);
      break;
    }
    if (!s.data) {
      --created_;
      break;
    }
    spares_.push_back(s);
  }
}

void DecoderPicturePool::stop_reserve() {
  reserve_stopping_ = true;
  if (reserve_thread_.joinable()) reserve_thread_.join();
}

AVBufferRef* DecoderPicturePool::make_picture(void* opaque, std::size_t size) {
  auto* self = static_cast<DecoderPicturePool*>(opaque);
  Spare s{};
  {
    std::lock_guard<std::mutex> lock(self->spare_mutex_);
    if (size == self->spare_bytes_ && !self->spares_.empty()) {
      s = self->spares_.back();
      self->spares_.pop_back();
    } else {
      ++self->created_;  // (the layout cannot change meanwhile: that is under mutex_, held here)
    }
  }
  if (!s.data) {
    // Zeroed as libav's own pool is (av_buffer_allocz): the rows' padding
    // then holds the same bytes in every run.
    try {
      s.data = allocate_zeroed_huge_page_memory(size, &s.base);
    } catch (const std::bad_alloc&) {
      std::lock_guard<std::mutex> lock(self->spare_mutex_);
      --self->created_;
      return nullptr;  // libav's ENOMEM
    }
  }
  AVBufferRef* ref = av_buffer_create(s.data, size, &free_picture, s.base, 0);
  if (!ref) {
    std::free(s.base);
    return nullptr;
  }
  return ref;
}

bool DecoderPicturePool::ensure_layout(const AVCodecContext* dec, int width, int height, int format) {
  // The layout of avcodec_default_get_buffer2: the decoder's aligned
  // dimensions (H.264 adds 2 rows its chroma motion compensation may
  // read), strides aligned for its SIMD, and padding after the last plane.
  int w = width, h = height;
  int stride_align[AV_NUM_DATA_POINTERS];
  avcodec_align_dimensions2(const_cast<AVCodecContext*>(dec), &w, &h, stride_align);
  if (pool_ && w == aligned_width_ && h == aligned_height_ && format == format_) return true;
  const int cw = (w + 1) / 2, ch = (h + 1) / 2;
  const int plane_w[3] = {w, cw, cw}, plane_h[3] = {h, ch, ch};
  std::size_t total = 0;
  for (int p = 0; p < 3; ++p) {
    const std::size_t a = stride_align[p] > kAlign ? static_cast<std::size_t>(stride_align[p]) : kAlign;
    linesize_[p] = static_cast<int>(align_up(static_cast<std::size_t>(plane_w[p]), a));
    offset_[p] = total;
    total = align_up(total + static_cast<std::size_t>(linesize_[p]) * plane_h[p], kAlign);
  }
  total += 16 + kAlign;  // as libav's pools: reads past the last row's end
  if (pool_) {
    // Another layout: the count restarts, and spares of another size are of
    // no use (a running reserve stops at its next picture).
    std::lock_guard<std::mutex> lock(spare_mutex_);
    ++layout_generation_;
    created_ = 0;
    if (total != picture_bytes_) {
      spare_bytes_ = 0;
      drop_spares();
    } else {
      created_ = static_cast<int>(spares_.size());  // zeroed memory of the same size: still good
    }
  }
  av_buffer_pool_uninit(&pool_);
  pool_ = av_buffer_pool_init2(total, this, &DecoderPicturePool::make_picture, nullptr);
  if (!pool_) return false;
  aligned_width_ = w;
  aligned_height_ = h;
  format_ = format;
  picture_bytes_ = total;
  return true;
}

int DecoderPicturePool::get_buffer2(AVCodecContext* dec, AVFrame* frame, int flags) {
  auto* self = static_cast<DecoderPicturePool*>(dec->opaque);
  if (!self || !is_pool_format(frame->format)) return avcodec_default_get_buffer2(dec, frame, flags);
  std::lock_guard<std::mutex> lock(self->mutex_);
  if (!self->ensure_layout(dec, frame->width, frame->height, frame->format)) return AVERROR(ENOMEM);
  frame->buf[0] = av_buffer_pool_get(self->pool_);
  if (!frame->buf[0]) return AVERROR(ENOMEM);
  for (int p = 0; p < 3; ++p) {
    frame->data[p] = frame->buf[0]->data + self->offset_[p];
    frame->linesize[p] = self->linesize_[p];
  }
  frame->extended_data = frame->data;
  return 0;
}

}  // namespace sr
