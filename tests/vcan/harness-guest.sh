#!/bin/sh
# Guest half of tests/vcan/harness.sh, first VM: records what the guest sees; harness.sh checks.
set -u
cp in/data.bin "$OUT/data.copy"
ls in/dir >"$OUT/dir.ls"
cat "in/dir/file with space.txt" >"$OUT/dirfile.txt"
cat /etc/primap-harness-abs.txt >"$OUT/abs.txt"
printf '%s' "$QUOTED" >"$OUT/env.txt"
echo "$PRIMAP_VM $PRIMAP_VCAN_MODE $(pwd)" >"$OUT/vmenv.txt"
cat /proc/modules >"$OUT/modules.txt"
ip route show >"$OUT/route.txt"
cat /sys/class/net/lo/flags >"$OUT/lo.flags"
for i in vcan0 vcan1; do echo "$i $(cat /sys/class/net/$i/mtu) $(cat /sys/class/net/$i/type)"; done >"$OUT/vcans.txt"
# A dynamically linked C++ program, by PATH and by its host path (its libraries were copied).
canfd_roundtrip --gtest_list_tests >"$OUT/list.txt" 2>&1
echo "path-run $?" >>"$OUT/list.txt"
"$ROUNDTRIP_HOST_PATH" --gtest_list_tests >"$OUT/list-abs.txt" 2>&1
lcm_loopback >"$OUT/lcm.txt" 2>&1
mkdir -p "$OUT/sub/deep"
echo nested >"$OUT/sub/deep/n.txt"
sleep 300 &  # left running on purpose: init must stop it and still report
echo "guest done"
exit 42
