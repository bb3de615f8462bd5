"""Bank / bias estimator: learns in quasi-steady driving, holds elsewhere, ISO sign."""

import math

from smo_can.estimation.bank import BankBiasEstimator
from smo_can.estimation.vehicle import GRAVITY
from smo_can.io.vehicle_toml import load_default_vehicle_config

CONFIG = load_default_vehicle_config()


def make() -> BankBiasEstimator:
    return BankBiasEstimator(CONFIG.vehicle, CONFIG.bank_estimator, CONFIG.observer.minimum_speed)


def test_learns_a_bank_on_a_straight_road() -> None:
    bank = make()
    phi = math.radians(5.0)  # left side higher: the accelerometer reads +g sin(phi)
    for _ in range(400):
        bias = bank.update(0.0, 0.0, GRAVITY * math.sin(phi), 20.0, 0.01)
    assert abs(bias - GRAVITY * math.sin(phi)) < 0.02
    assert abs(bank.bank_angle - phi) < math.radians(0.2)


def test_learns_in_a_steady_turn_and_holds_in_a_drift() -> None:
    bank = make()
    vehicle = CONFIG.vehicle
    speed, swa = 15.0, 0.5
    r = vehicle.steady_state_yaw_rate(swa / vehicle.steering_ratio, speed)
    offset = 0.1
    for _ in range(500):
        bank.update(swa, r, speed * r + offset, speed, 0.01)
    assert abs(bank.bias - offset) < 0.02
    # drift: the yaw rate is 30% above the steering's reference while v builds (v_dot < 0)
    for _ in range(400):
        bank.update(swa, 1.3 * r, 1.3 * speed * r + offset - 0.5, speed, 0.01)
    assert abs(bank.bias - offset) < 0.02


def test_holds_during_transients_and_below_the_minimum_speed() -> None:
    bank = make()
    for i in range(300):
        swa = 1.0 * math.sin(i / 15.0)
        bank.update(swa, 0.3 * math.sin(i / 15.0 - 0.3), 2.0, 20.0, 0.01)
    assert abs(bank.bias) < 0.05
    for _ in range(300):
        bank.update(0.0, 0.0, 1.0, 2.0, 0.01)
    assert abs(bank.bias) < 0.05


def test_ignores_the_samples_just_before_a_maneuver() -> None:
    """The delay line drops samples that the lagging derivative filters still judged steady."""
    bank = make()
    for _ in range(200):
        bank.update(0.0, 0.0, 0.0, 20.0, 0.01)
    # a steering step: a_y - u r jumps at once, the filtered rates notice late
    for _ in range(300):
        bank.update(1.0, 0.0, 3.0, 20.0, 0.01)
    assert abs(bank.bias) < 0.01


def test_noise_does_not_move_the_bias_at_50_hz() -> None:
    """The output averages long unless the fast mean leaves its own noise band."""
    import numpy as np

    worst = 0.0
    for seed in range(5):
        rng = np.random.default_rng(seed)
        bank = make()
        values = []
        for _ in range(400):  # 8 s at 50 Hz, a_y noise 0.25 and yaw noise 0.2 deg/s RMS
            bias = bank.update(0.0, float(rng.normal(0.0, math.radians(0.2))),
                               0.1 + float(rng.normal(0.0, 0.25)), 20.0, 0.02)
            values.append(bias)
        worst = max(worst, float(np.max(np.abs(np.array(values[150:]) - 0.1))))
    assert worst < 0.07  # measured 0.052; without the noise band 0.103


def test_following_flags_a_change_of_the_bank_only() -> None:
    """``following``: a learned sample with the fast mean beyond change_threshold from the
    output (a bank met after the bias was learned), False once the output has caught up and
    whenever the driving is not quasi-steady (the observer's take-over relies on it)."""
    bank = make()
    for _ in range(300):  # learns 0
        bank.update(0.0, 0.0, 0.0, 20.0, 0.01)
        assert not bank.following
    flags = []
    for _ in range(300):  # a 5 deg bank
        bank.update(0.0, 0.0, GRAVITY * math.sin(math.radians(5.0)), 20.0, 0.01)
        flags.append(bank.following)
    assert any(flags[:50]) and not any(flags[-100:])
    for _ in range(100):  # back to level: following again
        bank.update(0.0, 0.0, 0.0, 20.0, 0.01)
        if bank.following:
            break
    assert bank.following
    for _ in range(100):  # steered hard right after: not quasi-steady
        bank.update(2.0, 0.0, 0.0, 20.0, 0.01)
        assert not bank.following
