"""Stuck and drifting sensors: is an estimate flagged valid ever far off?

For each drive: the SMO on the clean drive, then with the yaw rate frozen, a_y frozen, and
the yaw rate's offset drifting 0 -> 2 deg/s over 10 s (then held), each from ``--at``
[s] (the sensor's frames keep coming: only the value is wrong; ``smo_can.sim.faults``).
Per drive and fault: the largest |rear slip error| [deg] over the valid rows (speed >= the
scoring speed) of the clean run and of the faulted one after the fault's start, the
margin between them (the goal: <= 1 deg), the valid rows with |v| > u (the goal: none),
and the share of valid rows of the clean run and of the faulted run after the fault; the
summary counts the clean drives on which the yaw-rate drift check gave a verdict (a false
alarm: the goal is none).

Usage: python tools/sensor_fault_benchmark.py [--drives a,b] [--seed 2] [--at 5]
           [--jobs 2] [--markdown FILE]
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.scoring.evaluate import run_estimator, score_mask
from smo_can.sim import faults
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for
from smo_can.testing.scripts import written_by

FAULTS: dict[str, Callable[[Drive, float], Drive]] = {
    "yaw rate frozen": lambda d, at: faults.with_frozen(d, "yaw_rate", at, 1e4),
    "a_y frozen": lambda d, at: faults.with_frozen(d, "lateral_acceleration", at, 1e4),
    "yaw offset 0->2 deg/s": lambda d, at: faults.with_drift(
        d, "yaw_rate", at, 10.0, math.radians(2.0)),
}
SKIPPED_GROUPS = ("section4",)
"""The LTI drives of the paper's section 4: linear, no noise model worth a fault study."""


def _worst(drive: Drive, trace: EstimateTrace, rows: np.ndarray) -> float:
    error = np.abs(np.degrees(trace.columns["rear_slip_angle"]
                              - drive.reference["rear_slip_angle"]))
    chosen = rows & score_mask(drive, trace)
    return float(error[chosen].max()) if chosen.any() else 0.0


def _over_speed(drive: Drive, trace: EstimateTrace) -> int:
    valid = trace.valid > 0.5
    return int(np.sum(valid & (np.abs(trace.columns["lateral_velocity"])
                               > np.abs(drive.vehicle_speed))))


def score_drive(name: str, seed: int, at: float) -> list[tuple[str, str, float, float, int,
                                                               float, float, int]]:
    """(drive, fault, clean worst, faulted worst, |v|>u rows, clean valid, faulted valid,
    the clean run's ticks judged drifting by the yaw-rate drift check)."""
    drive = make_drive(name, seed)
    config = vehicle_config_for(name)
    start = float(drive.time[0]) + at
    if start > float(drive.time[-1]) - 1.0:
        return []  # too short for a fault at ``at``
    clean_estimator = make_estimator("smo", config)
    clean = run_estimator(clean_estimator, drive)
    false_alarms = clean_estimator.yaw_drift.ticks  # type: ignore[attr-defined]
    after = drive.time >= start
    moving = drive.vehicle_speed >= 5.0
    clean_worst = _worst(drive, clean, np.ones(len(drive), dtype=bool))
    clean_valid = float(np.mean(clean.valid[moving] > 0.5)) if moving.any() else 0.0
    rows = []
    for fault, inject in FAULTS.items():
        faulted = inject(drive, start)
        trace = run_estimator(make_estimator("smo", config), faulted)
        moving_after = after & moving
        share = float(np.mean(trace.valid[moving_after] > 0.5)) if moving_after.any() else 0.0
        rows.append((name, fault, clean_worst, _worst(faulted, trace, after),
                     _over_speed(faulted, trace), clean_valid, share, false_alarms))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drives", default="", help="comma-separated (default: all but LTI)")
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--at", type=float, default=5.0, help="fault start [s into the drive]")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--markdown", help="also write the table to this file")
    args = parser.parse_args()
    names = ([n for n in args.drives.split(",") if n] or
             [n for n, m in MANEUVERS.items() if m.group not in SKIPPED_GROUPS])
    header = ("| drive | fault | clean worst [deg] | faulted worst [deg] | margin [deg] "
              "| valid rows, abs(v) > u | clean valid | valid after fault |")
    lines = [header, "|" + "---|" * 8]
    print(header, flush=True)
    margins = []
    alarmed: dict[str, int] = {}
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(score_drive, n, args.seed, args.at) for n in names]
        for future in futures:
            for name, fault, clean, worst, over, clean_valid, share, alarms in future.result():
                alarmed[name] = alarms
                margin = max(worst - clean, 0.0)
                margins.append(margin)
                line = (f"| {name} | {fault} | {clean:.2f} | {worst:.2f} | {margin:.2f} | "
                        f"{over} | {100 * clean_valid:.1f}% | {100 * share:.1f}% |")
                lines.append(line)
                print(line, flush=True)
    summary = (f"worst margin {max(margins):.2f} deg; cases over 1 deg: "
               f"{sum(m > 1.0 for m in margins)}/{len(margins)} (seed {args.seed}, fault at "
               f"{args.at:g} s); clean drives with a drift verdict: "
               f"{sum(n > 0 for n in alarmed.values())}/{len(alarmed)}")
    print(summary)
    if args.markdown:
        command = (f"python tools/sensor_fault_benchmark.py --seed {args.seed} --at "
                   f"{args.at:g} --markdown {args.markdown}")
        title = (f"# Stuck and drifting sensors\n\n{written_by(command)} Rear slip errors over "
                 "the valid rows.\n")
        with open(args.markdown, "w", encoding="utf-8") as out:
            out.write("\n".join([title, *lines, "", summary, ""]))


if __name__ == "__main__":
    main()
