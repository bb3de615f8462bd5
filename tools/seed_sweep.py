"""Score observer tunings on the library's drives with other noise seeds (a benchmark).

The defaults were chosen with this on seeds 2 and 3 and are reported on seed 1 (the library
the tests pin), which the choice has not seen. Each candidate is a JSON object of
``[observer]`` keys; the fixed-stiffness observer is scored beside them. Prints the mean
rear slip RMS error [deg] over the seeds per drive, the means over the low-mu and the dry
drives, and the summed excess of the dry drives over the fixed-stiffness observer.

  python tools/seed_sweep.py '{}' '{"saturating_tires": false}' [--seeds 2,3] [--jobs 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.scoring.evaluate import run_estimator, score_trace
from smo_can.sim.maneuvers import make_drive, vehicle_config_for

DRIVES = (
    "slow_j_turn_snow", "wide_lane_change_low_mu", "continuous_lane_changes_snow",
    "lane_change_ice", "suv_continuous_lane_changes_snow", "suv_slow_j_turn_snow",
    "slalom_bank_high_mu", "suv_slalom_bank_high_mu", "brake_in_turn", "circle_to_limit",
    "sensor_offset", "step_steer", "track_laps_dry", "suv_track_laps_dry", "race_laps_dry",
    "slalom_bank_ramp_dry",
)
LOW_MU = ("snow", "low_mu", "ice")
"""A drive whose name holds one of these is a low-mu drive; the others are dry."""


@functools.cache
def _drive(name: str, seed: int) -> Drive:
    return make_drive(name, seed)


def _score(job: tuple[str, int, str, dict[str, Any]]) -> float:
    name, seed, estimator, overrides = job
    config = vehicle_config_for(name)
    config = dataclasses.replace(config, observer=dataclasses.replace(config.observer, **overrides))
    drive = _drive(name, seed)
    return score_trace(drive, run_estimator(make_estimator(estimator, config), drive),
                       estimator).rear_slip_rms_deg


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("candidates", nargs="+", help="JSON objects of [observer] keys")
    parser.add_argument("--seeds", default="2,3", help="comma-separated noise seeds")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",")]
    candidates: list[tuple[dict[str, Any], str]] = [
        (json.loads(text), "smo") for text in args.candidates] + [({}, "linear")]
    jobs = [(name, seed, estimator, overrides) for overrides, estimator in candidates
            for name in DRIVES for seed in seeds]
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        scores = np.array(list(pool.map(_score, jobs))).reshape(
            len(candidates), len(DRIVES), len(seeds)).mean(axis=2)
    print(f"mean rear slip RMS [deg] over seeds {seeds}")
    print(" " * 34 + "".join(f"{i:>8}" for i in range(len(candidates) - 1)) + "   fixed")
    for j, name in enumerate(DRIVES):
        print(f"{name:34s}" + "".join(f"{scores[i, j]:8.2f}" for i in range(len(candidates))))
    low = [j for j, name in enumerate(DRIVES) if any(word in name for word in LOW_MU)]
    dry = [j for j in range(len(DRIVES)) if j not in low]
    fixed = scores[-1]
    for label, values in (
        ("mean low-mu", [scores[i, low].mean() for i in range(len(candidates))]),
        ("mean dry", [scores[i, dry].mean() for i in range(len(candidates))]),
        ("dry excess over fixed", [np.clip(scores[i, dry] - fixed[dry], 0, None).sum()
                                   for i in range(len(candidates))]),
    ):
        print(f"{label:34s}" + "".join(f"{v:8.2f}" for v in values))
    for i, (overrides, _) in enumerate(candidates[:-1]):
        print(i, json.dumps(overrides))
    return 0


if __name__ == "__main__":
    sys.exit(main())
