"""Bank / bias estimator: learns in quasi-steady driving, holds elsewhere, ISO sign."""

import math

from smo_can.bank import BankBiasEstimator
from smo_can.vehicle import GRAVITY, load_default_vehicle_config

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
