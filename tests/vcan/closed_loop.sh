#!/usr/bin/env bash
# vcan_closed_loop: primap-rt-loop and primap-hexapod-sim close the pointing loop over a real
# SocketCAN bus, `--bus socketcan:vcan0` (CAN FD frames through the kernel's vcan driver), with
# LCM udpm on lo: natively where tools/microvm/have-native-vcan.sh succeeds, else in the qemu
# microVM (tools/microvm/run-in-vm.sh). Under emulation the guest CPU is 5-10x slower with
# multi-millisecond latency spikes, so the loop runs at a lower rate (default 500 Hz in the VM,
# 2000 Hz natively; measured: the guest sustains about 400 ticks/s of the simulator alone, and the
# default loop design is unstable below about 400 Hz, 13 deg phase margin at 500 Hz), the daemon
# accepts PSD samples up to 20 ms old instead of 2 ms (one period is 2 ms), publishes telemetry
# every 50th cycle, the simulator does not listen to it, the amplifier watchdog allows 100 ms, and
# the bounds are loose, but the test asserts that
#   - frames flowed both ways: a third node on vcan0 (primap-bus-dump) saw the daemon's commands
#     and the amplifiers' status frames, the amplifiers latched the commands, the daemon received
#     the statuses;
#   - the loop tracked the command: RMS error below 10% of the spiral amplitude (not tracking at
#     all gives about 58%: the spiral's own RMS radius a / sqrt(3));
#   - the daemon's shutdown left the zero-current command in force.
# usage: closed_loop.sh --daemon BIN --sim BIN --dump BIN --out DIR [run-in-vm.sh options]
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
harness=$here/../../tools/microvm/run-in-vm.sh
TEST=vcan_closed_loop
fail() { echo "$TEST: FAIL: $*" >&2; exit 1; }

daemon="" sim="" dump="" out="" extra=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --daemon) daemon=$2; shift 2 ;;
    --sim) sim=$2; shift 2 ;;
    --dump) dump=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) extra+=("$1"); shift ;;
  esac
done
[[ -n $daemon && -x $daemon ]] || fail "--daemon '$daemon' is not an executable (build primap-rt-loop)"
[[ -n $sim && -x $sim ]] || fail "--sim '$sim' is not an executable (build primap_hexapod_sim)"
[[ -n $dump && -x $dump ]] || fail "--dump '$dump' is not an executable (build primap_bus_dump)"
[[ -n $out ]] || fail "--out DIR is required"

mode=${PRIMAP_VCAN_MODE:-auto}
native=0
if [[ $mode == native ]] || { [[ $mode == auto ]] && bash "$here/../../tools/microvm/have-native-vcan.sh" >/dev/null 2>&1; }; then
  native=1
fi
if ((native)); then
  rate=${PRIMAP_VCAN_RATE:-2000} spiral_s=8 duration_s=8 watchdog_ms=5
  daemon_extra=${PRIMAP_VCAN_DAEMON_EXTRA:-}
  sim_extra="--priority 60"
else
  # TCG: lower rate, age limit and watchdog that tolerate the emulator's latency spikes.
  rate=${PRIMAP_VCAN_RATE:-500} spiral_s=8 duration_s=8 watchdog_ms=100
  daemon_extra=${PRIMAP_VCAN_DAEMON_EXTRA:---stale-after-us 20000 --status-every 50}
  sim_extra="--status-channel none --priority 60"
fi
amplitude_urad=500
echo "$TEST: $([[ $native == 1 ]] && echo native || echo microVM) run at $rate Hz, spiral $spiral_s s"

rc=0
"$harness" --script "$here/closed_loop-guest.sh" --out "$out" --timeout $((duration_s + 40)) \
  --bin "$daemon" --bin "$sim" --bin "$dump" \
  --env "RATE=$rate" --env "SPIRAL_S=$spiral_s" --env "DURATION_S=$duration_s" \
  --env "WATCHDOG_MS=$watchdog_ms" --env "WEIGHTS=Wa" --env "DAEMON_EXTRA=$daemon_extra" --env "SIM_EXTRA=$sim_extra" \
  "${extra[@]}" || rc=$?
if [[ $rc -ne 0 ]]; then
  for f in guest.log daemon.log sim.log dump.log; do
    [[ -f $out/$f ]] && { echo "--- $f" >&2; tail -n 30 "$out/$f" >&2; }
  done
  fail "run-in-vm.sh exited $rc (124 timeout, 125 setup, 126 VM, 127 guest setup)"
fi
cat "$out/guest.log"
for p in daemon sim dump; do
  [[ -f $out/$p.rc && $(cat "$out/$p.rc") == 0 ]] || {
    tail -n 30 "$out/$p.log" >&2 || true
    fail "$p exited $(cat "$out/$p.rc" 2>/dev/null || echo '?') in the guest (must be 0)"
  }
done
cat "$out/daemon.log" "$out/sim.log"

python3 - "$out/daemon.json" "$out/sim.json" "$out/dump.json" "$rate" "$duration_s" "$amplitude_urad" "$(sed -n 's/^mode=//p' "$out/vm-result")" <<'PY'
import json, math, sys
daemon, sim, dump = (json.load(open(p)) for p in sys.argv[1:4])
rate, duration, amplitude = float(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6])
mode = sys.argv[7]
failed = []
def check(cond, msg):
    print(f"vcan_closed_loop: {'ok' if cond else 'FAIL'}: {msg}", file=sys.stdout if cond else sys.stderr)
    if not cond:
        failed.append(msg)
cycles = daemon["cycles"]
check(cycles >= 0.5 * rate * duration, f"daemon ran {cycles} cycles at {rate:.0f} Hz ({mode})")
check(dump["enabled_commands"] >= 0.5 * cycles, f"a third node on vcan0 saw {dump['enabled_commands']} closed-loop commands")
check(dump["statuses"] > 0.25 * cycles, f"... and {dump['statuses']} amplifier status frames (amplifiers -> daemon direction)")
check(sim["commands_applied"] >= 0.5 * cycles, f"the amplifiers latched {sim['commands_applied']} commands (daemon -> amplifiers)")
check(sim["status_sent"] > 0 and sim["frames_received"] > 0, f"amplifiers sent {sim['status_sent']} statuses")
check(sim["commands_rejected"] == 0 and dump["commands_invalid"] == 0, "no malformed command frames on the bus")
for axis in ("alpha", "beta"):
    e = daemon[axis + "_rms_urad"]
    ok = isinstance(e, (int, float)) and math.isfinite(e) and e < 0.1 * amplitude
    check(ok, f"{axis} tracked: RMS error {e} urad < 10% of the {amplitude:.0f} urad amplitude (untracked: ~{amplitude / math.sqrt(3):.0f})")
tr = sim["tracking"]
print(f"vcan_closed_loop: figure: true-pointing RMS (simulator) alpha {tr['alpha_rms_urad']} beta {tr['beta_rms_urad']} urad over {tr['samples']} matched samples; "
      f"sequence gaps {sim['sequence_gaps']} (missed {sim['sequences_missed']}), watchdog trips {sim['watchdog_trips']}")
wl = daemon["wake_latency_us"]
print(f"vcan_closed_loop: figure: daemon wake-up latency avg {wl['avg']} p99 {wl['p99']} max {wl['max']} us, overruns {daemon['overruns']}")
check(not dump["last_command"]["enable"] and dump["last_command"]["dac"] == [0] * 6, "the last command on vcan0 is the zero-current one")
sys.exit(1 if failed else 0)
PY
echo "$TEST: PASS"
