"""Input plausibility and the brush axle curve: pure functions, exact expectations."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from smo_can.estimation.bicycle import brush_gradients, brush_secant
from smo_can.estimation.plausibility import InputPlausibility, PlausibilityLimits
from smo_can.estimation.records import SensorSample
from smo_can.estimation.registry import make_estimator
from smo_can.io.vehicle_toml import load_default_vehicle_config

STEADY = SensorSample(0.3, 0.2, 4.0, 0.1, 20.0)
CONFIG = load_default_vehicle_config()


def test_a_speed_spike_is_replaced_counted_and_flagged() -> None:
    check = InputPlausibility()
    assert check.check(STEADY, 0.01) is STEADY and not check.implausible
    spiked = check.check(SensorSample(0.3, 0.2, 4.0, 0.1, 110.0), 0.01)
    assert check.implausible
    assert spiked.vehicle_speed == 20.0 and spiked.yaw_rate == 0.2
    assert check.counts["vehicle_speed"] == 1
    for _ in range(PlausibilityLimits().confirm_samples):  # plausible again, being confirmed
        assert check.check(STEADY, 0.01).vehicle_speed == 20.0 and check.implausible
    back = check.check(STEADY, 0.01)
    assert not check.implausible and back is STEADY


def test_plausible_changes_pass() -> None:
    check = InputPlausibility()
    check.check(STEADY, 0.01)
    braking = SensorSample(0.35, 0.22, 4.5, -9.0, 19.9)  # 10 m/s^2, 5 deg/0.01 s of steering
    assert check.check(braking, 0.01) is braking and not check.implausible


def test_out_of_range_values_are_refused_even_first() -> None:
    check = InputPlausibility()
    out = check.check(SensorSample(0.0, 5.0, 0.0, 0.0, 20.0), 0.01)
    assert check.implausible and out.yaw_rate == PlausibilityLimits().yaw_rate.maximum


def test_a_lasting_new_value_is_accepted_after_the_reanchor_time() -> None:
    check = InputPlausibility()
    check.check(STEADY, 0.01)
    jumped = SensorSample(0.3, 0.2, 4.0, 0.1, 30.0)
    flags = []
    for _ in range(40):
        check.check(jumped, 0.01)
        flags.append(check.implausible)
    assert flags[0] and not flags[-1]
    assert sum(flags) == pytest.approx(30, abs=1)  # 0.3 s of 10 ms samples


@given(st.floats(-0.3, 0.3), st.floats(1e3, 2e5), st.floats(100.0, 2e4))
def test_brush_secant_is_between_the_friction_limit_and_the_linear_stiffness(
    slip: float, stiffness: float, capacity: float,
) -> None:
    secant = brush_secant(stiffness, capacity, slip)
    d_friction, d_stiffness = brush_gradients(stiffness, capacity, slip)
    assert 0.0 < secant <= stiffness * (1 + 1e-12)
    assert abs(secant * slip) <= capacity * (1 + 1e-9)  # never beyond the friction force
    assert d_friction * slip >= -1e-12 and d_stiffness * slip >= -1e-12  # signs of alpha


def test_brush_curve_values() -> None:
    c, capacity = 100000.0, 3000.0
    assert brush_secant(c, capacity, 0.0) == c
    sliding = 3.0 * capacity / c  # full sliding slip
    assert brush_secant(c, capacity, 2.0 * sliding) * 2.0 * sliding == pytest.approx(capacity)
    assert brush_gradients(c, capacity, 2.0 * sliding) == (1.0, 0.0)
    assert brush_gradients(c, capacity, -2.0 * sliding) == (-1.0, 0.0)
    # dF/dmu by finite differences (per unit of Fz: capacity = mu Fz, Fz = 3000)
    slip, h = 0.5 * sliding, 1e-6
    force = lambda mu: brush_secant(c, mu * 3000.0, slip) * slip  # noqa: E731
    assert 3000.0 * brush_gradients(c, capacity, slip)[0] == pytest.approx(
        (force(1 + h) - force(1 - h)) / (2 * h), rel=1e-5)
    stiff = lambda k: brush_secant(k, capacity, slip) * slip  # noqa: E731
    assert brush_gradients(c, capacity, slip)[1] == pytest.approx(
        (stiff(c + 1.0) - stiff(c - 1.0)) / 2.0, rel=1e-5)
    assert math.isfinite(brush_secant(c, capacity, -slip))


def test_random_values_never_become_the_new_level() -> None:
    """Random frames that pass E2E: each value is rejected, none is ever taken as a step."""
    check = InputPlausibility()
    check.check(STEADY, 0.01)
    rng = np.random.default_rng(3)
    for _ in range(400):  # 4 s of random yaw rates inside the DBC range
        out = check.check(SensorSample(0.3, float(rng.uniform(-3.0, 3.0)), 4.0, 0.1, 20.0), 0.01)
        assert check.implausible and out.yaw_rate == STEADY.yaw_rate
    assert check.counts["yaw_rate"] > 350  # the rest landed in the band, unconfirmed


def test_a_yaw_rate_that_contradicts_a_y_and_speed_holds_the_estimate() -> None:
    check = InputPlausibility()
    assert check.consistent(SensorSample(0.0, 0.2, 4.0, 0.0, 20.0))
    assert not check.consistent(SensorSample(0.0, 1.0, 4.0, 0.0, 20.0))  # a_y - u r = -16
    assert check.inconsistent == 1 and check.implausible
    estimator = make_estimator("smo", CONFIG)
    first = estimator.step(SensorSample(0.0, 1.0, 4.0, 0.0, 20.0), 0.01)  # nothing to hold yet
    assert not first.valid and first.lateral_velocity == 0.0
    assert estimator.plausibility.inconsistent == 1  # type: ignore[attr-defined]
