#!/bin/sh
# Runs inside the VM (started by tools/vm_socketcan.sh): vcan up, then the SocketCAN suite.
# $1: a host directory shared read-write with the guest (artifacts and the exit status).
set -u
share="$1"
cd "$(dirname "$0")/.."
status=0
{ modprobe vcan && ip link add dev vcan0 type vcan && ip link set up vcan0; } || status=90
if [ "$status" = 0 ]; then
    ip -details link show vcan0
    SMO_CAN_VCAN=vcan0 SMO_CAN_ARTIFACTS="$share" PYTHONDONTWRITEBYTECODE=1 \
        .venv/bin/python -m pytest -q -p no:cacheprovider -m socketcan tests/socketcan -s -ra \
        > "$share/pytest.log" 2>&1
    status=$?
fi
echo "$status" > "$share/exit_status"
