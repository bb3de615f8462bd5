"""Virtual-CAN harness: play a logged drive into a live daemon loop and capture its frames.

The daemon runs in the calling thread (so real SIGTERM / SIGHUP reach it);
a player thread sends the drive's frames over python-can's ``virtual``
interface with their recorded timing (``can.MessageSync``), and a capture
listener keeps everything on the channel, like ``candump -L``.
"""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import can

from smo_can.can.drive_log import score_capture
from smo_can.daemon.bus import BusFactory
from smo_can.daemon.events import EventLog
from smo_can.daemon.loop import Daemon, DaemonSettings
from smo_can.daemon.notify import Notifier
from smo_can.drive import Drive
from smo_can.evaluate import DriveScore, EstimateTrace, score_trace

_CHANNELS = itertools.count()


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
    notifier: Notifier | None = None,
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
    if install_signals:
        daemon.install_signal_handlers()
    player = threading.Thread(target=play, name="harness-player", daemon=True)
    player.start()
    for timer in timers:
        timer.start()
    try:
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
