#!/bin/sh
# run-test.sh BUILD_DIR [TEST_ARGS...]
# What ctest's v4l2_loopback_vm runs: (re)builds the VM image under
# BUILD_DIR/v4l2-vm when its inputs changed (input-key.sh), boots the VM and
# runs BUILD_DIR/bin/test_v4l2 in it against the real v4l2loopback driver.
# Exit status: the test program's; non-zero when anything is missing (a test
# that cannot run fails, it does not skip).
set -eu
HERE=$(cd "$(dirname "$0")" && pwd)
BUILD=$(cd "${1:?usage: run-test.sh BUILD_DIR [TEST_ARGS...]}" && pwd)
shift
IMG=$BUILD/v4l2-vm
TEST=$BUILD/bin/test_v4l2
[ -x "$TEST" ] || { echo "run-test: $TEST is not built" >&2; exit 1; }
key=$("$HERE/input-key.sh")
if [ "$(cat "$IMG/stamp" 2>/dev/null)" != "$key" ]; then
    echo "run-test: building the VM image in $IMG ($key)"
    "$HERE/build-vm-image.sh" "$IMG" || { echo "run-test: building the VM image failed" >&2; exit 1; }
fi
cd "$BUILD"
# The VM's output is also kept in IMG/last-test.log (and the serial log next
# to it), so a failure seen in a summary can still be read afterwards.
set +e
V4L2VM_LOG=$IMG/last-serial.log "$HERE/run-in-vm.sh" "$IMG" "$TEST" --gtest_color=no "$@" > "$IMG/last-test.log" 2>&1
rc=$?
set -e
cat "$IMG/last-test.log"
exit $rc
