#!/bin/sh
# setup-host.sh: installs (as root, once per machine) what build-vm-image.sh
# and run-in-vm.sh need, all from Debian bookworm's own archive. Idempotent.
# The kernel image itself is not installed: build-vm-image.sh downloads its
# .deb and unpacks it, so the host's /boot is never touched.
set -eu
export DEBIAN_FRONTEND=noninteractive
KVER=$(apt-cache depends linux-image-amd64 2>/dev/null |
    sed -n 's/^ *Depends: linux-image-\([0-9].*-amd64\)$/\1/p' | head -n1)
if [ -z "$KVER" ]; then
    apt-get update -q
    KVER=$(apt-cache depends linux-image-amd64 |
        sed -n 's/^ *Depends: linux-image-\([0-9].*-amd64\)$/\1/p' | head -n1)
fi
echo "kernel ABI: $KVER"
need=
for p in qemu-system-x86 busybox-static cpio kmod gcc make "linux-headers-$KVER"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' || need="$need $p"
done
[ -z "$need" ] && { echo "all packages present"; exit 0; }
apt-get update -q
# --no-upgrade: what is already installed is left as it is
apt-get install -y -q --no-install-recommends --no-upgrade $need
