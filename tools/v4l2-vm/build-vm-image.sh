#!/bin/sh
# build-vm-image.sh OUTDIR
# Builds a kernel + initramfs that boots under qemu (software emulation, no
# KVM needed) with the real v4l2loopback driver and the kernel's vivid test
# driver loaded (docs/V4L2.md lists the devices). Debian packages only:
# Debian's linux-image .deb is downloaded and unpacked (not installed), and
# v4l2loopback.ko is built from Debian's v4l2loopback-dkms source against
# Debian's linux-headers-$KVER, as dkms would.
#   OUTDIR/vmlinuz, OUTDIR/initrd.img, OUTDIR/stamp (the inputs' key)
# Env: SR_V4L2VM_CACHE: where the downloaded .debs are kept (default
#      ~/.cache/stereoretarget/v4l2-vm; 71 MB), KVER: kernel ABI to use.
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=${1:?usage: build-vm-image.sh OUTDIR}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
DEBS=${SR_V4L2VM_CACHE:-${HOME:-/root}/.cache/stereoretarget/v4l2-vm}/debs
mkdir -p "$DEBS"

KVER=${KVER:-$("$HERE/input-key.sh" --kver)}
[ -n "$KVER" ] || { echo "build-vm-image: cannot resolve the kernel version (apt-cache depends linux-image-amd64)" >&2; exit 1; }
HDR=/usr/src/linux-headers-$KVER
[ -f "$HDR/Makefile" ] || {
    echo "build-vm-image: missing $HDR: run tools/v4l2-vm/setup-host.sh (apt-get install linux-headers-$KVER)" >&2; exit 1; }
echo "build-vm-image: kernel $KVER"

# apt-get download writes into the current directory (kept as a cache)
(cd "$DEBS"
 ls linux-image-"$KVER"_*.deb > /dev/null 2>&1 ||
     apt-get -q -o APT::Sandbox::User=root download "linux-image-$KVER"
 ls v4l2loopback-dkms_*.deb > /dev/null 2>&1 ||
     apt-get -q -o APT::Sandbox::User=root download v4l2loopback-dkms)

W=$OUT/work
rm -rf "$W" "$OUT/stamp"
mkdir -p "$W/kroot" "$W/lb"
dpkg-deb -x "$(ls "$DEBS"/linux-image-"$KVER"_*.deb | tail -n1)" "$W/kroot"
dpkg-deb -x "$(ls "$DEBS"/v4l2loopback-dkms_*.deb | tail -n1)" "$W/lb"
cp "$W/kroot/boot/vmlinuz-$KVER" "$OUT/vmlinuz"

# v4l2loopback.ko, built like dkms would, in a copy of the source tree
LBSRC=$(ls -d "$W"/lb/usr/src/v4l2loopback-* | head -n1)
make -s -C "$HDR" M="$LBSRC" modules
KO=$LBSRC/v4l2loopback.ko
strip --strip-debug "$KO"
# Debian's kernel has MODULE_SIG_FORCE unset: an unsigned module loads if
# its vermagic matches.
[ "$(modinfo -F vermagic "$KO" | cut -d' ' -f1)" = "$KVER" ] ||
    { echo "build-vm-image: v4l2loopback.ko vermagic is not $KVER" >&2; exit 1; }

R=$W/root
mkdir -p "$R/bin" "$R/proc" "$R/sys" "$R/dev" "$R/tmp" "$R/lib/modules/$KVER/extra"
cp /bin/busybox "$R/bin/busybox"
for a in $(/bin/busybox --list); do
    [ -e "$R/bin/$a" ] || ln -s busybox "$R/bin/$a"
done
# modules: v4l2loopback, vivid and the closure of what they need, plus
# virtio-pci, 9p and overlay for the host share
MODSRC=$W/kroot/lib/modules/$KVER
depmod -b "$W/kroot" "$KVER"
cp "$KO" "$R/lib/modules/$KVER/extra/"
for m in $(grep -E '^kernel/(drivers/media/(v4l2-core/videodev|test-drivers/vivid/vivid)|drivers/virtio/virtio_pci|net/9p/9pnet_virtio|fs/9p/9p|fs/overlayfs/overlay)\.ko:' \
               "$MODSRC/modules.dep" | tr -d ':' | tr ' ' '\n' | sort -u); do
    mkdir -p "$R/lib/modules/$KVER/$(dirname "$m")"
    cp "$MODSRC/$m" "$R/lib/modules/$KVER/$m"
done
cp "$MODSRC/modules.order" "$MODSRC/modules.builtin" "$MODSRC/modules.builtin.modinfo" "$R/lib/modules/$KVER/"
depmod -b "$R" "$KVER"
cp "$HERE/vm-init.sh" "$R/init"
chmod 755 "$R/init"

(cd "$R" && find . | LC_ALL=C sort | cpio -o -H newc --quiet -R 0:0) | gzip -6 > "$OUT/initrd.img.tmp"
mv "$OUT/initrd.img.tmp" "$OUT/initrd.img"
rm -rf "$W"   # ~400 MB unpacked
"$HERE/input-key.sh" > "$OUT/stamp"
echo "build-vm-image: built $OUT/vmlinuz ($(du -h "$OUT/vmlinuz" | cut -f1)), $OUT/initrd.img ($(du -h "$OUT/initrd.img" | cut -f1))"
