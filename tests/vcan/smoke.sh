#!/usr/bin/env bash
# vcan_smoke: a classic and a 64-byte CAN FD frame through cansend/candump, then 1000 FD frames
# between two raw sockets (canfd_roundtrip), on a real vcan0 in the microVM, or natively where
# tools/microvm/have-native-vcan.sh succeeds.
# usage: smoke.sh --roundtrip PATH --out DIR [extra run-in-vm.sh options]
# The frames are defined here and checked here, against what candump recorded in the guest.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
harness=$here/../../tools/microvm/run-in-vm.sh
fail() { echo "vcan_smoke: FAIL: $*" >&2; exit 1; }

roundtrip="" out="" extra=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --roundtrip) roundtrip=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) extra+=("$1"); shift ;;
  esac
done
[[ -x $roundtrip ]] || fail "--roundtrip '$roundtrip' is not an executable (build target canfd_roundtrip)"
[[ -n $out ]] || fail "--out DIR is required"

# Independent reference: the exact frames, in cansend syntax and as candump -L will print them.
classic_id=123 classic_data=DEADBEEF0BADF00D
fd_id=1F334455 fd_data=""
for ((k = 0; k < 64; k++)); do fd_data+=$(printf '%02X' $(((k * 37 + 11) % 256))); done
classic_frame="$classic_id#$classic_data"
fd_frame="$fd_id##1$fd_data" # flags nibble 1: bit-rate switch

t0=$EPOCHREALTIME
rc=0
"$harness" --bin "$roundtrip" --script "$here/smoke-guest.sh" --out "$out" --timeout 90 \
  --env "CLASSIC_FRAME=$classic_frame" --env "FD_FRAME=$fd_frame" "${extra[@]}" || rc=$?
t1=$EPOCHREALTIME
if [[ $rc -ne 0 ]]; then
  [[ -f $out/guest.log ]] && { echo "--- guest.log" >&2; tail -n 30 "$out/guest.log" >&2; }
  fail "run-in-vm.sh exited $rc (see above; 124 timeout, 125 setup, 126 VM, 127 guest setup)"
fi

mtu=$(cat "$out/mtu.txt")
[[ $mtu == 72 ]] || fail "vcan0 MTU is $mtu, CAN FD needs 72"

# candump -L lines without their timestamp; the kernel may add CANFD_FDF (4) to the flags nibble.
mapfile -t frames < <(sed -E 's/^\([0-9.]+\) //' "$out/candump.log")
[[ ${#frames[@]} -eq 2 ]] || fail "candump recorded ${#frames[@]} frames, expected 2: ${frames[*]}"
[[ ${frames[0]} == "vcan0 $classic_frame" ]] ||
  fail "classic frame arrived as '${frames[0]}', sent '$classic_frame'"
[[ ${frames[1]} =~ ^vcan0\ $fd_id##([0-9A-F])([0-9A-F]+)$ ]] ||
  fail "FD frame arrived as '${frames[1]}', sent '$fd_frame'"
flags=$((16#${BASH_REMATCH[1]})) data=${BASH_REMATCH[2]}
(((flags & ~4) == 1)) || fail "FD frame flags ${BASH_REMATCH[1]}: expected BRS (1), FDF (4) allowed"
[[ $data == "$fd_data" ]] || fail "FD frame payload changed: got $data, sent $fd_data"
echo "vcan_smoke: candump saw the classic frame and the 64-byte FD frame intact"

rt_rc=$(cat "$out/roundtrip.rc")
if [[ $rt_rc != 0 ]] || ! grep -q '^\[  PASSED  \] 5 tests' "$out/roundtrip.txt"; then
  cat "$out/roundtrip.txt" >&2
  fail "canfd_roundtrip exited $rt_rc in the guest"
fi
result=$(grep '^canfd_roundtrip: PASS frames=1000 ' "$out/roundtrip.txt") ||
  fail "canfd_roundtrip printed no PASS line for 1000 frames"
echo "$result"

mode=$(sed -n 's/^mode=//p' "$out/vm-result")
boot=$(sed -n 's/^boot_wall_s=//p' "$out/vm-result")
test_s=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }')
echo "vcan_smoke: PASS mode=$mode boot_wall_s=${boot:-n/a} total_test_s=$test_s"
