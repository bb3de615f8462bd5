"""How much of the SMO's error is its bias estimate's (a benchmark on simulated drives).

In a slow drift on snow both axles saturate and the tire model no longer pins the lateral
velocity: the observer integrates ``a_y - u r_m - bias`` (paper eq. 3's virtual
measurement), so an error in the learned bias grows into a lateral-velocity error for as
long as the drift lasts, and into a slip-angle error amplified by 1 / u when the car slows.
This scores the SMO per drive and noise seed twice, with the bias it learns and with the
simulator's true bias in its place (the bank estimator's output replaced by the truth, the
residual bias learner off), and prints beside them the learned bias's error and that of the
plain mean of ``a_y - u r_m`` over every row on which the bank estimator was learning: what
averaging all of the drive's quasi-steady data would give, the precision the data allow.

  python tools/bias_budget.py                          # the slow J-turns, seeds 1-6
  python tools/bias_budget.py --drives bank_straight --seeds 1,2 [--jobs 2]

Rear slip angle RMS / peak error [deg] over the scored rows; bias errors [m/s^2] (the
learned one: its mean over the scored rows; the quasi-steady mean's against the true bias's
mean over the same rows).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import NamedTuple

import numpy as np

from smo_can.estimation.bank import BankBiasEstimator
from smo_can.estimation.records import Estimator
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.estimation.yaw_offset import YawRateOffsetEstimator
from smo_can.io.drive_csv import Drive, FloatArray
from smo_can.scoring.evaluate import run_estimator, score_mask, score_trace
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for

DRIVES = ("slow_j_turn_snow", "suv_slow_j_turn_snow")


class TrueBias(BankBiasEstimator):
    """The bank estimator with its output replaced by a drive's true bias, row by row (it
    still runs, so its ``learning`` flag and the observer's use of it are unchanged).

    The true bias is that of ``a_y - u r_m``; the observer takes a yaw-rate offset learned
    at a standstill out of ``r_m`` before the bias, so the bias it needs is the true one plus
    ``u`` times that offset (``yaw_offset``: the observer's learner)."""

    __slots__ = ("_row", "_truth", "_yaw_offset")

    def set_truth(self, truth: FloatArray, yaw_offset: YawRateOffsetEstimator) -> None:
        """The true bias [m/s^2] per row of the drive about to be run."""
        self._truth = truth
        self._yaw_offset = yaw_offset
        self._row = 0

    def update(self, steering_wheel_angle: float, yaw_rate: float, lateral_acceleration: float,
               speed: float, dt: float) -> float:
        super().update(steering_wheel_angle, yaw_rate, lateral_acceleration, speed, dt)
        self.bias = (float(self._truth[min(self._row, len(self._truth) - 1)])
                     + speed * self._yaw_offset.offset)
        self._row += 1
        return self.bias


def probes(estimator: Estimator) -> dict[str, Callable[[], float]]:
    """run_estimator's probes of whether the SMO's bank estimator was learning (1.0 / 0.0)
    and the yaw-rate offset [rad/s] it had learned, per step."""
    bank, yaw_offset = estimator.bank, estimator.yaw_offset  # type: ignore[attr-defined]
    return {"learning": lambda: float(bank.learning), "yaw_rate_offset": lambda: yaw_offset.offset}


class Budget(NamedTuple):
    """One drive and seed: the SMO with its learned and with the true bias."""

    drive: str
    seed: int
    learned_rms: float
    learned_peak: float
    true_rms: float
    true_peak: float
    learned_bias_error: float
    """Mean error of the learned bias over the scored rows [m/s^2]."""
    quasi_steady_mean_error: float
    """Error of the mean of a_y - u r_m over the bank estimator's learning rows [m/s^2]
    (NaN when it never learned)."""
    quasi_steady_seconds: float
    """How long the bank estimator was learning [s]."""


def with_true_bias(config: VehicleConfig, truth: FloatArray) -> Estimator:
    """The SMO for ``config`` with the true bias [m/s^2] per row of the drive it is about to
    run in place of its bank estimator's, and its residual bias learner off (so the bias it
    uses and reports is the truth)."""
    oracle_config = dataclasses.replace(
        config, observer=dataclasses.replace(config.observer, residual_bias_time=0.0))
    oracle = make_estimator("smo", oracle_config)
    true_bias = TrueBias(oracle_config.vehicle, oracle_config.bank_estimator,
                         oracle_config.observer.minimum_speed)
    true_bias.set_truth(truth, oracle.yaw_offset)  # type: ignore[attr-defined]
    oracle.bank = true_bias  # type: ignore[attr-defined]
    return oracle


def budget(job: tuple[str, int]) -> Budget:
    """Score the SMO on one library drive and seed with its learned and the true bias."""
    name, seed = job
    drive: Drive = make_drive(name, seed)
    truth = drive.extra["true_lateral_acceleration_bias"]
    config = vehicle_config_for(name)
    smo = make_estimator("smo", config)
    learned_trace = run_estimator(smo, drive, probes=probes(smo))
    learned = score_trace(drive, learned_trace, "smo")
    mask = score_mask(drive, learned_trace)
    # the bias of a_y - u (r_m - the learned yaw-rate offset), which the observer estimates
    offset_term = drive.vehicle_speed * learned_trace.probed["yaw_rate_offset"]
    bias_error = learned_trace.columns["lateral_acceleration_bias"] - (truth + offset_term)
    learning = learned_trace.probed["learning"] > 0.5
    raw = drive.lateral_acceleration - drive.vehicle_speed * drive.yaw_rate + offset_term
    quasi_steady = (float(np.mean(raw[learning]) - np.mean((truth + offset_term)[learning]))
                    if learning.any() else float("nan"))
    dt = float(np.median(np.diff(drive.time))) if len(drive) > 1 else 0.0

    true = score_trace(drive, run_estimator(with_true_bias(config, truth), drive), "smo")
    return Budget(name, seed, learned.rear_slip_rms_deg, learned.rear_slip_peak_deg,
                  true.rear_slip_rms_deg, true.rear_slip_peak_deg,
                  float(np.mean(bias_error[mask])) if mask.any() else float("nan"),
                  quasi_steady, float(np.count_nonzero(learning)) * dt)


def format_table(rows: list[Budget]) -> str:
    """The budgets as a fixed-width table (one line per drive and seed)."""
    lines = [f"{'drive:seed':28} {'learned bias':>13} {'true bias':>11} "
             f"{'bias err':>9} {'qs mean err':>12} {'qs [s]':>7}"]
    for r in rows:
        lines.append(
            f"{r.drive + ':' + str(r.seed):28} {r.learned_rms:6.2f}/{r.learned_peak:<6.2f} "
            f"{r.true_rms:5.2f}/{r.true_peak:<5.2f} {r.learned_bias_error:+9.4f} "
            f"{r.quasi_steady_mean_error:+12.4f} {r.quasi_steady_seconds:7.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drives", default=",".join(DRIVES),
                        help="comma-separated library drives")
    parser.add_argument("--seeds", default="1,2,3,4,5,6", help="comma-separated noise seeds")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes")
    args = parser.parse_args(argv)
    drives = [d for d in args.drives.split(",") if d]
    unknown = [d for d in drives if d not in MANEUVERS]
    if unknown:
        parser.error(f"unknown drive(s) {', '.join(unknown)}; expected library drives: "
                     f"{', '.join(MANEUVERS)}")
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s]
    except ValueError:
        parser.error(f"--seeds must be comma-separated integers, got {args.seeds!r}")
    if args.jobs < 1:
        parser.error(f"--jobs must be at least 1, got {args.jobs}")
    jobs = [(d, s) for d in drives for s in seeds]
    if args.jobs == 1:
        rows = [budget(job) for job in jobs]
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(budget, jobs))
    print("smo rear slip RMS/peak [deg] with the learned and the true bias; bias errors "
          "[m/s^2]")
    print(format_table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
