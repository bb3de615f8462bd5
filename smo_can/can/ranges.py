"""A DBC signal's range: the one its bits can carry, and whether the DBC's is real.

Published DBCs (opendbc's above all) often give ranges that are decoration: ``[0|0]``, or
``[0|65535]`` on a signal whose offset makes it signed (Toyota's ACCEL_Y: 10 bits, factor
0.03589, offset -18.375, so -18.375..18.34 m/s^2). Rejecting frames by such a range rejects
every frame with a negative value; so does ``[0|255]`` on a signed signal (the Hyundai CAN FD
STEERING_ANGLE: 16 bits signed, 0.1 deg, so -3276.8..3276.7). A range is taken as the
signal's own unless it cannot be one (:func:`decorative_reason`); then it is not used for
rejection and the CAN config warns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cantools.database.can import Signal

RANGE_TOLERANCE = 1e-9
"""Slack [DBC unit] on each end of a range check (a value on the end is in range)."""


@dataclass(frozen=True, slots=True)
class Span:
    """The physical values a signal's raw bits can carry [DBC unit], low <= high."""

    low: float
    high: float
    step: float
    """One raw step (|factor|) [DBC unit]."""

    def describe(self, unit: str) -> str:
        """``-18.375..18.34 m/s^2``."""
        return f"{self.low:.6g}..{self.high:.6g}{' ' + unit if unit else ''}"


def raw_span(signal: Signal) -> Span | None:
    """The physical span of an integer signal's raw values (None for a float signal)."""
    if signal.is_float:
        return None
    bits = signal.length
    low_raw = -(1 << (bits - 1)) if signal.is_signed else 0
    high_raw = (1 << (bits - 1)) - 1 if signal.is_signed else (1 << bits) - 1
    factor, offset = float(signal.scale), float(signal.offset)
    ends = sorted((low_raw * factor + offset, high_raw * factor + offset))
    return Span(ends[0], ends[1], abs(factor))


def decorative_reason(signal: Signal) -> str | None:
    """Why the DBC's range of ``signal`` cannot be the signal's own (None: it can, or there is
    none): min = max (``[0|0]``), min > max, or a range that claims values its bits cannot
    carry while it excludes values they can (``[0|65535]`` on an offset signal: written as
    raw limits, it would reject every negative value), or a signed signal's range without a
    negative value (its sign bit would be for nothing: ``[0|255]`` on a signed angle)."""
    low, high = signal.minimum, signal.maximum
    if low is None or high is None:
        return None
    low, high = float(low), float(high)
    if low == high:
        return "its min equals its max"
    if low > high:
        return "its min is above its max"
    span = raw_span(signal)
    if span is None:
        return None
    beyond = low < span.low - span.step or high > span.high + span.step
    excludes = low > span.low + RANGE_TOLERANCE or high < span.high - RANGE_TOLERANCE
    if beyond and excludes:
        return f"its bits carry {span.describe(signal.unit or '')}"
    if signal.is_signed and low >= 0.0 > span.low:
        return (f"it has no negative value, yet the signal is signed: its bits carry "
                f"{span.describe(signal.unit or '')}")
    return None


def dbc_range(signal: Signal) -> tuple[float, float]:
    """The DBC's range of ``signal`` with the tolerance, (-inf, inf) where an end is absent."""
    low = -math.inf if signal.minimum is None else float(signal.minimum)
    high = math.inf if signal.maximum is None else float(signal.maximum)
    return low - RANGE_TOLERANCE, high + RANGE_TOLERANCE


@dataclass(frozen=True, slots=True)
class ClipEnds:
    """Where a single-signal input sits on an end of its signal's range [SI]: a sender clips
    there (a Hyundai's LAT_ACCEL at 10.23 m/s^2), so a value on an end says only that the
    car's is at least that. An end that is 0 (an unsigned speed at a stop) is none: +-inf."""

    low: float
    high: float
    tolerance: float
    """Half a raw step [SI]: a value within it of an end is on the end."""


def clip_ends(signal: Signal, low: float, high: float, scale: float, offset: float, *,
              sign_bit: bool = False) -> ClipEnds | None:
    """The :class:`ClipEnds` of an integer ``signal`` mapped as SI = value x ``scale`` +
    ``offset``: the raw values nearest the ends of its accepted range ``low``..``high`` [DBC
    unit] (+-inf where the DBC's is none or decoration) that its bits carry; ``sign_bit``: a
    magnitude whose sign another signal carries (``reverse_signal``), its ends +-the top.
    None for a float signal."""
    span = raw_span(signal)
    if span is None:
        return None
    factor, dbc_offset = float(signal.scale), float(signal.offset)
    bottom = max(low, span.low) if math.isfinite(low) else span.low
    top = min(high, span.high) if math.isfinite(high) else span.high
    raw_bottom, raw_top = (bottom - dbc_offset) / factor, (top - dbc_offset) / factor
    if not all(math.isfinite(x) for x in (raw_bottom, raw_top, span.low, span.high)):
        return None  # (an absurd DBC factor: its values are refused as non-finite anyway)
    # the raw values inside the range nearest its ends (a DBC end off the raw grid)
    if factor > 0:
        first, last = math.ceil(raw_bottom - 1e-6), math.floor(raw_top + 1e-6)
    else:
        first, last = math.floor(raw_bottom + 1e-6), math.ceil(raw_top - 1e-6)
    ends = sorted(raw * factor * scale + dbc_offset * scale + offset for raw in (first, last))
    tolerance = 0.5 * span.step * abs(scale)
    lowest, highest = ends
    if sign_bit:
        highest = max(abs(lowest), abs(highest))
        lowest = -highest
    return ClipEnds(-math.inf if abs(lowest) <= tolerance else lowest,
                    math.inf if abs(highest) <= tolerance else highest, tolerance)
