#pragma once
// Counts heap allocations made by the project's own code in the steady state
// (the shape of Eigen's test/nomalloc.cpp). Linked into the programs and the
// tests as an object library that replaces the global operator new and
// interposes malloc, calloc, realloc, posix_memalign, aligned_alloc and
// memalign.
//  - operator new is counted on every thread while the counter is armed
//    (libav and x264 are C and never call it);
//  - the malloc family is counted while armed only on a thread inside a
//    ProjectScope, so libav's own per-packet allocations are not charged to
//    us, but our code inside the scope is.
// Under AddressSanitizer (which owns malloc) only operator new is counted.
#include <cstdint>

// 1 when a sanitizer owns malloc (then only operator new is counted). GCC
// says so with __SANITIZE_ADDRESS__ / __SANITIZE_THREAD__; clang 14 only
// through __has_feature.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define SR_SANITIZER_OWNS_MALLOC 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define SR_SANITIZER_OWNS_MALLOC 1
#endif
#endif
#ifndef SR_SANITIZER_OWNS_MALLOC
#define SR_SANITIZER_OWNS_MALLOC 0
#endif

namespace sr::platform {

// True when this binary links the counter (the replacements are active).
bool alloc_counter_linked();
void alloc_counter_arm();
void alloc_counter_disarm();
// Allocations counted since the last arm().
int64_t alloc_counter_count();
// True when malloc-family calls are counted too (not under a sanitizer).
bool alloc_counter_counts_malloc();

// Marks project code on this thread for malloc counting (nestable).
class ProjectScope {
 public:
  ProjectScope();
  ~ProjectScope();
  ProjectScope(const ProjectScope&) = delete;
  ProjectScope& operator=(const ProjectScope&) = delete;
};

}  // namespace sr::platform
