/// \file alloc_probe.cpp
/// The replacement malloc family that counts per-thread allocations (see alloc_probe.hpp).
/// Link into an executable only (a shared library would not interpose reliably).
///
/// Under AddressSanitizer, ThreadSanitizer or MemorySanitizer (docs/verification.md) the
/// sanitizer runtime owns malloc: a replacement forwarding to glibc would hide every heap
/// access from it (and mix two heaps). There the probe compiles to a stub that is "not
/// installed": nothing is replaced, installed() is false, counts stay 0, and the summary reports
/// rt_allocations_after_warmup = -1 (not measured). UBSan alone does not touch malloc.

#include "alloc_probe.hpp"

#include <cerrno>
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define PRIMAP_ALLOC_PROBE_STUB 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || \
    __has_feature(memory_sanitizer)
#define PRIMAP_ALLOC_PROBE_STUB 1
#endif
#endif

#ifdef PRIMAP_ALLOC_PROBE_STUB

namespace primap {
namespace daemon {
namespace alloc_probe {

void arm_this_thread() noexcept {}
void disarm_this_thread() noexcept {}
std::uint64_t this_thread_count() noexcept {
  return 0;
}
bool installed() noexcept {
  return false;
}

void allocate_once_for_selftest() noexcept {
  void* (*volatile do_malloc)(std::size_t) = &std::malloc;
  void (*volatile do_free)(void*) = &std::free;
  do_free(do_malloc(64));
}

}  // namespace alloc_probe
}  // namespace daemon
}  // namespace primap

#else  // the real probe

extern "C" {
// glibc's implementation, exported under these names for exactly this purpose.
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void* __libc_valloc(std::size_t);
void* __libc_pvalloc(std::size_t);
void __libc_free(void*);
}

namespace {
// Initial-exec TLS: a fixed offset from the thread pointer, no __tls_get_addr (which could
// itself allocate) and no constructor.
__attribute__((tls_model("initial-exec"))) thread_local bool t_armed = false;
__attribute__((tls_model("initial-exec"))) thread_local std::uint64_t t_count = 0;

inline void note() noexcept {
  if (__builtin_expect(t_armed, 0)) ++t_count;
}
}  // namespace

extern "C" {

void* malloc(std::size_t n) noexcept {
  note();
  return __libc_malloc(n);
}
void* calloc(std::size_t a, std::size_t b) noexcept {
  note();
  return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) noexcept {
  note();
  return __libc_realloc(p, n);
}
void free(void* p) noexcept {
  __libc_free(p);
}
void* memalign(std::size_t align, std::size_t n) noexcept {
  note();
  return __libc_memalign(align, n);
}
void* aligned_alloc(std::size_t align, std::size_t n) noexcept {
  note();
  return __libc_memalign(align, n);
}
int posix_memalign(void** out, std::size_t align, std::size_t n) noexcept {
  note();
  if (align < sizeof(void*) || (align & (align - 1)) != 0) return EINVAL;
  void* p = __libc_memalign(align, n);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}
void* valloc(std::size_t n) noexcept {
  note();
  return __libc_valloc(n);
}
void* pvalloc(std::size_t n) noexcept {
  note();
  return __libc_pvalloc(n);
}

}  // extern "C"

namespace primap {
namespace daemon {
namespace alloc_probe {

void arm_this_thread() noexcept {
  t_count = 0;
  t_armed = true;
}
void disarm_this_thread() noexcept {
  t_armed = false;
}
std::uint64_t this_thread_count() noexcept {
  return t_count;
}
bool installed() noexcept {
  return true;
}

void allocate_once_for_selftest() noexcept {
  // Through a volatile pointer: GCC removes a visible malloc/free pair otherwise.
  void* (*volatile do_malloc)(std::size_t) = &malloc;
  void (*volatile do_free)(void*) = &free;
  do_free(do_malloc(64));
}

}  // namespace alloc_probe
}  // namespace daemon
}  // namespace primap

#endif  // PRIMAP_ALLOC_PROBE_STUB
