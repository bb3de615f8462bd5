"""The SMO's trust bounds and road friction on the drive library (smo_can/estimation/trust.py).

Bounds pinned near the measured figures (``python tools/trust_benchmark.py``), so that a
change of the observer or of the calibration that makes them vacuous or overconfident fails.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import drive, trace
from smo_can.estimation.records import SensorSample
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.trust import ANGLE_FLOOR, RESTART_VELOCITY_BOUND, TrustEstimator
from smo_can.scoring.evaluate import score_mask
from smo_can.sim.maneuvers import vehicle_config_for

LOW_MU = ("wide_lane_change_low_mu", "continuous_lane_changes_snow", "lane_change_ice",
          "slow_j_turn_snow")
"""Library drives on low-mu roads (seed 1)."""
BOUNDED = (*LOW_MU, "slalom_bank_ramp_dry", "slalom_bank_high_mu", "track_laps_dry", "brake_in_turn")


def _errors(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    d, t = drive(name), trace(name, "smo")
    mask = score_mask(d, t) & np.isfinite(d.reference["rear_slip_angle"])
    rear = np.abs(t.columns["rear_slip_angle"] - d.reference["rear_slip_angle"])[mask]
    body = np.abs(t.columns["body_slip_angle"] - d.reference["body_slip_angle"])[mask]
    return (rear, t.columns["rear_slip_angle_bound"][mask], body,
            t.columns["body_slip_angle_bound"][mask])


@pytest.mark.parametrize("name", BOUNDED)
def test_the_bound_holds_the_error_and_is_not_vacuous(name: str) -> None:
    rear, rear_bound, body, body_bound = _errors(name)
    assert np.all(np.isfinite(rear_bound)) and np.all(rear_bound >= ANGLE_FLOOR)
    # measured (seed 1): 92-100% inside; the goal is 90-99.5% pooled
    assert np.mean(rear <= rear_bound) >= 0.88, name
    assert np.mean(body <= body_bound) >= 0.88, name
    # not vacuous: mean bound <= 2.5 x RMS error + 0.15 deg (measured ratio 0.54-0.91 here).
    # The slow J-turn's seed-1 noise happens to give it a bias the bank estimator learns
    # nearly exactly (0.13 deg RMS; seeds 2-3: 0.70-0.77): the bound cannot know that and
    # stays what the other seeds need (ratio 1.54 here, 0.30-0.33 on seeds 2-3).
    rms = math.sqrt(float(np.mean(rear * rear)))
    allowed = 1.7 if name == "slow_j_turn_snow" else 1.0
    assert np.mean(rear_bound) <= allowed * (2.5 * rms + math.radians(0.15)), name


def test_pooled_coverage_is_near_95_percent() -> None:
    inside = total = 0
    for name in BOUNDED:
        rear, rear_bound, _, _ = _errors(name)
        inside += int(np.sum(rear <= rear_bound))
        total += len(rear)
    assert 0.92 <= inside / total <= 0.995  # measured 0.96


def test_the_bound_widens_in_a_slide_and_narrows_in_linear_driving() -> None:
    d, t = drive("slow_j_turn_snow"), trace("slow_j_turn_snow", "smo")
    valid = score_mask(d, t)
    bound = np.degrees(t.columns["rear_slip_angle_bound"])
    sliding = valid & (np.abs(d.reference["rear_slip_angle"]) > math.radians(10))
    straight = valid & (np.abs(d.reference["rear_slip_angle"]) < math.radians(0.5)) & (
        d.time < 3.0)
    assert np.median(bound[sliding]) > 2.0 * np.median(bound[straight])


@pytest.mark.parametrize("name", LOW_MU)
def test_road_friction_is_given_near_the_limit_and_right(name: str) -> None:
    d, t = drive(name), trace(name, "smo")
    near_limit = score_mask(d, t) & (np.abs(d.reference["rear_slip_angle"]) > math.radians(4))
    friction = t.columns["road_friction"][near_limit]
    given = np.isfinite(friction)
    # goal >= 50% given, median error <= 0.1; measured 100% and 0.006-0.03
    assert np.mean(given) >= 0.9, name
    error = np.abs(friction[given] - d.extra["mu"][near_limit][given])
    assert np.median(error) <= 0.05, name


@pytest.mark.parametrize("name", ["bank_straight", "sensor_offset", "standstill_drive_off_stop"])
def test_road_friction_is_not_claimed_in_linear_driving(name: str) -> None:
    t = trace(name, "smo")
    assert not np.any(np.isfinite(t.columns["road_friction"]))
    assert np.nanmax(t.columns["friction_utilization"]) < 0.5


def test_utilization_reaches_the_limit_in_a_slide_only() -> None:
    d, t = drive("continuous_lane_changes_snow"), trace("continuous_lane_changes_snow", "smo")
    valid = score_mask(d, t)
    use = t.columns["friction_utilization"]
    sliding = valid & (np.abs(d.reference["rear_slip_angle"]) > math.radians(6))
    assert np.median(use[sliding]) > 0.9
    assert np.all((use[valid] >= 0.0) & (use[valid] <= 1.0))


def test_a_restart_makes_the_bound_wide_again() -> None:
    trust = TrustEstimator()
    for _ in range(500):  # 5 s of straight driving at 20 m/s: the bound settles low
        trust.update(0.01, 20.0, 1650.0, 155000.0, 137000.0, 0.0, 0.0, 9000.0, 7000.0,
                     9000.0, 7000.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0)
    settled = trust.velocity_bound
    assert settled < 0.02
    trust.restart()
    assert trust.velocity_bound == RESTART_VELOCITY_BOUND
    assert math.isnan(trust.road_friction) and trust.friction_utilization == 0.0


def test_the_estimator_reports_no_bound_in_paper_mode() -> None:
    import dataclasses

    config = vehicle_config_for("wide_lane_change_low_mu")
    config = dataclasses.replace(config, observer=dataclasses.replace(
        config.observer, saturating_tires=False))
    estimator = make_estimator("smo", config)
    estimate = estimator.step(SensorSample(0.0, 0.0, 0.0, 0.0, 20.0), 0.01)
    estimate = estimator.step(SensorSample(0.0, 0.0, 0.0, 0.0, 20.0), 0.01)
    assert math.isnan(estimate.rear_slip_angle_bound) and math.isnan(estimate.road_friction)
