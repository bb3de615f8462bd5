"""How the race car's accuracy in hard corners depends on its tires' grip (a diagnosis, not a test).

The race car's drive (``race_laps_dry``) corners at 1.25 g on slicks of grip 1.9. There the
dry friction floor (``linear_friction_margin`` 1.6 x the axle's |F| / Fz, docs/observer.md,
Projection) lies above the cap ``maximum_friction``, so the adapted friction sits at the cap
in every hard corner, and the brush curve at that friction is what sets the slip. This runs
the same drive on tires of another grip (the same linear-range stiffness, so the same vehicle
TOML) and with other ``[observer]`` settings, and prints per case the body slip angle error
[deg] RMS over the valid rows and over the hard corners (|true a_y| > HARD_CORNER), the
signed error there as a share of the true |body slip| (negative: the estimate falls short of
the truth, as the measured race drive's does), and the median adapted rear friction there.
docs/accuracy.md ("The race car's friction") quotes it.

  .venv/bin/python tools/race_car_friction.py                       # seeds 1-3, the table
  .venv/bin/python tools/race_car_friction.py --seeds 2 --grips 1.71 --margins 1.0
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from smo_can.estimation.observer import SlidingModeObserver
from smo_can.estimation.registry import make_estimator
from smo_can.scoring.evaluate import run_estimator
from smo_can.sim.maneuvers import race_laps_dry, vehicle_config_for
from smo_can.sim.simulate import simulate

HARD_CORNER = 6.0
"""|True a_y| [m/s^2] from which a row is a hard corner (as the measured drive's analysis)."""


def diagnose(job: tuple[int, float, float, float]) -> str:
    """One line: the race car with noise ``seed`` on tires of ``grip`` [-], the observer with
    ``linear_friction_margin`` and ``maximum_friction`` [-] as given."""
    seed, grip, margin, cap = job
    scenario = race_laps_dry(seed)
    drive = simulate(dataclasses.replace(scenario, vehicle=scenario.vehicle.with_tires(grip=grip)))
    config = vehicle_config_for("race_laps_dry")
    config = dataclasses.replace(config, observer=dataclasses.replace(
        config.observer, linear_friction_margin=margin, maximum_friction=cap))
    estimator = make_estimator("smo", config)
    assert isinstance(estimator, SlidingModeObserver)
    trace = run_estimator(estimator, drive, probes={"friction": lambda: estimator.rear_friction})
    body = np.where(trace.valid > 0.5, trace.columns["body_slip_angle"], np.nan)
    friction = trace.probed["friction"]
    truth = np.degrees(drive.reference["body_slip_angle"])
    error = np.degrees(body) - truth
    valid = np.isfinite(error)
    hard = valid & (np.abs(drive.extra["true_lateral_acceleration"]) > HARD_CORNER)
    signed = np.mean(error[hard] * np.sign(truth[hard])) / np.mean(np.abs(truth[hard]))
    return (f"seed {seed}  grip {grip:4.2f}  margin {margin:3.1f}  cap {cap:3.1f}: body slip RMS "
            f"{np.sqrt(np.mean(error[valid] ** 2)):.2f}, hard corners "
            f"{np.sqrt(np.mean(error[hard] ** 2)):.2f} deg, signed {100.0 * signed:+4.0f}% of "
            f"|truth|, rear friction {np.median(friction[hard]):.2f}")


def _floats(text: str) -> list[float]:
    return [float(item) for item in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="1,2,3", help="noise seeds, comma-separated")
    parser.add_argument("--grips", default="1.9,1.71",
                        help="the simulated tires' grip, comma-separated (library: 1.9)")
    parser.add_argument("--margins", default="1.6,1.0",
                        help="linear_friction_margin values, comma-separated (default 1.6)")
    parser.add_argument("--caps", default="1.6", help="maximum_friction values (default 1.6)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    args = parser.parse_args(argv)
    jobs = list(itertools.product([int(s) for s in args.seeds.split(",")], _floats(args.grips),
                                  _floats(args.margins), _floats(args.caps)))
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for line in pool.map(diagnose, jobs):
            print(line, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
