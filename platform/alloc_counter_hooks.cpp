// Replacement allocation functions that feed the counter of
// alloc_counter.h. Built as an object library so that linking it is a
// decision of each program, never an accident of static-library ordering.
#include <atomic>
#include <cstdlib>
#include <new>

#include "platform/alloc_counter.h"

namespace sr::platform {
extern std::atomic<bool> g_alloc_armed;
extern std::atomic<int64_t> g_alloc_count;
extern std::atomic<bool> g_alloc_hooks_linked;
extern thread_local int g_project_depth;
}  // namespace sr::platform

namespace {

using sr::platform::g_alloc_armed;
using sr::platform::g_alloc_count;

struct MarkLinked {
  MarkLinked() { sr::platform::g_alloc_hooks_linked.store(true); }
} mark_linked;

inline void count_new() {
  if (g_alloc_armed.load(std::memory_order_relaxed)) g_alloc_count.fetch_add(1, std::memory_order_relaxed);
}

void* checked_malloc(std::size_t size) {
  count_new();
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}

void* checked_aligned(std::size_t size, std::size_t align) {
  count_new();
  void* p = nullptr;
  if (posix_memalign(&p, align < sizeof(void*) ? sizeof(void*) : align, size == 0 ? 1 : size) == 0) return p;
  throw std::bad_alloc();
}

}  // namespace

void* operator new(std::size_t size) { return checked_malloc(size); }
void* operator new[](std::size_t size) { return checked_malloc(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  count_new();
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  count_new();
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new(std::size_t size, std::align_val_t align) { return checked_aligned(size, static_cast<std::size_t>(align)); }
void* operator new[](std::size_t size, std::align_val_t align) { return checked_aligned(size, static_cast<std::size_t>(align)); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

#if !SR_SANITIZER_OWNS_MALLOC
// glibc exports its allocator under these names, so an interposed malloc can
// count and forward without recursion.
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);

namespace {
inline void count_malloc() {
  if (sr::platform::g_project_depth > 0 && g_alloc_armed.load(std::memory_order_relaxed))
    g_alloc_count.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace

void* malloc(std::size_t size) {
  count_malloc();
  return __libc_malloc(size);
}
void* calloc(std::size_t n, std::size_t size) {
  count_malloc();
  return __libc_calloc(n, size);
}
void* realloc(void* p, std::size_t size) {
  count_malloc();
  return __libc_realloc(p, size);
}
int posix_memalign(void** out, std::size_t align, std::size_t size) {
  count_malloc();
  void* p = __libc_memalign(align, size);
  if (!p) return 12;  // ENOMEM
  *out = p;
  return 0;
}
void* aligned_alloc(std::size_t align, std::size_t size) {
  count_malloc();
  return __libc_memalign(align, size);
}
void* memalign(std::size_t align, std::size_t size) {
  count_malloc();
  return __libc_memalign(align, size);
}
}
#endif
