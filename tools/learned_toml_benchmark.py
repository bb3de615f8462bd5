"""A TOML corrected by a replay: what one drive's learned stiffness is worth (a benchmark).

A user's TOML stiffness is a guess (openpilot's scaling, a data sheet), often 30% off. Per
library drive and TOML factor (both stiffnesses x1.0, x0.7, x1.4), this runs the SMO once,
takes the linear-range stiffness factors it ended with (what ``smo-can replay`` prints and
``--learned-toml`` writes, with too few corners or within the band the TOML's own instead), runs it again on
the TOML corrected by them and prints the rear slip RMS
[deg] of both runs, the factors, the drive's dry corners (smo_can.tuning.learned) and the
summary's verdict. Nothing in it is tuned. It runs the loop a user runs on the numerics
(``run_estimator`` on the simulated drive, the corrected stiffness unrounded), not through
CAN: ``csv2log`` + ``replay --learned-toml`` quantize the inputs and give within ~0.01 deg of
it (tests/test_learned_toml.py). Prints the markdown table of docs/accuracy.md.

  python tools/learned_toml_benchmark.py [--seed 1] [--drives a,b] [--jobs 2]
"""

from __future__ import annotations

import argparse
import dataclasses
from concurrent.futures import ProcessPoolExecutor

from smo_can.estimation.findings import stiffness_factors
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.scoring.evaluate import run_estimator, score_trace
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.tuning.learned import (
    ENOUGH_CORNERING,
    ENOUGH_CORNERS,
    KEEP_BAND,
    CornerCounter,
    LearnedStiffness,
    learned_stiffness,
)

DRIVES = ("race_laps_dry", "track_laps_dry", "suv_track_laps_dry", "slalom_bank_high_mu",
          "circle_to_limit", "brake_in_turn", "slow_j_turn_snow", "continuous_lane_changes_snow")
FACTORS = (1.0, 0.7, 1.4)


def _scaled(config: VehicleConfig, front: float, rear: float) -> VehicleConfig:
    vehicle = config.vehicle
    return dataclasses.replace(config, vehicle=dataclasses.replace(
        vehicle, front_cornering_stiffness=front * vehicle.front_cornering_stiffness,
        rear_cornering_stiffness=rear * vehicle.rear_cornering_stiffness))


def _run(name: str, seed: int, config: VehicleConfig) -> tuple[float, LearnedStiffness]:
    drive = make_drive(name, seed=seed)
    estimator = make_estimator("smo", config)
    trace = run_estimator(estimator, drive)
    counter = CornerCounter()
    counter.add(drive.time, drive.lateral_acceleration, trace.valid)
    learned = learned_stiffness(config, stiffness_factors(estimator), counter)
    assert learned is not None  # the default smo learns it
    return score_trace(drive, trace, "smo").rear_slip_rms_deg, learned


def cell(job: tuple[str, int, float]) -> str:
    """One drive and TOML factor: a markdown row."""
    name, seed, factor = job
    truth = vehicle_config_for(name)
    before, learned = _run(name, seed, _scaled(truth, factor, factor))
    front, rear = factor * learned.front_factor, factor * learned.rear_factor
    after, _ = _run(name, seed, _scaled(truth, front, rear))
    return (f"| {name} | x{factor:.1f} | {learned.corners}, {learned.cornering_time:.0f} s | "
            f"{learned.front_factor:.2f} / "
            f"{learned.rear_factor:.2f} | {learned.advice} | {before:.2f} | x{front:.2f} / "
            f"x{rear:.2f} | {after:.2f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1, help="noise seed of the drives")
    parser.add_argument("--drives", default=",".join(DRIVES), help="comma-separated drives")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    args = parser.parse_args()
    jobs = [(name, args.seed, f) for name in args.drives.split(",") for f in FACTORS]
    print(f"Written by `python tools/learned_toml_benchmark.py --seed {args.seed}`: rear slip "
          f"RMS [deg] with the TOML's stiffnesses x the factor, the factors learned (verdict: "
          f">= {ENOUGH_CORNERS} corners, >= {ENOUGH_CORNERING:.0f} s in them and one factor outside 1 +- "
          f"{KEEP_BAND}: apply), and on the "
          "TOML corrected by them (relative to the true stiffness; with too few corners or "
          "\"keep\" `--learned-toml` writes the TOML's own, and these columns show what applying the "
          "factors anyway would give).\n")
    print("| drive | TOML | dry corners, time in them | learned k front / rear | verdict | rear slip RMS "
          "[deg] | corrected TOML | rear slip RMS corrected [deg] |")
    print("|---|---|---|---|---|---|---|---|")
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for row in pool.map(cell, jobs):
            print(row, flush=True)


if __name__ == "__main__":
    main()
