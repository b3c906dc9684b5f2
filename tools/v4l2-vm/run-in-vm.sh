#!/bin/sh
# run-in-vm.sh IMAGEDIR CMD [ARGS...]
# Runs CMD in the test VM (vm-init.sh: v4l2loopback and vivid loaded), in a
# chroot of this machine's / (read-only over virtio-9p, a tmpfs overlay on
# top: CMD may write anywhere, writes are dropped), in the current
# directory. CMD's output is printed here (the serial console is the only
# channel back) and its exit status is this script's; 125 when the VM gave
# no result (boot failure, timeout).
# Env: TIMEOUT (s, default 240), QEMU_MEM (default 1G), V4L2VM_LOG (keep the
# whole serial log there).
set -eu
IMG=${1:?usage: run-in-vm.sh IMAGEDIR CMD [ARGS...]}
shift
[ $# -ge 1 ] || { echo "usage: run-in-vm.sh IMAGEDIR CMD [ARGS...]" >&2; exit 2; }
[ -f "$IMG/initrd.img" ] && [ -f "$IMG/vmlinuz" ] ||
    { echo "run-in-vm: no VM image in $IMG: run tools/v4l2-vm/build-vm-image.sh $IMG" >&2; exit 125; }
command -v qemu-system-x86_64 > /dev/null ||
    { echo "run-in-vm: qemu-system-x86_64 is missing: run tools/v4l2-vm/setup-host.sh" >&2; exit 125; }

q() { printf "'%s'" "$(printf '%s' "$1" | sed "s/'/'\\\\''/g")"; }
T=$(mktemp -d "${TMPDIR:-/tmp}/sr-v4l2vm.XXXXXX")
trap 'rm -rf "$T"' EXIT INT TERM
mkdir "$T/stage" "$T/stage/payload"
{
    echo "export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
    printf 'cd %s || exit 125\n' "$(q "$PWD")"
    printf 'exec'
    for a in "$@"; do printf ' %s' "$(q "$a")"; done
    echo
} > "$T/stage/payload/cmd.sh"
# the kernel unpacks concatenated cpio archives one after the other
{ cat "$IMG/initrd.img"
  (cd "$T/stage" && find . | LC_ALL=C sort | cpio -o -H newc --quiet -R 0:0) | gzip -1
} > "$T/initrd.img"

LOG=$T/serial.log
start=$(date +%s.%N)
set +e
timeout -k 5 "${TIMEOUT:-240}" qemu-system-x86_64 \
    -machine pc -accel tcg -cpu max -smp 1 -m "${QEMU_MEM:-1G}" \
    -nographic -no-reboot -nodefaults -serial stdio -monitor none \
    -kernel "$IMG/vmlinuz" -initrd "$T/initrd.img" \
    -virtfs local,path=/,mount_tag=host,security_model=none,readonly=on,multidevs=remap \
    -append "console=ttyS0 panic=-1 quiet loglevel=3" \
    < /dev/null > "$LOG" 2>&1
qrc=$?
set -e
secs=$(echo "$start $(date +%s.%N)" | awk '{ printf "%.1f", $2 - $1 }')
tr -d '\r' < "$LOG" > "$LOG.txt" && mv "$LOG.txt" "$LOG"
[ -z "${V4L2VM_LOG:-}" ] || cp "$LOG" "$V4L2VM_LOG"
sed -n '/^V4L2VM-CMD-BEGIN$/,/^V4L2VM-CMD-END$/p' "$LOG" | sed '1d;$d'
rc=$(sed -n 's/^V4L2VM-RESULT: rc=\([0-9]*\) .*/\1/p' "$LOG" | tail -n1)
if [ -z "$rc" ]; then
    echo "run-in-vm: no result from the VM after ${secs}s (qemu rc=$qrc$( [ $qrc = 124 ] && echo ', timed out')); serial log tail:" >&2
    tail -n 30 "$LOG" >&2
    exit 125
fi
grep '^V4L2VM: ' "$LOG" | grep -v '^V4L2VM: /dev\|crw' >&2 || true
echo "run-in-vm: exit $rc, VM run ${secs}s" >&2
exit "$rc"
