"""The SMO's trust bounds and road friction on the drive library (smo_can/estimation/trust.py).

Bounds pinned near the measured figures (``python tools/trust_benchmark.py``), so that a
change of the observer or of the calibration that makes them vacuous or overconfident fails.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from conftest import drive, robustness_benchmark, trace
from smo_can.errors import ConfigError
from smo_can.estimation.base import INTEGRATION_STEP
from smo_can.estimation.records import SensorSample
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.trust import (
    ANGLE_FLOOR,
    RESTART_VELOCITY_BOUND,
    TrustEstimator,
    TrustVehicle,
)
from smo_can.estimation.vehicle import parse_vehicle_config
from smo_can.scoring.evaluate import run_estimator, score_mask
from smo_can.scoring.trust import score_trust
from smo_can.sim.faults import with_dropout, with_spike
from smo_can.sim.maneuvers import make_drive, vehicle_config_for

LOW_MU = ("wide_lane_change_low_mu", "continuous_lane_changes_snow", "lane_change_ice",
          "slow_j_turn_snow")
"""Library drives on low-mu roads (seed 1)."""
BOUNDED = (*LOW_MU, "slalom_bank_ramp_dry", "slalom_bank_high_mu", "track_laps_dry", "brake_in_turn",
           "race_laps_dry")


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
    """Never a road friction, and a utilization below 0.5 (0.2 g at most; sensor_offset's
    offsets walk its adapted friction toward the floor in the first lane change, and the
    utilization, against the adapted friction not below the start of 0.6, reads at most 0.40
    there, the truth 0.19: it read 1.0 against the adapted friction alone)."""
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


CAR = TrustVehicle(1650.0, 9000.0, 7000.0, 0.05, 1.6, 1.0, 2.0, 0.5)
"""A sedan's numbers for the trust estimator alone."""
FRONT_STIFFNESS = 155000.0
"""The sedan's front axle linear-range stiffness k C0 [N/rad]."""
REAR_STIFFNESS = 137000.0
"""The sedan's rear axle linear-range stiffness k C0 [N/rad]."""


def test_a_restart_makes_the_bound_wide_again() -> None:
    trust = TrustEstimator(CAR)
    for _ in range(500):  # 5 s of straight driving at 20 m/s: the bound settles low
        trust.update(0.01, speed=20.0, front_linear_stiffness=FRONT_STIFFNESS,
                     rear_linear_stiffness=REAR_STIFFNESS, front_abs_slip=0.0,
                     rear_abs_slip=0.0, front_friction=1.0, rear_friction=1.0,
                     front_force=0.0, rear_force=0.0, longitudinal_acceleration=0.0,
                     lateral_acceleration=0.0, virtual_error=0.0, excitation_derivative=0.0)
    settled = trust.velocity_bound
    assert settled < 0.02
    trust.restart(0.0)
    assert trust.velocity_bound == RESTART_VELOCITY_BOUND
    assert math.isnan(trust.road_friction) and trust.friction_utilization == 0.0


def _settled_bound(straight_yaw_residual: float = 0.0,
                   accelerometer_gain_error: float = 0.0) -> float:
    """The rear slip bound [rad] after 5 s at 20 m/s and 3 m/s^2 with those witnesses (the
    near-straight yaw residual [rad/s], the learned accelerometer gain error [-])."""
    trust = TrustEstimator(CAR)
    for _ in range(500):
        trust.update(0.01, speed=20.0, front_linear_stiffness=FRONT_STIFFNESS,
                     rear_linear_stiffness=REAR_STIFFNESS, front_abs_slip=0.01,
                     rear_abs_slip=0.01, front_friction=1.0, rear_friction=1.0,
                     front_force=1500.0, rear_force=1300.0, longitudinal_acceleration=0.0,
                     lateral_acceleration=3.0, virtual_error=0.0, excitation_derivative=0.0,
                     straight_yaw_residual=straight_yaw_residual,
                     accelerometer_gain_error=accelerometer_gain_error)
    return trust.rear_slip_angle_bound


def _low_mu_bound(friction: float, force_coefficient: float, dry_force: float,
                  swing: float = 0.0) -> float:
    """The velocity bound [m/s] after 4 s of a snow road's build-up (11 m/s, 3 m/s^2, both
    axles at ``force_coefficient`` with the slip that gives at the adapted ``friction``) on a
    car whose dry road's force is ``dry_force`` (0: the unshown-friction term off); with a
    ``swing``, at that force coefficient over 2.5-3.5 s instead (a lane change's swing)."""
    trust = TrustEstimator(dataclasses.replace(CAR, dry_force=dry_force))
    for k in range(400):
        coefficient = swing if 250 <= k < 350 and swing else force_coefficient
        slips = []
        for stiffness, load in ((FRONT_STIFFNESS, CAR.front_load),
                                (REAR_STIFFNESS, CAR.rear_load)):
            used = coefficient / friction  # 1 - (1 - x)^3 of the brush axle
            slips.append(3.0 * friction * load * (1.0 - (1.0 - used) ** (1.0 / 3.0)) / stiffness)
        trust.update(0.01, speed=11.0, front_linear_stiffness=FRONT_STIFFNESS,
                     rear_linear_stiffness=REAR_STIFFNESS, front_abs_slip=slips[0],
                     rear_abs_slip=slips[1], front_friction=friction, rear_friction=friction,
                     front_force=coefficient * CAR.front_load,
                     rear_force=coefficient * CAR.rear_load, longitudinal_acceleration=0.0,
                     lateral_acceleration=3.0, virtual_error=0.0, excitation_derivative=0.0)
    return trust.velocity_bound


def test_a_friction_the_road_has_not_shown_widens_the_bound() -> None:
    """The slow J-turn on snow, seed 4: the friction learned 0.47 in the build-up (road 0.35,
    the axles carrying ~0.3) made the model pin v hard, the bound 0.028 m/s against an error of
    0.073, 86% covered. Below a dry road's force the gap between the adapted friction and the
    force carried is a force error the model may make: the bound now widens with it."""
    dry = 0.4
    learned_high = _low_mu_bound(0.47, 0.30, dry)
    # measured 0.025 -> 0.034 m/s (0.043 without the term at the road's 0.35)
    assert learned_high > 1.25 * _low_mu_bound(0.47, 0.30, 0.0)
    # nothing unshown: a friction the axles use in full (a slide: the widest), or a dry
    # road's force
    sliding = _low_mu_bound(0.30, 0.30, dry)
    assert sliding == _low_mu_bound(0.30, 0.30, 0.0) and sliding > learned_high
    assert _low_mu_bound(1.0, 0.45, dry) == _low_mu_bound(1.0, 0.45, 0.0)
    # a friction the axles carried a moment ago has been shown (a lane change on snow)
    # (measured 0.0390 against 0.0413 m/s without the swing; 0.0323 without the term)
    assert _low_mu_bound(0.40, 0.30, dry, swing=0.38) < 0.97 * _low_mu_bound(0.40, 0.30, dry)


def test_the_slow_j_turn_that_learned_its_friction_high_is_covered() -> None:
    """Seed 4's slow J-turn on snow (above): 86.3% of its rear slip samples were inside the
    bound, now 94.6% (the SUV's 84.4 -> 91.8%; its mean bound still within 2.5 x its RMS
    error + 0.15 deg)."""
    d = make_drive("slow_j_turn_snow", 4)
    rear = score_trust(d, run_estimator(make_estimator(
        "smo", vehicle_config_for("slow_j_turn_snow")), d)).rear
    assert rear.coverage >= 0.93
    assert rear.non_vacuity <= 1.0


def test_a_yaw_offset_seen_on_the_straights_widens_the_bound() -> None:
    """Beyond 0.3 deg/s the near-straight yaw residual widens the bound, whatever its sign;
    within it (what clean drives show) it changes nothing."""
    clean = _settled_bound()
    assert _settled_bound(math.radians(0.25)) == clean
    assert _settled_bound(math.radians(-0.25)) == clean
    offset = _settled_bound(math.radians(1.0))
    assert offset == _settled_bound(math.radians(-1.0))
    # the drive + 0.35 x 20 m/s x 0.7 deg/s = 0.086 m/s^2 over a pinning of ~8.9 1/s: ~0.0097
    # m/s of lateral velocity, x 3 / 20 m/s: 0.083 deg wider (measured 0.084: 0.28 -> 0.36)
    assert math.radians(0.07) < offset - clean < math.radians(0.1)


def test_a_learned_accelerometer_gain_error_widens_the_bound() -> None:
    """|g a_y| joins the load term: a 5% gain error at 3 m/s^2 adds 0.15 m/s^2 to the drive."""
    clean = _settled_bound()
    wider = _settled_bound(accelerometer_gain_error=-0.05)
    assert wider == _settled_bound(accelerometer_gain_error=0.05)
    # 0.15 m/s^2 over a pinning of ~8.9 1/s: ~0.017 m/s, x 3 / 20 m/s: ~0.14 deg wider
    assert math.radians(0.12) < wider - clean < math.radians(0.17)


def test_undeclared_roll_on_the_suv_track_is_covered() -> None:
    """4 deg/g of body roll the TOML does not declare reads a_y ~7% high; on the SUV's dry
    track the gain learner finds part of it (0.04-0.06) and the bound widens on what it found
    (seed 1: 73.0% covered before, measured 92.3%, ratio 0.38)."""
    rolled, config = robustness_benchmark().variant_case("suv_track_laps_dry", "roll 4 deg/g")
    rear = score_trust(rolled, run_estimator(make_estimator("smo", config), rolled)).rear
    assert rear.coverage >= 0.9
    assert rear.non_vacuity <= 1.0


def test_the_sensor_offset_drive_is_covered() -> None:
    """``sensor_offset`` (0.5 m/s^2 and 1 deg/s offsets): the yaw drift check's baseline reads
    the offset on the lane changes' straights and the bound widens on it (seed 1: 47.5%
    covered before, measured 93.8%, mean bound 0.35 deg for 0.25 deg RMS)."""
    rear, rear_bound, _, _ = _errors("sensor_offset")
    assert np.mean(rear <= rear_bound) >= 0.9
    rms = math.sqrt(float(np.mean(rear * rear)))
    assert np.mean(rear_bound) <= 2.5 * rms + math.radians(0.15)


def test_the_estimator_reports_no_bound_in_paper_mode() -> None:
    import dataclasses

    config = vehicle_config_for("wide_lane_change_low_mu")
    config = dataclasses.replace(config, observer=dataclasses.replace(
        config.observer, saturating_tires=False))
    estimator = make_estimator("smo", config)
    estimate = estimator.step(SensorSample(0.0, 0.0, 0.0, 0.0, 20.0), 0.01)
    estimate = estimator.step(SensorSample(0.0, 0.0, 0.0, 0.0, 20.0), 0.01)
    assert math.isnan(estimate.rear_slip_angle_bound) and math.isnan(estimate.road_friction)


def test_a_longitudinal_acceleration_bump_does_not_read_as_friction() -> None:
    """A 30 ms a_x bump of 7 m/s^2 (plausible) in the lane changes on snow (mu 0.4): with the
    raw a_x in the force coefficient the peak read 0.82 and held it for seconds."""
    name = "continuous_lane_changes_snow"
    bumped = with_spike(drive(name), "longitudinal_acceleration", 8.0, 0.03, 7.0)
    t = run_estimator(make_estimator("smo", vehicle_config_for(name)), bumped)
    assert np.nanmax(t.columns["road_friction"]) < 0.5  # measured 0.42 (clean 0.42)


def test_road_friction_and_the_bounds_stay_physical_on_absurd_forces() -> None:
    trust = TrustEstimator(CAR)
    for _ in range(200):  # a 5 g "slide" at 5 m/s: nothing a car does, values still bounded
        trust.update(0.01, speed=5.0, front_linear_stiffness=FRONT_STIFFNESS,
                     rear_linear_stiffness=REAR_STIFFNESS, front_abs_slip=0.6,
                     rear_abs_slip=0.6, front_friction=0.1, rear_friction=0.1,
                     front_force=45000.0, rear_force=35000.0, longitudinal_acceleration=20.0,
                     lateral_acceleration=49.0, virtual_error=5.0, excitation_derivative=0.0)
    assert trust.road_friction == 1.6
    assert trust.rear_slip_angle_bound <= math.pi / 2
    assert 0.0 <= trust.friction_utilization <= 1.0


def test_a_stop_forgets_the_road_friction() -> None:
    """After a standstill the road may be another: what the slide showed is forgotten."""
    name = "continuous_lane_changes_snow"
    estimator = make_estimator("smo", vehicle_config_for(name))
    previous = None
    for time, sample in drive(name).samples():  # up to the end of the first slide
        if time > 5.0:
            break
        estimator.step(sample, 0.01 if previous is None else time - previous)
        previous = time
    trust = estimator.trust  # type: ignore[attr-defined]
    assert trust.peak_force_coefficient > 0.3
    speed = sample.vehicle_speed
    for _ in range(400):  # brake straight to a stop at 5 m/s^2, stand
        speed = max(0.0, speed - 0.05)
        stopped = estimator.step(SensorSample(0.0, 0.0, 0.0, -5.0 if speed else 0.0, speed), 0.01)
    assert not stopped.valid and math.isnan(stopped.rear_slip_angle_bound)
    assert math.isnan(stopped.road_friction) and math.isnan(stopped.friction_utilization)
    while speed < 6.0:  # drive off
        speed += 0.03
        moving = estimator.step(SensorSample(0.0, 0.0, 0.0, 3.0, speed), 0.01)
    assert trust.peak_force_coefficient == 0.0 and math.isnan(moving.road_friction)


def test_the_friction_margin_keys_must_ramp_up() -> None:
    vehicle = {"name": "test", "mass": 1500.0, "yaw_inertia": 2500.0, "cg_to_front_axle": 1.1,
               "cg_to_rear_axle": 1.6, "steering_ratio": 15.0,
               "front_cornering_stiffness": 90000.0, "rear_cornering_stiffness": 100000.0}
    with pytest.raises(ConfigError, match="linear_margin_onset_force < linear_margin_full_force"):
        parse_vehicle_config({"vehicle": vehicle, "observer": {
            "linear_margin_onset_force": 0.7, "linear_margin_full_force": 0.5}}, "test.toml")


@pytest.mark.parametrize("name", ["step_steer", "circle_to_limit", "brake_in_turn",
                                  "slalom_bank_ramp_dry", "race_laps_dry"])
def test_utilization_after_a_slide_is_against_the_adapted_friction_again(name: str) -> None:
    """The remembered peak decays toward 0 once the slide is over; against it the utilization
    of the driving that followed read 1.0 (median error 0.33-0.45 on these drives, now
    0.02-0.20: the dry prior of 1.0 is what is left, e.g. on the race car's slicks)."""
    d, t = drive(name), trace(name, "smo")
    assert score_trust(d, t).friction.utilization_median_error < 0.25, name
    mask = score_mask(d, t)
    utilization = t.columns["friction_utilization"][mask]
    known = np.isfinite(utilization) & np.isfinite(d.extra["true_friction_utilization"][mask])
    assert np.mean(utilization[known] > 0.99) < 0.5, name


@pytest.mark.pure_python
@pytest.mark.parametrize(("every", "updates_per_step"), [(1, 0.5), (2, 1.0)])
def test_the_observer_updates_the_trust_estimator_once_its_period_has_passed(
        every: int, updates_per_step: float, monkeypatch: pytest.MonkeyPatch) -> None:
    """At 100 Hz every second step (the hot path), at 50 Hz every step; each update
    integrates the whole time since the last one, and a (re)start's first step updates."""
    name = "slalom_bank_high_mu"
    observer = make_estimator("smo", vehicle_config_for(name))
    passed: list[float] = []
    update = TrustEstimator.update

    def counting_update(trust: TrustEstimator, dt: float,
                        **rest: float) -> tuple[float, float, float, float]:
        passed.append(dt)
        return update(trust, dt, **rest)

    monkeypatch.setattr(TrustEstimator, "update", counting_update)
    rows = list(drive(name).samples())[::every]
    previous = rows[0][0] - 0.01 * every
    steps = 0
    first_bound = math.nan
    for time, sample in rows:
        estimate = observer.step(sample, time - previous)
        previous = time
        if estimate.valid:
            steps += 1
            if steps == 1:
                first_bound = estimate.rear_slip_angle_bound
                assert len(passed) == 1  # the entering step updated
            if every == 2:  # on the row's own sample (its last substep), not an interpolated one
                assert observer.trust.elapsed == 0.0, time
    assert math.isfinite(first_bound)
    assert len(passed) == pytest.approx(updates_per_step * steps, abs=2)
    # the time integrated is the time driven in the operating range (0.01 s a step)
    assert sum(passed) == pytest.approx(0.01 * every * steps, abs=0.03)
    assert max(passed) == pytest.approx(0.02, abs=0.0015)  # (the drive's timestamp jitter)


@pytest.mark.pure_python
def test_a_restart_integrates_no_time_from_before_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """After a dropout the first update integrates the restart step alone, not the time left
    over from before the gap."""
    name = "slalom_bank_high_mu"
    d = drive(name)
    observer = make_estimator("smo", vehicle_config_for(name))
    passed: list[tuple[int, float]] = []
    update = TrustEstimator.update
    step = 0

    def counting_update(trust: TrustEstimator, dt: float,
                        **rest: float) -> tuple[float, float, float, float]:
        passed.append((step, dt))
        return update(trust, dt, **rest)

    monkeypatch.setattr(TrustEstimator, "update", counting_update)
    gapped = with_dropout(d, 8.0, 0.305)  # a gap that ends with 0.005 s of a period left
    rows = list(gapped.samples())
    previous = rows[0][0] - 0.01
    gap_step = -1
    for step, (time, sample) in enumerate(rows):  # (step: read by counting_update)
        if time - previous > 0.1:
            gap_step = step
            assert observer.trust.elapsed > 0.0  # (a period under way when the gap came)
        observer.step(sample, time - previous)
        previous = time
    assert gap_step > 0
    after = [dt for at, dt in passed if at == gap_step]
    assert after == [INTEGRATION_STEP]  # the restart step's own time (a gap is one step)


def test_a_free_secant_tuning_restored_from_a_saturating_snapshot_reports_no_trust() -> None:
    """The daemon's reload carries the state to another tuning of the same car; the paper's
    free secant stiffnesses compute no trust outputs: they must not stand frozen."""
    name = "slalom_bank_high_mu"
    config = vehicle_config_for(name)
    rows = list(drive(name).samples())
    saturating = make_estimator("smo", config)
    previous = rows[0][0] - 0.01
    for time, sample in rows[:800]:
        estimate = saturating.step(sample, time - previous)
        previous = time
    assert estimate.valid and math.isfinite(estimate.rear_slip_angle_bound)
    free = make_estimator("smo", dataclasses.replace(
        config, observer=dataclasses.replace(config.observer, saturating_tires=False)))
    free.restore(saturating.snapshot())
    valid = 0
    for time, sample in rows[800:]:
        estimate = free.step(sample, time - previous)
        previous = time
        if estimate.valid:
            valid += 1
            assert all(math.isnan(value) for value in (
                estimate.rear_slip_angle_bound, estimate.body_slip_angle_bound,
                estimate.road_friction, estimate.friction_utilization)), time
    assert valid > 500
