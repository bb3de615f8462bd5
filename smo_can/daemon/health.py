"""Health counters of the loop and tick-cost percentiles over a fixed window (no growth)."""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field


class CostWindow:
    """The last ``size`` durations [s] (tick costs, input lags) in a preallocated ring;
    percentiles on demand."""

    def __init__(self, size: int = 2048) -> None:
        self._values = array("d", bytes(8 * size))
        self._size = size
        self._count = 0

    def add(self, cost: float) -> None:
        """Record one duration [s]."""
        self._values[self._count % self._size] = cost
        self._count += 1

    @property
    def samples(self) -> int:
        """Values recorded so far (the window holds the last ``size``)."""
        return self._count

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
    """Ticks that stopped draining at the per-tick frame limit (a flood) or time budget."""
    error_frames: dict[str, int] = field(default_factory=dict)
    """Error frames by class (bus-off, error-passive, warning, protocol, ...)."""


@dataclass(frozen=True, slots=True)
class Health:
    """One health reading of the loop, as numbers; formatted only by :meth:`fields`."""

    ticks: int
    overruns: int
    frames_in: int
    frames_out: int
    dropped: int
    rejects: dict[str, int]
    """Rejected input frames by class (only classes that occurred)."""
    stale: tuple[str, ...]
    """Input roles stale at the time of the reading."""
    valid_ticks: int
    fault_ticks: int
    bus_open: bool
    bus_state: str
    cost_p50: float
    """Tick cost median [s] over the cost window."""
    cost_p99: float
    """Tick cost 99th percentile [s]."""
    reloads: int = 0
    reload_failures: int = 0
    input_lag_p99: float | None = None
    """99th percentile [s] of the newest frame's age when a drain ends (kernel receive
    timestamps, SocketCAN only; None on other interfaces and before the first frame):
    how far the loop reads behind the bus."""

    def fields(self) -> dict[str, str]:
        """``key -> text`` for STATUS= and the health / stopped log lines (no spaces in a value)."""
        return {
            "ticks": str(self.ticks),
            "overruns": str(self.overruns),
            "in": str(self.frames_in),
            "out": str(self.frames_out),
            "dropped": str(self.dropped),
            "rejects": ",".join(f"{k}:{v}" for k, v in self.rejects.items() if v) or "0",
            "stale": ",".join(self.stale) or "-",
            "valid_ticks": str(self.valid_ticks),
            "fault_ticks": str(self.fault_ticks),
            "bus": f"{'open' if self.bus_open else 'closed'}/{self.bus_state}",
            "cost_p50_us": f"{self.cost_p50 * 1e6:.0f}",
            "cost_p99_us": f"{self.cost_p99 * 1e6:.0f}",
            "lag_p99_ms": "-" if self.input_lag_p99 is None else f"{self.input_lag_p99 * 1e3:.1f}",
            "reloads": str(self.reloads),
            "reload_failures": str(self.reload_failures),
        }

    def status_text(self) -> str:
        """The STATUS= text: ``ticks=... overruns=... ...``."""
        return " ".join(f"{k}={v}" for k, v in self.fields().items())
