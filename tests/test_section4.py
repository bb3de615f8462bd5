"""The paper's Section 4 on the LTI bicycle model (Figs. 4.2-4.4), with quantitative bounds."""

import dataclasses

import numpy as np
import pytest

from smo_can.cli.subparsers.section4 import LARGE_LAMBDA, SMALL_LAMBDA, run_section4
from smo_can.evaluate import run_estimator
from smo_can.observer import SlidingModeObserver
from smo_can.sim.lti import section4_drive
from smo_can.vehicle import load_default_vehicle_config

CONFIG = load_default_vehicle_config()


@pytest.mark.parametrize("event", ["step_steer", "slalom_and_turn"])
def test_small_lambda_tracks_the_true_lateral_velocity(event: str) -> None:
    result = run_section4(CONFIG, SMALL_LAMBDA, event)
    # measured: RMS 0.011 / 0.008 m/s of a 0.19-0.20 m/s signal
    assert result.rms < 0.08 * result.peak_lateral_velocity
    assert result.final < 0.05 * result.peak_lateral_velocity


def test_large_lambda_keeps_a_steady_state_error_in_the_step_steer() -> None:
    small = run_section4(CONFIG, SMALL_LAMBDA, "step_steer")
    large = run_section4(CONFIG, LARGE_LAMBDA, "step_steer")
    # measured: 0.047 m/s (25% of the peak) against 0.008 m/s
    assert large.final > 0.15 * large.peak_lateral_velocity
    assert large.final > 4.0 * small.final


def slalom_transient_error(bandwidth: float) -> float:
    config = dataclasses.replace(
        CONFIG,
        observer=dataclasses.replace(CONFIG.observer, virtual_measurement_bandwidth=bandwidth),
    )
    drive = section4_drive(CONFIG.vehicle, "slalom_and_turn")
    trace = run_estimator(SlidingModeObserver(config), drive)
    error = trace.columns["lateral_velocity"] - drive.reference["lateral_velocity"]
    transient = (drive.time > 1.5) & (drive.time < 7.0)
    return float(np.sqrt(np.mean(error[transient] ** 2)))


def test_large_lambda_has_a_larger_transient_error_in_the_slalom() -> None:
    # measured: 0.0137 against 0.0066 m/s RMS over the slalom
    assert slalom_transient_error(LARGE_LAMBDA) > 1.7 * slalom_transient_error(SMALL_LAMBDA)


def test_stiffness_estimates_converge_toward_the_true_values_in_the_slalom() -> None:
    drive = section4_drive(CONFIG.vehicle, "slalom_and_turn")
    trace = run_estimator(SlidingModeObserver(CONFIG), drive)
    for axle in ("front", "rear"):
        estimate = trace.columns[f"{axle}_cornering_stiffness"]
        true = drive.extra[f"true_{axle}_cornering_stiffness"][0]
        initial_error = abs(estimate[0] - true) / true
        late = drive.time > drive.time[-1] - 2.0
        final_error = float(np.max(np.abs(estimate[late] - true)) / true)
        assert initial_error > 0.15  # nominal differs from the truth by 15-30%
        assert final_error < 0.06
