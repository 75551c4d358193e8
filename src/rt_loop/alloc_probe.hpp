#pragma once
/// \file alloc_probe.hpp
/// Per-thread allocation counter of the daemon ("Timing": after warm-up the
/// real-time thread performs no allocation).
///
/// alloc_probe.cpp, linked into primap-rt-loop, replaces glibc's malloc family (malloc, calloc,
/// realloc, free, memalign, posix_memalign, aligned_alloc, valloc, pvalloc) with thin
/// forwarders to glibc's own implementation (__libc_malloc and friends) that also count calls
/// made by a thread that has armed the probe. glibc documents such replacement ("Replacing
/// malloc"): every allocation of the process, including those inside libstdc++'s operator new,
/// LCM and libc itself, goes through these functions. The counter is a thread_local of the
/// initial-exec TLS model, so counting is one TLS load and increment, never a lock or an
/// allocation; threads that did not arm the probe pay one TLS load per allocation.
///
/// The real-time thread arms the probe when warm-up ends and reads the count at shutdown; the
/// summary reports it as `rt_allocations_after_warmup`. The `--selftest-rt-alloc` flag makes
/// the thread allocate once after arming, which proves the probe fires.

#include <cstdint>

namespace primap {
namespace daemon {
namespace alloc_probe {

/// Starts counting the calling thread's allocations (from zero).
void arm_this_thread() noexcept;
/// Stops counting for the calling thread (the count is kept).
void disarm_this_thread() noexcept;
/// Allocation calls (malloc, calloc, realloc, memalign, posix_memalign, aligned_alloc, valloc,
/// pvalloc) the calling thread made while armed.
std::uint64_t this_thread_count() noexcept;
/// True when the replacement allocator is linked in (in primap-rt-loop, except in a build under
/// ASan/TSan/MSan, where alloc_probe.cpp is a stub: see there).
bool installed() noexcept;
/// Allocates and frees one small block through an opaque call the optimiser cannot elide
/// (the --selftest-rt-alloc hook).
void allocate_once_for_selftest() noexcept;

}  // namespace alloc_probe
}  // namespace daemon
}  // namespace primap
