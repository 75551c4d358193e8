#!/usr/bin/env bash
# integration_cpu_theft_udp: the loop while a SCHED_FIFO 99 process steals CPU in periodic
# bursts (docs/rt-loop.md, "Regimes": the live table of late cycles). The daemon keeps its
# default compensators or, if the mean extra delay passes 0.3 periods, takes the timing
# fallback's middle step (the delay-tolerant design), not the 2.5 Hz one.
#
# One 16 s Wb spiral at 2 kHz on the UDP bus, the simulator pinned to CPU 0, the daemon's
# real-time thread to CPU 1 (--cpu 1). From 0.5 s to the end a thief spins --burst-ms every
# --period-ms (default 8 ms / 60 ms) on CPU 1 (--cpus 1) or, one thief per CPU in the same
# phase, on both (--cpus both).
#
# Asserted (functional, also in sanitizer builds): both programs exit 0 and the last command
# applied is the safe one; no divergence (the simulator's peak tracking error at most 600 urad,
# struts inside the stroke, no sample out of range).
# Performance (perf_check: printed, not asserted, on a starved host or in sanitizer builds): the
# daemon never fell to the low-rate compensators (timing_fallbacks = 0: bursts like these are
# what the ladder's middle step is for; a timing figure, as the mean delay is); whole-run RMS (the daemon's alpha_rms_urad / beta_rms_urad) at most 10 urad per axis, the
# issue's bound (virtual time: 2.1-2.9 urad, tests/unit/rt_loop/test_rt_closed_loop.cpp); saturated cycles
# at most 0.5 %.
# usage: cpu_theft_udp.sh --daemon BIN --sim BIN --out DIR [--burst-ms B] [--period-ms P]
#                         [--cpus 1|both]
TEST=integration_cpu_theft_udp
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
source "$here/lib.sh"
burst_ms=8 period_ms=60 cpus=1
args=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --burst-ms) burst_ms=$2; shift 2 ;;
    --period-ms) period_ms=$2; shift 2 ;;
    --cpus) cpus=$2; shift 2 ;;
    *) args+=("$1"); shift ;;
  esac
done
parse_common_args "${args[@]}"
[[ $burst_ms =~ ^[0-9]+$ && $period_ms =~ ^[0-9]+$ ]] && ((burst_ms >= 1 && burst_ms < period_ms)) ||
  fail "--burst-ms / --period-ms: need integers 1 <= burst < period, got '$burst_ms' / '$period_ms'"
[[ $cpus == 1 || $cpus == both ]] || fail "--cpus: '1' or 'both', got '$cpus'"
(($(nproc) >= 2)) || fail "needs 2 CPUs, has $(nproc)"
pick_ports
note "theft: $burst_ms ms every $period_ms ms on CPU(s) $cpus; host load average $(cut -d' ' -f1-3 /proc/loadavg)"

rate=2000
run_s=16
start sim "$SIM" --bus "$BUS" --lcm-url "$LCM_URL" --rate "$rate" --cpu 0 --summary-json "$OUT/sim.json"
sleep 0.3
start daemon "$DAEMON" --bus "$BUS" --lcm-url "$LCM_URL" --rate "$rate" --weights Wb \
  --command spiral --spiral-duration-s "$run_s" --duration "$run_s" --allow-degraded --cpu 1 \
  --summary-json "$OUT/daemon.json"
thief_cpus=1
[[ $cpus == both ]] && thief_cpus="0 1"
python3 - "$burst_ms" "$period_ms" "$((run_s - 1))" "$OUT/theft.json" $thief_cpus >"$OUT/theft.log" 2>&1 <<'PY' ||
import json, os, sys, time
burst, period, span, out = float(sys.argv[1]) * 1e-3, float(sys.argv[2]) * 1e-3, float(sys.argv[3]), sys.argv[4]
cpus = [int(c) for c in sys.argv[5:]]
time.sleep(0.5)
t0 = time.monotonic() + 0.05  # one phase for every thief
kids = []
for cpu in cpus:
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(r)
        os.sched_setaffinity(0, {cpu})
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
        stolen, bursts, k = 0.0, 0, 0
        while True:
            start = t0 + k * period
            if start + burst > t0 + span:
                break
            while time.monotonic() < start:
                time.sleep(max(0.0, start - time.monotonic() - 2e-4))
            while time.monotonic() < start + burst:
                pass
            stolen += time.monotonic() - start
            bursts += 1
            k += 1
        os.write(w, json.dumps({"cpu": cpu, "bursts": bursts, "stolen_s": stolen}).encode())
        os._exit(0)
    os.close(w)
    kids.append((pid, r))
res = []
for pid, r in kids:
    data = b""
    while chunk := os.read(r, 4096):
        data += chunk
    os.waitpid(pid, 0)
    res.append(json.loads(data))
json.dump({"thieves": res, "burst_ms": burst * 1e3, "period_ms": period * 1e3}, open(out, "w"))
PY
  { cat "$OUT/theft.log" >&2; fail "the CPU thief failed"; }
wait_exit daemon $((run_s + 20))
sleep 0.3
stop sim TERM
if [[ $RC_daemon != 0 || $RC_sim != 0 ]]; then
  show_logs
  fail "daemon exited $RC_daemon, simulator $RC_sim (both must exit 0)"
fi
note "host load average after $(cut -d' ' -f1-3 /proc/loadavg)"

pycheck "$OUT/daemon.json" "$OUT/sim.json" "$OUT/theft.json" <<PY
daemon, sim, theft = j
# A thief on CPU 0 takes the simulator's ticks itself: those are allowed.
own = sum(t["stolen_s"] * 2000 for t in theft["thieves"] if t["cpu"] == 0)
judge_host(sim, allowed_ticks=round(own), limit=0.04, invalid_above=0.05)
for t in theft["thieves"]:
    figure(f"CPU {t['cpu']}: {t['bursts']} bursts of {theft['burst_ms']:.0f} ms every {theft['period_ms']:.0f} ms, {t['stolen_s']:.2f} s stolen")
wl = daemon["wake_latency_us"]
figure(f"daemon: {daemon['overruns']} overruns in {daemon['cycles']} cycles, wake-up p50 {wl['p50']:.0f} us, p99 {wl['p99']:.0f} us, max {wl['max']:.0f} us; "
       f"intermediate {daemon['timing_intermediate_entries']} ({daemon['timing_intermediate_cycles']} cycles), low-rate {daemon['timing_fallbacks']} "
       f"({daemon['timing_fallback_cycles']} cycles); {daemon['engagements']} engagements, {daemon['hold_frames']} hold frames; watchdog trips {sim['watchdog_trips']}")
peak = max(num(sim["tracking"]["alpha_peak_urad"]), num(sim["tracking"]["beta_peak_urad"]))
check(peak <= 600.0, f"peak tracking error {peak:.0f} urad <= 600 urad (no divergence)")
check(sim["within_stroke"], f"peak strut displacement {sim['max_strut_displacement_m'] * 1e6:.1f} um inside the stroke")
out_of_range = daemon["lcm"]["psd_rejected"]["out_of_range"]
check(out_of_range == 0, f"no PSD sample out of the sensor's range ({out_of_range})")
check(sim["last_command"]["received"] and not sim["last_command"]["enable"] and sim["last_dac"] == [0] * 6,
      "last command applied is the safe one")
perf_check(daemon["timing_fallbacks"] == 0, f"never on the low-rate compensators ({daemon['timing_fallbacks']} swaps)")
closed = daemon["closed_loop_cycles"]
perf_check(daemon["saturated_cycles"] <= 0.005 * closed, f"saturated cycles {daemon['saturated_cycles']} <= 0.5% of {closed}")
for axis in ("alpha", "beta"):
    rms = num(daemon[axis + "_rms_urad"])
    perf_check(rms <= 10.0, f"{axis}: whole-run RMS {rms:.2f} urad <= 10 urad")
PY
note PASS
