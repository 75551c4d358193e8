#!/bin/sh
# Runs "$@" in a fresh network namespace holding only an up loopback interface (plus a
# 224.0.0.0/4 route on lo, which LCM's udpm:// needs), so network tests can neither see nor
# disturb the host's traffic and parallel ctest runs cannot collide on ports.
# Falls back to running "$@" directly on the host's loopback when namespaces are unavailable
# (not root, no unshare/ip, or a sandbox refusing CLONE_NEWNET). The test sees PRIMAP_NETNS=1
# inside a namespace and PRIMAP_NETNS=0 otherwise.
# Used as the CROSSCOMPILING_EMULATOR of network test executables (tests/CMakeLists.txt).
set -u
if [ "${PRIMAP_NETNS:-}" = "" ] && command -v unshare >/dev/null 2>&1 && command -v ip >/dev/null 2>&1 \
   && unshare -n true >/dev/null 2>&1; then
  PRIMAP_NETNS=1 exec unshare -n sh -c '
    ip link set lo up || exit 125
    ip route add 224.0.0.0/4 dev lo 2>/dev/null || true
    exec "$@"' run_in_netns "$@"
fi
PRIMAP_NETNS=${PRIMAP_NETNS:-0} exec "$@"
