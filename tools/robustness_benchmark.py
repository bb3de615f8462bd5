"""Robustness of the default tuning: the same drives with a wrong vehicle TOML or sample rate.

For drives you do not have (other cars, other simulators, measured data) the vehicle TOML
is never exact. This scores the SMO's rear slip angle (RMS / peak [deg]) with the nominal
stiffness scaled, front/rear mismatched, mass and inertia off, the yaw inertia alone 30% off
(what an estimate from mass and wheelbase may miss by), and at 50 Hz instead of
100 Hz, with another noise seed, and with 4 deg/g of body roll seen by the
accelerometer and with the accelerometer 0.5 m ahead of the CG (the vehicle TOML
without and with its ``roll_gradient`` / ``accelerometer_x``), and with sensor gain
errors (speed 2% high, a_y 3% low or 5% high, a_y 0.3 m/s^2 high in left turns only),
with the yaw rate's offset 0.5 deg/s instead of 0.15 (the v_dot_m bias then changes with
speed: u times it), with simulated tires whose cornering stiffness does not drop on a low-mu
road (friction scaled as Magic Formula's lambda_mu does) or drops by a third at mu 0.35 (the
library's: 23%), with tires of 10% less or more grip (the same stiffness),
with a_y or the yaw rate 20 ms behind the other (two clusters, or frames of other phases),
and with single impossible input samples (spikes at
the top of the DBC's ranges, valid frames otherwise) and a 0.5 s gap of lost frames, all
at 5 s (``smo_can.sim.faults``). Each row is printed as soon as all its drives are scored.

Usage: python tools/robustness_benchmark.py [--estimator smo] [--jobs 2]
           [--drives a,b] [--variants "nominal,dropout 0.5 s"] [--trust]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from smo_can.estimation.registry import ESTIMATORS, make_estimator
from smo_can.estimation.vehicle import GRAVITY, VehicleConfig
from smo_can.io.drive_csv import Drive
from smo_can.scoring.evaluate import run_estimator, score_trace
from smo_can.scoring.trust import score_trust
from smo_can.sim import faults, maneuvers
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.sim.simulate import simulate

DRIVES = ("slow_j_turn_snow", "wide_lane_change_low_mu", "continuous_lane_changes_snow",
          "slalom_bank_high_mu", "brake_in_turn", "circle_to_limit", "suv_slow_j_turn_snow",
          "track_laps_dry", "suv_track_laps_dry", "race_laps_dry", "slalom_bank_ramp_dry")
VARIANTS: dict[str, dict[str, float]] = {
    "nominal": {},
    "stiffness x0.7": {"front_cornering_stiffness": 0.7, "rear_cornering_stiffness": 0.7},
    "stiffness x1.4": {"front_cornering_stiffness": 1.4, "rear_cornering_stiffness": 1.4},
    "cf x0.7, cr x1.3": {"front_cornering_stiffness": 0.7, "rear_cornering_stiffness": 1.3},
    "mass, inertia x1.15": {"mass": 1.15, "yaw_inertia": 1.15},
    "yaw inertia x0.7": {"yaw_inertia": 0.7},
    "yaw inertia x1.3": {"yaw_inertia": 1.3},
    "50 Hz rows": {},
    "noise seed 2": {},
    "roll 4 deg/g": {},
    "roll 4 deg/g in TOML": {},
    "a_y sensor 0.5 m ahead": {},
    "0.5 m ahead in TOML": {},
    "speed x1.02": {},
    "a_y gain x0.97": {},
    "a_y gain x1.05": {},
    "a_y +0.3 m/s^2 in left turns": {},
    "a_y 20 ms late": {},
    "yaw rate 20 ms late": {},
    "speed spike 110 m/s 30 ms": {},
    "yaw-rate spike 2.6 rad/s 20 ms": {},
    "a_y spike 29 m/s^2 20 ms": {},
    "steering spike 13 rad 20 ms": {},
    "dropout 0.5 s": {},
    "tire stiffness kept on low mu": {},
    "tire stiffness -33% at mu 0.35": {},
    "yaw rate offset 0.5 deg/s": {},
    "tire grip x0.9": {},
    "tire grip x1.1": {},
}
FAULT_TIME = 5.0
"""Start of the spikes and the dropout [s]."""
SPIKES = {
    "speed spike 110 m/s 30 ms": ("vehicle_speed", 0.03, 110.0),
    "yaw-rate spike 2.6 rad/s 20 ms": ("yaw_rate", 0.02, 2.6),
    "a_y spike 29 m/s^2 20 ms": ("lateral_acceleration", 0.02, 29.0),
    "steering spike 13 rad 20 ms": ("steering_wheel_angle", 0.02, 13.0),
}
"""Spike variants: (column, duration [s], value [SI]), each inside its DBC signal's range."""
DROPOUTS = {"dropout 0.5 s": 0.5}
"""Dropout variants: rows lost for this long [s]."""
SENSOR_GAINS = {"speed x1.02": ("vehicle_speed", 1.02), "a_y gain x0.97": ("lateral_acceleration", 0.97),
                "a_y gain x1.05": ("lateral_acceleration", 1.05)}
"""Gain-error variants: a 2% tire rolling radius error, a 3% accelerometer sensitivity error,
a 5% high one (uncompensated roll pick-up)."""
SENSOR_DELAYS = {"a_y 20 ms late": ("lateral_acceleration", 0.02),
                 "yaw rate 20 ms late": ("yaw_rate", 0.02)}
"""Delay variants: (column, delay [s]); v_dot_m = a_y - u r takes the misalignment's
d(u r)/dt x delay at every corner's entry and exit."""
LEFT_TURN_OFFSET = {"a_y +0.3 m/s^2 in left turns": 0.3}
"""a_y reading this much [m/s^2] high in left-hand turns only (from 8 m/s^2 on, ramped in from
0), as a measured track drive showed against its reference."""
ROLL_GRADIENT = math.radians(4.0) / GRAVITY
"""Body roll of the rolled variants [rad/(m/s^2)]: 4 deg/g, a typical sedan."""
ACCELEROMETER_X = 0.5
"""Accelerometer position of the moved variants [m ahead of the CG]."""
LOW_MU_STIFFNESS_LOSS = {"tire stiffness kept on low mu": 0.0,
                         "tire stiffness -33% at mu 0.35": 0.5}
"""Tire variants: the simulated tires' ``low_mu_stiffness_factor`` (the share of cornering
stiffness lost from mu 1 to mu 0; the library's tires lose 0.35, 23% at mu 0.35). Whether an
unseen tire model loses stiffness on snow is not known; the observer assumes nothing."""
TIRE_GRIP = {"tire grip x0.9": 0.9, "tire grip x1.1": 1.1}
"""Grip variants: the simulated tires' ``grip`` scaled (their friction on the road, with the same
linear-range stiffness, so the same vehicle TOML). The race car's slicks at x0.9 (1.71) corner
at 1.25 g / 1.71 = 73% of their friction at the nominal load instead of 66% (the loaded
tires more): how much the race car's accuracy owes to the
observer's friction cap matching its tires (docs/accuracy.md, "The race car's friction")."""
YAW_RATE_OFFSET = {"yaw rate offset 0.5 deg/s": math.radians(0.5)}
"""Offset variants: the simulated yaw rate sensor's constant offset [rad/s] (library: 0.15
deg/s). An ESC compensates its yaw rate at standstill; a bias of u times the offset in
v_dot_m = a_y - u r follows every change of speed, which the bias learners must track."""
MOUNTING = {"roll 4 deg/g": "roll_gradient", "roll 4 deg/g in TOML": "roll_gradient",
            "a_y sensor 0.5 m ahead": "accelerometer_x", "0.5 m ahead in TOML": "accelerometer_x"}
"""Variants simulated with a mounting effect, by the vehicle key that describes it."""
MOUNTING_VALUES = {"roll_gradient": ROLL_GRADIENT, "accelerometer_x": ACCELEROMETER_X}
"""The simulated (and, for the "in TOML" variants, declared) value of each mounting key."""


@functools.cache
def _drive(name: str, seed: int) -> Drive:
    """A library drive, simulated once per worker process (never mutated)."""
    return make_drive(name, seed=seed)


@functools.cache
def _simulated(name: str, variant: str) -> Drive:
    """The variant's drive: the library's, or the same maneuver (seed 1) on another car: the
    accelerometer mounted otherwise, another yaw rate offset, other tires (simulated once per
    worker process)."""
    if not any(variant in table for table in (MOUNTING, YAW_RATE_OFFSET, LOW_MU_STIFFNESS_LOSS,
                                              TIRE_GRIP)):
        return _drive(name, 2 if variant == "noise seed 2" else 1)
    scenario = getattr(maneuvers, name)(1)
    vehicle = scenario.vehicle
    if variant in MOUNTING:
        mounting = MOUNTING[variant]
        vehicle = dataclasses.replace(vehicle, **{mounting: MOUNTING_VALUES[mounting]})
    elif variant in YAW_RATE_OFFSET:
        scenario = dataclasses.replace(scenario, sensors=dataclasses.replace(
            scenario.sensors, yaw_rate_offset=YAW_RATE_OFFSET[variant]))
    elif variant in TIRE_GRIP:  # (each tire's own grip scaled)
        factor = TIRE_GRIP[variant]
        vehicle = dataclasses.replace(
            vehicle, front_tire=dataclasses.replace(vehicle.front_tire,
                                                    grip=factor * vehicle.front_tire.grip),
            rear_tire=dataclasses.replace(vehicle.rear_tire, grip=factor * vehicle.rear_tire.grip))
    else:
        vehicle = vehicle.with_tires(low_mu_stiffness_factor=LOW_MU_STIFFNESS_LOSS[variant])
    return simulate(dataclasses.replace(scenario, vehicle=vehicle))


def variant_case(name: str, variant: str) -> tuple[Drive, VehicleConfig]:
    """The variant's drive and the vehicle TOML the estimator is given for it."""
    drive = _simulated(name, variant)
    if variant == "50 Hz rows":
        drive = drive.rows(slice(None, None, 2))
    if variant in SENSOR_GAINS:
        column, gain = SENSOR_GAINS[variant]
        drive = dataclasses.replace(drive, **{column: gain * getattr(drive, column)})
    if variant in SENSOR_DELAYS:
        column, delay = SENSOR_DELAYS[variant]
        drive = faults.with_delay(drive, column, delay)
    if variant in LEFT_TURN_OFFSET:
        share = np.clip(drive.extra["true_lateral_acceleration"] / 8.0, 0.0, 1.0)
        drive = dataclasses.replace(drive, lateral_acceleration=drive.lateral_acceleration
                                    + LEFT_TURN_OFFSET[variant] * share)
    if variant in SPIKES:
        column, duration, spike = SPIKES[variant]
        drive = faults.with_spike(drive, column, FAULT_TIME, duration, spike)
    if variant in DROPOUTS:
        drive = faults.with_dropout(drive, FAULT_TIME, DROPOUTS[variant])
    config = vehicle_config_for(name)
    factors = VARIANTS[variant]
    vehicle = dataclasses.replace(
        config.vehicle, **{k: getattr(config.vehicle, k) * f for k, f in factors.items()})
    mounting = MOUNTING.get(variant)
    if mounting is not None and variant.endswith("in TOML"):
        vehicle = dataclasses.replace(vehicle, **{mounting: MOUNTING_VALUES[mounting]})
    return drive, dataclasses.replace(config, vehicle=vehicle)


def score(job: tuple[str, str, str, bool]) -> str:
    """One cell: rear slip RMS/peak [deg]; with ``trust`` (the job's last item) the rear
    bound's coverage [%] / non-vacuity ratio instead."""
    name, variant, estimator, trust = job
    drive, config = variant_case(name, variant)
    trace = run_estimator(make_estimator(estimator, config), drive)
    if trust:
        rear = score_trust(drive, trace).rear
        return f"{100.0 * rear.coverage:.1f}/{rear.non_vacuity:.2f}"
    s = score_trace(drive, trace, estimator)
    return f"{s.rear_slip_rms_deg:.2f}/{s.rear_slip_peak_deg:.2f}"


def _pick(given: str, known: Sequence[str], what: str) -> list[str]:
    """The items of a comma-separated option ("all": every known one), checked."""
    if given == "all":
        return list(known)
    picked = [item.strip() for item in given.split(",") if item.strip()]
    unknown = [item for item in picked if item not in known]
    if unknown:
        raise SystemExit(f"unknown {what}: {', '.join(unknown)}; expected: {', '.join(known)}")
    return picked


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """The module docstring as written, and every option's default."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=_Formatter)
    parser.add_argument("--estimator", default="smo", choices=list(ESTIMATORS),
                        help="the estimator to score")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    parser.add_argument("--drives", default="all", help="comma-separated drives of: "
                        f"{', '.join(DRIVES)}")
    parser.add_argument("--variants", default="all",
                        help="comma-separated variants (the rows; see above)")
    parser.add_argument("--trust", action="store_true",
                        help="score the rear slip bound instead: coverage [%%] / non-vacuity "
                             "ratio (mean bound / (2.5 RMS + 0.15 deg), <= 1 passes)")
    args = parser.parse_args()
    drives = _pick(args.drives, DRIVES, "drive(s)")
    variants = _pick(args.variants, list(VARIANTS), "variant(s)")
    jobs = [(name, variant, args.estimator, args.trust) for variant in variants
            for name in drives]
    width = max(len(v) for v in variants)
    columns = [max(len(name), 11) + 2 for name in drives]  # whole names (RMS/peak is 11 wide)
    print(f"{args.estimator} rear slip bound coverage [%]/non-vacuity ratio" if args.trust
          else f"{args.estimator} rear slip RMS/peak [deg]", flush=True)
    print(" " * width + "".join(f"{name:>{w}}" for name, w in zip(drives, columns, strict=True)),
          flush=True)
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = pool.map(score, jobs)  # in order, each as soon as it is done
        for variant in variants:
            row = [next(results) for _ in drives]
            print(f"{variant:<{width}}" + "".join(
                f"{cell:>{w}}" for cell, w in zip(row, columns, strict=True)), flush=True)


if __name__ == "__main__":
    main()
