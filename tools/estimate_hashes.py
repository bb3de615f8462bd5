"""Hash of every estimate of the SMO over every library maneuver (a check, not a test).

A change meant to be bit for bit (a faster hot path, a refactor) must leave every line of
this output as it was: run it on both trees and diff. Each maneuver is run clean with seed 1,
then with a 30 ms speed spike to 110 m/s at row 300 and a yaw-rate spike to 2.6 rad/s at
row 700 (the plausibility's slow path); two dry drives also with the paper's free secant
stiffnesses, and three drives with the tunings that take the step's other branches
(TUNING_VARIANTS). A hash covers every field of every estimate (``repr``: bit for bit, NaN and -0.0
included) and the learned frictions, stiffness factors, residual bias and gain error.

  python tools/estimate_hashes.py > new.txt   # ~1.5 min; the same on the old tree, then diff

``--exclude FIELD`` (repeatable) leaves an :class:`Estimate` field out of the hashes: for a
change meant to move only that field (the trust outputs, the reported stiffness) and to
leave every other bit as it was.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import sys
from typing import Any

import numpy as np

from smo_can.estimation import build_description
from smo_can.estimation.observer import SlidingModeObserver
from smo_can.estimation.records import Estimate
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for

FREE_SECANT_DRIVES = ("slalom_bank_high_mu", "lane_change_ice")
TUNING_VARIANTS: dict[str, dict[str, Any]] = {
    "sign() for sat()": {"boundary_layer": 0.0},
    "no gates": {"linear_stiffness_grip_exponent": 0.0, "linear_stiffness_dead_zone": 0.0,
                 "adaptation_slip_dead_zone": 0.0, "excitation_acceleration": 0.0},
    "no yaw excitation": {"excitation_yaw_acceleration": 0.0},
}
"""Observer tunings that take the step's other branches (a sign law without a boundary
layer, no grip scaling, dead zones or excitation gate, no yaw excitation), each run on the
VARIANT_DRIVES (a slide on snow, braking in a dry turn, offsets the bias learners take)."""
VARIANT_DRIVES = ("slow_j_turn_snow", "brake_in_turn", "sensor_offset")
SPIKES = {300: ("vehicle_speed", 110.0), 301: ("vehicle_speed", 110.0),
          302: ("vehicle_speed", 110.0), 700: ("yaw_rate", 2.6)}
"""Row -> (input, value) replaced in the spiked run."""


def canonical(value: object) -> object:
    """``value`` as the Python scalar it equals (a numpy float64 or bool_ as float or bool):
    the hash covers the values, bit for bit, not the scalar type a drive's numpy rows leave
    in them (the compiled build returns Python floats where the interpreter passes numpy's
    through)."""
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.floating | float):
        return float(value)
    return value


def estimate_hash(name: str, config: VehicleConfig, spiked: bool,
                  excluded: frozenset[str] = frozenset()) -> str:
    """The hex digest of one run of the SMO over maneuver ``name`` (seed 1), without the
    ``excluded`` estimate fields."""
    kept = [i for i, field in enumerate(Estimate._fields) if field not in excluded]
    drive = make_drive(name)
    estimator = SlidingModeObserver(config)
    digest = hashlib.sha256()
    previous = drive.time[0] - 0.01
    for row, (time, sample) in enumerate(drive.samples()):
        if spiked and row in SPIKES:
            field, value = SPIKES[row]
            sample = dataclasses.replace(sample, **{field: value})
        estimate = estimator.step(sample, time - previous)
        previous = time
        digest.update(repr([canonical(estimate[i]) for i in kept]).encode())
        digest.update(repr(tuple(map(canonical, (
            estimator.front_friction, estimator.rear_friction,
            estimator.front_stiffness_factor, estimator.rear_stiffness_factor,
            estimator.bias_correction, estimator.accelerometer_gain_error)))).encode())
    return digest.hexdigest()[:16]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--exclude", action="append", default=[], metavar="FIELD",
                        choices=Estimate._fields, help="an Estimate field left out (repeatable)")
    excluded = frozenset(parser.parse_args().exclude)
    print(f"estimate_hashes: {build_description()}", file=sys.stderr)  # which build was hashed
    for name in MANEUVERS:
        config = vehicle_config_for(name)
        variants = {"default": config}
        if name in FREE_SECANT_DRIVES:
            variants["free secant"] = dataclasses.replace(
                config, observer=dataclasses.replace(config.observer, saturating_tires=False))
        if name in VARIANT_DRIVES:
            for label, overrides in TUNING_VARIANTS.items():
                variants[label] = dataclasses.replace(
                    config, observer=dataclasses.replace(config.observer, **overrides))
        for label, variant in variants.items():
            for spiked in (False, True):
                run = f"{label}, spiked" if spiked else label
                print(f"{name:36} {run:22} {estimate_hash(name, variant, spiked, excluded)}", flush=True)


if __name__ == "__main__":
    main()
