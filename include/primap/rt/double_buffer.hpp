#pragma once
/// \file double_buffer.hpp
/// Lock-free hand-over of a prepared configuration from a non-real-time writer to a real-time
/// reader: two slots, a publication counter and the reader's acknowledgement.
///
/// Used by the daemon to hand new mapping gains, computed by the thermal supervisor off the
/// real-time thread, to the real-time thread, which takes them at a cycle boundary
/// (docs/rt-loop.md, "Thermal re-weighting"). Unlike LatestValue (a triple buffer that lets the
/// writer overwrite values the reader never sees), every publication here is taken by the reader
/// before the next one is written: the writer waits for the acknowledgement (try_publish() fails
/// meanwhile, it never blocks) and the reader never waits.

#include <atomic>
#include <cstdint>
#include <type_traits>
#include <utility>

#include "primap/rt/spsc_queue.hpp"  // detail::cache_line_size

namespace primap {
namespace rt {

/// Two-slot, acknowledged hand-over for exactly one writer thread and one reader thread.
///
/// \tparam T the configuration. Copy semantics: T is copied by its copy assignment (try_publish,
///           try_take); that assignment must not allocate, lock or throw. Trivially copyable
///           types qualify, and so do fixed-size Eigen objects such as primap::PointingMapping
///           (tests/unit/control/test_weight_transition.cpp counts the allocations of that copy).
///           take_with() and publish_with() avoid the copy altogether and work on the slot in
///           place.
///
/// Protocol. Publication g (g = 1, 2, ...) lives in slot g mod 2. `published_` holds the
/// newest g, `taken_` the newest g the reader has finished with.
///  - writer: only when taken_ == published_ (the reader has finished with the newest
///    publication, and so with every older one) it fills the other slot, (published_ + 1) mod 2,
///    then stores published_ + 1 (release);
///  - reader: loads published_ (acquire); if it is newer than what it took, it reads that
///    publication's slot, then stores taken_ = g (release).
/// So the writer never writes the slot the reader reads: the one slot the reader may read is
/// that of the newest publication, and the writer writes only the other one, and only after
/// the reader's release of taken_ has ordered the reader's reads of it (the slot the writer
/// now reuses held publication g - 1, which the reader finished before it acknowledged g - 1,
/// let alone g) before the writer's writes. The reader sees a slot only through the acquire of
/// published_ that follows the writer's complete fill, so it never sees half a configuration.
/// Each side does one or two atomic operations per call: wait-free, lock-free, no allocation.
///
/// Threading contract: the writer calls writable(), try_publish(), publish_with() and
/// publications(); the reader calls has_new(), try_take(), take_with() and taken(). Either
/// may start first.
template <typename T>
class DoubleBuffer {
  static_assert(std::is_copy_assignable_v<T>, "DoubleBuffer<T>: T must be copy-assignable");
  static_assert(std::atomic<std::uint64_t>::is_always_lock_free,
                "DoubleBuffer needs lock-free std::atomic<std::uint64_t>");

 public:
  using value_type = T;

  /// Both slots start as copies of `initial`; nothing is published.
  explicit DoubleBuffer(const T& initial = T{}) : slots_{Slot{initial}, Slot{initial}} {}
  DoubleBuffer(const DoubleBuffer&) = delete;
  DoubleBuffer& operator=(const DoubleBuffer&) = delete;

  // ---- writer ----

  /// Writer only. True when the reader has taken the newest publication (or there is none), so
  /// a new one can be written now.
  bool writable() const noexcept { return taken_.load(std::memory_order_acquire) == written_; }

  /// Writer only. Publishes a copy of `value` when writable(); returns false (and writes
  /// nothing) while the reader has not yet taken the previous publication.
  bool try_publish(const T& value) noexcept {
    return publish_with([&value](T& slot) noexcept {
      slot = value;
      return true;
    });
  }

  /// Writer only. When writable(), calls `fill(T& slot)` on the free slot (which holds an older
  /// configuration, not necessarily the newest) and publishes it if fill returns true. Returns
  /// true when a new publication was made. fill runs on the writer's thread and may take its
  /// time; the reader meanwhile keeps using the other slot.
  template <typename Fill>
  bool publish_with(Fill&& fill) noexcept(noexcept(std::declval<Fill&>()(std::declval<T&>()))) {
    if (!writable()) return false;
    const std::uint64_t next = written_ + 1;
    if (!fill(slots_[next & 1U].value)) return false;
    written_ = next;
    published_.store(next, std::memory_order_release);
    return true;
  }

  /// Writer only. Publications made so far.
  std::uint64_t publications() const noexcept { return written_; }

  // ---- reader ----

  /// Reader only. True when a publication is waiting to be taken.
  bool has_new() const noexcept { return published_.load(std::memory_order_acquire) != read_; }

  /// Reader only. When a publication is waiting, copies it into `out`, acknowledges it and
  /// returns true; else leaves `out` and returns false.
  bool try_take(T& out) noexcept {
    return take_with([&out](const T& v) noexcept { out = v; });
  }

  /// Reader only. When a publication is waiting, calls `use(const T&)` on its slot (the writer
  /// does not touch that slot until use has returned), acknowledges it and returns true; else
  /// returns false without calling use.
  template <typename Use>
  bool take_with(Use&& use) noexcept(noexcept(std::declval<Use&>()(std::declval<const T&>()))) {
    const std::uint64_t g = published_.load(std::memory_order_acquire);
    if (g == read_) return false;
    use(static_cast<const T&>(slots_[g & 1U].value));
    read_ = g;
    taken_.store(g, std::memory_order_release);
    return true;
  }

  /// Reader only. Publications taken so far.
  std::uint64_t taken() const noexcept { return read_; }

 private:
  struct alignas(detail::cache_line_size) Slot {
    T value;
  };

  Slot slots_[2];
  alignas(detail::cache_line_size) std::atomic<std::uint64_t> published_{0};  // newest publication
  alignas(detail::cache_line_size) std::atomic<std::uint64_t> taken_{
      0};                                                      // newest one the reader finished
  alignas(detail::cache_line_size) std::uint64_t written_{0};  // writer-private copy of published_
  alignas(detail::cache_line_size) std::uint64_t read_{0};     // reader-private copy of taken_
};

}  // namespace rt
}  // namespace primap
