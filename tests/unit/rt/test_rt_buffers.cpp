// Tests of the lock-free hand-off buffers: rt::SpscQueue, rt::LatestValue and rt::DoubleBuffer.
//
// Single-thread tests compare against a std::deque model; two-thread stress tests push a long
// seeded sequence (count overridable: PRIMAP_RT_STRESS_ITEMS, default 10 million, and
// PRIMAP_RT_STRESS_WRITES, default 5 million) and check order, completeness and (for
// LatestValue) that no torn or backwards value is seen. The DoubleBuffer stress test hands over
// PRIMAP_RT_STRESS_HANDOVERS (default 200000) configurations with forced interleavings and checks
// that none is torn, skipped or repeated; the same harness first shows it catches a broken buffer.

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <memory>
#include <random>
#include <thread>

#include "primap/rt/double_buffer.hpp"
#include "primap/rt/latest_value.hpp"
#include "primap/rt/spsc_queue.hpp"
#include "sanitizer.hpp"

namespace {

using primap::rt::DoubleBuffer;
using primap::rt::LatestValue;
using primap::rt::SpscQueue;

static_assert(std::atomic<std::size_t>::is_always_lock_free);
static_assert(std::atomic<unsigned>::is_always_lock_free);
// Over-aligned to a cache line, and big enough for four index lines plus the slots: the
// indices cannot share lines with each other or with the elements.
static_assert(alignof(SpscQueue<char, 1>) >= 64);
static_assert(sizeof(SpscQueue<char, 1>) >= 5 * 64);
static_assert(alignof(LatestValue<char>) >= 64);
static_assert(SpscQueue<int, 7>::capacity() == 7);

// splitmix64: the reference generator of the seeded payloads.
constexpr std::uint64_t splitmix64(std::uint64_t x) noexcept {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

// Debug and sanitizer builds run several times slower: their default counts are divided by
// this (an explicit environment count is used as given).
#if defined(NDEBUG) && !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
constexpr std::uint64_t kSlowBuildDivisor = 1;
#else
constexpr std::uint64_t kSlowBuildDivisor = 5;
#endif

std::uint64_t env_count(const char* name, std::uint64_t fallback) {
  fallback /= kSlowBuildDivisor;
  const char* v = std::getenv(name);
  if (v == nullptr || *v == '\0') return fallback;
  const unsigned long long n = std::strtoull(v, nullptr, 10);
  return n == 0 ? fallback : static_cast<std::uint64_t>(n);
}

// Trivially copyable but not default-constructible: the queue must not need T().
struct NoDefault {
  explicit NoDefault(int v) : value(v) {}
  int value;
};
static_assert(std::is_trivially_copyable_v<NoDefault>);
static_assert(!std::is_default_constructible_v<NoDefault>);

TEST(SpscQueue, EmptyPopFailsAndLeavesOutputUntouched) {
  SpscQueue<int, 4> q;
  int out = 12345;
  EXPECT_FALSE(q.try_pop(out));
  EXPECT_EQ(out, 12345);
  EXPECT_EQ(q.size_approx(), 0U);
  EXPECT_TRUE(q.empty_approx());
}

TEST(SpscQueue, FifoOrderFullAndEmpty) {
  SpscQueue<int, 4> q;
  for (int i = 1; i <= 4; ++i) {
    EXPECT_TRUE(q.try_push(i * 10));
    EXPECT_EQ(q.size_approx(), static_cast<std::size_t>(i));
  }
  EXPECT_FALSE(q.try_push(50)) << "a full queue must reject, not overwrite";
  EXPECT_EQ(q.size_approx(), 4U);
  for (int i = 1; i <= 4; ++i) {
    int out = 0;
    ASSERT_TRUE(q.try_pop(out));
    EXPECT_EQ(out, i * 10);
  }
  int out = -1;
  EXPECT_FALSE(q.try_pop(out));
  EXPECT_EQ(out, -1);
  // Space freed by the pops is usable again.
  EXPECT_TRUE(q.try_push(60));
  ASSERT_TRUE(q.try_pop(out));
  EXPECT_EQ(out, 60);
}

TEST(SpscQueue, CapacityOneAlternates) {
  SpscQueue<std::uint64_t, 1> q;
  for (std::uint64_t i = 0; i < 100; ++i) {
    ASSERT_TRUE(q.try_push(i));
    ASSERT_FALSE(q.try_push(i + 1000));
    std::uint64_t out = 0;
    ASSERT_TRUE(q.try_pop(out));
    ASSERT_EQ(out, i);
    ASSERT_FALSE(q.try_pop(out));
  }
}

// Random interleaving of pushes and pops on a non-power-of-two ring, checked op by op against
// std::deque with the same capacity rule: wraps the indices around many times.
TEST(SpscQueue, RandomOpsMatchDequeModelAcrossWrapAround) {
  constexpr std::size_t kCap = 5;
  SpscQueue<std::uint32_t, kCap> q;
  std::deque<std::uint32_t> model;
  std::mt19937 rng(20240611U);
  std::uniform_int_distribution<int> coin(0, 99);
  std::uint32_t next = 0;
  std::size_t pushed = 0;
  for (int step = 0; step < 20000; ++step) {
    if (coin(rng) < 52) {
      const bool expect_ok = model.size() < kCap;
      ASSERT_EQ(q.try_push(next), expect_ok) << "step " << step;
      if (expect_ok) {
        model.push_back(next);
        ++pushed;
      }
      ++next;
    } else {
      std::uint32_t out = 0xFFFFFFFFU;
      const bool expect_ok = !model.empty();
      ASSERT_EQ(q.try_pop(out), expect_ok) << "step " << step;
      if (expect_ok) {
        ASSERT_EQ(out, model.front()) << "step " << step;
        model.pop_front();
      }
    }
    ASSERT_EQ(q.size_approx(), model.size()) << "step " << step;
  }
  EXPECT_GT(pushed, 100 * (kCap + 1)) << "the test must wrap the ring many times";
}

TEST(SpscQueue, HoldsTypesWithoutDefaultConstructor) {
  SpscQueue<NoDefault, 3> q;
  EXPECT_TRUE(q.try_push(NoDefault{7}));
  EXPECT_TRUE(q.try_push(NoDefault{8}));
  NoDefault out{0};
  ASSERT_TRUE(q.try_pop(out));
  EXPECT_EQ(out.value, 7);
  ASSERT_TRUE(q.try_pop(out));
  EXPECT_EQ(out.value, 8);
}

struct Item {
  std::uint64_t index;
  std::uint64_t payload;  // splitmix64(seed + index)
};

// Producer pushes seeded items 0, 1, ... (retrying on full) until it has pushed n or a time
// budget runs out (a loaded shared machine may not get through n: that is not a failure, the
// count is reported); the consumer checks that every pushed item arrives exactly once, in order.
// At least min_items must get through: many times the ring's capacity, so the two threads really
// interleaved (a full ring can only take more after the consumer popped).
struct SpscStressResult {
  std::uint64_t pushed;
  double seconds;
};

template <std::size_t Cap>
SpscStressResult spsc_stress(std::uint64_t n, std::uint64_t min_items, std::uint64_t seed) {
  auto q = std::make_unique<SpscQueue<Item, Cap>>();
  const auto t0 = std::chrono::steady_clock::now();
  const auto budget_end = t0 + std::chrono::seconds(10);
  std::atomic<bool> producer_done{false};
  std::atomic<std::uint64_t> pushed_total{0};
  std::uint64_t rejected_pushes = 0;  // the producer's own drop count, as documented
  std::thread producer([&] {
    std::uint64_t i = 0;
    for (; i < n; ++i) {
      const Item it{i, splitmix64(seed + i)};
      bool budget_over = false;
      for (unsigned tries = 1; !q->try_push(it); ++tries) {
        ++rejected_pushes;
        // Spin a while before yielding: on a loaded machine a yield can hand the core to
        // another process for a whole time slice.
        if ((tries & 0x3FFU) != 0U) continue;
        if (std::chrono::steady_clock::now() > budget_end) {
          budget_over = true;
          break;
        }
        std::this_thread::yield();
      }
      if (budget_over) break;
      if ((i & 0xFFFU) == 0U && std::chrono::steady_clock::now() > budget_end) {
        ++i;
        break;
      }
    }
    pushed_total.store(i, std::memory_order_relaxed);
    producer_done.store(true, std::memory_order_release);
  });
  std::uint64_t expected = 0;
  std::uint64_t first_bad_index = ~0ULL;
  std::uint64_t bad = 0;
  bool lost = false;
  Item it{};
  unsigned empty_pops = 0;
  for (;;) {
    // Read the flag before popping: once the producer is done, everything it pushed is in the
    // ring, so an empty ring then means the remaining items were lost.
    const bool done = producer_done.load(std::memory_order_acquire);
    if (!q->try_pop(it)) {
      if (done) {
        lost = expected != pushed_total.load(std::memory_order_relaxed);
        break;
      }
      if ((++empty_pops & 0x3FFU) == 0U) std::this_thread::yield();
      continue;
    }
    if (it.index != expected || it.payload != splitmix64(seed + expected)) {
      if (bad == 0) first_bad_index = expected;
      ++bad;
    }
    ++expected;
  }
  producer.join();
  const std::uint64_t pushed = pushed_total.load();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_FALSE(lost) << "items lost: only " << expected << " of " << pushed << " arrived";
  EXPECT_EQ(bad, 0U) << "first wrong item at position " << first_bad_index;
  EXPECT_EQ(expected, pushed);
  EXPECT_FALSE(q->try_pop(it)) << "nothing beyond the items pushed";
  EXPECT_EQ(q->size_approx(), 0U);
  EXPECT_GE(pushed, min_items) << "too few items got through in the budget to show interleaving";
  EXPECT_GE(min_items, 100 * (Cap + 1)) << "the test's own floor must wrap the ring many times";
  std::printf(
      "[ figures  ] SpscQueue<Item,%zu>: %llu of %llu items in %.3f s (%.1f Mitems/s), "
      "%llu rejected pushes (full)%s\n",
      Cap, static_cast<unsigned long long>(pushed), static_cast<unsigned long long>(n), s,
      static_cast<double>(pushed) / s / 1e6, static_cast<unsigned long long>(rejected_pushes),
      pushed < n ? " -- stopped by the time budget (loaded machine)" : "");
  return {pushed, s};
}

TEST(SpscQueue, TwoThreadStressOrderAndCompleteness) {
  spsc_stress<1024>(env_count("PRIMAP_RT_STRESS_ITEMS", 10000000ULL), 500000, 0xC0FFEEULL);
}

TEST(SpscQueue, TwoThreadStressSmallOddRing) {
  // A 3-slot ring is full or empty most of the time: exercises the cached-index refresh paths.
  const std::uint64_t n = env_count("PRIMAP_RT_STRESS_ITEMS", 10000000ULL) / 10;
  spsc_stress<3>(n, 4000, 0xBADC0DEULL);
}

TEST(LatestValue, ReadBeforeAnyWriteGivesInitialAndNotNew) {
  LatestValue<int> lv(-7);
  int out = 0;
  EXPECT_FALSE(lv.has_new());
  EXPECT_FALSE(lv.read(out));
  EXPECT_EQ(out, -7);
  LatestValue<double> zero;  // value-initialised by default
  double d = 1.0;
  EXPECT_FALSE(zero.read(d));
  EXPECT_EQ(d, 0.0);
}

TEST(LatestValue, NewFlagAndOverwriteSemantics) {
  LatestValue<int> lv(0);
  int out = 0;
  lv.write(1);
  EXPECT_TRUE(lv.has_new());
  EXPECT_TRUE(lv.read(out));
  EXPECT_EQ(out, 1);
  EXPECT_FALSE(lv.has_new());
  EXPECT_FALSE(lv.read(out));
  EXPECT_EQ(out, 1) << "no new value: still the latest one";
  lv.write(2);
  lv.write(3);
  lv.write(4);
  EXPECT_TRUE(lv.read(out));
  EXPECT_EQ(out, 4) << "intermediate values are dropped, the newest wins";
  EXPECT_FALSE(lv.read(out));
  EXPECT_EQ(out, 4);
}

// Random interleavings against a one-variable model: every slot permutation is visited.
TEST(LatestValue, RandomInterleavingMatchesModel) {
  LatestValue<std::uint64_t> lv(0);
  std::uint64_t model_latest = 0;
  bool model_new = false;
  std::mt19937_64 rng(77U);
  for (std::uint64_t step = 1; step < 50000; ++step) {
    if ((rng() & 1U) != 0U) {
      lv.write(step);
      model_latest = step;
      model_new = true;
    } else {
      std::uint64_t out = 0;
      ASSERT_EQ(lv.read(out), model_new) << "step " << step;
      ASSERT_EQ(out, model_latest) << "step " << step;
      model_new = false;
    }
  }
}

// All fields derived from one counter; a torn copy mixes two counters and fails check().
template <std::size_t Words>
struct Stamped {
  std::uint64_t c[Words];
  std::uint64_t checksum;

  static Stamped make(std::uint64_t n) noexcept {
    Stamped s{};
    for (std::size_t i = 0; i < Words; ++i) s.c[i] = n;
    s.checksum = splitmix64(n);
    return s;
  }
  bool consistent() const noexcept {
    for (std::size_t i = 1; i < Words; ++i) {
      if (c[i] != c[0]) return false;
    }
    return checksum == splitmix64(c[0]);
  }
};

// The writer writes counters 1, 2, ... until it has written at least n values AND the reader
// has taken at least min_fresh new ones, or a time budget runs out. Every new value the reader
// takes is a slot exchange racing the writer, so min_fresh new values are the evidence of real
// interleaving: the test fails without them; a loaded machine that does not get through n
// writes in the budget is reported, not failed.
template <std::size_t Words>
void latest_value_stress(std::uint64_t n, std::uint64_t min_fresh) {
  using S = Stamped<Words>;
  auto lv = std::make_unique<LatestValue<S>>(S::make(0));
  std::atomic<bool> go{false};
  std::atomic<bool> done{false};
  std::atomic<std::uint64_t> final_value{0};
  std::atomic<std::uint64_t> fresh_seen{0};  // published by the reader for the writer's stop rule
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(8);
  bool timed_out = false;
  std::thread writer([&] {
    while (!go.load(std::memory_order_acquire)) std::this_thread::yield();
    std::uint64_t i = 0;
    for (;;) {
      lv->write(S::make(++i));
      // Yield now and then so that, sharing a core, the reader still runs between writes.
      if ((i & 0xFFU) == 0U) {
        if (i >= n && fresh_seen.load(std::memory_order_relaxed) >= min_fresh) break;
        if (std::chrono::steady_clock::now() > deadline) {
          timed_out = true;
          break;
        }
        std::this_thread::yield();
      }
    }
    final_value.store(i, std::memory_order_relaxed);
    done.store(true, std::memory_order_release);
  });
  std::uint64_t last = 0;
  std::uint64_t torn = 0;
  std::uint64_t backwards = 0;
  std::uint64_t flag_wrong = 0;
  std::uint64_t fresh_reads = 0;
  std::uint64_t reads = 0;
  unsigned stale_run = 0;  // reads in a row without a new value
  S v{};
  go.store(true, std::memory_order_release);
  for (;;) {
    // Read `done` before the value: once it is true, this read must give the final value.
    const bool writer_done = done.load(std::memory_order_acquire);
    const bool fresh = lv->read(v);
    ++reads;
    if (!v.consistent()) {
      ++torn;
      continue;
    }
    const std::uint64_t c = v.c[0];
    if (c < last) ++backwards;
    // A new value must be newer than the previous read; no new value must repeat it.
    if (fresh ? !(c > last) : c != last) ++flag_wrong;
    if (fresh) {
      fresh_seen.store(++fresh_reads, std::memory_order_relaxed);
      stale_run = 0;
    } else if (++stale_run == 64U) {
      // Sharing one core with the writer (a loaded or 1-CPU machine), a reader that never
      // yields spins away its whole time slice and sees one new value per slice; give the
      // writer the core back. With a core each, yield returns at once.
      stale_run = 0;
      std::this_thread::yield();
    }
    last = c;
    if (writer_done) break;
  }
  writer.join();
  const std::uint64_t written = final_value.load();
  EXPECT_EQ(torn, 0U);
  EXPECT_EQ(backwards, 0U);
  EXPECT_EQ(flag_wrong, 0U);
  EXPECT_EQ(last, written) << "after the writer finished, a read must give its final value";
  EXPECT_GE(fresh_reads, min_fresh) << "the reader took only " << fresh_reads
                                    << " new values in the budget: no evidence of interleaving";
  EXPECT_FALSE(lv->read(v));
  EXPECT_TRUE(v.consistent());
  EXPECT_EQ(v.c[0], written);
  std::printf("[ figures  ] LatestValue<%zu B>: %llu writes, %llu reads, %llu new values seen%s\n",
              sizeof(S), static_cast<unsigned long long>(written),
              static_cast<unsigned long long>(reads), static_cast<unsigned long long>(fresh_reads),
              timed_out ? " -- stopped by the time budget (loaded machine)" : "");
}

TEST(LatestValue, TwoThreadStressNoTornOrBackwardsValue) {
  latest_value_stress<8>(env_count("PRIMAP_RT_STRESS_WRITES", 5000000ULL), 1000);
}

TEST(LatestValue, TwoThreadStressLargeStruct) {
  // 1 KiB values: a copy spans 16 cache lines, a wide window for tearing if the protocol broke.
  latest_value_stress<127>(env_count("PRIMAP_RT_STRESS_WRITES", 5000000ULL) / 5, 1000);
}

// ---------------------------------------------------------------------------------------------
// DoubleBuffer
// ---------------------------------------------------------------------------------------------

TEST(DoubleBuffer, NothingToTakeBeforeAPublication) {
  DoubleBuffer<int> b(7);
  EXPECT_TRUE(b.writable());
  EXPECT_FALSE(b.has_new());
  int out = 123;
  EXPECT_FALSE(b.try_take(out));
  EXPECT_EQ(out, 123);
  EXPECT_EQ(b.publications(), 0U);
  EXPECT_EQ(b.taken(), 0U);
}

TEST(DoubleBuffer, EveryPublicationIsTakenBeforeTheNext) {
  DoubleBuffer<int> b;
  ASSERT_TRUE(b.try_publish(1));
  EXPECT_FALSE(b.writable());
  EXPECT_TRUE(b.has_new());
  EXPECT_FALSE(b.try_publish(2));  // the reader has not taken 1: refused, nothing written
  int out = 0;
  ASSERT_TRUE(b.try_take(out));
  EXPECT_EQ(out, 1);
  EXPECT_FALSE(b.has_new());
  EXPECT_FALSE(b.try_take(out));  // taken once
  EXPECT_TRUE(b.writable());
  ASSERT_TRUE(b.try_publish(2));
  ASSERT_TRUE(b.try_take(out));
  EXPECT_EQ(out, 2);
  EXPECT_EQ(b.publications(), 2U);
  EXPECT_EQ(b.taken(), 2U);
}

TEST(DoubleBuffer, InPlaceFillAndUse) {
  struct Config {
    int gains[4];
    int generation;
  };
  DoubleBuffer<Config> b(Config{{0, 0, 0, 0}, 0});
  // A fill that gives up publishes nothing.
  EXPECT_FALSE(b.publish_with([](Config& c) noexcept {
    c.generation = 99;
    return false;
  }));
  EXPECT_FALSE(b.has_new());
  EXPECT_TRUE(b.writable());
  for (int g = 1; g <= 5; ++g) {
    ASSERT_TRUE(b.publish_with([g](Config& c) noexcept {
      for (int& x : c.gains) x = 10 * g;
      c.generation = g;
      return true;
    }));
    int seen = -1;
    ASSERT_TRUE(b.take_with([&](const Config& c) noexcept {
      seen = c.generation;
      for (int x : c.gains) EXPECT_EQ(x, 10 * g);
    }));
    EXPECT_EQ(seen, g);
    EXPECT_FALSE(b.take_with([](const Config&) noexcept { ADD_FAILURE() << "nothing new"; }));
  }
}

// DoubleBuffer without its acknowledgement: the writer fills the other slot whether or not the
// reader is still reading it. A deliberately broken buffer, to show that the stress harness
// below detects torn hand-overs. (A data race by design: not run under ThreadSanitizer.)
template <typename T>
class BrokenDoubleBuffer {
 public:
  template <typename Fill>
  bool publish_with(Fill&& fill) noexcept {
    const std::uint64_t next = written_ + 1;
    fill(slots_[next & 1U]);
    written_ = next;
    published_.store(next, std::memory_order_release);
    return true;
  }
  template <typename Use>
  bool take_with(Use&& use) noexcept {
    const std::uint64_t g = published_.load(std::memory_order_acquire);
    if (g == read_) return false;
    use(static_cast<const T&>(slots_[g & 1U]));
    read_ = g;
    return true;
  }

 private:
  T slots_[2]{};
  std::atomic<std::uint64_t> published_{0};
  std::uint64_t written_ = 0;
  std::uint64_t read_ = 0;
};

struct HandoverResult {
  std::uint64_t published = 0;
  std::uint64_t taken = 0;
  std::uint64_t torn = 0;       // a configuration whose words disagree or fail their checksum
  std::uint64_t skipped = 0;    // a publication the reader never saw
  std::uint64_t backwards = 0;  // a generation not newer than the previous one
  bool timed_out = false;
};

// The writer publishes generations 1..n (spinning with yield while the buffer is not writable);
// the reader takes them. Both work on the slots in place and yield part-way through (the writer
// after 3/4 of the words, the reader after 1/4), so even on one CPU the two interleave inside a
// hand-over: with a broken protocol the reader's later words come from a newer configuration.
// `stop_at_torn`: end as soon as that many torn reads were seen (the broken-buffer run).
template <typename Buffer, std::size_t Words>
HandoverResult handover_stress(Buffer& b, std::uint64_t n, std::uint64_t stop_at_torn,
                               int budget_s) {
  using S = Stamped<Words>;
  HandoverResult r;
  std::atomic<bool> stop{false};
  std::atomic<std::uint64_t> published{0};
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(budget_s);
  std::thread writer([&] {
    for (std::uint64_t g = 1; g <= n && !stop.load(std::memory_order_relaxed);) {
      const bool ok = b.publish_with([g](S& slot) noexcept {
        const std::size_t cut = 3 * Words / 4;
        for (std::size_t i = 0; i < cut; ++i) slot.c[i] = g;
        std::this_thread::yield();
        for (std::size_t i = cut; i < Words; ++i) slot.c[i] = g;
        slot.checksum = splitmix64(g);
        return true;
      });
      if (ok) {
        published.store(g, std::memory_order_release);
        ++g;
      } else {
        std::this_thread::yield();
      }
    }
  });
  std::uint64_t last = 0;
  S copy{};
  for (;;) {
    const std::uint64_t target = published.load(std::memory_order_acquire);
    const bool took = b.take_with([&](const S& slot) noexcept {
      const std::size_t cut = Words / 4;
      for (std::size_t i = 0; i < cut; ++i) copy.c[i] = slot.c[i];
      std::this_thread::yield();
      for (std::size_t i = cut; i < Words; ++i) copy.c[i] = slot.c[i];
      copy.checksum = slot.checksum;
    });
    if (took) {
      ++r.taken;
      if (!copy.consistent()) {
        ++r.torn;
        if (r.torn >= stop_at_torn) break;
        continue;
      }
      if (copy.c[0] <= last) ++r.backwards;
      if (copy.c[0] > last + 1) r.skipped += copy.c[0] - last - 1;
      last = copy.c[0];
      if (last == n) break;
    } else {
      if (target == n && last == n) break;
      std::this_thread::yield();
    }
    if (std::chrono::steady_clock::now() > deadline) {
      r.timed_out = true;
      break;
    }
  }
  stop.store(true, std::memory_order_relaxed);
  writer.join();
  r.published = published.load();
  return r;
}

TEST(DoubleBuffer, StressHarnessCatchesABrokenBuffer) {
#if defined(__SANITIZE_THREAD__)
  GTEST_SKIP() << "the broken buffer races by design; ThreadSanitizer would report the race it is "
                  "built to show";
#else
  auto broken = std::make_unique<BrokenDoubleBuffer<Stamped<255>>>();
  const HandoverResult r =
      handover_stress<BrokenDoubleBuffer<Stamped<255>>, 255>(*broken, 50000000ULL, 10, 20);
  std::printf("[ figures  ] broken buffer: %llu published, %llu taken, %llu torn, %llu skipped\n",
              static_cast<unsigned long long>(r.published),
              static_cast<unsigned long long>(r.taken), static_cast<unsigned long long>(r.torn),
              static_cast<unsigned long long>(r.skipped));
  EXPECT_GE(r.torn, 10U)
      << "the harness must detect the torn hand-overs of a buffer without acknowledgement";
#endif
}

TEST(DoubleBuffer, TwoThreadStressNoTornSkippedOrRepeatedConfiguration) {
  // 2 KiB configurations (a PointingMapping is 2016 bytes): every hand-over spans 32 cache lines.
  const std::uint64_t n = env_count("PRIMAP_RT_STRESS_HANDOVERS", 200000ULL);
  auto b = std::make_unique<DoubleBuffer<Stamped<255>>>(Stamped<255>::make(0));
  const HandoverResult r = handover_stress<DoubleBuffer<Stamped<255>>, 255>(*b, n, 1, 60);
  std::printf("[ figures  ] DoubleBuffer<%zu B>: %llu published, %llu taken, %llu torn%s\n",
              sizeof(Stamped<255>), static_cast<unsigned long long>(r.published),
              static_cast<unsigned long long>(r.taken), static_cast<unsigned long long>(r.torn),
              r.timed_out ? " -- stopped by the time budget" : "");
  EXPECT_EQ(r.torn, 0U);
  EXPECT_EQ(r.skipped, 0U);    // every publication reaches the reader ...
  EXPECT_EQ(r.backwards, 0U);  // ... once, in order
  EXPECT_EQ(r.taken, r.published);
  EXPECT_EQ(b->taken(), r.taken);
  if (!r.timed_out) {
    EXPECT_EQ(r.taken, n);
  }
  EXPECT_GE(r.taken, 1000U) << "no evidence of interleaving";
}

TEST(DoubleBuffer, LockFreeAlignedAndNoexcept) {
  // (Allocation-free hand-over of a PointingMapping:
  // tests/unit/control/test_weight_transition.cpp.)
  static_assert(std::atomic<std::uint64_t>::is_always_lock_free);
  static_assert(alignof(DoubleBuffer<char>) >= 64);
  static_assert(noexcept(std::declval<DoubleBuffer<int>&>().try_take(std::declval<int&>())));
  static_assert(noexcept(std::declval<DoubleBuffer<int>&>().try_publish(1)));
  SUCCEED();
}

}  // namespace
