"""Virtual-CAN harness: play a logged drive into a live daemon loop and capture its frames.

Two ways, both with the daemon in the calling thread (so real SIGTERM / SIGHUP reach it):

- :func:`run_virtual`, in real time (the demo, the benchmarks): a player thread sends the
  drive's frames over python-can's ``virtual`` interface with their recorded timing
  (``can.MessageSync``), a capture listener keeps everything on the channel, like
  ``candump -L``.
- :func:`run_stepped`, on a :class:`FakeClock` (the tests): the daemon's sleep advances
  the clock and sends the frames and runs the actions due by then, tick by tick; the
  result depends on nothing but the inputs, however busy the machine is.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field

import can

from smo_can.can.drive_log import score_capture
from smo_can.daemon.bus import BusFactory
from smo_can.daemon.events import EventLog
from smo_can.daemon.loop import Daemon, DaemonSettings
from smo_can.daemon.notify import SystemdNotifier
from smo_can.io.drive_csv import Drive
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.scoring.evaluate import DriveScore, score_trace

_CHANNELS = itertools.count()
_SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


def virtual_channel(prefix: str = "smo-can-virtual") -> str:
    """A fresh virtual channel name (virtual buses of one name share their frames)."""
    return f"{prefix}-{next(_CHANNELS)}-{time.monotonic_ns()}"


@dataclass
class VirtualRun:
    """What a harness run produced."""

    exit_code: int
    daemon: Daemon
    captured: list[can.Message]
    """Every frame on the channel (inputs, references, outputs), receive-timestamped."""
    drive: Drive
    estimates: EstimateTrace
    score: DriveScore | None
    player_frames: int
    events: list[tuple[float, str]] = field(default_factory=list)
    """(time since start [s], what the harness did)."""


@contextmanager
def _signal_handlers(daemon: Daemon, install: bool) -> Iterator[None]:
    """The daemon's signal handlers while the run lasts, the previous ones restored after."""
    previous = {s: signal.getsignal(s) for s in _SIGNALS}
    if install:
        daemon.install_signal_handlers()
    try:
        yield
    finally:
        if install:
            for number, handler in previous.items():
                signal.signal(number, handler)


class _Capture(can.Listener):
    def __init__(self) -> None:
        self.messages: list[can.Message] = []
        self.lock = threading.Lock()

    def on_message_received(self, msg: can.Message) -> None:
        with self.lock:
            self.messages.append(msg)


def run_virtual(
    messages: Sequence[can.Message],
    settings: DaemonSettings,
    *,
    bus_factory: BusFactory = can.Bus,
    notifier: SystemdNotifier | None = None,
    actions: Iterable[tuple[float, Callable[[Daemon], None]]] = (),
    tail: float = 0.3,
    install_signals: bool = True,
    listeners: Sequence[can.Listener] = (),
) -> VirtualRun:
    """Play ``messages`` (their timestamps give the timing) into a daemon on a virtual bus.

    ``actions`` run at their time [s] after the first frame, in a timer thread
    (e.g. send SIGTERM, request a reload). The daemon stops ``tail`` seconds
    after the last frame, unless something stopped it before.
    """
    channel = settings.channel
    daemon = Daemon(settings, bus_factory=bus_factory, notifier=notifier, events=EventLog())
    capture = _Capture()
    capture_bus = can.Bus(interface="virtual", channel=channel)
    capture_notifier = can.Notifier(capture_bus, [capture, *listeners], timeout=0.05)
    player_bus = can.Bus(interface="virtual", channel=channel)
    log: list[tuple[float, str]] = []
    sent = [0]
    start = time.monotonic()
    done = threading.Event()

    def play() -> None:
        try:
            for message in can.MessageSync(messages, timestamps=True, skip=5.0):
                if daemon.stop_requested:
                    break
                player_bus.send(message)
                sent[0] += 1
        finally:
            log.append((time.monotonic() - start, "player done"))
            time.sleep(tail)
            daemon.stop_requested = True
            done.set()

    timers = []
    for at, action in actions:
        def fire(action: Callable[[Daemon], None] = action, at: float = at) -> None:
            log.append((time.monotonic() - start, f"action at {at:.2f} s"))
            action(daemon)

        timers.append(threading.Timer(at, fire))
    player = threading.Thread(target=play, name="harness-player", daemon=True)
    player.start()
    for timer in timers:
        timer.start()
    try:
        with _signal_handlers(daemon, install_signals):
            exit_code = daemon.run()
    finally:
        daemon.stop_requested = True
        for timer in timers:
            timer.cancel()
        done.wait(timeout=5.0)
        player.join(timeout=5.0)
        time.sleep(0.05)
        capture_notifier.stop()
        capture_bus.shutdown()
        player_bus.shutdown()
    with capture.lock:
        captured = list(capture.messages)
    drive, estimates = score_capture(captured, daemon.can_config)
    score = (score_trace(drive, estimates, settings.estimator)
             if "rear_slip_angle" in drive.reference and len(drive) else None)
    return VirtualRun(exit_code, daemon, captured, drive, estimates, score, sent[0], log)


class FakeClock:
    """A monotonic clock [s] that moves only when told to (:meth:`advance`, or a run's sleep)."""

    def __init__(self, start: float = 100.0) -> None:
        self.now = start

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        """Move the clock forward (never back)."""
        if seconds > 0.0:
            self.now += seconds


def run_stepped(
    messages: Sequence[can.Message],
    settings: DaemonSettings,
    *,
    bus_factory: BusFactory = can.Bus,
    notifier: SystemdNotifier | None = None,
    actions: Iterable[tuple[float, Callable[[Daemon], None]]] = (),
    tail: float = 0.3,
    clock: FakeClock | None = None,
    install_signals: bool = True,
    settle_reloads: bool = True,
    settle_reopens: bool = True,
) -> VirtualRun:
    """Play ``messages`` into a daemon on a fake clock: deterministic, as fast as the CPU runs.

    The daemon's clock is ``clock`` and its sleep advances it; on the way the sleep sends,
    in time order, the frames due by then over python-can's virtual bus and runs the
    ``actions`` due ([s] after the first frame; in the loop's thread, so a signal an
    action sends is handled before the next tick). Frames keep their fake times
    (``preserve_timestamps``), also the daemon's: the capture is on one clock. The
    daemon stops ``tail`` seconds after the last frame unless something stopped it before.
    With ``settle_reloads`` each sleep first waits for a running reload worker, so a
    reload is swapped in at the tick after the one that started it; with ``settle_reopens``
    likewise for a background reopen of the bus.
    """
    fake = clock or FakeClock()
    if settings.interface == "virtual":
        settings = dataclasses.replace(
            settings, bus_options={"preserve_timestamps": True, **settings.bus_options})
    channel = settings.channel
    player_bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    capture_bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    origin = fake.now
    first = messages[0].timestamp if messages else 0.0
    schedule = [can.Message(timestamp=origin + m.timestamp - first, arbitration_id=m.arbitration_id,
                            data=m.data, is_extended_id=m.is_extended_id,
                            is_error_frame=m.is_error_frame, is_remote_frame=m.is_remote_frame,
                            dlc=m.dlc, is_fd=m.is_fd)
                for m in messages]
    end = (schedule[-1].timestamp if schedule else origin) + tail
    due = sorted(((origin + at, k, action) for k, (at, action) in enumerate(actions)),
                 key=lambda item: (item[0], item[1]))
    captured: list[can.Message] = []
    log: list[tuple[float, str]] = []
    position = [0, 0]  # next frame, next action

    def collect() -> None:
        while (message := capture_bus.recv(timeout=0.0)) is not None:
            captured.append(message)

    def sleep(seconds: float) -> None:
        collect()
        if settle_reloads:
            daemon.wait_for_reload(timeout=60.0)
        if settle_reopens:
            daemon.bus.wait_for_open(timeout=60.0)
        target = fake.now + max(0.0, seconds)
        while not daemon.stop_requested:
            frame_at = schedule[position[0]].timestamp if position[0] < len(schedule) else math.inf
            action_at = due[position[1]][0] if position[1] < len(due) else math.inf
            at = min(frame_at, action_at)
            if at > target:
                break
            fake.now = max(fake.now, at)
            if action_at <= frame_at:
                _, _, action = due[position[1]]
                position[1] += 1
                log.append((fake.now - origin, f"action at {action_at - origin:.2f} s"))
                action(daemon)
            else:
                player_bus.send(schedule[position[0]])
                position[0] += 1
        fake.now = max(fake.now, target)
        if fake.now >= end and not daemon.stop_requested:
            log.append((fake.now - origin, "player done"))
            daemon.stop_requested = True

    daemon = Daemon(settings, bus_factory=bus_factory, notifier=notifier, clock=fake,
                    sleep=sleep, events=EventLog(clock=fake))
    try:
        with _signal_handlers(daemon, install_signals):
            exit_code = daemon.run()
        collect()
    finally:
        capture_bus.shutdown()
        player_bus.shutdown()
    drive, estimates = score_capture(captured, daemon.can_config)
    score = (score_trace(drive, estimates, settings.estimator)
             if "rear_slip_angle" in drive.reference and len(drive) else None)
    return VirtualRun(exit_code, daemon, captured, drive, estimates, score, position[0], log)
