"""A - L C is stable for every stiffness in the box and every speed, continuous and discrete."""

import itertools

import numpy as np
import pytest

from smo_can.estimation.bicycle import observer_state_step
from smo_can.io.vehicle_toml import load_default_vehicle_config

CONFIG = load_default_vehicle_config()
VEHICLE = CONFIG.vehicle
BOUNDS = CONFIG.stiffness_bounds
GAIN = CONFIG.observer.yaw_rate_gain
FRACTIONS = np.linspace(BOUNDS.min_fraction, BOUNDS.max_fraction, 7)
SPEEDS = [CONFIG.observer.minimum_speed, 6.0, 10.0, 20.0, 35.0, 50.0, 70.0]


def continuous_matrix(cf: float, cr: float, u: float) -> np.ndarray:
    m, inertia = VEHICLE.mass, VEHICLE.yaw_inertia
    a, b = VEHICLE.cg_to_front_axle, VEHICLE.cg_to_rear_axle
    plant = np.array(
        [
            [-(cf + cr) / (m * u), -u + (b * cr - a * cf) / (m * u)],
            [(b * cr - a * cf) / (inertia * u), -(a * a * cf + b * b * cr) / (inertia * u)],
        ]
    )
    gain = np.array([[-u], [GAIN]])
    return plant - gain @ np.array([[0.0, 1.0]])


@pytest.mark.parametrize(("front", "rear"), list(itertools.product(FRACTIONS, FRACTIONS)))
def test_continuous_observer_is_stable_over_the_box(front: float, rear: float) -> None:
    cf = front * VEHICLE.front_cornering_stiffness
    cr = rear * VEHICLE.rear_cornering_stiffness
    for u in SPEEDS:
        eigenvalues = np.linalg.eigvals(continuous_matrix(cf, cr, u))
        assert np.all(eigenvalues.real < 0.0), (front, rear, u, eigenvalues)


def discrete_jacobian(cf: float, cr: float, u: float, dt: float) -> np.ndarray:
    """Jacobian of the implemented update with respect to (v, r), by finite differences."""
    def step(v: float, r: float) -> np.ndarray:
        return np.array(observer_state_step(
            VEHICLE, lateral_velocity=v, yaw_rate=r, front_cornering_stiffness=cf,
            rear_cornering_stiffness=cr, road_wheel_angle=0.01, speed=u, measured_yaw_rate=0.1,
            yaw_rate_gain=GAIN, dt=dt))

    base = step(0.3, 0.1)
    h = 1e-6
    return np.column_stack([(step(0.3 + h, 0.1) - base) / h, (step(0.3, 0.1 + h) - base) / h])


@pytest.mark.parametrize("dt", [0.002, 0.01, 0.02, 0.05])
def test_discrete_update_is_stable_over_the_box(dt: float) -> None:
    worst = 0.0
    for front, rear, u in itertools.product(FRACTIONS, FRACTIONS, SPEEDS):
        cf = front * VEHICLE.front_cornering_stiffness
        cr = rear * VEHICLE.rear_cornering_stiffness
        jacobian = discrete_jacobian(cf, cr, u, dt)
        # the implemented step is exactly (I - dt (A - L C))^-1
        expected = np.linalg.inv(np.eye(2) - dt * continuous_matrix(cf, cr, u))
        np.testing.assert_allclose(jacobian, expected, rtol=1e-4, atol=1e-6)
        worst = max(worst, float(np.max(np.abs(np.linalg.eigvals(jacobian)))))
    assert worst < 1.0


def test_forward_euler_would_not_be_stable_everywhere() -> None:
    """Why the update is backward Euler: explicit Euler fails somewhere at low speed / large dt."""
    unstable = False
    for front, rear in itertools.product(FRACTIONS, FRACTIONS):
        a_lc = continuous_matrix(front * VEHICLE.front_cornering_stiffness,
                                 rear * VEHICLE.rear_cornering_stiffness, SPEEDS[0])
        radius = np.max(np.abs(np.linalg.eigvals(np.eye(2) + 0.05 * a_lc)))
        unstable = unstable or radius >= 1.0
    assert unstable
