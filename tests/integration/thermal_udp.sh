#!/usr/bin/env bash
# integration_thermal_udp: the daemon shifts the work away from a hot
# strut by re-weighting W1 online, over the bus with the simulator, the pointing unchanged.
#
# The simulator's amplifier 3 runs hot (--hot-strut 3: its coil's ambient is 70 C, above the
# re-weighting law's 60 C knee; the others at 25 C) and reports it in its thermal status frames
# (docs/can-protocol.md 4.6). Two runs of the same spiral, each with a fresh simulator:
#   fixed:    --thermal-reweighting off (the configured Wa throughout);
#   adaptive: --thermal-reweighting on (supervisor at 10 Hz, docs/rt-loop.md "Thermal re-weighting").
# Asserted:
#   - both runs: the daemon decoded thermal frames and reports strut 3 at ~70 C, the others
#     cool; no allocation in the real-time thread after warm-up (rt_allocations_after_warmup 0);
#   - fixed: no swap, weights stay 1;
#   - adaptive: swaps > 0, every publication taken and begun (none refused), strut 3's weight rose
#     to the law's value (1 + 3 (70 - 60) / 20 = 2.5), the others stayed 1; the telemetry log
#     shows the weight rising monotonically and the swap counter counting;
#   - strut 3's input RMS (daemon log, DAC words, once the weight has settled) is at least 30 %
#     lower than in the fixed run, while the others take over (their RMS rises);
#   - MDOF tracking: alpha and beta RMS of the adaptive run within 2x of the fixed run (the bound
#     integration_closed_loop_udp uses against the offline run); strut commands bumpless: in the
#     cycles that took a configuration the per-cycle steps of the words are the run's usual
#     ones (median within 2x + 5 counts; tests/unit/rt_loop/test_rt_thermal.cpp bounds the blend exactly).
# Then tools/plot_thermal_live.py draws OUT/thermal-live.png from the two logs (docs/thermal-live.png).
# usage: thermal_udp.sh --daemon BIN --sim BIN --out DIR
TEST=integration_thermal_udp
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
source "$here/lib.sh"
parse_common_args "$@"
pick_ports

rate=2000
strut=3     # 1-based, as --hot-strut takes it
hot_c=70
run_s=10
stale_us=5000  # as integration_closed_loop_udp: a scheduling hiccup of the shared host is no outage

run() {  # run NAME on|off
  local name=$1 mode=$2
  start "sim_$name" "$SIM" --bus "$BUS" --lcm-url "$LCM_URL" --rate "$rate" --hot-strut "$strut" \
    --hot-ambient-c "$hot_c" --summary-json "$OUT/sim_$name.json"
  sleep 0.3
  start "daemon_$name" "$DAEMON" --bus "$BUS" --lcm-url "$LCM_URL" --rate "$rate" --weights Wa --command spiral \
    --spiral-duration-s "$run_s" --duration "$run_s" --allow-degraded --stale-after-us "$stale_us" \
    --thermal-reweighting "$mode" --summary-json "$OUT/daemon_$name.json" --log-file "$OUT/daemon_$name.csv"
  wait_exit "daemon_$name" $((run_s + 20))
  sleep 0.3
  stop "sim_$name" TERM
  local rd="RC_daemon_$name" rs="RC_sim_$name"
  if [[ ${!rd} != 0 || ${!rs} != 0 ]]; then
    show_logs
    fail "$name run: exit codes daemon ${!rd}, simulator ${!rs} (both must exit 0)"
  fi
  cat "$OUT/daemon_$name.log"
}
run fixed off
run adaptive on

pycheck "$OUT/daemon_fixed.json" "$OUT/sim_fixed.json" "$OUT/daemon_adaptive.json" "$OUT/sim_adaptive.json" <<PY
import csv
dfix, sfix, dada, sada = j
judge_host(sfix, sada)
rate, idx, hot = $rate, $strut - 1, $hot_c
CLOSED = 1

def load(path):
    rows = list(csv.DictReader(open(path)))
    for r in rows:
        for k in ("utime_us", "cycle", "mode", "weight_swaps") + tuple(f"dac{i}" for i in range(1, 7)):
            r[k] = int(r[k])
        for k in ("alpha_rad", "beta_rad", "alpha_d_rad", "beta_d_rad") + tuple(f"w{i}" for i in range(1, 7)):
            r[k] = float(r[k])
    return rows

def rms(v):
    return math.sqrt(sum(x * x for x in v) / max(1, len(v)))

logs = {"fixed": load("$OUT/daemon_fixed.csv"), "adaptive": load("$OUT/daemon_adaptive.csv")}
for name, d in (("fixed", dfix), ("adaptive", dada)):
    th = d["thermal"]
    temps = th["strut_temperature_c"]
    figure(f"{name}: reported winding temperatures [C] {temps}, peaks {th['strut_temperature_peak_c']}, "
           f"{th['thermal_frames']} thermal frames; weights {th['weights']}, {th['swaps']} swaps")
    check(th["thermal_frames"] > 6 * $run_s, f"{name}: the daemon decoded {th['thermal_frames']} thermal status frames")
    check(temps[idx] is not None and abs(temps[idx] - hot) < 2.0, f"{name}: strut $strut reported at {temps[idx]} C (~{hot})")
    check(all(t is not None and t < 40.0 for i, t in enumerate(temps) if i != idx), f"{name}: the other struts cool")
    # Under a sanitizer the allocation probe is not installed (-1: not measured; docs/verification.md).
    if sanitizer:
        check(d["rt_allocations_after_warmup"] in (0, -1), f"{name}: rt allocations after warm-up {d['rt_allocations_after_warmup']} (not measured under {sanitizer})")
    else:
        check(d["rt_allocations_after_warmup"] == 0, f"{name}: rt allocations after warm-up {d['rt_allocations_after_warmup']} == 0")
    check(th["enabled"] == (name == "adaptive"), f"{name}: thermal.enabled {th['enabled']}")
    check(d["weight_swaps"] == th["swaps"] and d["weights"] == th["weights"], f"{name}: top-level weights/weight_swaps mirror thermal")

check(dfix["thermal"]["swaps"] == 0 and dfix["thermal"]["weights"] == [1.0] * 6, "fixed: no swap, W1 = I throughout")
check(all(r["weight_swaps"] == 0 and r["w$strut"] == 1.0 for r in logs["fixed"]), "fixed: the telemetry shows W1 = I throughout")
th = dada["thermal"]
sup = th["supervisor"]
expected_w = 1.0 + 3.0 * (hot - 60.0) / 20.0
figure(f"adaptive: {th['swaps']} swaps, {th['refusals']} refused; supervisor {sup['ticks']} ticks, {sup['publications']} "
       f"publications ({sup['taken']} taken, {sup['not_taken_waits']} waits), prepare (set_weights) max {sup['prepare_us_max']:.1f} us, "
       f"take + begin_weight_transition max {th['take_us_max']:.2f} us in the real-time thread")
check(th["swaps"] > 0, f"adaptive: swaps {th['swaps']} > 0")
check(th["refusals"] == 0 and sup["prepare_failures"] == 0, "adaptive: nothing refused, nothing failed to prepare")
check(sup["publications"] == sup["taken"] == th["swaps"], "adaptive: every publication taken and begun")
check(abs(th["weights"][idx] - expected_w) < 0.1, f"adaptive: strut $strut's weight rose to {th['weights'][idx]:.3f} (law: {expected_w:.2f})")
check(all(w == 1.0 for i, w in enumerate(th["weights"]) if i != idx), f"adaptive: the other weights stayed 1 ({th['weights']})")
ada = logs["adaptive"]
ws = [r["w$strut"] for r in ada]
check(all(b >= a for a, b in zip(ws, ws[1:])) and ws[-1] > ws[0], f"adaptive: w$strut rises monotonically in the telemetry ({ws[0]} -> {ws[-1]})")
sw = [r["weight_swaps"] for r in ada]
check(all(b >= a for a, b in zip(sw, sw[1:])) and sw[-1] == th["swaps"], "adaptive: the telemetry's swap counter counts up to the summary's")
settle = next((r["utime_us"] for r in ada if abs(r["w$strut"] - expected_w) < 1e-9), None)
check(settle is not None, "adaptive: the weight reached its settled value during the run")

# Strut inputs over the same window of each run: from the settling time of the adaptive weight
# (relative to the first closed cycle) to the end; the spiral is the same in both.
def window(rows, start_s):
    closed = [r for r in rows if r["mode"] == CLOSED]
    t0 = closed[0]["utime_us"]
    return [r for r in closed if r["utime_us"] - t0 >= start_s * 1e6]
t0a = next(r["utime_us"] for r in ada if r["mode"] == CLOSED)
start_s = max(1.0, ((settle or t0a) - t0a) * 1e-6 + 0.2)
pct = 100.0 / 32767.0
inp = {n: [rms([r[f"dac{i}"] * pct for r in window(logs[n], start_s)]) for i in range(1, 7)] for n in logs}
figure(f"strut input RMS [%] from {start_s:.1f} s after closing: fixed " + " ".join(f"{v:.2f}" for v in inp["fixed"]) +
       " | adaptive " + " ".join(f"{v:.2f}" for v in inp["adaptive"]))
cut = 1.0 - inp["adaptive"][idx] / inp["fixed"][idx]
figure(f"strut $strut input RMS cut by {100 * cut:.1f} % (goal >= 30 %)")
perf_check(cut >= 0.30, f"strut $strut input RMS {inp['adaptive'][idx]:.3f} % at least 30 % below fixed {inp['fixed'][idx]:.3f} %")
others_fix = rms([v for i, v in enumerate(inp["fixed"]) if i != idx])
others_ada = rms([v for i, v in enumerate(inp["adaptive"]) if i != idx])
perf_check(others_ada > others_fix, f"the other struts take over (RMS of their inputs {others_ada:.3f} % > {others_fix:.3f} %)")

for axis in ("alpha", "beta"):
    f, a = num(dfix[axis + "_rms_urad"]), num(dada[axis + "_rms_urad"])
    figure(f"{axis} RMS tracking error: fixed {f:.3f} urad, adaptive {a:.3f} urad (ratio {a / f:.2f})")
    perf_check(a <= 2.0 * f, f"{axis} RMS adaptive {a:.3f} urad within 2x of fixed {f:.3f} urad")
# Bumpless across the swaps (the unit test RtThermal.ASwapIsTaken... bounds the blend exactly):
# the per-cycle steps of every strut's word in the cycles that took a configuration are the
# run's usual steps (median within 2x + 5 counts), not jumps.
def steps(rows, at_swap):
    out = []
    for a, b in zip(rows, rows[1:]):
        if a["mode"] != CLOSED or b["mode"] != CLOSED or b["cycle"] != a["cycle"] + 1:
            continue
        if at_swap and b["weight_swaps"] == a["weight_swaps"]:
            continue
        out.append(max(abs(b[f"dac{i}"] - a[f"dac{i}"]) for i in range(1, 7)))
    return sorted(out)
all_steps, swap_steps = steps(ada, False), steps(ada, True)
med = lambda v: v[len(v) // 2] if v else float("nan")
figure(f"per-cycle word steps (largest strut): at the {len(swap_steps)} swap cycles median {med(swap_steps)}, max "
       f"{swap_steps[-1] if swap_steps else None}; all closed cycles median {med(all_steps)}, max {all_steps[-1]} counts")
check(len(swap_steps) > 0, "adaptive: swaps in closed-loop cycles of the log")
perf_check(med(swap_steps) <= 2 * med(all_steps) + 5,
           f"bumpless: median step at a swap {med(swap_steps)} <= 2 x the run's median {med(all_steps)} + 5 counts")
for name, s in (("fixed", sfix), ("adaptive", sada)):
    st = s["thermal"]
    figure(f"simulator {name}: peak winding [C] " + " ".join(f"{t:.2f}" for t in st["strut_temperature_peak_c"]) +
           f", thermal frames sent {st['thermal_sent']}, derated ticks {st['derated_ticks']}")
    check(st["hot_strut"] == $strut and st["overtemperature_trips"] == 0, f"simulator {name}: hot strut $strut, no overtemperature trip")
    check(s["commands_rejected"] == 0, f"simulator {name}: no command frame rejected")
PY
# The live figure (README, "Thermal protection by re-weighting") from these two logs.
plot="$here/../../tools/plot_thermal_live.py"
if /usr/bin/python3 -c "import matplotlib" 2>/dev/null; then
  /usr/bin/python3 "$plot" --hot-strut "$strut" "$OUT" "$OUT/thermal-live.png" || fail "plot_thermal_live.py failed on the logs"
  [[ -s $OUT/thermal-live.png ]] || fail "plot_thermal_live.py wrote no $OUT/thermal-live.png"
  note "figure: $OUT/thermal-live.png"
else
  note "no matplotlib for /usr/bin/python3: the live figure is not drawn"
fi
note PASS
