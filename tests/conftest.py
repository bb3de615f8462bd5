"""Shared fixtures: simulated drives are made once per test session."""

from __future__ import annotations

import functools

from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.scoring.evaluate import DriveScore, run_estimator, score_trace
from smo_can.sim.maneuvers import make_drive, vehicle_config_for


@functools.cache
def drive(name: str, seed: int = 1) -> Drive:
    """A library drive, simulated once per session."""
    return make_drive(name, seed)


@functools.cache
def trace(name: str, estimator: str) -> EstimateTrace:
    """An estimator's trace over a library drive with the drive's vehicle TOML."""
    return run_estimator(make_estimator(estimator, vehicle_config_for(name)), drive(name))


@functools.cache
def score(name: str, estimator: str) -> DriveScore:
    """An estimator's score on a library drive."""
    return score_trace(drive(name), trace(name, estimator), estimator)
