"""Stuck inputs: a value frozen behind fresh frames is a broken input, never a valid estimate."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import daemon_estimates, worst_rear_slip_error
from conftest import drive as library_drive
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.sensor_watch import SensorWatch, WatchLimits
from smo_can.scoring.evaluate import run_estimator
from smo_can.sim import faults
from smo_can.sim.maneuvers import vehicle_config_for

FAULT_AT = 5.0
"""[s] into the drive."""



@pytest.mark.parametrize(("name", "column"), [
    ("wide_lane_change_low_mu", "yaw_rate"),   # was 61 deg off, valid, |v| > u
    ("lane_change_ice", "yaw_rate"),           # 37 deg
    ("track_laps_dry", "lateral_acceleration"),  # 80 deg
    ("slow_j_turn_snow", "lateral_acceleration"),  # 10 deg, frozen in a steady drift
])
def test_a_frozen_input_never_gives_a_valid_estimate_far_off(name: str, column: str) -> None:
    drive = library_drive(name)
    config = vehicle_config_for(name)
    start = float(drive.time[0]) + FAULT_AT
    clean = run_estimator(make_estimator("smo", config), drive)
    frozen = faults.with_frozen(drive, column, start, 1e4)
    estimator = make_estimator("smo", config)
    trace = run_estimator(estimator, frozen)
    after = drive.time >= start
    everything = np.ones(len(drive), dtype=bool)
    faulted_worst = worst_rear_slip_error(frozen, trace, after)
    assert faulted_worst <= worst_rear_slip_error(drive, clean, everything) + 1.0
    assert estimator.sensor_watch.counts[column] > 0  # type: ignore[attr-defined]
    late = drive.time >= start + 1.0
    assert not np.any(trace.valid[late] > 0.5)  # invalid for as long as it stays frozen


@pytest.mark.parametrize("name", ["track_laps_dry", "bank_straight", "slow_j_turn_snow",
                                  "circle_to_limit", "standstill_drive_off_stop"])
@pytest.mark.parametrize("coarse", [False, True])
def test_clean_drives_and_coarse_signals_are_never_stuck(name: str, coarse: bool) -> None:
    """Not the tuning's seed; ``coarse``: quantized as a Toyota's KINEMATICS (0.244 deg/s,
    0.0359 m/s^2), so a straight holds one value for long."""
    drive = faults.copy_drive(library_drive(name, seed=3))
    if coarse:
        yaw_step, lateral_step = math.radians(0.244), 0.03589
        drive.yaw_rate[:] = np.round(drive.yaw_rate / yaw_step) * yaw_step
        drive.lateral_acceleration[:] = np.round(drive.lateral_acceleration / lateral_step) * (
            lateral_step)
    estimator = make_estimator("smo", vehicle_config_for(name))
    run_estimator(estimator, drive)
    assert estimator.sensor_watch.counts == {  # type: ignore[attr-defined]
        "yaw_rate": 0, "lateral_acceleration": 0}


@pytest.mark.parametrize(("column", "value"), [("yaw_rate", 0.000318),
                                              ("lateral_acceleration", 0.2)])
def test_an_input_that_never_changed_is_stuck_once_the_car_moves(column: str,
                                                                  value: float) -> None:
    """A signal constant from the first sample has no quantum to judge it by (a Ford's
    constant yaw request mapped as the yaw rate: never stuck, every estimate valid and 3 deg
    off); before its first change the coarsest ESC resolution stands for it."""
    name = "track_laps_dry"
    clean = library_drive(name)
    drive = faults.copy_drive(clean)
    drive.column(column)[:] = value
    estimator = make_estimator("smo", vehicle_config_for(name))
    trace = run_estimator(estimator, drive)
    assert estimator.sensor_watch.counts[column] > 0  # type: ignore[attr-defined]
    # (measured: invalid from 13.6 s (yaw rate) and 3.3 s (a_y) on; the steady corner the
    # drive starts in does not move the references)
    assert not np.any(trace.valid[drive.time >= clean.time[0] + 15.0] > 0.5)
    everything = np.ones(len(drive), dtype=bool)
    worst_clean = worst_rear_slip_error(clean, run_estimator(make_estimator(
        "smo", vehicle_config_for(name)), clean), everything)
    assert worst_rear_slip_error(drive, trace, everything) <= worst_clean + 1.0


def test_an_estimate_beyond_any_slip_a_road_car_reaches_is_never_valid() -> None:
    """With the watch blinded, a frozen a_y on the dry track runs the estimate away (80 deg
    of rear slip before): past 30 deg it is invalid, whatever the inputs say."""
    name = "track_laps_dry"
    drive = library_drive(name)
    frozen = faults.with_frozen(drive, "lateral_acceleration", float(drive.time[0]) + 5.0, 1e4)
    estimator = make_estimator("smo", vehicle_config_for(name))
    blind = WatchLimits(yaw_rate_motion=1e9, lateral_acceleration_motion=1e9, repeat_time=1e9)
    estimator.sensor_watch = SensorWatch(estimator.vehicle, blind)  # type: ignore[attr-defined]
    trace = run_estimator(estimator, frozen)
    body = np.abs(trace.columns["body_slip_angle"])
    assert np.max(body) > math.radians(30.0)  # the fault is still there
    valid = trace.valid > 0.5
    assert not np.any(valid & (body > math.radians(30.0)))
    assert not np.any(valid & (np.abs(trace.columns["lateral_velocity"])
                               > np.abs(frozen.vehicle_speed)))


def test_the_daemon_flags_a_stuck_sensor_as_an_input_fault_and_names_it(
        tmp_path: Path, events_logged: list[str]) -> None:
    """Fresh frames, good counters and CRCs, a frozen yaw rate: InputFault 1, EstimateValid
    0 on the bus, and the health line counts stuck_yaw_rate."""
    name = "wide_lane_change_low_mu"
    drive = library_drive(name)
    frozen = faults.with_frozen(drive, "yaw_rate", float(drive.time[0]) + FAULT_AT, 1e4)
    decoded = daemon_estimates(frozen, name, tmp_path)
    before = [f for t, f in decoded if FAULT_AT - 2.0 < t < FAULT_AT]
    late = [f for t, f in decoded if t > FAULT_AT + 0.5]
    assert before and all(f["EstimateValid"] == 1 for f in before)  # type: ignore[index]
    assert late and all(f["EstimateValid"] == 0 and f["InputFault"] == 1  # type: ignore[index]
                        for f in late)
    assert any("stuck_yaw_rate:" in line for line in events_logged if line.startswith("event=health"))
