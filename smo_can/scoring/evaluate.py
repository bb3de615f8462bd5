"""Run an estimator over a drive and score it against the reference (pure numerics)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from operator import attrgetter

import numpy as np
import numpy.typing as npt

from smo_can.estimation.records import Estimator
from smo_can.io.drive_csv import Drive, FloatArray
from smo_can.io.estimate_csv import TRACE_COLUMNS, EstimateTrace

OPTIONAL_COLUMNS = (
    "rear_slip_angle_bound", "body_slip_angle_bound", "road_friction", "friction_utilization",
)
"""Trace columns an estimator may leave NaN (no bound, friction not identifiable): not part
of :attr:`DriveScore.finite`."""


ROWS_AT_ONCE = 4096
"""Estimates kept as tuples before they are copied into the trace's array at once (a
numpy store per value and row cost as much as a compiled step)."""


def run_estimator(estimator: Estimator, drive: Drive, *,
                  probes: Mapping[str, Callable[[], float]] | None = None) -> EstimateTrace:
    """Step ``estimator`` once per row of ``drive`` with the row's own dt. ``probes``: values
    read after each step, in the trace's ``probed`` by their names (the estimator's internal
    state, e.g. ``lambda: observer.rear_friction``: a diagnosis reads it without a loop of
    its own)."""
    n = len(drive)
    out = np.zeros((len(TRACE_COLUMNS), n))
    valid = np.zeros(n)
    pick = attrgetter(*TRACE_COLUMNS)
    rows: list[tuple[float, ...]] = []
    flags: list[bool] = []
    read = tuple((probes or {}).values())
    probed: list[tuple[float, ...]] = []
    done = 0
    previous_time: float | None = None
    for t, sample in drive.samples():
        dt = 0.01 if previous_time is None else t - previous_time
        previous_time = t
        e = estimator.step(sample, dt)
        rows.append(pick(e))
        flags.append(e.valid)
        if read:
            probed.append(tuple(probe() for probe in read))
        if len(rows) == ROWS_AT_ONCE:
            done = _store_rows(out, valid, done, rows, flags)
    _store_rows(out, valid, done, rows, flags)
    columns = np.array(probed, dtype=np.float64).reshape(n, len(read)).T
    return EstimateTrace(drive.time, dict(zip(TRACE_COLUMNS, out, strict=True)), valid,
                         dict(zip(probes or {}, columns, strict=True)))


def _store_rows(out: FloatArray, valid: FloatArray, done: int, rows: list[tuple[float, ...]],
                flags: list[bool]) -> int:
    """Copy the kept rows into columns ``done``.. of ``out`` and ``valid`` (1.0 / 0.0), empty
    the lists; the columns filled so far."""
    if rows:
        end = done + len(rows)
        out[:, done:end] = np.array(rows, dtype=np.float64).T
        valid[done:end] = np.array(flags, dtype=np.float64)
        rows.clear()
        flags.clear()
        done = end
    return done


@dataclass(frozen=True)
class ErrorStats:
    """RMS and peak absolute error over the scored rows (units of the quantity)."""

    rms: float
    peak: float
    count: int


def error_stats(
    estimate: FloatArray, reference: FloatArray, mask: npt.NDArray[np.bool_] | FloatArray
) -> ErrorStats:
    """Error statistics of ``estimate - reference`` where ``mask`` is true and the reference
    exists (a NaN reference is a gap, e.g. an empty cell of a measured drive)."""
    selected = mask.astype(bool) & np.isfinite(reference)
    if not np.any(selected):
        return ErrorStats(math.nan, math.nan, 0)
    error = estimate[selected] - reference[selected]
    return ErrorStats(
        float(np.sqrt(np.mean(error * error))), float(np.max(np.abs(error))), int(selected.sum())
    )


SCORING_SPEED = 5.0
"""Rows below this measured speed [m/s] are not scored (every estimator is invalid there)."""


def score_mask(
    drive: Drive, trace: EstimateTrace, minimum_speed: float = SCORING_SPEED
) -> npt.NDArray[np.bool_]:
    """Rows that are scored: the estimate is valid and the speed is in range."""
    return (trace.valid > 0.5) & (drive.vehicle_speed >= minimum_speed)


@dataclass(frozen=True)
class DriveScore:
    """How one estimator did on one drive (angles in degrees, bias in m/s^2)."""

    drive: str
    estimator: str
    rear_slip_rms_deg: float
    rear_slip_peak_deg: float
    body_slip_rms_deg: float
    body_slip_peak_deg: float
    bias_rms: float
    """RMS error of the bias estimate [m/s^2] (NaN when the drive has no true bias)."""
    bank_rms_deg: float
    """RMS error of the bank angle estimate [deg] (NaN without a bank reference)."""
    scored_fraction: float
    """Fraction of rows scored (valid estimate at speed)."""
    finite: bool
    """True when every output of every row was finite (but the :data:`OPTIONAL_COLUMNS`)."""


def score_trace(drive: Drive, trace: EstimateTrace, estimator: str) -> DriveScore:
    """Score a trace against the drive's reference columns."""
    mask = score_mask(drive, trace)
    nan = math.nan

    def angle_stats(name: str) -> ErrorStats:
        if name not in drive.reference:
            return ErrorStats(nan, nan, 0)
        return error_stats(
            np.degrees(trace.columns[name]), np.degrees(drive.reference[name]), mask
        )

    rear = angle_stats("rear_slip_angle")
    body = angle_stats("body_slip_angle")
    bias = (
        error_stats(
            trace.columns["lateral_acceleration_bias"],
            drive.extra["true_lateral_acceleration_bias"], mask,
        ).rms
        if "true_lateral_acceleration_bias" in drive.extra
        else nan
    )
    bank = (
        error_stats(
            np.degrees(trace.columns["bank_angle"]), np.degrees(drive.reference["bank_angle"]),
            mask,
        ).rms
        if "bank_angle" in drive.reference
        else nan
    )
    finite = all(bool(np.all(np.isfinite(column))) for name, column in trace.columns.items()
                 if name not in OPTIONAL_COLUMNS)
    return DriveScore(
        drive.name, estimator, rear.rms, rear.peak, body.rms, body.peak, bias, bank,
        float(np.mean(mask)) if len(mask) else 0.0, finite,
    )


class _RunningError:
    """:func:`error_stats` over consecutive blocks of rows, in constant memory: the squared
    errors summed per block as :func:`error_stats` sums them (numpy's pairwise sum), the
    block sums one after the other; a peak NaN stays NaN."""

    def __init__(self) -> None:
        self.squares = 0.0
        self.peak = 0.0
        self.count = 0

    def add(self, estimate: FloatArray, reference: FloatArray,
            mask: npt.NDArray[np.bool_]) -> None:
        """One block's rows."""
        selected = mask & np.isfinite(reference)
        if not np.any(selected):
            return
        error = estimate[selected] - reference[selected]
        self.squares += float(np.sum(error * error))
        self.peak = float(np.maximum(self.peak, np.max(np.abs(error))))
        self.count += int(selected.sum())

    def stats(self) -> ErrorStats:
        """The statistics so far (NaN and 0 before a row is selected)."""
        if not self.count:
            return ErrorStats(math.nan, math.nan, 0)
        return ErrorStats(math.sqrt(self.squares / self.count), self.peak, self.count)


class RunningScore:
    """:func:`score_trace` of a drive and its trace handed over in consecutive blocks of
    rows, in constant memory (a replay streamed to files). Counts, peaks, the scored
    fraction and finiteness are those of :func:`score_trace` on the whole; so is an RMS when
    one block holds every row, else it may differ in the last bits (the squares are summed
    block by block, not pairwise over every row), far below a printed digit."""

    def __init__(self, drive: str, estimator: str) -> None:
        self.drive = drive
        self.estimator = estimator
        self.rows = 0
        self.scored = 0
        self.valid_rows = 0
        """Rows with a valid estimate (at any speed)."""
        self.finite = True
        self.received: set[str] = set()
        """Reference roles with a finite value in some row so far."""
        self.bias_seen = False
        """Whether the drive has a true bias column (``extra``)."""
        self.errors = {name: _RunningError() for name in ("rear_slip_angle", "body_slip_angle",
                                                          "bias", "bank_angle")}

    def add(self, drive: Drive, trace: EstimateTrace) -> None:
        """The next block of rows (the same rows of ``drive`` and ``trace``)."""
        mask = score_mask(drive, trace)
        self.rows += len(mask)
        self.scored += int(np.count_nonzero(mask))
        self.valid_rows += int(trace.valid.sum())
        self.finite = self.finite and all(
            bool(np.all(np.isfinite(column))) for name, column in trace.columns.items()
            if name not in OPTIONAL_COLUMNS)
        self.received |= {role for role, column in drive.reference.items()
                          if np.any(np.isfinite(column))}
        for name in ("rear_slip_angle", "body_slip_angle", "bank_angle"):
            if name in drive.reference:
                self.errors[name].add(np.degrees(trace.columns[name]),
                                      np.degrees(drive.reference[name]), mask)
        truth = drive.extra.get("true_lateral_acceleration_bias")
        if truth is not None:
            self.bias_seen = True
            self.errors["bias"].add(trace.columns["lateral_acceleration_bias"], truth, mask)

    def score(self) -> DriveScore:
        """The score of every row so far."""
        rear = self.errors["rear_slip_angle"].stats()
        body = self.errors["body_slip_angle"].stats()
        bias = self.errors["bias"].stats().rms if self.bias_seen else math.nan
        bank = self.errors["bank_angle"].stats().rms
        return DriveScore(
            self.drive, self.estimator, rear.rms, rear.peak, body.rms, body.peak, bias, bank,
            self.scored / self.rows if self.rows else 0.0, self.finite,
        )


def drive_at(drive: Drive, times: FloatArray, max_age: float | None = None) -> Drive:
    """The drive's rows at ``times``: at each time the latest row at or before it (sample and
    hold, as a tick sees its frames). Where that row is older than ``max_age`` [s] (default:
    twice the drive's median row step), or there is none, the reference is a gap (NaN) and
    the speed 0 (not scored)."""
    steps = np.diff(drive.time)
    positive = steps[steps > 0.0]
    if max_age is None:
        max_age = 2.0 * float(np.median(positive)) if positive.size else 0.0
    index = np.searchsorted(drive.time, times, side="right") - 1
    found = index >= 0
    safe = np.clip(index, 0, max(len(drive) - 1, 0))
    fresh = found & (times - drive.time[safe] <= max_age + 1e-9)
    picked = drive.rows(safe)

    def gap(column: FloatArray) -> FloatArray:
        return np.where(fresh, column, np.nan)

    return Drive(
        np.asarray(times, dtype=np.float64), gap(picked.steering_wheel_angle),
        gap(picked.yaw_rate), gap(picked.lateral_acceleration),
        gap(picked.longitudinal_acceleration), np.where(fresh, picked.vehicle_speed, 0.0),
        reference={k: gap(v) for k, v in picked.reference.items()},
        extra={k: gap(v) for k, v in picked.extra.items()}, name=drive.name,
    )
