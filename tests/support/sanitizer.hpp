#pragma once
// Which sanitizer runtime this test executable is built with (docs/verification.md). Tests whose
// subject is the heap itself (allocation counters replacing malloc or operator new) cannot run
// under a runtime that owns malloc; they skip with a reason instead.
//   PRIMAP_TEST_HEAP_SANITIZER: 1 under ASan, TSan or MSan, else 0.
//   primap_test::kSanitizerName: "AddressSanitizer", "ThreadSanitizer", ... or "" (none).

#if defined(__SANITIZE_ADDRESS__)
#define PRIMAP_TEST_HEAP_SANITIZER 1
#define PRIMAP_TEST_SANITIZER_NAME "AddressSanitizer"
#elif defined(__SANITIZE_THREAD__)
#define PRIMAP_TEST_HEAP_SANITIZER 1
#define PRIMAP_TEST_SANITIZER_NAME "ThreadSanitizer"
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define PRIMAP_TEST_HEAP_SANITIZER 1
#define PRIMAP_TEST_SANITIZER_NAME "AddressSanitizer"
#elif __has_feature(thread_sanitizer)
#define PRIMAP_TEST_HEAP_SANITIZER 1
#define PRIMAP_TEST_SANITIZER_NAME "ThreadSanitizer"
#elif __has_feature(memory_sanitizer)
#define PRIMAP_TEST_HEAP_SANITIZER 1
#define PRIMAP_TEST_SANITIZER_NAME "MemorySanitizer"
#endif
#endif
#ifndef PRIMAP_TEST_HEAP_SANITIZER
#define PRIMAP_TEST_HEAP_SANITIZER 0
#define PRIMAP_TEST_SANITIZER_NAME ""
#endif

namespace primap_test {
inline constexpr bool kHeapSanitizer = PRIMAP_TEST_HEAP_SANITIZER != 0;
inline constexpr const char* kSanitizerName = PRIMAP_TEST_SANITIZER_NAME;
}  // namespace primap_test
