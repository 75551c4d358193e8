#!/usr/bin/env bash
# vcan_harness: checks tools/microvm/run-in-vm.sh itself (always in the VM: --mode vm).
#  1. files in (relative, absolute, directories, names with spaces), environment with quotes,
#     vcan0+vcan1, an extra module with its dependency, dynamically linked C++ programs (one of
#     them using liblcm over udpm on lo), a leftover background process, the guest's exit code
#     42, results back over the disk;
#  2. the guest script timeout (exit 124) with results back over the serial console;
#  3. argument and setup errors (exit 125) that need no boot.
# usage: harness.sh --roundtrip PATH --lcm PATH --out DIR
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
harness=$here/../../tools/microvm/run-in-vm.sh
fail() { echo "vcan_harness: FAIL: $*" >&2; exit 1; }
ok() { echo "vcan_harness: ok: $*"; }

roundtrip="" out="" lcm=""
while [[ $# -gt 0 ]]; do
  case $1 in
    --roundtrip) roundtrip=$2; shift 2 ;;
    --lcm) lcm=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) fail "unknown argument $1" ;;
  esac
done
[[ -x $roundtrip && -n $out ]] || fail "usage: harness.sh --roundtrip PATH --lcm PATH --out DIR"
[[ -n $lcm && -x $lcm ]] ||
  fail "no lcm_loopback program ('$lcm'): install liblcm-dev (tools/install-deps.sh) and reconfigure"
roundtrip=$(realpath "$roundtrip")
rm -rf "$out"
mkdir -p "$out/in"
in=$out/in
result() { sed -n "s/^$2=//p" "$1/vm-result"; }

# ------------------------------------------------------------------ 1
head -c 262144 /dev/urandom >"$in/data.bin"
mkdir -p "$in/d"
echo "spaced content" >"$in/d/file with space.txt"
echo "absolute destination" >"$in/abs.txt"
quoted="it's a \"test\" with \$HOME, \`backticks\` and  two spaces"
t0=$EPOCHREALTIME
rc=0
"$harness" --mode vm --script "$here/harness-guest.sh" --out "$out/run1" --timeout 60 \
  --bin "$roundtrip" --bin "$lcm" --env "ROUNDTRIP_HOST_PATH=$roundtrip" --env "QUOTED=$quoted" \
  --file "$in/data.bin:in/data.bin" --file "$in/d:in/dir" --file "$in/abs.txt:/etc/primap-harness-abs.txt" \
  --vcan vcan0,vcan1 --module can-bcm || rc=$?
t1=$EPOCHREALTIME
r1=$out/run1
[[ $rc == 42 ]] || { tail -n 20 "$r1/guest.log" >&2 || true; fail "run 1 exited $rc, the guest script exits 42"; }
[[ $(result "$r1" status) == ok && $(result "$r1" exit_code) == 42 ]] || fail "run 1 vm-result: $(cat "$r1/vm-result")"
[[ $(result "$r1" transfer) == disk ]] || fail "run 1 results did not come over the disk"
ok "exit code 42 propagated, status ok, results over the disk"
cmp "$in/data.bin" "$r1/data.copy" || fail "256 KiB random file changed on its way in and out"
[[ $(cat "$r1/dir.ls") == "file with space.txt" && $(cat "$r1/dirfile.txt") == "spaced content" ]] ||
  fail "directory --file: $(cat "$r1/dir.ls")"
[[ $(cat "$r1/abs.txt") == "absolute destination" ]] || fail "absolute --file DEST"
[[ $(cat "$r1/env.txt") == "$quoted" ]] || fail "--env value changed: '$(cat "$r1/env.txt")'"
[[ $(cat "$r1/vmenv.txt") == "1 vm /vm" ]] || fail "guest environment: $(cat "$r1/vmenv.txt")"
[[ $(cat "$r1/sub/deep/n.txt") == nested ]] || fail "nested output directory"
ok "files, directories, absolute paths and quoted environment intact"
for m in can can_raw can_dev vcan can_bcm; do
  grep -q "^$m " "$r1/modules.txt" || fail "module $m not loaded: $(cut -d' ' -f1 "$r1/modules.txt" | tr '\n' ' ')"
done
grep -qE '^224\.0\.0\.0/4 dev lo' "$r1/route.txt" || fail "no multicast route on lo: $(cat "$r1/route.txt")"
(($(cat "$r1/lo.flags") & 1)) || fail "lo is not up (flags $(cat "$r1/lo.flags"))"
[[ $(cat "$r1/vcans.txt") == $'vcan0 72 280\nvcan1 72 280' ]] || fail "vcan interfaces: $(cat "$r1/vcans.txt")"
ok "modules (with can-bcm's dependency), lo, multicast route, vcan0 and vcan1 (MTU 72, ARPHRD_CAN)"
# The test names, as the source defines them.
want=$(grep -oE '^TEST_F\(VcanTest, [A-Za-z]+\)' "$here/canfd_roundtrip.cpp" | sed -E 's/.*, ([A-Za-z]+)\)/  \1/')
got=$(grep -E '^  [A-Za-z]+$' "$r1/list.txt" || true)
[[ -n $want && $got == "$want" ]] || fail "canfd_roundtrip --gtest_list_tests in the guest: $(cat "$r1/list.txt")"
grep -q '^path-run 0$' "$r1/list.txt" || fail "canfd_roundtrip via PATH failed"
[[ $(grep -E '^  [A-Za-z]+$' "$r1/list-abs.txt") == "$want" ]] || fail "canfd_roundtrip by host path failed"
grep -q '^guest done$' "$r1/guest.log" || fail "guest.log lacks the script's output"
if ! grep -q '^\[  PASSED  \] 1 test' "$r1/lcm.txt" || ! grep -q '^lcm_loopback: PASS messages=200 ' "$r1/lcm.txt"; then
  cat "$r1/lcm.txt" >&2
  fail "LCM udpm (ttl=0 on lo) did not carry 200 messages intact in the guest"
fi
grep '^lcm_loopback: PASS' "$r1/lcm.txt"
ok "dynamically linked C++ program runs by PATH and by host path; leftover process did not block"
run1_s=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }')

# ------------------------------------------------------------------ 2
head -c 20000 /dev/urandom >"$in/small.bin"
cat >"$in/sleeper.sh" <<'GUEST'
cp small.bin "$OUT/small.copy"
echo before-sleep
sleep 120
echo after-sleep
GUEST
t0=$EPOCHREALTIME
rc=0
"$harness" --mode vm --script "$in/sleeper.sh" --out "$out/run2" --timeout 3 --serial-out \
  --file "$in/small.bin:small.bin" || rc=$?
t1=$EPOCHREALTIME
r2=$out/run2
[[ $rc == 124 ]] || fail "run 2 exited $rc, expected 124 (guest script timeout)"
[[ $(result "$r2" status) == script-timeout ]] || fail "run 2 vm-result: $(cat "$r2/vm-result")"
[[ $(result "$r2" transfer) == console ]] || fail "run 2 results did not come over the console"
cmp "$in/small.bin" "$r2/small.copy" || fail "20 kB random file changed over the serial console"
grep -q '^before-sleep$' "$r2/guest.log" || fail "guest.log lost the output before the timeout"
! grep -q after-sleep "$r2/guest.log" || fail "the script was not stopped at its timeout"
ok "timeout: exit 124, script stopped, output kept, results over the serial console"
run2_s=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }')

# ------------------------------------------------------------------ 3
expect_125() { # description, then run-in-vm.sh arguments; checks the message names the problem
  local what=$1 pattern=$2
  shift 2
  local rc=0 msg
  msg=$("$harness" "$@" 2>&1) || rc=$?
  [[ $rc == 125 ]] || fail "$what: exit $rc, expected 125 ($msg)"
  grep -qE -- "$pattern" <<<"$msg" || fail "$what: message '$msg' does not match '$pattern'"
}
expect_125 "no --script" -- '--script GUEST_SCRIPT is required' --out "$out/e1"
expect_125 "bad --timeout" -- "--timeout '0'" --script "$in/sleeper.sh" --out "$out/e2" --timeout 0
expect_125 "bad --vcan" -- "--vcan: 'bad name'" --script "$in/sleeper.sh" --out "$out/e3" --vcan "bad name"
expect_125 "unknown kernel" -- 'vmlinuz-0.0.0-none does not exist' --mode vm --script "$in/sleeper.sh" \
  --out "$out/e4" --kernel-version 0.0.0-none
expect_125 "unknown module" -- "module 'no_such_module_xyz' not found" --mode vm \
  --script "$in/sleeper.sh" --out "$out/e5" --module no_such_module_xyz
mkdir -p "$out/foreign"
echo keep >"$out/foreign/precious.txt"
expect_125 "foreign --out" -- 'not empty and holds no vm-result' --script "$in/sleeper.sh" --out "$out/foreign"
[[ $(cat "$out/foreign/precious.txt") == keep ]] || fail "a foreign --out directory was modified"
ok "argument and setup errors exit 125 with a message naming the problem"

echo "vcan_harness: PASS run1_s=$run1_s (boot_wall_s=$(result "$r1" boot_wall_s)) run2_s=$run2_s"
