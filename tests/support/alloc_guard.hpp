#pragma once
// Allocation guard for tests: counts every global operator new and every malloc/calloc/realloc
// made by the process while armed. Include in exactly ONE translation unit of a test executable
// (it defines the replacement allocation functions). malloc is interposed by defining it in the
// executable and forwarding to glibc's __libc_malloc, so allocations from inside libstdc++ and
// other libraries are seen too.
//
// Under AddressSanitizer, ThreadSanitizer or MemorySanitizer the sanitizer runtime owns malloc
// and operator new; replacing them would hide every heap access from it. There nothing is
// replaced, kAllocGuardActive is false, AllocationCounter::count() stays 0, and the tests call
// PRIMAP_SKIP_WITHOUT_ALLOC_GUARD() to report themselves skipped instead of passing vacuously
// (docs/verification.md).

#include <atomic>
#include <cstddef>
#include <cstdlib>
#include <new>

#include "sanitizer.hpp"

namespace primap_test {
inline constexpr bool kAllocGuardActive = !kHeapSanitizer;
}  // namespace primap_test

/// In a test body: skip the rest (and say why) when the allocation counter is not installed.
#define PRIMAP_SKIP_WITHOUT_ALLOC_GUARD()                                                      \
  do {                                                                                         \
    if (!primap_test::kAllocGuardActive)                                                       \
      GTEST_SKIP() << "allocation counter (tests/support/alloc_guard.hpp) not installed: the " \
                   << primap_test::kSanitizerName                                              \
                   << " runtime owns malloc (docs/verification.md)";                           \
  } while (0)

#if !PRIMAP_TEST_HEAP_SANITIZER
extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);
}
#endif

namespace primap_test {
inline std::atomic<bool> g_alloc_armed{false};
inline std::atomic<long> g_alloc_count{0};

/// Scope that counts allocations made while it is alive (any thread).
class AllocationCounter {
 public:
  AllocationCounter() noexcept {
    g_alloc_count.store(0);
    g_alloc_armed.store(true);
  }
  ~AllocationCounter() { g_alloc_armed.store(false); }
  long count() const noexcept { return g_alloc_count.load(); }
  AllocationCounter(const AllocationCounter&) = delete;
  AllocationCounter& operator=(const AllocationCounter&) = delete;
};

inline void note_alloc() noexcept {
  if (g_alloc_armed.load(std::memory_order_relaxed))
    g_alloc_count.fetch_add(1, std::memory_order_relaxed);
}
}  // namespace primap_test

#if !PRIMAP_TEST_HEAP_SANITIZER
extern "C" {
void* malloc(std::size_t n) {
  primap_test::note_alloc();
  return __libc_malloc(n);
}
void* calloc(std::size_t a, std::size_t b) {
  primap_test::note_alloc();
  return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) {
  primap_test::note_alloc();
  return __libc_realloc(p, n);
}
void free(void* p) {
  __libc_free(p);
}
}

void* operator new(std::size_t n) {
  primap_test::note_alloc();
  if (void* p = __libc_malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  return operator new(n);
}
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  primap_test::note_alloc();
  return __libc_malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t& t) noexcept {
  return operator new(n, t);
}
void* operator new(std::size_t n, std::align_val_t a) {
  primap_test::note_alloc();
  if (void* p = __libc_memalign(static_cast<std::size_t>(a), n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) {
  return operator new(n, a);
}
void operator delete(void* p) noexcept {
  __libc_free(p);
}
void operator delete[](void* p) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  __libc_free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  __libc_free(p);
}
#endif  // !PRIMAP_TEST_HEAP_SANITIZER
