#!/bin/sh
# Guest half of tests/vcan/closed_loop.sh (busybox ash in the microVM, sh natively): the daemon,
# the simulated rig and a listening node on socketcan:vcan0, LCM udpm on lo. Records; the host
# checks. Environment from closed_loop.sh: RATE [Hz], SPIRAL_S [s], DURATION_S [s], WATCHDOG_MS,
# WEIGHTS, DAEMON_EXTRA and SIM_EXTRA (extra flags, may be empty).
set -u
ifc=${PRIMAP_VCAN_IFACE:-vcan0}
bus="socketcan:$ifc"
echo "closed_loop-guest: mode=${PRIMAP_VCAN_MODE:-?} bus=$bus rate=$RATE spiral=$SPIRAL_S s duration=$DURATION_S s"

primap-bus-dump --bus "$bus" --quiet --summary-json "$OUT/dump.json" >"$OUT/dump.log" 2>&1 &
dump=$!
n=0
until grep -q "listening on" "$OUT/dump.log" 2>/dev/null; do
  n=$((n + 1))
  [ "$n" -le 200 ] || { echo "closed_loop-guest: primap-bus-dump did not start"; cat "$OUT/dump.log"; exit 11; }
  sleep 0.05
done
primap-hexapod-sim --bus "$bus" --rate "$RATE" --watchdog-ms "$WATCHDOG_MS" ${SIM_EXTRA:-} \
  --summary-json "$OUT/sim.json" >"$OUT/sim.log" 2>&1 &
sim=$!
sleep 1
# shellcheck disable=SC2086  # DAEMON_EXTRA and SIM_EXTRA are lists of flags
primap-rt-loop --bus "$bus" --rate "$RATE" --weights "$WEIGHTS" --command spiral \
  --spiral-duration-s "$SPIRAL_S" --duration "$DURATION_S" --allow-degraded $DAEMON_EXTRA \
  --summary-json "$OUT/daemon.json" >"$OUT/daemon.log" 2>&1
echo $? >"$OUT/daemon.rc"
sleep 1
kill -TERM "$sim"
wait "$sim"
echo $? >"$OUT/sim.rc"
kill -TERM "$dump"
wait "$dump"
echo $? >"$OUT/dump.rc"
echo "closed_loop-guest: daemon $(cat "$OUT/daemon.rc"), sim $(cat "$OUT/sim.rc"), dump $(cat "$OUT/dump.rc")"
exit 0
