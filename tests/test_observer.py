"""Sliding-mode observer behaviour: edges, validity, projection, reset, protocol."""

import dataclasses
import math

import numpy as np
import pytest

from smo_can.errors import ConfigError
from smo_can.estimation.observer import SlidingModeObserver
from smo_can.estimation.records import Estimate, SensorSample
from smo_can.estimation.registry import ESTIMATORS, make_estimator
from smo_can.io.vehicle_toml import load_default_vehicle_config
from smo_can.scoring.evaluate import OPTIONAL_COLUMNS, run_estimator
from smo_can.sim.lti import section4_drive

CONFIG = load_default_vehicle_config()


def turning(speed: float = 20.0, swa: float = 0.6) -> SensorSample:
    vehicle = CONFIG.vehicle
    r = vehicle.steady_state_yaw_rate(swa / vehicle.steering_ratio, speed)
    return SensorSample(swa, r, speed * r, 0.0, speed)


def assert_finite(estimate: Estimate) -> None:
    for name, value in estimate._asdict().items():
        if isinstance(value, float) and name not in OPTIONAL_COLUMNS:
            assert math.isfinite(value), name


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_standstill_reversing_and_drive_off_stay_finite(name: str) -> None:
    estimator = make_estimator(name, CONFIG)
    speeds = [0.0] * 50 + [-3.0] * 50 + [0.0] * 10 + [0.05 * i for i in range(400)] + [20.0] * 100
    for i, speed in enumerate(speeds):
        sample = SensorSample(0.3 * math.sin(i / 20), 0.05, 0.4, 0.3, speed)
        estimate = estimator.step(sample, 0.01)
        assert_finite(estimate)
        if speed < CONFIG.observer.minimum_speed:
            assert not estimate.valid
    assert estimate.valid


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_non_finite_input_holds_last_values_flagged_invalid(name: str) -> None:
    """A non-finite yaw rate or speed holds (a lost steering angle alone propagates v,
    tests/test_restart.py, but not from a held state)."""
    estimator = make_estimator(name, CONFIG)
    for _ in range(100):
        good = estimator.step(turning(), 0.01)
    assert good.valid
    for bad in (
        SensorSample(0.6, math.inf, 1.0, 0.0, 20.0),
        SensorSample(0.6, 0.1, 1.0, 0.0, -math.inf),
    ):
        held = estimator.step(bad, 0.01)
        assert not held.valid
        assert held.lateral_velocity == good.lateral_velocity
    # the steering angle alone lost (after a hold: no propagation from a held state)
    lost = estimator.step(SensorSample(math.nan, 0.1, 1.0, 0.0, 20.0), 0.01)
    assert not lost.valid and lost.lateral_velocity == good.lateral_velocity
    for bad_dt in (-0.01, math.nan):
        assert not estimator.step(turning(), bad_dt).valid
    # what the car did meanwhile is unknown: a restart, invalid at first, valid again by the
    # restart rule in the steady turn (within 2 s)
    steps = [estimator.step(turning(), 0.01) for _ in range(200)]
    assert not steps[0].valid and steps[-1].valid
    last = steps[-1]
    assert estimator.step(turning(), 0.0) == last  # a repeated timestamp: no time, no change


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_a_long_row_is_integrated_in_substeps_along_the_inputs(name: str) -> None:
    """dt = 0.05 s (a 20 Hz drive) gives what four 12.5 ms steps on the ramp give."""
    one, four = make_estimator(name, CONFIG), make_estimator(name, CONFIG)
    before, after = turning(swa=0.5), turning(swa=0.7)
    for estimator in (one, four):
        for _ in range(50):
            estimator.step(before, 0.01)
    long_row = one.step(after, 0.05)
    for k in range(1, 5):
        short = four.step(before.towards(after, k / 4), 0.0125)
    assert long_row.lateral_velocity == pytest.approx(short.lateral_velocity, rel=1e-9, abs=1e-12)
    assert long_row.rear_cornering_stiffness == pytest.approx(short.rear_cornering_stiffness,
                                                              rel=1e-9)


def test_invalid_before_any_step_is_neutral_and_finite() -> None:
    estimate = SlidingModeObserver(CONFIG).step(SensorSample(math.nan, 0, 0, 0, 10), 0.01)
    assert not estimate.valid
    assert estimate.lateral_velocity == 0.0
    assert_finite(estimate)


def learned(observer: SlidingModeObserver) -> tuple[float, ...]:
    """Everything the observer adapts: friction and linear-range stiffness per axle."""
    return (observer.front_friction, observer.rear_friction, observer.front_stiffness_factor,
            observer.rear_stiffness_factor, observer.front_cornering_stiffness,
            observer.rear_cornering_stiffness)


def test_low_speed_freezes_adaptation_and_decays_state() -> None:
    observer = SlidingModeObserver(CONFIG)
    for i in range(300):  # inconsistent and changing: adapts
        observer.step(SensorSample(0.6 + 0.3 * math.sin(i / 20), 0.3, 4.0, 0.0, 20.0), 0.01)
    assert learned(observer) != learned(SlidingModeObserver(CONFIG))
    speed = 20.0
    while speed >= CONFIG.observer.minimum_speed:
        speed -= 0.08  # 8 m/s^2 of braking: plausible
        observer.step(SensorSample(0.6, 0.3, 4.0, 0.0, speed), 0.01)
    frozen = learned(observer)
    before = abs(observer.lateral_velocity)
    assert before > 0.05
    for _ in range(200):
        speed = max(2.0, speed - 0.08)
        estimate = observer.step(SensorSample(0.6, 0.3, 4.0, 0.0, speed), 0.01)
        assert not estimate.valid
    assert learned(observer) == frozen
    assert abs(observer.lateral_velocity) < 0.05 * before


def test_hysteresis_on_the_minimum_speed() -> None:
    observer = SlidingModeObserver(CONFIG)
    u_min = CONFIG.observer.minimum_speed
    assert not observer.step(SensorSample(0, 0, 0, 0, u_min + 0.1), 0.01).valid
    assert observer.step(SensorSample(0, 0, 0, 0, u_min + 0.6), 0.01).valid
    assert observer.step(SensorSample(0, 0, 0, 0, u_min + 0.1), 0.01).valid
    assert not observer.step(SensorSample(0, 0, 0, 0, u_min - 0.1), 0.01).valid


def test_projection_keeps_stiffness_in_the_box() -> None:
    observer = SlidingModeObserver(CONFIG)
    bounds = CONFIG.stiffness_bounds
    vehicle = CONFIG.vehicle
    # a sustained, inconsistent excitation drives the estimates into the bounds
    for i in range(3000):
        observer.step(SensorSample(1.5 * math.sin(i / 30), 0.0, 6.0, 0.0, 15.0), 0.01)
        assert bounds.min_fraction * vehicle.front_cornering_stiffness <= (
            observer.front_cornering_stiffness
        ) <= bounds.max_fraction * vehicle.front_cornering_stiffness
        assert bounds.min_fraction * vehicle.rear_cornering_stiffness <= (
            observer.rear_cornering_stiffness
        ) <= bounds.max_fraction * vehicle.rear_cornering_stiffness


def test_reset_restores_the_initial_state() -> None:
    observer = SlidingModeObserver(CONFIG)
    fresh = observer.step(turning(), 0.01)
    for _ in range(500):
        observer.step(SensorSample(0.8, 0.2, 5.0, 0.0, 18.0), 0.01)
    observer.reset()
    assert observer.front_cornering_stiffness == CONFIG.vehicle.front_cornering_stiffness
    assert observer.bank.bias == 0.0
    assert observer.step(turning(), 0.01) == fresh


def test_outputs_follow_their_definitions() -> None:
    observer = SlidingModeObserver(CONFIG)
    for _ in range(200):
        e = observer.step(SensorSample(0.9, 0.35, 6.5, 0.0, 19.0), 0.01)
    a, b = CONFIG.vehicle.cg_to_front_axle, CONFIG.vehicle.cg_to_rear_axle
    delta = 0.9 / CONFIG.vehicle.steering_ratio
    assert e.body_slip_angle == pytest.approx(math.atan2(e.lateral_velocity, 19.0))
    assert e.rear_slip_angle == pytest.approx(math.atan2(e.lateral_velocity - b * e.yaw_rate, 19.0))
    assert e.front_slip_angle == pytest.approx(
        delta - math.atan2(e.lateral_velocity + a * e.yaw_rate, 19.0)
    )
    assert e.virtual_lateral_velocity == pytest.approx(e.lateral_velocity + observer.virtual_error)


def test_boundary_layer_option_reduces_chattering() -> None:
    """sat() in place of sign(): much smaller step-to-step stiffness changes, same tracking."""
    drive = section4_drive(CONFIG.vehicle, "slalom_and_turn")

    def run(boundary_layer: float) -> tuple[float, float]:
        config = dataclasses.replace(CONFIG, observer=dataclasses.replace(
            CONFIG.observer, boundary_layer=boundary_layer, saturating_tires=False))
        trace = run_estimator(SlidingModeObserver(config), drive)
        rear = trace.columns["rear_cornering_stiffness"] / CONFIG.vehicle.rear_cornering_stiffness
        error = trace.columns["lateral_velocity"] - drive.reference["lateral_velocity"]
        return float(np.sqrt(np.mean(np.diff(rear) ** 2))), float(np.sqrt(np.mean(error**2)))

    sign_chatter, sign_rms = run(0.0)
    sat_chatter, sat_rms = run(0.05)
    assert sat_chatter < 0.3 * sign_chatter
    assert sat_rms < 2.0 * sign_rms


def test_probes_read_the_state_after_each_step() -> None:
    """run_estimator's probes: the observer's adapted friction after each step, as a loop of
    one's own reads it (the diagnoses in tools/ rely on it), and the estimates unchanged."""
    drive = section4_drive(CONFIG.vehicle, "step_steer")
    probed = SlidingModeObserver(CONFIG)
    trace = run_estimator(probed, drive, probes={"friction": lambda: probed.rear_friction,
                                                 "k": lambda: probed.rear_stiffness_factor})
    stepped = SlidingModeObserver(CONFIG)
    friction, previous = [], None
    for t, sample in drive.samples():
        stepped.step(sample, 0.01 if previous is None else t - previous)
        previous = t
        friction.append(stepped.rear_friction)
    assert set(trace.probed) == {"friction", "k"}
    assert np.array_equal(trace.probed["friction"], friction)
    assert np.ptp(trace.probed["friction"]) > 0.01  # (it moves: the test can fail)
    plain = run_estimator(SlidingModeObserver(CONFIG), drive)
    assert plain.probed == {}
    for name, column in plain.columns.items():
        assert np.array_equal(column, trace.columns[name], equal_nan=True), name


def test_unknown_estimator_name_lists_the_choices() -> None:
    with pytest.raises(ConfigError, match="smo, fw, linear, integration"):
        make_estimator("kalman", CONFIG)


class _Driver:
    """Feeds an SMO synthetic, self-consistent samples at 100 Hz: steady-state steering for
    the yaw rate a_y / u (a neutral road, no noise)."""

    def __init__(self, estimator: SlidingModeObserver) -> None:
        self.estimator = estimator
        self.vehicle = estimator.vehicle

    def hold(self, duration: float, lateral_acceleration: float, speed: float = 20.0,
             to_lateral_acceleration: float | None = None, to_speed: float | None = None,
             offset: float = 0.0) -> None:
        """Ramp (or hold) a_y [m/s^2] and speed [m/s] over ``duration`` [s]; the
        accelerometer reads ``offset`` [m/s^2] high."""
        steps = round(duration / 0.01)
        end_ay = lateral_acceleration if to_lateral_acceleration is None else to_lateral_acceleration
        end_speed = speed if to_speed is None else to_speed
        vehicle = self.vehicle
        for k in range(1, steps + 1):
            a_y = lateral_acceleration + (end_ay - lateral_acceleration) * k / steps
            u = speed + (end_speed - speed) * k / steps
            r = a_y / u
            road_wheel = r * (vehicle.wheelbase + vehicle.understeer_gradient * u * u) / u
            self.estimator.step(SensorSample(road_wheel * vehicle.steering_ratio, r,
                                             a_y + offset, 0.0, u), 0.01)


def _smo(**observer: float) -> SlidingModeObserver:
    config = dataclasses.replace(CONFIG, observer=dataclasses.replace(CONFIG.observer,
                                                                      **observer))
    estimator = make_estimator("smo", config)
    assert isinstance(estimator, SlidingModeObserver)
    return estimator


def test_the_residual_bias_gives_the_bank_estimator_back_what_it_learns_later() -> None:
    """An accelerometer 0.5 m/s^2 high: in a 0.6 g corner only the residual bias learns it
    (the bank estimator learns in quasi-steady driving below 0.4 g); on the straight after it
    the bank estimator learns it too. Measured: the sum 0.52, 0.54, 0.52, 0.51 in the first
    four seconds of the straight (0.85, 0.75, 0.63, 0.56 when the correction kept it all)."""
    smo = _smo()
    drive = _Driver(smo)
    drive.hold(0.5, 0.0, to_lateral_acceleration=6.0, offset=0.5)
    drive.hold(4.0, 6.0, offset=0.5)
    assert smo.bank.bias == 0.0 and smo.bias_correction > 0.4
    drive.hold(0.5, 6.0, to_lateral_acceleration=0.0, offset=0.5)
    drive.hold(1.0, 0.0, offset=0.5)
    assert smo.bias_correction <= CONFIG.bank_estimator.change_threshold  # what it keeps
    for _ in range(6):
        assert abs(smo.bank.bias + smo.bias_correction - 0.5) < 0.06
        drive.hold(1.0, 0.0, offset=0.5)
    assert abs(smo.bias_correction) < 0.01


@pytest.mark.parametrize(("correction", "handed", "learned", "after", "handed_after"), [
    (0.2, 0.0, 0.05, 0.15, 0.05), (0.2, 0.0, 0.3, 0.05, 0.15), (0.2, 0.0, -0.1, 0.2, 0.0),
    (0.04, 0.0, 0.1, 0.04, 0.0),
    (-0.2, 0.0, -0.05, -0.15, -0.05), (-0.2, 0.0, -0.3, -0.05, -0.15), (-0.2, 0.0, 0.1, -0.2, 0.0),
    (-0.04, 0.0, -0.1, -0.04, 0.0),
    (0.05, 0.15, -0.1, 0.15, 0.05), (0.05, 0.15, -0.3, 0.2, 0.0),  # moving back: given back
    (-0.05, -0.15, 0.1, -0.15, -0.05),
])
def test_the_hand_over_gives_back_what_the_correction_holds_beyond_the_threshold_net(
    correction: float, handed: float, learned: float, after: float, handed_after: float,
) -> None:
    """The bank estimator's change_threshold (0.05 m/s^2) is kept; what it learns back is
    returned (its noise must not drain the correction)."""
    assert CONFIG.bank_estimator.change_threshold == 0.05
    smo = _smo()
    smo.bias_correction = correction
    smo._bias_handed_over = handed
    smo._hand_over_bias(learned)
    assert smo.bias_correction == pytest.approx(after, abs=1e-15)
    assert smo._bias_handed_over == pytest.approx(handed_after, abs=1e-15)


def _bank_learns_then_a_corner_then_a_straight(stand_in: bool) -> SlidingModeObserver:
    smo = _smo()
    smo._bias_stand_in = stand_in
    drive = _Driver(smo)
    drive.hold(3.0, 0.0)  # the bank estimator learns (0)
    assert not smo.bank.first_learning
    drive.hold(0.5, 0.0, to_lateral_acceleration=6.0, offset=0.5)  # an offset from here on
    drive.hold(4.0, 6.0, offset=0.5)
    assert smo.bias_correction > 0.4  # learned by the residual only
    drive.hold(0.5, 6.0, to_lateral_acceleration=0.0, offset=0.5)
    drive.hold(3.0, 0.0, offset=0.5)
    assert smo.bank.bias > 0.4  # and now by the bank estimator
    return smo


def test_the_first_learning_s_hand_over_ends_with_it() -> None:
    """After its first learning the stand-in's hand-over (with its give-back) is over: the
    run is bit for bit the one that never had a stand-in."""
    with_rule = _bank_learns_then_a_corner_then_a_straight(True)
    without = _bank_learns_then_a_corner_then_a_straight(False)
    assert with_rule.bias_correction == without.bias_correction
    assert with_rule.bank.bias == without.bank.bias
    assert with_rule.lateral_velocity == without.lateral_velocity


def test_a_bias_the_bank_estimator_follows_leaves_the_correction() -> None:
    """A 0.5 m/s^2 offset met in a corner is learned by the residual correction (0.46); on
    the straight after it the bank estimator, having learned 0 before, follows the change:
    the correction gives up what it holds beyond the change threshold. Measured: the sum
    0.45, 0.49, 0.51, 0.52 from 1.5 s into the straight (0.76, 0.76, 0.71, 0.67 when the
    correction kept it: counted twice), the correction 0.05-0.06 (0.36-0.21)."""
    smo = _bank_learns_then_a_corner_then_a_straight(False)
    assert smo.bias_correction < 0.1
    assert abs(smo.bank.bias + smo.bias_correction - 0.5) < 0.06
    drive = _Driver(smo)
    for _ in range(3):  # and it stays taken over
        drive.hold(0.5, 0.0, offset=0.5)
        assert abs(smo.bank.bias + smo.bias_correction - 0.5) < 0.06


@pytest.mark.parametrize(("correction", "learned", "after"), [
    (0.2, 0.05, 0.15), (0.2, 0.3, 0.05), (0.2, -0.1, 0.2), (0.04, 0.1, 0.04),
    (-0.2, -0.05, -0.15), (-0.2, -0.3, -0.05), (-0.2, 0.1, -0.2), (-0.04, -0.1, -0.04),
    (0.0, 0.1, 0.0),
])
def test_the_take_over_keeps_the_threshold_and_the_sign(
    correction: float, learned: float, after: float,
) -> None:
    """What the correction holds beyond change_threshold (0.05 m/s^2) of the learned
    change's sign goes, at most |learned|; nothing of the other sign, nothing given back."""
    assert CONFIG.bank_estimator.change_threshold == 0.05
    smo = _smo()
    smo.bias_correction = correction
    smo._take_over_bias(learned)
    assert smo.bias_correction == pytest.approx(after, abs=1e-15)
    assert smo._bias_handed_over == 0.0


def test_a_restored_residual_bias_is_not_taken_over_during_the_first_learning() -> None:
    """Restored learned values (bank 0, correction 0.3) and a 0.5 m/s^2 offset on the straight
    after the restart: the bank estimator's fast start follows from its first sample, but the
    restored pair is left alone until its first learning is over (the take-over took 0.25 of
    the 0.30 on the first learned sample without the gate)."""
    smo = _smo()
    smo.bias_correction = 0.3
    learned = smo.learned()
    restarted = _smo()
    restarted.restore_learned(learned)
    drive = _Driver(restarted)
    followed_early = False
    while restarted.bank.first_learning:
        drive.hold(0.01, 0.0, offset=0.5)
        followed_early = followed_early or restarted.bank.following
    assert followed_early
    assert restarted.bias_correction > 0.28, restarted.bias_correction


@pytest.mark.pure_python
def test_a_change_followed_in_a_corner_is_not_taken_over(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """In a steady corner the bank estimator also learns what the roll pick-up adds to a_y,
    which the correction and the gain learner hold otherwise: a change it follows at
    |u r| = 3 m/s^2 takes nothing (taken there, the slow J-turn with 4 deg/g of roll went
    0.68 -> 0.88 deg mean over seeds 1-4). The run is bit for bit the one without the
    take-over, though the bank estimator followed."""

    def run() -> tuple[float, float, bool]:
        smo = _smo()
        drive = _Driver(smo)
        drive.hold(3.0, 3.0)  # learns 0 in the corner
        assert not smo.bank.first_learning
        smo.bias_correction = 0.3
        followed = False
        for _ in range(200):
            drive.hold(0.01, 3.0, offset=0.3)
            followed = followed or smo.bank.following
        return smo.bias_correction, smo.bank.bias, followed

    with_take_over = run()
    assert with_take_over[2] and with_take_over[1] > 0.1  # it followed the offset
    monkeypatch.setattr(SlidingModeObserver, "_take_over_bias", lambda self, learned: None)
    assert run() == with_take_over


@pytest.mark.pure_python
def test_a_bias_the_bank_estimator_does_not_follow_stays_in_the_correction(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The bank estimator's steps within its own noise (no change followed) take nothing:
    a correction of 0.3 m/s^2 after the first learning, straight driving with a_y noise of
    0.1 m/s^2 and no bias. The run is bit for bit the one without the take-over (the
    correction's own learning takes it to 0.22 in 2 s)."""

    def run() -> tuple[float, bool]:
        smo = _smo()
        _Driver(smo).hold(3.0, 0.0)
        assert not smo.bank.first_learning
        smo.bias_correction = 0.3
        followed = False
        for noise in 0.1 * np.random.default_rng(3).standard_normal(200):
            smo.step(SensorSample(0.0, 0.0, float(noise), 0.0, 20.0), 0.01)
            followed = followed or smo.bank.following
        return smo.bias_correction, followed

    with_take_over, followed = run()
    assert not followed
    monkeypatch.setattr(SlidingModeObserver, "_take_over_bias", lambda self, learned: None)
    assert run() == (with_take_over, False)


def test_the_bank_estimator_s_noise_does_not_drain_the_correction() -> None:
    """A correction of 0.3 m/s^2 (learned before the bank estimator), straight driving with
    no bias and a_y noise of 0.3 m/s^2: the bank estimator's first learning moves up and down
    and learns ~0 net. Measured: 0.27 after 1 s (0.04 when every upward step was taken)."""
    smo = _smo()
    smo.bias_correction = 0.3
    rng = np.random.default_rng(7)
    for noise in 0.3 * rng.standard_normal(100):
        smo.step(SensorSample(0.0, 0.0, float(noise), 0.0, 20.0), 0.01)
    assert not smo.bank.first_learning
    assert smo.bias_correction > 0.2, (smo.bias_correction, smo.bank.bias)


def test_a_restored_residual_bias_is_not_handed_over() -> None:
    """Restored learned values are a consistent pair: the correction is not a stand-in."""
    smo = _smo()
    smo.bias_correction = 0.3
    learned = smo.learned()
    restarted = _smo()
    restarted.restore_learned(learned)
    assert restarted.bias_correction == 0.3 and not restarted._bias_stand_in
    fresh = _smo()
    fresh.restore_learned(_smo().learned())
    assert fresh._bias_stand_in  # nothing restored to keep


def test_the_dry_road_memory_fills_in_a_dry_corner_fades_and_restarts_empty() -> None:
    smo = _smo()
    drive = _Driver(smo)
    drive.hold(2.0, 0.0)
    assert smo._dry_road == 0.0  # straight: nothing shown
    drive.hold(1.0, 0.0, to_lateral_acceleration=7.0)
    drive.hold(1.0, 7.0)  # 0.71 g: a dry road's force on both axles
    assert smo._dry_road == 1.0
    drive.hold(0.5, 7.0, to_lateral_acceleration=0.0)
    drive.hold(1.0, 0.0)
    shown = smo._dry_road
    drive.hold(3.0, 0.0)  # forgotten with DRY_ROAD_MEMORY's 3 s time constant
    assert smo._dry_road == pytest.approx(shown * (1.0 - 0.01 / 3.01) ** 300, rel=1e-9)
    assert 0.2 < smo._dry_road < 0.5
    drive.hold(2.0, 0.0, to_speed=2.0)  # below the operating speed, and back
    drive.hold(0.5, 0.0, speed=2.0)
    drive.hold(2.0, 0.0, speed=2.0, to_speed=20.0)
    assert smo._dry_road == 0.0  # the road after a stop may be another


@pytest.mark.parametrize("dry_time", [0.0, 5.0])
def test_a_dry_residual_bias_time_of_0_or_the_slow_one_changes_nothing(dry_time: float) -> None:
    """``dry_residual_bias_time`` 0 (or equal to ``residual_bias_time``) is the slow learner
    everywhere, bit for bit."""
    estimates = []
    for smo in (_smo(dry_residual_bias_time=dry_time, residual_bias_time=5.0),
                _smo(dry_residual_bias_time=0.0, residual_bias_time=5.0)):
        drive = _Driver(smo)
        drive.hold(1.0, 0.0, to_lateral_acceleration=7.0)
        drive.hold(1.0, 7.0, to_lateral_acceleration=0.0)
        estimates.append((smo._dry_road, smo.bias_correction, smo.lateral_velocity))
    assert estimates[0] == estimates[1]
    assert estimates[0][0] == 0.0


def test_the_residual_bias_learns_faster_after_a_dry_corner_at_a_low_use_of_the_grip() -> None:
    """An accelerometer offset met on the straight 2.5 s after a 0.71 g corner (the dry road's
    memory at 0.47, the use of the grip ~0): the dry road's learner takes up ~4x as much
    of it in 0.6 s as the slow one (the bank estimator, which learns it too, alike in both)."""
    learned, bank = {}, set()
    for dry_time in (1.0, 0.0):
        smo = _smo(dry_residual_bias_time=dry_time)
        drive = _Driver(smo)
        drive.hold(1.0, 0.0, to_lateral_acceleration=7.0)
        drive.hold(1.0, 7.0)
        drive.hold(0.5, 7.0, to_lateral_acceleration=0.0)
        drive.hold(2.0, 0.0)
        start = smo.bias_correction
        drive.hold(0.6, 0.0, offset=0.3)
        bank.add(smo.bank.bias)
        learned[dry_time] = smo.bias_correction - start
    assert len(bank) == 1
    assert learned[1.0] > 1.8 * learned[0.0] > 0.0, learned



def test_a_sample_is_finite_exactly_when_every_value_is() -> None:
    assert SensorSample(1e308, 0.0, 1e308, 0.0, 20.0).is_finite()  # the sum overflows
    assert SensorSample(-1e308, -1e308, 0.0, 0.0, 20.0).is_finite()
    for bad in (math.nan, math.inf, -math.inf):
        for i in range(5):
            values = [0.1, 0.2, 0.3, 0.4, 20.0]
            values[i] = bad
            assert not SensorSample(*values).is_finite()
    assert not SensorSample(math.inf, 0.0, -math.inf, 0.0, 20.0).is_finite()


def _stepped(name: str, until: float = math.inf) -> tuple[SlidingModeObserver, float]:
    """The SMO stepped through a library drive up to ``until`` [s], and the lowest adapted
    axle friction on the way."""
    from smo_can.sim.maneuvers import make_drive, vehicle_config_for

    observer = SlidingModeObserver(vehicle_config_for(name))
    lowest, previous = math.inf, None
    for time, sample in make_drive(name).samples():
        if time > until:
            break
        observer.step(sample, 0.01 if previous is None else time - previous)
        previous = time
        lowest = min(lowest, observer.front_friction, observer.rear_friction)
    return observer, lowest


def test_a_bank_met_on_a_straight_does_not_walk_the_friction_down() -> None:
    """The friction starts at 0.6; in linear handling below a dry road's force it adapts on the
    yaw motion's excitation only, and a bank ramping in on a straight moves v_dot_m without
    any yaw (measured lowest 0.55; 0.05, the floor, with v_dot_m's excitation, and the
    rear slip error 0.66 / 1.89 deg against 0.08 / 0.19)."""
    assert _stepped("bank_straight")[1] > 0.45


def test_the_friction_falls_on_snow_in_the_turn_in() -> None:
    """The slow J-turn on snow (mu 0.35): 1.5 s into the turn-in (4.5 s, 0.2 g) both axles'
    friction is below 0.45 (measured 0.26 / 0.35; started at 1.0 it was 0.83 / 0.92 there, the
    brush curve still linear at 0.2 g on mu 1, and the rear reached 0.4 only at 5.5 s)."""
    observer = _stepped("slow_j_turn_snow", until=4.5)[0]
    assert observer.front_friction < 0.45 and observer.rear_friction < 0.45


def test_the_utilization_s_reference_is_capped_at_dry_road_friction() -> None:
    """friction_utilization while no friction is identified: the force coefficient over the
    adapted friction held within [initial_friction, dry_road_friction] (a cap of 0.3, below
    the start, raises it; at 1.0 the reference is the adapted 0.55-0.6, or the start)."""
    from smo_can.sim.maneuvers import make_drive, vehicle_config_for

    config = vehicle_config_for("bank_straight")
    d = make_drive("bank_straight")
    utilization = {}
    for prior in (1.0, 0.3):
        tuned = dataclasses.replace(config, observer=dataclasses.replace(
            config.observer, dry_road_friction=prior))
        trace = run_estimator(make_estimator("smo", tuned), d)
        utilization[prior] = np.nanmax(trace.columns["friction_utilization"])
    assert utilization[1.0] < 0.3  # measured 0.24 (the adapted friction >= 0.55)
    assert utilization[0.3] > 1.5 * utilization[1.0]
