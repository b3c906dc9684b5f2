#!/bin/sh
# input-key.sh: prints the key of everything the VM image is built from (the
# kernel ABI, the v4l2loopback-dkms version, the image scripts). The image is
# rebuilt when the key differs from OUTDIR/stamp.  --kver: the kernel ABI only.
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
KVER=${KVER:-$(apt-cache depends linux-image-amd64 2>/dev/null |
    sed -n 's/^ *Depends: linux-image-\([0-9].*-amd64\)$/\1/p' | head -n1)}
[ "${1:-}" = --kver ] && { echo "$KVER"; exit 0; }
LB=$(apt-cache policy v4l2loopback-dkms 2>/dev/null | sed -n 's/^ *Candidate: //p')
echo "kernel=$KVER v4l2loopback=$LB scripts=$(cat "$HERE/build-vm-image.sh" "$HERE/vm-init.sh" | sha256sum | cut -c1-16)"
