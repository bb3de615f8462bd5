"""Input faults (smo_can.sim.faults), the vibration model and the track geometry."""

import math

import numpy as np
import pytest

from conftest import drive
from smo_can.io.drive_csv import Drive
from smo_can.sim.faults import with_delay, with_dropout, with_frozen, with_spike
from smo_can.sim.maneuvers import DEG, dry_track, suv_track
from smo_can.sim.sensors import vibration
from smo_can.sim.track import Corner, Straight, Track

NAME = "slow_j_turn_snow"


def _snapshot(d: Drive) -> dict[str, np.ndarray]:
    return {name: d.column(name).copy() for name in ("time", "vehicle_speed", "yaw_rate",
                                                     "rear_slip_angle", "mu")}


def test_a_spike_sets_its_window_and_nothing_else() -> None:
    d = drive(NAME)
    before = _snapshot(d)
    spiked = with_spike(d, "vehicle_speed", 5.0, 0.03, 110.0)
    hit = spiked.vehicle_speed == 110.0
    assert np.count_nonzero(hit) == 3  # 30 ms of 100 Hz rows
    assert np.all((d.time[hit] > 4.99) & (d.time[hit] < 5.03))
    np.testing.assert_array_equal(spiked.vehicle_speed[~hit], d.vehicle_speed[~hit])
    np.testing.assert_array_equal(spiked.yaw_rate, d.yaw_rate)
    np.testing.assert_array_equal(spiked.reference["rear_slip_angle"], d.reference["rear_slip_angle"])
    assert len(spiked) == len(d) and spiked.name == d.name
    for name, values in before.items():  # the input is untouched
        np.testing.assert_array_equal(d.column(name), values)
    yaw = with_spike(d, "yaw_rate", 5.0, 0.02, 2.6)
    assert np.count_nonzero(yaw.yaw_rate == 2.6) == 2
    assert not np.shares_memory(yaw.vehicle_speed, d.vehicle_speed)


def test_a_frozen_sensor_holds_the_last_value_before_the_window() -> None:
    d = drive(NAME)
    frozen = with_frozen(d, "steering_wheel_angle", 8.0, 1.0)
    window = frozen.steering_wheel_angle != d.steering_wheel_angle
    window[np.flatnonzero(window)[0]:np.flatnonzero(window)[-1] + 1] = True
    assert np.count_nonzero(window) <= 100 and abs(float(d.time[window][0]) - 8.0) < 0.1
    last = d.steering_wheel_angle[np.flatnonzero(window)[0] - 1]
    assert np.all(frozen.steering_wheel_angle[window] == last)
    assert np.ptp(d.steering_wheel_angle[window]) > 0.0  # it was moving
    np.testing.assert_array_equal(frozen.steering_wheel_angle[~window],
                                  d.steering_wheel_angle[~window])


def test_a_dropout_removes_rows_and_leaves_a_gap_in_time() -> None:
    d = drive(NAME)
    before = _snapshot(d)
    dropped = with_dropout(d, 5.0, 0.5)
    assert len(d) - len(dropped) == 50
    gap = float(np.max(np.diff(dropped.time)))
    assert 0.5 <= gap <= 0.52
    assert not np.any((dropped.time > 5.001) & (dropped.time < 5.499))
    for column in ("vehicle_speed", "rear_slip_angle", "mu"):
        assert len(dropped.column(column)) == len(dropped)
    kept = np.isin(d.time, dropped.time)
    assert np.count_nonzero(kept) == len(dropped)
    np.testing.assert_array_equal(dropped.reference["rear_slip_angle"],
                                  d.reference["rear_slip_angle"][kept])
    for name, values in before.items():
        np.testing.assert_array_equal(d.column(name), values)


def test_a_late_sensor_reads_the_values_of_delay_before() -> None:
    d = drive(NAME)
    before = _snapshot(d)
    late = with_delay(d, "lateral_acceleration", 0.02)
    period = float(np.median(np.diff(d.time)))
    expected = np.interp(d.time - 0.02, d.time, d.lateral_acceleration)
    np.testing.assert_array_equal(late.lateral_acceleration, expected)
    rows = round(0.02 / period)  # 2 rows at 100 Hz: on the rows, the value 2 rows earlier
    assert np.max(np.abs(late.lateral_acceleration[rows:] - d.lateral_acceleration[:-rows])) < (
        0.2 * np.max(np.abs(np.diff(d.lateral_acceleration))))
    assert late.lateral_acceleration[0] == d.lateral_acceleration[0]
    np.testing.assert_array_equal(late.yaw_rate, d.yaw_rate)
    np.testing.assert_array_equal(late.time, d.time)
    np.testing.assert_array_equal(late.reference["rear_slip_angle"], d.reference["rear_slip_angle"])
    for name, values in before.items():  # the input is untouched
        np.testing.assert_array_equal(d.column(name), values)
    assert not np.shares_memory(late.lateral_acceleration, d.lateral_acceleration)


def test_faults_refuse_windows_without_rows_and_unknown_columns() -> None:
    d = drive(NAME)
    with pytest.raises(ValueError, match="no row"):
        with_spike(d, "yaw_rate", 100.0, 0.1, 1.0)
    with pytest.raises(ValueError, match="no row"):
        with_dropout(d, -1.0, 0.1)
    with pytest.raises(ValueError, match="duration"):
        with_dropout(d, 5.0, 0.0)
    with pytest.raises(ValueError, match="unknown sensor column"):
        with_spike(d, "time", 5.0, 0.1, 1.0)
    with pytest.raises(ValueError, match="unknown sensor column"):
        with_frozen(d, "rear_slip_angle", 5.0, 0.1)
    with pytest.raises(ValueError, match="unknown sensor column"):
        with_delay(d, "bank_angle", 0.02)
    for delay in (0.0, -0.02, 1e3, math.nan):
        with pytest.raises(ValueError, match="sensor delay"):
            with_delay(d, "yaw_rate", delay)


def test_vibration_is_band_limited_scaled_and_seeded() -> None:
    n = 6000
    speed = np.full(n, 30.0)
    a = vibration(speed, 0.01, 0.95, np.random.default_rng(3))
    b = vibration(speed, 0.01, 0.95, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert math.isclose(float(np.sqrt(np.mean(a * a))), 0.95, rel_tol=1e-9)
    power = np.abs(np.fft.rfft(a)) ** 2
    frequency = np.fft.rfftfreq(n, 0.01)
    band = (frequency >= 1.5) & (frequency <= 45.0)
    assert power[band].sum() > 0.95 * power.sum()  # no drift, no content at Nyquist
    assert power[frequency < 0.5].sum() < 0.01 * power.sum()
    rng = np.random.default_rng(3)
    state = rng.bit_generator.state
    assert not np.any(vibration(speed, 0.01, 0.0, rng))
    assert rng.bit_generator.state == state  # a quiet car draws nothing


@pytest.mark.parametrize("track", [dry_track(), suv_track()], ids=["dry_track", "suv_track"])
def test_the_tracks_close_and_turn_both_ways(track: Track) -> None:
    step = track.length - float(track.station[-1])
    end_gap = math.hypot(float(track.x[-1]) + step - float(track.x[0]),
                         float(track.y[-1] - track.y[0]))
    assert end_gap < 0.5
    assert math.isclose(float(track.heading[-1]), 2.0 * math.pi, abs_tol=1e-3)
    assert track.curvature.max() > 0.0 > track.curvature.min()
    # the lap does not pass near itself (a driver locates itself unambiguously)
    idx = np.arange(0, len(track.x), 20)
    points = np.stack([track.x[idx], track.y[idx]], axis=1)
    distance = np.linalg.norm(points[:, None] - points[None], axis=2)
    apart = np.abs(idx[:, None] - idx[None])
    apart = np.minimum(apart, len(track.x) - apart) * 0.5
    assert distance[apart > 150.0].min() > 100.0
    assert track.locate(float(track.x[400]), float(track.y[400]) + 1.0, 190.0) == pytest.approx(
        float(track.station[400]), abs=1.0)


def test_a_track_refuses_a_lap_that_does_not_turn_360_deg() -> None:
    with pytest.raises(ValueError, match="360"):
        Track([Straight(100.0), Corner(180 * DEG, 50.0), Straight(100.0)], (0, 2),
              corner_acceleration=8.0)


def test_the_speed_profile_keeps_within_the_friction_circle() -> None:
    track = dry_track()
    lateral = track.speed ** 2 * np.abs(track.curvature)
    assert float(lateral.max()) <= track.corner_acceleration * (1.0 + 1e-9)
    assert float(track.longitudinal_acceleration.min()) >= -6.0 * 1.01  # braking limit
    assert float(track.longitudinal_acceleration.max()) <= 3.0 * 1.01
    combined = np.hypot(lateral / track.corner_acceleration,
                        np.minimum(track.longitudinal_acceleration, 0.0) / 6.0)
    assert float(combined.max()) <= 1.02
    assert 59.9 < float(track.speed.max()) <= 60.0  # the top speed on the long straight
    assert float(track.speed.min()) == pytest.approx(math.sqrt(track.corner_acceleration * 60.0))
