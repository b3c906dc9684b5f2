#include "io/display_output.h"

#include <SDL2/SDL.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <thread>
#include <vector>

#include "io/av_util.h"
#include "platform/stop_signal.h"

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SR_DISPLAY_ASAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define SR_DISPLAY_ASAN 1
#endif
#if defined(SR_DISPLAY_ASAN)
#include <sanitizer/lsan_interface.h>
#endif

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavutil/channel_layout.h>
#include <libavutil/samplefmt.h>
#include <libswresample/swresample.h>
}

namespace sr {

namespace {

using SteadyClock = std::chrono::steady_clock;

double seconds_since(SteadyClock::time_point origin, SteadyClock::time_point now) {
  return std::chrono::duration<double>(now - origin).count();
}

std::string sdl_error() { return SDL_GetError(); }

// The largest rectangle of aspect dw:dh centred in a W x H drawable: the
// picture is never stretched, the rest stays black (the bars).
SDL_Rect letterbox(int W, int H, Size display) {
  SDL_Rect r{0, 0, W, H};
  if (display.width <= 0 || display.height <= 0 || W <= 0 || H <= 0) return r;
  const int64_t lhs = static_cast<int64_t>(W) * display.height, rhs = static_cast<int64_t>(H) * display.width;
  if (lhs > rhs) {  // the window is wider than the picture: bars left and right
    r.w = static_cast<int>((static_cast<int64_t>(H) * display.width + display.height / 2) / display.height);
    r.x = (W - r.w) / 2;
  } else {
    r.h = static_cast<int>((static_cast<int64_t>(W) * display.height + display.width / 2) / display.width);
    r.y = (H - r.h) / 2;
  }
  return r;
}

// Audio samples are matched to the timeline within this slack before a gap is
// filled with silence or an overlap is dropped (AAC frame jitter is ~1 ms;
// 40 ms is below what viewers notice as lip-sync error).
constexpr double kAudioResyncSeconds = 0.040;
// Gaps longer than this are a timestamp discontinuity, not silence to play.
constexpr double kAudioMaxGapSeconds = 10.0;
// An audio device whose callback has not run for this long while playing is
// taken as stuck: the video goes on by the monotonic clock.
constexpr double kAudioStallSeconds = 0.5;
// Output frames the resampler may produce per call (the scratch buffer).
constexpr int kResampleChunkFrames = 8192;
constexpr int kMaxAudioChannels = 64;

// SDL's setup, event handling and teardown (D-Bus, Xlib and the modules it
// loads with dlopen and unloads at XCloseDisplay, Mesa's GLX) keep
// allocations for the life of the process that LeakSanitizer would report
// as leaks of ours, with unnamed stacks no suppression can match. Only these
// SDL calls are exempted, on the calling thread, in sanitizer builds; our
// own code in them does not allocate (display_xvfb.TheFrameLoopDoesNotAllocate).
class SdlLeaksExempt {
 public:
#if defined(SR_DISPLAY_ASAN)
  SdlLeaksExempt() { __lsan_disable(); }
  ~SdlLeaksExempt() { __lsan_enable(); }
#else
  SdlLeaksExempt() {}
  ~SdlLeaksExempt() {}
#endif
  SdlLeaksExempt(const SdlLeaksExempt&) = delete;
  SdlLeaksExempt& operator=(const SdlLeaksExempt&) = delete;
};

}  // namespace

struct DisplayOutput::Impl {
  DisplaySettings s;
  DisplayStats stats;
  bool sdl_video = false, sdl_audio = false;
  SDL_Window* window = nullptr;
  SDL_Renderer* renderer = nullptr;
  SDL_Texture* frame_tex = nullptr;
  SDL_Texture* original_tex = nullptr;

  // User state.
  bool quit = false, paused = false, show_original = false;
  bool resized = false;
  bool redraw = false;  // exposed or resized while paused: present again

  SteadyClock::time_point first_present;
  double present_cost = 0;  // seconds, smoothed
  // Textures hold an older picture than the one to draw.
  bool frame_stale = true, original_stale = true;

  // The frame queue (audio only; see open()): slots.size() = capacity + 1,
  // the extra one holding the picture on screen for redraws.
  struct Slot {
    Image420 frame, original;
    bool has_original = false;
    int64_t pts = 0;
  };
  std::vector<Slot> slots;
  int queue_capacity = 0, queue_head = 0, queued = 0, on_screen = -1;

  // Clock. Media time is pts * time_base, in seconds.
  bool started = false;
  bool use_audio_clock = false;
  double mono_base_media = 0;
  SteadyClock::time_point mono_base_time;
  double paused_media = 0;
  double frame_period = 0.04;

  // Audio (all of it only when audio_device != 0).
  SDL_AudioDeviceID audio_device = 0;
  int rate = 0, channels = 0;
  AVCodecContext* decoder = nullptr;
  SwrContext* swr = nullptr;
  AVFrame* decoded = nullptr;
  int swr_in_format = -1, swr_in_rate = 0;
  AVChannelLayout swr_in_layout{};
  std::vector<float> scratch;  // kResampleChunkFrames * channels
  bool have_timeline = false;  // the first audio frame set tail_pos
  double latency_seconds = 0;

  // The ring, shared with the device callback under `mutex`. Positions are
  // sample indices on the media timeline (index / rate = media seconds).
  std::mutex mutex;
  std::vector<float> ring;  // ring_frames * channels
  int64_t ring_frames = 0, ring_head = 0, ring_count = 0;
  int64_t head_pos = 0;      // timeline index of the sample at ring_head
  int64_t played_pos = 0;    // timeline index of the next sample the device takes
  int64_t callback_pos = 0, callback_frames = 0;  // the last callback's span
  SteadyClock::time_point callback_time;
  int64_t callbacks = 0;
  bool played_any = false, starved = false;
  int64_t dropped_samples = 0;

  void warn(const std::string& message) {
    if (s.warn) s.warn(message);
    else std::fprintf(stderr, "stereoretarget: warning: %s\n", message.c_str());
  }

  // ---- clock -------------------------------------------------------------

  double audio_clock_locked(SteadyClock::time_point now) const {
    const double since = std::max(0.0, seconds_since(callback_time, now));
    // Between callbacks the device plays the last span at its rate; the clock
    // does not run past it (a late callback freezes it rather than overshoot).
    const double into = std::min(since * rate, static_cast<double>(callback_frames));
    return (static_cast<double>(callback_pos) + into) / rate - latency_seconds;
  }

  double clock_now(SteadyClock::time_point now) {
    if (paused) return paused_media;
    if (use_audio_clock) {
      std::lock_guard<std::mutex> lock(mutex);
      const double value = audio_clock_locked(now);
      if (seconds_since(callback_time, now) < kAudioStallSeconds) return value;
      // The device stopped calling back: keep going on the monotonic clock
      // from where the audio clock stood.
      use_audio_clock = false;
      stats.audio_clock = false;
      mono_base_media = value;
      mono_base_time = now;
      warn("the audio device stopped playing: the video is paced by the system clock from now on");
      return value;
    }
    return mono_base_media + seconds_since(mono_base_time, now);
  }

  void start_clock(double media) {
    const auto now = SteadyClock::now();
    started = true;
    mono_base_media = media;
    mono_base_time = now;
    paused_media = media;  // paused before the start: the clock stands here
    if (audio_device) {
      {
        std::lock_guard<std::mutex> lock(mutex);
        played_pos = std::llround(media * rate);
        callback_pos = played_pos;
        callback_frames = 0;
        callback_time = now;
      }
      if (!paused) SDL_PauseAudioDevice(audio_device, 0);
    }
  }

  void set_paused(bool pause) {
    if (pause == paused) return;
    if (!started) {  // nothing runs yet; start_clock() honours the flag
      paused = pause;
      return;
    }
    const auto now = SteadyClock::now();
    if (pause) {
      paused_media = clock_now(now);
      paused = true;
      if (audio_device) SDL_PauseAudioDevice(audio_device, 1);
      return;
    }
    paused = false;
    mono_base_media = paused_media;
    mono_base_time = now;
    if (audio_device) {
      {
        // Resume the clock where it stopped: the rest of the last span plays
        // from now (the device kept it while paused).
        std::lock_guard<std::mutex> lock(mutex);
        const int64_t at = std::llround((paused_media + latency_seconds) * rate);
        const int64_t end = callback_pos + callback_frames;
        callback_pos = std::min(at, end);
        callback_frames = end - callback_pos;
        callback_time = now;
      }
      SDL_PauseAudioDevice(audio_device, 0);
    }
  }

  // ---- events --------------------------------------------------------------

  void handle(const SDL_Event& e) {
    switch (e.type) {
      case SDL_QUIT: quit = true; break;
      case SDL_KEYDOWN:
        if (e.key.repeat) break;
        switch (e.key.keysym.sym) {
          case SDLK_SPACE: set_paused(!paused); break;
          case SDLK_q:
          case SDLK_ESCAPE: quit = true; break;
          case SDLK_o:
            if (original_tex) {
              show_original = !show_original;
              redraw = true;
            }
            break;
          default: break;
        }
        break;
      case SDL_WINDOWEVENT:
        switch (e.window.event) {
          case SDL_WINDOWEVENT_SIZE_CHANGED: resized = true; redraw = true; break;
          case SDL_WINDOWEVENT_EXPOSED: redraw = true; break;
          case SDL_WINDOWEVENT_CLOSE: quit = true; break;
          default: break;
        }
        break;
      default: break;
    }
  }

  void pump() {
    SdlLeaksExempt exempt;  // the first key loads Xlib's input-method module
    SDL_Event e;
    while (SDL_PollEvent(&e)) handle(e);
    stop_on_signal();
  }

  // Waits for an event at most `ms` milliseconds and handles what came.
  void wait_events(int ms) {
    SdlLeaksExempt exempt;
    SDL_Event e;
    if (SDL_WaitEventTimeout(&e, std::max(1, ms))) {
      handle(e);
      pump();
    }
    stop_on_signal();
  }

  // SIGINT / SIGTERM (SDL's own handlers are off) end every wait like the
  // quit key, paused or not, so a stop request never waits for the user.
  void stop_on_signal() {
    if (platform::stop_signal() != 0) quit = true;
  }

  // ---- video -------------------------------------------------------------

  double media_time(int64_t pts) const { return static_cast<double>(pts) * s.time_base.num / s.time_base.den; }

  Status upload(SDL_Texture* tex, const Image420& image) {
    if (SDL_UpdateYUVTexture(tex, nullptr, image.data(0), image.stride(0), image.data(1), image.stride(1),
                             image.data(2), image.stride(2)) != 0)
      return internal_error("display: cannot update the texture: " + sdl_error());
    return Status::ok();
  }

  // Draws `frame`, or `original` when toggled to it, letterboxed. `fresh`:
  // a new picture (counted, its lateness measured against `pts`); otherwise
  // a redraw of the one on screen (expose, resize or toggle while paused).
  Status present_picture(const Image420* frame, const Image420* original, bool fresh, int64_t pts) {
    const auto begin = SteadyClock::now();
    if (fresh) frame_stale = original_stale = true;
    const bool want_original = show_original && original && original_tex;
    if (want_original && original_stale) {
      SR_RETURN_IF_ERROR(upload(original_tex, *original));
      original_stale = false;
    } else if (!want_original && frame_stale) {
      SR_RETURN_IF_ERROR(upload(frame_tex, *frame));
      frame_stale = false;
    }
    SDL_Texture* tex = want_original ? original_tex : frame_tex;
    const Size display = want_original ? s.original_display : s.frame_display;
    int W = 0, H = 0;
    if (SDL_GetRendererOutputSize(renderer, &W, &H) != 0)
      return internal_error("display: cannot read the window size: " + sdl_error());
    const SDL_Rect dst = letterbox(W, H, display);
    if (SDL_SetRenderDrawColor(renderer, 0, 0, 0, 255) != 0 || SDL_RenderClear(renderer) != 0 ||
        SDL_RenderCopy(renderer, tex, nullptr, &dst) != 0)
      return internal_error("display: cannot draw the frame: " + sdl_error());
    SDL_RenderPresent(renderer);
    redraw = false;
    if (!fresh) return Status::ok();
    // The clock starts when the first picture is on screen (its pts), not
    // when it was asked for: a slow first present (SDL's lazy setup) must
    // not make the next frames late.
    if (!started) start_clock(media_time(pts));
    const auto presented = SteadyClock::now();
    // What a present costs (upload, YUV conversion, copy to the screen),
    // smoothed over ~8 frames: the wait ends that much before the due time.
    // The first present pays SDL's lazy setup: it does not count. The lead
    // is at most a quarter period, so a slow spell cannot bunch frames.
    const double cost = std::min(seconds_since(begin, presented), 0.25 * frame_period);
    if (stats.frames_shown == 1) present_cost = cost;
    else if (stats.frames_shown > 1) present_cost += (cost - present_cost) / 8;
    if (stats.frames_shown == 0) first_present = presented;
    stats.present_span_s = seconds_since(first_present, presented);
    ++stats.frames_shown;
    if (s.pace) {
      const double lateness = std::max(0.0, clock_now(SteadyClock::now()) - media_time(pts));
      stats.lateness_sum_s += lateness;
      stats.lateness_max_s = std::max(stats.lateness_max_s, lateness);
      ++stats.paced_frames;
    }
    return Status::ok();
  }

  // Waits until media time `due` on the clock (pace), handling events; while
  // paused it keeps waiting (redrawing `frame` / `original` when asked) until
  // resumed or quit. A frame already late by half a period is counted.
  Status wait_until(double due, const Image420* frame, const Image420* original) {
    if (!started) {
      // The first frame goes out at once (it starts the clock); a pause
      // pressed before it still holds it.
      while (paused && !quit) wait_events(50);
      return Status::ok();
    }
    auto cap_from = [](SteadyClock::time_point t) {
      return t + std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(kMaxWaitSeconds));
    };
    auto now = SteadyClock::now();
    if (s.pace && !paused && clock_now(now) > due + 0.5 * frame_period) ++stats.late_frames;
    // The wait is capped (a timestamp jump must not freeze the window); the
    // cap does not count paused time.
    auto cap = cap_from(now);
    for (;;) {
      if (quit) return Status::ok();
      if (paused) {
        // While paused the window still answers: redraw on expose, resize
        // or toggle, and quit.
        if (redraw && frame) SR_RETURN_IF_ERROR(present_picture(frame, original, false, 0));
        wait_events(50);
        cap = cap_from(SteadyClock::now());
        continue;
      }
      if (!s.pace) return Status::ok();
      now = SteadyClock::now();
      // Start the present early by its usual cost, so the picture reaches
      // the screen at its time (at most a quarter period early).
      const double remaining = due - present_cost - clock_now(now);
      if (remaining <= 0 || now >= cap) return Status::ok();
      if (remaining > 0.002) {
        // Events wake the wait early; the last millisecond or so is slept
        // precisely below (SDL's timeout is in whole milliseconds).
        wait_events(std::min(20, static_cast<int>((remaining - 0.001) * 1000)));
      } else {
        std::this_thread::sleep_for(std::chrono::duration<double>(remaining));
      }
    }
  }

  // Queued mode: presents the oldest queued frame when due (`wait`), or now.
  Status present_oldest(bool wait) {
    Slot& next = slots[static_cast<std::size_t>(queue_head)];
    if (wait) {
      // Redraws while paused show the picture on screen, not the next one.
      const Slot* shown = on_screen >= 0 ? &slots[static_cast<std::size_t>(on_screen)] : nullptr;
      SR_RETURN_IF_ERROR(wait_until(media_time(next.pts), shown ? &shown->frame : nullptr,
                                    shown && shown->has_original ? &shown->original : nullptr));
      if (quit) return Status::ok();
    } else if (s.pace && started && clock_now(SteadyClock::now()) > media_time(next.pts) + 0.5 * frame_period) {
      ++stats.late_frames;
    }
    SR_RETURN_IF_ERROR(present_picture(&next.frame, next.has_original ? &next.original : nullptr, true, next.pts));
    on_screen = queue_head;
    queue_head = (queue_head + 1) % static_cast<int>(slots.size());
    --queued;
    return Status::ok();
  }

  // Presents every queued frame at its time (the stream ended, or the frame
  // size changes); a quit drops the rest.
  Status flush_queue() {
    while (queued > 0 && !quit) SR_RETURN_IF_ERROR(present_oldest(true));
    queued = 0;
    return Status::ok();
  }

  void allocate_slots() {
    for (Slot& slot : slots) {
      slot.frame.allocate(s.frame_size.width, s.frame_size.height);
      if (original_tex) slot.original.allocate(s.original_size.width, s.original_size.height);
    }
  }

  Status create_texture(SDL_Texture** tex, Size size) {
    if (*tex) SDL_DestroyTexture(*tex);
    *tex = SDL_CreateTexture(renderer, SDL_PIXELFORMAT_IYUV, SDL_TEXTUREACCESS_STREAMING, size.width, size.height);
    if (!*tex)
      return unsupported("display: cannot create a " + std::to_string(size.width) + "x" +
                         std::to_string(size.height) + " texture: " + sdl_error());
    return Status::ok();
  }

  // ---- audio -------------------------------------------------------------

  static void SDLCALL audio_callback(void* user, Uint8* stream, int len) {
    static_cast<Impl*>(user)->fill(reinterpret_cast<float*>(stream), len / static_cast<int>(sizeof(float)));
  }

  // The device thread: copies ring samples that are due at played_pos,
  // silence where there are none yet (a gap, an underrun), and drops samples
  // whose time has passed (audio that came after the clock).
  void fill(float* out, int values) {
    const int64_t frames = values / channels;
    std::lock_guard<std::mutex> lock(mutex);
    const int64_t start = played_pos;
    int64_t done = 0;
    while (done < frames) {
      if (ring_count == 0) {
        std::memset(out + done * channels, 0, static_cast<std::size_t>((frames - done) * channels) * sizeof(float));
        if (played_any) starved = true;
        played_pos += frames - done;
        done = frames;
        break;
      }
      if (head_pos > played_pos) {
        const int64_t k = std::min(head_pos - played_pos, frames - done);
        std::memset(out + done * channels, 0, static_cast<std::size_t>(k * channels) * sizeof(float));
        played_pos += k;
        done += k;
        continue;
      }
      if (head_pos < played_pos) {
        const int64_t k = std::min(played_pos - head_pos, ring_count);
        ring_head = (ring_head + k) % ring_frames;
        ring_count -= k;
        head_pos += k;
        dropped_samples += k;
        continue;
      }
      const int64_t k = std::min({ring_count, frames - done, ring_frames - ring_head});
      std::memcpy(out + done * channels, ring.data() + ring_head * channels,
                  static_cast<std::size_t>(k * channels) * sizeof(float));
      ring_head = (ring_head + k) % ring_frames;
      ring_count -= k;
      head_pos += k;
      played_pos += k;
      done += k;
      played_any = true;
    }
    callback_pos = start;
    callback_frames = frames;
    callback_time = SteadyClock::now();
    ++callbacks;
  }

  // Appends `frames` samples (nullptr: silence) at the ring's tail. When the
  // ring is full it waits for the device (timed waits that keep answering
  // events); before playback starts nothing drains it, so the oldest samples
  // are dropped instead.
  Status push(const float* samples, int64_t frames) {
    while (frames > 0) {
      int64_t k = 0;
      {
        std::lock_guard<std::mutex> lock(mutex);
        if (!started && ring_count + frames > ring_frames) {
          const int64_t drop = std::min(ring_count, ring_count + frames - ring_frames);
          ring_head = (ring_head + drop) % ring_frames;
          ring_count -= drop;
          head_pos += drop;
          dropped_samples += drop;
        }
        if (starved) {
          ++stats.audio_underruns;
          starved = false;
        }
        const int64_t tail = (ring_head + ring_count) % ring_frames;
        k = std::min({frames, ring_frames - ring_count, ring_frames - tail});
        if (k > 0) {
          float* dst = ring.data() + tail * channels;
          if (samples) std::memcpy(dst, samples, static_cast<std::size_t>(k * channels) * sizeof(float));
          else std::memset(dst, 0, static_cast<std::size_t>(k * channels) * sizeof(float));
          ring_count += k;
        }
      }
      if (k > 0) {
        frames -= k;
        if (samples) samples += k * channels;
        continue;
      }
      if (quit) return Status::ok();
      // Full while playing: the device frees a span per callback; a stuck
      // device (no callback for kAudioStallSeconds, not paused) drops the rest.
      wait_events(5);
      std::lock_guard<std::mutex> lock(mutex);
      if (!paused && seconds_since(callback_time, SteadyClock::now()) > kAudioStallSeconds) {
        dropped_samples += frames;
        return Status::ok();
      }
    }
    return Status::ok();
  }

  int64_t tail_pos_locked() const { return head_pos + ring_count; }

  Status configure_resampler(const AVFrame* f) {
    if (swr && f->format == swr_in_format && f->sample_rate == swr_in_rate &&
        av_channel_layout_compare(&f->ch_layout, &swr_in_layout) == 0)
      return Status::ok();
    // A new input format (open, or a change mid-stream: rare, so the
    // allocation here is outside the steady state).
    swr_free(&swr);
    AVChannelLayout out_layout;
    av_channel_layout_default(&out_layout, channels);
    AVChannelLayout in_layout;
    if (f->ch_layout.nb_channels > 0) av_channel_layout_copy(&in_layout, &f->ch_layout);
    else av_channel_layout_default(&in_layout, 2);
    const int err = swr_alloc_set_opts2(&swr, &out_layout, AV_SAMPLE_FMT_FLT, rate, &in_layout,
                                        static_cast<AVSampleFormat>(f->format), f->sample_rate, 0, nullptr);
    av_channel_layout_uninit(&out_layout);
    if (err < 0 || swr_init(swr) < 0) {
      av_channel_layout_uninit(&in_layout);
      swr_free(&swr);
      return unsupported("display: cannot resample the audio (" + std::to_string(f->sample_rate) + " Hz, " +
                         std::to_string(f->ch_layout.nb_channels) + " channels) to the device's " +
                         std::to_string(rate) + " Hz");
    }
    av_channel_layout_uninit(&swr_in_layout);
    swr_in_layout = in_layout;
    swr_in_format = f->format;
    swr_in_rate = f->sample_rate;
    return Status::ok();
  }

  // Resamples one decoded frame into the ring at its place on the timeline.
  Status queue_frame(const AVFrame* f) {
    SR_RETURN_IF_ERROR(configure_resampler(f));
    int64_t skip = 0;  // output samples to drop (overlap with what is queued)
    const int64_t pts = f->best_effort_timestamp;
    if (pts != AV_NOPTS_VALUE) {
      const double media = static_cast<double>(pts) * s.audio_time_base.num / s.audio_time_base.den -
                           static_cast<double>(swr_get_delay(swr, rate)) / rate;
      const int64_t pos = std::llround(media * rate);
      int64_t tail = 0;
      {
        std::lock_guard<std::mutex> lock(mutex);
        if (!have_timeline) {
          head_pos = pos;
          have_timeline = true;
        }
        tail = tail_pos_locked();
      }
      const int64_t slack = std::llround(kAudioResyncSeconds * rate);
      if (pos > tail + slack && pos - tail < std::llround(kAudioMaxGapSeconds * rate)) {
        SR_RETURN_IF_ERROR(push(nullptr, pos - tail));
      } else if (pos < tail - slack) {
        skip = tail - pos;
      }
    } else if (!have_timeline) {
      std::lock_guard<std::mutex> lock(mutex);
      head_pos = played_pos;
      have_timeline = true;
    }
    const AVSampleFormat fmt = static_cast<AVSampleFormat>(f->format);
    const int bytes = av_get_bytes_per_sample(fmt);
    const bool planar = av_sample_fmt_is_planar(fmt);
    const int in_channels = f->ch_layout.nb_channels > 0 ? f->ch_layout.nb_channels : 2;
    // Feed the frame in slices whose output fits the scratch buffer.
    int slice = std::max(1, f->nb_samples);
    while (slice > 1 && swr_get_out_samples(swr, slice) > kResampleChunkFrames) slice /= 2;
    std::array<const uint8_t*, kMaxAudioChannels> in{};
    for (int offset = 0; offset < f->nb_samples; offset += slice) {
      const int n = std::min(slice, f->nb_samples - offset);
      if (planar)
        for (int c = 0; c < in_channels; ++c) in[c] = f->extended_data[c] + static_cast<std::ptrdiff_t>(offset) * bytes;
      else
        in[0] = f->extended_data[0] + static_cast<std::ptrdiff_t>(offset) * bytes * in_channels;
      uint8_t* out[1] = {reinterpret_cast<uint8_t*>(scratch.data())};
      const int got = swr_convert(swr, out, kResampleChunkFrames, in.data(), n);
      if (got < 0) return internal_error("display: audio resampling failed: " + av::error_string(got));
      const int64_t first = std::min<int64_t>(skip, got);
      skip -= first;
      if (first > 0) {
        std::lock_guard<std::mutex> lock(mutex);
        dropped_samples += first;
      }
      if (got > first) SR_RETURN_IF_ERROR(push(scratch.data() + first * channels, got - first));
    }
    return Status::ok();
  }

  // Audio that cannot be played (no decoder, no device) is a warning: the
  // video still plays, by the system clock.
  Status open_audio() {
    const AVCodecParameters* par = s.audio;
    const AVCodec* codec = avcodec_find_decoder(par->codec_id);
    if (!codec) {
      warn(std::string("no decoder for the audio codec ") + avcodec_get_name(par->codec_id) +
           ": playing without sound");
      return Status::ok();
    }
    if (par->ch_layout.nb_channels > kMaxAudioChannels) {
      warn(std::to_string(par->ch_layout.nb_channels) + " audio channels (at most 64): playing without sound");
      return Status::ok();
    }
    decoder = avcodec_alloc_context3(codec);
    decoded = av_frame_alloc();
    if (!decoder || !decoded) return {StatusCode::kNoMemory, "display: cannot allocate the audio decoder"};
    int err = avcodec_parameters_to_context(decoder, par);
    if (err >= 0) {
      decoder->pkt_timebase = AVRational{s.audio_time_base.num, s.audio_time_base.den};
      err = avcodec_open2(decoder, codec, nullptr);
    }
    if (err < 0) {
      warn("cannot open the " + std::string(codec->name) + " audio decoder (" + av::error_string(err) +
           "): playing without sound");
      avcodec_free_context(&decoder);
      return Status::ok();
    }

    if (SDL_InitSubSystem(SDL_INIT_AUDIO) != 0) {
      warn("no audio device (" + sdl_error() + "): playing without sound, paced by the system clock");
      return Status::ok();
    }
    sdl_audio = true;
    SDL_AudioSpec want{}, have{};
    want.freq = par->sample_rate > 0 ? par->sample_rate : 48000;
    want.format = AUDIO_F32SYS;
    want.channels = static_cast<Uint8>(par->ch_layout.nb_channels == 1 ? 1 : 2);
    want.samples = 1024;  // ~21 ms at 48 kHz: the granularity of the audio clock's updates
    want.callback = &Impl::audio_callback;
    want.userdata = this;
    // The format stays float (SDL converts for the hardware); rate and
    // channels follow the device, libswresample converts to them.
    audio_device = SDL_OpenAudioDevice(nullptr, 0, &want, &have,
                                       SDL_AUDIO_ALLOW_FREQUENCY_CHANGE | SDL_AUDIO_ALLOW_CHANNELS_CHANGE);
    if (!audio_device) {
      warn("no audio device (" + sdl_error() + "): playing without sound, paced by the system clock");
      return Status::ok();
    }
    rate = have.freq;
    channels = have.channels;
    // One device buffer is still to be heard when the callback has run (an
    // estimate: SDL does not report the hardware's latency).
    latency_seconds = static_cast<double>(have.samples) / rate;
    ring_frames = std::max<int64_t>(static_cast<int64_t>(s.audio_buffer_seconds * rate), 4 * have.samples);
    ring.assign(static_cast<std::size_t>(ring_frames * channels), 0.0f);
    scratch.assign(static_cast<std::size_t>(kResampleChunkFrames * channels), 0.0f);
    // Build the resampler for the decoder's announced format now, so the
    // first packet does not allocate it.
    AVFrame probe{};
    probe.format = decoder->sample_fmt;
    probe.sample_rate = decoder->sample_rate > 0 ? decoder->sample_rate : want.freq;
    if (decoder->ch_layout.nb_channels > 0) probe.ch_layout = decoder->ch_layout;
    else av_channel_layout_default(&probe.ch_layout, 2);
    if (probe.format >= 0) SR_RETURN_IF_ERROR(configure_resampler(&probe));
    use_audio_clock = true;
    stats.audio_clock = true;
    return Status::ok();
  }

  void release() {
    SdlLeaksExempt exempt;
    if (audio_device) {
      SDL_CloseAudioDevice(audio_device);  // joins the callback thread
      audio_device = 0;
    }
    if (frame_tex) SDL_DestroyTexture(frame_tex);
    if (original_tex) SDL_DestroyTexture(original_tex);
    frame_tex = original_tex = nullptr;
    if (renderer) SDL_DestroyRenderer(renderer);
    renderer = nullptr;
    if (window) SDL_DestroyWindow(window);
    window = nullptr;
    if (sdl_audio) SDL_QuitSubSystem(SDL_INIT_AUDIO);
    if (sdl_video) SDL_QuitSubSystem(SDL_INIT_VIDEO | SDL_INIT_EVENTS);
    if (sdl_audio || sdl_video) SDL_Quit();
    sdl_audio = sdl_video = false;
    avcodec_free_context(&decoder);
    av_frame_free(&decoded);
    swr_free(&swr);
    av_channel_layout_uninit(&swr_in_layout);
    swr_in_format = -1;
    use_audio_clock = false;
  }
};

DisplayOutput::DisplayOutput() : impl_(std::make_unique<Impl>()) {}
DisplayOutput::~DisplayOutput() { impl_->release(); }

Status DisplayOutput::open(const DisplaySettings& settings) {
  if (impl_->window) return invalid_argument("display: already open");
  auto positive = [](Size z) { return z.width > 0 && z.height > 0; };
  if (!positive(settings.frame_size) || !positive(settings.frame_display))
    return invalid_argument("display: the frame size and display size must be positive");
  const bool has_original = positive(settings.original_size);
  if (has_original != positive(settings.original_display))
    return invalid_argument("display: the original size and display size must both be set or both be 0x0");
  if (settings.frame_rate.num <= 0 || settings.frame_rate.den <= 0 || settings.time_base.num <= 0 ||
      settings.time_base.den <= 0)
    return invalid_argument("display: the frame rate and time base must be positive");
  if (settings.audio && (settings.audio_time_base.num <= 0 || settings.audio_time_base.den <= 0))
    return invalid_argument("display: the audio time base must be positive");
  impl_ = std::make_unique<Impl>();  // a fresh state after an earlier close()
  Impl& m = *impl_;
  m.s = settings;
  m.s.audio = nullptr;  // only read here
  m.frame_period = static_cast<double>(settings.frame_rate.den) / settings.frame_rate.num;

  // Our own SIGINT/SIGTERM handling stays in charge (the pipeline stops
  // cleanly on them); SDL would otherwise turn them into SDL_QUIT.
  SdlLeaksExempt exempt;
  SDL_SetHint(SDL_HINT_NO_SIGNAL_HANDLERS, "1");
  SDL_SetHint(SDL_HINT_RENDER_SCALE_QUALITY, "linear");
  if (SDL_InitSubSystem(SDL_INIT_VIDEO | SDL_INIT_EVENTS) != 0)
    return io_error("display: cannot open a window (" + sdl_error() + "); is DISPLAY set?");
  m.sdl_video = true;
  // SDL falls back to its offscreen driver when no display answers: a
  // window nobody sees is an error, unless asked for by SDL_VIDEODRIVER.
  const char* driver = SDL_GetCurrentVideoDriver();
  const char* asked = SDL_getenv("SDL_VIDEODRIVER");
  if (driver && (std::strcmp(driver, "offscreen") == 0 || std::strcmp(driver, "dummy") == 0) &&
      !(asked && std::strcmp(asked, driver) == 0)) {
    const char* display = SDL_getenv("DISPLAY");
    m.release();
    return io_error(std::string("display: no screen to open a window on (DISPLAY=") + (display ? display : "") +
                    " does not answer, and no Wayland or KMS display)");
  }

  // Decoded video is limited range; HD content is BT.709, SD BT.601 (what
  // players assume when the stream does not say; the frames carry no tag).
  SDL_SetYUVConversionMode(SDL_YUV_CONVERSION_AUTOMATIC);

  // The window opens at the picture's display size, shrunk (keeping the
  // aspect) to fit the screen's usable area.
  int w = settings.frame_display.width, h = settings.frame_display.height;
  SDL_Rect usable{};
  if (SDL_GetDisplayUsableBounds(0, &usable) == 0 && usable.w > 0 && usable.h > 0 && (w > usable.w || h > usable.h)) {
    const SDL_Rect fit = letterbox(usable.w, usable.h, settings.frame_display);
    w = std::max(1, fit.w);
    h = std::max(1, fit.h);
  }
  // Hidden until the renderer exists: an OpenGL renderer on a window made
  // without SDL_WINDOW_OPENGL makes SDL destroy and recreate the X window, so
  // a window shown now would flash on screen, vanish and come back as
  // another window (a window manager or a test that found the first one is
  // left holding a dead window id).
  Uint32 flags = SDL_WINDOW_RESIZABLE | SDL_WINDOW_HIDDEN;
  if (settings.fullscreen) flags |= SDL_WINDOW_FULLSCREEN_DESKTOP;
  m.window = SDL_CreateWindow(settings.title.c_str(), SDL_WINDOWPOS_CENTERED, SDL_WINDOWPOS_CENTERED, w, h, flags);
  if (!m.window) {
    Status st = io_error("display: cannot open a window: " + sdl_error());
    m.release();
    return st;
  }
  // No vsync: show() paces to the media clock; a vsynced present would add
  // up to a refresh period of blocking on top.
  m.renderer = SDL_CreateRenderer(m.window, -1, SDL_RENDERER_ACCELERATED);
  if (!m.renderer) m.renderer = SDL_CreateRenderer(m.window, -1, SDL_RENDERER_SOFTWARE);
  if (!m.renderer) {
    Status st = unsupported("display: no renderer for the window: " + sdl_error());
    m.release();
    return st;
  }
  Status st = m.create_texture(&m.frame_tex, settings.frame_size);
  if (st.is_ok() && has_original) st = m.create_texture(&m.original_tex, settings.original_size);
  if (st.is_ok() && settings.audio) {
    m.s.audio = settings.audio;
    st = m.open_audio();
    m.s.audio = nullptr;
  }
  if (!st.is_ok()) {
    m.release();
    return st;
  }
  // With audio on the clock, frames wait in a queue so that the audio of
  // the next ~0.2 s is decoded before its video is due: the reader delivers
  // a frame's audio together with it (demux order), which would leave the
  // device starving. Two device buffers (~43 ms), a frame of interleaving
  // and the scheduler's jitter fit in 0.2 s.
  int queue = settings.queue_frames;
  if (queue < 0)
    queue = m.audio_device && settings.pace
                ? std::clamp(static_cast<int>(std::ceil(0.2 / m.frame_period)), 3, 16)
                : 0;
  if (!settings.pace) queue = 0;
  m.queue_capacity = queue;
  if (queue > 0) {
    m.slots.resize(static_cast<std::size_t>(queue) + 1);
    m.allocate_slots();
  }
  SDL_ShowWindow(m.window);
  // A black window until the first frame.
  SDL_SetRenderDrawColor(m.renderer, 0, 0, 0, 255);
  SDL_RenderClear(m.renderer);
  SDL_RenderPresent(m.renderer);
  m.pump();
  m.resized = false;  // the window's first size is not a resize
  return Status::ok();
}

Size DisplayOutput::drawable_size() const {
  int w = 0, h = 0;
  if (impl_->renderer) SDL_GetRendererOutputSize(impl_->renderer, &w, &h);
  return {w, h};
}

std::string DisplayOutput::renderer_name() const {
  SDL_RendererInfo info{};
  if (!impl_->renderer || SDL_GetRendererInfo(impl_->renderer, &info) != 0 || !info.name) return "";
  return info.name;
}

Status DisplayOutput::show(const Image420& frame, const Image420* original, int64_t pts) {
  Impl& m = *impl_;
  if (!m.window) return invalid_argument("display: show() before open()");
  if (m.quit) return Status::ok();
  if (frame.width() != m.s.frame_size.width || frame.height() != m.s.frame_size.height)
    return invalid_argument("display: a " + std::to_string(frame.width()) + "x" + std::to_string(frame.height()) +
                            " frame given to a window opened for " + std::to_string(m.s.frame_size.width) + "x" +
                            std::to_string(m.s.frame_size.height));
  m.pump();
  if (m.slots.empty()) {
    // Synchronous: wait for this frame's time, present it, return.
    SR_RETURN_IF_ERROR(m.wait_until(m.media_time(pts), &frame, original));
    if (m.quit) return Status::ok();
    return m.present_picture(&frame, original, true, pts);
  }
  // Queued: present the oldest frames (waiting for their time) until a slot
  // is free, copy this one in, and return.
  while (m.queued == m.queue_capacity) {
    SR_RETURN_IF_ERROR(m.present_oldest(true));
    if (m.quit) return Status::ok();
  }
  Impl::Slot& slot = m.slots[static_cast<std::size_t>((m.queue_head + m.queued) % m.slots.size())];
  paste(frame, slot.frame, 0, 0);
  slot.has_original = original && m.original_tex;
  if (slot.has_original) {
    if (original->width() != m.s.original_size.width || original->height() != m.s.original_size.height)
      return invalid_argument("display: the original picture is not " + std::to_string(m.s.original_size.width) +
                              "x" + std::to_string(m.s.original_size.height));
    paste(*original, slot.original, 0, 0);
  }
  slot.pts = pts;
  ++m.queued;
  // What is already due goes out now, without waiting.
  while (m.started && m.queued > 0 && !m.quit && !m.paused &&
         m.clock_now(SteadyClock::now()) >= m.media_time(m.slots[static_cast<std::size_t>(m.queue_head)].pts))
    SR_RETURN_IF_ERROR(m.present_oldest(false));
  return Status::ok();
}

Status DisplayOutput::write_audio_packet(AVPacket* packet) {
  Impl& m = *impl_;
  if (!m.audio_device || !m.decoder) return Status::ok();
  if (m.quit) return Status::ok();
  m.pump();
  int err = avcodec_send_packet(m.decoder, packet);
  for (;;) {
    // A full decoder (EAGAIN) gives its frames first, then takes the packet.
    int got = 0;
    while ((got = avcodec_receive_frame(m.decoder, m.decoded)) >= 0) {
      Status st = m.queue_frame(m.decoded);
      av_frame_unref(m.decoded);
      SR_RETURN_IF_ERROR(st);
    }
    if (got != AVERROR(EAGAIN) && got != AVERROR_EOF) ++m.stats.audio_decode_errors;
    if (err != AVERROR(EAGAIN)) break;
    err = avcodec_send_packet(m.decoder, packet);
    if (err == AVERROR(EAGAIN)) break;  // cannot happen after draining; never loop on it
  }
  // A corrupt packet is skipped (the audio has a short gap), not an error of
  // the whole playback.
  if (err < 0 && err != AVERROR(EAGAIN) && err != AVERROR_EOF) ++m.stats.audio_decode_errors;
  return Status::ok();
}

bool DisplayOutput::quit_requested() const { return impl_->quit; }

bool DisplayOutput::take_resize(Size* drawable) {
  Impl& m = *impl_;
  if (m.window) m.pump();
  if (!m.resized) return false;
  m.resized = false;
  if (drawable) *drawable = drawable_size();
  return true;
}

Status DisplayOutput::set_frame_size(Size stored, Size display) {
  Impl& m = *impl_;
  if (!m.window) return invalid_argument("display: set_frame_size() before open()");
  if (stored.width <= 0 || stored.height <= 0 || display.width <= 0 || display.height <= 0)
    return invalid_argument("display: the frame size and display size must be positive");
  if (stored == m.s.frame_size) {
    m.s.frame_display = display;
    return Status::ok();
  }
  // The queued frames have the old size: they go out first, at their times.
  SR_RETURN_IF_ERROR(m.flush_queue());
  // Keep the old texture until the new one exists (a failure leaves the
  // display as it was).
  SDL_Texture* tex = nullptr;
  SR_RETURN_IF_ERROR(m.create_texture(&tex, stored));
  SDL_DestroyTexture(m.frame_tex);
  m.frame_tex = tex;
  m.s.frame_size = stored;
  m.s.frame_display = display;
  m.frame_stale = true;
  m.allocate_slots();
  return Status::ok();
}

std::size_t DisplayOutput::memory_bytes() const {
  const Impl& m = *impl_;
  std::size_t bytes = (m.ring.size() + m.scratch.size()) * sizeof(float);
  for (const Impl::Slot& slot : m.slots) bytes += slot.frame.storage_bytes() + slot.original.storage_bytes();
  return bytes;
}

Status DisplayOutput::close() {
  Impl& m = *impl_;
  if (!m.window) return Status::ok();
  Status flushed = m.flush_queue();
  // Let the queued audio play out: at most what the ring holds, plus a
  // second for the device's own buffer; a quit cuts it short.
  if (m.audio_device && m.started && !m.quit) {
    if (m.paused) m.set_paused(false);
    const auto limit = SteadyClock::now() + std::chrono::seconds(1) +
                       std::chrono::duration_cast<SteadyClock::duration>(
                           std::chrono::duration<double>(static_cast<double>(m.ring_frames) / m.rate));
    for (;;) {
      int64_t left = 0;
      {
        std::lock_guard<std::mutex> lock(m.mutex);
        left = m.ring_count;
      }
      if (left == 0 || m.quit || m.paused || SteadyClock::now() >= limit) break;
      m.wait_events(10);
    }
    // The last span is in the device's buffer: give it its time.
    std::this_thread::sleep_for(std::chrono::duration<double>(2 * m.latency_seconds));
  }
  {
    std::lock_guard<std::mutex> lock(m.mutex);
    m.stats.audio_dropped_samples = m.dropped_samples;
  }
  m.release();
  return flushed;
}

const DisplayStats& DisplayOutput::stats() const {
  Impl& m = *impl_;
  if (m.audio_device) {
    std::lock_guard<std::mutex> lock(m.mutex);
    m.stats.audio_dropped_samples = m.dropped_samples;
  }
  return m.stats;
}

}  // namespace sr
