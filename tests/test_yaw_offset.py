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
    CREEP_SPEED,
    CREEP_YAW_TOLERANCE,
    LEARNING_SPAN,
    MINIMUM_STOP_TIME,
    MOTION_TRAIL,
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
WHEELBASE = 2.75
SPAN = STANDSTILL_SETTLE_TIME + LEARNING_SPAN * LEARNING_TIME


class Car:
    """Feeds a learner sample by sample, as the estimators do (the previous speed known)."""

    def __init__(self, limit: float = LIMIT) -> None:
        self.learner = YawRateOffsetEstimator(limit, LEARNING_TIME, WHEELBASE)
        self.previous: float | None = None

    @property
    def offset(self) -> float:
        return self.learner.offset

    def run(self, yaw_rates: np.ndarray | float, seconds: float = 0.0, *, speed: float = 0.0,
            road_wheel_angle: float = 0.0) -> float:
        rates = (np.full(round(seconds / DT), yaw_rates) if isinstance(yaw_rates, float)
                 else yaw_rates)
        for r in rates:
            self.learner.update(float(r), speed, road_wheel_angle, DT, self.previous)
            self.previous = speed
        return self.learner.offset

    def drive_off(self) -> float:
        """Moving off through the low speeds: the stop ends."""
        for speed in (0.1, 0.5, 1.0, 2.0):
            self.run(0.0, DT, speed=speed)
        return self.learner.offset

    def arrive(self) -> None:
        """Coming to rest through the low speeds."""
        for speed in (2.0, 1.0, 0.5, 0.1):
            self.run(0.0, DT, speed=speed)


def noisy(offset: float, seconds: float, seed: int = 1, noise: float = 0.005) -> np.ndarray:
    """Readings of a sensor at rest [rad/s]: 0.3 deg/s RMS of noise around ``offset``."""
    rng = np.random.default_rng(seed)
    return offset + noise * rng.standard_normal(round(seconds / DT))


def test_a_stop_is_learned_as_its_mean_when_it_ends() -> None:
    car = Car()
    assert car.run(noisy(0.02, 3.0)) == 0.0  # merged only when the stop ends
    assert car.drive_off() == pytest.approx(0.02, abs=0.0015)  # the first stop: its mean
    assert car.learner.learned_time == pytest.approx(  # (to a sample)
        3.0 - STANDSTILL_SETTLE_TIME - MOTION_TRAIL, abs=1.5 * DT)


def test_the_settle_time_and_the_rolling_off_are_not_learned() -> None:
    """Noise-free: the stop's mean is exactly that of the readings between the settle time
    and the last MOTION_TRAIL, where the body still rocks and the car starts to roll."""
    car = Car()
    car.run(0.012, STANDSTILL_SETTLE_TIME - 0.1)
    car.run(0.010, 2.0)
    car.run(0.013, MOTION_TRAIL - 0.05)  # within STEADY_TOLERANCE: not motion, not learned
    assert car.drive_off() == pytest.approx(0.010, abs=1e-12)


def test_a_noisy_sensor_s_short_stops_are_learned() -> None:
    """The motion check does not drop stops for the sensor's noise: 0.6 deg/s RMS (three
    times the simulator's), 2 s stops (0.7 s learned), 20 of them, each within 0.2 deg/s."""
    for seed in range(20):
        car = Car()
        car.run(noisy(-0.026, 2.0, seed=seed, noise=math.radians(0.6)))
        assert car.drive_off() == pytest.approx(-0.026, abs=math.radians(0.2)), seed


def test_a_stop_shorter_than_the_minimum_counts_nothing() -> None:
    car = Car()
    car.run(noisy(0.02, STANDSTILL_SETTLE_TIME + MOTION_TRAIL + MINIMUM_STOP_TIME - 0.05))
    assert car.drive_off() == 0.0


def test_a_long_stop_merges_at_the_end_of_its_span_and_then_holds() -> None:
    """A stop with the ignition on does not keep changing the learned state (the daemon
    rewrites its state file when it changes)."""
    car = Car()
    learned = car.run(noisy(0.02, SPAN + 0.05))
    assert learned == pytest.approx(0.02, abs=0.001)
    assert car.run(noisy(0.03, 30.0)) == learned
    assert car.drive_off() == learned


def test_a_later_stop_weighs_by_its_learned_time() -> None:
    """The offset drifts with temperature: each stop renews it by 1 - exp(-T / learning_time)."""
    car = Car()
    car.run(0.01, 3.0)
    car.drive_off()
    car.run(0.0, 60.0, speed=20.0)
    car.arrive()
    car.run(0.03, 3.0)
    before = car.learner.learned_time
    offset = car.drive_off()
    learned = car.learner.learned_time - before
    assert learned == pytest.approx(3.0 - STANDSTILL_SETTLE_TIME - MOTION_TRAIL, abs=1.5 * DT)
    assert offset == pytest.approx(0.01 + 0.02 * (1.0 - math.exp(-learned / LEARNING_TIME)),
                                   abs=1e-9)


def test_nothing_is_learned_while_the_car_moves() -> None:
    car = Car()
    for speed in (STANDSTILL_SPEED, -STANDSTILL_SPEED, 0.05, 3.0, -3.0):
        car.run(noisy(0.02, 3.0), speed=speed)
    assert car.drive_off() == 0.0


def test_with_the_steering_turned_a_creep_could_yaw_unseen_so_nothing_is_learned() -> None:
    """Creeping at 0.2 m/s at full lock (4.5 m) reads 0 m/s and 0.044 rad/s, steadily: within
    the limit and steady, so only the steering tells it from an offset."""
    car = Car()
    car.run(0.044, 5.0, road_wheel_angle=0.55)
    assert car.drive_off() == 0.0
    car.arrive()
    limit = CREEP_YAW_TOLERANCE * WHEELBASE / CREEP_SPEED  # 4.6 deg of road wheel angle
    car.run(noisy(0.01, 3.0), road_wheel_angle=0.9 * limit)
    assert car.drive_off() == pytest.approx(0.01, abs=0.0015)


@pytest.mark.parametrize("case", ["beyond the limit", "a turntable starting", "stopping"])
def test_motion_during_a_stop_drops_the_whole_stop(case: str) -> None:
    """Nothing of a stop that shows motion is kept, neither before nor after it."""
    car = Car()
    t = np.arange(0.0, 6.0, DT)
    if case == "beyond the limit":
        rates = np.where((t > 2.0) & (t < 2.5), 0.06, 0.02)
    elif case == "a turntable starting":  # 0.02 rad/s^2 from 2 s, to 0.04 rad/s
        rates = np.clip(0.02 * (t - 2.0), 0.0, 0.04)
    else:  # a turntable coming to rest by 2 s
        rates = np.clip(0.02 * (2.0 - t), 0.0, 0.04)
    car.run(rates)
    assert car.drive_off() == 0.0
    car.arrive()
    car.run(noisy(0.01, 3.0))  # the next stop is learned again
    assert car.drive_off() == pytest.approx(0.01, abs=0.0015)


def test_a_speed_that_jumps_to_zero_is_no_stop() -> None:
    """A speed signal stuck at 0 while the car drives a curve (the plausibility checks take
    the 0 after 0.3 s): the stop is not reached through the low speeds, so not learned."""
    car = Car()
    car.run(0.0, 1.0, speed=15.0)
    car.run(0.03, 5.0, speed=0.0)  # a 500 m curve at 15 m/s
    assert car.drive_off() == 0.0
    car.arrive()
    car.run(noisy(0.01, 3.0))
    assert car.drive_off() == pytest.approx(0.01, abs=0.0015)


@pytest.mark.parametrize(("last_speed", "learned"), [(15.0, False), (0.8, True), (None, True)])
def test_after_a_dropout_a_stop_is_judged_by_the_last_speed_before_it(
    last_speed: float | None, learned: bool
) -> None:
    """The input checks hold a speed that drops to 0 at once (a sensor that reads 0 below
    2 km/h, or one stuck at 0), and the estimator restarts after them: a stop after 15 m/s is
    no stop, one after 0.8 m/s is; None: nothing new is known (here: parked at the start)."""
    car = Car()
    car.learner.interrupt(last_speed)
    car.previous = None  # the estimators forget the sample before a gap
    car.run(noisy(0.01, 3.0))
    assert car.drive_off() == (pytest.approx(0.01, abs=0.0015) if learned else 0.0)


def test_the_faster_the_last_speed_before_a_stop_the_closer_the_steering_must_be_to_centre(
) -> None:
    """A sensor that reads 0 below 1 m/s can hide a car rolling on at 0.9 m/s: at 72 deg of
    steering wheel (4.5 deg of road wheel) it would yaw 1.5 deg/s. After 0.9 m/s the stop is
    learned only within 1.6 deg of road wheel angle (0.5 deg/s at 0.9 m/s)."""
    car = Car()
    car.run(0.0, DT, speed=0.9)
    car.run(0.026, 3.0, road_wheel_angle=math.radians(4.5))
    assert car.drive_off() == 0.0
    car.run(0.0, DT, speed=0.9)
    car.run(noisy(0.01, 3.0), road_wheel_angle=math.radians(1.5))
    assert car.drive_off() == pytest.approx(0.01, abs=0.0015)
    car.arrive()  # from 0.1 m/s: the creep is taken at 0.3 m/s, 4.6 deg
    car.run(noisy(0.02, 3.0), road_wheel_angle=math.radians(4.5))
    assert 0.014 < car.drive_off() < 0.02  # merged (0.01 + 0.01 * 0.57)


def test_a_skipped_sample_ends_the_stop() -> None:
    car = Car()
    car.run(noisy(0.02, STANDSTILL_SETTLE_TIME + 0.6))
    car.learner.skip()  # what was learned counts (0.6 s, less the trail: below the minimum)
    car.run(noisy(0.02, STANDSTILL_SETTLE_TIME - 0.05, seed=2))
    assert car.drive_off() == 0.0  # the new stop had not settled


def test_limit_zero_turns_the_learning_off() -> None:
    car = Car(limit=0.0)
    car.run(noisy(0.02, 5.0))
    assert car.drive_off() == 0.0


def test_snapshot_restore_continues_bit_for_bit_and_clamps() -> None:
    car = Car()
    car.run(noisy(0.02, 2.5))  # mid-stop: released readings and a trail
    copy = Car()
    copy.learner.restore(car.learner.snapshot())
    copy.previous = car.previous
    assert copy.learner.snapshot() == car.learner.snapshot()
    rest = noisy(0.02, 2.0, seed=5)
    assert copy.run(rest) == car.run(rest)
    assert copy.drive_off() == car.drive_off() != 0.0
    copy.learner.restore(YawRateOffsetState(offset=0.3))
    assert copy.offset == LIMIT
    copy.learner.restore(YawRateOffsetState(offset=-0.3))
    assert copy.offset == -LIMIT


def test_a_restored_offset_is_refined_not_replaced_by_the_next_stop() -> None:
    car = Car()
    car.learner.restore_offset(0.02)
    car.run(0.0, 1.8)  # 0.5 s learned (to a sample)
    before = car.learner.learned_time
    assert before == LEARNING_TIME  # the restored offset counts as learned
    offset = car.drive_off()
    learned = car.learner.learned_time - before
    assert learned == pytest.approx(0.5, abs=1.5 * DT)
    assert offset == pytest.approx(0.02 * math.exp(-learned / LEARNING_TIME), abs=1e-9)
    car.learner.restore_offset(0.3)
    assert car.offset == LIMIT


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
    for i in range(500):  # driving off at 4 m/s^2
        estimate = estimator.step(SensorSample(0.0, 0.03, 0.0, 4.0, min(0.04 * i, 20.0)), DT)
    assert estimate.valid
    assert abs(estimate.yaw_rate) < 1e-3
    assert abs(estimate.lateral_acceleration_bias) < 0.05  # not u times 0.03 = 0.6 m/s^2
