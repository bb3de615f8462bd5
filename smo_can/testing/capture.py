"""A real car's bus, simulated: a drive's frames in the car's own layout among the traffic
no mapping uses, for the tests and the benchmarks (a capture like ``candump -L`` gives).

A mapping as the car really is (``truth``: its signs, its periods) encodes the drive's
inputs (mapped wheel speeds u -+ r t / 2, from the drive); beside them may go the car's rear
wheel speeds in an unmapped message of their own, and ``filler_messages`` other messages of
the DBC with random payloads, as a powertrain bus carries them (three quarters of a
Toyota's frames are of IDs no mapping uses). A second bus may be mixed in on another
channel. Deterministic for a seed.
"""

from __future__ import annotations

import heapq
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np
from cantools.database.can import Message

from smo_can.can.config import CanConfig, parse_can_config
from smo_can.can.drive_log import frames_from_drive
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import open_log_writer
from smo_can.io.toml_files import read_toml


@dataclass(frozen=True)
class WheelSpeeds:
    """Where the car sends its rear wheel speeds (not mapped: read by ``inspect``)."""

    message: str
    rear_left: str
    rear_right: str
    scale: float = 3.6
    """DBC unit per m/s (km/h: 3.6)."""
    period: float = 0.0125


@dataclass(frozen=True)
class Traffic:
    """What else the bus carries."""

    wheels: WheelSpeeds | None = None
    filler_messages: int = 0
    """How many other messages of the DBC (the lowest IDs no mapping or ``wheels`` uses)."""
    filler_period: float = 0.01
    """The period of each [s]."""
    track_width: float = 1.6
    """Track [m] of the wheel speeds, mapped or in ``wheels``: u -+ r t / 2 (left, right)."""


def _filler(database_messages: Sequence[Message], taken: set[int], count: int
            ) -> list[Message]:
    free = [m for m in sorted(database_messages, key=lambda m: m.frame_id)
            if m.frame_id not in taken and not m.is_extended_frame]
    return free[:count]


def _timed(start: float, stop: float, period: float, phase: float) -> Iterator[float]:
    t = start + phase
    while t <= stop:
        yield t
        t += period


def bus_frames(drive: Drive, truth: CanConfig, traffic: Traffic = Traffic(), *,
               channel: str = "can0", seed: int = 1) -> list[can.Message]:
    """Every frame of the drive on one bus, in time order (receive timestamps)."""
    rng = np.random.default_rng(seed)
    database = truth.database
    streams: list[Iterator[tuple[float, int, bytes, bool]]] = []
    extended = {m.frame_id for m in truth.messages.values() if m.extended}
    streams.append(((t, i, d, i in extended) for t, i, d in frames_from_drive(
        drive, truth, track_width=traffic.track_width)))
    start, stop = float(drive.time[0]), float(drive.time[-1])
    taken = {m.frame_id for m in truth.messages.values()}
    wheels = traffic.wheels
    if wheels is not None:
        wheel_message = database.get_message_by_name(wheels.message)
        if wheel_message.frame_id in taken:
            raise ValueError(f"wheel speeds' message {wheels.message} is mapped: its mapped wheel "
                             "speeds are encoded with the inputs; name an unmapped message")
        taken.add(wheel_message.frame_id)
        times = drive.time
        half = 0.5 * traffic.track_width * drive.yaw_rate

        def wheel_frames(message: Message = wheel_message
                         ) -> Iterator[tuple[float, int, bytes, bool]]:
            for t in _timed(start, stop, wheels.period, 0.0003):
                k = min(int(np.searchsorted(times, t, side="right")) - 1, len(times) - 1)
                u = float(drive.vehicle_speed[max(k, 0)])
                values = {s.name: 0.0 for s in message.signals}
                values[wheels.rear_left] = max(u - float(half[max(k, 0)]), 0.0) * wheels.scale
                values[wheels.rear_right] = max(u + float(half[max(k, 0)]), 0.0) * wheels.scale
                data = message.encode(values, strict=False)
                yield t, message.frame_id, bytes(data), False

        streams.append(wheel_frames())
    for k, message in enumerate(_filler(database.messages, taken, traffic.filler_messages)):
        payload = rng.integers(0, 256, size=(int((stop - start) / traffic.filler_period) + 2,
                                             message.length), dtype=np.uint8)
        frame_id = message.frame_id

        def filler(rows: np.ndarray = payload, frame_id: int = frame_id, k: int = k
                   ) -> Iterator[tuple[float, int, bytes, bool]]:
            for row, t in zip(rows, _timed(start, stop, traffic.filler_period,
                                          0.0001 * (k % 97) + 0.00005), strict=False):
                yield t, frame_id, row.tobytes(), False

        streams.append(filler())
    fd = {(m.frame_id, bool(m.is_extended_frame)) for m in database.messages if m.is_fd}
    return [can.Message(timestamp=t, arbitration_id=i, data=d, is_extended_id=x,
                        is_fd=(i, x) in fd, channel=channel)
            for t, i, d, x in heapq.merge(*streams, key=lambda f: f[0])]


def mixed(*buses: Sequence[can.Message]) -> list[can.Message]:
    """Several buses in one capture (``candump -L any``), in time order."""
    return list(heapq.merge(*buses, key=lambda m: m.timestamp))


def with_periods(mapping: str | Path, periods: dict[str, float]) -> CanConfig:
    """The CAN config at ``mapping`` with these message periods [s] pinned (the car as it
    really sends them: what a capture is built with, where the mapping measures them)."""
    path = Path(mapping)
    document = read_toml(path, "CAN config file")
    messages = document.setdefault("messages", {})
    for name, period in periods.items():
        messages.setdefault(name, {})["period"] = period
    return parse_can_config(document, str(path), path.parent)


def write_capture(frames: Sequence[can.Message], path: str | Path) -> None:
    """A capture as a log file (any format python-can writes; ``.log``: candump -L)."""
    writer = open_log_writer(path)
    try:
        for message in frames:
            writer.on_message_received(message)
    finally:
        writer.stop()
