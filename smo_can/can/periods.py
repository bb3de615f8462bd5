"""A message's period measured from the frames themselves.

No opendbc DBC carries cycle times (GenMsgCycleTime), and a mapping need not give them: the
period of each mapped role is then measured from windows of ``MEASURED_INTERVALS`` intervals
between the frames that carry it (their mean without the gaps: a dropped frame does not
move it), the first as soon as it is full, a later one taken when it differs from the period in
use by more than MISMATCH_RATIO (an ECU that starts slow, then sends at its rate). A
measured period far from a mapped one is worth a warning: the staleness limits would be
wrong. Pure: timestamps in, numbers out.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

MEASURED_INTERVALS = 16
"""Intervals between a role's frames its period is measured over (0.2 s at 80 Hz)."""
GAP_RATIO = 2.5
"""An interval more than this factor above the median is a gap, not the period."""
MISMATCH_RATIO = 1.5
"""A measured period more than this factor from the mapped one is a mismatch."""


def _percentile(ordered: Sequence[float], share: float) -> float:
    """The ``share`` percentile of sorted values, interpolated linearly (numpy's default)."""
    position = share * (len(ordered) - 1)
    below = int(position)
    above = min(below + 1, len(ordered) - 1)
    return ordered[below] + (position - below) * (ordered[above] - ordered[below])


def period_of(intervals: Sequence[float]) -> tuple[float, float]:
    """(period, jitter) [s] of frame intervals: the mean of the positive intervals up to
    GAP_RATIO times their median (a dropped frame or a silence does not count; a 12.5 ms
    message sent from a 10 ms task, 10-10-10-20, is 12.5 ms and not 10 or 20 by window),
    the mean of all when fewer than half are positive (a logger stamping frames in
    batches), and half the spread between their 10th and 90th percentiles. Pure Python for a window (a few
    microseconds on the tick), numpy for a whole log's."""
    if len(intervals) > 256:
        values = np.asarray(intervals, dtype=np.float64)
        positive = np.sort(values[values > 0.0]).tolist()
        mean, smallest, largest = ((float(values.mean()), float(values.min()),
                                    float(values.max())) if values.size else (0.0, 0.0, 0.0))
    else:
        positive = sorted(v for v in intervals if v > 0.0)
        mean = sum(intervals) / len(intervals) if intervals else 0.0
        smallest, largest = (min(intervals), max(intervals)) if intervals else (0.0, 0.0)
    if not positive:
        return math.nan, math.nan
    if 2 * len(positive) < len(intervals):
        return mean, 0.5 * (largest - smallest)
    ceiling = GAP_RATIO * _percentile(positive, 0.5)
    regular = [v for v in positive if v <= ceiling]
    return (sum(regular) / len(regular),
            0.5 * (_percentile(positive, 0.9) - _percentile(positive, 0.1)))


@dataclass(frozen=True, slots=True)
class MeasuredPeriod:
    """What the frames say a role's period is."""

    role: str
    message: str
    period: float
    """Measured period [s] (mean interval without the gaps)."""
    jitter: float
    """Half the 10-90 % spread of the intervals [s]."""
    intervals: int
    """How many intervals it was measured over."""
    expected: float | None
    """The period of the config or the DBC [s] (None: none; the measured one is used)."""

    @property
    def mismatch(self) -> bool:
        """True when an expected period exists and the measured one is far from it."""
        if self.expected is None:
            return False
        ratio = self.period / self.expected
        return not 1.0 / MISMATCH_RATIO <= ratio <= MISMATCH_RATIO

    def toml(self) -> str:
        """The line that pins it in a CAN config, and where it goes."""
        return f"period = {round(self.period, 4):g} in [messages.{self.message}]"

    def describe(self, roles: Sequence[str] = ()) -> str:
        """One line for a summary or an event (``roles``: of the message, default its own)."""
        text = (f"{self.message} ({', '.join(roles or [self.role])}): period "
                f"{1e3 * self.period:.3g} ms measured over {self.intervals} intervals "
                f"(jitter {1e3 * self.jitter:.2g} ms)")
        if self.expected is None:
            return f"{text}; pin it: {self.toml()}"
        if self.mismatch:
            return (f"{text}, but {1e3 * self.expected:.3g} ms expected: check period in "
                    f"[messages.{self.message}] (the staleness limits follow it)")
        return text


def by_message(measured: Iterable[MeasuredPeriod]) -> list[tuple[MeasuredPeriod, list[str]]]:
    """The measured periods one per message (the first role's), with every role of it."""
    grouped: dict[str, tuple[MeasuredPeriod, list[str]]] = {}
    for item in measured:
        grouped.setdefault(item.message, (item, []))[1].append(item.role)
    return list(grouped.values())


class PeriodMeter:
    """Collects one role's (or one message's) frame times, a window of
    MEASURED_INTERVALS intervals at a time."""

    __slots__ = ("_times",)

    def __init__(self) -> None:
        self._times: list[float] = []

    def add(self, timestamp: float) -> list[float] | None:
        """Take one frame time [s]; a full window's intervals, else None (the next window
        starts at this frame). A time before the previous one (a bridged clock) starts over."""
        times = self._times
        if times and timestamp < times[-1]:
            times.clear()
        times.append(timestamp)
        if len(times) <= MEASURED_INTERVALS:
            return None
        intervals = [b - a for a, b in itertools.pairwise(times)]
        del times[:-1]
        return intervals

    def clear(self) -> None:
        """Forget the times collected (after a discontinuity of the clock)."""
        self._times.clear()
