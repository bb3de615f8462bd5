"""``smo-can run``: the fixed-rate loop, in three steps per pass.

- **tick** (:meth:`Daemon.tick`): drain the received frames (non-blocking) into the
  decoder, step the estimator with the elapsed time, encode and send the due output frames.
- **pace** (:meth:`Daemon.pace`, :meth:`Daemon.wait`): absolute deadlines on the clock;
  an overrun is counted and logged, never caught up by a burst.
- **housekeeping** (:meth:`Daemon.housekeeping`): READY=1 after the first tick, WATCHDOG=1
  only while the loop keeps its deadlines, the health line (numbers in :class:`Health`,
  formatted only for STATUS= and the log), reloads: SIGHUP starts a worker thread that
  loads and validates the files off the tick path; the result is swapped in here, between
  two ticks, or refused (logged, the old configuration kept); and the state file.

Estimator state (:mod:`smo_can.estimation.state`): a reload with the same vehicle file keeps
the estimator itself; one that changes only the tuning (``[vehicle]`` parameters equal)
restores the old estimator's whole :meth:`~smo_can.estimation.base.EstimatorBase.snapshot`
into the newly tuned one, its learned parameters clamped into the new bounds; another
vehicle starts fresh. With ``--state FILE`` the learned part is restored at start (after
the checks of :func:`smo_can.io.state_file.load_state_file`; a state that fails one is
ignored with one ``event=state_ignored`` naming the reason) and written atomically from
the housekeeping every ``state_interval`` seconds when it changed, and at stop. The state
file is locked for the daemon's life (:class:`~smo_can.io.state_file.StateFileLock`: a
second daemon on it exits 3) and is never one of the files read (the vehicle TOML, the CAN
config, a DBC: refused at start and on a reload).

The clock and the sleep are injected (``time.monotonic`` / ``time.sleep`` by default): the
tests run the loop on a fake clock (:func:`smo_can.testing.harness.run_stepped`).
"""

from __future__ import annotations

import gc
import logging
import math
import os
import signal
import sys
import threading
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass, field
from types import FrameType
from typing import Any, TypeVar

import can

from smo_can.can import periods
from smo_can.can.config import CanConfig, load_can
from smo_can.can.drive_log import output_extended_ids
from smo_can.can.tick import TickProcessor
from smo_can.daemon.bus import BusFactory, BusManager
from smo_can.daemon.events import EventLog
from smo_can.daemon.health import CostWindow, Health
from smo_can.daemon.notify import SystemdNotifier
from smo_can.errors import ConfigError, SmoCanError
from smo_can.estimation.base import EstimatorBase
from smo_can.estimation.findings import estimator_findings
from smo_can.estimation.records import Estimator
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.state import LearnedState, StateFileMissing, StateRejected
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.exit_codes import EXIT_BUS, EXIT_CONFIG, EXIT_OK
from smo_can.io.files import same_file
from smo_can.io.state_file import (
    DEFAULT_MAX_AGE,
    StateFileLock,
    load_state_file,
    sync_state_file,
    write_state_file,
)
from smo_can.io.vehicle_toml import load_vehicle

__all__ = ["EXIT_BUS", "EXIT_CONFIG", "EXIT_OK", "Daemon", "DaemonSettings", "load_configuration"]

DRAIN_PERIODS = 2.0
"""Periods [-] one tick's drain may read frames for (its budget: this over the loop rate).
Frames that arrive as fast as the machine reads them would otherwise hold one drain, and
the estimate, for as long as they come. Longer than a period, so that the reads keep the
socket's share of the time (shorter, the kernel drops frames): a tick at least every ~2 periods
(docs/decisions/0004, 'DRAIN_PERIODS'). Such a tick overruns, so a backlog that lasts sends
no WATCHDOG=1 and systemd restarts the service after WatchdogSec; frames read as they come
are current, a backlog's are late (``lag_p99_ms`` in the health line)."""

RELOAD_SWITCH_INTERVAL = 0.0005
"""GIL switch interval [s] while a reload worker runs (CPython's default: 5 ms): the loop
thread waits at most this long for the GIL after each socket call or sleep. The cyclic
garbage collector is off meanwhile (its full passes over a big DBC's growing parse hold the
GIL for many ticks), and what the parse left is frozen out of its scans afterwards
(cantools' objects are freed by reference counting: no growth over reloads;
docs/decisions/0004, 'RELOAD_SWITCH_INTERVAL')."""

_T = TypeVar("_T")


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
    state: str | None = None
    """State file of the learned parameters (None: none kept across restarts)."""
    state_interval: float = 5.0
    """Seconds between writes of the state file (only when the learned values changed)."""
    state_max_age: float = DEFAULT_MAX_AGE
    """A state file older than this [s] is ignored at start."""


def _loaded(what: str, path: str | None, load: Callable[[str | None], _T]) -> _T:
    """``load(path)``; whatever goes wrong is a ConfigError naming the file."""
    name = path if path is not None else f"bundled {what}"
    try:
        return load(path)
    except SmoCanError:
        raise
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{name}: {what} is not UTF-8 text (byte {exc.object[exc.start]:#04x} "
                          f"at offset {exc.start})") from exc
    except Exception as exc:  # a loader's own bug must not crash the daemon or show a traceback
        raise ConfigError(f"{name}: invalid {what} ({type(exc).__name__}: {exc})") from exc


def _check_state_is_no_input(settings: DaemonSettings, config: CanConfig) -> None:
    """Refuse a state file that is one of the files read (the vehicle TOML, the CAN config,
    a DBC): it is replaced at every write, so the next start would find JSON there."""
    state = settings.state
    if state is None:
        return
    inputs = [settings.vehicle, settings.config, config.source, config.dbc_path,
              config.output_dbc_path]
    for source in inputs:
        if source is not None and same_file(state, source):
            raise ConfigError(f"{state}: --state names an input file ({source}); refusing to "
                              "overwrite it, choose another state file path")


def load_configuration(settings: DaemonSettings) -> tuple[CanConfig, VehicleConfig]:
    """The CAN config and the vehicle of ``settings``; any failure is a ConfigError."""
    return (_loaded("CAN config file", settings.config, load_can),
            _loaded("vehicle file", settings.vehicle, load_vehicle))


@dataclass
class _Configuration:
    """A loaded and validated configuration, ready to be swapped in between two ticks."""

    can_config: CanConfig
    vehicle: VehicleConfig
    estimator: Estimator
    """A fresh estimator for ``vehicle`` (unused when the vehicle did not change)."""
    processor: TickProcessor


class _ReloadWorker:
    """Runs ``prepare`` in a thread of its own; the loop polls :attr:`done`."""

    def __init__(self, prepare: Callable[[], _Configuration]) -> None:
        self.configuration: _Configuration | None = None
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(prepare,),
                                        name="smo-can-reload", daemon=True)
        self._thread.start()

    def _run(self, prepare: Callable[[], _Configuration]) -> None:
        try:
            self.configuration = prepare()
        except BaseException as exc:  # reported by the loop, never raised in the worker
            self.error = exc

    @property
    def done(self) -> bool:
        """True when the worker has finished (with a configuration or an error)."""
        return not self._thread.is_alive()

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the worker; True when it has finished."""
        self._thread.join(timeout)
        return self.done


class Daemon:
    """The loop and everything it owns."""

    def __init__(
        self,
        settings: DaemonSettings,
        *,
        bus_factory: BusFactory = can.Bus,
        notifier: SystemdNotifier | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], object] = time.sleep,
        events: EventLog | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.settings = settings
        self.clock = clock
        self.sleep = sleep
        self.wall_clock = wall_clock
        """Unix time [s]: the state file's age."""
        self.events = events or EventLog(clock=clock)
        self.notifier = notifier or SystemdNotifier()
        configuration = self._prepare()  # ConfigError: the caller exits EXIT_CONFIG
        self.can_config = configuration.can_config
        self.vehicle = configuration.vehicle
        self.estimator = configuration.estimator
        self.processor = configuration.processor
        self.bus = BusManager(settings.interface, settings.channel,
                              self.processor.decoder.frame_keys, self.events,
                              factory=bus_factory, clock=clock, bus_options=settings.bus_options,
                              drain_budget=DRAIN_PERIODS / settings.rate,
                              wall_clock=wall_clock, fd=bool(self.can_config.fd_keys))
        self.period = 1.0 / settings.rate
        self.costs = CostWindow()
        self.ticks = 0
        self.overruns = 0
        self.reloads = 0
        """Reloads swapped in."""
        self.reload_failures = 0
        """Reloads refused (the old configuration kept)."""
        self.last_reload_error: str | None = None
        self.stop_requested = False
        self.reload_requested = False
        self.channel = settings.channel
        self._now = 0.0
        self._outgoing: dict[int, can.Message] = {}
        self._extended_outputs = output_extended_ids(self.can_config)
        """The output ID numbers the output DBC has as 29-bit."""
        self.tick_starts = array("d", bytes(8 * settings.record_ticks))
        """Start times [s, the clock] of the first ``record_ticks`` ticks (preallocated)."""
        watchdog = self.notifier.watchdog_interval
        self._ping_every = None if watchdog is None else watchdog / 2.0
        self._deadline = 0.0
        self._last_ping = -math.inf
        self._last_health = 0.0
        self._offset_learned_time: float | None = None
        """The yaw-rate offset learner's learned time [s] when last reported (None: not yet
        read): a change is a stop's offset merged, logged as one event."""
        self._ready = False
        self._mapping_revision = 0
        """The tick's mapping_revision when last reported."""
        self._worker: _ReloadWorker | None = None
        self._switch_interval = sys.getswitchinterval()
        self._gc_enabled = gc.isenabled()
        self.state_writes = 0
        """State files written."""
        self.state_write_failures = 0
        self._state_written: LearnedState | None = None
        self._state_synced = True
        self._last_state_save = 0.0
        self._state_lock: StateFileLock | None = None
        if settings.state is not None:
            self._state_lock = StateFileLock(settings.state)  # ConfigError: another daemon's
            if self._state_lock.error is not None:
                self.events.warning("state_unlocked", path=settings.state,
                                    error=self._state_lock.error)
            self._restore_state(settings.state)

    # configuration -----------------------------------------------------------------------
    def _prepare(self) -> _Configuration:
        """Load and validate the files, build estimator and tick (any thread; touches no state)."""
        settings = self.settings
        can_config, vehicle = load_configuration(settings)
        _check_state_is_no_input(settings, can_config)
        try:
            estimator = make_estimator(settings.estimator, vehicle)
            processor = TickProcessor(can_config, estimator, rate=settings.rate,
                                      minimum_speed=vehicle.observer.minimum_speed)
        except SmoCanError:
            raise
        except Exception as exc:
            raise ConfigError(f"{settings.vehicle or 'bundled vehicle'} with "
                              f"{settings.config or 'the bundled CAN config'}: cannot build the "
                              f"{settings.estimator} estimator ({type(exc).__name__}: {exc})"
                              ) from exc
        return _Configuration(can_config, vehicle, estimator, processor)

    def _carried(self, new: _Configuration) -> tuple[Estimator, str]:
        """The estimator to go on with after a reload, and what it kept of the old one."""
        old = self.estimator
        if new.vehicle == self.vehicle:
            return old, "all"
        estimator = new.estimator
        if new.vehicle.vehicle != self.vehicle.vehicle:
            return estimator, "none (vehicle changed)"
        if not (isinstance(old, EstimatorBase) and isinstance(estimator, EstimatorBase)):
            return estimator, "none (the estimator keeps no state)"
        try:  # the same car, another tuning: the whole state, learned values clamped
            estimator.restore(old.snapshot())
        except StateRejected as exc:  # cannot happen: same estimator, same vehicle
            estimator.reset()
            return estimator, f"none ({exc.reason})"
        return estimator, "all, new tuning"

    def _swap(self, new: _Configuration) -> None:
        """Put a prepared configuration in place (between two ticks, in the loop's thread)."""
        vehicle = new.vehicle
        estimator, kept = self._carried(new)
        old = self.processor
        processor = new.processor
        processor.estimator = estimator
        processor.decoder.carry_over(old.decoder)
        processor.counters = old.counters
        self._mapping_revision = 0  # a new mapping is judged anew
        self.vehicle = vehicle
        self.can_config = new.can_config
        self._outgoing.clear()  # (the output DBC may give an ID another format)
        self._extended_outputs = output_extended_ids(new.can_config)
        self.estimator = estimator
        self.processor = processor
        self.bus.set_receive_ids(processor.decoder.frame_keys, fd=bool(new.can_config.fd_keys))
        self.reloads += 1
        self.events.info("reloaded", config=new.can_config.source, vehicle=vehicle.name,
                         observer_state=kept)
        self._warn_config(new.can_config)
        self.notifier.ready(self.status_line())

    def _warn_config(self, config: CanConfig) -> None:
        """One ``config_warning`` event per warning of the CAN config (what a published DBC
        lacks or gets wrong: unused messages' problems, decorative ranges)."""
        for warning in config.warnings:  # not rate-limited: each says something else, once
            self.events.log(logging.WARNING, "config_warning", False,
                            {"config": config.source, "warning": warning})

    def _report_periods(self) -> None:
        """One event per message whose period was measured since the last look:
        ``period_measured`` (with the line that pins it when none was configured), or
        ``period_mismatch`` when it is far from the configured or DBC one."""
        decoder = self.processor.decoder
        for measured, roles in periods.by_message(decoder.new_periods):
            fields = dict(message=measured.message, roles=",".join(roles),
                          period_ms=1e3 * measured.period, jitter_ms=1e3 * measured.jitter)
            if measured.mismatch and measured.expected is not None:
                self.events.log(logging.WARNING, "period_mismatch", False,
                                {**fields, "expected_ms": 1e3 * measured.expected})
            else:
                self.events.info("period_measured", **fields,
                                 **({"pin": measured.toml()} if measured.expected is None else {}))
        decoder.new_periods.clear()

    def _report_mapping(self) -> None:
        """``mapping_contradicted`` (naming each role and what to fix) when the inputs start
        to contradict each other, ``mapping_consistent`` when they agree again."""
        processor = self.processor
        self._mapping_revision = processor.mapping_revision
        found = processor.mapping_findings
        if not found:
            self.events.info("mapping_consistent", estimate="valid again when the rest allows")
            return
        for finding in found:
            self.events.log(logging.ERROR, "mapping_contradicted", False, {
                "role": finding.role, "kind": finding.kind, "scale_factor": finding.factor,
                "evidence": finding.evidence, "estimate": "invalid (InputFault=1)"})

    def _refuse(self, exc: BaseException) -> None:
        self.reload_failures += 1
        text = str(exc) if isinstance(exc, SmoCanError) else f"{type(exc).__name__}: {exc}"
        self.last_reload_error = text
        # not rate-limited: each refusal answers an operator's reload
        self.events.log(logging.ERROR, "reload_failed", False,
                        {"error": text, "keeping": "previous configuration"})
        self.notifier.ready(self.status_line())

    def reload(self) -> bool:
        """Load and swap in the configuration now, in the calling thread; False when refused.

        The loop does not call this: SIGHUP starts a worker (see :meth:`housekeeping`).
        """
        self.notifier.reloading()
        try:
            configuration = self._prepare()
        except Exception as exc:
            self._refuse(exc)
            return False
        self._swap(configuration)
        return True

    @property
    def reload_in_progress(self) -> bool:
        """True while a reload worker has not been swapped in or refused yet."""
        return self._worker is not None

    def wait_for_reload(self, timeout: float | None = None) -> bool:
        """Wait until the running reload worker has finished (tests); True when none is left."""
        worker = self._worker
        return worker is None or worker.join(timeout)

    def _reload_step(self) -> None:
        """Swap in (or refuse) a finished reload; start one when SIGHUP asked for it."""
        worker = self._worker
        if worker is not None and worker.done:
            self._worker = None
            self._end_reload(freeze=True)
            if worker.configuration is not None:
                self._swap(worker.configuration)
            else:
                self._refuse(worker.error or RuntimeError("the reload worker ended"))
            worker = None
        if worker is None and self.reload_requested:
            self.reload_requested = False  # a SIGHUP during the load starts another one after it
            self.notifier.reloading()
            self._begin_reload()
            self._worker = _ReloadWorker(self._prepare)

    def _begin_reload(self) -> None:
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch_interval, RELOAD_SWITCH_INTERVAL))
        self._gc_enabled = gc.isenabled()
        gc.disable()

    def _end_reload(self, *, freeze: bool) -> None:
        sys.setswitchinterval(self._switch_interval)
        if freeze:  # O(1): the parse's objects are not scanned by the next collections (the
            gc.freeze()  # old configuration, frozen too, goes by refcount: it holds no cycle)
        if self._gc_enabled:
            gc.enable()

    # the state file ------------------------------------------------------------------------
    def _restore_state(self, path: str) -> None:
        """Start from the learned state in ``path`` if it passes the checks; else log why not."""
        estimator = self.estimator
        if not isinstance(estimator, EstimatorBase):
            self.events.info("state_ignored", path=path, reason="the estimator keeps no state")
            return
        try:
            state, age = load_state_file(path, estimator.learned(), estimator.learned_bounds(),
                                         now=self.wall_clock(),
                                         max_age=self.settings.state_max_age)
            estimator.restore_learned(state)
        except StateFileMissing as exc:
            self.events.info("state_ignored", path=path, reason=exc.reason)
        except StateRejected as exc:
            self.events.warning("state_ignored", path=path, reason=exc.reason)
        except Exception as exc:  # never a crash over a state file
            self.events.warning("state_ignored", path=path,
                                reason=f"{type(exc).__name__}: {exc}")
        else:
            self._state_written = estimator.learned()
            self.events.info("state_restored", path=path, age_h=age / 3600.0,
                             **state.as_dict())

    def save_state(self, *, durable: bool = False) -> bool:
        """Write the learned state to the state file if it changed; False when that failed.

        ``durable`` (at stop): fsynced, also a file written earlier and unchanged since.
        """
        path = self.settings.state
        estimator = self.estimator
        if path is None or not isinstance(estimator, EstimatorBase):
            return True
        state = estimator.learned()
        try:
            if state == self._state_written:
                if durable and not self._state_synced:
                    sync_state_file(path)
                    self._state_synced = True
                return True
            write_state_file(path, state, self.wall_clock(), durable=durable)
        except (OSError, ValueError) as exc:
            self.state_write_failures += 1
            error = (f"{exc.strerror} ({os.fspath(exc.filename)})"
                     if isinstance(exc, OSError) and exc.strerror and exc.filename else str(exc))
            self.events.warning("state_write_failed", path=path, error=error,
                                failures=self.state_write_failures)
            return False
        self._state_written = state
        self._state_synced = durable
        self.state_writes += 1
        return True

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

    # health ------------------------------------------------------------------------------
    def health(self) -> Health:
        """The loop's health now, as numbers."""
        processor = self.processor
        c = processor.counters
        b = self.bus.counters
        rejects = {k: v for k, v in processor.decoder.counters.rejects.items() if v}
        findings = estimator_findings(processor.estimator)
        # values that passed E2E and the DBC but no car makes
        rejects.update({f"implausible_{k}": v for k, v in findings.implausible})
        if findings.inconsistent_ticks:
            rejects["inconsistent_ay_ur"] = findings.inconsistent_ticks
        # ticks an input was stuck (fresh frames, a frozen value)
        rejects.update({f"stuck_{k}": v for k, v in findings.stuck})
        if findings.drifting_ticks:  # a yaw rate walking away from steering and a_y
            rejects["drifting_yaw_rate"] = findings.drifting_ticks
        # ticks an input sat on its signal's range end (clipped by the sender)
        rejects.update({f"clipped_{k}": v for k, v in c.clipped.items()})
        return Health(
            ticks=self.ticks, overruns=self.overruns, frames_in=b.frames_in,
            frames_out=b.frames_out, dropped=b.send_dropped,
            rejects=rejects,
            stale=tuple(processor.decoder.stale_roles(self.clock())),
            valid_ticks=c.estimator_steps, fault_ticks=c.input_fault_ticks,
            bus_open=self.bus.is_open, bus_state=self.bus.state,
            cost_p50=self.costs.percentile(0.5), cost_p99=self.costs.percentile(0.99),
            reloads=self.reloads, reload_failures=self.reload_failures,
            input_lag_p99=self.bus.input_lag.percentile(0.99) if (
                self.bus.input_lag.samples) else None,
        )

    def status_line(self) -> str:
        """The health summary as STATUS= text."""
        return self.health().status_text()

    # the loop ----------------------------------------------------------------------------
    def _receive(
        self, arbitration_id: int, data: bytes | bytearray, is_error: bool, is_remote: bool,
        is_extended: bool, arrival: float, is_fd: bool = False,
    ) -> None:
        # A frame's time is when the kernel received it (SocketCAN), else this tick's: a
        # frame read late from a backlog is as old as it is, and stales its input (never
        # later than the tick: a wall-clock step; NaN compares False)
        now = self._now
        self.processor.receive(arbitration_id, data, arrival if arrival < now else now,
                               is_error_frame=is_error, is_remote_frame=is_remote,
                               is_extended_id=is_extended, is_fd=is_fd)

    def _messages(self, frames: list[tuple[int, bytes]], now: float) -> list[can.Message]:
        """python-can messages for the frames, one reused object per ID (no per-tick growth)."""
        out = []
        cache = self._outgoing
        for arbitration_id, data in frames:
            message = cache.get(arbitration_id)
            if message is None:
                message = can.Message(arbitration_id=arbitration_id, data=data,
                                      is_extended_id=arbitration_id in self._extended_outputs,
                                      channel=self.channel, is_rx=False)
                cache[arbitration_id] = message
            else:
                message.data = bytearray(data)
                message.dlc = len(data)
            message.timestamp = now
            out.append(message)
        return out

    def tick(self) -> float:
        """One tick: bus upkeep, drain, estimate, send; returns its end time [s, the clock]."""
        clock = self.clock
        now = clock()
        self._now = now
        bus = self.bus
        bus.maintain()
        bus.drain(self._receive)
        output = self.processor.tick(now)
        if output.frames:
            bus.send(self._messages(output.frames, now))
        if self.ticks < self.settings.record_ticks:
            self.tick_starts[self.ticks] = now
        self.ticks += 1
        end = clock()
        self.costs.add(end - now)
        return end

    def pace(self, end: float) -> bool:
        """Advance the deadline past a tick that ended at ``end``; False on an overrun.

        A late tick is counted and logged; the grid is kept unless a whole period was
        lost, then it restarts at ``end`` (the missed ticks are not caught up).
        """
        period = self.period
        self._deadline += period
        late = end - self._deadline
        if late <= 0.0:
            return True
        self.overruns += 1
        self.events.warning("overrun", tick=self.ticks, late_ms=late * 1e3,
                            overruns=self.overruns)
        if late > period:
            self._deadline = end
        return False

    def wait(self) -> None:
        """Sleep until the next deadline (not at all when it has passed)."""
        delay = self._deadline - self.clock()
        if delay > 0.0:
            self.sleep(delay)

    def housekeeping(self, now: float, on_time: bool) -> None:
        """READY=1, reloads, WATCHDOG=1 while on time, the state file, the health line
        (between two ticks)."""
        if not self._ready:
            self.notifier.ready(self.status_line())
            self._ready = True
        if self.reload_requested or self._worker is not None:
            self._reload_step()
        if self.processor.decoder.new_periods:
            self._report_periods()
        if self.processor.mapping_revision != self._mapping_revision:
            self._report_mapping()
        ping_every = self._ping_every
        if ping_every is not None and on_time and now - self._last_ping >= ping_every:
            self.notifier.watchdog()
            self._last_ping = now
        if self.settings.state is not None and (
                now - self._last_state_save >= self.settings.state_interval):
            self._last_state_save = now
            self.save_state()
        if now - self._last_health >= self.settings.health_interval:
            self._last_health = now
            health = self.health()
            self.events.info("health", **health.fields())
            self.notifier.status(health.status_text())
            self._report_yaw_rate_offset()

    def _report_yaw_rate_offset(self) -> None:
        """One ``yaw_rate_offset_learned`` event when a stop's offset has been merged since
        the last health line (an engineer sees what the sensor's zero was taken to be)."""
        estimator = self.estimator
        if not isinstance(estimator, EstimatorBase):
            return
        learner = estimator.yaw_offset
        reported = self._offset_learned_time
        self._offset_learned_time = learner.learned_time
        if reported is not None and learner.learned_time > reported:
            self.events.info("yaw_rate_offset_learned", offset_deg_s=math.degrees(learner.offset),
                             learned_s=learner.learned_time - reported)

    def run(self) -> int:
        """Open the bus and loop until asked to stop; returns the exit code."""
        if not self.bus.open():
            self.events.error("startup_failed", reason="bus did not open", channel=self.channel)
            return EXIT_BUS
        start = self.clock()
        self._deadline = start
        self._last_health = start
        self._last_state_save = start
        max_ticks = self.settings.max_ticks
        self.events.info("started", rate_hz=self.settings.rate, estimator=self.settings.estimator,
                         vehicle=self.vehicle.name, config=self.can_config.source)
        self._warn_config(self.can_config)
        try:
            while not self.stop_requested:
                end = self.tick()
                on_time = self.pace(end)
                self.housekeeping(end, on_time)
                if max_ticks is not None and self.ticks >= max_ticks:
                    break
                self.wait()
        finally:
            self.shutdown()
        return EXIT_OK

    def shutdown(self) -> None:
        """STOPPING=1, a last invalid-status frame, the bus closed (a reload in flight is dropped)."""
        self.notifier.stopping()
        if self._worker is not None:
            self._worker = None
            self._end_reload(freeze=False)
        now = self.clock()
        if self.bus.is_open:
            self.bus.send(self._messages(self.processor.final_frames(), now))
        self.save_state(durable=True)
        if self._state_lock is not None:
            self._state_lock.release()
        self.events.info("stopped", **self.health().fields())
        self.bus.close()
        self.notifier.close()
