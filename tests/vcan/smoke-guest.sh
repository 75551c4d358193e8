#!/bin/sh
# Guest half of tests/vcan/smoke.sh (busybox ash in the VM, sh natively). Records; smoke.sh checks.
# Environment: PRIMAP_VCAN_IFACE, CLASSIC_FRAME and FD_FRAME (cansend syntax), from smoke.sh.
set -u
ifc=${PRIMAP_VCAN_IFACE:-vcan0}
echo "smoke-guest: mode=${PRIMAP_VCAN_MODE:-?} iface=$ifc"
cat "/sys/class/net/$ifc/mtu" >"$OUT/mtu.txt" || exit 10

# candump -L: "(time) IFACE ID#DATA" (classic) or "(time) IFACE ID##FLAGSDATA" (FD); -n 2: exit
# after the two frames of this test.
candump -L -n 2 "$ifc" >"$OUT/candump.log" 2>"$OUT/candump.err" &
dump=$!
# Send only once candump's socket is bound: it then appears in the kernel's receive lists.
n=0
until grep -qE "^ +$ifc +[0-9A-Fa-f]+ +[0-9A-Fa-f]+ " /proc/net/can/rcvlist_all 2>/dev/null; do
  n=$((n + 1))
  [ "$n" -le 100 ] || { echo "smoke-guest: candump never bound to $ifc"; exit 11; }
  sleep 0.05
done
cansend "$ifc" "$CLASSIC_FRAME" || exit 12
cansend "$ifc" "$FD_FRAME" || exit 13
n=0
while kill -0 "$dump" 2>/dev/null; do
  n=$((n + 1))
  [ "$n" -le 100 ] || { echo "smoke-guest: candump did not see both frames in 5 s"; kill "$dump"; break; }
  sleep 0.05
done
wait "$dump"
echo "candump exit $?"

canfd_roundtrip >"$OUT/roundtrip.txt" 2>&1
rc=$?
echo "$rc" >"$OUT/roundtrip.rc"
echo "canfd_roundtrip exit $rc"
exit 0
