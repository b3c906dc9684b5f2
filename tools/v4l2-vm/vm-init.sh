#!/bin/busybox sh
# /init of the test VM: mount the basics, load the drivers, mount the host's
# / read-only over 9p with a tmpfs overlay on top (writes are dropped at
# power-off), chroot into it and run /payload/cmd.sh (appended to the initrd
# by run-in-vm.sh), print one result line, power off.
#
# The devices the project's tests expect (docs/V4L2.md):
#   /dev/video0  v4l2loopback "SR-Loopback"  (announces output and capture)
#   /dev/video1  v4l2loopback "SR-Exclusive" exclusive_caps=1 (browser mode)
#   /dev/video2  v4l2loopback "SR-Exclusive-2" exclusive_caps=1 (for the test
#                that leaves it unusable, as an ffmpeg-style writer does)
#   all with max_width=1920 max_height=1080 max_buffers=4
#   /dev/video8  vivid video capture, /dev/video9 vivid video output
export PATH=/bin:/sbin:/usr/bin:/usr/sbin
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev
mount -t tmpfs tmpfs /tmp
echo "V4L2VM: kernel $(uname -r), up $(cut -d' ' -f1 /proc/uptime) s"

result() {
    echo "V4L2VM-RESULT: rc=$1 $( [ "$1" = 0 ] && echo PASS || echo FAIL ) (up $(cut -d' ' -f1 /proc/uptime) s)"
    sync
    poweroff -f
    exit "$1"   # not reached unless poweroff failed; -no-reboot ends qemu then
}

modprobe v4l2loopback devices=3 video_nr=0,1,2 exclusive_caps=0,1,1 \
    card_label=SR-Loopback,SR-Exclusive,SR-Exclusive-2 max_buffers=4 max_width=1920 max_height=1080 ||
    { echo "V4L2VM: modprobe v4l2loopback failed"; result 125; }
modprobe vivid n_devs=1 node_types=0x101 vid_cap_nr=8 vid_out_nr=9 ||
    { echo "V4L2VM: modprobe vivid failed"; result 125; }
ls -l /dev/video* | sed 's/^/V4L2VM: /'

modprobe virtio_pci && modprobe 9pnet_virtio && modprobe 9p && modprobe overlay ||
    { echo "V4L2VM: modprobe of virtio/9p/overlay failed"; result 125; }
mkdir -p /host /ov
mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=262144 host /host ||
    { echo "V4L2VM: mounting the host share failed"; result 125; }
mount -t tmpfs tmpfs /ov && mkdir /ov/up /ov/work /ov/root &&
mount -t overlay overlay -o lowerdir=/host,upperdir=/ov/up,workdir=/ov/work /ov/root ||
    { echo "V4L2VM: overlay failed"; result 125; }
H=/ov/root
# The host's /tmp stays visible in the chroot (a build tree may live there:
# CI clones anywhere); writes to it land in the overlay's tmpfs like any other.
mount -t proc proc $H/proc && mount -t sysfs sysfs $H/sys && mount --bind /dev $H/dev ||
    { echo "V4L2VM: mounts in the chroot failed"; result 125; }
mkdir -p /dev/shm && mount -t tmpfs tmpfs /dev/shm
[ -f /payload/cmd.sh ] || { echo "V4L2VM: no /payload/cmd.sh"; result 125; }
cp /payload/cmd.sh $H/v4l2vm-cmd.sh
echo V4L2VM-CMD-BEGIN
HOME=/root LANG=C.UTF-8 chroot $H /bin/sh /v4l2vm-cmd.sh
rc=$?
echo V4L2VM-CMD-END
result $rc
