"""What an estimator found over a run, as plain values read where it ran (no I/O, no CAN).

A replay's summary and the daemon's health line name the inputs that stayed stuck while
the car moved, the values no car makes (the plausibility gate's) and the yaw rate that
drifted from steering and a_y; a replay's summary also
gives the stiffness factors learned. A replay on a Dask worker ships its results back by
pickle, and an estimator pickled by a worker of the other build (pure Python or compiled,
docs/compiled.md) does not unpickle whole: its attributes are undefined on the client, where
the summary lost what the watch had counted. These values are read on the worker and cross
as floats and ints.
"""

from __future__ import annotations

from dataclasses import dataclass

from smo_can.estimation.observer import SlidingModeObserver
from smo_can.estimation.records import Estimator


@dataclass(frozen=True)
class EstimatorFindings:
    """What one estimator found."""

    stuck: tuple[tuple[str, int], ...] = ()
    """(input, ticks) of each input whose value stayed while the car moved, for > 0 ticks
    (the sensor watch's counts), in the watch's order."""
    drifting_ticks: int = 0
    """Ticks on which the yaw rate walked away from steering and a_y (the yaw drift check)."""
    stiffness_factors: tuple[float, float] | None = None
    """The (front, rear) linear-range stiffness factors [-] learned, or None
    (:func:`stiffness_factors`)."""
    implausible: tuple[tuple[str, int], ...] = ()
    """(input, samples) of each input with > 0 values no car makes (a level or a jump the
    plausibility gate held), in the gate's order."""
    inconsistent_ticks: int = 0
    """Ticks on which a_y and u r disagreed beyond the gate's allowance."""


def stiffness_factors(estimator: Estimator) -> tuple[float, float] | None:
    """The (front, rear) linear-range stiffness factors [-] ``estimator`` has learned; None
    for an estimator that learns none (the fixed-stiffness ones, or the paper's free secant
    stiffnesses)."""
    if not (isinstance(estimator, SlidingModeObserver)
            and "front_stiffness_factor" in estimator.learned_bounds()):
        return None
    return estimator.front_stiffness_factor, estimator.rear_stiffness_factor


def estimator_findings(estimator: Estimator) -> EstimatorFindings:
    """Read ``estimator``'s findings; one without a sensor watch or yaw drift check (the
    baselines) has none of those."""
    watch = getattr(estimator, "sensor_watch", None)
    drift = getattr(estimator, "yaw_drift", None)
    gate = getattr(estimator, "plausibility", None)
    return EstimatorFindings(
        stuck=tuple((k, v) for k, v in watch.counts.items() if v) if watch is not None else (),
        drifting_ticks=drift.ticks if drift is not None else 0,
        stiffness_factors=stiffness_factors(estimator),
        implausible=tuple((k, v) for k, v in gate.counts.items() if v) if gate is not None
        else (),
        inconsistent_ticks=gate.inconsistent if gate is not None else 0,
    )
