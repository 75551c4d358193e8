// The --inject-write-errors decorator (src/rt_loop/fault_injecting_bus.hpp) against a recording
// fake bus: inside its window every write is refused as a full queue and never reaches the
// wrapped bus; outside it every call is forwarded unchanged, with the wrapped bus's answer.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdint>
#include <vector>

#include "fault_injecting_bus.hpp"
#include "primap_bus/can_protocol.hpp"
#include "primap_bus/transport.hpp"
#include "write_command.hpp"

namespace {

using primap::bus::BusKind;
using primap::bus::BusResult;
using primap::bus::BusSpec;
using primap::bus::CanFrame;
using primap::bus::FrameFormat;
using primap::bus::StrutCommand;
using primap::daemon::FaultInjectingBus;
using primap::daemon::write_command;
using primap::daemon::WriteFaultWindow;

/// Records every frame written, answers with `next_result`, and hands out `pending` on read.
class RecordingBus final : public primap::bus::Bus {
 public:
  explicit RecordingBus(int fd = -1)
      : Bus(BusSpec{BusKind::udp, {}, 47000, "udp:47000"}, fd, true) {}
  BusResult write(const CanFrame& frame) noexcept override {
    written.push_back(frame);
    if (next_result == BusResult::ok) ++stats_.tx_frames;
    if (next_result == BusResult::would_block) ++stats_.tx_would_block;
    return next_result;
  }
  BusResult read(CanFrame& frame) noexcept override {
    ++reads;
    if (pending.empty()) return BusResult::would_block;
    frame = pending.back();
    pending.pop_back();
    return BusResult::ok;
  }
  bool wait_readable(int timeout_ms) noexcept override {
    last_timeout_ms = timeout_ms;
    return !pending.empty();
  }
  std::vector<CanFrame> written;
  std::vector<CanFrame> pending;
  BusResult next_result = BusResult::ok;
  int reads = 0;
  int last_timeout_ms = -2;
};

std::int64_t g_now_ns = 0;
std::int64_t fake_clock() noexcept {
  return g_now_ns;
}

CanFrame frame_with_id(std::uint32_t id) {
  CanFrame f;
  f.id = id;
  f.len = 2;
  f.data[0] = static_cast<std::uint8_t>(id);
  f.data[1] = 0x5A;
  return f;
}

TEST(FaultInjectingBus, RefusesExactlyWithinItsWindow) {
  RecordingBus inner;
  FaultInjectingBus bus(inner, WriteFaultWindow{1000, 3000}, &fake_clock);
  // [from, to): 999 and 3000 pass, 1000 and 2999 are refused.
  const std::int64_t times[] = {0, 999, 1000, 2000, 2999, 3000, 5000};
  const bool refused[] = {false, false, true, true, true, false, false};
  std::int64_t expect_injected = 0;
  std::size_t expect_written = 0;
  for (std::size_t i = 0; i < 7; ++i) {
    g_now_ns = times[i];
    const BusResult r = bus.write(frame_with_id(static_cast<std::uint32_t>(0x100 + i)));
    if (refused[i]) {
      ++expect_injected;
      EXPECT_EQ(r, BusResult::would_block) << "t = " << times[i];
    } else {
      ++expect_written;
      EXPECT_EQ(r, BusResult::ok) << "t = " << times[i];
      ASSERT_EQ(inner.written.size(), expect_written);
      EXPECT_EQ(inner.written.back().id, 0x100 + i) << "the frame reaches the bus unchanged";
      EXPECT_EQ(inner.written.back().data[1], 0x5A);
    }
    EXPECT_EQ(bus.injected(), expect_injected);
  }
  EXPECT_EQ(inner.written.size(), 4u) << "refused frames never reach the wrapped bus";
  // The wrapped bus's counters do not see the injected faults; the decorator mirrors them.
  EXPECT_EQ(inner.stats().tx_would_block, 0u);
  EXPECT_EQ(bus.stats().tx_frames, 4u);
  EXPECT_EQ(bus.stats().tx_would_block, 0u);
}

TEST(FaultInjectingBus, OffWindowNeverInjects) {
  RecordingBus inner;
  FaultInjectingBus bus(inner, WriteFaultWindow{}, &fake_clock);
  for (std::int64_t t : {-5, 0, 1, 1000000000}) {
    g_now_ns = t;
    EXPECT_EQ(bus.write(frame_with_id(1)), BusResult::ok);
  }
  EXPECT_EQ(bus.injected(), 0);
  EXPECT_EQ(inner.written.size(), 4u);
}

TEST(FaultInjectingBus, ForwardsTheWrappedBusAnswersAndReads) {
  RecordingBus inner;
  FaultInjectingBus bus(inner, WriteFaultWindow{100, 200}, &fake_clock);
  g_now_ns = 50;
  inner.next_result = BusResult::error;
  EXPECT_EQ(bus.write(frame_with_id(7)), BusResult::error);
  inner.next_result = BusResult::would_block;
  EXPECT_EQ(bus.write(frame_with_id(8)), BusResult::would_block);
  EXPECT_EQ(bus.stats().tx_would_block, 1u) << "mirrors the wrapped bus's counter";
  EXPECT_EQ(bus.injected(), 0) << "the wrapped bus's refusals are not injected ones";

  g_now_ns = 150;  // reading is never faulted, also inside the window
  EXPECT_FALSE(bus.wait_readable(7));
  EXPECT_EQ(inner.last_timeout_ms, 7);
  inner.pending.push_back(frame_with_id(0x181));
  EXPECT_TRUE(bus.wait_readable(0));
  CanFrame got;
  EXPECT_EQ(bus.read(got), BusResult::ok);
  EXPECT_EQ(got.id, 0x181u);
  EXPECT_EQ(bus.read(got), BusResult::would_block);
  EXPECT_EQ(inner.reads, 2);
  EXPECT_EQ(bus.spec(), "udp:47000");
  EXPECT_EQ(bus.kind(), BusKind::udp);
  EXPECT_TRUE(bus.supports_fd());
}

TEST(FaultInjectingBus, CountsEveryFrameOfACommand) {
  // write_command: one FD frame or the classic pair per command; inside the window each frame
  // is a failed write (the count the daemon's write_errors and injected_write_failures share).
  RecordingBus inner;
  FaultInjectingBus bus(inner, WriteFaultWindow{0, 10}, &fake_clock);
  StrutCommand c{};
  c.sequence = 3;
  g_now_ns = 5;
  EXPECT_EQ(write_command(bus, FrameFormat::fd, c), 1);
  EXPECT_EQ(write_command(bus, FrameFormat::classic, c), 2);
  EXPECT_EQ(bus.injected(), 3);
  EXPECT_TRUE(inner.written.empty());
  g_now_ns = 10;
  EXPECT_EQ(write_command(bus, FrameFormat::fd, c), 0);
  EXPECT_EQ(write_command(bus, FrameFormat::classic, c), 0);
  EXPECT_EQ(inner.written.size(), 3u);
  EXPECT_EQ(bus.injected(), 3);
}

TEST(FaultInjectingBus, LeavesTheWrappedDescriptorOpen) {
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  {
    RecordingBus inner(fds[0]);  // closes fds[0] when it goes
    {
      FaultInjectingBus bus(inner, WriteFaultWindow{}, &fake_clock);
      EXPECT_EQ(bus.fd(), fds[0]);
    }
    EXPECT_NE(::fcntl(fds[0], F_GETFD), -1) << "the decorator closed the wrapped bus's fd";
  }
  EXPECT_EQ(::fcntl(fds[0], F_GETFD), -1) << "the wrapped bus closes its own fd";
  ::close(fds[1]);
}

}  // namespace
