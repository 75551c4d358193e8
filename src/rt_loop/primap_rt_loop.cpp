/// \file primap_rt_loop.cpp
/// `primap-rt-loop`: the hard-real-time pointing daemon (docs/rt-loop.md). Its lifecycle is
/// daemon_lifecycle.hpp, its threads daemon_threads.hpp, its command line config.hpp.

#include "daemon_lifecycle.hpp"

int main(int argc, char** argv) {
  return primap::daemon::run_daemon(argc, argv);
}
