"""How far an estimator's trust outputs can be trusted: slip angle bounds and road friction
scored against the reference (pure numerics).

A bound is the half-width [rad] of a band around the estimate that should hold the true
value 95% of the time. It is scored by its *coverage* (the share of scored samples whose
error lies inside it) and by its *non-vacuity* (a bound of 10 deg would cover everything
and say nothing): ``mean bound / (2.5 RMS error + 0.15 deg)``, at most 1 to pass. A
scored sample is a valid estimate at speed (:func:`~smo_can.scoring.evaluate.score_mask`)
with a reference; where its bound is NaN it counts as *not covered* (a valid estimate
without a bound is a failure of the bound) and is counted in ``*_unbounded``.

Road friction [-] is scored where it is identifiable: on the scored samples with
|true rear slip| > 4 deg, the share where it is given (not NaN) and the median
|road_friction - true_road_friction| over those given.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from smo_can.io.drive_csv import Drive, FloatArray
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.scoring.evaluate import score_mask

BoolArray = npt.NDArray[np.bool_]

NON_VACUITY_RMS_FACTOR = 2.5
"""A bound passes when its mean is at most this many RMS errors ... [-]"""
NON_VACUITY_OFFSET = math.radians(0.15)
"""... plus this [rad]."""
COVERAGE_GOAL = (0.90, 0.995)
"""Pooled rear slip coverage the bound must reach, and not exceed (a wider bound than needed
is vacuous) [-]."""
FRICTION_SLIP = math.radians(4.0)
"""|True rear slip| [rad] beyond which road friction should be identifiable."""
FRICTION_GIVEN_GOAL = 0.5
"""Share of the samples beyond FRICTION_SLIP where road_friction must be given, on a
low-mu drive [-]."""
FRICTION_ERROR_GOAL = 0.1
"""Largest median |road_friction error| there [-]."""
LOW_MU = 0.5
"""A drive whose median true road friction is at most this is a low-mu drive [-]."""


@dataclass(frozen=True)
class BoundScore:
    """One bound (rear or body slip) on one drive; angles in rad."""

    samples: int
    """Scored samples: valid estimate at speed, reference present."""
    covered: int
    """Scored samples with |estimate - reference| <= bound (a NaN bound covers nothing)."""
    unbounded: int
    """Scored samples whose bound is NaN (or not finite)."""
    coverage: float
    """covered / samples [-] (NaN without samples)."""
    mean_bound: float
    """Mean of the finite bounds over the scored samples [rad] (NaN if none)."""
    rms_error: float
    """RMS of estimate - reference over the scored samples [rad]."""
    non_vacuity: float
    """mean_bound / (2.5 rms_error + 0.15 deg) [-]: at most 1 passes."""


@dataclass(frozen=True)
class FrictionScore:
    """road_friction and friction_utilization on one drive against the simulator's truth."""

    samples: int
    """Scored samples with |true rear slip| > 4 deg and a true road friction."""
    given: int
    """Of these, where road_friction is given (finite)."""
    given_share: float
    """given / samples [-] (NaN without samples)."""
    median_error: float
    """Median |road_friction - true_road_friction| over the given ones [-] (NaN if none)."""
    overall_given_share: float
    """Share of all scored samples (any slip) where road_friction is given [-]."""
    median_true: float
    """Median true road friction over the scored samples [-] (NaN without truth)."""
    utilization_samples: int
    """Scored samples with both friction_utilization finite and its truth."""
    utilization_median_error: float
    """Median |friction_utilization - true_friction_utilization| over those [-]."""


@dataclass(frozen=True)
class TrustScore:
    """The trust outputs of one estimator on one drive."""

    drive: str
    rear: BoundScore
    body: BoundScore
    friction: FrictionScore

    @property
    def low_mu(self) -> bool:
        """True when the drive's median true road friction is at most :data:`LOW_MU`."""
        return self.friction.median_true <= LOW_MU


@dataclass(frozen=True)
class PooledCoverage:
    """Coverage pooled over drives: every scored sample weighs the same."""

    samples: int
    covered: int
    unbounded: int
    coverage: float
    """covered / samples [-] (NaN without samples)."""


def _share(part: int, whole: int) -> float:
    return part / whole if whole else math.nan


def bound_score(
    estimate: FloatArray, bound: FloatArray, reference: FloatArray, scored: BoolArray
) -> BoundScore:
    """Score a bound [rad] around ``estimate`` against ``reference`` on the rows ``scored``
    (rows with a NaN reference are left out: a gap in the reference)."""
    selected = scored.astype(bool) & np.isfinite(reference)
    n = int(selected.sum())
    if n == 0:
        nan = math.nan
        return BoundScore(0, 0, 0, nan, nan, nan, nan)
    error = np.abs(estimate[selected] - reference[selected])
    half_width = bound[selected]
    finite = np.isfinite(half_width)
    covered = int(np.count_nonzero(finite & (error <= np.where(finite, half_width, 0.0))))
    rms = float(np.sqrt(np.mean(error * error)))
    mean_bound = float(np.mean(half_width[finite])) if np.any(finite) else math.nan
    return BoundScore(
        n, covered, n - int(finite.sum()), covered / n, mean_bound, rms,
        mean_bound / (NON_VACUITY_RMS_FACTOR * rms + NON_VACUITY_OFFSET),
    )


def friction_score(
    road_friction: FloatArray, true_road_friction: FloatArray | None,
    true_rear_slip: FloatArray | None, scored: BoolArray,
    utilization: FloatArray | None = None, true_utilization: FloatArray | None = None,
) -> FrictionScore:
    """Score road_friction [-] where |true rear slip| [rad] > :data:`FRICTION_SLIP` on the
    rows ``scored``, and friction_utilization [-] where both it and its truth exist."""
    nan = math.nan
    scored = scored.astype(bool)
    given = np.isfinite(road_friction)
    total = int(scored.sum())
    overall = _share(int(np.count_nonzero(given & scored)), total)
    u_samples, u_error = 0, nan
    if utilization is not None and true_utilization is not None:
        both = scored & np.isfinite(utilization) & np.isfinite(true_utilization)
        u_samples = int(both.sum())
        if u_samples:
            u_error = float(np.median(np.abs(utilization[both] - true_utilization[both])))
    if true_road_friction is None or true_rear_slip is None:
        return FrictionScore(0, 0, nan, nan, overall, nan, u_samples, u_error)
    known = scored & np.isfinite(true_road_friction)
    median_true = float(np.median(true_road_friction[known])) if np.any(known) else nan
    sliding = known & (np.abs(np.nan_to_num(true_rear_slip, nan=0.0)) > FRICTION_SLIP)
    n = int(sliding.sum())
    picked = sliding & given
    count = int(picked.sum())
    error = (float(np.median(np.abs(road_friction[picked] - true_road_friction[picked])))
             if count else nan)
    return FrictionScore(n, count, _share(count, n), error, overall, median_true, u_samples,
                         u_error)


def score_trust(drive: Drive, trace: EstimateTrace) -> TrustScore:
    """The trust score of a trace on a drive with reference (and, for friction, the
    simulator's ``true_road_friction`` / ``true_friction_utilization`` extra columns)."""
    scored = score_mask(drive, trace)
    columns = trace.columns
    missing = np.full(len(drive), np.nan)

    def bound(name: str) -> BoundScore:
        return bound_score(columns[name], columns[f"{name}_bound"],
                           drive.reference.get(name, missing), scored)

    friction = friction_score(
        columns["road_friction"], drive.extra.get("true_road_friction"),
        drive.reference.get("rear_slip_angle"), scored, columns["friction_utilization"],
        drive.extra.get("true_friction_utilization"),
    )
    return TrustScore(drive.name, bound("rear_slip_angle"), bound("body_slip_angle"), friction)


def pooled_coverage(scores: Sequence[TrustScore], axle: str = "rear") -> PooledCoverage:
    """Coverage of the ``"rear"`` or ``"body"`` bound over several drives, weighted by their
    scored samples."""
    parts = [getattr(score, axle) for score in scores]
    samples = sum(part.samples for part in parts)
    covered = sum(part.covered for part in parts)
    return PooledCoverage(samples, covered, sum(part.unbounded for part in parts),
                          _share(covered, samples))


@dataclass(frozen=True)
class GoalResult:
    """One of the trust goals, checked on a set of drives."""

    goal: str
    passed: bool | None
    """None: not applicable (no drive the goal speaks of)."""
    detail: str


def check_goals(scores: Sequence[TrustScore]) -> list[GoalResult]:
    """The issue's goals: pooled rear coverage within :data:`COVERAGE_GOAL`; the rear bound
    not vacuous on every drive; on every low-mu drive road friction given on at least half
    of the sliding samples, with a median error of at most 0.1 there."""
    low, high = COVERAGE_GOAL
    pooled = pooled_coverage(scores)
    bounded = [s for s in scores if s.rear.samples]
    vacuous = [s.drive for s in bounded if not s.rear.non_vacuity <= 1.0]  # NaN fails
    low_mu = [s for s in scores if s.low_mu and s.friction.samples]
    given_bad = [s.drive for s in low_mu if not s.friction.given_share >= FRICTION_GIVEN_GOAL]
    error_bad = [s.drive for s in low_mu if not s.friction.median_error <= FRICTION_ERROR_GOAL]

    def per_drive(drives: list[TrustScore], failed: list[str], what: str) -> tuple[
            bool | None, str]:
        if not drives:
            return None, f"no {what}"
        if failed:
            return False, f"fails on {len(failed)} of {len(drives)}: " + ", ".join(failed)
        return True, f"{len(drives)} drives"

    sliding = "low-mu drive with |slip| > 4 deg"
    return [
        GoalResult(
            f"pooled rear slip coverage in {100 * low:g}-{100 * high:g}%",
            bool(low <= pooled.coverage <= high) if pooled.samples else None,  # NaN fails
            f"{100 * pooled.coverage:.1f}% of {pooled.samples} samples"
            f" ({pooled.unbounded} without a bound)",
        ),
        GoalResult("mean rear bound <= 2.5 RMS + 0.15 deg on every drive",
                   *per_drive(bounded, vacuous, "scored drive")),
        GoalResult(f"low-mu: road_friction given on >= {100 * FRICTION_GIVEN_GOAL:g}% of "
                   "|slip| > 4 deg", *per_drive(low_mu, given_bad, sliding)),
        GoalResult(f"low-mu: median |road_friction error| <= {FRICTION_ERROR_GOAL:g} there",
                   *per_drive(low_mu, error_bad, sliding)),
    ]
