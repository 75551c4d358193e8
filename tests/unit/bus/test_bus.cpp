// Tests of src/rt_loop/bus.hpp: spec parsing, the loopback-UDP bus as a multi-node CAN bus
// (in-process and across processes), its datagram layout against hand-written bytes, and the
// SocketCAN open path (clear failure without AF_CAN; round trips when a vcan0 exists, e.g. in
// the microVM harness). ctest runs this binary through tests/run_in_netns.sh, i.e. inside a
// fresh network namespace when possible (PRIMAP_NETNS=1), else on the host's loopback.

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <linux/can.h>
#include <net/if.h>
#include <netinet/in.h>
#include <sched.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <initializer_list>
#include <new>
#include <stdexcept>
#include <string>
#include <vector>

#include "primap_bus/transport.hpp"
#include "sanitizer.hpp"

// ---- allocation counter: per-call bus functions must not allocate ----
// Not under ASan/TSan (tests/support/sanitizer.hpp): their runtime owns operator new; the
// allocation checks then skip with a reason, the functional checks of the same tests still run.
namespace {
std::atomic<long> g_allocations{0};
}
#if !PRIMAP_TEST_HEAP_SANITIZER
// GCC pairs the inlined replacement operator delete's free() with operator new and warns about a
// mismatch that is not there (both sides are these malloc/free replacements).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
#endif  // !PRIMAP_TEST_HEAP_SANITIZER
#define PRIMAP_SKIP_WITHOUT_NEW_COUNTER()                                                       \
  do {                                                                                          \
    if (primap_test::kHeapSanitizer)                                                            \
      GTEST_SKIP() << "operator new counter not installed: the " << primap_test::kSanitizerName \
                   << " runtime owns operator new (docs/verification.md)";                      \
  } while (0)

namespace primap {
namespace bus {
namespace {

/// A port per test: inside a namespace nothing else runs, on the host derive it from the pid
/// so parallel runs of this binary do not share a bus.
std::uint16_t test_port(int offset) {
  static const int base = 20000 + static_cast<int>(::getpid() % 2000) * 16;
  return static_cast<std::uint16_t>(base + offset);
}
std::string udp_spec(int offset) {
  return "udp:" + std::to_string(test_port(offset));
}

CanFrame make_frame(std::uint32_t id, std::uint8_t flags,
                    std::initializer_list<std::uint8_t> bytes) {
  CanFrame f{};
  f.id = id;
  f.flags = flags;
  f.len = static_cast<std::uint8_t>(bytes.size());
  std::size_t i = 0;
  for (std::uint8_t b : bytes) f.data[i++] = b;
  return f;
}

bool same(const CanFrame& a, const CanFrame& b) {
  if (a.id != b.id || a.flags != b.flags || a.len != b.len) return false;
  for (std::size_t i = 0; i < a.len; ++i) {
    if (a.data[i] != b.data[i]) return false;
  }
  return true;
}

/// Reads everything pending within `timeout_ms` of quiet.
std::vector<CanFrame> drain(Bus& bus, int timeout_ms = 100) {
  std::vector<CanFrame> got;
  while (bus.wait_readable(timeout_ms)) {
    CanFrame f{};
    const BusResult r = bus.read(f);
    if (r == BusResult::ok) {
      got.push_back(f);
    } else if (r != BusResult::would_block) {
      ADD_FAILURE() << "read: " << to_string(r) << " errno " << bus.last_errno();
      break;
    }
  }
  return got;
}

std::string message_of_spec(const std::string& spec) {
  try {
    (void)parse_bus_spec(spec);
  } catch (const invalid_argument& e) {
    return e.what();
  }
  return "no exception";
}

bool contains(const std::string& s, const std::string& part) {
  return s.find(part) != std::string::npos;
}

TEST(BusEnvironment, ReportWhereTheNetworkTestsRun) {
  const char* ns = std::getenv("PRIMAP_NETNS");
  std::printf("network tests run %s\n", ns && std::string(ns) == "1"
                                            ? "inside a fresh network namespace"
                                            : "on the host's loopback");
  // Loopback must be usable either way: a probe datagram to ourselves arrives.
  const int s = ::socket(AF_INET, SOCK_DGRAM, 0);
  ASSERT_GE(s, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a), 0) << std::strerror(errno);
  socklen_t len = sizeof a;
  ASSERT_EQ(::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len), 0);
  const char c = 'x';
  EXPECT_EQ(::sendto(s, &c, 1, 0, reinterpret_cast<sockaddr*>(&a), sizeof a), 1);
  char r = 0;
  EXPECT_EQ(::recv(s, &r, 1, 0), 1);
  EXPECT_EQ(r, 'x');
  ::close(s);
}

// ---------------------------------------------------------------------------------------------
// Spec parsing
// ---------------------------------------------------------------------------------------------

TEST(BusSpecParsing, ValidSpecs) {
  BusSpec u = parse_bus_spec("udp:47000");
  EXPECT_EQ(u.kind, BusKind::udp);
  EXPECT_EQ(u.port, 47000);
  EXPECT_EQ(u.text, "udp:47000");
  EXPECT_EQ(parse_bus_spec("udp:1").port, 1);
  EXPECT_EQ(parse_bus_spec("udp:65535").port, 65535);
  BusSpec c = parse_bus_spec("socketcan:vcan0");
  EXPECT_EQ(c.kind, BusKind::socketcan);
  EXPECT_EQ(c.interface, "vcan0");
  EXPECT_EQ(parse_bus_spec("socketcan:can-fd.1_x").interface, "can-fd.1_x");
  EXPECT_EQ(parse_bus_spec("socketcan:abcdefghijklmno").interface.size(), 15u);  // IFNAMSIZ - 1
}

TEST(BusSpecParsing, ErrorsNameTheProblem) {
  struct Case {
    const char* spec;
    const char* expect;
  };
  const Case cases[] = {
      {"", "missing ':'"},
      {"udp", "missing ':'"},
      {"vcan0", "missing ':'"},
      {"udp:", "port is empty"},
      {"udp:0", "port 0 is outside [1, 65535]"},
      {"udp:65536", "port 65536 is outside [1, 65535]"},
      {"udp:-1", "not a decimal number"},
      {"udp:+80", "not a decimal number"},
      {"udp:12a", "not a decimal number"},
      {"udp: 80", "not a decimal number"},
      {"udp:123456", "not a decimal number"},
      {"socketcan:", "interface name is empty"},
      {"socketcan:abcdefghijklmnop", "at most 15"},
      {"socketcan:vc an", "not allowed"},
      {"socketcan:a/b", "not allowed"},
      {"socketcan:..", "not an interface name"},
      {"can:vcan0", "unknown transport 'can'"},
      {"UDP:47000", "unknown transport 'UDP'"},
  };
  for (const Case& c : cases) {
    const std::string m = message_of_spec(c.spec);
    EXPECT_TRUE(contains(m, c.expect)) << "spec '" << c.spec << "': " << m;
    EXPECT_TRUE(contains(m, std::string("bus spec '") + c.spec + "'")) << m;
  }
  // The usage hint comes with structural errors.
  EXPECT_TRUE(contains(message_of_spec("can:x"), "socketcan:IFACE"));
  EXPECT_TRUE(contains(message_of_spec("can:x"), "udp:PORT"));
  EXPECT_THROW((void)open_bus("tcp:80"), invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// UDP transport: datagram layout
// ---------------------------------------------------------------------------------------------

// docs/can-protocol.md 8.2: the FD command of the protocol example (id 0x100, FD|BRS, 20 bytes)
// from sender tag 0x0123456789ABCDEF.
const std::uint8_t kExampleDatagram[40] = {
    0x50, 0x43, 0x41, 0x4E, 0x01, 0x03, 0x14, 0x00, 0xEF, 0xCD, 0xAB, 0x89, 0x67, 0x45,
    0x23, 0x01, 0x00, 0x01, 0x00, 0x00, 0x50, 0x01, 0x01, 0x04, 0x34, 0x12, 0xE8, 0x03,
    0x18, 0xFC, 0xFF, 0x7F, 0x01, 0x80, 0x00, 0x00, 0x00, 0x01, 0x7D, 0xD0};
const CanFrame kExampleFrame = make_frame(
    0x100, kCanFlagFd | kCanFlagBrs, {0x50, 0x01, 0x01, 0x04, 0x34, 0x12, 0xE8, 0x03, 0x18, 0xFC,
                                      0xFF, 0x7F, 0x01, 0x80, 0x00, 0x00, 0x00, 0x01, 0x7D, 0xD0});

TEST(UdpDatagram, LayoutMatchesHandWrittenBytes) {
  std::uint8_t buf[detail::kUdpMaxDatagram] = {};
  ASSERT_EQ(detail::udp_encode(kExampleFrame, 0x0123456789ABCDEFull, buf), sizeof kExampleDatagram);
  for (std::size_t i = 0; i < sizeof kExampleDatagram; ++i)
    EXPECT_EQ(buf[i], kExampleDatagram[i]) << "byte " << i;
  CanFrame f{};
  std::uint64_t tag = 0;
  ASSERT_TRUE(detail::udp_decode(kExampleDatagram, sizeof kExampleDatagram, f, tag));
  EXPECT_EQ(tag, 0x0123456789ABCDEFull);
  EXPECT_TRUE(same(f, kExampleFrame));
  // Extended id, byte order of the 32-bit identifier.
  const CanFrame ext = make_frame(0x1ABCDEF0, kCanFlagExtended, {0xAA});
  ASSERT_EQ(detail::udp_encode(ext, 1, buf), 21u);
  EXPECT_EQ(buf[5], kCanFlagExtended);
  EXPECT_EQ(buf[16], 0xF0);
  EXPECT_EQ(buf[17], 0xDE);
  EXPECT_EQ(buf[18], 0xBC);
  EXPECT_EQ(buf[19], 0x1A);
  EXPECT_EQ(buf[20], 0xAA);
}

TEST(UdpDatagram, RejectsMalformed) {
  const CanFrame sentinel = make_frame(0x7, 0, {9});
  auto rejected = [&](const std::uint8_t* d, std::size_t n) {
    CanFrame f = sentinel;
    std::uint64_t tag = 77;
    const bool ok = detail::udp_decode(d, n, f, tag);
    if (!ok) {  // a rejected datagram leaves both outputs untouched
      EXPECT_TRUE(same(f, sentinel));
      EXPECT_EQ(tag, 77u);
    }
    return !ok;
  };
  std::uint8_t d[detail::kUdpMaxDatagram + 8];
  auto fresh = [&] { std::memcpy(d, kExampleDatagram, sizeof kExampleDatagram); };
  fresh();
  EXPECT_TRUE(rejected(d, 19));                           // shorter than the header
  EXPECT_TRUE(rejected(d, sizeof kExampleDatagram - 1));  // truncated payload
  EXPECT_TRUE(rejected(d, sizeof kExampleDatagram + 1));  // trailing byte
  fresh();
  d[0] = 'p';
  EXPECT_TRUE(rejected(d, sizeof kExampleDatagram));  // magic
  fresh();
  d[4] = 2;
  EXPECT_TRUE(rejected(d, sizeof kExampleDatagram));  // version
  fresh();
  d[7] = 1;
  EXPECT_TRUE(rejected(d, sizeof kExampleDatagram));  // reserved
  fresh();
  d[5] = 0;  // classic flags with a 20-byte payload
  EXPECT_TRUE(rejected(d, sizeof kExampleDatagram));
  fresh();
  d[5] = 0x83;  // unknown flag bit
  EXPECT_TRUE(rejected(d, sizeof kExampleDatagram));
  fresh();
  d[17] = 0x08;  // id 0x800 without the extended flag
  EXPECT_TRUE(rejected(d, sizeof kExampleDatagram));
  fresh();
  d[6] = 19;  // 19 is no FD length (and size would be 39)
  EXPECT_TRUE(rejected(d, 39));
  EXPECT_FALSE(rejected(kExampleDatagram, sizeof kExampleDatagram));
  // An invalid frame is not encoded.
  std::uint8_t buf[detail::kUdpMaxDatagram];
  CanFrame bad = kExampleFrame;
  bad.flags = 0;
  EXPECT_EQ(detail::udp_encode(bad, 1, buf), 0u);
}

TEST(UdpDatagram, SendErrnoClassification) {
  EXPECT_EQ(detail::classify_send_errno(EAGAIN), BusResult::would_block);
  EXPECT_EQ(detail::classify_send_errno(EWOULDBLOCK), BusResult::would_block);
  EXPECT_EQ(detail::classify_send_errno(ENOBUFS),
            BusResult::would_block);  // SocketCAN tx queue full
  EXPECT_EQ(detail::classify_send_errno(ENETDOWN), BusResult::error);
  EXPECT_EQ(detail::classify_send_errno(EINVAL), BusResult::error);
  EXPECT_EQ(detail::classify_send_errno(ENETUNREACH), BusResult::error);
}

// A plain socket on the same bus address: sees exactly the bytes a node puts on the wire, and
// can inject hand-made datagrams.
class RawTap {
 public:
  explicit RawTap(std::uint16_t port) {
    fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK, 0);
    int one = 1;
    ::setsockopt(fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    ::setsockopt(fd_, SOL_SOCKET, SO_BROADCAST, &one, sizeof one);
    addr_.sin_family = AF_INET;
    addr_.sin_port = htons(port);
    ::inet_pton(AF_INET, "127.255.255.255", &addr_.sin_addr);
    if (::bind(fd_, reinterpret_cast<sockaddr*>(&addr_), sizeof addr_) != 0)
      throw std::runtime_error("tap bind");
  }
  ~RawTap() { ::close(fd_); }
  void send(const std::uint8_t* d, std::size_t n) {
    ASSERT_EQ(::sendto(fd_, d, n, 0, reinterpret_cast<sockaddr*>(&addr_), sizeof addr_),
              static_cast<ssize_t>(n));
  }
  std::vector<std::uint8_t> recv_one(int timeout_ms = 1000) {
    for (int waited = 0; waited < timeout_ms; ++waited) {
      std::uint8_t buf[256];
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n >= 0) return std::vector<std::uint8_t>(buf, buf + n);
      ::usleep(1000);
    }
    return {};
  }

 private:
  int fd_ = -1;
  sockaddr_in addr_{};
};

TEST(UdpBus, WireBytesAndInjectedDatagrams) {
  auto node = open_bus(udp_spec(1));
  RawTap tap(test_port(1));
  // What the node sends: the documented header with its own tag, then the frame.
  ASSERT_EQ(node->write(kExampleFrame), BusResult::ok);
  ASSERT_EQ(node->write(kExampleFrame), BusResult::ok);
  const std::vector<std::uint8_t> w1 = tap.recv_one();
  const std::vector<std::uint8_t> w2 = tap.recv_one();
  ASSERT_EQ(w1.size(), sizeof kExampleDatagram);
  ASSERT_EQ(w2.size(), sizeof kExampleDatagram);
  for (std::size_t i = 0; i < w1.size(); ++i) {
    if (i >= 8 && i < 16) {
      EXPECT_EQ(w1[i], w2[i]) << "the sender tag is fixed per node";
    } else {
      EXPECT_EQ(w1[i], kExampleDatagram[i]) << "byte " << i;
    }
  }
  // A hand-made datagram from another tag arrives as the frame.
  tap.send(kExampleDatagram, sizeof kExampleDatagram);
  CanFrame f{};
  ASSERT_TRUE(node->wait_readable(1000));
  ASSERT_EQ(node->read(f), BusResult::ok);
  EXPECT_TRUE(same(f, kExampleFrame));
  // The node's own bytes replayed by someone else still carry its tag: dropped as its own.
  tap.send(w1.data(), w1.size());
  // Garbage is dropped and counted, never returned.
  const std::uint8_t junk[] = {1, 2, 3, 4, 5};
  tap.send(junk, sizeof junk);
  std::uint8_t almost[sizeof kExampleDatagram];
  std::memcpy(almost, kExampleDatagram, sizeof almost);
  almost[4] = 9;  // unknown version
  tap.send(almost, sizeof almost);
  EXPECT_FALSE(node->wait_readable(100));
  CanFrame untouched = make_frame(0x1, 0, {0x42});
  EXPECT_EQ(node->read(untouched), BusResult::would_block);
  EXPECT_EQ(untouched.data[0], 0x42);
  EXPECT_EQ(node->stats().rx_frames, 1u);
  EXPECT_EQ(node->stats().rx_malformed, 2u);
  EXPECT_EQ(node->stats().rx_own_dropped, 1u + 2u);  // the replay, and the node's two writes
  EXPECT_EQ(node->stats().tx_frames, 2u);
}

// ---------------------------------------------------------------------------------------------
// UDP transport: bus semantics
// ---------------------------------------------------------------------------------------------

TEST(UdpBus, ThreeNodesTwoTalkOneListens) {
  auto a = open_bus(udp_spec(2));
  auto b = open_bus(udp_spec(2));
  auto listener = open_bus(udp_spec(2));
  EXPECT_TRUE(a->supports_fd());
  EXPECT_EQ(a->kind(), BusKind::udp);
  EXPECT_EQ(a->spec(), udp_spec(2));
  EXPECT_GE(a->fd(), 0);

  std::vector<CanFrame> from_a, from_b;
  CanFrame big{};
  big.id = 0x123;
  big.flags = kCanFlagFd | kCanFlagBrs | kCanFlagEsi;
  big.len = 64;
  for (int i = 0; i < 64; ++i)
    big.data[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(i * 7 + 1);
  from_a.push_back(kExampleFrame);
  from_a.push_back(big);
  from_a.push_back(make_frame(0x1FFFFFFF, kCanFlagExtended, {1, 2, 3, 4, 5, 6, 7, 8}));
  from_b.push_back(make_frame(0x182, 0, {0x11, 0x00, 0x2E, 0xFB, 0x34, 0x12, 0x7F, 0x22}));
  from_b.push_back(make_frame(0x7FF, kCanFlagRtr, {}));
  from_b.push_back(make_frame(0x000, kCanFlagFd, {}));
  for (const CanFrame& f : from_a) ASSERT_EQ(a->write(f), BusResult::ok);
  for (const CanFrame& f : from_b) ASSERT_EQ(b->write(f), BusResult::ok);

  const std::vector<CanFrame> at_a = drain(*a);
  const std::vector<CanFrame> at_b = drain(*b);
  const std::vector<CanFrame> at_l = drain(*listener);
  ASSERT_EQ(at_a.size(), from_b.size()) << "a sees b's frames and none of its own";
  ASSERT_EQ(at_b.size(), from_a.size()) << "b sees a's frames and none of its own";
  ASSERT_EQ(at_l.size(), from_a.size() + from_b.size()) << "the listener sees everything";
  for (std::size_t i = 0; i < from_b.size(); ++i) EXPECT_TRUE(same(at_a[i], from_b[i])) << i;
  for (std::size_t i = 0; i < from_a.size(); ++i) EXPECT_TRUE(same(at_b[i], from_a[i])) << i;
  for (std::size_t i = 0; i < from_a.size(); ++i)
    EXPECT_TRUE(same(at_l[i], from_a[i])) << i;  // a wrote first
  for (std::size_t i = 0; i < from_b.size(); ++i)
    EXPECT_TRUE(same(at_l[from_a.size() + i], from_b[i])) << i;
  EXPECT_EQ(a->stats().rx_own_dropped, from_a.size());
  EXPECT_EQ(b->stats().rx_own_dropped, from_b.size());
  EXPECT_EQ(listener->stats().rx_own_dropped, 0u);
  EXPECT_EQ(listener->stats().tx_frames, 0u);
  EXPECT_EQ(listener->stats().rx_frames, 6u);
  CanFrame f{};
  EXPECT_EQ(a->read(f), BusResult::would_block);
  EXPECT_EQ(listener->read(f), BusResult::would_block);
}

TEST(UdpBus, OwnFramesDoNotWakeWaitReadable) {
  auto a = open_bus(udp_spec(3));
  auto b = open_bus(udp_spec(3));
  for (int i = 0; i < 10; ++i)
    ASSERT_EQ(a->write(make_frame(0x10, 0, {static_cast<std::uint8_t>(i)})), BusResult::ok);
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(a->wait_readable(60));
  const double waited_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_GE(waited_ms, 55.0);
  EXPECT_LT(waited_ms, 1000.0);
  EXPECT_EQ(a->stats().rx_own_dropped, 10u);
  EXPECT_TRUE(b->wait_readable(1000));
  EXPECT_TRUE(b->wait_readable(0));  // still there: waiting does not consume
  EXPECT_EQ(drain(*b).size(), 10u);
  EXPECT_FALSE(b->wait_readable(0));
}

TEST(UdpBus, DifferentPortsAreDifferentBuses) {
  auto a = open_bus(udp_spec(4));
  auto b = open_bus(udp_spec(5));
  ASSERT_EQ(a->write(make_frame(0x10, 0, {1})), BusResult::ok);
  EXPECT_FALSE(b->wait_readable(50));
  CanFrame f{};
  EXPECT_EQ(b->read(f), BusResult::would_block);
}

TEST(UdpBus, InvalidFramesAreRefusedWithoutSending) {
  auto a = open_bus(udp_spec(6));
  auto b = open_bus(udp_spec(6));
  CanFrame bad = make_frame(0x800, 0, {1});  // 12-bit id without the extended flag
  EXPECT_EQ(a->write(bad), BusResult::invalid_frame);
  bad = make_frame(0x10, 0, {});
  bad.len = 9;
  EXPECT_EQ(a->write(bad), BusResult::invalid_frame);
  bad.flags = kCanFlagFd;
  bad.len = 13;
  EXPECT_EQ(a->write(bad), BusResult::invalid_frame);
  EXPECT_EQ(a->stats().tx_frames, 0u);
  EXPECT_FALSE(b->wait_readable(50));
}

TEST(UdpBus, WritesNeverBlockAndKernelDropsAreCounted) {
  auto a = open_bus(udp_spec(7));
  auto b = open_bus(udp_spec(7));
  // Shrink b's receive queue so it overflows (the kernel doubles the value, minimum 2304 bytes).
  const int small = 4096;
  ASSERT_EQ(::setsockopt(b->fd(), SOL_SOCKET, SO_RCVBUF, &small, sizeof small), 0);
  // Loopback hands each datagram over synchronously, so the sender's queue never fills and
  // write() never reports would_block here; it must simply never block.
  const int n = 5000;
  const auto t0 = std::chrono::steady_clock::now();
  int ok = 0, would_block = 0;
  for (int i = 0; i < n; ++i) {
    CanFrame f = make_frame(0x100, kCanFlagFd, {});
    f.len = 64;
    f.data[0] = static_cast<std::uint8_t>(i);
    f.data[1] = static_cast<std::uint8_t>(i >> 8);
    const BusResult r = a->write(f);
    ok += r == BusResult::ok;
    would_block += r == BusResult::would_block;
  }
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  std::printf("udp bus: %d non-blocking 64-byte writes in %.2f ms (%.2f us each), %d would_block\n",
              n, ms, 1000.0 * ms / n, would_block);
  EXPECT_EQ(ok + would_block, n);
  EXPECT_EQ(a->stats().tx_frames, static_cast<std::uint64_t>(ok));
  EXPECT_EQ(a->stats().tx_would_block, static_cast<std::uint64_t>(would_block));
  std::vector<CanFrame> first = drain(*b, 50);
  ASSERT_LT(first.size(), static_cast<std::size_t>(ok)) << "receive queue did not overflow";
  ASSERT_GT(first.size(), 0u);
  // The drop count rides on the next datagram queued after the drops.
  ASSERT_EQ(a->write(make_frame(0x55, 0, {0x55})), BusResult::ok);
  const std::vector<CanFrame> last = drain(*b, 200);
  ASSERT_EQ(last.size(), 1u);
  EXPECT_EQ(last[0].id, 0x55u);
  EXPECT_EQ(b->stats().rx_kernel_drops, static_cast<std::uint32_t>(ok) - first.size());
  std::printf("udp bus: receiver kept %zu of %d, kernel reported %u dropped\n", first.size(), ok,
              b->stats().rx_kernel_drops);
  // Frames that did arrive are in order (a drop leaves a gap, never a reordering).
  for (std::size_t i = 1; i < first.size(); ++i) {
    const int prev = first[i - 1].data[0] | (first[i - 1].data[1] << 8);
    const int cur = first[i].data[0] | (first[i].data[1] << 8);
    EXPECT_GT(cur, prev) << i;
  }
}

TEST(UdpBus, PerCallFunctionsDoNotAllocate) {
  auto a = open_bus(udp_spec(8));
  auto b = open_bus(udp_spec(8));
  CanFrame in{};
  const long before = g_allocations.load();
  long frames = 0;
  for (int i = 0; i < 2000; ++i) {
    if (a->write(kExampleFrame) != BusResult::ok) break;
    (void)a->read(in);  // own frame: discarded
    if (b->wait_readable(100) && b->read(in) == BusResult::ok) ++frames;
    (void)b->read(in);  // would_block
  }
  const long after = g_allocations.load();
  EXPECT_EQ(frames, 2000);
  PRIMAP_SKIP_WITHOUT_NEW_COUNTER();
  EXPECT_EQ(after - before, 0);
}

TEST(UdpBus, PingPongLatency) {
  // One thread, two nodes: frame k goes a -> b, b answers k -> a. Every frame must arrive intact
  // and in order; the median round trip (two writes, two waits, two reads) must fit one 2 kHz
  // cycle. The median, unlike the mean, ignores the odd preemption on a loaded machine.
  auto a = open_bus(udp_spec(9));
  auto b = open_bus(udp_spec(9));
  const int n = 5000;
  std::vector<double> us(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) {
    const auto t0 = std::chrono::steady_clock::now();
    CanFrame f = kExampleFrame;
    f.data[4] = static_cast<std::uint8_t>(k);
    f.data[5] = static_cast<std::uint8_t>(k >> 8);
    ASSERT_EQ(a->write(f), BusResult::ok);
    CanFrame g{};
    ASSERT_TRUE(b->wait_readable(1000));
    ASSERT_EQ(b->read(g), BusResult::ok);
    ASSERT_TRUE(same(g, f)) << k;
    g.id = 0x182;
    ASSERT_EQ(b->write(g), BusResult::ok);
    CanFrame h{};
    ASSERT_TRUE(a->wait_readable(1000));
    ASSERT_EQ(a->read(h), BusResult::ok);
    ASSERT_EQ(h.id, 0x182u);
    ASSERT_EQ(h.data[4], f.data[4]);
    ASSERT_EQ(h.data[5], f.data[5]);
    us[static_cast<std::size_t>(k)] =
        std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  }
  std::sort(us.begin(), us.end());
  const double median = us[us.size() / 2];
  std::printf(
      "udp bus: in-process round trip median %.2f us, 99th percentile %.2f us, max %.2f us\n",
      median, us[us.size() * 99 / 100], us.back());
  EXPECT_LT(median, 500.0) << "a round trip must fit a 2 kHz cycle";
}

// ---------------------------------------------------------------------------------------------
// Separate processes (the daemon and the simulator are separate programs)
// ---------------------------------------------------------------------------------------------

TEST(UdpBus, SeparateProcessesShareTheBus) {
  const std::string spec = udp_spec(10);
  auto parent = open_bus(spec);
  auto listener = open_bus(spec);
  std::fflush(stdout);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    // Child: an "amplifier". Says hello, answers one request with data+1, never sees itself.
    int code = 0;
    try {
      auto child = open_bus(spec);
      if (child->write(make_frame(0x200, 0, {0xAB})) != BusResult::ok) code = 10;
      CanFrame req{};
      while (code == 0) {
        if (!child->wait_readable(5000)) {
          code = 11;
          break;
        }
        if (child->read(req) != BusResult::ok) continue;
        if (req.id == 0x200) code = 12;  // its own hello must never come back
        if (req.id == 0x300) break;
      }
      if (code == 0) {
        CanFrame rep = req;
        rep.id = 0x301;
        for (std::size_t i = 0; i < rep.len; ++i)
          rep.data[i] = static_cast<std::uint8_t>(rep.data[i] + 1);
        if (child->write(rep) != BusResult::ok) code = 13;
        if (child->stats().rx_own_dropped != 1u) code = 14;
      }
    } catch (...) {
      code = 15;
    }
    ::_exit(code);
  }
  CanFrame f{};
  bool hello = false;
  for (int i = 0; i < 100 && !hello; ++i) {
    if (parent->wait_readable(100) && parent->read(f) == BusResult::ok)
      hello = f.id == 0x200 && f.data[0] == 0xAB;
  }
  ASSERT_TRUE(hello) << "no hello from the child process";
  ASSERT_EQ(parent->write(make_frame(0x300, kCanFlagFd, {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12})),
            BusResult::ok);
  bool reply = false;
  for (int i = 0; i < 100 && !reply; ++i) {
    if (parent->wait_readable(100) && parent->read(f) == BusResult::ok && f.id == 0x301) {
      reply = true;
      ASSERT_EQ(f.len, 12);
      for (std::size_t k = 0; k < 12; ++k) EXPECT_EQ(f.data[k], k + 2);
    }
  }
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "child failure code";
  EXPECT_TRUE(reply);
  const std::vector<CanFrame> heard = drain(*listener);
  ASSERT_EQ(heard.size(), 3u) << "listener: hello, request, reply";
  EXPECT_EQ(heard[0].id, 0x200u);
  EXPECT_EQ(heard[1].id, 0x300u);
  EXPECT_EQ(heard[2].id, 0x301u);
}

TEST(UdpBus, LoopbackDownFailsWithAClearMessage) {
  // In a child: a new network namespace has its loopback down, as a misconfigured container.
  int pipefd[2];
  ASSERT_EQ(::pipe(pipefd), 0);
  std::fflush(stdout);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::close(pipefd[0]);
    if (::unshare(CLONE_NEWNET) != 0) ::_exit(77);
    std::string msg = "no exception";
    try {
      (void)open_bus("udp:47000");
    } catch (const std::runtime_error& e) {
      msg = e.what();
    } catch (...) {
      msg = "other exception";
    }
    (void)!::write(pipefd[1], msg.data(), msg.size());
    ::_exit(0);
  }
  ::close(pipefd[1]);
  std::string msg;
  char buf[512];
  ssize_t n;
  while ((n = ::read(pipefd[0], buf, sizeof buf)) > 0) msg.append(buf, static_cast<std::size_t>(n));
  ::close(pipefd[0]);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status));
  if (WEXITSTATUS(status) == 77) GTEST_SKIP() << "unshare(CLONE_NEWNET) not permitted here";
  EXPECT_TRUE(contains(msg, "udp:47000: ")) << msg;
  EXPECT_TRUE(contains(msg, "ip link set lo up")) << msg;
  std::printf("loopback down: %s\n", msg.c_str());
}

// ---------------------------------------------------------------------------------------------
// SocketCAN
// ---------------------------------------------------------------------------------------------

bool kernel_has_af_can() {
  const int s = ::socket(PF_CAN, SOCK_RAW, CAN_RAW);
  if (s < 0) return false;
  ::close(s);
  return true;
}

std::string open_error(const std::string& spec) {
  try {
    (void)open_bus(spec);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "opened";
}

TEST(SocketCanBus, OpenFailsClearlyOrWorks) {
  if (!kernel_has_af_can()) {
    ASSERT_EQ(errno, EAFNOSUPPORT);
    EXPECT_EQ(open_error("socketcan:vcan0"),
              "socketcan:vcan0: socket(AF_CAN) failed: Address family not supported by protocol "
              "(kernel without SocketCAN? use --bus udp:PORT)");
    return;
  }
  // AF_CAN exists: a missing interface and a non-CAN interface are named.
  const std::string missing = open_error("socketcan:primapnone9");
  EXPECT_TRUE(contains(missing, "socketcan:primapnone9: ioctl(SIOCGIFINDEX, primapnone9) failed"))
      << missing;
  EXPECT_TRUE(contains(missing, "ip link add dev primapnone9 type vcan")) << missing;
  const std::string lo = open_error("socketcan:lo");
  EXPECT_TRUE(contains(lo, "lo is not a CAN interface")) << lo;
}

TEST(SocketCanBus, Vcan0RoundTrip) {
  if (!kernel_has_af_can()) GTEST_SKIP() << "kernel without AF_CAN";
  if (::if_nametoindex("vcan0") == 0)
    GTEST_SKIP() << "no vcan0 (ip link add dev vcan0 type vcan && ip link set up vcan0)";
  auto a = open_bus("socketcan:vcan0");
  auto b = open_bus("socketcan:vcan0");
  auto listener = open_bus("socketcan:vcan0");
  EXPECT_EQ(a->kind(), BusKind::socketcan);
  std::printf("vcan0: CAN FD %s\n", a->supports_fd() ? "yes" : "no");
  std::vector<CanFrame> sent = {
      make_frame(0x182, 0, {0x11, 0x00, 0x2E, 0xFB, 0x34, 0x12, 0x7F, 0x22}),
      make_frame(0x1ABCDEF0, kCanFlagExtended, {1, 2, 3}), make_frame(0x7FF, kCanFlagRtr, {})};
  if (a->supports_fd()) {
    sent.push_back(kExampleFrame);
    CanFrame big = make_frame(0x123, kCanFlagFd, {});
    big.len = 64;
    for (std::size_t i = 0; i < 64; ++i) big.data[i] = static_cast<std::uint8_t>(255 - i);
    sent.push_back(big);
  } else {
    EXPECT_EQ(a->write(kExampleFrame), BusResult::invalid_frame);
  }
  for (const CanFrame& f : sent) ASSERT_EQ(a->write(f), BusResult::ok) << a->last_errno();
  const std::vector<CanFrame> at_b = drain(*b);
  const std::vector<CanFrame> at_l = drain(*listener);
  const std::vector<CanFrame> at_a = drain(*a, 50);
  ASSERT_EQ(at_b.size(), sent.size());
  ASSERT_EQ(at_l.size(), sent.size());
  EXPECT_EQ(at_a.size(), 0u) << "a node must not receive its own frames";
  for (std::size_t i = 0; i < sent.size(); ++i) {
    EXPECT_TRUE(same(at_b[i], sent[i])) << i;
    EXPECT_TRUE(same(at_l[i], sent[i])) << i;
  }
  CanFrame f{};
  EXPECT_EQ(b->read(f), BusResult::would_block);
  EXPECT_FALSE(b->wait_readable(20));
  // Per-call functions do not allocate on this transport either.
  const long before = g_allocations.load();
  for (int i = 0; i < 200; ++i) {
    ASSERT_EQ(a->write(sent[0]), BusResult::ok);
    ASSERT_TRUE(b->wait_readable(1000));
    ASSERT_EQ(b->read(f), BusResult::ok);
  }
  PRIMAP_SKIP_WITHOUT_NEW_COUNTER();
  EXPECT_EQ(g_allocations.load() - before, 0);
}

}  // namespace
}  // namespace bus
}  // namespace primap
