"""After a gap: the mounting correction, the NaN bias, restore_learned, and the restart rule
(validity from evidence of convergence, docs/validity.md). Deterministic: library drives
and fixed samples, no wall clock."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import drive, load_tool, same_state
from smo_can.can.codec import OutputEncoder
from smo_can.can.config import load_default_can_config
from smo_can.estimation.base import DEGRADED_TIME
from smo_can.estimation.bicycle import bank_angle_from_bias, build_estimate
from smo_can.estimation.observer import (
    RESTART_FREEZE_PINNING,
    RESTART_MINIMUM_TIME,
    RESTART_PINNING,
    SlidingModeObserver,
)
from smo_can.estimation.plausibility import PlausibilityLimits
from smo_can.estimation.records import SensorSample
from smo_can.estimation.registry import make_estimator
from smo_can.io.vehicle_toml import load_default_vehicle_config
from smo_can.scoring.evaluate import run_estimator
from smo_can.sim import faults
from smo_can.sim.maneuvers import make_drive, vehicle_config_for

bench = load_tool("restart_benchmark")


def _corner(yaw_rate: float) -> SensorSample:
    speed = 20.0
    return SensorSample(0.9, yaw_rate, speed * yaw_rate, 0.0, speed)


# 1. the mounting correction's r_dot does not span a gap ------------------------------------
def test_the_first_tick_after_a_gap_has_no_yaw_acceleration_from_across_it() -> None:
    base = load_default_vehicle_config()
    config = replace(base, vehicle=replace(base.vehicle, accelerometer_x=0.5))
    estimator = make_estimator("smo", config)
    for _ in range(200):
        estimator.step(_corner(0.1), 0.01)
    estimator.step(_corner(0.4), 1.0)  # 1 s later, the yaw rate 0.3 rad/s higher
    # before: (0.3 rad/s / 0.0125 s) low-passed, 9.6 rad/s^2: 4.8 m/s^2 off a_y at x = 0.5 m
    assert estimator._yaw_acceleration == 0.0
    estimator.step(_corner(0.4), 0.01)
    assert abs(estimator._yaw_acceleration) < 1e-9  # a steady yaw rate after the gap


# 2. a NaN bias is no bank angle, and nothing NaN or wrong reaches the bus -----------------
def test_a_nan_bias_gives_a_nan_bank_angle_not_90_degrees() -> None:
    assert math.isnan(bank_angle_from_bias(math.nan))
    assert bank_angle_from_bias(100.0) == pytest.approx(math.pi / 2)
    assert bank_angle_from_bias(-100.0) == pytest.approx(-math.pi / 2)
    vehicle = load_default_vehicle_config().vehicle
    estimate = build_estimate(
        vehicle=vehicle, lateral_velocity=0.1, yaw_rate=0.2, road_wheel_angle=0.01, speed=20.0,
        front_cornering_stiffness=9e4, rear_cornering_stiffness=1.2e5,
        virtual_lateral_velocity=0.1, lateral_acceleration_bias=math.nan, valid=True)
    assert math.isnan(estimate.bank_angle)
    encoder = OutputEncoder(load_default_can_config())
    assert not encoder.estimate_ok(estimate)  # EstimateValid 0, ParametersValid 0
    _, data = encoder.parameters_frame(estimate, encoder.estimate_ok(estimate))
    message = encoder._parameters.message
    decoded = message.decode(data)
    assert all(math.isfinite(float(v)) for v in decoded.values())
    assert decoded["ParametersValid"] == 0


# 3. restore_learned is a restart: as a fresh estimator + restore_learned -------------------
@pytest.mark.parametrize("name", ["slalom_bank_high_mu", "slow_j_turn_snow"])
def test_restore_learned_behaves_as_on_a_fresh_estimator(name: str) -> None:
    library = drive(name)
    config = vehicle_config_for(name)
    ran = make_estimator("smo", config)
    samples = list(library.samples())
    half = len(samples) // 2
    previous = None
    for t, sample in samples[:half]:
        ran.step(sample, 0.01 if previous is None else t - previous)
        previous = t
    learned = ran.learned()
    fresh = make_estimator("smo", config)
    fresh.restore_learned(learned)
    ran.restore_learned(learned)
    assert same_state(ran.snapshot(), fresh.snapshot())
    previous = None
    for t, sample in samples[half:]:
        dt = 0.01 if previous is None else t - previous
        previous = t
        assert same_state(ran.step(sample, dt), fresh.step(sample, dt))


# 4. the restart rule: valid again once converged, never while not --------------------------
def _case(name: str, kind: str):  # type: ignore[no-untyped-def]  # (a tool's Result)
    library = drive(name)
    clean = run_estimator(make_estimator("smo", vehicle_config_for(name)), library)
    (case,) = [c for c in bench.cases(library) if c.kind == kind]
    return bench.score_case(library, clean, name, 1, case)


def test_a_dropout_mid_corner_is_valid_again_within_a_second_and_right() -> None:
    result = _case("circle_to_limit", "mid-corner")
    # a linear corner: valid after 0.49 s before the rule as now (measured 0.39 s)
    assert RESTART_MINIMUM_TIME <= result.time_to_valid < 1.0
    assert result.valid_share == 1.0
    assert result.worst_excess < 0.1  # [deg] over the uninterrupted run


def test_the_issue_s_race_track_dropout_at_20_s_is_valid_again_and_right() -> None:
    """Issue 32: a 1 s silence at 20 s mid-corner on race_laps_dry (seed 1) was invalid for
    62.5 s. The first 30 s of the same laps (the same motion, another noise draw)."""
    library = make_drive("race_laps_dry", 1, duration=30.0)
    clean = run_estimator(make_estimator("smo", vehicle_config_for("race_laps_dry")), library)
    case = bench.Case("mid-corner", float(library.time[0]) + 20.0, 1.0)
    result = bench.score_case(library, clean, "race_laps_dry", 1, case)
    assert result.valid_share >= 0.99  # of 1-4 s after the return (measured 100%)
    assert result.worst_excess <= 0.3  # [deg] (measured 0.09)
    assert result.time_to_valid < 1.0  # [s] (measured 0.77; before: none in the 30 s)


def test_a_dropout_in_a_steady_corner_of_the_track_is_valid_again() -> None:
    result = _case("suv_track_laps_dry", "mid-corner")
    # before the rule: 69.5 s to valid (the lapping's corners are never linear for 0.5 s)
    assert result.time_to_valid < 1.5
    assert result.valid_share > 0.9
    assert result.worst_excess < 0.2


def test_a_restart_in_a_slide_stays_invalid_while_the_rear_axle_slides() -> None:
    result = _case("slow_j_turn_snow", "drift")
    # every frame lost for 1 s in the drift: the model cannot pull v with an axle sliding,
    # no pinning, no validity (restarted without the rule it was 2-5 deg off for the rest
    # of the drift)
    assert result.valid_share == 0.0
    assert result.worst_excess == 0.0


@pytest.mark.parametrize("name", ["slow_j_turn_snow", "lane_change_ice", "race_laps_dry"])
def test_a_lost_steering_angle_is_bridged_by_the_kinematics(name: str) -> None:
    """Issue 32: the steering angle stale for 2 s in the drift (yaw rate, a_y and speed
    good): v goes on by v_dot = a_y - u r - bias, invalid; when the steering returns the
    observer goes on from there (held and restarted, the J-turn's rear slip was 7 deg off
    at the return and invalid for the rest of the drift)."""
    result = _case(name, "steering 2 s, drift")
    assert result.valid_share >= 0.95  # of 1-2 s after the return (measured 100%)
    assert result.worst_excess <= 0.5  # [deg] over the uninterrupted run (measured <= 0.2)


@pytest.mark.parametrize("name", ["slow_j_turn_snow", "lane_change_ice"])
def test_an_implausible_steering_angle_is_bridged_like_a_lost_one(name: str) -> None:
    """Issue 32: the steering's frames carry garbage for 2 s in the drift (counter and CRC
    good, only the plausibility check can tell): degraded as when it is lost, not held and
    restarted (held, the J-turn was valid in none of the 1-2 s after the return)."""
    result = _case(name, "steering garbage 2 s, drift")
    assert result.valid_share >= 0.95  # (measured 100%)
    assert result.worst_excess <= 0.5  # [deg] (measured <= 0.41)


def test_an_implausible_steering_with_another_input_faulted_holds() -> None:
    """Only the steering alone is bridged: with the speed implausible too, hold (and restart)."""
    estimator = make_estimator("smo", vehicle_config_for("circle_to_limit"))
    turning = SensorSample(0.6, 0.3, 3.6, 0.0, 12.0)
    for _ in range(300):
        estimator.step(turning, 0.01)
    for k in range(30):
        broken = SensorSample(10.0 * (-1) ** k, 0.3, 3.6, 0.0, 12.0 + 30.0 * (-1) ** k)
        estimate = estimator.step(broken, 0.01)
        assert not estimate.valid
    assert estimator._interrupted  # type: ignore[attr-defined]


@pytest.mark.parametrize("kind", ["steering 2 s, drift", "steering garbage 2 s, drift"])
def test_the_estimate_is_invalid_while_the_steering_is_lost_and_follows_the_drift(
        kind: str) -> None:
    """Stale (NaN) or garbage (implausible) for 2 s in the drift: invalid, no bounds once
    propagated (garbage: after the plausibility check's bridge of a spike), and within 1 deg
    of the uninterrupted run (held: 8.6 deg off)."""
    name = "slow_j_turn_snow"
    library = drive(name)
    (case,) = [c for c in bench.cases(library) if c.kind == kind]
    window = faults.fault_window(library, case.start, case.duration)
    config = vehicle_config_for(name)
    clean = run_estimator(make_estimator("smo", config), library)
    estimator = make_estimator("smo", config)
    if "garbage" in kind:
        trace = bench.run_garbage_steering(estimator, library, window, 1)
        rows = np.flatnonzero(window)[1:]  # (the first garbage value happens to be plausible)
        bridged = round(PlausibilityLimits().hold_time / 0.01) + 1  # rows bridged as a spike
    else:
        trace = bench.run_stale_input(estimator, library, window)
        rows = np.flatnonzero(window)
        bridged = 0
    assert not np.any(trace.valid[rows] > 0.5)
    assert np.all(np.isnan(trace.columns["rear_slip_angle_bound"][rows[bridged:]]))
    drift = np.degrees(np.abs(trace.columns["rear_slip_angle"][window]
                              - clean.columns["rear_slip_angle"][window]))
    assert drift.max() < 1.0  # [deg] off the uninterrupted run while propagated


def test_a_propagation_ends_after_degraded_time_and_the_estimate_restarts() -> None:
    """Beyond DEGRADED_TIME the bias's error integrated is too much: hold, then restart."""
    estimator = make_estimator("smo", vehicle_config_for("circle_to_limit"))
    turning = SensorSample(0.6, 0.3, 3.6, 0.0, 12.0)
    for _ in range(300):
        estimator.step(turning, 0.01)
    lost = SensorSample(math.nan, 0.3, 3.6, 0.0, 12.0)
    for _ in range(round(DEGRADED_TIME / 0.01) + 50):
        estimator.step(lost, 0.01)
    assert estimator._interrupted  # type: ignore[attr-defined]
    assert not estimator.step(turning, 0.01).valid


def test_the_adaptation_is_frozen_while_a_restart_settles() -> None:
    config = vehicle_config_for("circle_to_limit")
    observer = make_estimator("smo", config)
    assert isinstance(observer, SlidingModeObserver)
    for _ in range(300):
        observer.step(_corner(0.3), 0.01)
    frozen = (observer.front_friction, observer.rear_friction, observer.bias_correction,
              observer.front_stiffness_factor, observer.rear_stiffness_factor)
    estimate = observer.step(_corner(0.35), 1.0)  # a dropout's return: a restart
    assert observer._settling == 1 and not estimate.valid
    steps = 0
    phases = []
    while observer._settling:
        estimate = observer.step(_corner(0.35), 0.01)
        assert estimate.valid == (not observer._settling)
        if observer._settling == 1:  # frozen until the model has pulled v a time constant
            assert (observer.front_friction, observer.rear_friction, observer.bias_correction,
                    observer.front_stiffness_factor, observer.rear_stiffness_factor) == frozen
            assert observer._settle_pinning < RESTART_FREEZE_PINNING or (
                observer._settle_time < RESTART_MINIMUM_TIME)
        if not phases or phases[-1] != observer._settling:
            phases.append(observer._settling)
        steps += 1
        assert steps < 300
    assert phases == [1, 2, 0]  # frozen, adapting (invalid), valid
    assert estimate.valid and observer._settle_pinning >= RESTART_PINNING
    assert steps >= round(RESTART_MINIMUM_TIME / 0.01) - 1


def test_nan_rows_restart_the_estimate_as_a_gap_in_time_does() -> None:
    """A drive CSV's rows of NaN (log2csv writes a stale input so) are a silence: the
    estimate restarts after them, invalid for at least RESTART_MINIMUM_TIME, instead of
    integrating on from the state held through them as if no time had passed (it did)."""
    name = "circle_to_limit"
    library = drive(name)
    start = float(library.time[0]) + 12.0
    silent = (library.time >= start) & (library.time < start + 1.0)
    holed = faults.copy_drive(library)
    for column in ("steering_wheel_angle", "yaw_rate", "lateral_acceleration",
                   "longitudinal_acceleration", "vehicle_speed"):
        getattr(holed, column)[silent] = math.nan
    trace = run_estimator(make_estimator("smo", vehicle_config_for(name)), holed)
    after = (library.time >= start + 1.0) & (library.time < start + 1.0 + RESTART_MINIMUM_TIME)
    assert after.any() and not np.any(trace.valid[after] > 0.5)
    back = (library.time >= start + 2.5) & (library.time < start + 4.0)
    assert np.all(trace.valid[back] > 0.5)  # valid again by the restart rule


def test_only_the_steering_angle_lost_is_propagated() -> None:
    """One step of the kinematics with the steering lost; a second input lost (a_x here,
    or the yaw rate) holds instead (nothing NaN may reach the state)."""
    estimator = make_estimator("smo", vehicle_config_for("circle_to_limit"))
    turning = SensorSample(0.6, 0.3, 3.6, 0.0, 12.0)
    for _ in range(300):
        good = estimator.step(turning, 0.01)
    bias = good.lateral_acceleration_bias
    lost = estimator.step(SensorSample(math.nan, 0.3, 3.6, 0.0, 12.0), 0.01)
    assert not lost.valid
    assert lost.lateral_velocity == pytest.approx(
        good.lateral_velocity + (3.6 - 12.0 * 0.3 - bias) * 0.01, abs=1e-12)
    for second in (SensorSample(math.nan, 0.3, 3.6, math.nan, 12.0),
                   SensorSample(math.nan, math.nan, 3.6, 0.0, 12.0)):
        other = make_estimator("smo", vehicle_config_for("circle_to_limit"))
        for _ in range(300):
            before = other.step(turning, 0.01)
        held = other.step(second, 0.01)
        assert held.lateral_velocity == before.lateral_velocity and not held.valid
