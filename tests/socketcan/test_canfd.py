"""A CAN FD car on a real kernel: the daemon with dbc/examples/hyundai_canfd.toml (opendbc's
Hyundai CAN FD DBC, 16 to 32-byte frames) reads FD frames that canplayer puts on an FD vcan.

python-can's SocketCAN bus opened without ``fd=True`` gets no FD frame from the kernel at
all (CAN_RAW_FD_FRAMES unset): before the daemon asked for it, this car gave it no input.
The drive is the library's step steer in the car's own layout (smo_can.testing.capture),
with its checksums and counters; an own FD interface (mtu 72) keeps vcan0's scenario
(conftest.py) apart."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.testing.capture import bus_frames, with_periods, write_capture

ROOT = Path(__file__).resolve().parents[2]
MAPPING = ROOT / "dbc" / "examples" / "hyundai_canfd.toml"
PERIODS = {"ESC_02_10ms": 0.01, "STEERING_SENSORS": 0.01, "WHEEL_SPEEDS": 0.02}
FD_INTERFACE = "vcanfd0"
MANEUVER = "step_steer"
RATE = 50.0
"""The daemon's loop rate under emulation (conftest.LOOP_RATE's reason)."""


def _sh(command: str) -> None:
    subprocess.run(command, shell=True, check=True)


def _health(stderr: Path) -> dict[str, str]:
    """The daemon's latest health line's fields."""
    lines = re.findall(r"event=health (.*)", stderr.read_text(errors="replace"))
    return dict(re.findall(r"(\w+)=(\S+)", lines[-1])) if lines else {}


@pytest.fixture(scope="module")
def played(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, int]:
    """(the daemon's stderr, the capture, its exit code) after the drive was played once."""
    pytest.importorskip("opendbc")
    directory = Path(os.environ.get("SMO_CAN_ARTIFACTS") or tmp_path_factory.mktemp("canfd"))
    capture, vehicle, stderr = (directory / "canfd.log", directory / "canfd_vehicle.toml",
                                directory / "canfd_daemon.stderr")
    write_capture(bus_frames(make_drive(MANEUVER), with_periods(MAPPING, PERIODS)), capture)
    vehicle.write_text(vehicle_config_to_toml(vehicle_config_for(MANEUVER)))
    _sh(f"ip link add dev {FD_INTERFACE} type vcan && ip link set {FD_INTERFACE} mtu 72 "
        f"&& ip link set up {FD_INTERFACE}")
    smo_can = str(Path(sys.executable).with_name("smo-can"))
    try:
        with stderr.open("w") as err:
            daemon = subprocess.Popen(
                [smo_can, "run", "--interface", "socketcan", "--channel", FD_INTERFACE,
                 "--config", str(MAPPING), "--vehicle", str(vehicle), "--health-interval", "1",
                 "--rate", str(RATE)], stdout=subprocess.DEVNULL, stderr=err)
            try:
                deadline = time.monotonic() + 120.0
                while "event=bus_open" not in stderr.read_text(errors="replace"):
                    assert daemon.poll() is None, stderr.read_text()
                    assert time.monotonic() < deadline, "no bus_open within 120 s"
                    time.sleep(0.2)
                subprocess.run(["canplayer", "-I", str(capture), f"{FD_INTERFACE}=can0"],
                               check=True)
                time.sleep(1.5)  # a health line after the play
                daemon.terminate()
                code = daemon.wait(timeout=20)
            finally:
                if daemon.poll() is None:
                    daemon.kill()
                    daemon.wait()
    finally:
        _sh(f"ip link del {FD_INTERFACE}")
    return stderr, capture, code


def test_the_fd_interface_carries_the_capture(played: tuple[Path, Path, int]) -> None:
    _, capture, _ = played
    assert "125##0" in capture.read_text()  # canplayer's input is FD frames


def test_the_daemon_opens_for_fd_and_decodes_every_input(played: tuple[Path, Path, int]) -> None:
    """bus_open says fd=1; the inputs arrive (frames in, accepted, no fd reject) and the
    estimate is valid for part of the play (how much depends on the emulated VM's pace)."""
    stderr, _, code = played
    text = stderr.read_text(errors="replace")
    assert code == 0, text[-3000:]
    assert re.search(r"event=bus_open .*fd=1", text), text[-3000:]
    health = _health(stderr)
    assert health, text[-3000:]
    assert int(health["in"]) > 500, health
    assert int(health["valid_ticks"]) > 0, health
    assert "fd" not in health.get("rejects", "-"), health
