"""The two-track simulator: physics that the observer does not share, and its sensors."""

import dataclasses
import math

import numpy as np
import pytest

from conftest import drive
from smo_can.estimation.vehicle import GRAVITY
from smo_can.sim import maneuvers
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for
from smo_can.sim.sensors import VIBRATING, SensorParameters
from smo_can.sim.simulate import simulate
from smo_can.sim.tire import TireParameters
from smo_can.sim.vehicle_model import SimVehicleParameters, VehicleModel, VehicleState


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
    assert groups == {"section4", "section5", "beyond", "other_vehicle", "dry_track"}


G = GRAVITY


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, end) row ranges where mask holds."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def _high_passed_rms(x: np.ndarray) -> float:
    """RMS above ~2 Hz: minus a centred 0.25 s moving average (100 Hz rows)."""
    window = np.ones(25) / 25.0
    return float(np.std((x - np.convolve(x, window, "same"))[100:-100]))


def _secant_ratios(name: str) -> tuple[np.ndarray, np.ndarray]:
    d = drive(name)
    nominal = MANEUVERS[name].vehicle.nominal_bicycle()
    return (d.extra["front_secant_cornering_stiffness"] / nominal.front_cornering_stiffness,
            d.extra["rear_secant_cornering_stiffness"] / nominal.rear_cornering_stiffness)


# drive: (corner a_y threshold [g], corners at least, hold [s], speed range [m/s], secant range,
# mean corner a_y range [g])
TRACK_DRIVES = {
    "track_laps_dry": (0.8, 9, (5.0, 15.0), (20.0, 25.0, 57.0, 61.0), (0.67, 0.76), (0.8, 1.0)),
    "suv_track_laps_dry": (0.78, 5, (4.5, 15.0), (20.0, 26.0, 47.0, 51.0), (0.63, 0.70),
                           (0.8, 1.0)),
    "race_laps_dry": (1.1, 9, (3.5, 9.0), (25.0, 28.0, 59.0, 62.0), (0.47, 0.66), (1.15, 1.35)),
}


@pytest.mark.parametrize("name", list(TRACK_DRIVES))
def test_the_lapping_drives_hold_long_corners_near_the_limit_both_ways(name: str) -> None:
    threshold, count, (shortest, longest), speeds, (low, high), (weakest, strongest) = (
        TRACK_DRIVES[name])
    d = drive(name)
    assert d.time[-1] >= 105.0
    assert np.all(d.extra["mu"] == 1.0)
    ay = d.extra["true_lateral_acceleration"]
    u = d.extra["true_longitudinal_velocity"]
    assert speeds[0] < float(u.min()) < speeds[1] and speeds[2] < float(u.max()) < speeds[3]
    corners = [(a, b) for a, b in _runs(np.abs(ay) > threshold * G) if d.time[b - 1] - d.time[a] > 1.0]
    assert len(corners) >= count
    front, rear = _secant_ratios(name)
    sides = set()
    for a, b in corners:
        held = float(d.time[b - 1] - d.time[a])
        if b < len(d):  # a corner cut off by the drive's end is shorter
            assert shortest <= held <= longest, (name, float(d.time[a]), held)
        mean = float(np.mean(np.abs(ay[a:b])))
        assert weakest * G <= mean <= strongest * G, (name, float(d.time[a]), mean / G)
        # the true secant stiffness of both axles near 0.7 of the TOML's nominal (0.6 at 1.25 g)
        for ratio in (front, rear):
            assert low <= float(np.nanmedian(ratio[a:b])) <= high, (name, float(d.time[a]))
        sides.add(bool(ay[a] > 0.0))
    assert sides == {True, False}  # left and right corners
    # braking into the corners, accelerating out of them
    assert float(d.longitudinal_acceleration.min()) < -5.0
    assert float(d.longitudinal_acceleration.max()) > 1.5


@pytest.mark.parametrize("name", list(TRACK_DRIVES))
def test_the_lapping_drives_have_vibrating_sensors_and_a_wrong_inertia_in_the_toml(
    name: str,
) -> None:
    d = drive(name)
    # the measured track drive: 0.95 m/s^2 on a_y and 0.013 rad/s on the yaw rate
    assert 0.85 < _high_passed_rms(d.lateral_acceleration) < 1.1
    assert 0.011 < _high_passed_rms(d.yaw_rate) < 0.016
    noise = d.lateral_acceleration - d.extra["true_lateral_acceleration"]
    assert abs(float(np.mean(noise)) - 0.08) < 0.05  # zero-mean vibration on the offset
    toml = vehicle_config_for(name).vehicle
    nominal = MANEUVERS[name].vehicle.nominal_bicycle()
    assert toml.yaw_inertia == pytest.approx(1.15 * MANEUVERS[name].vehicle.yaw_inertia)
    assert dataclasses.replace(toml, yaw_inertia=nominal.yaw_inertia) == nominal


def test_the_quiet_drives_keep_their_toml_and_sensors() -> None:
    for name, maneuver in MANEUVERS.items():
        if maneuver.group != "dry_track":
            assert maneuver.toml_errors == {}
            assert vehicle_config_for(name).vehicle == maneuver.vehicle.nominal_bicycle()
    quiet = SensorParameters()
    assert quiet.lateral_acceleration_vibration == 0.0 and quiet.yaw_rate_vibration == 0.0
    d = drive("bank_straight")
    assert _high_passed_rms(d.lateral_acceleration) < 0.2


def test_vibration_is_drawn_after_the_other_noise() -> None:
    quiet = dataclasses.replace(maneuvers.bank_straight(1), duration=4.0)
    loud = simulate(dataclasses.replace(quiet, sensors=VIBRATING))
    calm = simulate(quiet)
    np.testing.assert_array_equal(loud.vehicle_speed, calm.vehicle_speed)
    np.testing.assert_array_equal(loud.time, calm.time)
    shake = loud.lateral_acceleration - calm.lateral_acceleration
    assert 0.8 < float(np.std(shake)) < 1.1 and abs(float(np.mean(shake))) < 0.1


def test_a_toml_error_must_name_a_vehicle_field() -> None:
    m = MANEUVERS["track_laps_dry"]
    with pytest.raises(ValueError, match="yaw_inertai"):
        dataclasses.replace(m, toml_errors={"yaw_inertai": 1.15})


def test_the_ramp_slalom_changes_the_bank_while_steering() -> None:
    d = drive("slalom_bank_ramp_dry")
    assert np.all(d.extra["mu"] == 1.0)
    u = d.extra["true_longitudinal_velocity"]
    assert np.all(np.abs(u[d.time > 1.0] - 20.0) < 1.0)
    bank = np.degrees(d.reference["bank_angle"])
    assert 5.9 < float(bank.max()) < 6.01 and bank[0] == 0.0 and bank[-1] == 0.0
    ay = d.extra["true_lateral_acceleration"]
    assert 6.0 < float(np.max(np.abs(ay))) < 0.9 * G
    assert float(np.max(np.abs(d.reference["rear_slip_angle"]))) > math.radians(2.5)
    # every second on a bank of more than 0.5 deg is a slalom second: never quasi-steady
    on_bank = np.flatnonzero(bank > 0.5)
    assert d.time[on_bank[-1]] - d.time[on_bank[0]] > 8.0
    for start in np.arange(d.time[on_bank[0]], d.time[on_bank[-1]] - 1.0, 0.5):
        second = (d.time >= start) & (d.time < start + 1.0)
        assert np.ptp(np.degrees(d.steering_wheel_angle[second])) > 30.0, start
        assert float(np.ptp(ay[second])) > 6.0, start
    # and the bank is still changing while the slalom runs (up and down)
    rate = np.gradient(bank, d.time)
    steering = np.abs(d.steering_wheel_angle) > math.radians(10.0)
    assert float(rate[steering].max()) > 1.0 and float(rate[steering].min()) < -1.0
    # straight and level first, like every drive, so the sensor offsets can be learnt
    first = d.time < 2.5
    assert np.all(bank[first] == 0.0) and np.all(d.steering_wheel_angle[first] == 0.0)
