// See alloc_fail.h. AddressSanitizer defines malloc and friends (and
// operator new) as weak symbols that alias its __interceptor_* functions, so
// a strong definition here takes their place for the whole process, shared
// libav included (the executable exports them), and forwards to ASan by the
// __interceptor_ name: ASan still sees every block, so leaks, overflows and
// double frees are still reported. Linker --wrap (dav1d's way) would not
// reach Debian's shared libav, which calls malloc through its PLT.
#include "tests/fuzz/alloc_fail.h"

#include <atomic>
#include <cerrno>
#include <cstddef>
#include <new>

// This file itself is compiled without sanitizers or coverage
// (tests/fuzz/CMakeLists.txt): these functions run inside ASan's own
// initialisation (dlsym allocates), before any instrumentation may run.
// Linking it without -fsanitize=address fails: no __interceptor_malloc.

// The project builds with -fvisibility=hidden; these must be exported from
// the executable so that the shared libraries (libav, libstdc++, glibc's
// dlerror) bind to them instead of to glibc's allocator.
#define SR_EXPORT __attribute__((visibility("default")))

extern "C" {
void* __interceptor_malloc(std::size_t size);
void* __interceptor_calloc(std::size_t count, std::size_t size);
void* __interceptor_realloc(void* p, std::size_t size);
int __interceptor_posix_memalign(void** out, std::size_t align, std::size_t size);
void* __interceptor_memalign(std::size_t align, std::size_t size);
void* __interceptor_aligned_alloc(std::size_t align, std::size_t size);
void* __interceptor_valloc(std::size_t size);
void* __interceptor_pvalloc(std::size_t size);
void __interceptor_free(void* p);
void __sanitizer_print_stack_trace();
}

namespace {

std::atomic<bool> g_armed{false};
std::atomic<uint64_t> g_seen{0};
std::atomic<uint64_t> g_nth{0};
std::atomic<bool> g_persistent{false};
std::atomic<bool> g_fired{false};
std::atomic<bool> g_trace{false};

// True when this allocation is to fail.
bool should_fail() {
  if (!g_armed.load(std::memory_order_relaxed)) return false;
  const uint64_t n = g_seen.fetch_add(1, std::memory_order_relaxed) + 1;
  const uint64_t nth = g_nth.load(std::memory_order_relaxed);
  if (nth == 0) return false;
  const bool fail = n == nth || (n > nth && g_persistent.load(std::memory_order_relaxed));
  // The first failure of a run prints where it happened, when asked: the
  // stack is what docs/FUZZING.md needs to name the code that swallowed or
  // mishandled it.
  if (fail && !g_fired.exchange(true, std::memory_order_relaxed) && g_trace.load(std::memory_order_relaxed))
    __sanitizer_print_stack_trace();
  return fail;
}

void* new_or_throw(std::size_t size) {
  if (should_fail()) throw std::bad_alloc();
  if (void* p = __interceptor_malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}

void* new_aligned_or_throw(std::size_t size, std::align_val_t align) {
  if (should_fail()) throw std::bad_alloc();
  void* p = nullptr;
  const std::size_t a = static_cast<std::size_t>(align) < sizeof(void*) ? sizeof(void*) : static_cast<std::size_t>(align);
  if (__interceptor_posix_memalign(&p, a, size == 0 ? 1 : size) == 0) return p;
  throw std::bad_alloc();
}

}  // namespace

namespace sr::fuzz {

void alloc_fail_arm(uint64_t nth, bool persistent) {
  g_seen.store(0);
  g_nth.store(nth);
  g_persistent.store(persistent);
  g_fired.store(false);
  g_armed.store(true);
}

void alloc_fail_trace(bool enabled) { g_trace.store(enabled); }
void alloc_fail_disarm() { g_armed.store(false); }
uint64_t alloc_fail_seen() { return g_seen.load(); }
bool alloc_fail_fired() { return g_fired.load(); }

}  // namespace sr::fuzz

extern "C" {

SR_EXPORT void* malloc(std::size_t size) {
  if (should_fail()) return nullptr;
  return __interceptor_malloc(size);
}
SR_EXPORT void* calloc(std::size_t count, std::size_t size) {
  if (should_fail()) return nullptr;
  return __interceptor_calloc(count, size);
}
SR_EXPORT void* realloc(void* p, std::size_t size) {
  // realloc(p, 0) frees: never turn that into a failure (p would leak).
  if (size != 0 && should_fail()) return nullptr;
  return __interceptor_realloc(p, size);
}
SR_EXPORT int posix_memalign(void** out, std::size_t align, std::size_t size) {
  if (should_fail()) return ENOMEM;
  return __interceptor_posix_memalign(out, align, size);
}
SR_EXPORT void* memalign(std::size_t align, std::size_t size) {
  if (should_fail()) return nullptr;
  return __interceptor_memalign(align, size);
}
SR_EXPORT void* aligned_alloc(std::size_t align, std::size_t size) {
  if (should_fail()) return nullptr;
  return __interceptor_aligned_alloc(align, size);
}
SR_EXPORT void* valloc(std::size_t size) {
  if (should_fail()) return nullptr;
  return __interceptor_valloc(size);
}
SR_EXPORT void* pvalloc(std::size_t size) {
  if (should_fail()) return nullptr;
  return __interceptor_pvalloc(size);
}

}  // extern "C"

SR_EXPORT void* operator new(std::size_t size) { return new_or_throw(size); }
SR_EXPORT void* operator new[](std::size_t size) { return new_or_throw(size); }
SR_EXPORT void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  if (should_fail()) return nullptr;
  return __interceptor_malloc(size == 0 ? 1 : size);
}
SR_EXPORT void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  if (should_fail()) return nullptr;
  return __interceptor_malloc(size == 0 ? 1 : size);
}
SR_EXPORT void* operator new(std::size_t size, std::align_val_t align) { return new_aligned_or_throw(size, align); }
SR_EXPORT void* operator new[](std::size_t size, std::align_val_t align) { return new_aligned_or_throw(size, align); }
SR_EXPORT void* operator new(std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
  try {
    return new_aligned_or_throw(size, align);
  } catch (const std::bad_alloc&) {
    return nullptr;
  }
}
SR_EXPORT void* operator new[](std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
  try {
    return new_aligned_or_throw(size, align);
  } catch (const std::bad_alloc&) {
    return nullptr;
  }
}
// Every block above comes from ASan's malloc family, so every delete frees.
SR_EXPORT void operator delete(void* p) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete[](void* p) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete(void* p, std::size_t) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete[](void* p, std::size_t) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete(void* p, std::align_val_t) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete[](void* p, std::align_val_t) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete(void* p, std::size_t, std::align_val_t) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete(void* p, const std::nothrow_t&) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete[](void* p, const std::nothrow_t&) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept { __interceptor_free(p); }
SR_EXPORT void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept { __interceptor_free(p); }
