#!/bin/sh
# The SocketCAN suite on a real kernel CAN stack: boots this machine's filesystem in a
# qemu VM (virtme-ng, software emulation: KVM fails here under nested virtualization),
# creates vcan0 and runs tests/socketcan there. Installs what it needs:
#   apt: qemu-system-x86 linux-image-amd64 can-utils busybox-static iproute2
#   pip (into .venv): virtme-ng
# Exit status: the suite's; 2 when the VM could not be booted (a failure, also in CI).
set -eu
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || { echo "vm_socketcan: run 'sh tools/quickstart.sh test' first" >&2; exit 2; }
need=""
for pkg in qemu-system-x86 linux-image-amd64 can-utils busybox-static iproute2; do
    dpkg -s "$pkg" >/dev/null 2>&1 || need="$need $pkg"
done
if [ -n "$need" ]; then
    if [ "$(id -u)" != 0 ]; then echo "vm_socketcan: as root, apt-get install$need" >&2; exit 2; fi
    echo "vm_socketcan: installing$need"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $need >/dev/null
fi
[ -x .venv/bin/vng ] || .venv/bin/python -m pip install -q 'virtme-ng>=1.30'
kernel=$(ls /boot/vmlinuz-* 2>/dev/null | sort -V | tail -n 1)
[ -n "$kernel" ] || { echo "vm_socketcan: no kernel in /boot" >&2; exit 2; }
share=$(mktemp -d /tmp/smo-can-vm.XXXXXX)
start=$(date +%s)
echo "vm_socketcan: booting $kernel (software emulation) ..."
set +e
# qemu reopens its output: give it a file of its own, not our stdout (which may be a file)
PATH="$PWD/.venv/bin:$PATH" timeout 900 vng --disable-kvm --cpus 2 --memory 2G \
    --rwdir "$share" --run "$kernel" --user root \
    --exec "sh $PWD/tools/vm_guest.sh $share" > "$share/console.log" 2>&1 < /dev/null
vm=$?
set -e
elapsed=$(( $(date +%s) - start ))
if [ ! -f "$share/exit_status" ]; then
    echo "vm_socketcan: the VM did not run the suite (vng exit $vm) after ${elapsed}s" >&2
    echo "---- VM console (last 80 lines) ----" >&2
    tail -n 80 "$share/console.log" >&2
    exit 2
fi
status=$(cat "$share/exit_status")
echo "---- SocketCAN suite (in the VM) ----"
cat "$share/pytest.log" 2>/dev/null || echo "(no pytest output)"
echo "vm_socketcan: suite exit $status in ${elapsed}s (VM boot included); artifacts in $share"
if [ "$status" != 0 ]; then
    echo "---- VM console (last 40 lines) ----"
    tail -n 40 "$share/console.log"
fi
if [ "$status" != 0 ] && [ -f "$share/daemon.stderr" ]; then
    echo "---- daemon stderr (last 60 lines) ----"
    tail -n 60 "$share/daemon.stderr"
fi
exit "$status"
