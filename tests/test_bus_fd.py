"""A mapping that reads CAN FD messages opens its SocketCAN socket for FD frames.

python-can's SocketCAN bus without ``fd=True`` never sets CAN_RAW_FD_FRAMES, and the kernel
then never hands the socket an FD frame: a CAN FD car (tests/test_hyundai_canfd.py) gave the
daemon no input at all. These tests record the options the bus is opened with (a virtual
bus stands in for the socket); the VM suite (tests/socketcan/test_canfd.py) reads real FD
frames on vcan."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import can
import pytest

from smo_can.daemon.bus import BusManager
from smo_can.daemon.events import EventLog
from smo_can.daemon.loop import Daemon, DaemonSettings

ROOT = Path(__file__).resolve().parents[1]
CANFD = ROOT / "dbc" / "examples" / "hyundai_canfd.toml"
CHANNEL = "lo"
"""An interface that exists on every machine (the reopen looks for it first)."""


class Recorder:
    """A bus factory that records each opening's options and gives a virtual bus."""

    def __init__(self) -> None:
        self.options: list[dict[str, Any]] = []
        self.buses: list[can.BusABC] = []

    def __call__(self, **options: Any) -> can.BusABC:
        self.options.append(options)
        bus = can.Bus(interface="virtual", channel=f"fd-test-{id(self)}")
        self.buses.append(bus)
        return bus

    def close(self) -> None:
        for bus in self.buses:
            bus.shutdown()


@pytest.fixture
def recorder() -> Any:
    made = Recorder()
    yield made
    made.close()


def manager(recorder: Recorder, *, fd: bool, interface: str = "socketcan",
            options: dict[str, Any] | None = None) -> BusManager:
    return BusManager(interface, CHANNEL, [(0x125, False)], EventLog(),
                      factory=recorder, bus_options=options, background_reopen=False, fd=fd)


def test_socketcan_is_opened_for_fd_frames_only_when_the_mapping_reads_them(
        recorder: Recorder) -> None:
    assert manager(recorder, fd=True).open()
    assert manager(recorder, fd=False).open()
    assert recorder.options[0]["fd"] is True
    assert "fd" not in recorder.options[1]


def test_other_interfaces_and_an_explicit_option_are_left_as_given(
        recorder: Recorder, events_logged: list[str]) -> None:
    """python-can's fd option means other things (bit timings) on other interfaces: only
    SocketCAN gets it; a bus option given by the caller wins, and bus_open says what was
    asked for."""
    assert manager(recorder, fd=True, interface="virtual").open()
    assert manager(recorder, fd=True, options={"fd": False}).open()
    assert manager(recorder, fd=True).open()
    assert "fd" not in recorder.options[0]
    assert recorder.options[1]["fd"] is False
    opened = [line for line in events_logged if line.startswith("event=bus_open ")]
    assert [line.endswith(" fd=1") for line in opened] == [False, False, True], opened


def test_a_reload_that_changes_fd_reopens_the_socket(recorder: Recorder,
                                                     events_logged: list[str]) -> None:
    bus = manager(recorder, fd=False)
    assert bus.open() and "fd" not in recorder.options[-1]
    bus.set_receive_ids([(0x125, False)])  # the same need: no reopen
    assert bus.is_open and len(recorder.options) == 1
    bus.set_receive_ids([(0x125, False), (0xA0, False)], fd=True)
    assert not bus.is_open  # closed at once, reopened on the next tick's maintain()
    assert any(line.startswith("event=bus_reopen ") and 'reason="CAN FD frames read"' in line
               for line in events_logged), events_logged
    bus.maintain()
    assert bus.is_open and len(recorder.options) == 2
    assert recorder.options[1]["fd"] is True
    assert [f["can_id"] for f in recorder.options[1]["can_filters"]] == [0xA0, 0x125]


def test_the_daemon_opens_a_can_fd_mapping_for_fd(recorder: Recorder) -> None:
    pytest.importorskip("opendbc")
    daemon = Daemon(DaemonSettings(config=str(CANFD), interface="socketcan", channel=CHANNEL),
                    bus_factory=recorder)
    try:
        assert daemon.bus.open()
        assert recorder.options[-1]["fd"] is True
    finally:
        daemon.bus.close()
    bundled = Daemon(DaemonSettings(interface="socketcan", channel=CHANNEL), bus_factory=recorder)
    try:
        assert bundled.bus.open()
        assert "fd" not in recorder.options[-1]
    finally:
        bundled.bus.close()


def test_an_interface_whose_fd_options_smo_can_cannot_set_is_warned(
        recorder: Recorder, events_logged: list[str]) -> None:
    """pcan, kvaser, vector ...: their FD options are bit timings; the warning says where
    python-can takes them from. SocketCAN and the virtual bus get none."""
    manager(recorder, fd=True, interface="pcan")
    manager(recorder, fd=True, interface="virtual")
    manager(recorder, fd=True)
    manager(recorder, fd=False, interface="kvaser")
    warned = [line for line in events_logged if line.startswith("event=fd_not_requested ")]
    assert len(warned) == 1 and "interface=pcan" in warned[0], events_logged
    assert "python-can's configuration file (/etc/can.conf or ~/can.conf)" in warned[0]


def test_a_classic_mtu_is_warned_when_the_mapping_reads_fd(
        recorder: Recorder, events_logged: list[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """An FD socket on a classic interface (mtu 16) receives nothing: said at bus_open."""
    import smo_can.daemon.bus as bus_module

    mtus = {CHANNEL: 16}
    monkeypatch.setattr(bus_module, "_mtu", lambda channel: mtus.get(channel))
    assert manager(recorder, fd=True).open()
    assert manager(recorder, fd=False).open()  # a classic mapping: the mtu is no matter
    mtus[CHANNEL] = 72
    assert manager(recorder, fd=True).open()
    warned = [line for line in events_logged if line.startswith("event=fd_mtu ")]
    assert len(warned) == 1 and "mtu=16" in warned[0] and "fd on" in warned[0], events_logged


def test_a_reload_that_changes_fd_against_an_explicit_option_does_not_reopen(
        recorder: Recorder) -> None:
    bus = manager(recorder, fd=False, options={"fd": False})
    assert bus.open()
    bus.set_receive_ids([(0x125, False)], fd=True)
    assert bus.is_open and len(recorder.options) == 1  # the socket's option is unchanged
