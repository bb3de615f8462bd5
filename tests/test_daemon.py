"""The daemon on python-can's virtual bus: accuracy, faults, pacing, signals, reload, sd_notify.

Every test but one runs the loop on a fake clock (``run_stepped``): the daemon's sleep
advances the clock and plays the frames due by then, so what a test checks depends on
its inputs only, not on the real time a thread gets on a busy machine. The timing
figures (tick cost, jitter, latency) are in tools/bench_daemon.py.
"""

import dataclasses
import errno
import gc
import itertools
import json
import logging
import math
import os
import re
import signal
import socket
import threading
import time
import weakref
from pathlib import Path

import can
import numpy as np
import pytest

import smo_can.daemon.loop as loop
from conftest import drive as library_drive
from conftest import same_state
from smo_can.can.config import default_can_config_path, load_default_can_config
from smo_can.can.decoder import InputDecoder
from smo_can.can.drive_log import frames_from_drive
from smo_can.can.e2e import frame_checksum
from smo_can.can.replay import replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.daemon.bus import BusManager, classify_error_frame
from smo_can.daemon.events import EventLog
from smo_can.daemon.health import Health
from smo_can.daemon.loop import Daemon, DaemonSettings
from smo_can.daemon.notify import SystemdNotifier
from smo_can.estimation.base import EstimatorBase
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.state import LearnedState, SlidingModeState
from smo_can.exit_codes import EXIT_BUS, EXIT_CONFIG, EXIT_USAGE
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import read_log
from smo_can.io.state_file import load_state_file, state_file_text, write_state_file
from smo_can.io.vehicle_toml import load_vehicle, vehicle_config_to_toml
from smo_can.scoring.evaluate import score_trace
from smo_can.sim.maneuvers import vehicle_config_for
from smo_can.testing.capture import write_capture
from smo_can.testing.harness import FakeClock, VirtualRun, run_stepped, run_virtual, virtual_channel

CAN = load_default_can_config()
ESTIMATE = CAN.output_database.get_message_by_name("SMO_Estimate")
PERIOD = 0.01
WALL_START = 1.8e9
"""Unix time [s] at the fake clock's zero in the tests that need a wall clock."""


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


@pytest.fixture(scope="module")
def sensor_offset_3s() -> list[can.Message]:
    return messages_of(segment("sensor_offset", 2.0, 5.0), references=False)


def settings(vehicle_file: str, **changes: object) -> DaemonSettings:
    values: dict[str, object] = dict(vehicle=vehicle_file, interface="virtual",
                                     channel=virtual_channel(), health_interval=1.0)
    values.update(changes)
    return DaemonSettings(**values)  # type: ignore[arg-type]


def outputs(run: VirtualRun) -> list[can.Message]:
    return [m for m in run.captured if m.arbitration_id == ESTIMATE.frame_id]


def status(run: VirtualRun) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time since the first input [s], EstimateValid, InputFault) of each SMO_Estimate frame."""
    first = min(m.timestamp for m in run.captured if m.arbitration_id != ESTIMATE.frame_id)
    rows = [(m.timestamp - first, ESTIMATE.decode(bytes(m.data))) for m in outputs(run)]
    return (np.array([t for t, _ in rows]), np.array([r["EstimateValid"] for _, r in rows]),
            np.array([r["InputFault"] for _, r in rows]))


class RecordingNotifier(SystemdNotifier):
    """sd_notify without a socket: every message kept with the (fake) time it was sent."""

    def __init__(self, clock: FakeClock, watchdog_usec: int | None = None) -> None:
        super().__init__({} if watchdog_usec is None else {"WATCHDOG_USEC": str(watchdog_usec)})
        self.clock = clock
        self.sent: list[tuple[float, str]] = []

    def notify(self, *fields: str) -> bool:
        self.sent.append((self.clock(), "\n".join(fields)))
        return True


class WrappedBus(can.BusABC):
    """A virtual bus with hooks on send (subclasses fail or slow down sends)."""

    def __init__(self, **kwargs: object) -> None:
        self._inner = can.Bus(**kwargs)  # type: ignore[arg-type]
        self.channel_info = "wrapped"
        super().__init__(channel=kwargs.get("channel"))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._inner.send(msg, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self._inner.recv(timeout), False

    def shutdown(self) -> None:
        self._inner.shutdown()
        super().shutdown()


# accuracy -----------------------------------------------------------------------------------
def test_live_accuracy_matches_the_offline_replay(vehicle_file: str) -> None:
    d = library_drive("wide_lane_change_low_mu")
    messages = messages_of(d)
    run = run_stepped(messages, settings(vehicle_file))
    assert run.exit_code == 0
    assert run.player_frames == len(messages)
    vehicle = vehicle_config_for("wide_lane_change_low_mu")
    offline = replay(messages, TickProcessor(CAN, make_estimator("smo", vehicle), rate=100.0,
                                             minimum_speed=vehicle.observer.minimum_speed))
    expected = score_trace(offline.drive, offline.trace, "smo")
    assert run.score is not None
    # the same frames and ticks as the replay, on the live loop's path: measured 0.152 deg live
    # and 0.126 replayed (0.157 / 0.168 with the friction started at 1.0); the capture scores
    # the frames, quantized, against the reference frames received before each of them
    assert run.score.rear_slip_rms_deg == pytest.approx(expected.rear_slip_rms_deg, abs=0.04)
    assert run.score.rear_slip_rms_deg < 0.4
    assert run.daemon.bus.counters.send_dropped == 0
    assert run.daemon.overruns == 0
    t, valid, _ = status(run)
    duration = d.time[-1] - d.time[0]
    assert len(t) == run.daemon.ticks + 1  # one estimate frame per tick, and the last one
    assert run.daemon.ticks == pytest.approx(100 * (duration + 0.3), abs=2)
    assert np.allclose(np.diff(t), PERIOD)
    assert valid[(t > 0.5) & (t < t[-1] - 0.5)].all()


def test_real_time_harness_runs_the_same_loop(vehicle_file: str,
                                              sensor_offset_3s: list[can.Message]) -> None:
    """run_virtual (the demo's harness) in real time: behaviour only, no rates."""
    run = run_virtual(sensor_offset_3s, settings(vehicle_file), install_signals=False)
    assert run.exit_code == 0
    assert run.player_frames == len(sensor_offset_3s)
    t, valid, _ = status(run)
    assert len(t) > 10 and valid.any()
    assert ESTIMATE.decode(bytes(outputs(run)[-1].data))["EstimateValid"] == 0  # the last one
    assert not run.daemon.bus.is_open


# faults ------------------------------------------------------------------------------------
def test_faults_in_a_live_loop(vehicle_file: str) -> None:
    """Stale yaw rate for 1 s, counter jumps, CRC errors, a garbage burst: status and recovery."""
    d = segment("sensor_offset", 2.0, 8.0)
    messages = []
    crc_errors = 0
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
            crc_errors += 1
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
    # 29-bit look-alikes of the steering frame (ID 0x000000C5, 90 deg, valid E2E) at 5.6 s
    lookalikes = [can.Message(timestamp=m.timestamp + 0.001, arbitration_id=0xC5, data=m.data,
                              is_extended_id=True)
                  for m in messages_of(_steering_90_deg(d), references=False)
                  if m.arbitration_id == 0xC5 and 5.6 <= m.timestamp < 5.8]
    messages.extend(lookalikes)
    messages.sort(key=lambda m: m.timestamp)
    run = run_stepped(messages, settings(vehicle_file))
    assert run.exit_code == 0
    t, valid, fault = status(run)
    assert valid[(t > 0.5) & (t < 1.5)].all()
    # the last yaw frame at 1.49 s (+-0.5 ms of the drive's timestamp jitter: frames go out at
    # the rows' own times), stale after 4 periods: from the tick at 1.53 or 1.54 s until the
    # frames are back at 2.50 s (the decoder takes a frame or two to trust them again)
    stale = (t > 1.545) & (t < 2.505)
    assert fault[stale].all() and not valid[stale].any()
    assert not fault[(t > 0.5) & (t < 1.525)].any()
    # recovered by itself: the inputs at once, the estimate when the estimator trusts
    # itself again after the gap (its own rule, tested with the estimators)
    assert not fault[(t > 2.55) & (t < 2.95)].any()
    assert valid[(t > 2.5) & (t < 4.0)].any()
    rejects = run.daemon.processor.decoder.counters.rejects
    assert rejects["counter"] >= 1
    assert rejects["crc"] == crc_errors == 20  # 20 frames of 10 ms
    # the garbage was ignored by the decoder (no kernel filters on the virtual bus)
    assert not fault[(t > 4.3) & (t < 5.9)].any()
    assert run.daemon.processor.decoder.counters.ignored >= 400
    assert run.daemon.processor.decoder.counters.lookalikes == len(lookalikes)
    assert 19 <= len(lookalikes) <= 21  # 0.2 s of 10 ms frames at the rows' jittered times
    steering = run.drive.steering_wheel_angle[(t > 5.6) & (t < 5.8)]
    assert np.abs(steering).max() < math.radians(45)  # the look-alikes never took over
    assert run.daemon.overruns == 0
    assert run.daemon.bus.counters.error_frames == {"error-passive": 1}
    assert run.daemon.bus.state == "error-passive"
    assert run.daemon.bus.counters.frames_in == len(messages)


def _steering_90_deg(d: Drive) -> Drive:
    out = d.rows(np.ones(len(d), dtype=bool))
    out.steering_wheel_angle = np.full(len(d), math.radians(90.0))
    return out


class SlowBus(WrappedBus):
    """Sending the n-th SMO_Estimate frame takes ``costs[n]`` seconds of the fake clock."""

    def __init__(self, clock: FakeClock, costs: dict[int, float], **kwargs: object) -> None:
        super().__init__(**kwargs)
        self.clock = clock
        self.costs = costs
        self.sends = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == ESTIMATE.frame_id:
            self.clock.advance(self.costs.get(self.sends, 0.0))
            self.sends += 1
        super().send(msg, timeout)


def test_an_overrun_is_counted_and_never_caught_up_by_a_burst(
    vehicle_file: str, sensor_offset_3s: list[can.Message]
) -> None:
    clock = FakeClock()
    start = clock.now
    # tick 100 takes 15 ms (late by 5 ms: the grid is kept), tick 200 25 ms (a whole
    # period lost: the grid restarts at its end); ticks 250-279 take 12 ms each
    costs = {100: 0.015, 200: 0.025, **dict.fromkeys(range(250, 280), 0.012)}
    notifier = RecordingNotifier(clock, watchdog_usec=200_000)
    run = run_stepped(sensor_offset_3s, settings(vehicle_file, record_ticks=400), clock=clock,
                      notifier=notifier,
                      bus_factory=lambda **kw: SlowBus(clock, costs, **kw))
    assert run.exit_code == 0
    ticks = run.daemon.ticks
    assert ticks > 300
    starts = np.array(run.daemon.tick_starts[:ticks]) - start
    gaps = np.round(np.diff(starts) * 1e3, 6)  # ms
    assert set(gaps[:100]) == {10.0}
    assert list(gaps[100:102]) == [15.0, 5.0]  # the late tick, then back on the grid
    assert set(gaps[102:200]) == {10.0}
    assert list(gaps[200:202]) == [25.0, 10.0]  # no tick for the lost slots, then 10 ms again
    assert starts[201] == pytest.approx(2.025, abs=1e-9)  # the restarted grid
    assert starts[202] == pytest.approx(2.035, abs=1e-9)
    slow = gaps[250:280]
    assert min(slow) >= 10.0  # late ticks back to back at worst, never faster than the period
    assert set(gaps[285:]) == {10.0}
    # every slow tick is an overrun: 1 + 1 + 30
    assert run.daemon.overruns == 32
    assert run.daemon.health().overruns == 32
    # WATCHDOG=1 every 0.1 s, but not from a late tick
    pings = np.array([t for t, text in notifier.sent if text == "WATCHDOG=1"]) - start
    assert not any((pings > starts[250] + 1e-9) & (pings < starts[280] - 1e-9))
    gaps = np.diff(pings)
    assert 0.36 < max(gaps) < 0.1 + 0.02 + 30 * 0.012  # the slow ticks' silence
    assert sorted(gaps)[-2] < 0.1 + 0.02  # every 0.1 s otherwise


class FlakyBus(WrappedBus):
    """Sends fail with ENOBUFS between two times of the fake clock."""

    def __init__(self, clock: FakeClock, fail_from: float, fail_until: float,
                 **kwargs: object) -> None:
        super().__init__(**kwargs)
        self.clock = clock
        self._fail = (fail_from, fail_until)
        self.failures: list[float] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self._fail[0] <= self.clock() < self._fail[1]:
            self.failures.append(self.clock())
            raise can.CanOperationError("Failed to transmit: No buffer space available", 105)
        super().send(msg, timeout)


def test_send_buffer_full_drops_frames_without_blocking_the_loop(
    vehicle_file: str, sensor_offset_3s: list[can.Message]
) -> None:
    clock = FakeClock()
    fail_from, fail_until = clock.now + 1.0, clock.now + 2.0
    buses: list[FlakyBus] = []

    def factory(**kwargs: object) -> can.BusABC:
        buses.append(FlakyBus(clock, fail_from, fail_until, **kwargs))
        return buses[-1]

    run = run_stepped(sensor_offset_3s, settings(vehicle_file), clock=clock, bus_factory=factory)
    assert run.exit_code == 0
    failures = np.array(buses[0].failures)
    tries = np.diff(failures)
    # backed off: 10 ms doubling to 0.5 s (rounded up to the 10 ms ticks), far fewer tries
    # than the 100 ticks of the window
    assert tries[0] == pytest.approx(0.01, abs=1e-6)
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(tries))
    assert max(tries) <= 0.5 + PERIOD + 1e-6
    assert 5 <= len(failures) <= 10
    counters = run.daemon.bus.counters
    produced = run.daemon.processor.counters.frames_out + 3  # + the three final frames
    assert counters.frames_out + counters.send_dropped == produced  # each sent or counted
    assert counters.send_dropped >= 100  # the whole window (and the backoff after it)
    assert run.daemon.overruns == 0
    assert run.daemon.ticks == pytest.approx(100 * 3.3, abs=2)  # the loop never waited
    t = np.array([m.timestamp for m in outputs(run)]) - (fail_from - 1.0)
    assert not any((t >= 1.0) & (t < 2.0))
    after = t[t >= 2.0]
    assert after[0] < 2.0 + 0.5 + PERIOD  # sending again within the last backoff
    assert np.allclose(np.diff(after), PERIOD)  # then every tick


def test_bus_lost_is_reopened_with_backoff(vehicle_file: str,
                                          sensor_offset_3s: list[can.Message]) -> None:
    clock = FakeClock()
    down_at = clock.now + 1.0
    calls: list[float] = []

    def factory(**kwargs: object) -> can.BusABC:
        calls.append(clock())
        if 2 <= len(calls) <= 3:
            raise can.CanInterfaceNotImplementedError("No such device (ENODEV)")
        bus = can.Bus(**kwargs)  # type: ignore[arg-type]
        if len(calls) == 1:  # the first bus goes down after 1 s
            real_recv = bus.recv

            def recv(timeout: float | None = None) -> can.Message | None:
                if clock() >= down_at:
                    raise can.CanOperationError("Error receiving: Network is down", 100)
                return real_recv(timeout)

            bus.recv = recv  # type: ignore[method-assign]
        return bus

    run = run_stepped(sensor_offset_3s, settings(vehicle_file), clock=clock, bus_factory=factory)
    assert run.exit_code == 0
    assert len(calls) == 4
    gaps = np.diff(calls[1:])
    assert calls[1] - down_at == pytest.approx(0.1, abs=PERIOD + 1e-6)
    assert list(np.round(gaps, 6)) == pytest.approx([0.1, 0.2], abs=PERIOD + 1e-6)  # grows
    assert run.daemon.bus.counters.receive_errors == 1
    assert run.daemon.bus.counters.reopens == 3
    t, valid, _ = status(run)
    down = (t >= 1.0) & (t < 1.0 + 0.1 + 0.1 + 0.2)
    assert not down.any()  # nothing sent while the bus was closed
    fault = status(run)[2]
    assert not fault[(t > 1.45) & (t < 3.0)].any()  # inputs again (the frames end at 3 s)
    assert valid[t > 1.45].any()
    assert run.daemon.ticks == pytest.approx(100 * 3.3, abs=2)  # ticking all along


def test_a_close_or_reopen_stuck_in_the_kernel_does_not_stop_the_loop(
    vehicle_file: str, sensor_offset_3s: list[can.Message]
) -> None:
    """Closing and binding a CAN_RAW socket wait for the kernel's RTNL lock, which an
    interface's removal holds for seconds: both happen off the loop's thread."""
    clock = FakeClock()
    down_at = clock.now + 1.0
    kernel = threading.Event()  # the RTNL lock, released at 2 s
    calls: list[float] = []
    in_loop_thread: list[str] = []

    def rtnl(what: str) -> None:
        if threading.current_thread() is threading.main_thread():
            in_loop_thread.append(what)  # the loop would stand still here
        else:
            kernel.wait(10.0)

    class StuckBus(WrappedBus):
        def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
            if clock() >= down_at:
                raise can.CanOperationError("Error receiving: Network is down", 100)
            return super()._recv_internal(timeout)

        def shutdown(self) -> None:
            rtnl("close")
            super().shutdown()

    def factory(**kwargs: object) -> can.BusABC:
        calls.append(clock())
        if len(calls) == 1:
            return StuckBus(**kwargs)
        rtnl("open")
        return can.Bus(**kwargs)  # type: ignore[arg-type]

    def release(daemon: Daemon) -> None:
        kernel.set()
        assert daemon.bus.wait_for_open(10.0)

    run = run_stepped(sensor_offset_3s, settings(vehicle_file), clock=clock, bus_factory=factory,
                      settle_reopens=False, actions=[(2.0, release)])
    assert run.exit_code == 0
    assert in_loop_thread == []
    assert len(calls) == 2 and calls[1] - down_at == pytest.approx(0.1, abs=1e-6)
    assert run.daemon.bus.counters.reopens == 1  # one attempt, stuck until 2 s
    assert run.daemon.ticks == pytest.approx(100 * 3.3, abs=2)  # the loop went on
    t, _, fault = status(run)
    assert not any((t >= 1.0) & (t < 2.0))
    assert t[t >= 2.0][0] == pytest.approx(2.0, abs=PERIOD + 1e-6)  # adopted at once
    assert not fault[(t >= 2.1) & (t < 3.0)].any()  # the inputs are back at once


def test_a_socketcan_reopen_waits_for_the_interface_to_exist() -> None:
    """No socket (whose setsockopt would wait for the kernel's RTNL lock holding the GIL)
    while the interface is gone: the attempt fails at once, with the backoff."""
    clock = FakeClock()
    calls: list[dict[str, object]] = []

    def factory(**kwargs: object) -> can.BusABC:
        calls.append(kwargs)
        return can.Bus(interface="virtual", channel=virtual_channel())

    manager = BusManager("socketcan", "smo-can-gone0", [0xC5], EventLog(clock=clock),
                         factory=factory, clock=clock)
    for _ in range(40):  # 0.4 s of ticks: attempts at 0, 0.1, 0.3 s (backoff 0.1, 0.2, 0.4)
        manager.maintain()
        clock.advance(PERIOD)
    assert calls == [] and not manager.is_open and not manager.reopening
    assert manager.counters.reopens == 3
    present = BusManager("socketcan", "lo", [0xC5], EventLog(clock=clock), factory=factory,
                         clock=clock)
    present.maintain()  # an interface that exists: tried (in the background)
    assert present.wait_for_open(10.0)
    present.maintain()
    assert len(calls) == 1 and calls[0]["channel"] == "lo" and present.is_open
    present.close()


@pytest.mark.parametrize(("error", "hint"), [
    (errno.EAFNOSUPPORT, "hint=\"this kernel has no SocketCAN (AF_CAN): modprobe can_raw"),
    (errno.ENODEV, "hint=\"no network interface can0: ip link add dev can0 type vcan"),
    (errno.ENETDOWN, "hint=\"can0 is down: ip link set up can0\""),
])
def test_a_bus_that_does_not_open_says_what_to_do(
        error: int, hint: str, caplog: pytest.LogCaptureFixture) -> None:
    """The kernel's errno text alone ("[Errno 97] Address family not supported by
    protocol") names neither the module to load nor the interface to create."""
    def factory(**kwargs: object) -> can.BusABC:
        raise OSError(error, os.strerror(error))

    caplog.set_level(logging.ERROR)
    clock = FakeClock()
    manager = BusManager("socketcan", "can0", [0xC5], EventLog(clock=clock), factory=factory,
                         clock=clock, background_reopen=False)
    assert not manager.open()
    assert "event=bus_open_failed" in caplog.text and hint in caplog.text, caplog.text
    other = BusManager("virtual", "can0", [0xC5], EventLog(clock=clock), factory=factory,
                       clock=clock, background_reopen=False)
    caplog.clear()
    assert not other.open()
    assert "event=bus_open_failed" in caplog.text and "hint=" not in caplog.text


def input_frames(messages: list[can.Message]) -> list[can.Message]:
    """The first 400 frames of the default DBC's input IDs (a backlog bus cycles them)."""
    input_ids = set(InputDecoder(CAN).input_ids)
    return [m for m in messages if m.arbitration_id in input_ids][:400]


class BacklogBus(can.BusABC):
    """A bus that always has a frame ready, each read costing ``cost`` of the fake clock (a
    machine that reads no faster than the frames come)."""

    def __init__(self, frames: list[can.Message], clock: FakeClock, cost: float,
                 age: float | None = None, **kwargs: object) -> None:
        self._frames = itertools.cycle(frames)
        self._clock = clock
        self._cost = cost
        self._age = age
        """Each frame's age [s] when read: its timestamp that much before the wall clock."""
        self.reads = 0
        self.channel_info = "backlog"
        super().__init__(channel=kwargs.get("channel"))

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self._clock.advance(self._cost)
        self.reads += 1
        message = next(self._frames)
        if self._age is not None:  # a copy: the frames are a shared fixture's
            message = can.Message(arbitration_id=message.arbitration_id, data=message.data,
                                  is_extended_id=False,
                                  timestamp=WALL_START + self._clock() - self._age)
        return message, False


def test_a_backlog_is_read_over_several_ticks_not_in_one(
        vehicle_file: str, sensor_offset_3s: list[can.Message],
        caplog: pytest.LogCaptureFixture) -> None:
    """Frames arriving as fast as they are read once held a drain for 5 s in the emulated
    VM: a drain reads for 2 periods at most, the rest waits in the socket's buffer."""
    clock = FakeClock()
    buses: list[BacklogBus] = []
    frames = input_frames(sensor_offset_3s)

    def factory(**kwargs: object) -> can.BusABC:
        buses.append(BacklogBus(frames, clock, 0.001, **kwargs))
        return buses[0]

    caplog.set_level(logging.WARNING)
    daemon = Daemon(settings(vehicle_file), bus_factory=factory, clock=clock)
    assert daemon.bus.open()
    costs, reads = [], []
    for _ in range(20):
        start, before = clock(), buses[0].reads
        daemon.tick()
        costs.append(clock() - start)
        reads.append(buses[0].reads - before)
    # 1 ms a frame against 2 periods (20 ms), the clock looked at every 8 frames: 24 a tick
    assert max(costs) <= 2 * PERIOD + 8 * 0.001
    assert reads == [24] * 20
    assert daemon.bus.counters.drain_limited == 20
    assert daemon.bus.counters.frames_in == 480
    assert daemon.processor.decoder.counters.accepted == 480  # every frame read decoded
    assert "event=drain_limited channel=" in caplog.text and "limit=time frames=24" in caplog.text
    assert daemon.health().fields()["lag_p99_ms"] == "-"  # no kernel timestamps on "virtual"
    daemon.bus.close()


@pytest.mark.parametrize("age", [0.002, 0.3])
def test_a_loop_behind_the_bus_reports_its_lag_and_flags_the_estimate_invalid(
        vehicle_file: str, sensor_offset_3s: list[can.Message], age: float) -> None:
    """SocketCAN stamps each frame in the kernel: the newest frame's age when a drain ends is
    reported, and a frame read late counts from when it came (the estimate invalid)."""
    clock = FakeClock()
    frames = input_frames(sensor_offset_3s)

    def factory(**kwargs: object) -> can.BusABC:
        return BacklogBus(frames, clock, 0.001, age, **kwargs)

    daemon = Daemon(settings(vehicle_file, interface="socketcan", channel="vcan-fake"),
                    bus_factory=factory, clock=clock,
                    wall_clock=lambda: WALL_START + clock())
    assert daemon.bus.open()
    for _ in range(5):
        daemon.tick()
    assert daemon.health().fields()["lag_p99_ms"] == f"{age * 1e3:.1f}"
    # a frame's time is the kernel's: 0.3 s behind the bus, every input is stale (4 periods)
    counters = daemon.processor.counters
    if age < 0.01:
        assert (counters.estimator_steps, counters.input_fault_ticks) == (5, 0)
    else:
        assert (counters.estimator_steps, counters.input_fault_ticks) == (0, 5)
        assert daemon.health().fields()["stale"] != "-"
    daemon.bus.close()


# signals -----------------------------------------------------------------------------------
def test_sigterm_stops_within_a_tick_and_sends_a_last_invalid_frame(vehicle_file: str) -> None:
    seen: dict[str, float] = {}

    def terminate(daemon: Daemon) -> None:
        seen["at"] = daemon.clock()
        seen["ticks"] = daemon.ticks
        os.kill(os.getpid(), signal.SIGTERM)

    messages = messages_of(segment("sensor_offset", 2.0, 6.0), references=False)
    previous = signal.getsignal(signal.SIGTERM)
    run = run_stepped(messages, settings(vehicle_file), actions=[(1.5, terminate)])
    assert signal.getsignal(signal.SIGTERM) is previous  # the harness restored it
    assert run.exit_code == 0
    frames = outputs(run)
    assert ESTIMATE.decode(bytes(frames[-1].data))["EstimateValid"] == 0
    assert ESTIMATE.decode(bytes(frames[-2].data))["EstimateValid"] == 1
    assert run.daemon.ticks == seen["ticks"]  # no tick after the signal
    assert frames[-1].timestamp - seen["at"] < PERIOD
    assert run.player_frames < 0.6 * len(messages)
    assert not run.daemon.bus.is_open


def _can_config_copy(directory: Path) -> Path:
    path = directory / "can.toml"
    dbc = default_can_config_path().parent / "smo_can.dbc"
    path.write_text(default_can_config_path().read_text().replace(
        'dbc = "smo_can.dbc"', f'dbc = "{dbc.as_posix()}"'))
    return path


def test_sighup_reloads_the_tuning_and_keeps_the_observer_state(
    vehicle_file: str, tmp_path: Path
) -> None:
    path = tmp_path / "v.toml"
    path.write_text(Path(vehicle_file).read_text())
    seen: dict[str, object] = {}

    def retune(daemon: Daemon) -> None:
        seen["before"] = daemon.estimator
        path.write_text(Path(vehicle_file).read_text() + "[observer]\nadaptation_rate = 2.0\n")
        os.kill(os.getpid(), signal.SIGHUP)

    def broken(daemon: Daemon) -> None:
        seen["after_retune"] = daemon.estimator
        seen["stiffness"] = daemon.estimator.front_cornering_stiffness  # type: ignore[attr-defined]
        path.write_text("[vehicle]\nmass = -1\n")
        os.kill(os.getpid(), signal.SIGHUP)

    run = run_stepped(messages_of(segment("wide_lane_change_low_mu", 3.0, 7.0)),
                      settings(str(path)), actions=[(2.0, retune), (3.0, broken)])
    assert run.exit_code == 0
    after = seen["after_retune"]
    assert after is not seen["before"]
    assert after.config.observer.adaptation_rate == 2.0  # type: ignore[attr-defined]
    assert run.daemon.estimator is after  # the broken file was refused, the old one kept
    assert (run.daemon.reloads, run.daemon.reload_failures) == (1, 1)
    assert "mass" in (run.daemon.last_reload_error or "")
    t, valid, _ = status(run)
    assert valid[(t > 1.9) & (t < 3.9)].all()  # no invalid gap across the reloads
    assert np.allclose(np.diff(t), PERIOD)  # and no missing tick


def _non_utf8_vehicle(vehicle: Path, config: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    vehicle.write_bytes(vehicle.read_bytes().replace(b'name = "', b'name = "\xff\xfe'))


def _can_is_5(vehicle: Path, config: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = re.sub(r"^\[can\]\n(?:[^\[].*\n|\n)*", "", config.read_text(), flags=re.M)
    config.write_text("can = 5\n" + text)


def _loader_raises(vehicle: Path, config: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def load_can(path: object) -> object:
        raise TypeError("'int' object is not subscriptable")

    monkeypatch.setattr(loop, "load_can", load_can)


def _estimator_raises(vehicle: Path, config: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def make_estimator(name: str, vehicle: object) -> object:
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(loop, "make_estimator", make_estimator)


BREAKAGES = {"non-UTF-8 vehicle TOML": _non_utf8_vehicle, "can = 5": _can_is_5,
             "a loader raising TypeError": _loader_raises,
             "the estimator raising ZeroDivisionError": _estimator_raises}


@pytest.mark.parametrize("breakage", list(BREAKAGES))
def test_a_reload_that_fails_never_stops_the_daemon(
    breakage: str, vehicle_file: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    sensor_offset_3s: list[can.Message],
) -> None:
    vehicle = tmp_path / "v.toml"
    vehicle.write_text(Path(vehicle_file).read_text())
    config = _can_config_copy(tmp_path)
    seen: dict[str, object] = {}

    def hup(daemon: Daemon) -> None:
        seen["estimator"], seen["processor"] = daemon.estimator, daemon.processor
        BREAKAGES[breakage](vehicle, config, monkeypatch)
        os.kill(os.getpid(), signal.SIGHUP)

    run = run_stepped(sensor_offset_3s, settings(str(vehicle), config=str(config)),
                      actions=[(1.0, hup)])
    assert run.exit_code == 0
    daemon = run.daemon
    assert (daemon.reloads, daemon.reload_failures) == (0, 1)
    assert daemon.estimator is seen["estimator"] and daemon.processor is seen["processor"]
    assert daemon.last_reload_error
    if breakage == "non-UTF-8 vehicle TOML":
        assert "v.toml" in daemon.last_reload_error and "UTF-8" in daemon.last_reload_error
    t, valid, _ = status(run)
    assert valid[(t > 0.5) & (t < 3.0)].all() and np.allclose(np.diff(t), PERIOD)
    assert daemon.health().fields()["reload_failures"] == "1"


def test_a_slow_reload_keeps_every_tick_and_is_swapped_in_between_two_ticks(
    vehicle_file: str, monkeypatch: pytest.MonkeyPatch, sensor_offset_3s: list[can.Message]
) -> None:
    """The files are loaded by a worker thread: a parse that takes 1 s stops no frame."""
    gate = threading.Event()
    real_load_can = loop.load_can
    seen: dict[str, object] = {}

    def slow_load_can(path: str | None) -> object:
        assert gate.wait(60.0)
        return real_load_can(path)

    def hup(daemon: Daemon) -> None:
        seen["processor"] = daemon.processor
        monkeypatch.setattr(loop, "load_can", slow_load_can)
        os.kill(os.getpid(), signal.SIGHUP)

    def release(daemon: Daemon) -> None:
        seen["in_progress"] = daemon.reload_in_progress
        seen["swapped_before"] = daemon.processor is not seen["processor"]
        gate.set()
        assert daemon.wait_for_reload(60.0)
        seen["ticks"] = daemon.ticks

    clock = FakeClock()
    notifier = RecordingNotifier(clock)
    run = run_stepped(sensor_offset_3s, settings(vehicle_file), settle_reloads=False,
                      actions=[(1.0, hup), (2.0, release)], clock=clock, notifier=notifier)
    assert run.exit_code == 0
    # RELOADING=1 at the first tick after the SIGHUP, READY=1 again at the first tick after
    # the load finished
    origin = min(m.timestamp for m in run.captured)
    kinds = [(round(t - origin, 6), text.split("=")[0]) for t, text in notifier.sent
             if text.startswith(("READY", "RELOADING"))]
    assert kinds == [(0.0, "READY"), (1.0, "RELOADING"), (2.0, "READY")]
    assert "\nMONOTONIC_USEC=" in next(text for _, text in notifier.sent
                                         if text.startswith("RELOADING"))
    assert seen["in_progress"] and not seen["swapped_before"]
    daemon = run.daemon
    assert daemon.reloads == 1 and daemon.processor is not seen["processor"]
    t, valid, _ = status(run)
    loading = (t > 1.0) & (t < 2.0)
    assert loading.sum() == 100 and valid[loading].all()  # every tick while loading
    assert valid[(t > 0.5) & (t < 3.0)].all() and np.allclose(np.diff(t), PERIOD)
    assert daemon.overruns == 0


def test_a_reload_leaves_no_old_configuration_behind(
    vehicle_file: str, sensor_offset_3s: list[can.Message]
) -> None:
    """The reload freezes what is alive when it ends (gc.freeze: later collections skip it),
    the old configuration included; it is freed by reference counting after the swap only
    while it holds no reference cycle (a collection to free one cost 160 ms in the tick with
    a 10,000-message DBC, tools/bench_daemon.py): the old processor, decoder, CAN config and
    DBC must be gone after a reload."""
    old: dict[str, weakref.ref[object]] = {}

    def hup(daemon: Daemon) -> None:
        old["processor"] = weakref.ref(daemon.processor)
        old["decoder"] = weakref.ref(daemon.processor.decoder)
        old["config"] = weakref.ref(daemon.can_config)
        old["database"] = weakref.ref(daemon.can_config.database)
        os.kill(os.getpid(), signal.SIGHUP)

    try:
        run = run_stepped(sensor_offset_3s, settings(vehicle_file), settle_reloads=False,
                          actions=[(1.0, hup), (1.5, lambda d: d.wait_for_reload(60.0))])
        assert run.exit_code == 0 and run.daemon.reloads == 1
        del run
        assert {name: ref() is None for name, ref in old.items()} == dict.fromkeys(old, True)
    finally:
        gc.unfreeze()  # (the test process's other objects back to the collector)


def test_reload_in_the_calling_thread(vehicle_file: str, tmp_path: Path) -> None:
    vehicle = tmp_path / "v.toml"
    vehicle.write_text(Path(vehicle_file).read_text())
    clock = FakeClock()
    notifier = RecordingNotifier(clock)
    daemon = Daemon(settings(str(vehicle)), clock=clock, notifier=notifier)
    estimator = daemon.estimator
    vehicle.write_bytes(b"[vehicle]\nname = \"\xff\"\n")
    assert not daemon.reload()
    assert daemon.estimator is estimator and daemon.reload_failures == 1
    vehicle.write_text(Path(vehicle_file).read_text())
    assert daemon.reload()
    assert daemon.estimator is estimator and daemon.reloads == 1  # same vehicle: all kept
    assert [text.split("\n")[0] for _, text in notifier.sent] == [
        "RELOADING=1", "READY=1", "RELOADING=1", "READY=1"]


@pytest.mark.parametrize("breakage", ["non-UTF-8 vehicle TOML", "can = 5", "mass = 1"])
def test_config_errors_at_start_up_exit_3_without_a_traceback(
    breakage: str, vehicle_file: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    vehicle = tmp_path / "v.toml"
    vehicle.write_text(Path(vehicle_file).read_text())
    config = _can_config_copy(tmp_path)
    if breakage == "mass = 1":
        vehicle.write_text("[vehicle]\nmass = 1\n")
    else:
        BREAKAGES[breakage](vehicle, config, monkeypatch)
    code = main(["run", "--interface", "virtual", "--channel", virtual_channel(),
                 "--vehicle", str(vehicle), "--config", str(config)])
    assert code == EXIT_CONFIG
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--rate", "5000"], ["--rate", "nan"],
                                  ["--health-interval", "nan"], ["--health-interval", "-1"],
                                  ["--health-interval", "0"], ["--health-interval", "inf"]])
def test_run_s_bad_numbers_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    """README: a bad command line exits 2 (--rate 5000 exited 3; --health-interval nan never
    logged a health line and -1 logged one every tick)."""
    codes: list[int] = []
    thread = threading.Thread(target=lambda: codes.append(main(
        ["run", "--interface", "virtual", "--channel", virtual_channel(), *argv])), daemon=True)
    thread.start()
    thread.join(60.0)  # the daemon started would run on: fail, never hang
    assert codes == [EXIT_USAGE]
    assert f"argument {argv[0]}: '{argv[1]}': expected" in capsys.readouterr().err


def test_config_errors_exit_with_distinct_codes(tmp_path: Path) -> None:
    assert main(["run", "--interface", "virtual", "--config", str(tmp_path / "none.toml")]) \
        == EXIT_CONFIG
    assert main(["run", "--interface", "virtual", "--rate", "0"]) == EXIT_USAGE  # README: 2
    assert main(["run", "--interface", "no-such-interface", "--channel", "x"]) == EXIT_BUS


# health and sd_notify ----------------------------------------------------------------------
def test_health_is_kept_as_numbers_and_formatted_for_status_and_log(
    vehicle_file: str, sensor_offset_3s: list[can.Message]
) -> None:
    clock = FakeClock()
    notifier = RecordingNotifier(clock)
    run = run_stepped(sensor_offset_3s, settings(vehicle_file), clock=clock, notifier=notifier)
    health = run.daemon.health()
    assert isinstance(health, Health)
    assert health.ticks == run.daemon.ticks and isinstance(health.cost_p99, float)
    assert health.frames_in == len(sensor_offset_3s) and health.rejects == {}
    fields = health.fields()
    assert fields["ticks"] == str(health.ticks) and fields["rejects"] == "0"
    assert fields["bus"] == "closed/unknown"
    assert fields["stale"] == "steering_wheel_angle,yaw_rate,lateral_acceleration," \
        "longitudinal_acceleration,vehicle_speed"  # 0.3 s after the last frame
    assert health.status_text().startswith(f"ticks={health.ticks} overruns=0 in=")
    statuses = [(t, text) for t, text in notifier.sent
                if text.startswith("STATUS=") and not text.startswith("READY")]
    assert len(statuses) == 3  # one per health_interval (1 s) of the 3.3 s run
    assert [text.split()[0] for _, text in statuses] == [
        "STATUS=ticks=101", "STATUS=ticks=201", "STATUS=ticks=301"]


def test_sd_notify_ready_watchdog_status_stopping_on_a_real_socket(
    vehicle_file: str, tmp_path: Path
) -> None:
    messages = messages_of(segment("sensor_offset", 2.0, 4.5), references=False)
    for address in (str(tmp_path / "notify"), "@smo-can-test-" + str(os.getpid())):
        server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        server.bind(address if not address.startswith("@") else "\0" + address[1:])
        server.settimeout(0.2)
        stop = threading.Event()
        texts: list[str] = []

        def listen(server: socket.socket = server, texts: list[str] = texts,
                   stop: threading.Event = stop) -> None:
            while not stop.is_set():
                try:
                    texts.append(server.recv(4096).decode())
                except TimeoutError:
                    continue

        thread = threading.Thread(target=listen, daemon=True)
        thread.start()
        clock = FakeClock()
        notifier = SystemdNotifier({"NOTIFY_SOCKET": address, "WATCHDOG_USEC": "400000"})
        assert notifier.watchdog_interval == 0.4
        run = run_stepped(messages, settings(vehicle_file), notifier=notifier, clock=clock)
        stop.set()
        thread.join()
        server.setblocking(False)
        while True:  # what the listener had not read yet
            try:
                texts.append(server.recv(4096).decode())
            except BlockingIOError:
                break
        server.close()
        assert run.exit_code == 0
        assert notifier.failures == 0
        assert texts[0].startswith("READY=1\nSTATUS=ticks=1 ")
        assert texts[-1] == "STOPPING=1"
        # every 0.2 s (half of WATCHDOG_USEC) of the loop's clock: the first tick, then
        # every 20th (21st where the float sum of the 10 ms steps falls short of 0.2 s)
        pings = texts.count("WATCHDOG=1")
        duration = run.daemon.ticks * PERIOD
        assert duration / 0.21 <= pings <= duration / 0.2 + 1
        assert sum(text.startswith("STATUS=ticks=") for text in texts[1:-1]) == 2  # 1 s, 2 s


def test_notifier_without_socket_is_a_no_op() -> None:
    notifier = SystemdNotifier({})
    assert not notifier.enabled
    assert not notifier.ready("x")
    assert notifier.watchdog_interval is None
    assert SystemdNotifier({"WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"}).watchdog_interval \
        is None


def test_error_frames_are_classified() -> None:
    assert classify_error_frame(0x40, b"\0" * 8) == ("bus-off", "bus-off")
    assert classify_error_frame(0x04, bytes([0, 0x20, 0, 0, 0, 0, 0, 0])) == (
        "error-passive", "error-passive")
    assert classify_error_frame(0x04, bytes([0, 0x08, 0, 0, 0, 0, 0, 0])) == (
        "error-warning", "error-warning")
    assert classify_error_frame(0x100, b"\0" * 8) == ("restarted", "error-active")
    assert classify_error_frame(0x08, b"\0" * 8)[0] == "protocol"
    assert math.isfinite(1.0)


# estimator state: reload and restart -------------------------------------------------------
LANE_CHANGE = "wide_lane_change_low_mu"
DAY = 86400.0


def named(lines: list[str], event: str) -> list[str]:
    return [line for line in lines if line.startswith(f"event={event} ")]


def smo(daemon: Daemon) -> EstimatorBase:
    estimator = daemon.estimator
    assert isinstance(estimator, EstimatorBase) and estimator.name == "smo"
    return estimator


def fresh_learned(vehicle_file: str) -> LearnedState:
    estimator = make_estimator("smo", load_vehicle(vehicle_file))
    assert isinstance(estimator, EstimatorBase)
    return estimator.learned()


def load(path: Path, vehicle_file: str) -> LearnedState:
    estimator = make_estimator("smo", load_vehicle(vehicle_file))
    assert isinstance(estimator, EstimatorBase)
    return load_state_file(path, estimator.learned(), estimator.learned_bounds(),
                           now=time.time())[0]


def heavier(text: str) -> str:
    """The vehicle TOML of another car: 10% more mass."""
    return re.sub(r"^mass = ([0-9.e+]+)", lambda m: f"mass = {float(m.group(1)) * 1.1!r}",
                  text, count=1, flags=re.M)


def test_reload_keeps_carries_or_resets_the_estimator_state(
    vehicle_file: str, tmp_path: Path, events_logged: list[str]
) -> None:
    vehicle = tmp_path / "v.toml"
    base = Path(vehicle_file).read_text()
    vehicle.write_text(base)
    daemon = Daemon(settings(str(vehicle)), clock=FakeClock())
    old = smo(daemon)
    for _, sample in itertools.islice(segment(LANE_CHANGE, 3.0, 7.0).samples(), 250):
        old.step(sample, PERIOD)
    before = old.snapshot()
    assert isinstance(before.own, SlidingModeState) and before.own.rear_friction < 0.5
    # the same vehicle file: the estimator itself, its whole state
    assert daemon.reload() and daemon.estimator is old
    # only the tuning: the whole state carried into the new tuning, learned values clamped
    vehicle.write_text(base + "[observer]\nminimum_friction = 0.5\n")
    assert daemon.reload()
    tuned = smo(daemon)
    after = tuned.snapshot()
    assert tuned is not old and tuned.config.observer.minimum_friction == 0.5
    assert isinstance(after.own, SlidingModeState) and after.own.rear_friction == 0.5
    assert after.tuning != before.tuning
    assert same_state(dataclasses.replace(after, tuning=before.tuning, own=dataclasses.replace(
        after.own, front_friction=before.own.front_friction,
        rear_friction=before.own.rear_friction)), before)
    assert after.own.front_friction == max(0.5, before.own.front_friction)
    # another car: a fresh estimator
    vehicle.write_text(heavier(base))
    assert daemon.reload()
    other = smo(daemon)
    assert same_state(other.snapshot(), make_estimator(  # type: ignore[attr-defined]
        "smo", load_vehicle(str(vehicle))).snapshot())
    kept = [re.search(r'observer_state=("[^"]*"|\S+)', line).group(1)  # type: ignore[union-attr]
            for line in named(events_logged, "reloaded")]
    assert kept == ["all", '"all, new tuning"', '"none (vehicle changed)"']
    assert not hasattr(loop, "_copy_state")


def _decoded(run: VirtualRun) -> dict[float, dict[str, object]]:
    """The SMO_Estimate signals by frame time, without alive counter and checksum."""
    out: dict[float, dict[str, object]] = {}
    for m in outputs(run):
        signals = ESTIMATE.decode(bytes(m.data))
        assert isinstance(signals, dict)
        out[round(m.timestamp, 6)] = {k: v for k, v in signals.items()
                                      if k not in ("AliveCounter", "Checksum")}
    return out


def test_a_tuning_reload_on_the_loop_continues_the_estimate_exactly(
    vehicle_file: str, tmp_path: Path
) -> None:
    """SIGHUP mid-maneuver with a tuning the saturating observer does not use: the estimate
    goes on as if nothing happened (the whole state is carried)."""
    path = tmp_path / "v.toml"
    path.write_text(Path(vehicle_file).read_text())

    def retune(daemon: Daemon) -> None:
        path.write_text(Path(vehicle_file).read_text() + "[observer]\nadaptation_rate = 2.0\n")
        os.kill(os.getpid(), signal.SIGHUP)

    messages = messages_of(segment(LANE_CHANGE, 3.0, 6.0))
    plain = run_stepped(messages, settings(str(path)), clock=FakeClock())
    path.write_text(Path(vehicle_file).read_text())
    reloaded = run_stepped(messages, settings(str(path)), clock=FakeClock(),
                           actions=[(1.5, retune)])
    assert reloaded.daemon.reloads == 1 and plain.daemon.reloads == 0
    assert smo(reloaded.daemon).config.observer.adaptation_rate == 2.0
    a, b = _decoded(plain), _decoded(reloaded)
    assert len(a) > 250 and a == b


def test_the_learned_state_survives_a_restart(
    vehicle_file: str, tmp_path: Path, events_logged: list[str]
) -> None:
    path = tmp_path / "vcan0.json"
    messages = messages_of(segment(LANE_CHANGE, 3.0, 7.0))
    first = run_stepped(messages, settings(vehicle_file, state=str(path), state_interval=1.0))
    assert first.exit_code == 0
    ignored = named(events_logged, "state_ignored")
    assert len(ignored) == 1 and 'reason="no state file yet"' in ignored[0]
    learned = smo(first.daemon).learned()
    values = learned.as_dict()
    assert values["front_friction"] < 0.5 and values["rear_friction"] < 0.5  # low mu learned
    assert load(path, vehicle_file).values == learned.values  # written at stop, exactly
    assert sorted(p.name for p in tmp_path.iterdir()) == [  # no temporary left; the lock kept
        "vcan0.json", "vcan0.json.lock"]
    document = json.loads(path.read_text())
    assert document["vehicle"] == LANE_CHANGE and document["version"] == 1
    assert abs(document["saved_at"] - time.time()) < 600.0

    events_logged.clear()
    seen: dict[str, LearnedState] = {}
    second = run_stepped(messages, settings(vehicle_file, state=str(path)),
                         actions=[(0.0, lambda d: seen.update(start=smo(d).learned()))])
    assert second.exit_code == 0
    assert seen["start"].values == learned.values  # resumed, bit for bit
    restored = named(events_logged, "state_restored")
    assert len(restored) == 1 and not named(events_logged, "state_ignored")
    assert f"front_friction={values['front_friction']:.4g}" in restored[0]


def _another_vehicle(path: Path, vehicle_file: str, good: dict[str, object]) -> None:
    other = tmp = path.parent / "other.toml"
    tmp.write_text(heavier(Path(vehicle_file).read_text()))
    estimator = make_estimator("smo", load_vehicle(str(other)))
    assert isinstance(estimator, EstimatorBase)
    write_state_file(path, estimator.learned(), time.time())


def _edited(**changes: object) -> object:
    def edit(path: Path, vehicle_file: str, good: dict[str, object]) -> None:
        document = dict(good)
        learned = dict(document["learned"])  # type: ignore[call-overload]
        for key, value in changes.items():
            if key in learned:
                learned[key] = value
            else:
                document[key] = value
        document["learned"] = learned
        path.write_text(json.dumps(document))
    return edit


def _truncated(path: Path, vehicle_file: str, good: dict[str, object]) -> None:
    path.write_text(json.dumps(good)[:40])


STATE_CASES = {
    "another vehicle": (_another_vehicle, {}, "another vehicle"),
    "another version": (_edited(version=2), {}, "version 2, expected 1"),
    "another estimator": (_edited(estimator="fw"), {}, "'fw' estimator"),
    "stale": (_edited(saved_at=time.time() - 8 * DAY), {}, "stale: saved 8.0 days ago"),
    "older than --state-max-age": (_edited(saved_at=time.time() - 2 * DAY),
                                   {"state_max_age": DAY}, "stale: saved 2.0 days ago"),
    "out of bounds": (_edited(rear_friction=2.0), {}, "rear_friction = 2.0 outside"),
    "non-finite": (_edited(front_stiffness_factor=math.nan), {}, "is not finite"),
    "unreadable JSON": (_truncated, {}, "not JSON"),
    "a yaw-rate offset beyond its physical range": (
        _edited(yaw_rate_offset=1e308), {}, "yaw_rate_offset = 1e+308 outside its physical range"),
    "an integer too large for a float": (_edited(front_friction=10**400), {},
                                         "front_friction = an integer of 1329 bits, too large"),
    "a saved_at too large for a float": (_edited(saved_at=10**400), {},
                                         "saved_at = an integer of 1329 bits is not a time"),
}


@pytest.mark.parametrize("case", list(STATE_CASES))
def test_a_state_file_that_fails_a_check_is_ignored_with_one_event(
    case: str, vehicle_file: str, tmp_path: Path, events_logged: list[str]
) -> None:
    path = tmp_path / "state.json"
    good_values = dict(fresh_learned(vehicle_file).values)
    good_values.update(front_friction=0.3, rear_friction=0.3)
    good = json.loads(state_file_text(dataclasses.replace(
        fresh_learned(vehicle_file), values=tuple(good_values.items())), time.time()))
    breakage, changes, reason = STATE_CASES[case]
    breakage(path, vehicle_file, good)  # type: ignore[operator]
    seen: dict[str, LearnedState] = {}
    run = run_stepped(messages_of(segment(LANE_CHANGE, 3.0, 4.0)),
                      settings(vehicle_file, state=str(path), **changes),
                      actions=[(0.0, lambda d: seen.update(start=smo(d).learned()))])
    assert run.exit_code == 0
    assert seen["start"] == fresh_learned(vehicle_file)  # started from nominal
    ignored = named(events_logged, "state_ignored")
    assert len(ignored) == 1 and reason in ignored[0], ignored
    assert f"path={path}" in ignored[0] and "OverflowError" not in ignored[0]
    assert not named(events_logged, "state_restored")
    t, valid, _ = status(run)
    assert valid[(t > 0.5) & (t < 0.95)].all()  # the estimate runs as on a first start
    assert load(path, vehicle_file).values == smo(run.daemon).learned().values  # overwritten


def test_the_state_file_is_written_every_interval_while_learning_and_at_stop(
    vehicle_file: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "state.json"
    writes: list[tuple[float, bool, str]] = []
    clock = FakeClock()

    def write(target: str, state: LearnedState, saved_at: float, *, durable: bool = False) -> None:
        write_state_file(target, state, saved_at, durable=durable)
        writes.append((clock(), durable, Path(target).read_text()))

    monkeypatch.setattr(loop, "write_state_file", write)
    run = run_stepped(messages_of(segment(LANE_CHANGE, 3.0, 6.0)),
                      settings(vehicle_file, state=str(path), state_interval=0.5), clock=clock)
    periodic = [t for t, durable, _ in writes if not durable]
    assert len(periodic) == 6 and run.daemon.state_writes == len(writes)
    assert all(0.5 <= b - a < 0.5 + 1.5 * PERIOD for a, b in itertools.pairwise(periodic))
    assert all(json.loads(text)["learned"] for _, _, text in writes)  # always a whole file
    assert writes[-1][1]  # the last one at stop, fsynced
    assert load(path, vehicle_file).values == smo(run.daemon).learned().values


def test_an_unchanged_state_is_not_rewritten(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Standing still with nothing to learn (the yaw-rate offset's learning turned off; it
    holds after each standstill's span too, test_yaw_offset.py): the file is not written
    again (no flash wear)."""
    vehicle_file = tmp_path / "v.toml"
    vehicle_file.write_text(vehicle_config_to_toml(vehicle_config_for("wide_lane_change_low_mu"))
                            + "[observer]\nstandstill_yaw_rate_offset_limit = 0.0\n")
    path = tmp_path / "state.json"
    synced: list[str] = []
    real_sync = loop.sync_state_file  # type: ignore[attr-defined]
    monkeypatch.setattr(loop, "sync_state_file", lambda p: (synced.append(p), real_sync(p)))
    standing = messages_of(segment("standstill_drive_off_stop", 0.0, 2.0), references=False)
    first = run_stepped(standing, settings(str(vehicle_file), state=str(path),
                                           state_interval=0.2))
    assert first.daemon.state_writes == 1  # the nominal state, once
    assert synced == [str(path)]  # and fsynced at stop, though unchanged since
    inode = path.stat().st_ino
    second = run_stepped(standing, settings(str(vehicle_file), state=str(path),
                                            state_interval=0.2))
    assert second.daemon.state_writes == 0 and path.stat().st_ino == inode
    assert synced == [str(path)]  # restored from the disk: nothing to sync


def test_a_stop_s_yaw_rate_offset_is_logged_once(vehicle_file: str,
                                                events_logged: list[str]) -> None:
    """The drive stands 2 s, drives off and stops again: the first stop's offset (the
    sensor's 0.15 deg/s) is logged once, at the first health line after the drive-off."""
    drive = messages_of(segment("standstill_drive_off_stop", 0.0, 6.0), references=False)
    run_stepped(drive, settings(vehicle_file, health_interval=0.5))
    learned = named(events_logged, "yaw_rate_offset_learned")
    assert len(learned) == 1
    fields = dict(item.split("=") for item in learned[0].split()[1:])
    assert float(fields["offset_deg_s"]) == pytest.approx(0.15, abs=0.05)
    assert 0.5 <= float(fields["learned_s"]) <= 1.0  # 2 s less the settle time and the trail


def test_the_yaw_rate_offset_learned_at_standstill_is_kept(vehicle_file: str,
                                                           tmp_path: Path) -> None:
    """The drive's yaw-rate sensor reads 0.15 deg/s standing still: learned in its 2 s of
    standstill, written to the state file, and restored by the next start."""
    path = tmp_path / "state.json"
    standing = messages_of(segment("standstill_drive_off_stop", 0.0, 2.0), references=False)
    first = run_stepped(standing, settings(vehicle_file, state=str(path), state_interval=0.2))
    assert first.daemon.state_writes >= 2  # the nominal state, then what the stop learned
    learned = json.loads(path.read_text())["learned"]
    assert learned["yaw_rate_offset"] == pytest.approx(math.radians(0.15), abs=math.radians(0.05))
    restarted = run_stepped(messages_of(segment("standstill_drive_off_stop", 0.0, 0.5),
                                        references=False),
                            settings(vehicle_file, state=str(path), state_interval=0.2))
    estimator = restarted.daemon.estimator
    assert isinstance(estimator, EstimatorBase)
    assert estimator.yaw_offset.offset == learned["yaw_rate_offset"]  # half a second: no learning


def test_a_state_file_that_cannot_be_written_never_stops_the_daemon(
    vehicle_file: str, tmp_path: Path, events_logged: list[str],
    sensor_offset_3s: list[can.Message],
) -> None:
    path = tmp_path / "missing-directory" / "state.json"
    run = run_stepped(sensor_offset_3s,
                      settings(vehicle_file, state=str(path), state_interval=0.5))
    assert run.exit_code == 0 and run.daemon.state_write_failures >= 5
    failed = named(events_logged, "state_write_failed")
    assert 1 <= len(failed) <= 2 and "No such file or directory" in failed[0]  # rate-limited
    t, valid, _ = status(run)
    assert valid[(t > 0.5) & (t < 3.0)].all() and np.allclose(np.diff(t), PERIOD)


def test_run_takes_the_state_options(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import smo_can.cli.subparsers.run as run_verb

    seen: list[DaemonSettings] = []

    class Recorded:
        def __init__(self, settings: DaemonSettings, **kwargs: object) -> None:
            seen.append(settings)

        def install_signal_handlers(self) -> None:
            pass

        def run(self) -> int:
            return 0

    monkeypatch.setattr(run_verb, "Daemon", Recorded)
    state = str(tmp_path / "s.json")
    assert main(["run", "--interface", "virtual", "--state", state, "--state-max-age", "2",
                 "--state-interval", "3"]) == 0
    assert (seen[0].state, seen[0].state_max_age, seen[0].state_interval) == (state, 2 * DAY, 3.0)
    assert main(["run", "--interface", "virtual"]) == 0
    assert (seen[1].state, seen[1].state_max_age, seen[1].state_interval) == (None, 7 * DAY, 5.0)
    assert main(["run", "--interface", "virtual", "--state-interval", "0"]) == EXIT_CONFIG
    assert main(["run", "--interface", "virtual", "--state-max-age", "nan"]) == EXIT_CONFIG


def test_kernel_filters_pass_a_mapped_29_bit_message() -> None:
    """A 29-bit input gets a 29-bit filter (an 11-bit one never passes an extended frame)."""
    from smo_can.daemon.bus import _filters_of

    assert _filters_of([(0x24, False), (0x18DAF110, True), 0x25]) == [
        {"can_id": 0x24, "can_mask": 0x7FF, "extended": False},
        {"can_id": 0x25, "can_mask": 0x7FF, "extended": False},
        {"can_id": 0x18DAF110, "can_mask": 0x1FFFFFFF, "extended": True},
    ]
    decoder = InputDecoder(load_default_can_config())
    assert decoder.frame_keys == [(i, False) for i in decoder.input_ids]


def _output_dbc_with_29_bit_estimate(directory: Path) -> Path:
    """A copy of the bundled CAN config whose output DBC has SMO_Estimate on the 29-bit ID
    of the same number (0x300), an input ID number the 11-bit inputs do not use."""
    dbc = (default_can_config_path().parent / "smo_can.dbc").read_text()
    extended = 0x300 | 0x80000000  # a DBC's 29-bit flag
    (directory / "out.dbc").write_text(re.sub(r"(BO_ |SG_ |VAL_ )768\b", rf"\g<1>{extended}", dbc))
    path = _can_config_copy(directory)
    path.write_text(path.read_text().replace("[can]\n", '[can]\noutput_dbc = "out.dbc"\n', 1))
    return path


def test_an_output_message_the_output_dbc_has_as_29_bit_goes_out_as_29_bit(
    vehicle_file: str, tmp_path: Path, sensor_offset_3s: list[can.Message]
) -> None:
    config = _output_dbc_with_29_bit_estimate(tmp_path)
    run = run_stepped(sensor_offset_3s, settings(vehicle_file, config=str(config)))
    assert run.exit_code == 0
    sent = [m for m in run.captured if m.arbitration_id in (0x300, 0x301)]
    estimates = [m for m in sent if m.arbitration_id == 0x300]
    assert estimates and all(m.is_extended_id for m in estimates)
    assert all(not m.is_extended_id for m in sent if m.arbitration_id == 0x301)
    log = tmp_path / "in.log"
    write_capture(sensor_offset_3s, log)
    assert main(["replay", str(log), "--config", str(config), "--vehicle", vehicle_file,
                 "-o", str(tmp_path / "out.log")]) == 0
    written = [m for m in read_log(tmp_path / "out.log") if m.arbitration_id == 0x300]
    assert written and all(m.is_extended_id for m in written)
