#pragma once
/// \file daemon_namespaces.hpp
/// The daemon's own code lives in primap::daemon and uses, unqualified, the amplifier bus
/// component (primap::bus), the LCM messages (primap::msg), the programs' support code
/// (primap::support) and the library's lock-free buffers (primap::rt). Internal to the daemon's
/// set-up code (configuration, controller set-up, summary, main); the real-time cycle's headers
/// (rt_cycle.hpp, cycle_io.hpp, loop_stats.hpp, rules/, rt_policy.hpp, rt_thread.hpp,
/// thermal_supervisor.hpp) qualify their names instead and must not include it
/// (tests/unit/rt_loop/test_rt_cycle_includes.cpp looks for the marker below).

#define PRIMAP_DAEMON_NAMESPACES_INCLUDED 1

namespace primap {
namespace bus {}
namespace msg {}
namespace support {}
namespace rt {}
namespace daemon {
using namespace primap::bus;
using namespace primap::msg;
using namespace primap::support;
using namespace primap::rt;
}  // namespace daemon
}  // namespace primap
