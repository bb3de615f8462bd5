"""Health counters of the loop and tick-cost percentiles over a fixed window (no growth)."""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field


class CostWindow:
    """The last ``size`` tick costs [s] in a preallocated ring; percentiles on demand."""

    def __init__(self, size: int = 2048) -> None:
        self._values = array("d", bytes(8 * size))
        self._size = size
        self._count = 0

    def add(self, cost: float) -> None:
        """Record one tick's cost [s]."""
        self._values[self._count % self._size] = cost
        self._count += 1

    def percentile(self, fraction: float) -> float:
        """The ``fraction`` quantile [s] of the window (0.0 when empty)."""
        n = min(self._count, self._size)
        if n == 0:
            return 0.0
        ordered = sorted(self._values[:n])
        return ordered[min(n - 1, int(fraction * n))]


@dataclass
class BusCounters:
    """Send and receive side of the bus."""

    frames_in: int = 0
    frames_out: int = 0
    send_dropped: int = 0
    """Frames not sent: transmit buffer full (ENOBUFS) or the bus down."""
    send_errors: int = 0
    receive_errors: int = 0
    reopens: int = 0
    drain_limited: int = 0
    """Ticks that stopped draining at the per-tick frame limit (a flood)."""
    error_frames: dict[str, int] = field(default_factory=dict)
    """Error frames by class (bus-off, error-passive, warning, protocol, ...)."""
