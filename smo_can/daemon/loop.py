"""``smo-can run``: the fixed-rate loop.

Each tick, on absolute deadlines of the monotonic clock: drain the received
frames (non-blocking) into the decoder, step the estimator with the real
elapsed time, encode and send the due output frames. An overrun is counted
and logged, never caught up by a burst. WATCHDOG=1 is sent from this loop
only, and only while it keeps its deadlines.
"""

from __future__ import annotations

import math
import signal
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

import can

from smo_can.can.config import CanConfig, load_can
from smo_can.can.tick import TickProcessor
from smo_can.daemon.bus import BusFactory, BusManager
from smo_can.daemon.events import EventLog
from smo_can.daemon.health import CostWindow
from smo_can.daemon.notify import Notifier
from smo_can.errors import SmoCanError
from smo_can.estimate import Estimator
from smo_can.estimator_base import EstimatorBase
from smo_can.estimators import make_estimator
from smo_can.vehicle import VehicleConfig, load_vehicle

EXIT_OK = 0
EXIT_CONFIG = 3
"""A configuration file is missing or invalid (start-up only; a reload keeps the old one)."""
EXIT_BUS = 4
"""The bus could not be opened at start-up."""


@dataclass
class DaemonSettings:
    """What ``smo-can run`` was started with."""

    config: str | None = None
    """CAN config TOML (None: the bundled dbc/smo_can.toml)."""
    vehicle: str | None = None
    """Vehicle TOML (None: the embedded default)."""
    interface: str = "socketcan"
    channel: str = "can0"
    rate: float = 100.0
    """Loop rate [Hz]."""
    estimator: str = "smo"
    health_interval: float = 10.0
    """Seconds between health lines (and STATUS= updates)."""
    bus_options: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments for ``can.Bus`` (e.g. ``receive_own_messages``)."""
    max_ticks: int | None = None
    """Stop after this many ticks (benchmarks and tests)."""
    record_ticks: int = 0
    """Keep the start time of the first N ticks in ``Daemon.tick_starts`` (benchmarks)."""


def _copy_state(old: Estimator, new: Estimator) -> None:
    """Carry the observer state across a tuning reload (same vehicle)."""
    if isinstance(old, EstimatorBase) and isinstance(new, EstimatorBase) and type(old) is type(new):
        for name in ("lateral_velocity", "yaw_rate", "front_cornering_stiffness",
                     "rear_cornering_stiffness", "virtual_lateral_velocity", "virtual_error",
                     "_active", "_last"):
            if hasattr(old, name):
                setattr(new, name, getattr(old, name))
        new.bank.bias = old.bank.bias


class Daemon:
    """The loop and everything it owns."""

    def __init__(
        self,
        settings: DaemonSettings,
        *,
        bus_factory: BusFactory = can.Bus,
        notifier: Notifier | None = None,
        clock: Callable[[], float] = time.monotonic,
        events: EventLog | None = None,
    ) -> None:
        self.settings = settings
        self.clock = clock
        self.events = events or EventLog()
        self.notifier = notifier or Notifier()
        self.can_config, self.vehicle = self._load()  # SmoCanError: the caller exits EXIT_CONFIG
        self.estimator = make_estimator(settings.estimator, self.vehicle)
        self.processor = self._processor(self.can_config, self.estimator)
        self.bus = BusManager(settings.interface, settings.channel,
                              self.processor.decoder.input_ids, self.events,
                              factory=bus_factory, clock=clock, bus_options=settings.bus_options)
        self.period = 1.0 / settings.rate
        self.costs = CostWindow()
        self.ticks = 0
        self.overruns = 0
        self.stop_requested = False
        self.reload_requested = False
        self.channel = settings.channel
        self._now = 0.0
        self._outgoing: dict[int, can.Message] = {}
        self.tick_starts = array("d", bytes(8 * settings.record_ticks))
        """Start times [s, monotonic] of the first ``record_ticks`` ticks (preallocated)."""

    def _load(self) -> tuple[CanConfig, VehicleConfig]:
        return load_can(self.settings.config), load_vehicle(self.settings.vehicle)

    def _processor(self, config: CanConfig, estimator: Estimator) -> TickProcessor:
        return TickProcessor(config, estimator, rate=self.settings.rate,
                             minimum_speed=self.vehicle.observer.minimum_speed)

    # signals -----------------------------------------------------------------------------
    def install_signal_handlers(self) -> None:
        """SIGTERM/SIGINT stop within one tick; SIGHUP reloads the configuration."""
        def stop(signum: int, frame: FrameType | None) -> None:
            self.stop_requested = True

        def reload(signum: int, frame: FrameType | None) -> None:
            self.reload_requested = True

        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGHUP, reload)

    def reload(self) -> None:
        """Re-read the CAN config and vehicle; keep the observer state if the vehicle is the same."""
        self.notifier.reloading()
        try:
            can_config, vehicle = self._load()
        except SmoCanError as exc:
            self.events.error("reload_failed", error=str(exc), keeping="previous configuration")
            self.notifier.ready(self.status_line())
            return
        if vehicle == self.vehicle:
            estimator: Estimator = self.estimator
            kept = "all"
        else:
            estimator = make_estimator(self.settings.estimator, vehicle)
            if vehicle.vehicle == self.vehicle.vehicle:
                _copy_state(self.estimator, estimator)
                kept = "state, new tuning"
            else:
                kept = "none (vehicle changed)"
        decoder_state = (self.processor.decoder.values, self.processor.decoder.updated)
        self.vehicle = vehicle
        self.can_config = can_config
        self.estimator = estimator
        processor = self._processor(can_config, estimator)
        if processor.decoder.roles == self.processor.decoder.roles:
            processor.decoder.values[:] = decoder_state[0]
            processor.decoder.updated[:] = decoder_state[1]
        self.processor = processor
        self.bus.set_receive_ids(processor.decoder.input_ids)
        self.events.info("reloaded", config=can_config.source, vehicle=vehicle.name,
                         observer_state=kept)
        self.notifier.ready(self.status_line())

    # the loop ----------------------------------------------------------------------------
    def _receive(
        self, arbitration_id: int, data: bytes | bytearray, is_error: bool, is_remote: bool
    ) -> None:
        self.processor.receive(arbitration_id, data, self._now, is_error_frame=is_error,
                               is_remote_frame=is_remote)

    def _messages(self, frames: list[tuple[int, bytes]], now: float) -> list[can.Message]:
        """python-can messages for the frames, one reused object per ID (no per-tick growth)."""
        out = []
        cache = self._outgoing
        for arbitration_id, data in frames:
            message = cache.get(arbitration_id)
            if message is None:
                message = can.Message(arbitration_id=arbitration_id, data=data,
                                      is_extended_id=False, channel=self.channel, is_rx=False)
                cache[arbitration_id] = message
            else:
                message.data = bytearray(data)
                message.dlc = len(data)
            message.timestamp = now
            out.append(message)
        return out

    def status_line(self) -> str:
        """The health summary (STATUS= and the periodic health event)."""
        c = self.processor.counters
        d = self.processor.decoder.counters
        b = self.bus.counters
        stale = self.processor.decoder.stale_roles(self.clock())
        rejects = ",".join(f"{k}:{v}" for k, v in d.rejects.items() if v) or "0"
        return (f"ticks={self.ticks} overruns={self.overruns} in={b.frames_in} out={b.frames_out} "
                f"dropped={b.send_dropped} rejects={rejects} stale={','.join(stale) or '-'} "
                f"valid_ticks={c.estimator_steps} fault_ticks={c.input_fault_ticks} "
                f"bus={'open' if self.bus.is_open else 'closed'}/{self.bus.state} "
                f"cost_p50_us={self.costs.percentile(0.5) * 1e6:.0f} "
                f"cost_p99_us={self.costs.percentile(0.99) * 1e6:.0f}")

    def run(self) -> int:
        """Open the bus and loop until asked to stop; returns the exit code."""
        if not self.bus.open():
            self.events.error("startup_failed", reason="bus did not open", channel=self.channel)
            return EXIT_BUS
        clock = self.clock
        period = self.period
        watchdog = self.notifier.watchdog_interval
        ping_every = None if watchdog is None else watchdog / 2.0
        last_ping = -math.inf
        last_health = clock()
        deadline = clock()
        ready = False
        self.events.info("started", rate_hz=self.settings.rate, estimator=self.settings.estimator,
                         vehicle=self.vehicle.name, config=self.can_config.source)
        try:
            while not self.stop_requested:
                now = clock()
                self._now = now
                start = now
                self.bus.maintain()
                self.bus.drain(self._receive)
                output = self.processor.tick(now)
                if output.frames:
                    self.bus.send(self._messages(output.frames, now))
                if self.ticks < self.settings.record_ticks:
                    self.tick_starts[self.ticks] = start
                self.ticks += 1
                end = clock()
                self.costs.add(end - start)
                if not ready:
                    self.notifier.ready(self.status_line())
                    ready = True
                if self.reload_requested:
                    self.reload_requested = False
                    self.reload()
                deadline += period
                on_time = end <= deadline
                if not on_time:
                    self.overruns += 1
                    self.events.warning("overrun", tick=self.ticks,
                                        late_ms=(end - deadline) * 1e3, overruns=self.overruns)
                    if end - deadline > period:  # a whole period lost: restart the grid
                        deadline = end
                if ping_every is not None and on_time and end - last_ping >= ping_every:
                    self.notifier.watchdog()
                    last_ping = end
                if end - last_health >= self.settings.health_interval:
                    last_health = end
                    line = self.status_line()
                    self.events.info("health", **dict(kv.split("=", 1) for kv in line.split()))
                    self.notifier.status(line)
                if self.settings.max_ticks is not None and self.ticks >= self.settings.max_ticks:
                    break
                delay = deadline - clock()
                if delay > 0.0:
                    time.sleep(delay)
        finally:
            self.shutdown()
        return EXIT_OK

    def shutdown(self) -> None:
        """STOPPING=1, a last invalid-status frame, the bus closed."""
        self.notifier.stopping()
        now = self.clock()
        if self.bus.is_open:
            self.bus.send(self._messages(self.processor.final_frames(), now))
        self.events.info("stopped", **dict(kv.split("=", 1) for kv in self.status_line().split()))
        self.bus.close()
        self.notifier.close()

