"""The daemon on python-can's virtual bus: accuracy, faults, signals, reload, sd_notify."""

import math
import os
import signal
import socket
import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest

from conftest import drive as library_drive
from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import frames_from_drive
from smo_can.can.e2e import frame_checksum
from smo_can.can.replay import replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.daemon.bus import classify_error_frame
from smo_can.daemon.harness import VirtualRun, run_virtual, virtual_channel
from smo_can.daemon.loop import EXIT_BUS, EXIT_CONFIG, Daemon, DaemonSettings
from smo_can.daemon.notify import Notifier
from smo_can.drive import Drive
from smo_can.estimators import make_estimator
from smo_can.evaluate import score_trace
from smo_can.sim.maneuvers import vehicle_config_for
from smo_can.vehicle import vehicle_config_to_toml

CAN = load_default_can_config()


def messages_of(drive: Drive, *, references: bool = True) -> list[can.Message]:
    return [can.Message(timestamp=t, arbitration_id=i, data=data, is_extended_id=False)
            for t, i, data in frames_from_drive(drive, CAN, references=references)]


def segment(name: str, start: float, end: float) -> Drive:
    d = library_drive(name)
    part = d.rows((d.time >= start) & (d.time <= end))
    part.time = part.time - start
    return part


@pytest.fixture(scope="module")
def vehicle_file(tmp_path_factory: pytest.TempPathFactory) -> str:
    path = tmp_path_factory.mktemp("vehicle") / "v.toml"
    path.write_text(vehicle_config_to_toml(vehicle_config_for("wide_lane_change_low_mu")))
    return str(path)


def settings(vehicle_file: str, **changes: object) -> DaemonSettings:
    values: dict[str, object] = dict(vehicle=vehicle_file, interface="virtual",
                                     channel=virtual_channel(), health_interval=1.0)
    values.update(changes)
    return DaemonSettings(**values)  # type: ignore[arg-type]


def status(run: VirtualRun) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time since the first input [s], EstimateValid, InputFault) of each SMO_Estimate frame."""
    message = CAN.output_database.get_message_by_name("SMO_Estimate")
    first = min(m.timestamp for m in run.captured if m.arbitration_id != message.frame_id)
    rows = [(m.timestamp - first, message.decode(bytes(m.data))) for m in run.captured
            if m.arbitration_id == message.frame_id]
    return (np.array([t for t, _ in rows]), np.array([r["EstimateValid"] for _, r in rows]),
            np.array([r["InputFault"] for _, r in rows]))


def test_live_accuracy_matches_the_offline_replay(vehicle_file: str) -> None:
    d = library_drive("wide_lane_change_low_mu")
    messages = messages_of(d)
    run = run_virtual(messages, settings(vehicle_file))
    assert run.exit_code == 0
    assert run.player_frames == len(messages)
    vehicle = vehicle_config_for("wide_lane_change_low_mu")
    offline = replay(messages, TickProcessor(CAN, make_estimator("smo", vehicle), rate=100.0,
                                             minimum_speed=vehicle.observer.minimum_speed))
    expected = score_trace(offline.drive, offline.trace, "smo")
    assert run.score is not None
    # measured: 0.21 / 0.98 deg live against 0.16 / 0.81 deg offline
    assert abs(run.score.rear_slip_rms_deg - expected.rear_slip_rms_deg) < 0.15
    assert run.score.rear_slip_rms_deg < 0.4
    assert run.daemon.bus.counters.send_dropped == 0
    t, valid, _ = status(run)
    assert len(t) > 0.9 * 100 * (d.time[-1] - d.time[0])  # one estimate frame per tick
    assert valid[(t > 0.5) & (t < t[-1] - 0.5)].mean() > 0.99


def test_faults_in_a_live_loop(vehicle_file: str) -> None:
    """Stale yaw rate for 1 s, counter jumps, CRC errors, a garbage burst: status and recovery."""
    d = segment("sensor_offset", 2.0, 8.0)
    messages = []
    for m in messages_of(d, references=False):
        t = m.timestamp
        if m.arbitration_id == 0x130 and 1.5 <= t < 2.5:
            continue  # stale sensor
        data = bytearray(m.data)
        if m.arbitration_id == 0x130 and 3.0 <= t < 3.2:
            data[6] = (data[6] & 0x0F) | ((((data[6] >> 4) + 7) & 0x0F) << 4)  # counter jump
            data[7] = frame_checksum(0x130, data, 7)
        if m.arbitration_id == 0x0C5 and 4.0 <= t < 4.2:
            data[7] ^= 0x5A  # CRC error
        messages.append(can.Message(timestamp=t, arbitration_id=m.arbitration_id, data=data,
                                    is_extended_id=False))
    garbage = np.random.default_rng(5)
    for k in range(400):  # a burst of garbage IDs and lengths at 5 s
        messages.append(can.Message(
            timestamp=5.0 + k * 1e-5, arbitration_id=int(garbage.integers(0x600, 0x7FF)),
            data=bytes(garbage.integers(0, 256, int(garbage.integers(0, 9)))),
            is_extended_id=False))
    messages.append(can.Message(timestamp=5.5, arbitration_id=0x04, is_error_frame=True,
                                data=bytes([0, 0x20, 0, 0, 0, 0, 0, 0])))  # error-passive
    messages.sort(key=lambda m: m.timestamp)
    run = run_virtual(messages, settings(vehicle_file))
    assert run.exit_code == 0
    t, valid, fault = status(run)
    assert valid[(t > 0.5) & (t < 1.4)].all()
    stale = (t > 1.6) & (t < 2.45)
    assert fault[stale].all() and not valid[stale].any()
    assert valid[(t > 2.7) & (t < 2.95)].all()  # recovered by itself
    rejects = run.daemon.processor.decoder.counters.rejects
    assert rejects["counter"] >= 1
    assert 15 <= rejects["crc"] <= 25  # 20 frames of 10 ms
    # the garbage was ignored by the decoder (no kernel filters on the virtual bus)
    assert valid[(t > 5.1) & (t < 5.9)].all()
    assert run.daemon.processor.decoder.counters.ignored >= 400
    assert run.daemon.overruns <= 3
    assert run.daemon.bus.counters.error_frames == {"error-passive": 1}
    assert run.daemon.bus.state == "error-passive"


class FlakyBus(can.BusABC):
    """A virtual bus whose send fails with ENOBUFS for a while, then works again."""

    def __init__(self, fail_from: float, fail_until: float, **kwargs: object) -> None:
        self._inner = can.Bus(**kwargs)  # type: ignore[arg-type]
        self._fail = (fail_from, fail_until)
        self.failures = 0
        self.channel_info = "flaky"
        super().__init__(channel=kwargs.get("channel"))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._fail[0] <= time.monotonic() < self._fail[1]:
            self.failures += 1
            raise can.CanOperationError("Failed to transmit: No buffer space available", 105)
        self._inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self._inner.recv(timeout), False

    def shutdown(self) -> None:
        self._inner.shutdown()
        super().shutdown()


def test_send_buffer_full_drops_frames_without_blocking_the_loop(vehicle_file: str) -> None:
    start = time.monotonic()
    buses: list[FlakyBus] = []

    def factory(**kwargs: object) -> can.BusABC:
        bus = FlakyBus(start + 1.0, start + 2.0, **kwargs)
        buses.append(bus)
        return bus

    run = run_virtual(messages_of(segment("sensor_offset", 2.0, 5.0), references=False),
                      settings(vehicle_file), bus_factory=factory)
    assert run.exit_code == 0
    counters = run.daemon.bus.counters
    assert buses[0].failures >= 5  # backed off: far fewer tries than the 100 ticks
    assert buses[0].failures < 60
    assert counters.send_dropped >= 80
    assert run.daemon.overruns <= 3
    t, valid, _ = status(run)
    after = (t > 2.3) & (t < 2.9)
    assert valid[after].all() and after.sum() > 50  # sending again afterwards


def test_bus_lost_is_reopened_with_backoff(vehicle_file: str) -> None:
    calls = []

    def factory(**kwargs: object) -> can.BusABC:
        calls.append(time.monotonic())
        if 2 <= len(calls) <= 3:
            raise can.CanInterfaceNotImplementedError("No such device (ENODEV)")
        bus = can.Bus(**kwargs)  # type: ignore[arg-type]
        if len(calls) == 1:  # the first bus goes down after 1 s
            real_recv = bus.recv
            deadline = time.monotonic() + 1.0

            def recv(timeout: float | None = None) -> can.Message | None:
                if time.monotonic() > deadline:
                    raise can.CanOperationError("Error receiving: Network is down", 100)
                return real_recv(timeout)

            bus.recv = recv  # type: ignore[method-assign]
        return bus

    run = run_virtual(messages_of(segment("sensor_offset", 2.0, 5.0), references=False),
                      settings(vehicle_file), bus_factory=factory)
    assert run.exit_code == 0
    assert len(calls) >= 4
    assert calls[3] - calls[2] > 1.5 * (calls[2] - calls[1])  # the backoff grows (0.1, 0.2 s)
    assert run.daemon.bus.counters.receive_errors >= 1
    t, valid, _ = status(run)
    assert valid[t > 2.5].any()


def test_sigterm_stops_within_a_tick_and_sends_a_last_invalid_frame(vehicle_file: str) -> None:
    def terminate(daemon: Daemon) -> None:
        daemon.terminated_at = time.time()  # type: ignore[attr-defined]  # frame clock
        os.kill(os.getpid(), signal.SIGTERM)

    previous = signal.getsignal(signal.SIGTERM)
    try:
        run = run_virtual(messages_of(segment("sensor_offset", 2.0, 6.0), references=False),
                          settings(vehicle_file), actions=[(1.5, terminate)])
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert run.exit_code == 0
    message = CAN.output_database.get_message_by_name("SMO_Estimate")
    outputs = [m for m in run.captured if m.arbitration_id == message.frame_id]
    last = message.decode(bytes(outputs[-1].data))
    assert last["EstimateValid"] == 0
    assert outputs[-1].timestamp - run.daemon.terminated_at < 0.05  # type: ignore[attr-defined]
    assert run.player_frames < 0.6 * len(messages_of(segment("sensor_offset", 2.0, 6.0),
                                                    references=False))
    assert not run.daemon.bus.is_open


def test_sighup_reloads_the_tuning_and_keeps_the_observer_state(
    vehicle_file: str, tmp_path: Path
) -> None:
    path = tmp_path / "v.toml"
    path.write_text(Path(vehicle_file).read_text())
    seen = {}

    def retune(daemon: Daemon) -> None:
        seen["before"] = daemon.estimator
        seen["stiffness"] = daemon.estimator.front_cornering_stiffness  # type: ignore[attr-defined]
        path.write_text(Path(vehicle_file).read_text() + "[observer]\nadaptation_rate = 2.0\n")
        os.kill(os.getpid(), signal.SIGHUP)

    def broken(daemon: Daemon) -> None:
        seen["after_retune"] = daemon.estimator
        path.write_text("[vehicle]\nmass = -1\n")
        os.kill(os.getpid(), signal.SIGHUP)

    previous = signal.getsignal(signal.SIGHUP)
    try:
        run = run_virtual(messages_of(segment("wide_lane_change_low_mu", 3.0, 7.0)),
                          settings(str(path)), actions=[(2.0, retune), (3.0, broken)])
    finally:
        signal.signal(signal.SIGHUP, previous)
    assert run.exit_code == 0
    after = seen["after_retune"]
    assert after is not seen["before"]
    assert after.config.observer.adaptation_rate == 2.0  # type: ignore[attr-defined]
    assert run.daemon.estimator is after  # the broken file was refused, the old one kept
    t, valid, _ = status(run)
    assert valid[(t > 1.9) & (t < 3.9)].all()  # no invalid gap across the reloads


def test_config_errors_exit_with_distinct_codes(tmp_path: Path) -> None:
    (tmp_path / "bad.toml").write_text("[vehicle]\nmass = 1\n")
    assert main(["run", "--interface", "virtual", "--vehicle", str(tmp_path / "bad.toml")]) \
        == EXIT_CONFIG
    assert main(["run", "--interface", "virtual", "--config", str(tmp_path / "none.toml")]) \
        == EXIT_CONFIG
    assert main(["run", "--interface", "virtual", "--rate", "0"]) == EXIT_CONFIG
    assert main(["run", "--interface", "no-such-interface", "--channel", "x"]) == EXIT_BUS


def test_sd_notify_ready_watchdog_status_stopping_on_a_real_socket(
    vehicle_file: str, tmp_path: Path
) -> None:
    received: list[tuple[float, str]] = []
    for address in (str(tmp_path / "notify"), "@smo-can-test-" + str(os.getpid())):
        server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        server.bind(address if not address.startswith("@") else "\0" + address[1:])
        server.settimeout(0.2)
        stop = threading.Event()
        got: list[tuple[float, str]] = []

        def listen(server: socket.socket = server, got: list = got,  # type: ignore[type-arg]
                   stop: threading.Event = stop) -> None:
            while not stop.is_set():
                try:
                    got.append((time.monotonic(), server.recv(4096).decode()))
                except TimeoutError:
                    continue

        thread = threading.Thread(target=listen, daemon=True)
        thread.start()
        notifier = Notifier({"NOTIFY_SOCKET": address, "WATCHDOG_USEC": "400000"})
        run = run_virtual(messages_of(segment("sensor_offset", 2.0, 4.5), references=False),
                          settings(vehicle_file), notifier=notifier)
        stop.set()
        thread.join()
        server.close()
        assert run.exit_code == 0
        received = got
        texts = [text for _, text in received]
        assert texts[0].startswith("READY=1\nSTATUS=ticks=1 ")
        assert texts[-1] == "STOPPING=1"
        pings = [t for t, text in received if text == "WATCHDOG=1"]
        # every 0.2 s (half of WATCHDOG_USEC) while the loop keeps its deadlines: the
        # listener thread's own receive times are too GIL-bound to check gaps, so count
        duration = run.daemon.ticks / 100.0
        assert 0.75 * duration / 0.2 <= len(pings) <= duration / 0.2 + 2
        assert any(text.startswith("STATUS=ticks=") for text in texts[1:-1])


def test_notifier_without_socket_is_a_no_op() -> None:
    notifier = Notifier({})
    assert not notifier.enabled
    assert not notifier.ready("x")
    assert notifier.watchdog_interval is None
    assert Notifier({"WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"}).watchdog_interval is None


def test_error_frames_are_classified() -> None:
    assert classify_error_frame(0x40, b"\0" * 8) == ("bus-off", "bus-off")
    assert classify_error_frame(0x04, bytes([0, 0x20, 0, 0, 0, 0, 0, 0])) == (
        "error-passive", "error-passive")
    assert classify_error_frame(0x04, bytes([0, 0x08, 0, 0, 0, 0, 0, 0])) == (
        "error-warning", "error-warning")
    assert classify_error_frame(0x100, b"\0" * 8) == ("restarted", "error-active")
    assert classify_error_frame(0x08, b"\0" * 8)[0] == "protocol"
    assert math.isfinite(1.0)
