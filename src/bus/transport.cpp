/// \file bus.cpp
/// SocketCAN and loopback-UDP implementations of primap::Bus (see bus.hpp and
/// docs/can-protocol.md section 8).

#include "primap_bus/transport.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <net/if_arp.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/random.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <system_error>
#include <utility>

#include "primap_support/clock.hpp"
#include "primap_support/spec.hpp"

namespace primap {
namespace bus {

namespace {

constexpr std::uint8_t kUdpMagic[4] = {'P', 'C', 'A', 'N'};
/// Loopback broadcast: a 127/8 address can never leave the host (RFC 1122 3.2.1.3), and every
/// socket bound to it with SO_REUSEADDR receives each datagram (docs/can-protocol.md 8.1).
constexpr const char* kUdpBroadcastAddress = "127.255.255.255";
/// read() discards at most this many own/malformed datagrams per call, so one call is bounded
/// even if another process floods the port; the caller polls again (fd stays readable).
constexpr int kMaxDiscardsPerRead = 256;

std::string errno_text(int err) {
  return std::error_code(err, std::generic_category()).message();
}

[[noreturn]] void os_failure(const std::string& spec, const std::string& call, int err,
                             const std::string& hint = {}) {
  std::string msg = spec + ": " + call + " failed: " + errno_text(err);
  if (!hint.empty()) msg += " (" + hint + ")";
  throw std::runtime_error(msg);
}

/// Closes a descriptor unless released (construction may throw half way).
class FdGuard {
 public:
  explicit FdGuard(int fd) noexcept : fd_(fd) {}
  ~FdGuard() {
    if (fd_ >= 0) ::close(fd_);
  }
  FdGuard(const FdGuard&) = delete;
  FdGuard& operator=(const FdGuard&) = delete;
  int get() const noexcept { return fd_; }
  int release() noexcept { return std::exchange(fd_, -1); }

 private:
  int fd_;
};

std::int64_t monotonic_ms() noexcept {
  return support::monotonic_ns() / 1000000;
}

/// Waits for POLLIN up to `remaining_ms` (< 0 forever), restarting on EINTR. Returns 1 readable
/// (or error condition pending), 0 timeout.
int poll_in(int fd, std::int64_t deadline_ms, bool forever) noexcept {
  for (;;) {
    int timeout = -1;
    if (!forever) {
      const std::int64_t left = deadline_ms - monotonic_ms();
      timeout = left <= 0 ? 0 : static_cast<int>(left);
    }
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, timeout);
    if (r > 0) return 1;
    if (r == 0) return 0;
    if (errno != EINTR) return 1;  // let read() report the error
  }
}

/// recvmsg() with the SO_RXQ_OVFL counter; returns bytes or -1 (errno set). `flags_out` gets
/// msg_flags (MSG_TRUNC).
ssize_t recv_with_drops(int fd, void* buf, std::size_t len, int flags, std::uint32_t& drops,
                        int& flags_out) noexcept {
  iovec iov{buf, len};
  alignas(cmsghdr) unsigned char control[CMSG_SPACE(sizeof(std::uint32_t))];
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control;
  msg.msg_controllen = sizeof control;
  const ssize_t n = ::recvmsg(fd, &msg, flags | MSG_DONTWAIT);
  if (n < 0) return n;
  flags_out = msg.msg_flags;
  for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
    if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_RXQ_OVFL &&
        c->cmsg_len >= CMSG_LEN(sizeof(std::uint32_t))) {
      std::memcpy(&drops, CMSG_DATA(c), sizeof drops);  // cmsg data may be unaligned
    }
  }
  return n;
}

void set_int_option(int fd, int level, int name, int value, const std::string& spec,
                    const char* what) {
  if (::setsockopt(fd, level, name, &value, sizeof value) != 0) os_failure(spec, what, errno);
}

// ------------------------------------------------------------------------------------------------
// UDP loopback transport
// ------------------------------------------------------------------------------------------------

class UdpBus final : public Bus {
 public:
  UdpBus(BusSpec spec, int fd, std::uint64_t tag, const sockaddr_in& dest) noexcept
      : Bus(std::move(spec), fd, true), tag_(tag), dest_(dest) {}

  BusResult write(const CanFrame& frame) noexcept override {
    std::uint8_t buf[detail::kUdpMaxDatagram];
    const std::size_t n = detail::udp_encode(frame, tag_, buf);
    if (n == 0) return BusResult::invalid_frame;
    const ssize_t r = ::sendto(fd_, buf, n, MSG_DONTWAIT | MSG_NOSIGNAL,
                               reinterpret_cast<const sockaddr*>(&dest_), sizeof dest_);
    if (r == static_cast<ssize_t>(n)) {
      ++stats_.tx_frames;
      return BusResult::ok;
    }
    const int err = r < 0 ? errno : EMSGSIZE;
    const BusResult res = detail::classify_send_errno(err);
    if (res == BusResult::would_block) {
      ++stats_.tx_would_block;
    } else {
      ++stats_.tx_errors;
      last_errno_ = err;
    }
    return res;
  }

  BusResult read(CanFrame& frame) noexcept override {
    for (int i = 0; i < kMaxDiscardsPerRead; ++i) {
      std::uint8_t buf[detail::kUdpMaxDatagram];
      int mflags = 0;
      const ssize_t n = recv_with_drops(fd_, buf, sizeof buf, 0, stats_.rx_kernel_drops, mflags);
      if (n < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK) return BusResult::would_block;
        if (errno == EINTR) continue;
        ++stats_.rx_errors;
        last_errno_ = errno;
        return BusResult::error;
      }
      CanFrame f{};
      std::uint64_t tag = 0;
      if ((mflags & MSG_TRUNC) || !detail::udp_decode(buf, static_cast<std::size_t>(n), f, tag)) {
        ++stats_.rx_malformed;
        continue;
      }
      if (tag == tag_) {
        ++stats_.rx_own_dropped;
        continue;
      }
      if (options_.status_and_emergency_only &&
          ((f.flags & kCanFlagExtended) || !status_or_emergency_id(f.id))) {
        ++stats_.rx_filtered;
        continue;
      }
      frame = f;
      ++stats_.rx_frames;
      return BusResult::ok;
    }
    return BusResult::would_block;
  }

  bool wait_readable(int timeout_ms) noexcept override {
    const bool forever = timeout_ms < 0;
    const std::int64_t deadline = monotonic_ms() + (forever ? 0 : timeout_ms);
    for (;;) {
      if (poll_in(fd_, deadline, forever) == 0) return false;
      // Look at the head datagram; discard it if it is our own or garbage, so that "readable"
      // means read() will return a frame.
      std::uint8_t buf[detail::kUdpMaxDatagram];
      const ssize_t n = ::recv(fd_, buf, sizeof buf, MSG_PEEK | MSG_DONTWAIT | MSG_TRUNC);
      if (n < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK || errno == EINTR) continue;
        return true;  // read() reports the error
      }
      CanFrame f{};
      std::uint64_t tag = 0;
      const bool ok = static_cast<std::size_t>(n) <= sizeof buf &&
                      detail::udp_decode(buf, static_cast<std::size_t>(n), f, tag);
      if (ok && tag != tag_) return true;
      int mflags = 0;
      if (recv_with_drops(fd_, buf, sizeof buf, 0, stats_.rx_kernel_drops, mflags) >= 0) {
        ++(ok ? stats_.rx_own_dropped : stats_.rx_malformed);
      }
    }
  }

 private:
  std::uint64_t tag_;
  sockaddr_in dest_;
};

std::uint64_t make_sender_tag() noexcept {
  std::uint64_t tag = 0;
  if (::getrandom(&tag, sizeof tag, GRND_NONBLOCK) == static_cast<ssize_t>(sizeof tag) && tag != 0)
    return tag;
  // Entropy pool not ready (early boot): pid, time and an address still differ between nodes.
  const auto now = static_cast<std::uint64_t>(support::monotonic_ns());
  tag = (static_cast<std::uint64_t>(::getpid()) << 40) ^ now ^ (now << 20) ^
        reinterpret_cast<std::uintptr_t>(&tag);
  return tag | 1u;
}

std::unique_ptr<Bus> open_udp(BusSpec spec) {
  const std::string& s = spec.text;
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(spec.port);
  if (::inet_pton(AF_INET, kUdpBroadcastAddress, &addr.sin_addr) != 1) {
    throw std::runtime_error(s + ": inet_pton(" + kUdpBroadcastAddress + ") failed");
  }
  const std::string where = std::string(kUdpBroadcastAddress) + ":" + std::to_string(spec.port);

  // Route check first, with a throwaway socket: connect() on UDP sends nothing, it only looks up
  // the route, so a namespace whose loopback is down fails here with a clear message instead of
  // at the first write.
  {
    FdGuard probe(::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0));
    if (probe.get() < 0) os_failure(s, "socket(AF_INET, SOCK_DGRAM)", errno);
    set_int_option(probe.get(), SOL_SOCKET, SO_BROADCAST, 1, s, "setsockopt(SO_BROADCAST)");
    if (::connect(probe.get(), reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
      os_failure(s, "route lookup for " + where, errno,
                 "loopback interface down? ip link set lo up");
    }
  }

  FdGuard fd(::socket(AF_INET, SOCK_DGRAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0));
  if (fd.get() < 0) os_failure(s, "socket(AF_INET, SOCK_DGRAM)", errno);
  // Every node binds the same address and port: SO_REUSEADDR lets them, and the kernel then
  // delivers each broadcast datagram to all of them.
  set_int_option(fd.get(), SOL_SOCKET, SO_REUSEADDR, 1, s, "setsockopt(SO_REUSEADDR)");
  set_int_option(fd.get(), SOL_SOCKET, SO_BROADCAST, 1, s, "setsockopt(SO_BROADCAST)");
  int one = 1;
  (void)::setsockopt(fd.get(), SOL_SOCKET, SO_RXQ_OVFL, &one,
                     sizeof one);  // drop counter, optional
  // Bound to the broadcast address itself, the socket receives only datagrams sent to it, never
  // unicast traffic to the same port.
  if (::bind(fd.get(), reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    const int err = errno;
    os_failure(s, "bind(" + where + ")", err,
               err == EADDRINUSE
                   ? "another program holds the port without SO_REUSEADDR; pick another PORT"
                   : "loopback interface down? ip link set lo up");
  }
  return std::unique_ptr<Bus>(new UdpBus(std::move(spec), fd.release(), make_sender_tag(), addr));
}

// ------------------------------------------------------------------------------------------------
// SocketCAN transport
// ------------------------------------------------------------------------------------------------

class SocketCanBus final : public Bus {
 public:
  SocketCanBus(BusSpec spec, int fd, bool fd_capable) noexcept
      : Bus(std::move(spec), fd, fd_capable) {}

  BusResult write(const CanFrame& frame) noexcept override {
    if (!can_frame_valid(frame)) return BusResult::invalid_frame;
    const bool fd_frame = (frame.flags & kCanFlagFd) != 0;
    if (fd_frame && !supports_fd_) return BusResult::invalid_frame;
    canfd_frame cf{};
    cf.can_id = frame.id;
    if (frame.flags & kCanFlagExtended) cf.can_id |= CAN_EFF_FLAG;
    if (frame.flags & kCanFlagRtr) cf.can_id |= CAN_RTR_FLAG;
    cf.len = frame.len;
    if (fd_frame) {
      if (frame.flags & kCanFlagBrs) cf.flags |= CANFD_BRS;
      if (frame.flags & kCanFlagEsi) cf.flags |= CANFD_ESI;
    }
    std::memcpy(cf.data, frame.data.data(), frame.len);
    // The kernel tells the two kinds apart by size: CAN_MTU (16) for classic, CANFD_MTU (72) for
    // FD.
    const std::size_t size = fd_frame ? CANFD_MTU : CAN_MTU;
    const ssize_t r = ::send(fd_, &cf, size, MSG_DONTWAIT | MSG_NOSIGNAL);
    if (r == static_cast<ssize_t>(size)) {
      ++stats_.tx_frames;
      return BusResult::ok;
    }
    const int err = r < 0 ? errno : EIO;
    const BusResult res = detail::classify_send_errno(err);
    if (res == BusResult::would_block) {
      ++stats_.tx_would_block;
    } else {
      ++stats_.tx_errors;
      last_errno_ = err;
    }
    return res;
  }

  BusResult read(CanFrame& frame) noexcept override {
    for (int i = 0; i < kMaxDiscardsPerRead; ++i) {
      canfd_frame cf{};
      int mflags = 0;
      const ssize_t n = recv_with_drops(fd_, &cf, sizeof cf, 0, stats_.rx_kernel_drops, mflags);
      if (n < 0) {
        if (errno == EAGAIN || errno == EWOULDBLOCK) return BusResult::would_block;
        if (errno == EINTR) continue;
        ++stats_.rx_errors;
        last_errno_ = errno;
        return BusResult::error;
      }
      if (cf.can_id & CAN_ERR_FLAG) {
        // linux/can/error.h: the class bits are in can_id; restarts come as CAN_ERR_RESTARTED.
        ++stats_.rx_error_frames;
        if (cf.can_id & CAN_ERR_BUSOFF) {
          ++stats_.bus_off_events;
          bus_off_ = true;
        }
        if (cf.can_id & CAN_ERR_RESTARTED) bus_off_ = false;
        continue;
      }
      CanFrame f{};
      bool ok = true;
      if (n == static_cast<ssize_t>(CANFD_MTU)) {
        f.flags = kCanFlagFd;
        if (cf.flags & CANFD_BRS) f.flags |= kCanFlagBrs;
        if (cf.flags & CANFD_ESI) f.flags |= kCanFlagEsi;
      } else if (n != static_cast<ssize_t>(CAN_MTU)) {
        ok = false;
      } else if (cf.can_id & CAN_RTR_FLAG) {
        f.flags = kCanFlagRtr;
      }
      if (cf.can_id & CAN_EFF_FLAG) {
        f.flags |= kCanFlagExtended;
        f.id = cf.can_id & CAN_EFF_MASK;
      } else {
        f.id = cf.can_id & CAN_SFF_MASK;
      }
      f.len = cf.len;
      if (ok && f.len <= kCanFdMaxLen) std::memcpy(f.data.data(), cf.data, f.len);
      if (!ok || !can_frame_valid(f)) {
        ++stats_.rx_malformed;
        continue;
      }
      frame = f;
      ++stats_.rx_frames;
      bus_off_ = false;  // a frame from another node: the controller is on the bus
      return BusResult::ok;
    }
    return BusResult::would_block;
  }

  bool wait_readable(int timeout_ms) noexcept override {
    // The kernel already withholds our own frames (CAN_RAW_RECV_OWN_MSGS = 0).
    const bool forever = timeout_ms < 0;
    return poll_in(fd_, monotonic_ms() + (forever ? 0 : timeout_ms), forever) != 0;
  }
};

std::unique_ptr<Bus> open_socketcan(BusSpec spec, const BusOptions& options) {
  const std::string& s = spec.text;
  const std::string& ifname = spec.interface;
  FdGuard fd(::socket(PF_CAN, SOCK_RAW | SOCK_NONBLOCK | SOCK_CLOEXEC, CAN_RAW));
  if (fd.get() < 0) {
    const int err = errno;
    if (err == EAFNOSUPPORT)
      os_failure(s, "socket(AF_CAN)", err, "kernel without SocketCAN? use --bus udp:PORT");
    if (err == EPROTONOSUPPORT)
      os_failure(s, "socket(AF_CAN, SOCK_RAW, CAN_RAW)", err, "CAN_RAW missing: modprobe can-raw");
    os_failure(s, "socket(AF_CAN, SOCK_RAW, CAN_RAW)", err);
  }

  ifreq ifr{};
  std::memcpy(ifr.ifr_name, ifname.c_str(), ifname.size() + 1);  // length checked by parse_bus_spec
  if (::ioctl(fd.get(), SIOCGIFINDEX, &ifr) != 0) {
    const int err = errno;
    os_failure(s, "ioctl(SIOCGIFINDEX, " + ifname + ")", err,
               err == ENODEV ? "no such interface; a virtual one: ip link add dev " + ifname +
                                   " type vcan && ip link set up " + ifname
                             : std::string{});
  }
  const int ifindex = ifr.ifr_ifindex;

  if (::ioctl(fd.get(), SIOCGIFHWADDR, &ifr) != 0)
    os_failure(s, "ioctl(SIOCGIFHWADDR, " + ifname + ")", errno);
  if (ifr.ifr_hwaddr.sa_family != ARPHRD_CAN) {
    throw std::runtime_error(s + ": " + ifname + " is not a CAN interface (link type " +
                             std::to_string(ifr.ifr_hwaddr.sa_family) +
                             ", expected ARPHRD_CAN = " + std::to_string(ARPHRD_CAN) + ")");
  }
  if (::ioctl(fd.get(), SIOCGIFFLAGS, &ifr) != 0)
    os_failure(s, "ioctl(SIOCGIFFLAGS, " + ifname + ")", errno);
  if (!(ifr.ifr_flags & IFF_UP)) {
    throw std::runtime_error(s + ": interface " + ifname + " is down (ip link set up " + ifname +
                             ")");
  }
  if (::ioctl(fd.get(), SIOCGIFMTU, &ifr) != 0)
    os_failure(s, "ioctl(SIOCGIFMTU, " + ifname + ")", errno);
  const int mtu = ifr.ifr_mtu;
  if (mtu != static_cast<int>(CAN_MTU) && mtu < static_cast<int>(CANFD_MTU)) {
    throw std::runtime_error(s + ": " + ifname + " has MTU " + std::to_string(mtu) + ", expected " +
                             std::to_string(CAN_MTU) +
                             " (classic CAN) or >= " + std::to_string(CANFD_MTU) + " (CAN FD)");
  }
  const bool fd_capable = mtu >= static_cast<int>(CANFD_MTU);

  if (fd_capable) {
    int on = 1;
    if (::setsockopt(fd.get(), SOL_CAN_RAW, CAN_RAW_FD_FRAMES, &on, sizeof on) != 0) {
      os_failure(s, "setsockopt(CAN_RAW_FD_FRAMES)", errno, "kernel without CAN FD support");
    }
  }
  // Explicit CAN bus semantics (these are the kernel defaults): other sockets on this host see
  // our frames, we never see our own.
  set_int_option(fd.get(), SOL_CAN_RAW, CAN_RAW_LOOPBACK, 1, s, "setsockopt(CAN_RAW_LOOPBACK)");
  set_int_option(fd.get(), SOL_CAN_RAW, CAN_RAW_RECV_OWN_MSGS, 0, s,
                 "setsockopt(CAN_RAW_RECV_OWN_MSGS)");
  int one = 1;
  (void)::setsockopt(fd.get(), SOL_SOCKET, SO_RXQ_OVFL, &one,
                     sizeof one);  // drop counter, optional
  if (options.status_and_emergency_only) {
    can_filter filters[1 + 2 * kAmplifierCount];  // emergency, statuses, thermal statuses (4.6)
    filters[0].can_id = kCanIdEmergency;
    filters[0].can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    for (int i = 0; i < kAmplifierCount; ++i) {
      filters[1 + i].can_id = kCanIdStatusBase + static_cast<std::uint32_t>(i);
      filters[1 + i].can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
      filters[1 + kAmplifierCount + i].can_id = kCanIdThermalBase + static_cast<std::uint32_t>(i);
      filters[1 + kAmplifierCount + i].can_mask = CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG;
    }
    if (::setsockopt(fd.get(), SOL_CAN_RAW, CAN_RAW_FILTER, filters, sizeof filters) != 0) {
      os_failure(s, "setsockopt(CAN_RAW_FILTER)", errno);
    }
  }
  if (options.error_frames) {
    const can_err_mask_t mask = CAN_ERR_BUSOFF | CAN_ERR_CRTL | CAN_ERR_PROT | CAN_ERR_RESTARTED |
                                CAN_ERR_ACK | CAN_ERR_BUSERROR | CAN_ERR_TX_TIMEOUT;
    if (::setsockopt(fd.get(), SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof mask) != 0) {
      os_failure(s, "setsockopt(CAN_RAW_ERR_FILTER)", errno);
    }
  }

  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifindex;
  if (::bind(fd.get(), reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    os_failure(s, "bind(" + ifname + ")", errno);
  }
  return std::unique_ptr<Bus>(new SocketCanBus(std::move(spec), fd.release(), fd_capable));
}

std::string spec_help() {
  return "expected socketcan:IFACE (e.g. socketcan:vcan0) or udp:PORT (e.g. udp:47000)";
}

}  // namespace

// ------------------------------------------------------------------------------------------------
// Bus, spec parsing, factory
// ------------------------------------------------------------------------------------------------

Bus::Bus(BusSpec spec, int fd, bool supports_fd) noexcept
    : spec_(std::move(spec)), fd_(fd), supports_fd_(supports_fd) {}

Bus::~Bus() {
  if (fd_ >= 0) ::close(fd_);
}

BusSpec parse_bus_spec(const std::string& spec) {
  const std::string quoted = "bus spec '" + spec + "'";
  support::SpecParts parts;  // KIND:ADDRESS, cut at the first ':' (primap_support/spec.hpp)
  if (!support::split_spec(spec, ':', parts)) {
    throw invalid_argument(quoted + ": missing ':' between transport and address; " + spec_help());
  }
  const std::string& kind = parts.first;
  const std::string& rest = parts.second;
  BusSpec out;
  out.text = spec;
  if (kind == "socketcan") {
    if (rest.empty()) throw invalid_argument(quoted + ": interface name is empty; " + spec_help());
    if (rest.size() >= IFNAMSIZ) {
      throw invalid_argument(quoted + ": interface name '" + rest + "' has " +
                             std::to_string(rest.size()) + " characters, at most " +
                             std::to_string(IFNAMSIZ - 1) + " allowed");
    }
    for (char c : rest) {
      const auto u = static_cast<unsigned char>(c);
      if (u <= 0x20 || u >= 0x7F || c == '/' || c == ':') {
        throw invalid_argument(quoted + ": interface name '" + rest +
                               "' contains a character not allowed in a Linux interface name "
                               "(whitespace, control, '/', ':' or non-ASCII)");
      }
    }
    if (rest == "." || rest == "..")
      throw invalid_argument(quoted + ": '" + rest + "' is not an interface name");
    out.kind = BusKind::socketcan;
    out.interface = rest;
    return out;
  }
  if (kind == "udp") {
    if (rest.empty()) throw invalid_argument(quoted + ": port is empty; " + spec_help());
    if (rest.size() > 5 || rest.find_first_not_of("0123456789") != std::string::npos) {
      throw invalid_argument(quoted + ": port '" + rest +
                             "' is not a decimal number in [1, 65535]");
    }
    const unsigned long port = std::stoul(rest);
    if (port < 1 || port > 65535) {
      throw invalid_argument(quoted + ": port " + std::to_string(port) + " is outside [1, 65535]");
    }
    out.kind = BusKind::udp;
    out.port = static_cast<std::uint16_t>(port);
    return out;
  }
  throw invalid_argument(quoted + ": unknown transport '" + kind + "'; " + spec_help());
}

std::unique_ptr<Bus> open_bus(const std::string& spec, const BusOptions& options) {
  BusSpec parsed = parse_bus_spec(spec);
  std::unique_ptr<Bus> bus = parsed.kind == BusKind::socketcan
                                 ? open_socketcan(std::move(parsed), options)
                                 : open_udp(std::move(parsed));
  bus->options_ = options;
  return bus;
}

namespace detail {

std::size_t udp_encode(const CanFrame& frame, std::uint64_t sender_tag,
                       std::uint8_t* out) noexcept {
  if (!can_frame_valid(frame)) return 0;
  for (int i = 0; i < 4; ++i) out[i] = kUdpMagic[i];
  out[4] = kUdpVersion;
  out[5] = frame.flags;
  out[6] = frame.len;
  out[7] = 0;
  for (int i = 0; i < 8; ++i) out[8 + i] = static_cast<std::uint8_t>(sender_tag >> (8 * i));
  for (int i = 0; i < 4; ++i) out[16 + i] = static_cast<std::uint8_t>(frame.id >> (8 * i));
  for (std::size_t i = 0; i < frame.len; ++i) out[kUdpHeaderLen + i] = frame.data[i];
  return kUdpHeaderLen + frame.len;
}

bool udp_decode(const std::uint8_t* in, std::size_t n, CanFrame& frame,
                std::uint64_t& sender_tag) noexcept {
  if (n < kUdpHeaderLen || n > kUdpMaxDatagram) return false;
  for (int i = 0; i < 4; ++i) {
    if (in[i] != kUdpMagic[i]) return false;
  }
  if (in[4] != kUdpVersion || in[7] != 0) return false;
  CanFrame f{};
  f.flags = in[5];
  f.len = in[6];
  if (n != kUdpHeaderLen + f.len) return false;
  std::uint64_t tag = 0;
  for (int i = 0; i < 8; ++i) tag |= static_cast<std::uint64_t>(in[8 + i]) << (8 * i);
  for (int i = 0; i < 4; ++i) f.id |= static_cast<std::uint32_t>(in[16 + i]) << (8 * i);
  for (std::size_t i = 0; i < f.len; ++i) f.data[i] = in[kUdpHeaderLen + i];
  if (!can_frame_valid(f)) return false;
  frame = f;
  sender_tag = tag;
  return true;
}

BusResult classify_send_errno(int err) noexcept {
  if (err == EAGAIN || err == EWOULDBLOCK || err == ENOBUFS) return BusResult::would_block;
  return BusResult::error;
}

}  // namespace detail

}  // namespace bus
}  // namespace primap
