"""Accuracy on the simulated drives with the default tuning (no per-maneuver retuning).

The bounds pin today's measured figures (``python tools/accuracy_benchmark.py``)
with a margin, so a regression fails; the issue's goals are RMS <= 1.0 deg
and peak <= 2.0 deg of rear slip on each Section 5 maneuver.
"""

import copy
import dataclasses
import math

import numpy as np
import pytest

from conftest import drive, load_tool, robustness_benchmark, score, trace
from smo_can.estimation.plausibility import PlausibilityLimits
from smo_can.estimation.records import Estimator
from smo_can.estimation.registry import ESTIMATORS, make_estimator
from smo_can.estimation.vehicle import GRAVITY, VehicleConfig
from smo_can.io.drive_csv import Drive
from smo_can.scoring.evaluate import OPTIONAL_COLUMNS, run_estimator, score_trace
from smo_can.sim import maneuvers
from smo_can.sim.faults import with_dropout
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for
from smo_can.sim.simulate import simulate

# drive: (rear slip RMS bound, rear slip peak bound) [deg]
SMO_BOUNDS = {
    "lti_step_steer": (0.15, 0.25),  # measured 0.03 / 0.05
    "lti_slalom_and_turn": (0.15, 0.25),  # measured 0.03 / 0.06
    "step_steer": (0.25, 0.35),  # measured 0.14 / 0.22
    "slalom_and_turn": (0.20, 0.35),  # measured 0.09 / 0.22
    "slow_j_turn_snow": (0.45, 1.00),  # measured 0.31 / 0.73 (0.15 / 0.76 with the friction
    # started at 1.0: two errors that cancelled on this seed; seeds 4-7 0.73 -> 0.44 mean)
    "wide_lane_change_low_mu": (0.25, 0.75),  # measured 0.12 / 0.47 (0.17 / 0.79 before)
    "continuous_lane_changes_snow": (0.30, 0.85),  # measured 0.18 / 0.57 (0.21 / 0.78 before)
    "slalom_bank_high_mu": (0.40, 1.30),  # measured 0.27 / 0.99 (0.26 / 0.91 before the
    # take-over: the bias counted twice met the bank's rise in the slalom)
    "bank_straight": (0.15, 0.30),  # measured 0.07 / 0.17 (0.08 / 0.19 before the take-over)
    "brake_in_turn": (0.40, 1.40),  # measured 0.28 / 1.00 (0.57 / 1.75 before the dry-road bias rate)
    "standstill_drive_off_stop": (0.15, 0.30),  # measured 0.03 / 0.10 (0.04 / 0.11 before the
    # yaw-rate offset learned at standstill)
    "circle_to_limit": (0.25, 0.60),  # measured 0.12 / 0.36
    "sensor_offset": (0.35, 0.65),  # measured 0.25 / 0.51 (0.23 / 0.36 before)
    "lane_change_ice": (0.30, 0.90),  # measured 0.15 / 0.55 (0.26 / 1.16 before)
    "slalom_bank_ramp_dry": (0.35, 1.10),  # measured 0.25 / 0.76
    "suv_slow_j_turn_snow": (0.50, 2.40),  # measured 0.36 / 1.95 (0.17 / 1.31 before; seeds
    # 4-7 0.70 -> 0.43 mean)
    "suv_slalom_bank_high_mu": (0.35, 1.10),  # measured 0.23 / 0.85
    "suv_continuous_lane_changes_snow": (0.30, 0.85),  # measured 0.18 / 0.59 (0.21 / 0.76
    # before)
    "track_laps_dry": (0.20, 0.70),  # measured 0.11 / 0.47
    "suv_track_laps_dry": (0.50, 1.40),  # measured 0.38 / 0.97
    "race_laps_dry": (0.35, 1.40),  # measured 0.23 / 0.89
}
DRY_MARGIN_DEG = 0.01
"""How much worse [deg RMS] than the fixed-stiffness observer the SMO may be on a dry drive:
the rounding of equal figures (standstill_drive_off_stop was 0.04 both, 0.03 against 0.04
since the yaw-rate offset is learned at standstill); on every other dry drive but one the SMO
is better (measured 0.08-0.38 against 0.22-4.44)."""
DRY_EXCEPTIONS = {"sensor_offset": 0.1}
"""Dry drives where the SMO is known to be worse, with the allowed margin [deg RMS]
(sensor_offset: 0.25 against 0.17. Its 0.5 m/s^2 a_y offset alone costs 0.17, the 1 deg/s
yaw-rate offset alone 0.08: a_y - u r cannot tell an offset from a road bank, and the model
takes the bias as a bank, which the tires carry, 0.2 deg of rear slip at 0.5 m/s^2; the
fixed-stiffness observer ignores a_y)."""
SECTION5 = [name for name, m in MANEUVERS.items() if m.group == "section5"]


def test_every_drive_has_a_bound() -> None:
    scored = {name for name in MANEUVERS if name != "low_speed_maneuvering"}
    assert scored == set(SMO_BOUNDS)


@pytest.mark.parametrize("name", list(SMO_BOUNDS))
def test_smo_rear_slip_error_within_bounds(name: str) -> None:
    s = score(name, "smo")
    rms_bound, peak_bound = SMO_BOUNDS[name]
    assert s.rear_slip_rms_deg <= rms_bound, s
    assert s.rear_slip_peak_deg <= peak_bound, s
    assert s.scored_fraction > 0.5


@pytest.mark.parametrize("name", SECTION5)
def test_smo_meets_the_rms_goal_and_beats_the_baselines(name: str) -> None:
    smo = score(name, "smo")
    assert smo.rear_slip_rms_deg <= 1.0
    for baseline in ("fw", "linear", "integration"):
        assert smo.rear_slip_rms_deg < score(name, baseline).rear_slip_rms_deg, baseline


def dry(name: str) -> bool:
    """A drive on a dry road all along (the simulator's friction never below 0.9)."""
    mu = drive(name).extra.get("mu")
    return mu is not None and bool(np.min(mu) >= 0.9)


DRY = [name for name in SMO_BOUNDS if not name.startswith("lti_") and dry(name)]


def test_the_library_has_long_dry_drives() -> None:
    assert {"track_laps_dry", "suv_track_laps_dry", "race_laps_dry",
            "slalom_bank_ramp_dry"} <= set(DRY)
    assert len(DRY) >= 10


@pytest.mark.parametrize("name", DRY)
def test_smo_is_never_meaningfully_worse_than_the_fixed_stiffness_observer_on_a_dry_road(
    name: str,
) -> None:
    smo, fixed = score(name, "smo"), score(name, "linear")
    margin = DRY_EXCEPTIONS.get(name, DRY_MARGIN_DEG)
    assert smo.rear_slip_rms_deg <= fixed.rear_slip_rms_deg + margin, (smo, fixed)
    assert smo.body_slip_rms_deg <= fixed.body_slip_rms_deg + margin, (smo, fixed)


@pytest.mark.parametrize(("lateral_offset", "yaw_offset_deg", "rms_bound", "peak_bound"), [
    (-0.5, 1.0, 0.20, 0.35),  # measured 0.13 / 0.27; 0.52 / 1.64 counting the bias twice
    (0.5, -1.0, 0.20, 0.35),  # measured 0.12 / 0.24; 0.23 / 0.72 counting it twice
])
def test_the_residual_bias_is_handed_over_to_the_bank_estimator(
    lateral_offset: float, yaw_offset_deg: float, rms_bound: float, peak_bound: float,
) -> None:
    """sensor_offset with the offsets' signs changed so that their biases in a_y - u r add up
    (-0.85 m/s^2). The residual bias learns it in the first seconds, the bank estimator a
    settle time later: kept, the correction counted it twice (0.23 m/s^2 over), and a dry
    road's friction walked to 0.08 in the next lane change (``EstimatorBase._hand_over_bias``)."""
    scenario = maneuvers.sensor_offset(1)
    scenario = dataclasses.replace(scenario, sensors=dataclasses.replace(
        scenario.sensors, lateral_acceleration_offset=lateral_offset,
        yaw_rate_offset=math.radians(yaw_offset_deg)))
    offset_drive = simulate(scenario)
    smo = make_estimator("smo", vehicle_config_for("sensor_offset"))
    s = score_trace(offset_drive, run_estimator(smo, offset_drive), "smo")
    assert s.rear_slip_rms_deg <= rms_bound and s.rear_slip_peak_deg <= peak_bound, s
    # not walked to the floor and left there (measured 0.54 / 0.70 and 0.47 / 0.79 at the end;
    # the friction starts at 0.6)
    assert smo.front_friction > 0.35 and smo.rear_friction > 0.35  # type: ignore[attr-defined]


def _without_the_dry_road_bias_rate(name: str) -> VehicleConfig:
    config = vehicle_config_for(name)
    return dataclasses.replace(config, observer=dataclasses.replace(
        config.observer, dry_residual_bias_time=0.0))


@pytest.mark.parametrize("name", ["slow_j_turn_snow", "continuous_lane_changes_snow",
                                  "wide_lane_change_low_mu", "lane_change_ice",
                                  "suv_slow_j_turn_snow", "suv_continuous_lane_changes_snow"])
def test_the_dry_road_bias_rate_leaves_a_low_mu_drive_alone(name: str) -> None:
    """A low-mu road (nearly) never shows a dry road's force: the residual bias learns at its
    slow rate there (faster, the first saturation's transient would be learned as a bias: a
    2 s time constant everywhere took the slow J-turn from 0.15 to 0.55 deg RMS). The lane
    changes on snow (mu 0.4) touch the onset, 0.4, for a moment: 1e-5 rad, 0.002 m/s^2."""
    off = run_estimator(make_estimator("smo", _without_the_dry_road_bias_rate(name)), drive(name))
    on = trace(name, "smo")
    difference = np.abs(on.columns["rear_slip_angle"] - off.columns["rear_slip_angle"])
    assert np.max(difference) < math.radians(0.01)
    difference = np.abs(on.columns["lateral_acceleration_bias"]
                        - off.columns["lateral_acceleration_bias"])
    assert np.max(difference) < 0.005  # m/s^2 (measured 0.0017)


@pytest.mark.parametrize(("name", "gain"), [("slalom_bank_ramp_dry", 0.04),
                                            ("brake_in_turn", 0.2)])
def test_the_dry_road_bias_rate_learns_what_a_dry_maneuver_hides(name: str, gain: float) -> None:
    """A bank met in a slalom (0.31 -> 0.25 deg) and braking in a turn (0.57 -> 0.28) with the
    dry road's residual bias rate, against without it (``dry_residual_bias_time`` = 0)."""
    off = run_estimator(make_estimator("smo", _without_the_dry_road_bias_rate(name)), drive(name))
    slow = score_trace(drive(name), off, "smo").rear_slip_rms_deg
    assert score(name, "smo").rear_slip_rms_deg <= slow - gain, slow


@pytest.mark.parametrize("name", ["slalom_bank_high_mu", "slalom_bank_ramp_dry", "track_laps_dry"])
def test_adapted_stiffness_does_not_sweep_the_box_on_a_dry_road(name: str) -> None:
    """The paper's free stiffnesses swept [0.03, 1.5] of nominal every half slalom cycle on
    a dry bank; the saturating-tire model's secant stiffness stays physical."""
    config = vehicle_config_for(name)
    t = trace(name, "smo")
    cornering = np.abs(drive(name).reference["rear_slip_angle"]) > math.radians(1.0)
    for axle in ("front", "rear"):
        nominal = getattr(config.vehicle, f"{axle}_cornering_stiffness")
        ratio = t.columns[f"{axle}_cornering_stiffness"][cornering] / nominal
        assert np.percentile(ratio, 2) > 0.3, axle
        assert np.max(ratio) <= config.stiffness_bounds.max_fraction + 1e-9, axle
        true = drive(name).extra[f"{axle}_secant_cornering_stiffness"][cornering] / nominal
        known = np.isfinite(true)
        assert np.median(np.abs(ratio[known] - true[known])) < 0.35, axle


@pytest.mark.parametrize(("column", "value", "duration"), [
    ("vehicle_speed", 110.0, 0.03),
    ("vehicle_speed", 0.0, 0.03),
    ("yaw_rate", 2.6, 0.02),
    ("lateral_acceleration", 19.0, 0.02),
    ("steering_wheel_angle", 10.0, 0.02),
])
@pytest.mark.parametrize("name", ["slow_j_turn_snow", "slalom_bank_high_mu"])
def test_a_single_impossible_sample_changes_the_estimate_only_for_its_own_ticks(
    name: str, column: str, value: float, duration: float,
) -> None:
    """Issue 9: a 30 ms speed spike to 110 m/s left the J-turn at 4.9 deg RMS, valid."""
    clean = drive(name)
    spiked = copy.deepcopy(clean)
    window = (spiked.time >= 5.0) & (spiked.time < 5.0 + duration)
    getattr(spiked, column)[window] = value
    run = run_estimator(make_estimator("smo", vehicle_config_for(name)), spiked)
    reference = trace(name, "smo")
    newly_invalid = (run.valid < 0.5) & (reference.valid > 0.5)
    # invalid on the spike's own ticks and the few after it that confirm the input is back
    confirm = PlausibilityLimits().confirm_samples
    last = int(np.flatnonzero(window)[-1])
    confirming = np.zeros_like(window)
    confirming[last + 1:last + 1 + confirm] = True
    assert np.all(newly_invalid[window & (reference.valid > 0.5)])
    assert not np.any(newly_invalid & ~window & ~confirming)
    after = spiked.time >= 5.0 + duration
    difference = np.degrees(run.columns["rear_slip_angle"] - reference.columns["rear_slip_angle"])
    assert np.max(np.abs(difference[after])) < 0.15  # measured <= 0.05
    rms = score_trace(spiked, run, "smo").rear_slip_rms_deg
    assert rms <= score(name, "smo").rear_slip_rms_deg + 0.02


@pytest.mark.parametrize("name", list(MANEUVERS))
@pytest.mark.parametrize("estimator", list(ESTIMATORS))
def test_no_estimator_emits_nan_on_any_drive(name: str, estimator: str) -> None:
    t = trace(name, estimator)
    for column, values in t.columns.items():
        if column not in OPTIONAL_COLUMNS:
            assert np.all(np.isfinite(values)), (estimator, name, column)
    if estimator == "smo" and np.any(t.valid > 0.5):
        # every valid SMO estimate carries its bounds and utilization; road friction only
        # while identifiable, and then a physical value
        valid = t.valid > 0.5
        for column in ("rear_slip_angle_bound", "body_slip_angle_bound", "friction_utilization"):
            assert np.all(np.isfinite(t.columns[column][valid])), (name, column)
        assert np.all(t.columns["rear_slip_angle_bound"][valid] > 0.0)
        utilization = t.columns["friction_utilization"][valid]
        assert np.all((utilization >= 0.0) & (utilization <= 1.0))
        friction = t.columns["road_friction"]
        given = friction[np.isfinite(friction)]
        assert np.all((given > 0.0) & (given < 3.0)), name


def test_below_the_operating_speed_nothing_is_valid() -> None:
    for estimator in ESTIMATORS:
        assert not np.any(trace("low_speed_maneuvering", estimator).valid)


def test_fw_underestimates_the_slow_j_turn_like_the_paper() -> None:
    """Paper: F&W underestimates the rear slip by ~50% (7 of 15 deg) at the drift's peak.

    Here (measured) it reaches 74% of the true peak: a clear underestimate, less deep.
    """
    d = drive("slow_j_turn_snow")
    window = (d.time > 9.0) & (d.time < 13.0)
    true = np.degrees(d.reference["rear_slip_angle"][window])
    fw = np.degrees(trace("slow_j_turn_snow", "fw").columns["rear_slip_angle"][window])
    smo = np.degrees(trace("slow_j_turn_snow", "smo").columns["rear_slip_angle"][window])
    peak = int(np.argmax(np.abs(true)))
    assert abs(true[peak]) > 12.0
    assert abs(fw[peak]) < 0.8 * abs(true[peak])
    assert abs(smo[peak] - true[peak]) < 1.5


@pytest.mark.parametrize("name", ["slalom_bank_high_mu", "bank_straight"])
def test_fw_suffers_on_the_bank_and_the_smo_does_not(name: str) -> None:
    assert score(name, "fw").rear_slip_rms_deg > 1.5 * score(name, "smo").rear_slip_rms_deg


def test_bias_estimate_follows_the_bank_on_a_straight_road() -> None:
    assert score("bank_straight", "smo").bias_rms < 0.2  # measured 0.15 m/s^2


def test_roll_gradient_in_the_vehicle_toml_removes_the_accelerometers_roll_pick_up() -> None:
    """Body roll (4 deg/g) tilts a body-mounted accelerometer: a_y reads ~7% high.

    Measured on the slow J-turn: 0.55 deg RMS rear slip error uncompensated,
    0.33 deg with ``roll_gradient`` in the vehicle TOML (0.31 without roll at all; 0.62, 0.19
    and 0.15 with the friction started at 1.0).
    """
    gradient = math.radians(4.0) / GRAVITY
    scenario = maneuvers.slow_j_turn_snow(1)
    scenario = dataclasses.replace(
        scenario, vehicle=dataclasses.replace(scenario.vehicle, roll_gradient=gradient))
    rolled = simulate(scenario)
    plain = drive("slow_j_turn_snow")
    steady = rolled.time < 3.0  # straight and steady: the same car, the same sensors
    cornering = np.abs(plain.extra["true_lateral_acceleration"]) > 1.5
    assert np.allclose(rolled.lateral_acceleration[steady], plain.lateral_acceleration[steady],
                       atol=0.05)
    gain = np.median(rolled.lateral_acceleration[cornering] / plain.lateral_acceleration[cornering])
    assert gain == pytest.approx(1.0 + GRAVITY * gradient, abs=0.02)
    config = vehicle_config_for("slow_j_turn_snow")
    compensated = dataclasses.replace(
        config, vehicle=dataclasses.replace(config.vehicle, roll_gradient=gradient))
    rms = {}
    for estimator in ("smo", "fw"):  # the correction is shared by every estimator
        for name, vehicle in (("without", config), ("with", compensated)):
            run = run_estimator(make_estimator(estimator, vehicle), rolled)
            rms[estimator, name] = score_trace(rolled, run, estimator).rear_slip_rms_deg
        assert rms[estimator, "with"] < rms[estimator, "without"], estimator
    assert rms["smo", "with"] < 0.7 * rms["smo", "without"]
    assert rms["smo", "with"] < score("slow_j_turn_snow", "smo").rear_slip_rms_deg + 0.05


@pytest.mark.parametrize(("name", "every", "rms_bound"), [
    ("slow_j_turn_snow", 5, 0.90),  # 20 Hz, measured 0.71
    ("continuous_lane_changes_snow", 10, 0.40),  # 10 Hz, measured 0.23
])
def test_low_rate_drives_are_integrated_in_substeps(name: str, every: int, rms_bound: float) -> None:
    sparse = drive(name).rows(slice(None, None, every))
    run = run_estimator(make_estimator("smo", vehicle_config_for(name)), sparse)
    scored = score_trace(sparse, run, "smo")
    assert scored.rear_slip_rms_deg < rms_bound
    # a 10 Hz row stamped 0.1 s + jitter apart is a long row, not a dropout
    assert scored.scored_fraction == pytest.approx(score(name, "smo").scored_fraction, abs=0.02)


def test_accelerometer_position_in_the_vehicle_toml_removes_its_lever_arm() -> None:
    """0.5 m ahead of the CG the accelerometer reads a_y + 0.5 r_dot.

    Measured (J-turn, continuous lane changes): 0.40 / 0.45 deg RMS rear slip error
    uncompensated, 0.28 / 0.25 with ``accelerometer_x`` (0.27 / 0.24 at the CG).
    """
    for name in ("slow_j_turn_snow", "continuous_lane_changes_snow"):
        scenario = getattr(maneuvers, name)(1)
        moved = simulate(dataclasses.replace(
            scenario, vehicle=dataclasses.replace(scenario.vehicle, accelerometer_x=0.5)))
        config = vehicle_config_for(name)
        told = dataclasses.replace(
            config, vehicle=dataclasses.replace(config.vehicle, accelerometer_x=0.5))
        rms = {label: score_trace(moved, run_estimator(make_estimator("smo", c), moved),
                                  "smo").rear_slip_rms_deg
               for label, c in (("without", config), ("with", told))}
        assert rms["with"] < 0.8 * rms["without"], name
        assert rms["with"] < score(name, "smo").rear_slip_rms_deg + 0.1, name


def robustness_score(name: str, variant: str, estimator: str) -> tuple[float, float]:
    """A robustness benchmark cell: rear slip (RMS, peak) [deg], as the benchmark prints it."""
    rms, peak = robustness_benchmark().score((name, variant, estimator, False)).split("/")
    return float(rms), float(peak)


@pytest.mark.parametrize(("name", "variant", "rms_bound", "peak_bound"), [
    # measured on seed 1 (and the mean RMS of seeds 1-5, with the friction started at 0.6 /
    # at 1.0 before: seed 1 was the lucky one)
    ("slow_j_turn_snow", "tire stiffness kept on low mu", 0.60, 1.60),  # 0.48 / 1.22 (0.44 / 0.50)
    ("slow_j_turn_snow", "tire stiffness -33% at mu 0.35", 0.40, 1.40),  # 0.27 / 0.95 (0.54 / 0.77)
    ("wide_lane_change_low_mu", "tire stiffness kept on low mu", 0.25, 0.80),  # 0.13 / 0.51
    ("wide_lane_change_low_mu", "tire stiffness -33% at mu 0.35", 0.25, 0.80),  # 0.12 / 0.46
    ("suv_slow_j_turn_snow", "tire stiffness kept on low mu", 0.60, 1.70),  # 0.48 / 1.31 (0.45 / 0.54)
    ("suv_slow_j_turn_snow", "tire stiffness -33% at mu 0.35", 0.45, 2.00),  # 0.30 / 1.58 (0.53 / 0.78)
])
def test_low_mu_tracking_holds_whether_the_tire_keeps_its_stiffness_on_snow_or_not(
    name: str, variant: str, rms_bound: float, peak_bound: float
) -> None:
    """An unseen tire model may keep its cornering stiffness on a low-mu road (Magic Formula's
    friction scaling) or lose more of it than the library's tires (23% at mu 0.35): the same
    maneuvers on those tires (the robustness benchmark's rows, its own scoring) stay tracked,
    10-35x better than the fixed-stiffness observer (5.3-6.1 deg RMS on the J-turns, 2.2 on
    the wide lane change)."""
    rms, peak = robustness_score(name, variant, "smo")
    assert rms <= rms_bound and peak <= peak_bound, (rms, peak)
    fixed = robustness_score(name, variant, "linear")[0]
    assert rms < 0.2 * fixed, fixed


def test_the_race_car_on_less_grippy_tires_loses_accuracy_within_a_bound() -> None:
    """The race car's 0.23 deg owes to the friction cap matching the library's slicks
    (docs/accuracy.md, "The race car's friction"): on tires of 10% less grip (robustness row
    ``tire grip x0.9``) measured 0.66 / 2.37 deg (the fixed-stiffness observer 2.59). Pins
    both the known loss (above 0.45 deg: the row really changes the tires) and its size."""
    rms, peak = robustness_score("race_laps_dry", "tire grip x0.9", "smo")
    assert 0.45 < rms <= 0.85 and peak <= 3.0, (rms, peak)


def test_a_larger_yaw_rate_offset_costs_the_dry_track_little() -> None:
    """0.5 deg/s of yaw rate offset instead of the library's 0.15: a bias of u times it in
    v_dot_m that changes with every change of speed (robustness row). Measured 0.20 / 0.65
    (0.11 / 0.45 with 0.15 deg/s); the fixed-stiffness observer 0.64."""
    drive = ("track_laps_dry", "yaw rate offset 0.5 deg/s")
    rms, peak = robustness_score(*drive, "smo")
    assert rms <= 0.30 and peak <= 1.0, (rms, peak)
    assert rms < 0.5 * robustness_score(*drive, "linear")[0]


@pytest.mark.parametrize("name", ["continuous_lane_changes_snow", "track_laps_dry"])
def test_a_dropout_is_flagged_until_the_estimate_has_settled_again(name: str) -> None:
    """0.5 s of lost frames in a drift: the held state is wrong by up to 16 deg; integrating
    across the gap left the whole drive at 3.6 deg RMS, valid. Now the estimate restarts
    from the held state and stays invalid until it has run 0.5 s in uninterrupted linear handling."""
    clean = drive(name)
    lossy = with_dropout(clean, 5.0, 0.5)
    run = run_estimator(make_estimator("smo", vehicle_config_for(name)), lossy)
    first_after = int(np.argmax(lossy.time > 5.0))
    assert lossy.time[first_after] - lossy.time[first_after - 1] > 0.4
    assert run.valid[first_after] == 0.0
    assert score_trace(lossy, run, "smo").rear_slip_rms_deg < score(name, "smo").rear_slip_rms_deg + 0.15


def test_the_accelerometer_gain_error_is_learned_on_a_track() -> None:
    """A 5% a_y gain error (roll pick-up, sensitivity) left and right: without the gain learner
    the adaptation integrated it in every corner (measured 0.87 deg RMS, 0.79 with it)."""
    clean = drive("track_laps_dry")
    high = copy.deepcopy(clean)
    high.lateral_acceleration = high.lateral_acceleration + 0.05 * clean.extra[
        "true_lateral_acceleration"]
    learned, unlearned, observer = _smo_with_and_without(
        high, vehicle_config_for("track_laps_dry"), accelerometer_gain_time=0.0)
    assert learned < unlearned - 0.05
    assert 0.02 < observer.accelerometer_gain_error < 0.08  # type: ignore[attr-defined]


def _smo_with_and_without(
    drive_: Drive, config: VehicleConfig, **observer_keys: float
) -> tuple[float, float, Estimator]:
    """Rear slip RMS [deg] of the SMO on ``drive_`` with ``config`` and with these [observer]
    keys replaced, and the first run's observer (its learned values)."""
    observer = make_estimator("smo", config)
    changed = dataclasses.replace(config, observer=dataclasses.replace(
        config.observer, **observer_keys))
    with_config = score_trace(drive_, run_estimator(observer, drive_), "smo").rear_slip_rms_deg
    without = score_trace(drive_, run_estimator(make_estimator("smo", changed), drive_),
                          "smo").rear_slip_rms_deg
    return with_config, without, observer


def test_a_steady_accelerometer_error_does_not_walk_the_linear_stiffness_on_a_dry_track() -> None:
    """a_y 3% low in every corner: z settles at the offset / lambda, which walked k to its floor
    in each long corner (measured 1.15 deg RMS with neither the dead zone nor the grip scaling,
    0.27 with the dead zone, 0.11 with both; the fixed-stiffness observer, which does not use
    a_y, 0.64)."""
    clean = drive("track_laps_dry")
    low = copy.deepcopy(clean)
    low.lateral_acceleration = 0.97 * clean.lateral_acceleration
    # without: the plain sign law, neither the dead zone nor the grip scaling
    guarded, unguarded, _ = _smo_with_and_without(
        low, vehicle_config_for("track_laps_dry"), linear_stiffness_dead_zone=0.0,
        linear_stiffness_grip_exponent=0.0)
    assert guarded < 0.25
    assert unguarded > guarded + 0.6


@pytest.mark.parametrize(("variant", "bound"), [("left-turn offset", 0.45), ("a_y x1.05", 0.55)])
def test_the_race_car_s_linear_stiffness_is_not_walked_near_the_limit(
    variant: str, bound: float
) -> None:
    """The race car at 1.25 g with a_y 0.3 m/s^2 high in left-hand corners (as the measured
    drive showed) or 5% high: near the limit the force is set by mu, and k, learned at the full
    rate there, walked to its top (measured 1.09 / 1.39 deg RMS without the grip scaling, 0.27 /
    0.35 with it; fixed stiffness 1.71)."""
    clean = drive("race_laps_dry")
    wrong = copy.deepcopy(clean)
    true_ay = clean.extra["true_lateral_acceleration"]
    if variant == "left-turn offset":
        wrong.lateral_acceleration = clean.lateral_acceleration + 0.3 * np.clip(
            true_ay / 8.0, 0.0, 1.0)
    else:
        wrong.lateral_acceleration = 1.05 * clean.lateral_acceleration
    scaled, unscaled, observer = _smo_with_and_without(
        wrong, vehicle_config_for("race_laps_dry"), linear_stiffness_grip_exponent=0.0)
    assert scaled < bound
    assert unscaled > scaled + 0.5
    for factor in (observer.front_stiffness_factor, observer.rear_stiffness_factor):  # type: ignore[attr-defined]
        assert 0.8 < factor < 1.3  # the true linear-range stiffness is the TOML's


def test_the_race_car_s_linear_stiffness_holds_with_another_noise_seed() -> None:
    """Noise seed 2 of the race car: k walked to its top in the second lap's 1.25 g corners
    without the grip scaling (measured 0.69 deg RMS; 0.27 with it, 0.23 on seed 1)."""
    scaled, unscaled, _ = _smo_with_and_without(
        make_drive("race_laps_dry", seed=2), vehicle_config_for("race_laps_dry"),
        linear_stiffness_grip_exponent=0.0)
    assert scaled < 0.40
    assert unscaled > scaled + 0.25


def test_a_vehicle_toml_too_stiff_by_40_percent_is_learned_on_a_dry_track() -> None:
    """True stiffness 0.71 of the TOML's (the measured drive's secant 0.65-0.75): k learns it (0.76)
    from the corners' entries and exits instead of being walked up by the steady residual in
    between (measured 0.29 deg RMS, 0.96 without the dead zone; fixed stiffness 1.11)."""
    track = drive("track_laps_dry")
    config = vehicle_config_for("track_laps_dry")
    stiff = dataclasses.replace(config, vehicle=dataclasses.replace(
        config.vehicle, front_cornering_stiffness=1.4 * config.vehicle.front_cornering_stiffness,
        rear_cornering_stiffness=1.4 * config.vehicle.rear_cornering_stiffness))
    observer = make_estimator("smo", stiff)
    smo = score_trace(track, run_estimator(observer, track), "smo").rear_slip_rms_deg
    fixed = score_trace(track, run_estimator(make_estimator("linear", stiff), track),
                        "linear").rear_slip_rms_deg
    assert smo < 0.45
    assert smo < 0.5 * fixed
    assert 0.62 < observer.front_stiffness_factor < 0.85  # type: ignore[attr-defined]  # 0.71 true


@pytest.mark.parametrize(("name", "p90_bound"), [("track_laps_dry", 0.17), ("suv_track_laps_dry", 0.30)])
def test_adapted_stiffness_follows_the_true_secant_in_a_dry_track_s_corners(
    name: str, p90_bound: float
) -> None:
    """|adapted / true secant - 1| where |rear slip| > 1 deg (tools/stiffness_figure.py):
    measured p90 0.11 / 0.13 (front / rear) on the sedan's track (0.20 / 0.24 before the linear
    stiffness's dead zone), 0.21 / 0.24 on the SUV's."""
    stiffness_errors = load_tool("stiffness_figure").stiffness_errors
    cornering = np.abs(drive(name).reference["rear_slip_angle"]) > math.radians(1.0)
    for axle in ("front", "rear"):
        median, p90 = stiffness_errors(drive(name).extra, trace(name, "smo"), cornering, axle)
        assert p90 < p90_bound, axle
        assert median < p90_bound / 1.5, axle
