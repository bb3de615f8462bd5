"""Robustness of the default tuning: the same drives with a wrong vehicle TOML or sample rate.

For drives you do not have (other cars, other simulators, measured data) the vehicle TOML
is never exact. This scores the SMO's rear slip angle (RMS / peak [deg]) with the nominal
stiffness scaled, front/rear mismatched, mass and inertia off, and at 50 Hz instead of
100 Hz, with another noise seed, and with 4 deg/g of body roll seen by the
accelerometer and with the accelerometer 0.5 m ahead of the CG (the vehicle TOML
without and with its ``roll_gradient`` / ``accelerometer_x``), and with sensor gain
errors (speed 2% high, a_y 3% low).

Usage: python tools/robustness_benchmark.py [--estimator smo] [--jobs 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from concurrent.futures import ProcessPoolExecutor

from smo_can.estimators import ESTIMATORS, make_estimator
from smo_can.evaluate import run_estimator, score_trace
from smo_can.sim import maneuvers
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.sim.simulate import simulate
from smo_can.vehicle import GRAVITY

DRIVES = ("slow_j_turn_snow", "wide_lane_change_low_mu", "continuous_lane_changes_snow",
          "slalom_bank_high_mu", "brake_in_turn", "circle_to_limit", "suv_slow_j_turn_snow")
VARIANTS: dict[str, dict[str, float]] = {
    "nominal": {},
    "stiffness x0.7": {"front_cornering_stiffness": 0.7, "rear_cornering_stiffness": 0.7},
    "stiffness x1.4": {"front_cornering_stiffness": 1.4, "rear_cornering_stiffness": 1.4},
    "cf x0.7, cr x1.3": {"front_cornering_stiffness": 0.7, "rear_cornering_stiffness": 1.3},
    "mass, inertia x1.15": {"mass": 1.15, "yaw_inertia": 1.15},
    "50 Hz rows": {},
    "noise seed 2": {},
    "roll 4 deg/g": {},
    "roll 4 deg/g in TOML": {},
    "a_y sensor 0.5 m ahead": {},
    "0.5 m ahead in TOML": {},
    "speed x1.02": {},
    "a_y gain x0.97": {},
}
SENSOR_GAINS = {"speed x1.02": ("vehicle_speed", 1.02), "a_y gain x0.97": ("lateral_acceleration", 0.97)}
"""Gain-error variants: a 2% tire rolling radius error, a 3% accelerometer sensitivity error."""
ROLL_GRADIENT = math.radians(4.0) / GRAVITY
"""Body roll of the rolled variants [rad/(m/s^2)]: 4 deg/g, a typical sedan."""
ACCELEROMETER_X = 0.5
"""Accelerometer position of the moved variants [m ahead of the CG]."""
MOUNTING = {"roll 4 deg/g": "roll_gradient", "roll 4 deg/g in TOML": "roll_gradient",
            "a_y sensor 0.5 m ahead": "accelerometer_x", "0.5 m ahead in TOML": "accelerometer_x"}
"""Variants simulated with a mounting effect, by the vehicle key that describes it."""


def score(job: tuple[str, str, str]) -> str:
    name, variant, estimator = job
    mounting = MOUNTING.get(variant)
    value = ROLL_GRADIENT if mounting == "roll_gradient" else ACCELEROMETER_X
    if mounting is not None:  # the same maneuver with the accelerometer mounted otherwise
        scenario = getattr(maneuvers, name)(1)
        drive = simulate(dataclasses.replace(scenario, vehicle=dataclasses.replace(
            scenario.vehicle, **{mounting: value})))
    else:
        drive = make_drive(name, seed=2 if variant == "noise seed 2" else 1)
    if variant == "50 Hz rows":
        drive = drive.rows(slice(None, None, 2))
    if variant in SENSOR_GAINS:
        column, gain = SENSOR_GAINS[variant]
        setattr(drive, column, gain * getattr(drive, column))
    config = vehicle_config_for(name)
    factors = VARIANTS[variant]
    vehicle = dataclasses.replace(
        config.vehicle, **{k: getattr(config.vehicle, k) * f for k, f in factors.items()})
    if mounting is not None and variant.endswith("in TOML"):
        vehicle = dataclasses.replace(vehicle, **{mounting: value})
    config = dataclasses.replace(config, vehicle=vehicle)
    s = score_trace(drive, run_estimator(make_estimator(estimator, config), drive), estimator)
    return f"{s.rear_slip_rms_deg:.2f}/{s.rear_slip_peak_deg:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--estimator", default="smo", choices=list(ESTIMATORS))
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    jobs = [(name, variant, args.estimator) for variant in VARIANTS for name in DRIVES]
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        results = list(pool.map(score, jobs))
    width = max(len(v) for v in VARIANTS)
    print(f"{args.estimator} rear slip RMS/peak [deg]")
    print(" " * width + "".join(f"{name[:16]:>18}" for name in DRIVES))
    for i, variant in enumerate(VARIANTS):
        row = results[i * len(DRIVES):(i + 1) * len(DRIVES)]
        print(f"{variant:<{width}}" + "".join(f"{cell:>18}" for cell in row))


if __name__ == "__main__":
    main()
