#pragma once
// Allocations that fail on purpose, for fuzz_pipeline_allocfail (the idea of
// videolan/dav1d:tests/libfuzzer/alloc_fail.c). Linking alloc_fail.cpp
// replaces malloc, calloc, realloc, posix_memalign, memalign, aligned_alloc,
// valloc, pvalloc and every operator new of the program: while armed, the
// N-th of them returns NULL (operator new throws std::bad_alloc, its
// nothrow forms return nullptr), and with `persistent` every one after it
// too. libav's av_malloc is posix_memalign, so libav fails as well as our own
// code. Unarmed, they forward to AddressSanitizer's allocator untouched.
//
// Thread safety: the counter is shared by all threads (the decode thread's
// allocations count too), so with more than one thread which allocation is
// the N-th depends on scheduling; the fuzz target runs one thread when armed.
#include <cstdint>

namespace sr::fuzz {

// Counts allocations from now on; allocation `nth` (1-based) fails, and with
// `persistent` all later ones. nth = 0 counts without failing.
void alloc_fail_arm(uint64_t nth, bool persistent);
void alloc_fail_disarm();
// Prints a stack trace (AddressSanitizer's) at the first failure of each arm.
void alloc_fail_trace(bool enabled);
// Allocations seen since the last arm (including the ones that failed).
uint64_t alloc_fail_seen();
// True when an allocation has been made to fail since the last arm.
bool alloc_fail_fired();

}  // namespace sr::fuzz
