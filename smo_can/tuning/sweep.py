"""A tuning sweep: every drive times every combination of the grid, one task each.

:func:`prepare_sweep` does everything that can fail before any work (the drives are read
on the client; a drive that cannot be read fails its own rows, a bad vehicle, CAN
configuration or combination is an error), :func:`run_sweep` runs the tasks on an engine
(:mod:`smo_can.tuning.engine`) and gives one :class:`~smo_can.tuning.results.ResultRow`
per drive and combination, in drive order then grid order.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from smo_can.can.config import CanConfig, load_can
from smo_can.can.replay import MAX_GAP
from smo_can.errors import SmoCanError
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.vehicle_toml import load_vehicle, vehicle_beside
from smo_can.tuning.engine import Engine, Failure, Progress, describe
from smo_can.tuning.grid import Combination, GridAxis, apply_combination, check_axes, combinations
from smo_can.tuning.results import ResultRow
from smo_can.tuning.tasks import LOG_RATE, Payload, expand_drives, is_log, read_payload, run_task


@dataclass(frozen=True)
class SweepDrive:
    """A drive of the sweep as the client read it (or why it could not)."""

    label: str
    """The drive's path as given (the results' ``drive`` cell)."""
    vehicle: str | None
    """Its vehicle TOML (None: the embedded default)."""
    payload: Payload | None
    error: str = ""


@dataclass(frozen=True)
class Sweep:
    """Everything the tasks need, read and validated on the client."""

    axes: tuple[GridAxis, ...]
    combinations: tuple[Combination, ...]
    drives: tuple[SweepDrive, ...]
    configs: dict[tuple[str | None, int], VehicleConfig]
    """The tuned vehicle by (vehicle TOML, combination index)."""
    skipped: tuple[Path, ...] = ()
    """Files of the given directories that are not drives."""

    @property
    def tasks(self) -> int:
        """Tasks to run (drives read times combinations)."""
        return sum(d.payload is not None for d in self.drives) * len(self.combinations)


def prepare_sweep(drives: Sequence[str], axes: Sequence[GridAxis], *, vehicle: str | None = None,
                  can_config: str | None = None, rate: float = LOG_RATE,
                  max_gap: float = MAX_GAP) -> Sweep:
    """Find and read the drives, load the vehicles and tune them with every combination."""
    check_axes(axes)
    grid = combinations(axes)
    paths, skipped = expand_drives(drives)
    bases = {vehicle_beside(path, vehicle) for path in paths}
    configs: dict[tuple[str | None, int], VehicleConfig] = {}
    for base_path in sorted(bases, key=lambda p: p or ""):
        base = load_vehicle(base_path)
        for combination in grid:
            configs[(base_path, combination.index)] = apply_combination(
                base, combination.values(axes),
                f"{base_path or '<embedded vehicle>'} with --grid {combination.label(axes)}")
    can: CanConfig | None = load_can(can_config) if any(is_log(p) for p in paths) else None
    read = []
    for path in paths:
        try:
            payload: Payload | None = read_payload(path, can, rate=rate, max_gap=max_gap)
            error = ""
        except (SmoCanError, OSError) as exc:
            payload, error = None, describe(exc)
        read.append(SweepDrive(str(path), vehicle_beside(path, vehicle), payload, error))
    return Sweep(tuple(axes), tuple(grid), tuple(read), configs, tuple(skipped))


def run_sweep(sweep: Sweep, engine: Engine, *, estimator: str = "smo",
              progress: Progress | None = None) -> list[ResultRow]:
    """Run every task; the rows in drive order, then grid order."""
    calls = [
        (k, (sweep.configs[(drive.vehicle, c.index)], estimator))
        for k, drive in enumerate(sweep.drives) if drive.payload is not None
        for c in sweep.combinations
    ]
    outcomes = iter(engine.map(run_task, [d.payload for d in sweep.drives], calls, progress))
    rows = []
    for drive in sweep.drives:
        for combination in sweep.combinations:
            if drive.payload is None:
                rows.append(ResultRow(drive.label, combination, error=drive.error))
                continue
            outcome = next(outcomes)
            if isinstance(outcome, Failure):
                rows.append(ResultRow(drive.label, combination, error=outcome.reason))
            else:
                rows.append(ResultRow(drive.label, combination, dict(outcome)))
    return rows
