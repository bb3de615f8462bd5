"""The paper's Section 4 on the LTI bicycle model (Figs. 4.2-4.4), with quantitative bounds."""

import dataclasses

import numpy as np
import pytest

from smo_can.cli.subparsers.section4 import (
    LARGE_LAMBDA,
    SMALL_LAMBDA,
    run_section4,
    section4_config,
)
from smo_can.estimation.observer import SlidingModeObserver
from smo_can.io.vehicle_toml import load_default_vehicle_config
from smo_can.scoring.evaluate import run_estimator
from smo_can.sim.lti import section4_drive

CONFIG = load_default_vehicle_config()


@pytest.mark.parametrize("event", ["step_steer", "slalom_and_turn"])
def test_small_lambda_tracks_the_true_lateral_velocity(event: str) -> None:
    result = run_section4(CONFIG, SMALL_LAMBDA, event)
    # measured: RMS 0.006 / 0.006 m/s of a 0.19-0.20 m/s signal
    assert result.rms < 0.08 * result.peak_lateral_velocity
    assert result.final < 0.05 * result.peak_lateral_velocity


def test_large_lambda_keeps_a_steady_state_error_in_the_step_steer() -> None:
    small = run_section4(CONFIG, SMALL_LAMBDA, "step_steer")
    large = run_section4(CONFIG, LARGE_LAMBDA, "step_steer")
    # measured: 0.034 m/s (18% of the peak) against 0.004 m/s
    assert large.final > 0.15 * large.peak_lateral_velocity
    assert large.final > 4.0 * small.final


def slalom_transient_error(bandwidth: float) -> float:
    config = section4_config(CONFIG, bandwidth)
    drive = section4_drive(CONFIG.vehicle, "slalom_and_turn")
    trace = run_estimator(SlidingModeObserver(config), drive)
    error = trace.columns["lateral_velocity"] - drive.reference["lateral_velocity"]
    transient = (drive.time > 1.5) & (drive.time < 7.0)
    return float(np.sqrt(np.mean(error[transient] ** 2)))


def test_large_lambda_has_a_larger_transient_error_in_the_slalom() -> None:
    # measured: 0.0104 against 0.0044 m/s RMS over the slalom
    assert slalom_transient_error(LARGE_LAMBDA) > 1.7 * slalom_transient_error(SMALL_LAMBDA)


def test_stiffness_estimates_converge_toward_the_true_values_in_the_slalom() -> None:
    drive = section4_drive(CONFIG.vehicle, "slalom_and_turn")
    late = drive.time > drive.time[-1] - 2.0
    # sign() as in the paper, and the default sat() boundary layer (0.03 m/s)
    paper = run_estimator(SlidingModeObserver(section4_config(CONFIG, SMALL_LAMBDA)), drive)
    paper_sat = dataclasses.replace(CONFIG, observer=dataclasses.replace(
        CONFIG.observer, saturating_tires=False))  # the LTI model's tires never saturate
    default = run_estimator(SlidingModeObserver(paper_sat), drive)
    for axle in ("front", "rear"):
        true = drive.extra[f"true_{axle}_cornering_stiffness"][0]
        sign = paper.columns[f"{axle}_cornering_stiffness"] / true - 1.0
        sat = default.columns[f"{axle}_cornering_stiffness"] / true - 1.0
        assert abs(sign[0]) > 0.15  # nominal differs from the truth by 15-30%
        # measured: mean 0.4-0.8%, chattering to 4.8-6.6% with sign(); 0.1-0.3% with sat()
        assert abs(np.mean(sign[late])) < 0.02
        assert np.max(np.abs(sign[late])) < 0.09
        assert np.max(np.abs(sat[late])) < 0.02
