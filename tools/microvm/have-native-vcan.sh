#!/usr/bin/env bash
# have-native-vcan.sh: can programs on this host use a real vcan bus without a VM?
#
# Exit 0 and print how on stdout:
#   netns  a vcan device can be created in a private network namespace (`unshare -n` as root,
#          `unshare -rn` otherwise); run-in-vm.sh then creates vcan0 there, isolated from the host
#   host   `ip link add dev primaptest0 type vcan` works on the host (the probe device is deleted
#          again), or a vcan0 already exists
# Exit 1 (printing the reason on stderr) when neither holds, e.g. a kernel without SocketCAN:
# then run-in-vm.sh boots its microVM.
set -uo pipefail

ip=$(command -v ip) || { echo "have-native-vcan: no 'ip' (iproute2)" >&2; exit 1; }
probe=primaptest0

# Sockets, not just the device, must work: an unprivileged namespace cannot load modules, so
# there the CAN core and raw protocol must already be loaded.
raw_can_possible() {
  [[ $(id -u) == 0 ]] && return 0
  [[ -d /sys/module/can && -d /sys/module/can_raw ]]
}

if command -v unshare >/dev/null 2>&1 && raw_can_possible; then
  if [[ $(id -u) == 0 ]]; then ns=(unshare -n); else ns=(unshare -rn); fi
  # The namespace, and the probe device with it, vanish when the command exits.
  if "${ns[@]}" "$ip" link add dev "$probe" type vcan 2>/dev/null; then
    echo netns
    exit 0
  fi
fi

if "$ip" link add dev "$probe" type vcan 2>/dev/null; then
  "$ip" link delete dev "$probe" 2>/dev/null
  echo host
  exit 0
fi

# ARPHRD_CAN = 280: an administrator's vcan0 (or a real CAN interface of that name).
if [[ -e /sys/class/net/vcan0 && $(cat /sys/class/net/vcan0/type 2>/dev/null) == 280 ]]; then
  echo host
  exit 0
fi

echo "have-native-vcan: cannot create a vcan device here (kernel without vcan/SocketCAN," \
  "or not enough privilege) and there is no vcan0" >&2
exit 1
