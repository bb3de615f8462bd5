"""A constant yaw-rate offset while driving: what the drift watch faults, and what it leaves.

Decision 0009: the watch faults a constant offset both of its witnesses see (against the
steering and against a_y / u). This prints, for every library drive clean (seeds 1 and 3),
the drift ticks and valid ticks (a clean drive must lose none), and for the lapping drives
with an offset added, how many ticks stay valid, until when, and how far off they are.

  python tools/yaw_offset_benchmark.py            # every drive, both parts
  python tools/yaw_offset_benchmark.py --offsets-only
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.scoring.evaluate import run_estimator, score_mask
from smo_can.sim import faults
from smo_can.sim.maneuvers import LAPPING, MANEUVERS, make_drive, vehicle_config_for

SEEDS = (1, 3)
OFFSETS = (-3.0, -1.5, 1.0, 2.0, 3.2)
"""[deg/s] added to the yaw rate of the lapping drives."""


def _run(name: str, drive: Drive) -> tuple[int, int, float, float]:
    """(drift ticks, valid ticks, last valid time [s from the start], valid rear slip RMS
    [deg], NaN where none is valid) of the SMO over ``drive``."""
    estimator = make_estimator("smo", vehicle_config_for(name))
    trace = run_estimator(estimator, drive)
    valid = trace.valid > 0.5
    mask = score_mask(drive, trace)
    error = np.degrees(trace.columns["rear_slip_angle"] - drive.reference["rear_slip_angle"])
    rms = float(np.sqrt(np.mean(error[mask] ** 2))) if mask.any() else math.nan
    last = float(drive.time[valid][-1] - drive.time[0]) if valid.any() else math.nan
    return estimator.yaw_drift.ticks, int(np.count_nonzero(valid)), last, rms  # type: ignore[attr-defined]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--offsets-only", action="store_true",
                        help="leave out the clean drives")
    args = parser.parse_args()
    if not args.offsets_only:
        print("clean drives: drift ticks, valid ticks of all")
        for name in sorted(MANEUVERS):
            for seed in SEEDS:
                drive = make_drive(name, seed)
                drift, valid, _, _ = _run(name, drive)
                print(f"  {name:34s} seed {seed}: drift {drift:5d}, valid {valid:6d} of {len(drive)}")
    print("lapping drives with a constant yaw-rate offset: valid ticks, last valid [s], "
          "valid rear slip RMS [deg]")
    for name in LAPPING:
        for seed in SEEDS:
            clean = make_drive(name, seed)
            for offset in OFFSETS:
                drive = faults.copy_drive(clean)
                drive.yaw_rate[:] += math.radians(offset)
                _, valid, last, rms = _run(name, drive)
                print(f"  {name:20s} seed {seed} {offset:+.1f} deg/s: valid {valid:6d} of "
                      f"{len(drive)}, last at {last:6.1f} s, RMS {rms:5.2f}")


if __name__ == "__main__":
    main()
