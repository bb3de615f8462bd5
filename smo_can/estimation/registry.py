"""Estimators by name, so the loop, the CLI and the benchmarks can pick any."""

from __future__ import annotations

from collections.abc import Callable

from smo_can.errors import ConfigError
from smo_can.estimation.baselines import IntegrationEstimator, KinematicObserver, LinearObserver
from smo_can.estimation.observer import SlidingModeObserver
from smo_can.estimation.records import Estimator
from smo_can.estimation.vehicle import VehicleConfig

ESTIMATORS: dict[str, Callable[[VehicleConfig], Estimator]] = {
    "smo": SlidingModeObserver,
    "fw": KinematicObserver,
    "linear": LinearObserver,
    "integration": IntegrationEstimator,
}
"""Estimator constructors by the name the CLI takes."""


def make_estimator(name: str, config: VehicleConfig) -> Estimator:
    """Build the estimator called ``name`` for a vehicle."""
    try:
        factory = ESTIMATORS[name]
    except KeyError:
        raise ConfigError(
            f"unknown estimator {name!r}; expected one of: {', '.join(ESTIMATORS)}"
        ) from None
    return factory(config)
