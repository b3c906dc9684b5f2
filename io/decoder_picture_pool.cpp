#include "io/decoder_picture_pool.h"

#include <cstdlib>
#include <new>

#include "runtime/huge_pages.h"

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavutil/buffer.h>
}

namespace sr {

namespace {
constexpr int kAlign = 64;  // >= libav's STRIDE_ALIGN (64 with AVX-512)
std::size_t align_up(std::size_t v, std::size_t a) { return (v + a - 1) / a * a; }
void free_picture(void* base, uint8_t*) { std::free(base); }
}  // namespace

DecoderPicturePool::~DecoderPicturePool() {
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

AVBufferRef* DecoderPicturePool::make_picture(void* opaque, std::size_t size) {
  // Zeroed as libav's own pool is (av_buffer_allocz): the rows' padding
  // then holds the same bytes in every run.
  uint8_t* data = nullptr;
  void* base = nullptr;
  try {
    data = allocate_zeroed_huge_page_memory(size, &base);
  } catch (const std::bad_alloc&) {
    return nullptr;  // libav's ENOMEM
  }
  AVBufferRef* ref = av_buffer_create(data, size, &free_picture, base, 0);
  if (!ref) {
    std::free(base);
    return nullptr;
  }
  ++static_cast<DecoderPicturePool*>(opaque)->made_;  // under mutex_: av_buffer_pool_get calls it from get_buffer2
  return ref;
}

int DecoderPicturePool::get_buffer2(AVCodecContext* dec, AVFrame* frame, int flags) {
  auto* self = static_cast<DecoderPicturePool*>(dec->opaque);
  if (!self || (frame->format != AV_PIX_FMT_YUV420P && frame->format != AV_PIX_FMT_YUVJ420P))
    return avcodec_default_get_buffer2(dec, frame, flags);
  std::lock_guard<std::mutex> lock(self->mutex_);
  if (!self->pool_ || frame->width != self->width_ || frame->height != self->height_ ||
      frame->format != self->format_) {
    // The layout of avcodec_default_get_buffer2: the decoder's aligned
    // dimensions (H.264 adds 2 rows its chroma motion compensation may
    // read), strides aligned for its SIMD, and padding after the last plane.
    int w = frame->width, h = frame->height;
    int stride_align[AV_NUM_DATA_POINTERS];
    avcodec_align_dimensions2(dec, &w, &h, stride_align);
    const int cw = (w + 1) / 2, ch = (h + 1) / 2;
    const int plane_w[3] = {w, cw, cw}, plane_h[3] = {h, ch, ch};
    std::size_t total = 0;
    for (int p = 0; p < 3; ++p) {
      const std::size_t a = stride_align[p] > kAlign ? static_cast<std::size_t>(stride_align[p]) : kAlign;
      self->linesize_[p] = static_cast<int>(align_up(static_cast<std::size_t>(plane_w[p]), a));
      self->offset_[p] = total;
      total = align_up(total + static_cast<std::size_t>(self->linesize_[p]) * plane_h[p], kAlign);
    }
    total += 16 + kAlign;  // as libav's pools: reads past the last row's end
    av_buffer_pool_uninit(&self->pool_);
    self->pool_ = av_buffer_pool_init2(total, self, &DecoderPicturePool::make_picture, nullptr);
    if (!self->pool_) return AVERROR(ENOMEM);
    self->width_ = frame->width;
    self->height_ = frame->height;
    self->format_ = frame->format;
  }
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
