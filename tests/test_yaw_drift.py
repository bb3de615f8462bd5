"""A yaw-rate offset that walks while driving: faulted on near-straights, never valid far off."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from conftest import daemon_estimates, worst_rear_slip_error
from conftest import drive as library_drive
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.vehicle import GRAVITY, VehicleParameters
from smo_can.estimation.yaw_drift import (
    LATERAL_LIMIT,
    LEARNING_TIME,
    LIMIT,
    UNDERSTEER_TERM_LIMIT,
    YawRateDriftCheck,
)
from smo_can.scoring.evaluate import run_estimator
from smo_can.sim import faults
from smo_can.sim.maneuvers import vehicle_config_for

FAULT_AT = 5.0
"""[s] into the drive: the offset starts to walk there."""
RAMP = (10.0, math.radians(2.0))
"""0 -> 2 deg/s over 10 s, then held (tools/sensor_fault_benchmark.py's drift)."""
DT = 0.01



@pytest.mark.parametrize("name", [
    "bank_straight",   # was 15.5 deg beyond the clean run's worst, valid throughout
    "race_laps_dry",   # 4.2
    "track_laps_dry",  # 3.5
    "sensor_offset",   # 3.4 (its corrections steer too fast for a steady-state reference)
])
def test_a_walking_yaw_offset_never_gives_a_valid_estimate_far_off(name: str) -> None:
    drive = library_drive(name)
    config = vehicle_config_for(name)
    start = float(drive.time[0]) + FAULT_AT
    clean = run_estimator(make_estimator("smo", config), drive)
    drifted = faults.with_drift(drive, "yaw_rate", start, *RAMP)
    estimator = make_estimator("smo", config)
    trace = run_estimator(estimator, drifted)
    everything = np.ones(len(drive), dtype=bool)
    faulted_worst = worst_rear_slip_error(drifted, trace, drive.time >= start)
    assert faulted_worst <= worst_rear_slip_error(drive, clean, everything) + 1.0
    assert estimator.yaw_drift.ticks > 0  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["track_laps_dry", "suv_track_laps_dry", "race_laps_dry"])
@pytest.mark.parametrize("offset", [-1.5, 2.0])
def test_a_constant_yaw_offset_while_driving_is_a_fault(name: str, offset: float) -> None:
    """Two probes' yaw offset a few deg/s off on a drive without a stop (where none is
    learned): every tick valid, 1-9 deg RMS off (seed 3: 18001 of 18001 valid on the dry
    track at -1.5 deg/s). The steering's and a_y / u's witnesses both see it once 3 s of
    straights are learned (measured, seeds 1, 3, 4 at -3 to +2 deg/s: valid until 6-12 s in,
    the race car once again 20-21.5 s in; never after)."""
    drive = faults.copy_drive(library_drive(name, seed=3))
    drive.yaw_rate[:] += math.radians(offset)
    estimator = make_estimator("smo", vehicle_config_for(name))
    trace = run_estimator(estimator, drive)
    assert estimator.yaw_drift.ticks > 0  # type: ignore[attr-defined]
    valid = trace.valid > 0.5
    assert np.count_nonzero(valid) < 0.15 * len(drive)
    assert not np.any(valid[drive.time >= drive.time[0] + 25.0])


@pytest.mark.parametrize("name", [
    "bank_straight", "circle_to_limit", "lane_change_ice", "sensor_offset",
    "standstill_drive_off_stop", "slalom_bank_ramp_dry", "continuous_lane_changes_snow",
    "slalom_bank_high_mu",  # (a_y / u's witness at -1.85 deg/s: the bank, the steering's 0.15)
])
def test_clean_drives_never_look_drifting(name: str) -> None:
    """Banks, a steering-angle offset, ice and the limit: no drift verdict, and so no valid
    tick lost to it (seed 1 here; seeds 1-4 of every library drive in the note)."""
    estimator = make_estimator("smo", vehicle_config_for(name))
    run_estimator(estimator, library_drive(name))
    assert estimator.yaw_drift.ticks == 0  # type: ignore[attr-defined]


def _banked_straight(vehicle: VehicleParameters, bank: float, speed: float
                     ) -> tuple[float, float]:
    """(steering wheel angle [rad], a_y [m/s^2]) that hold a straight on a bank [rad]."""
    lateral = GRAVITY * math.sin(bank)
    return vehicle.understeer_gradient * lateral * vehicle.steering_ratio, lateral


def _check(vehicle: VehicleParameters) -> YawRateDriftCheck:
    return YawRateDriftCheck(vehicle.wheelbase, vehicle.understeer_gradient,
                             vehicle.steering_ratio)


def _run(check: YawRateDriftCheck, seconds: float, steering: float, lateral: float,
         speed: float, yaw_rate: object, offset: float = 0.0, linear: bool = True,
         start: float = 0.0, longitudinal: float = 0.0) -> float | None:
    """Feed ``seconds`` of samples; the time [s] of the first drifting verdict (or None)."""
    first = None
    for k in range(round(seconds / DT)):
        t = start + k * DT
        rate = yaw_rate(t) if callable(yaw_rate) else float(yaw_rate)  # type: ignore[arg-type]
        if check.update(rate, offset, lateral, longitudinal, speed, steering, linear, DT) and first is None:
            first = t
    return first


def test_a_bank_is_not_a_drift_and_a_walk_on_it_is_seen_in_time() -> None:
    """On a 6 deg bank the driver steers the gravity's share and the accelerometer reads it:
    a steady offset of 1.5 deg/s (a sensor's own) is learned, a walk of 0.2 deg/s per s
    from 5 s is faulted within 4.5 s (the limit plus the fast filter's lag)."""
    vehicle = vehicle_config_for("bank_straight").vehicle
    steering, lateral = _banked_straight(vehicle, math.radians(6.0), 22.0)
    check = _check(vehicle)
    steady = math.radians(1.5)
    assert _run(check, 5.0, steering, lateral, 22.0, steady) is None
    rate = math.radians(0.2)
    first = _run(check, 10.0, steering, lateral, 22.0, lambda t: steady + rate * (t - 5.0),
                 start=5.0)
    assert first is not None and first - 5.0 < (LIMIT / rate) + 1.5
    assert check.ticks > 0


def test_the_fault_ends_when_the_residual_is_back_and_a_learned_offset_keeps_it_quiet() -> None:
    vehicle = vehicle_config_for("bank_straight").vehicle
    check = _check(vehicle)
    _run(check, LEARNING_TIME + 1.0, 0.0, 0.0, 20.0, 0.0)
    _run(check, 3.0, 0.0, 0.0, 20.0, 2.0 * LIMIT)
    assert check.drifting
    _run(check, 0.5, 0.0, 0.0, 20.0, 0.0)  # the fast filter comes back within 1 s
    _run(check, 3.0, 0.0, 0.0, 20.0, 0.0)
    assert not check.drifting


def test_an_offset_learned_at_a_stop_is_no_drift() -> None:
    """A 3 deg/s offset the sensor always had, learned at a stop mid-drive: taken out of the
    yaw rate and out of the baseline alike, nothing changes."""
    vehicle = vehicle_config_for("bank_straight").vehicle
    check = _check(vehicle)
    offset = math.radians(3.0)
    _run(check, LEARNING_TIME + 2.0, 0.0, 0.0, 20.0, offset)  # not learned yet: in the baseline
    assert _run(check, 5.0, 0.0, 0.0, 20.0, 0.0, offset=offset) is None


def test_no_verdict_where_the_relation_does_not_hold() -> None:
    """Saturating tyres, a fast steering wheel, low speed, a large understeer term: the
    samples do not count (a large residual there faults nothing)."""
    vehicle = vehicle_config_for("bank_straight").vehicle
    check = _check(vehicle)
    _run(check, LEARNING_TIME + 1.0, 0.0, 0.0, 20.0, 0.0)
    wrong = 5.0 * LIMIT
    assert _run(check, 3.0, 0.0, 0.0, 20.0, wrong, linear=False) is None
    assert _run(check, 3.0, 0.0, 0.0, 8.0, wrong) is None
    assert _run(check, 3.0, 0.0, 8.0, 20.0, wrong) is None
    fast = 60.0  # a_y whose understeer term is 1.2 times the limit, below LATERAL_LIMIT
    lateral = 1.2 * UNDERSTEER_TERM_LIMIT * vehicle.wheelbase / (
        vehicle.understeer_gradient * fast)
    assert lateral < LATERAL_LIMIT
    assert _run(check, 3.0, 0.0, lateral, fast, wrong) is None
    assert _run(check, 3.0, 0.0, 1.0, 20.0, wrong, longitudinal=-4.0) is None  # trail braking
    weave = YawRateDriftCheck(vehicle.wheelbase, vehicle.understeer_gradient,
                              vehicle.steering_ratio)
    _run(weave, LEARNING_TIME + 1.0, 0.0, 0.0, 20.0, 0.0)
    for k in range(300):  # the steering wheel swept at 3 rad/s (a slow weave counts)
        weave.update(wrong, 0.0, 0.0, 0.0, 20.0, 0.3 * math.sin(k * DT / 0.1), True, DT)
    assert not weave.drifting


def test_a_slow_weave_counts_against_the_lagged_reference() -> None:
    """A car weaving at 0.2 Hz whose yaw rate lags the steady state by 0.15 s (a lane
    change's pace): no verdict; the same weave with the offset 1.5 deg/s off: drifting."""
    vehicle = vehicle_config_for("bank_straight").vehicle
    speed = 20.0

    def weave(check: YawRateDriftCheck, seconds: float, offset: float) -> bool:
        lagged = 0.0
        for k in range(round(seconds / DT)):
            steering = 0.3 * math.sin(2.0 * math.pi * 0.2 * k * DT)
            steady = speed / vehicle.wheelbase * steering / vehicle.steering_ratio
            lagged += DT / (0.15 + DT) * (steady - lagged)
            check.update(lagged + offset, 0.0, speed * lagged, 0.0, speed, steering, True, DT)
        return check.drifting

    check = _check(vehicle)
    assert not weave(check, 20.0, 0.0)
    assert check.ticks == 0
    assert check.learned > LEARNING_TIME  # (the weave's samples count)
    assert weave(check, 5.0, math.radians(1.5))


def test_a_snapshot_continues_bit_for_bit() -> None:
    vehicle = vehicle_config_for("bank_straight").vehicle
    first, second = _check(vehicle), _check(vehicle)
    _run(first, 4.0, 0.1, 0.5, 20.0, lambda t: 0.001 * t)
    second.restore(first.snapshot())
    for k in range(500):
        rate = 0.004 + 0.0004 * k * DT
        assert first.update(rate, 0.0, 0.5, 0.0, 20.0, 0.1, True, DT) == second.update(
            rate, 0.0, 0.5, 0.0, 20.0, 0.1, True, DT)
    assert first.snapshot() == second.snapshot()


def test_the_daemon_flags_a_drifting_yaw_rate_and_names_it(
        tmp_path: Path, events_logged: list[str]) -> None:
    """The walk on the banked straight over the bus: InputFault 1 and EstimateValid 0 once
    faulted, the health line counts drifting_yaw_rate."""
    name = "bank_straight"
    drive = library_drive(name)
    drifted = faults.with_drift(drive, "yaw_rate", float(drive.time[0]) + FAULT_AT, *RAMP)
    decoded = [f for _, f in daemon_estimates(drifted, name, tmp_path)]
    faulted = [f for f in decoded if f["InputFault"] == 1]  # type: ignore[index]
    assert faulted and all(f["EstimateValid"] == 0 for f in faulted)  # type: ignore[index]
    assert decoded[-1]["InputFault"] == 1  # type: ignore[index]  # held until it is back
    assert any("drifting_yaw_rate:" in line for line in events_logged
               if line.startswith("event=health"))
