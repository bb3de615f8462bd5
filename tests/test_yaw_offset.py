"""The yaw-rate sensor offset learned at standstill: the learner alone, and in the estimators."""

import dataclasses
import functools
import math

import numpy as np
import pytest

from smo_can.estimation.records import SensorSample
from smo_can.estimation.registry import ESTIMATORS, make_estimator
from smo_can.estimation.state import YawRateOffsetState
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.estimation.yaw_offset import (
    LEARNING_SPAN,
    STANDSTILL_SETTLE_TIME,
    STANDSTILL_SPEED,
    YawRateOffsetEstimator,
)
from smo_can.io.drive_csv import Drive
from smo_can.scoring.evaluate import run_estimator, score_trace
from smo_can.sim import maneuvers
from smo_can.sim.maneuvers import vehicle_config_for
from smo_can.sim.simulate import simulate

DT = 0.01
LIMIT = 0.05
LEARNING_TIME = 2.0


def learner() -> YawRateOffsetEstimator:
    return YawRateOffsetEstimator(LIMIT, LEARNING_TIME)


def feed(estimator: YawRateOffsetEstimator, yaw_rates: np.ndarray, speed: float = 0.0) -> float:
    offset = estimator.offset
    for r in yaw_rates:
        offset = estimator.update(float(r), speed, DT)
    return offset


def noisy(offset: float, seconds: float, seed: int = 1, noise: float = 0.005) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return offset + noise * rng.standard_normal(round(seconds / DT))


def test_a_standstill_learns_the_offset_after_it_has_settled() -> None:
    estimator = learner()
    # nothing within the settle time (the body still rocks after the stop)
    assert feed(estimator, noisy(0.02, STANDSTILL_SETTLE_TIME - 0.05)) == 0.0
    # then a running mean: 0.5 s is enough within the noise's 0.005 / sqrt(50)
    assert feed(estimator, noisy(0.02, 0.55, seed=2)) == pytest.approx(0.02, abs=0.002)
    assert feed(estimator, noisy(0.02, 4.0, seed=3)) == pytest.approx(0.02, abs=0.001)


def test_nothing_is_learned_while_the_car_moves() -> None:
    estimator = learner()
    for speed in (STANDSTILL_SPEED, -STANDSTILL_SPEED, 0.5, 20.0, -3.0):
        assert feed(estimator, noisy(0.02, 3.0), speed=speed) == 0.0
    # the speed noise of a car at rest (0.03 m/s RMS) is a standstill
    rng = np.random.default_rng(4)
    for r in noisy(0.02, 3.0):
        estimator.update(float(r), 0.03 * float(rng.standard_normal()), DT)
    assert estimator.offset == pytest.approx(0.02, abs=0.002)


def test_a_moving_reading_is_no_offset_and_the_standstill_settles_again() -> None:
    """A car creeping below the speed sensor's resolution (or a turntable) yaws: beyond the
    limit the standstill is not learned from, and after it the settle time starts over."""
    estimator = learner()
    assert feed(estimator, noisy(0.08, 3.0)) == 0.0  # creeping at 0.4 m/s on a 5 m circle
    assert feed(estimator, noisy(0.01, STANDSTILL_SETTLE_TIME - 0.05)) == 0.0
    assert feed(estimator, noisy(0.01, 3.0)) == pytest.approx(0.01, abs=0.001)
    # driving off and stopping again: the new stop settles before anything is learned
    feed(estimator, noisy(0.0, 1.0), speed=5.0)
    assert feed(estimator, noisy(0.04, STANDSTILL_SETTLE_TIME - 0.05)) == pytest.approx(
        0.01, abs=0.001)


def test_each_standstill_renews_the_offset() -> None:
    """The offset drifts with temperature: a later standstill replaces it in a few time
    constants (a low-pass once the first standstills have learned LEARNING_TIME)."""
    estimator = learner()
    feed(estimator, noisy(0.01, 10.0))
    feed(estimator, noisy(0.0, 60.0), speed=20.0)
    after_one_time_constant = feed(estimator, noisy(0.03, STANDSTILL_SETTLE_TIME + LEARNING_TIME))
    assert 0.020 < after_one_time_constant < 0.026  # 0.01 + 0.02 (1 - 1/e) = 0.0226
    # the rest of the standstill's span: 0.01 + 0.02 (1 - exp(-3)) = 0.029
    rest = (LEARNING_SPAN - 1.0) * LEARNING_TIME
    assert feed(estimator, noisy(0.03, rest)) == pytest.approx(0.029, abs=0.001)


def test_a_long_standstill_learns_for_its_span_then_holds() -> None:
    """A stop with the ignition on does not keep changing the learned state (the daemon
    rewrites its state file when it changes)."""
    estimator = learner()
    span = STANDSTILL_SETTLE_TIME + LEARNING_SPAN * LEARNING_TIME
    learned = feed(estimator, noisy(0.02, span))
    assert learned == pytest.approx(0.02, abs=0.001)
    assert feed(estimator, noisy(0.03, 30.0)) == learned
    feed(estimator, noisy(0.0, 0.1), speed=3.0)  # the next standstill learns again
    assert feed(estimator, noisy(0.03, span)) == pytest.approx(0.03, abs=0.002)


def test_a_dropout_restarts_the_standstill() -> None:
    estimator = learner()
    feed(estimator, noisy(0.02, STANDSTILL_SETTLE_TIME - 0.05))
    estimator.interrupt()
    assert feed(estimator, noisy(0.02, 0.5)) == 0.0


def test_limit_zero_turns_the_learning_off() -> None:
    estimator = YawRateOffsetEstimator(0.0, LEARNING_TIME)
    assert feed(estimator, noisy(0.02, 5.0)) == 0.0


def test_snapshot_restore_continues_and_clamps() -> None:
    estimator = learner()
    feed(estimator, noisy(0.02, 1.5))
    copy = learner()
    copy.restore(estimator.snapshot())
    rest = noisy(0.02, 2.0, seed=5)
    assert feed(copy, rest) == feed(estimator, rest)
    copy.restore(YawRateOffsetState(offset=0.3))
    assert copy.offset == LIMIT
    copy.restore(YawRateOffsetState(offset=-0.3))
    assert copy.offset == -LIMIT


# --- in the estimators --------------------------------------------------------------------


@functools.cache
def drive_off(yaw_rate_offset_deg: float) -> Drive:
    """The library's standstill, drive-off and stop (2 s standing first) with another offset."""
    scenario = maneuvers.standstill_drive_off_stop(1)
    return simulate(dataclasses.replace(scenario, sensors=dataclasses.replace(
        scenario.sensors, yaw_rate_offset=math.radians(yaw_rate_offset_deg))))


def without_learning(config: VehicleConfig) -> VehicleConfig:
    return dataclasses.replace(config, observer=dataclasses.replace(
        config.observer, standstill_yaw_rate_offset_limit=0.0))


@pytest.mark.parametrize("offset_deg", [-2.0, 1.0])
def test_the_offset_learned_at_standstill_is_taken_out_of_the_drive(offset_deg: float) -> None:
    """Measured (seed 1), rear slip RMS / peak [deg]: SMO -2 deg/s 1.63 / 3.03 -> 0.03 / 0.08,
    +1 deg/s 0.28 / 0.93 -> 0.03 / 0.08 (the drive's own 0.15 deg/s: 0.03 / 0.09); the
    fixed-stiffness observer -2 deg/s 0.32 -> 0.04. The offset is u times itself in a_y - u r,
    which the drive-off's speed ramp keeps changing under the bank estimator."""
    drive = drive_off(offset_deg)
    config = vehicle_config_for("standstill_drive_off_stop")
    for name, bound in (("smo", 0.08), ("linear", 0.08)):
        estimator = make_estimator(name, config)
        score = score_trace(drive, run_estimator(estimator, drive), name)
        assert score.rear_slip_rms_deg < bound, name
        assert estimator.yaw_offset.offset == pytest.approx(  # type: ignore[attr-defined]
            math.radians(offset_deg), abs=math.radians(0.05))
    unlearned = make_estimator("smo", without_learning(config))
    score = score_trace(drive, run_estimator(unlearned, drive), "smo")
    assert score.rear_slip_rms_deg > 0.2  # what the learning takes away (0.28 at +1 deg/s)


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_without_a_standstill_nothing_changes(name: str) -> None:
    """A drive that never stands still runs bit for bit as without the learner."""
    drive = maneuvers.make_drive("sensor_offset")
    config = vehicle_config_for("sensor_offset")
    with_learner = run_estimator(make_estimator(name, config), drive)
    without = run_estimator(make_estimator(name, without_learning(config)), drive)
    for column, values in with_learner.columns.items():
        np.testing.assert_array_equal(values, without.columns[column], err_msg=column)


def test_the_estimate_uses_the_corrected_yaw_rate() -> None:
    """After a standstill with the sensor reading 0.03 rad/s, a straight reads as straight."""
    estimator = make_estimator("smo", vehicle_config_for("step_steer"))
    for _ in range(300):
        estimator.step(SensorSample(0.0, 0.03, 0.0, 0.0, 0.0), DT)
    for _ in range(300):
        estimate = estimator.step(SensorSample(0.0, 0.03, 0.0, 0.0, 20.0), DT)
    assert estimate.valid
    assert abs(estimate.yaw_rate) < 1e-3
    assert abs(estimate.lateral_acceleration_bias) < 0.05  # not u times 0.03 = 0.6 m/s^2
