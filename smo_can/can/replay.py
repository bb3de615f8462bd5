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
dropped. The first frame is judged by the two after it: when they go on from each other
and not from it, it is dropped likewise (a header frame stamped off the log's clock does
not set the clock).

The reference roles go stale like the inputs (``stale_periods`` x their period
without a frame carrying the value): a reference dropout is a gap (NaN) in the
drive, never the last value held, so it is not scored.

The per-tick outputs go to sinks as they are made (:func:`replay_into`), in blocks of
``BLOCK_TICKS`` ticks: a replay writing files (``smo-can replay``,
:mod:`smo_can.can.replay_sinks`) holds one block, whatever its log spans.
:func:`replay` and :func:`replay_log` collect the blocks (:class:`Collector`) into a
:class:`ReplayResult` for the callers that need the whole replay.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Protocol

import can
import numpy as np

from smo_can.can.batch_decode import BatchDecoder
from smo_can.can.config import CanConfig
from smo_can.can.periods import MeasuredPeriod
from smo_can.can.tick import TickProcessor
from smo_can.estimation.records import Estimate
from smo_can.io.drive_csv import REFERENCE_COLUMNS, TIME_LIMIT, Drive, FloatArray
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
class ReplayRun:
    """What a replay found besides its per-tick outputs (those went to its sinks)."""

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


@dataclass(kw_only=True)
class ReplayResult(ReplayRun):
    """A replay kept whole: per tick the decoded inputs (as a drive), the estimates, and
    every output frame (memory grows with the ticks: about 0.2 kB each, 0.6 kB with their
    output frames)."""

    drive: Drive
    trace: EstimateTrace
    output_frames: list[tuple[float, int, bytes]]
    """(tick time [s], arbitration ID, data) of every frame the ticks produced."""


@dataclass
class ReplayBlock:
    """Consecutive ticks of a replay, in tick order: what the decoder saw, the estimates
    and the frames those ticks produced."""

    drive: Drive
    """Per tick: the sensor columns (NaN where stale: a gap) and a column per reference role
    the decoder maps (NaN where stale or not yet received)."""
    trace: EstimateTrace
    frames: list[tuple[float, int, bytes]]
    """(tick time [s], arbitration ID, data) of the frames these ticks produced."""


class ReplaySink(Protocol):
    """Where a replay's per-tick outputs go: block after block, every tick in one."""

    def block(self, block: ReplayBlock) -> None:
        """Take the next block (its arrays and list are the sink's: the replay keeps none)."""


BLOCK_TICKS = 4096
"""Ticks per :class:`ReplayBlock` (the last one of a replay may have fewer): what a replay
holds of its outputs at most, about 1.1 kB a tick before a block is made, whatever the log
spans."""

CHUNK_FRAMES = 2048
"""Frames checked at once by :class:`~smo_can.can.batch_decode.BatchDecoder` before they are
fed: the numpy pass per message costs tens of microseconds, so a few per thousand frames."""


class Collector:
    """A sink that keeps every block, for a :class:`ReplayResult` (scoring, tests, tools)."""

    def __init__(self, name: str, reference_roles: Sequence[str]) -> None:
        self.name = name
        self.reference_roles = list(reference_roles)
        """The reference columns of the blocks (those of an empty replay)."""
        self.blocks: list[ReplayBlock] = []

    def block(self, block: ReplayBlock) -> None:
        """Keep one more block."""
        self.blocks.append(block)

    def result(self, run: ReplayRun) -> ReplayResult:
        """The blocks as one result, with ``run``'s findings; a reference role never
        received fresh is left out of the drive (no column of NaN only)."""
        def joined(columns: list[FloatArray]) -> FloatArray:
            return np.concatenate(columns) if columns else np.zeros(0)

        drives = [b.drive for b in self.blocks]
        traces = [b.trace for b in self.blocks]
        time = joined([d.time for d in drives])
        reference = {role: joined([d.reference[role] for d in drives])
                     for role in self.reference_roles}
        swa, yaw, ay, ax, speed = (joined([getattr(d, role) for d in drives])
                                   for role in SENSOR_FIELDS)
        drive = Drive(time, swa, yaw, ay, ax, speed, name=self.name,
                      reference={role: column for role, column in reference.items()
                                 if not np.all(np.isnan(column))})
        trace = EstimateTrace(time, {column: joined([t.columns[column] for t in traces])
                                     for column in TRACE_COLUMNS},
                              joined([t.valid for t in traces]))
        frames = [f for b in self.blocks for f in b.frames]
        return ReplayResult(drive=drive, trace=trace, output_frames=frames,
                            **{f.name: getattr(run, f.name) for f in fields(ReplayRun)})


def describe_discontinuities(log: str, found: list[Discontinuity], limit: int = 10) -> list[str]:
    """Summary lines for the first ``limit`` discontinuities of a log, then their count."""
    lines = [f"{log}: {jump.describe()}" for jump in found[:limit]]
    if len(found) > limit:
        lines.append(f"{log}: ... {len(found) - limit} more discontinuities of its clock")
    return lines


START_FRAMES = 3
"""Frames with a stamp that judge the first one (:meth:`_Clock._begin`)."""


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
        start: list[tuple[int, can.Message, float]] | None = []
        """The first frames with a stamp, until :meth:`_begin` has judged the first."""
        for self.count, message in enumerate(messages, start=1):
            raw = message.timestamp
            if not -limit <= raw <= limit:  # also NaN
                reason = "not_finite" if raw != raw or raw in (math.inf, -math.inf) else (
                    "beyond_limit")
                self.dropped.add(reason, self.count, raw, math.nan)
                continue
            t = raw + self.offset
            if start is None:
                latest = self.latest  # (the common case of _feed, inline: the hot loop)
                if self.pending is None and latest - max_back <= t <= latest + max_ahead:
                    if t > latest:
                        self.latest = t
                    yield message, t
                else:
                    yield from self._feed(message, t)
                continue
            start.append((self.count, message, t))
            if len(start) == START_FRAMES:
                yield from self._begin(start)
                start = None
        if start:
            yield from self._begin(start)
        if self.pending is not None:  # no next frame to judge it: a silence before it stands
            frame, held, held_t = self.pending
            step = held_t - self.latest
            if 0.0 < step <= self.max_gap:
                self.latest = held_t
                yield held, held_t
            else:  # (a bridge to one frame would only forget the inputs)
                self.dropped.add("ahead" if step > 0 else "behind", frame, held.timestamp, step)

    def _goes_on(self, earlier: float, later: float) -> bool:
        """Whether a frame at ``later`` [s] goes on from one at ``earlier`` on one clock."""
        return -self.max_back <= later - earlier <= self.max_gap

    def _begin(self, start: list[tuple[int, can.Message, float]]
               ) -> Iterator[tuple[can.Message, float]]:
        """The first frames: the first one is dropped when the two after it go on from each
        other and not from it (a header frame stamped off the log's clock would otherwise
        set the clock and make a discontinuity of every frame after it); then all are fed."""
        current = self.count
        if len(start) == START_FRAMES:
            (first, message, t1), (_, _, t2), (_, _, t3) = start
            if (not self._goes_on(t1, t2) and not self._goes_on(t1, t3)
                    and self._goes_on(t2, t3)):
                self.dropped.add("ahead" if t1 > t2 else "behind", first, message.timestamp,
                                 t1 - t2)
                start = start[1:]
        for self.count, message, t in start:
            yield from self._feed(message, t)
        self.count = current

    def _feed(self, message: can.Message, t: float) -> Iterator[tuple[can.Message, float]]:
        """One frame at replay time ``t`` [s]: fed, held for the next one to judge, or
        judged with the one held (:meth:`_resolve`)."""
        latest = self.latest
        if self.pending is None and latest - self.max_back <= t <= latest + self.max_ahead:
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


SENSOR_FIELDS = ("steering_wheel_angle", "yaw_rate", "lateral_acceleration",
                 "longitudinal_acceleration", "vehicle_speed")
"""The sensor columns of a block's drive, in the order a tick records them (and
:class:`~smo_can.io.drive_csv.Drive` takes them)."""


ESTIMATE_FIELDS = Estimate._fields
"""An :class:`~smo_can.estimation.records.Estimate`'s fields, in order (every
:data:`TRACE_COLUMNS` is one)."""


class _Ticks:
    """The ticks' outputs since the last block, as lists (the cheapest to append to): a
    :class:`ReplayBlock` for the sinks every ``size`` ticks and at :meth:`flush`."""

    def __init__(self, sinks: Sequence[ReplaySink], reference_roles: Sequence[str],
                 name: str, size: int) -> None:
        self.sinks = list(sinks)
        self.reference_roles = list(reference_roles)
        self.name = name
        self.size = size
        self.times: list[float] = []
        self.sensors: list[float] = []
        """Per tick its SENSOR_FIELDS, one after the other."""
        self.references: list[float] = []
        """Per tick a value per reference role, one after the other."""
        self.rows: list[float] = []
        """Per tick the estimate's fields (ESTIMATE_FIELDS), one after the other."""
        self.valid: list[float] = []
        self.frames: list[tuple[float, int, bytes]] = []

    def flush(self) -> None:
        """Hand the ticks since the last block to every sink as one block (none when there
        is no tick), and forget them."""
        if not self.times:
            return
        block = self._block()
        for sink in self.sinks:
            sink.block(block)
        for kept in (self.times, self.sensors, self.references, self.rows, self.valid,
                     self.frames):
            kept.clear()  # (in place: the tick loop holds these lists)

    def _block(self) -> ReplayBlock:
        n = len(self.times)
        # (flat lists: numpy converts them several times faster than lists of tuples)
        sensors = np.array(self.sensors, dtype=np.float64).reshape(n, len(SENSOR_FIELDS))
        references = np.array(self.references, dtype=np.float64).reshape(
            n, len(self.reference_roles))
        rows = np.array(self.rows, dtype=np.float64).reshape(n, len(ESTIMATE_FIELDS))
        time = np.asarray(self.times, dtype=np.float64)
        drive = Drive(
            time, sensors[:, 0], sensors[:, 1], sensors[:, 2], sensors[:, 3], sensors[:, 4],
            reference={role: references[:, i] for i, role in enumerate(self.reference_roles)},
            name=self.name,
        )
        trace = EstimateTrace(time, {column: rows[:, ESTIMATE_FIELDS.index(column)]
                                     for column in TRACE_COLUMNS},
                              np.asarray(self.valid, dtype=np.float64))
        return ReplayBlock(drive, trace, list(self.frames))


def reference_roles(processor: TickProcessor) -> list[str]:
    """The reference roles the processor's decoder maps (the reference columns of a block)."""
    return [role for role in REFERENCE_COLUMNS if role in processor.decoder.roles]


def replay_into(
    messages: Iterable[can.Message],
    processor: TickProcessor,
    sinks: Sequence[ReplaySink],
    *,
    name: str = "replay",
    progress: Callable[[float], None] | None = None,
    max_gap: float = MAX_GAP,
    max_back: float = MAX_BACK,
    max_ahead: float = MAX_AHEAD,
    progress_every: int = 20000,
    block_ticks: int | None = None,
) -> ReplayRun:
    """Run ``processor`` over ``messages`` (in timestamp order), handing the per-tick outputs
    to ``sinks`` in blocks of ``block_ticks`` ticks (None: :data:`BLOCK_TICKS`) as they are
    made (memory bounded by a block, whatever the log spans); ``progress(log time)`` is
    called every ``progress_every`` frames as they are read (up to ``CHUNK_FRAMES`` before
    they are fed: they are checked a block at a time, :mod:`smo_can.can.batch_decode`).
    ``max_gap`` [s] at most ``MAX_GAP_LIMIT``: a silence costs its length x the rate ticks."""
    if not 0.0 < max_gap <= MAX_GAP_LIMIT or not max_back >= 0.0 or not max_ahead >= 0.0:
        raise ValueError(f"max_gap {max_gap} must be in (0, {MAX_GAP_LIMIT:g}] s, max_back "
                         f"{max_back} and max_ahead {max_ahead} >= 0")
    if block_ticks is None:
        block_ticks = BLOCK_TICKS
    if block_ticks < 1:
        raise ValueError(f"block_ticks {block_ticks} must be >= 1")
    period = processor.period
    decoder = processor.decoder
    ticks = _Ticks(sinks, reference_roles(processor), name, block_ticks)
    times, valid, frames = ticks.times, ticks.valid, ticks.frames
    add_sensors, add_references = ticks.sensors.extend, ticks.references.extend
    add_estimate = ticks.rows.extend
    reference_indices = [decoder.roles.index(role) for role in ticks.reference_roles]
    cache = decoder.values
    updated = decoder.updated
    limits = decoder.limits  # (a period measured during the replay changes its entry)
    nan = np.nan
    decode = decoder.decode
    apply = decoder.apply
    planner = BatchDecoder(decoder)
    next_tick: float | None = None
    first_tick = 0.0
    tick_count = 0
    chunk: list[can.Message] = []
    chunk_times: list[float] = []

    def run_tick(now: float) -> None:
        output = processor.tick(now)
        s = decoder.fresh_sample(now) if output.input_fault else output.sample  # stale: a gap
        times.append(now)
        add_sensors((s.steering_wheel_angle, s.yaw_rate, s.lateral_acceleration,
                     s.longitudinal_acceleration, s.vehicle_speed))  # SENSOR_FIELDS order
        add_references([cache[i] if now - updated[i] <= limits[i] else nan
                        for i in reference_indices])
        add_estimate(output.estimate)  # (a tuple: its fields, in ESTIMATE_FIELDS order)
        valid.append(1.0 if output.valid else 0.0)
        for arbitration_id, data in output.frames:
            frames.append((now, arbitration_id, data))
        if len(times) >= block_ticks:
            ticks.flush()

    def feed_chunk() -> None:
        """The frames gathered so far, in order, each after the ticks due before it."""
        nonlocal next_tick, first_tick, tick_count
        for message, t, entry in zip(chunk, chunk_times, planner.plan(chunk), strict=True):
            if next_tick is None:
                first_tick = next_tick = t + TICK_PHASE * period
            while next_tick <= t:
                run_tick(next_tick)
                tick_count += 1
                next_tick = first_tick + tick_count * period  # no rounding drift over long logs
            if entry is not None:  # checked ahead (batch_decode): what depends on the past
                apply(entry[0], entry[1], entry[2], t)
            elif message.is_error_frame or message.is_remote_frame or message.is_fd:
                processor.receive(message.arbitration_id, message.data, t,
                                  is_error_frame=message.is_error_frame,
                                  is_remote_frame=message.is_remote_frame,
                                  is_extended_id=message.is_extended_id, is_fd=message.is_fd)
            else:  # what receive() does for a data frame, without the call
                decode(message.arbitration_id, message.data, t, message.is_extended_id)
        chunk.clear()
        chunk_times.clear()

    def bridge() -> None:  # the frames before a discontinuity are fed before it is bridged
        feed_chunk()
        processor.bridge()

    clock = _Clock(max_gap, max_back, max_ahead, bridge)
    for message, t in clock.timed(messages):
        chunk.append(message)
        chunk_times.append(t)
        if len(chunk) >= CHUNK_FRAMES:
            feed_chunk()
        if progress is not None and clock.count % progress_every == 0:
            progress(t)
    feed_chunk()
    if next_tick is not None:
        run_tick(next_tick)
    ticks.flush()
    return ReplayRun(clock.count, clock.discontinuities, clock.dropped,
                     measured=dict(decoder.measured))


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
    """:func:`replay_into` a :class:`Collector`: the whole replay in memory (see
    :class:`ReplayResult`)."""
    collector = Collector(name, reference_roles(processor))
    run = replay_into(messages, processor, [collector], name=name, progress=progress,
                      max_gap=max_gap, max_back=max_back, max_ahead=max_ahead,
                      progress_every=progress_every)
    return collector.result(run)


def emit(result: ReplayResult, sinks: Sequence[ReplaySink]) -> None:
    """Hand a replay kept whole (one run elsewhere, e.g. on a Dask worker) to ``sinks`` as
    one block: what they write is what :func:`replay_into` would have given them."""
    block = ReplayBlock(result.drive, result.trace, list(result.output_frames))
    if len(block.drive):
        for sink in sinks:
            sink.block(block)


def log_filter(config: CanConfig, channel: str | None = None) -> FrameFilter:
    """A log reader's filter for the frames ``config`` maps (the decoder's frame identities)
    on ``channel`` (None: any, one per mapped ID)."""
    return FrameFilter(ids=frozenset((m.frame_id, m.extended) for m in config.messages.values()),
                       channel=channel)


def replay_log_into(
    path: str | Path,
    processor: TickProcessor,
    sinks: Sequence[ReplaySink],
    *,
    input_channel: str | None = None,
    name: str | None = None,
    progress: Callable[[float], None] | None = None,
    max_gap: float = MAX_GAP,
    progress_every: int = 20000,
    block_ticks: int | None = None,
) -> ReplayRun:
    """:func:`replay_into` of a log file, reading only the frames the decoder uses (the
    others counted, not parsed) on ``input_channel`` (None: any, one per mapped ID)."""
    frames = log_filter(processor.config, input_channel)
    run = replay_into(read_log(path, frames), processor, sinks, name=name or Path(path).stem,
                      progress=progress, max_gap=max_gap, progress_every=progress_every,
                      block_ticks=block_ticks)
    run.log_frames = frames
    return run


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
    """:func:`replay_log_into` a :class:`Collector`: the whole replay in memory."""
    name = name or Path(path).stem
    collector = Collector(name, reference_roles(processor))
    run = replay_log_into(path, processor, [collector], input_channel=input_channel, name=name,
                          progress=progress, max_gap=max_gap, progress_every=progress_every)
    return collector.result(run)


def complete_rows(drive: Drive) -> np.ndarray:
    """Per row: every sensor column finite (no input stale at that tick)."""
    return (np.isfinite(drive.steering_wheel_angle) & np.isfinite(drive.yaw_rate)
            & np.isfinite(drive.lateral_acceleration)
            & np.isfinite(drive.longitudinal_acceleration) & np.isfinite(drive.vehicle_speed))


def first_complete_row(drive: Drive) -> int:
    """Index of the first row where every sensor column is finite (len(drive) if none)."""
    indices = np.flatnonzero(complete_rows(drive))
    return int(indices[0]) if indices.size else len(drive)


