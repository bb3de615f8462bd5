"""Offline replay: a log through the tick code, as fast as the CPU allows.

Ticks run at the loop rate on the log's own timestamps: before a frame is
received, every tick whose time has come is run. What the decoder saw at
each tick is kept as a drive (sensor and reference columns), so a replay is
scored like any drive.

A silence (no frame for up to ``max_gap``, at most ``MAX_GAP_LIMIT`` = 60 s) is
replayed tick by tick, as input-fault ticks like the daemon would run them: it
writes at most ``max_gap`` x rate rows. A longer one is a discontinuity, as is a
step back of more than ``max_back`` (a clock reset, two logs concatenated): it is
reported and bridged: the frames after it continue from the time before it (the
tick times stay monotonic, no frame is lost, no tick is run for the jump), the
decoder forgets its inputs (every role must be received again) and the estimator
holds its state. So the ticks, the rows and the memory follow the frames, never
the time a log spans.

A jump is taken only when the next frame confirms it: a frame more than
``max_ahead`` after the replay clock or ``max_back`` before it waits for the next
one; when that one goes on from it, the jump (a silence, or a bridge) is taken;
when it goes on from the clock before it, the frame alone was stamped wrong and is
dropped (counted ``ahead`` or ``behind`` in :class:`DroppedStamps`), and the
frames after it continue as if it had not been there. A frame stamped NaN or
+-inf (``not_finite``), or beyond ``TIME_LIMIT`` (``beyond_limit``), is dropped
and counted likewise. A negative stamp is no error by itself (a log may run on a
negative clock): among positive ones it is ``behind``. A last frame has no next
one to judge it: after a silence it is taken, beyond ``max_gap`` or behind it is
dropped.

The reference roles go stale like the inputs (``stale_periods`` x their period
without a frame carrying the value): a reference dropout is a gap (NaN) in the
drive, never the last value held, so it is not scored.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from smo_can.can.config import CanConfig
from smo_can.can.periods import MeasuredPeriod
from smo_can.can.tick import TickProcessor
from smo_can.io.drive_csv import REFERENCE_COLUMNS, TIME_LIMIT, Drive
from smo_can.io.estimate_csv import TRACE_COLUMNS, EstimateTrace
from smo_can.io.logs import FrameFilter, read_log

TICK_PHASE = 0.5
"""The first tick is this many periods after the first frame: the tick grid sits midway
between the frames of a message sent at the loop rate, so that their jitter never moves a
frame across a tick (in phase, a frame stamped 0.1 ms late would be seen one tick late and
the next one early: rows held and skipped at random)."""
MAX_GAP = 10.0
"""A forward jump of the log's clock beyond this [s] is a discontinuity (a shorter one is a
silence, replayed as input-fault ticks like the daemon would run them)."""
MAX_GAP_LIMIT = 60.0
"""The largest ``max_gap`` [s]: a silence costs at most this x the loop rate ticks (a larger
one would let a log's time, not its frames, set the replay's time and memory)."""
MAX_BACK = 0.1
"""A frame stamped more than this [s] before the previous one is a discontinuity (a shorter
step back is taken as frames of several channels slightly out of order)."""
MAX_AHEAD = 0.1
"""A frame more than this [s] after the latest one waits for the next frame to confirm the
step (a shorter one is taken at once: a frame's own jitter)."""
STAMP_REASONS = ("not_finite", "beyond_limit", "behind", "ahead")
"""Why a frame was dropped for its timestamp (each counted in :class:`DroppedStamps`)."""


@dataclass
class DroppedStamps:
    """Frames dropped for their timestamp, by reason (:data:`STAMP_REASONS`)."""

    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(STAMP_REASONS, 0))
    first: dict[str, tuple[int, float, float]] = field(default_factory=dict)
    """Reason -> (1-based frame, its timestamp [s], its step from the replay clock [s]) of
    the first one dropped for it."""

    @property
    def total(self) -> int:
        """Every frame dropped for its timestamp."""
        return sum(self.counts.values())

    def add(self, reason: str, frame: int, timestamp: float, step: float) -> None:
        """Count one dropped frame."""
        self.counts[reason] += 1
        self.first.setdefault(reason, (frame, timestamp, step))

    def describe(self) -> str:
        """One line for a summary (empty when none was dropped)."""
        if not self.total:
            return ""
        parts = []
        for reason in STAMP_REASONS:
            if reason in self.first:
                frame, timestamp, step = self.first[reason]
                where = f"frame {frame}, {timestamp:.6f}"
                parts.append(f"{reason.replace('_', ' ')} {self.counts[reason]} (first {where}"
                             + (f", {step:+.6g} s off the clock" if math.isfinite(step) else "")
                             + ")")
        return (f"{self.total} frames dropped for their timestamp, each alone (the frames "
                f"around it agree): {'; '.join(parts)}")


@dataclass(frozen=True)
class Discontinuity:
    """Where a log's clock jumped."""

    frame: int
    """1-based position of the frame in the log."""
    timestamp: float
    """The frame's own timestamp [s]."""
    jump: float
    """Its timestamp minus the latest frame time before it [s] (negative: back)."""

    def describe(self) -> str:
        """One line for a summary."""
        return (f"frame {self.frame} (timestamp {self.timestamp:.6f} s) jumps {self.jump:+.6g} s; "
                "bridged: later frames continue from the time before it, inputs re-received, "
                "estimator held")


@dataclass
class ReplayResult:
    """Per tick: the decoded inputs (as a drive), the estimates, and every output frame."""

    drive: Drive
    trace: EstimateTrace
    output_frames: list[tuple[float, int, bytes]]
    """(tick time [s], arbitration ID, data) of every frame the ticks produced."""
    frames_read: int = 0
    """Frames of the log (good or not)."""
    discontinuities: list[Discontinuity] = field(default_factory=list)
    dropped: DroppedStamps = field(default_factory=DroppedStamps)
    """Frames dropped for their timestamp, by reason."""
    log_frames: FrameFilter | None = None
    """What the log reader left out (IDs no role uses, other channels), when it filtered."""
    measured: dict[str, MeasuredPeriod] = field(default_factory=dict)
    """The period measured for each role (see :mod:`smo_can.can.periods`)."""

    @property
    def bad_timestamps(self) -> int:
        """Frames dropped for their timestamp (every reason)."""
        return self.dropped.total

    @property
    def frames_in_log(self) -> int:
        """Every frame of the log, read or left out."""
        return self.log_frames.frames if self.log_frames is not None else self.frames_read


def describe_discontinuities(log: str, found: list[Discontinuity], limit: int = 10) -> list[str]:
    """Summary lines for the first ``limit`` discontinuities of a log, then their count."""
    lines = [f"{log}: {jump.describe()}" for jump in found[:limit]]
    if len(found) > limit:
        lines.append(f"{log}: ... {len(found) - limit} more discontinuities of its clock")
    return lines


class _Clock:
    """The replay's clock over a log's stamps: which frames are fed at what time, where the
    clock is bridged and which frames are dropped (the rules of the module docstring)."""

    def __init__(self, max_gap: float, max_back: float, max_ahead: float,
                 bridge: Callable[[], None]) -> None:
        self.max_gap = max_gap
        self.max_back = max_back
        self.max_ahead = max_ahead
        self.bridge = bridge
        """Called at a discontinuity, before the frame after it is fed."""
        self.count = 0
        """Frames judged so far (the 1-based position of the latest)."""
        self.offset = 0.0
        """Replay time minus log time [s] (changed by each bridge)."""
        self.latest = math.nan
        """The latest replay time fed [s] (NaN before the first frame)."""
        self.pending: tuple[int, can.Message, float] | None = None
        """(frame, message, replay time) of a frame out of line, waiting for the next one."""
        self.discontinuities: list[Discontinuity] = []
        self.dropped = DroppedStamps()

    def timed(self, messages: Iterable[can.Message]) -> Iterator[tuple[can.Message, float]]:
        """The frames to feed, each with its replay time, in order."""
        limit = TIME_LIMIT
        max_back = self.max_back
        max_ahead = self.max_ahead
        for self.count, message in enumerate(messages, start=1):
            raw = message.timestamp
            if not -limit <= raw <= limit:  # also NaN
                reason = "not_finite" if raw != raw or raw in (math.inf, -math.inf) else (
                    "beyond_limit")
                self.dropped.add(reason, self.count, raw, math.nan)
                continue
            t = raw + self.offset
            latest = self.latest
            if self.pending is None and latest - max_back <= t <= latest + max_ahead:
                if t > latest:
                    self.latest = t
                yield message, t
            elif self.pending is None:
                if latest != latest:  # the first frame starts the clock
                    self.latest = t
                    yield message, t
                else:
                    self.pending = (self.count, message, t)
            else:
                yield from self._resolve(message, t)
        if self.pending is not None:  # no next frame to judge it: a silence before it stands
            frame, held, held_t = self.pending
            step = held_t - self.latest
            if 0.0 < step <= self.max_gap:
                self.latest = held_t
                yield held, held_t
            else:  # (a bridge to one frame would only forget the inputs)
                self.dropped.add("ahead" if step > 0 else "behind", frame, held.timestamp, step)

    def _confirms(self, step: float, held_t: float, t: float) -> bool:
        """Whether the frame at ``t`` goes on from the held frame (at ``held_t``, ``step`` from
        the clock), not from the clock before it."""
        if step > 0:
            return t >= held_t - self.max_back
        return held_t - self.max_back <= t < self.latest - self.max_back

    def _resolve(self, message: can.Message, t: float) -> Iterator[tuple[can.Message, float]]:
        """The held frame judged by the next one (taken or dropped), then the next one."""
        frame, held, held_t = self.pending  # type: ignore[misc]
        self.pending = None
        latest = self.latest
        step = held_t - latest
        if not self._confirms(step, held_t, t):
            self.dropped.add("ahead" if step > 0 else "behind", frame, held.timestamp, step)
        elif step > self.max_gap or step < 0.0:
            self.discontinuities.append(Discontinuity(frame, held.timestamp, step))
            self.offset = latest - held.timestamp
            t = message.timestamp + self.offset
            self.bridge()
            yield held, latest
        else:  # a silence: replayed
            self.latest = latest = held_t
            yield held, held_t
        if latest - self.max_back <= t <= latest + self.max_ahead:
            if t > latest:
                self.latest = t
            yield message, t
        else:
            self.pending = (self.count, message, t)


def replay(
    messages: Iterable[can.Message],
    processor: TickProcessor,
    *,
    name: str = "replay",
    progress: Callable[[float], None] | None = None,
    max_gap: float = MAX_GAP,
    max_back: float = MAX_BACK,
    max_ahead: float = MAX_AHEAD,
    progress_every: int = 20000,
) -> ReplayResult:
    """Run ``processor`` over ``messages`` (in timestamp order) and collect the results;
    ``progress(log time)`` is called every ``progress_every`` frames. ``max_gap`` [s] at most
    ``MAX_GAP_LIMIT``: a silence costs its length x the rate ticks."""
    if not 0.0 < max_gap <= MAX_GAP_LIMIT or not max_back >= 0.0 or not max_ahead >= 0.0:
        raise ValueError(f"max_gap {max_gap} must be in (0, {MAX_GAP_LIMIT:g}] s, max_back "
                         f"{max_back} and max_ahead {max_ahead} >= 0")
    period = processor.period
    decoder = processor.decoder
    times: list[float] = []
    sensors: list[tuple[float, float, float, float, float]] = []
    references: list[tuple[float, ...]] = []
    rows: list[tuple[float, ...]] = []
    valid: list[float] = []
    frames: list[tuple[float, int, bytes]] = []
    reference_roles = [role for role in REFERENCE_COLUMNS if role in decoder.roles]
    reference_indices = [decoder.roles.index(role) for role in reference_roles]
    cache = decoder.values
    updated = decoder.updated
    limits = decoder.limits  # (a period measured during the replay changes its entry)
    nan = np.nan
    decode = decoder.decode
    next_tick: float | None = None
    first_tick = 0.0
    tick_count = 0
    clock = _Clock(max_gap, max_back, max_ahead, processor.bridge)

    def run_tick(now: float) -> None:
        output = processor.tick(now)
        e = output.estimate
        s = decoder.fresh_sample(now) if output.input_fault else output.sample  # stale: a gap
        times.append(now)
        sensors.append((s.steering_wheel_angle, s.yaw_rate, s.lateral_acceleration,
                        s.longitudinal_acceleration, s.vehicle_speed))
        references.append(tuple([cache[i] if now - updated[i] <= limits[i] else nan
                                 for i in reference_indices]))
        rows.append((e.lateral_velocity, e.body_slip_angle, e.rear_slip_angle,
                     e.front_slip_angle, e.front_cornering_stiffness, e.rear_cornering_stiffness,
                     e.virtual_lateral_velocity, e.lateral_acceleration_bias, e.bank_angle,
                     e.rear_slip_angle_bound, e.body_slip_angle_bound, e.road_friction,
                     e.friction_utilization))  # in TRACE_COLUMNS order
        valid.append(1.0 if output.valid else 0.0)
        for arbitration_id, data in output.frames:
            frames.append((now, arbitration_id, data))

    for message, t in clock.timed(messages):
        if next_tick is None:
            first_tick = next_tick = t + TICK_PHASE * period
        while next_tick <= t:
            run_tick(next_tick)
            tick_count += 1
            next_tick = first_tick + tick_count * period  # no rounding drift over long logs
        if message.is_error_frame or message.is_remote_frame or message.is_fd:
            processor.receive(message.arbitration_id, message.data, t,
                              is_error_frame=message.is_error_frame,
                              is_remote_frame=message.is_remote_frame,
                              is_extended_id=message.is_extended_id, is_fd=message.is_fd)
        else:  # what receive() does for a data frame, without the call
            decode(message.arbitration_id, message.data, t, message.is_extended_id)
        if progress is not None and clock.count % progress_every == 0:
            progress(t)
    if next_tick is not None:
        run_tick(next_tick)
    n = len(times)
    sensor_array = np.asarray(sensors, dtype=np.float64).reshape(n, 5)
    reference_array = np.asarray(references, dtype=np.float64).reshape(n, len(reference_roles))
    row_array = np.asarray(rows, dtype=np.float64).reshape(n, len(TRACE_COLUMNS))
    time = np.asarray(times, dtype=np.float64)
    drive = Drive(
        time=time,
        steering_wheel_angle=sensor_array[:, 0],
        yaw_rate=sensor_array[:, 1],
        lateral_acceleration=sensor_array[:, 2],
        longitudinal_acceleration=sensor_array[:, 3],
        vehicle_speed=sensor_array[:, 4],  # NaN where stale: a gap, not scored
        reference={role: reference_array[:, i] for i, role in enumerate(reference_roles)
                   if not np.all(np.isnan(reference_array[:, i]))},
        name=name,
    )
    trace = EstimateTrace(
        time, {column: row_array[:, i] for i, column in enumerate(TRACE_COLUMNS)},
        np.asarray(valid, dtype=np.float64),
    )
    return ReplayResult(drive, trace, frames, clock.count, clock.discontinuities, clock.dropped,
                        measured=dict(decoder.measured))


def log_filter(config: CanConfig, channel: str | None = None) -> FrameFilter:
    """A log reader's filter for the frames ``config`` maps (the decoder's frame identities)
    on ``channel`` (None: any, one per mapped ID)."""
    return FrameFilter(ids=frozenset((m.frame_id, m.extended) for m in config.messages.values()),
                       channel=channel)


def replay_log(
    path: str | Path,
    processor: TickProcessor,
    *,
    input_channel: str | None = None,
    name: str | None = None,
    progress: Callable[[float], None] | None = None,
    max_gap: float = MAX_GAP,
    progress_every: int = 20000,
) -> ReplayResult:
    """:func:`replay` of a log file, reading only the frames the decoder uses (the others
    counted, not parsed) on ``input_channel`` (None: any, one per mapped ID)."""
    frames = log_filter(processor.config, input_channel)
    result = replay(read_log(path, frames), processor, name=name or Path(path).stem,
                    progress=progress, max_gap=max_gap, progress_every=progress_every)
    result.log_frames = frames
    return result


def complete_rows(drive: Drive) -> np.ndarray:
    """Per row: every sensor column finite (no input stale at that tick)."""
    return (np.isfinite(drive.steering_wheel_angle) & np.isfinite(drive.yaw_rate)
            & np.isfinite(drive.lateral_acceleration)
            & np.isfinite(drive.longitudinal_acceleration) & np.isfinite(drive.vehicle_speed))


def first_complete_row(drive: Drive) -> int:
    """Index of the first row where every sensor column is finite (len(drive) if none)."""
    indices = np.flatnonzero(complete_rows(drive))
    return int(indices[0]) if indices.size else len(drive)


