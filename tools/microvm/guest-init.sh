#!/bin/sh
# /init (PID 1) of the primap microVM, run by busybox ash. run-in-vm.sh copies this file into
# the initramfs and writes its settings to /etc/primap-vm/conf.
#
# Protocol on the serial console (every line starts with "PRIMAP-VM:<nonce>:", the nonce is
# fresh per run so that nothing else on the console can be mistaken for a marker):
#   BOOTED uptime=S              init started (guest uptime in seconds)
#   MODULE-FAIL name=N msg=...   insmod of module N failed
#   SETUP-FAIL msg=...           lo / multicast route / vcan setup failed
#   NOTE msg=...                 something the host should log (e.g. results disk unusable)
#   OUT-DISK bytes=N sha256=H    a gzip'ed tar of /out was written raw at offset 0 of /dev/vda
#   OUT-BEGIN                    or: that tar.gz follows in base64, one chunk per line
#   OUT-END bytes=N sha256=H     end of the base64 block (size and hash of the .tar.gz)
#   EXIT rc=N status=WORD script_s=S uptime=S
# status is one of: ok (the guest script ran; rc is its exit code), script-timeout,
# module-failure, setup-failure. Afterwards init powers the VM off (poweroff -f).
#
# PID 1 must never exit (that panics the kernel), so nothing here uses `set -e`.

PATH=/usr/local/bin:/usr/local/sbin:/usr/bin:/usr/sbin:/bin:/sbin
export PATH
# Applet links (the host copied only /bin/busybox and /bin/sh); existing programs are kept.
/bin/busybox --install -s

mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev 2>/dev/null
# Give init a console even if the kernel could not open one before /dev existed.
[ -c /dev/console ] && exec </dev/console >/dev/console 2>&1
mkdir -p /dev/pts /dev/shm /tmp /run /out /vm
mount -t devpts devpts /dev/pts
mount -t tmpfs -o mode=1777 tmpfs /dev/shm
chmod 1777 /tmp
# Only emergencies reach the console: kernel lines must not interleave with the markers.
echo "1 4 1 7" >/proc/sys/kernel/printk

. /etc/primap-vm/conf
M="PRIMAP-VM:${PRIMAP_VM_NONCE}"

uptime_s() { cut -d' ' -f1 /proc/uptime; }

echo "${M}:BOOTED uptime=$(uptime_s)"
hostname primap-vm

# Stop every process but init: TERM, up to 2 s of grace, then KILL. Kernel threads and zombies
# have no resolvable exe; the test is a shell builtin, since a fork per process costs ~5 ms here.
user_processes_left() {
  for p in /proc/[0-9]*; do
    [ "$p" = /proc/1 ] && continue
    [ -e "$p/exe" ] && return 0
  done
  return 1
}
stop_all_processes() {
  kill -TERM -1 2>/dev/null
  n=0
  while user_processes_left && [ "$n" -lt 20 ]; do
    sleep 0.1
    n=$((n + 1))
  done
  kill -KILL -1 2>/dev/null
  n=0
  while user_processes_left && [ "$n" -lt 20 ]; do
    sleep 0.1
    n=$((n + 1))
  done
  wait 2>/dev/null
}

# Print /out between markers, then the exit line, then power off. Never returns.
finish() {
  rc=$1
  status=$2
  script_s=$3
  stop_all_processes
  if (cd /out && tar -cf - .) | gzip -1 >/tmp/.primap-out.tar.gz; then
    bytes=$(wc -c </tmp/.primap-out.tar.gz)
    sha=$(sha256sum /tmp/.primap-out.tar.gz | cut -d' ' -f1)
    echo ""
    sent=0
    # Fast path: raw bytes onto the results disk (virtio-blk); the console is ~100 kB/s.
    if [ "${PRIMAP_VM_OUT_DISK}" = 1 ]; then
      n=0
      while [ ! -b /dev/vda ] && [ "$n" -lt 30 ]; do sleep 0.1; n=$((n + 1)); done
      if [ ! -b /dev/vda ]; then
        echo "${M}:NOTE msg=no /dev/vda, sending results over the console"
      elif [ "$bytes" -gt $((PRIMAP_VM_OUT_MIB * 1048576)) ]; then
        echo "${M}:NOTE msg=results (${bytes} bytes) exceed the ${PRIMAP_VM_OUT_MIB} MiB disk, sending them over the console"
      elif dd if=/tmp/.primap-out.tar.gz of=/dev/vda bs=1M conv=fsync 2>/tmp/.primap-dd.err; then
        echo "${M}:OUT-DISK bytes=${bytes} sha256=${sha}"
        sent=1
      else
        echo "${M}:NOTE msg=writing /dev/vda failed: $(tr '\n' ' ' </tmp/.primap-dd.err)"
      fi
    fi
    if [ "$sent" = 0 ]; then
      echo "${M}:OUT-BEGIN"
      base64 /tmp/.primap-out.tar.gz
      echo "${M}:OUT-END bytes=${bytes} sha256=${sha}"
    fi
  else
    echo "${M}:OUT-FAIL msg=tar of /out failed"
  fi
  echo "${M}:EXIT rc=${rc} status=${status} script_s=${script_s} uptime=$(uptime_s)"
  sync
  poweroff -f
  while :; do sleep 1; done
}

# Modules, in dependency order, already decompressed by the host. The results disk's drivers
# are optional: without them the results travel over the console.
for m in ${PRIMAP_VM_OUT_DISK_MODULES}; do
  if ! msg=$(insmod "/lib/modules/primap/${m}.ko" 2>&1); then
    echo "${M}:NOTE msg=insmod ${m} failed ($(echo "$msg" | tr '\n' ' ')), results go over the console"
    PRIMAP_VM_OUT_DISK=0
    break
  fi
done
for m in ${PRIMAP_VM_MODULES}; do
  if ! msg=$(insmod "/lib/modules/primap/${m}.ko" 2>&1); then
    msg=$(echo "$msg" | tr '\n' ' ')
    echo "${M}:MODULE-FAIL name=${m} msg=${msg}"
    echo "insmod ${m}: ${msg}" >/out/vm-setup-error.txt
    finish 127 module-failure 0
  fi
done

setup_fail() {
  echo "${M}:SETUP-FAIL msg=$*"
  echo "$*" >/out/vm-setup-error.txt
  finish 127 setup-failure 0
}

ip link set lo up || setup_fail "ip link set lo up failed"
# LCM's udpm multicast (ttl=0) stays on lo through this route.
ip route add 224.0.0.0/4 dev lo || setup_fail "ip route add 224.0.0.0/4 dev lo failed"
for ifc in ${PRIMAP_VM_VCANS}; do
  ip link add dev "$ifc" type vcan || setup_fail "ip link add dev $ifc type vcan failed"
  ip link set up "$ifc" || setup_fail "ip link set up $ifc failed"
  mtu=$(cat "/sys/class/net/$ifc/mtu")
  [ "$mtu" = 72 ] || setup_fail "$ifc has MTU $mtu, CAN FD needs 72"
done

export OUT=/out PRIMAP_VM=1 PRIMAP_VCAN_MODE=vm HOME=/root TMPDIR=/tmp
mkdir -p "$HOME"
[ -f /etc/primap-vm/env ] && . /etc/primap-vm/env
cd /vm || setup_fail "no /vm"

: >/out/guest.log
# Live copy of the script's output on the console (for a VM that hangs); /out/guest.log is the
# complete record.
if [ "${PRIMAP_VM_ECHO}" = 1 ]; then
  tail -n +1 -f /out/guest.log 2>/dev/null | sed 's/^/[guest] /' &
fi

t0=$(uptime_s)
sh /etc/primap-vm/script.sh </dev/null >>/out/guest.log 2>&1 &
spid=$!
(
  sleep "${PRIMAP_VM_TIMEOUT}"
  : >/tmp/.primap-timed-out
  kill -TERM "$spid" 2>/dev/null
  sleep 2
  kill -KILL "$spid" 2>/dev/null
) &
wpid=$!
wait "$spid"
rc=$?
kill "$wpid" 2>/dev/null
t1=$(uptime_s)
script_s=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }')
if [ -e /tmp/.primap-timed-out ]; then
  finish 124 script-timeout "$script_s"
fi
finish "$rc" ok "$script_s"
