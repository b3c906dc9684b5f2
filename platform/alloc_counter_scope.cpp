// The parts of the allocation counter every binary has; the replacements of
// operator new and malloc live in alloc_counter_hooks.cpp (object library).
#include <atomic>

#include "platform/alloc_counter.h"

namespace sr::platform {

// Shared with alloc_counter_hooks.cpp.
std::atomic<bool> g_alloc_armed{false};
std::atomic<int64_t> g_alloc_count{0};
std::atomic<bool> g_alloc_hooks_linked{false};
thread_local int g_project_depth = 0;

bool alloc_counter_linked() { return g_alloc_hooks_linked.load(std::memory_order_relaxed); }
void alloc_counter_arm() {
  g_alloc_count.store(0, std::memory_order_relaxed);
  g_alloc_armed.store(true, std::memory_order_release);
}
void alloc_counter_disarm() { g_alloc_armed.store(false, std::memory_order_release); }
int64_t alloc_counter_count() { return g_alloc_count.load(std::memory_order_relaxed); }
bool alloc_counter_counts_malloc() {
#if SR_SANITIZER_OWNS_MALLOC
  return false;
#else
  return alloc_counter_linked();
#endif
}

ProjectScope::ProjectScope() { ++g_project_depth; }
ProjectScope::~ProjectScope() { --g_project_depth; }

}  // namespace sr::platform
