"""Why the slow J-turns' trust bound misses on some noise seeds (a diagnosis, not a test).

Per drive and seed, the SMO stepped over the drive (as tools/trust_benchmark.py runs it):
the largest |learned bias - the simulator's true bias| [m/s^2] at each whole second from 3
to 15 s, and over 5-9 s (the slow build-up before the slide) the mean of the more gripping
axle's adapted friction (against the road's), of |lateral velocity error| [m/s] and of the
trust estimator's lateral velocity bound [m/s]; then the learned bias's error integrated
over 3.5-8.5 s (from the turn-in to the slide) [m/s] against the signed mean lateral
velocity error over 7-9 s [m/s]: the one is minus the other where the model gave way to it.
docs/accuracy.md ("The slow J-turns, measured again") quotes it.

  .venv/bin/python tools/slow_j_turn_friction.py                 # seeds 1-8, both J-turns
  .venv/bin/python tools/slow_j_turn_friction.py --seeds 4 --drives slow_j_turn_snow
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from smo_can.estimation.observer import SlidingModeObserver
from smo_can.estimation.registry import make_estimator
from smo_can.scoring.evaluate import run_estimator
from smo_can.sim.maneuvers import make_drive, vehicle_config_for

DRIVES = ("slow_j_turn_snow", "suv_slow_j_turn_snow")
TURN_IN = (3.5, 8.5)
"""Window [s] over which the bias error is integrated: the turn-in and build-up."""
LATE_BUILD_UP = (7.0, 9.0)
"""Window [s] of the signed lateral velocity error compared with that integral."""
BUILD_UP = (5.0, 9.0)
"""Window [s] of the build-up before the slide."""
BIAS_SECONDS = range(3, 16)
"""Whole seconds [s] at which the learned bias is compared with the truth."""


def diagnose(name: str, seed: int) -> str:
    """One line of the diagnosis of drive ``name`` with noise ``seed``."""
    drive = make_drive(name, seed)
    estimator = make_estimator("smo", vehicle_config_for(name))
    assert isinstance(estimator, SlidingModeObserver)
    true_bias = drive.extra["true_lateral_acceleration_bias"]
    trace = run_estimator(estimator, drive, probes={
        "friction": lambda: max(estimator.front_friction, estimator.rear_friction),
        "bound": lambda: estimator.trust.velocity_bound})
    t = drive.time
    dt = np.diff(t, prepend=t[0] - 0.01)
    velocity_error = trace.columns["lateral_velocity"] - drive.reference["lateral_velocity"]
    bias_error = trace.columns["lateral_acceleration_bias"] - true_bias
    turn_in = (TURN_IN[0] <= t) & (t <= TURN_IN[1])
    late = (LATE_BUILD_UP[0] <= t) & (t <= LATE_BUILD_UP[1])
    build_up = (BUILD_UP[0] <= t) & (t <= BUILD_UP[1])
    seconds = np.any([np.abs(t - second) < 0.005 for second in BIAS_SECONDS], axis=0)
    frictions, bounds = trace.probed["friction"][build_up], trace.probed["bound"][build_up]
    errors, bias_errors = np.abs(velocity_error[build_up]), np.abs(bias_error[seconds])
    integrated = float(np.sum(dt[turn_in] * bias_error[turn_in]))  # over TURN_IN [m/s]
    road = float(np.median(drive.extra["mu"]))
    return (f"{name} seed {seed}: bias error at most {max(bias_errors):.3f} m/s^2; "
            f"{BUILD_UP[0]:g}-{BUILD_UP[1]:g} s: adapted friction {np.mean(frictions):.2f} "
            f"(road {road:.2f}), |e_v| {np.mean(errors):.3f} m/s, velocity bound "
            f"{np.mean(bounds):.3f} m/s; bias error over {TURN_IN[0]:g}-{TURN_IN[1]:g} s "
            f"{integrated:+.3f} m/s, e_v over {LATE_BUILD_UP[0]:g}-{LATE_BUILD_UP[1]:g} s "
            f"{np.mean(velocity_error[late]):+.3f} m/s")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drives", nargs="+", choices=DRIVES, default=list(DRIVES))
    parser.add_argument("--seeds", default="1,2,3,4,5,6,7,8",
                        help="noise seeds, comma-separated (default 1-8)")
    args = parser.parse_args(argv)
    for name in args.drives:
        for seed in (int(s) for s in args.seeds.split(",")):
            print(diagnose(name, seed))
    return 0


if __name__ == "__main__":
    sys.exit(main())
