"""The two-track simulator: physics that the observer does not share, and its sensors."""

import math

import numpy as np

from conftest import drive
from smo_can.sim.maneuvers import MANEUVERS, make_drive
from smo_can.sim.tire import TireParameters
from smo_can.sim.vehicle_model import SimVehicleParameters, VehicleModel, VehicleState
from smo_can.vehicle import GRAVITY


def test_seeded_drives_are_reproducible_and_seeds_differ() -> None:
    a = make_drive("sensor_offset", seed=3)
    b = make_drive("sensor_offset", seed=3)
    c = make_drive("sensor_offset", seed=4)
    np.testing.assert_array_equal(a.yaw_rate, b.yaw_rate)
    assert not np.array_equal(a.yaw_rate, c.yaw_rate)


def test_ground_truth_columns_are_consistent() -> None:
    d = drive("slow_j_turn_snow")
    u = d.extra["true_longitudinal_velocity"]
    r = d.extra["true_yaw_rate"]
    v = d.reference["lateral_velocity"]
    moving = u > 1.0
    b = SimVehicleParameters().cg_to_rear_axle
    np.testing.assert_allclose(d.reference["rear_slip_angle"][moving],
                               np.arctan2(v - b * r, u)[moving])
    np.testing.assert_allclose(d.reference["body_slip_angle"][moving], np.arctan2(v, u)[moving])


def test_the_slow_j_turn_drifts_slowly_to_about_15_deg() -> None:
    d = drive("slow_j_turn_snow")
    rear = np.degrees(d.reference["rear_slip_angle"])
    t = d.time
    at = lambda s: float(rear[np.searchsorted(t, s)])  # noqa: E731
    assert -20.0 < at(12.0) < -12.0
    # build-up rate between 2 and 6 deg/s, as in the paper's Fig. 5.1
    rate = (at(11.0) - at(9.5)) / 1.5
    assert -6.0 < rate < -2.0
    assert float(np.max(d.extra["mu"])) == 0.35


def test_sensors_have_their_rates_quantization_and_offsets() -> None:
    d = drive("bank_straight")
    steps = np.round(d.steering_wheel_angle / math.radians(0.1), 6)
    np.testing.assert_array_equal(steps, np.round(steps))
    # speed is held at 50 Hz over 100 Hz rows: every value appears in pairs
    changes = np.count_nonzero(np.diff(d.vehicle_speed))
    assert changes < 0.55 * len(d)
    # the yaw rate offset shows while driving straight
    straight = d.time < 2.5
    assert abs(float(np.mean(d.yaw_rate[straight])) - math.radians(0.15)) < math.radians(0.05)
    jitter = np.diff(d.time) - 0.01
    assert 0.0 < float(np.max(np.abs(jitter))) <= 0.001


def test_the_accelerometer_measures_the_bank_through_the_tire_forces() -> None:
    d = drive("bank_straight")
    on_bank = (d.time > 7.5) & (d.time < 10.5)
    measured = float(np.mean(d.extra["true_lateral_acceleration"][on_bank]))
    assert abs(measured - GRAVITY * math.sin(math.radians(7.0))) < 0.05


def test_braking_in_a_turn_loses_lateral_grip() -> None:
    tire = TireParameters()
    free, _ = tire.lateral_force(math.radians(4.0), 4000.0, 1.0, 0.0)
    braking, fx = tire.lateral_force(math.radians(4.0), 4000.0, 1.0, -3000.0)
    assert fx == -3000.0
    assert braking < 0.75 * free
    _, limited = tire.lateral_force(0.0, 4000.0, 1.0, -9000.0)
    assert abs(limited) < 4000.0 * 1.05


def test_load_transfer_shifts_load_to_the_outer_wheels() -> None:
    model = VehicleModel(SimVehicleParameters())
    state = VehicleState(u=20.0).as_list()
    state[11] = 5.0  # filtered lateral acceleration to the left
    loads = model._loads(0.0, 5.0, 0.0)
    assert loads[1] > loads[0] and loads[3] > loads[2]
    assert math.isclose(sum(loads), SimVehicleParameters().mass * GRAVITY, rel_tol=1e-9)


def test_the_library_has_every_group() -> None:
    groups = {m.group for m in MANEUVERS.values()}
    assert groups == {"section4", "section5", "beyond", "other_vehicle"}
