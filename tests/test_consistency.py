"""The inputs against each other: no contradiction on any drive of the library with the right
signs, the right role named when one is flipped, a gain error in g, the tick and the daemon
acting on it."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import can
import numpy as np
import pytest

from conftest import drive as library_drive
from smo_can.can.config import load_can_config
from smo_can.daemon.loop import DaemonSettings
from smo_can.estimation.consistency import (
    CONTRADICTED_ROLES,
    FAST_TIME,
    WHEELS,
    Finding,
    MappingConsistency,
    findings,
)
from smo_can.estimation.records import SensorSample
from smo_can.io.drive_csv import Drive
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.sim.maneuvers import MANEUVERS, vehicle_config_for
from smo_can.testing.capture import bus_frames, with_periods
from smo_can.testing.harness import run_stepped, virtual_channel

ROOT = Path(__file__).resolve().parents[1]
ROLES = ("steering_wheel_angle", "yaw_rate", "lateral_acceleration",
         "longitudinal_acceleration", "vehicle_speed")


def judged(drive: Drive, vehicle_name: str, *, factors: dict[str, float] | None = None,
           wheels: bool = False, track: float = 1.6, every: int = 100, swap: bool = False
           ) -> Iterator[tuple[float, list[str]]]:
    """(time [s], the roles found wrong) once a second along a drive, its columns scaled
    by ``factors``; ``wheels``: rear wheel speeds u -+ r t / 2 given too."""
    monitor = MappingConsistency(vehicle_config_for(vehicle_name).vehicle,
                                 track_width=track if wheels else None)
    columns = [drive.column(role) * (factors or {}).get(role, 1.0) for role in ROLES]
    rows = np.column_stack(columns).tolist()
    half = ((-0.5 if swap else 0.5) * track * drive.yaw_rate).tolist()
    speed = drive.vehicle_speed.tolist()
    t = drive.time.tolist()
    for k in range(1, len(t)):
        pair = (speed[k] - half[k], speed[k] + half[k]) if wheels else None
        monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1], pair)
        if k % every == 0:
            checks = monitor.checks()
            found = [f.role for f in findings(checks)]
            fast = monitor.confirm(checks)  # (as the tick: only where the pairs say nothing)
            yield t[k] - t[0], found or ([CONTRADICTED_ROLES] if fast is not None else [])


NAMES = [name for name in MANEUVERS if not name.startswith("lti")]


@pytest.mark.parametrize("name", NAMES)
def test_the_right_mapping_is_never_contradicted(name: str) -> None:
    """Snow, ice, drifts, banks, standstill, the race car: the pairs never say wrong."""
    for when, found in judged(library_drive(name), name, wheels=True):
        assert found == [], (name, when, found)


@pytest.mark.parametrize(("role", "wheels", "expected"), [
    ("lateral_acceleration", False, "lateral_acceleration"),
    ("yaw_rate", False, "yaw_rate"),
    ("steering_wheel_angle", False, "steering_wheel_angle"),
    ("yaw_rate", True, "yaw_rate"),
    ("longitudinal_acceleration", False, "longitudinal_acceleration"),
])
def test_a_flipped_sign_is_named_within_a_minute(role: str, wheels: bool, expected: str) -> None:
    verdicts = list(judged(library_drive("track_laps_dry"), "track_laps_dry",
                           factors={role: -1.0}, wheels=wheels))
    first = next(when for when, found in verdicts if found)
    assert first <= 60.0
    settled = [found for when, found in verdicts if when >= 60.0]
    assert all(found == [expected] for found in settled), settled[:3]


def _first_corner_and_flag(name: str, factors: dict[str, float]
                           ) -> tuple[float, float, MappingConsistency]:
    """(the first corner's start: 0.5 s of |a_y| > 1 m/s^2 on average, the time the fast
    check flags, the monitor then) along a library drive with its columns scaled."""
    drive = library_drive(name)
    monitor = MappingConsistency(vehicle_config_for(name).vehicle)
    rows = np.column_stack([drive.column(r) * factors.get(r, 1.0) for r in ROLES]).tolist()
    t = drive.time.tolist()
    window = round(0.5 / float(np.median(np.diff(drive.time))))
    mean = np.convolve(np.asarray(drive.lateral_acceleration), np.ones(window) / window, "same")
    corner = next(t[k] for k in range(len(t)) if abs(mean[k]) > 1.0)
    seen = next(t[k] - t[0] for k in range(1, len(t))
                if monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1]))
    return corner - t[0], seen, monitor


@pytest.mark.parametrize("role", ["yaw_rate", "lateral_acceleration"])
@pytest.mark.parametrize("name", ["track_laps_dry", "suv_track_laps_dry", "race_laps_dry"])
def test_a_flipped_yaw_rate_or_a_y_is_contradicted_at_the_first_corner(name: str, role: str
                                                                      ) -> None:
    """Before the pairs can judge (10 s of excited driving), a_y mirroring u r is enough:
    within 1.2 s of the first corner (0.5 s of |a_y| > 1 m/s^2 on average), where the
    pairs took 14 s and a flipped yaw rate's estimates were valid and 7 deg off by then."""
    corner, seen, monitor = _first_corner_and_flag(name, {role: -1.0})
    assert seen >= FAST_TIME and seen - corner <= 1.2, (seen, corner)
    assert monitor.contradiction is not None and "against u r" in monitor.contradiction
    assert findings(monitor.checks()) == []  # (the pairs: not yet)
    assert monitor.confirm(monitor.checks()) == monitor.contradiction  # held


def test_a_y_in_g_read_as_si_is_a_unit_apart_at_the_first_corner() -> None:
    """a_y in g read as m/s^2 while the yaw rate follows the steering: flagged within 1.5 s
    of the first corner (the pairs: 12 s; its estimates valid up to 26 deg off until then)."""
    corner, seen, monitor = _first_corner_and_flag("track_laps_dry",
                                                   {"lateral_acceleration": 1 / 9.80665})
    assert seen - corner <= 1.5, (seen, corner)
    assert monitor.contradiction is not None and "a unit apart" in monitor.contradiction


def test_a_reversing_turn_read_without_its_sign_is_no_contradiction() -> None:
    """A speed signal without its sign reads a reversing turn as a_y mirroring u r (a
    review's case: 6 m/s, 0.3 rad/s): below FAST_SPEED the fast checks do not run; and a
    loss of the inputs starts them over."""
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle)
    for _ in range(500):  # 5 s of a reversing turn, the speed unsigned
        assert not monitor.update(SensorSample(-0.5, 0.3, -1.8, 0.0, 6.0), 0.01)
    assert monitor.contradiction is None
    for _ in range(200):  # 2 s straight at 20 m/s
        monitor.update(SensorSample(0.0, 0.0, 0.0, 0.0, 20.0), 0.01)
    mirrored = SensorSample(0.0, 0.15, -3.0, 0.0, 20.0)
    assert not any(monitor.update(mirrored, 0.01) for _ in range(25))  # 0.25 s of it ...
    monitor.interrupt()  # ... then the inputs lost: those 0.25 s do not count after it
    seen = [monitor.update(mirrored, 0.01) for _ in range(80)]
    assert not any(seen[:25]) and any(seen)


def test_swapped_wheel_speeds_are_the_finding_not_the_three_others() -> None:
    """The wheel speeds are one witness of three: swapped, they alone are named."""
    verdicts = list(judged(library_drive("track_laps_dry"), "track_laps_dry", wheels=True,
                           swap=True))  # the right wheel's speed where the left's should be
    assert verdicts[-1][1] == [WHEELS]


def test_two_flipped_together_are_named_as_the_pairs_that_explain_them() -> None:
    """A newcomer's probe: steering and a_y both flipped, wheel speeds mapped. Two ways
    explain the pairs (those two, or the yaw rate and the wheel speeds); the finding said
    'lateral_acceleration or rear wheel speeds or steering_wheel_angle or yaw_rate', as if
    one fix of four would do. It now names the two pairs."""
    drive = library_drive("track_laps_dry")
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle, track_width=1.6)
    factors = {"steering_wheel_angle": -1.0, "lateral_acceleration": -1.0}
    rows = np.column_stack([drive.column(r) * factors.get(r, 1.0) for r in ROLES]).tolist()
    half = (0.8 * drive.yaw_rate).tolist()
    t, speed = drive.time.tolist(), drive.vehicle_speed.tolist()
    for k in range(1, len(t)):
        monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1],
                       (speed[k] - half[k], speed[k] + half[k]))
    (finding,) = findings(monitor.checks())
    assert finding.alternatives == (("lateral_acceleration", "steering_wheel_angle"),
                                    (WHEELS, "yaw_rate"))
    assert finding.role == ("lateral_acceleration and steering_wheel_angle, or "
                            f"{WHEELS} and yaw_rate")
    assert finding.roles() == tuple(sorted(("lateral_acceleration", "steering_wheel_angle",
                                            WHEELS, "yaw_rate")))
    from smo_can.can.config import load_default_can_config
    from smo_can.can.inspect import _sign_issues

    (issue,) = _sign_issues(load_default_can_config(), monitor.checks())
    assert "two signs are flipped" in issue.text and "cannot tell which two" in issue.text
    both, _, other = issue.fix.partition("; or check the rear wheel speeds")
    assert both.startswith("scale = -1.0 in [signals.lateral_acceleration]") and (
        " and scale = -0.017453292519943295 in [signals.steering_wheel_angle]" in both), both
    assert " and scale = -0.017453292519943295 in [signals.yaw_rate]" in other, issue.fix


@pytest.mark.parametrize("known", [False, True])
def test_the_wheel_speed_pair_says_what_its_slope_is(known: bool) -> None:
    """Its reference is the rear wheel-speed difference divided by the rear track width where
    that is known, else in m/s: the slope is then 1/track [1/m], the width it gives beside."""
    track = 1.6
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle,
                                 track_width=track if known else None)
    drive = library_drive("track_laps_dry").rows(slice(0, 4001))
    half = 0.5 * track * drive.yaw_rate
    for k in range(1, len(drive.time)):
        u = drive.vehicle_speed[k]
        monitor.update(SensorSample(drive.steering_wheel_angle[k], drive.yaw_rate[k],
                                    drive.lateral_acceleration[k],
                                    drive.longitudinal_acceleration[k], u),
                       drive.time[k] - drive.time[k - 1], (u - half[k], u + half[k]))
    check = monitor.checks()["wheel_yaw"]
    text = check.describe()
    assert check.verdict > 0 and "over the track" not in text
    if known:
        assert check.slope == pytest.approx(1.0, rel=1e-6)
        assert (f"yaw rate against the rear wheel-speed difference divided by the rear track "
                f"width ({track:.2f} m): ") in text
        assert f", slope {check.slope:+.3f} over " in text
    else:
        assert check.slope == pytest.approx(1.0 / track, rel=1e-6)
        assert text.startswith("yaw rate against the rear wheel-speed difference: ")
        assert (f", slope 1/track = {check.slope:+.3f} 1/m (track width "
                f"{1.0 / check.slope:.2f} m) over ") in text


def test_without_the_steering_the_pairs_say_which_two() -> None:
    """The first 25 s of the track: the steering pair has too little linear handling yet."""
    verdicts = list(judged(library_drive("track_laps_dry").rows(slice(0, 2501)),
                           "track_laps_dry", factors={"lateral_acceleration": -1.0}))
    assert verdicts[-1][1] == ["lateral_acceleration or yaw_rate"]


def test_an_acceleration_in_g_is_a_gain_error() -> None:
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle)
    drive = library_drive("track_laps_dry").rows(slice(0, 4001))
    lateral = drive.lateral_acceleration / 9.80665  # a DBC in g, mapped without its scale
    for k in range(1, len(drive.time)):
        monitor.update(SensorSample(drive.steering_wheel_angle[k], drive.yaw_rate[k],
                                    lateral[k], drive.longitudinal_acceleration[k],
                                    drive.vehicle_speed[k]), drive.time[k] - drive.time[k - 1])
    (finding,) = findings(monitor.checks())
    assert (finding.role, finding.kind) == ("lateral_acceleration", "gain")
    assert finding.factor == pytest.approx(9.80665, rel=0.05)


def test_a_gap_restarts_the_filters_and_nan_is_not_counted() -> None:
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle)
    drive = library_drive("track_laps_dry").rows(slice(0, 4001))
    for k in range(1, len(drive.time)):
        sample = SensorSample(drive.steering_wheel_angle[k], math.nan if k % 500 == 0 else
                              drive.yaw_rate[k], drive.lateral_acceleration[k],
                              drive.longitudinal_acceleration[k], drive.vehicle_speed[k])
        monitor.update(sample, drive.time[k] - drive.time[k - 1])
    checks = monitor.checks()
    assert all(math.isfinite(c.correlation) for c in checks.values())
    assert checks["lateral_acceleration"].verdict == 1


def test_the_daemon_logs_the_role_and_flags_the_estimate(tmp_path: Path,
                                                          events_logged: list[str]) -> None:
    """A Toyota whose a_y is mapped with the wrong sign, live on a fake clock: one
    mapping_contradicted event per verdict, the last naming lateral_acceleration,
    EstimateValid 0 after it, and the periods it measured (the mapping gives none) logged
    once each."""
    mapping = ROOT / "dbc" / "examples" / "toyota_new_mc_pt.toml"
    truth = with_periods(mapping, {"KINEMATICS": 0.0125, "STEER_ANGLE_SENSOR": 0.0125,
                                   "SPEED": 0.025})
    drive = library_drive("track_laps_dry").rows(slice(0, 4501))
    frames = bus_frames(drive, truth)
    flipped = mapping.read_text().replace(
        'scale = -1.0                   # m/s^2, positive RIGHT', 'scale = 1.0 # wrong', 1)
    (tmp_path / "flipped.toml").write_text(flipped)
    vehicle = tmp_path / "v.toml"
    vehicle.write_text(vehicle_config_to_toml(vehicle_config_for("track_laps_dry")))
    run = run_stepped(frames, DaemonSettings(
        config=str(tmp_path / "flipped.toml"), vehicle=str(vehicle), interface="virtual",
        channel=virtual_channel(), health_interval=5.0))
    contradicted = [line for line in events_logged if line.startswith("event=mapping_contradicted ")]
    # first a_y mirroring u r at the first corner (the fast check), then the pairs: "a_y or
    # yaw_rate" (a_y against u r), then the steering says which
    assert [line.split()[1] for line in contradicted] == [
        'role="lateral_acceleration', 'role="lateral_acceleration', "role=lateral_acceleration"]
    assert "kind=contradiction" in contradicted[0] and "kind=sign" in contradicted[1]
    assert "kind=sign" in contradicted[-1] and "scale_factor=-1" in contradicted[-1]
    measured = [line for line in events_logged if line.startswith("event=period_measured ")]
    messages = [line.split("message=")[1].split()[0] for line in measured]
    assert sorted(messages) == ["KINEMATICS", "SPEED", "STEER_ANGLE_SENSOR"]  # one per message
    assert any("roles=" in line and "," in line.split("roles=")[1].split()[0]
               for line in measured if "KINEMATICS" in line)
    assert any("pin=" in line for line in measured)
    warned = [line for line in events_logged if line.startswith("event=config_warning ")]
    assert any("KINEMATICS.ACCEL_Y" in line for line in warned)
    config = load_can_config(tmp_path / "flipped.toml")
    estimate = config.output_database.get_message_by_name("SMO_Estimate")
    late = [estimate.decode(bytes(m.data)) for m in run.captured
            if m.arbitration_id == estimate.frame_id and m.timestamp > run.captured[0].timestamp
            + 40.0]
    assert late and all(f["EstimateValid"] == 0 and f["InputFault"] == 1 for f in late)  # type: ignore[index]
    assert isinstance(frames[0], can.Message)


@pytest.mark.parametrize(("change", "expected"), [
    ({"yaw_rate": 0.0}, [("yaw_rate", "stuck")]),
    ({"lateral_acceleration": 0.0}, [("lateral_acceleration", "stuck")]),
    ({"longitudinal_acceleration": 0.0}, [("longitudinal_acceleration", "stuck")]),
    ({"swap": 1.0}, [("longitudinal_acceleration", "unrelated"),
                     ("lateral_acceleration", "unrelated")]),
    ({"vehicle_speed": 1.609344}, [("vehicle_speed", "gain")]),
    ({"yaw_rate": 57.29577951308232}, [("yaw_rate", "gain")]),
    ({"steering_wheel_angle": 57.29577951308232}, [("steering_wheel_angle", "gain")]),
    # rad/s read as deg/s: u r all but flat while a_y varies (was: the steering blamed)
    ({"yaw_rate": 1 / 57.29577951308232}, [("yaw_rate", "gain")]),
    ({"steering_wheel_angle": 1 / 57.29577951308232}, [("steering_wheel_angle", "gain")]),
    ({"lateral_acceleration": 1 / 9.80665}, [("lateral_acceleration", "gain")]),
])
def test_a_stuck_unrelated_or_mis_scaled_input_is_named(change: dict[str, float],
                                                         expected: list[tuple[str, str]]) -> None:
    """What the probe's wrong mappings were (a signal that is always 0, a_x and a_y
    swapped, mph for km/h, deg/s or deg for rad, and the other way round): each named, by
    the input the off pairs share, within the track's three minutes."""
    drive = library_drive("track_laps_dry")
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle)
    columns = {role: drive.column(role) * change.get(role, 1.0) for role in ROLES}
    if "swap" in change:
        columns["lateral_acceleration"], columns["longitudinal_acceleration"] = (
            drive.longitudinal_acceleration, drive.lateral_acceleration)
    rows = np.column_stack([columns[role] for role in ROLES]).tolist()
    t = drive.time.tolist()
    for k in range(1, len(t)):
        monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1])
    assert [(f.role, f.kind) for f in findings(monitor.checks())] == expected


def test_a_constant_yaw_rate_is_stuck_whatever_a_y_correlates_with() -> None:
    """A newcomer's Ford: a constant yaw request (0.0003 rad/s) mapped as the yaw rate. u r
    is then the speed scaled, and its correlation with a_y (-0.62 there) passed a_y's follow
    check: inspect said 'not judged, too little driving' and replay flagged estimates 3 deg
    off valid. The steering and a_y move, the yaw rate does not: stuck."""
    drive = library_drive("track_laps_dry")
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle)
    columns = {role: drive.column(role) for role in ROLES}
    columns["yaw_rate"] = np.full(len(drive), 0.000318)
    rows = np.column_stack([columns[role] for role in ROLES]).tolist()
    t = drive.time.tolist()
    for k in range(1, len(t)):
        monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1])
    found = findings(monitor.checks())
    assert [(f.role, f.kind) for f in found] == [("yaw_rate", "stuck")]
    assert "where the steering's steady-state yaw rate varies by 0.18 rad/s" in found[0].evidence


@pytest.mark.parametrize(("change", "expected"), [
    # a newcomer's Hyundai: the yaw rate in rad/s read as deg/s, a_y positive right: the sign
    # pairs never saw a sample whose sides agree, and inspect said 'not judged'
    ({"yaw_rate": 1 / 57.29577951308232, "lateral_acceleration": -1.0},
     [("lateral_acceleration", "sign", -1.0), ("yaw_rate", "gain", 57.29577951308232)]),
    # a_y in g and positive right: one scale fixes both
    ({"lateral_acceleration": -1 / 9.80665}, [("lateral_acceleration", "gain", -9.80665)]),
    ({"yaw_rate": -57.29577951308232}, [("yaw_rate", "gain", -1 / 57.29577951308232)]),
])
def test_a_gain_and_a_sign_wrong_together_are_both_named(
        change: dict[str, float], expected: list[tuple[str, str, float]]) -> None:
    drive = library_drive("track_laps_dry")
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle)
    rows = np.column_stack([drive.column(r) * change.get(r, 1.0) for r in ROLES]).tolist()
    t = drive.time.tolist()
    for k in range(1, len(t)):
        monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1])
    found = findings(monitor.checks())
    assert [(f.role, f.kind) for f in found] == [(r, k) for r, k, _ in expected]
    for finding, (_, _, factor) in zip(found, expected, strict=True):
        assert finding.factor == pytest.approx(factor, rel=0.03), finding


def _yaw_rate_gain_findings(gain: float, track: float, known: bool) -> list[Finding]:
    """The findings on the slow J-turn on snow (too short for the a_y pair) with its yaw rate
    ``gain`` x off and rear wheel speeds of a ``track`` [m] car (given to the monitor if
    ``known``)."""
    drive = library_drive("slow_j_turn_snow")
    monitor = MappingConsistency(vehicle_config_for("slow_j_turn_snow").vehicle,
                                 track_width=track if known else None)
    rows = np.column_stack([drive.column(r) * (gain if r == "yaw_rate" else 1.0)
                            for r in ROLES]).tolist()
    half = (0.5 * track * drive.yaw_rate).tolist()
    t, speed = drive.time.tolist(), drive.vehicle_speed.tolist()
    for k in range(1, len(t)):
        monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1],
                       (speed[k] - half[k], speed[k] + half[k]))
    found = findings(monitor.checks())
    assert [(f.role, f.kind) for f in found] == [("yaw_rate", "gain")], found
    return found


@pytest.mark.parametrize(("known", "track"), [(False, 1.6), (True, 1.6), (False, 1.2),
                                              (False, 2.0), (True, 1.2)])
def test_the_wheel_speeds_alone_tell_a_yaw_rate_off_by_a_unit(known: bool, track: float
                                                              ) -> None:
    """A probe: a yaw rate in deg/s read as rad/s (57x) on the slow J-turn on snow, too short
    for the a_y pair: inspect said 'not judged', though the wheel speeds gave a track of
    0.03 m at correlation 1.00. Their slope (or the track it gives) is now a gain finding.
    A review: with no track given, a 1.2 m car's factor read 43x (told against a 1.6 m
    track), beyond the unit snap; the deg/rad factor that gives a car's track is the one."""
    factor = 57.29577951308232
    found = _yaw_rate_gain_findings(factor, track, known)
    assert found[0].factor == pytest.approx(1.0 / factor, rel=0.1)


@pytest.mark.parametrize("gain", [100.0, 40.0])
def test_a_yaw_rate_off_by_another_factor_is_not_told_as_a_unit(gain: float) -> None:
    """A review's probe: with no track given, a yaw rate 100x or 40x off on a 1.6 m car was
    told as the 57x unit fix (tracks of 0.92 and 2.29 m at that factor). Beyond a car's
    track at the deg/rad gain the factor is the one against a 1.6 m track."""
    found = _yaw_rate_gain_findings(gain, 1.6, known=False)
    assert found[0].factor == pytest.approx(1.0 / gain, rel=0.05)
    assert "told against a 1.6 m track" in found[0].evidence


@pytest.mark.parametrize("known", [False, True])
def test_wheel_speeds_off_never_blame_a_yaw_rate_that_a_y_agrees_with(known: bool) -> None:
    """A review's probe: with yaw rate, a_y, steering and speed all right and the rear wheel
    speeds 3.6x too large (km/h read as m/s), the wheels' slope was a 'yaw_rate gain 3.6'
    finding. The a_y and steering pairs agree with the yaw rate: no finding blames it."""
    drive = library_drive("track_laps_dry").rows(slice(0, 12001))
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle,
                                 track_width=1.6 if known else None)
    rows = np.column_stack([drive.column(r) for r in ROLES]).tolist()
    half = (0.8 * drive.yaw_rate).tolist()
    t, speed = drive.time.tolist(), drive.vehicle_speed.tolist()
    for k in range(1, len(t)):
        monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1],
                       ((speed[k] - half[k]) * 3.6, (speed[k] + half[k]) * 3.6))
    checks = monitor.checks()
    assert checks["wheel_yaw"].verdict != 0 and abs(checks["wheel_yaw"].slope) < 0.3
    assert [f for f in findings(checks) if f.role == "yaw_rate"] == []


def test_wheel_speeds_that_never_differ_are_not_judged_for_that_reason() -> None:
    """Both rear wheels at the speed over 40 s of driving: not judged because the wheels'
    difference does not vary, not for want of driving time (it said "40 s of driving that
    excites it, 10 s needed")."""
    monitor = MappingConsistency(vehicle_config_for("track_laps_dry").vehicle)
    drive = library_drive("track_laps_dry").rows(slice(0, 4001))
    for k in range(1, len(drive.time)):
        u = drive.vehicle_speed[k]
        monitor.update(SensorSample(drive.steering_wheel_angle[k], drive.yaw_rate[k],
                                    drive.lateral_acceleration[k],
                                    drive.longitudinal_acceleration[k], u),
                       drive.time[k] - drive.time[k - 1], (u, u))
    check = monitor.checks()["wheel_yaw"]
    assert check.verdict == 0 and check.time >= 10.0
    assert ("not judged (the rear wheel-speed difference hardly varies over "
            f"{check.time:.0f} s: standard deviation 0, 0.03 needed)") in check.describe()


@pytest.mark.parametrize("kind", ["stuck", "unrelated", "contradiction"])
def test_a_finding_no_factor_fixes_is_not_told_as_one(kind: str) -> None:
    """A newcomer's a_x found unrelated: replay said 'multiply its scale by 1'."""
    from smo_can.cli.common import _scale_fix

    text = _scale_fix("longitudinal_acceleration", kind, 1.0)
    assert "multiply" not in text and "smo-can inspect on" in text
    if kind == "contradiction":  # (inspect's pairs need the corners the fast check does not)
        assert "a capture with corners both ways (10 s of them)" in text
    assert _scale_fix("yaw_rate", "sign", -1.0) == "multiply its scale by -1"
