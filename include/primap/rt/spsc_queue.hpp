#pragma once
/// \file spsc_queue.hpp
/// Bounded, wait-free single-producer single-consumer ring (after Erik Rigtorp's SPSCQueue).
///
/// Used by the real-time daemon to hand telemetry from the real-time thread to a publisher
/// thread without locks, allocation or blocking on the real-time side.

#include <atomic>
#include <cstddef>
#include <cstring>
#include <type_traits>

namespace primap {
namespace rt {
namespace detail {

/// Size [bytes] assumed for a cache line when separating data touched by different threads.
/// A fixed 64 rather than std::hardware_destructive_interference_size: GCC >= 12 warns
/// (-Winterference-size) when that constant is used in a header because its value depends on
/// -mtune, which would make the layout of these types differ between translation units.
inline constexpr std::size_t cache_line_size = 64;

}  // namespace detail

/// Bounded FIFO for exactly one producer thread and one consumer thread.
///
/// \tparam T        element type; must be trivially copyable (elements are copied as bytes,
///                  so a push or pop is a bounded memcpy that cannot throw or allocate).
/// \tparam Capacity maximum number of elements held at once (>= 1).
///
/// Storage is a fixed-size member array: constructing the queue allocates nothing beyond the
/// object itself, and no call allocates afterwards. The object is `Capacity * sizeof(T)` bytes
/// plus a few cache lines, so large queues belong in static storage or a heap object created at
/// configuration time, not on a real-time thread's stack.
///
/// Threading contract: try_push() is called only by the producer thread, try_pop() only by the
/// consumer thread; size_approx(), empty_approx() and capacity() may be called by either.
/// Both sides are wait-free: every call completes in a bounded number of steps, never spins,
/// never blocks, never takes a lock.
///
/// Invariants: head_ (next slot to read) is written only by the consumer, tail_ (next slot to
/// write) only by the producer; the ring has Capacity + 1 slots and is empty iff head_ == tail_,
/// full iff tail_ + 1 == head_ (mod Capacity + 1). Each side keeps a cached copy of the other
/// side's index and reloads it (acquire) only when the cache says full or empty, so in steady
/// state a call touches no cache line written by the other thread except the element itself.
///
/// Rejected pushes are the producer's business: try_push() returns false when the queue is
/// full and the producer counts drops itself (e.g. a telemetry-overflow counter), which keeps
/// this type free of any shared counter the consumer would have to read.
template <typename T, std::size_t Capacity>
class SpscQueue {
  static_assert(std::is_trivially_copyable_v<T>,
                "SpscQueue<T>: T must be trivially copyable (elements are copied as bytes)");
  static_assert(Capacity >= 1, "SpscQueue: Capacity must be at least 1");
  static_assert(Capacity < static_cast<std::size_t>(-1) / 2, "SpscQueue: Capacity too large");
  static_assert(std::atomic<std::size_t>::is_always_lock_free,
                "SpscQueue needs lock-free std::atomic<std::size_t>");

 public:
  using value_type = T;

  SpscQueue() noexcept = default;
  SpscQueue(const SpscQueue&) = delete;
  SpscQueue& operator=(const SpscQueue&) = delete;

  /// Maximum number of elements held at once.
  static constexpr std::size_t capacity() noexcept { return Capacity; }

  /// Producer only. Copies `value` into the queue.
  /// \return true when enqueued; false (nothing changed) when the queue is full.
  bool try_push(const T& value) noexcept {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);  // only we write it
    const std::size_t next = increment(tail);
    if (next == head_cache_) {
      // Looks full with the cached head: refresh it once, never wait for the consumer.
      head_cache_ = head_.load(std::memory_order_acquire);
      if (next == head_cache_) return false;
    }
    std::memcpy(slot(tail), &value, sizeof(T));
    // Release: the element bytes are visible before the consumer sees the new tail.
    tail_.store(next, std::memory_order_release);
    return true;
  }

  /// Consumer only. Moves the oldest element into `out`.
  /// \return true when an element was taken; false (out untouched) when the queue is empty.
  bool try_pop(T& out) noexcept {
    const std::size_t head = head_.load(std::memory_order_relaxed);  // only we write it
    if (head == tail_cache_) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (head == tail_cache_) return false;
    }
    std::memcpy(&out, slot(head), sizeof(T));
    // Release: our read of the slot completes before the producer may overwrite it.
    head_.store(increment(head), std::memory_order_release);
    return true;
  }

  /// Number of elements held, in [0, Capacity]. Called by the producer it may over-count
  /// (elements the consumer is taking right now), called by the consumer it may under-count
  /// (elements being pushed right now); it is exact when the other side is idle. A third thread
  /// gets an estimate clamped to [0, Capacity].
  std::size_t size_approx() const noexcept {
    // head_ first: whichever side calls, the tail_ loaded afterwards is not behind it.
    const std::size_t head = head_.load(std::memory_order_acquire);
    const std::size_t tail = tail_.load(std::memory_order_acquire);
    const std::size_t n = tail >= head ? tail - head : tail + kSlots - head;
    return n > Capacity ? Capacity : n;
  }

  /// size_approx() == 0.
  bool empty_approx() const noexcept { return size_approx() == 0; }

 private:
  static constexpr std::size_t kSlots = Capacity + 1;  // one slot stays free: full != empty

  static constexpr std::size_t increment(std::size_t i) noexcept {
    // A compare instead of a modulo: Capacity need not be a power of two.
    return i + 1 == kSlots ? 0 : i + 1;
  }
  unsigned char* slot(std::size_t i) noexcept { return storage_ + i * sizeof(T); }
  const unsigned char* slot(std::size_t i) const noexcept { return storage_ + i * sizeof(T); }

  // Four separate lines: consumer-written head_, the producer's private copy of it, the
  // producer-written tail_, and the consumer's private copy of that.
  alignas(detail::cache_line_size) std::atomic<std::size_t> head_{0};
  alignas(detail::cache_line_size) std::size_t head_cache_{0};  // producer's view of head_
  alignas(detail::cache_line_size) std::atomic<std::size_t> tail_{0};
  alignas(detail::cache_line_size) std::size_t tail_cache_{0};  // consumer's view of tail_
  // Raw bytes: T need not be default-constructible; trivially copyable T may be copied through
  // an unsigned char array and back ([basic.types.general]/2).
  // The class is over-aligned, so sizeof is a multiple of the line size and the last slot
  // never shares a line with a neighbouring object (C++17 aligned new honours this on the heap).
  alignas(detail::cache_line_size) alignas(T) unsigned char storage_[kSlots * sizeof(T)];
};

}  // namespace rt
}  // namespace primap
