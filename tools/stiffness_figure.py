"""Adapted against true secant cornering stiffness, on a dry track and on snow (a figure).

For each drive: the SMO's reported secant stiffness of each axle (the brush model's F / alpha
at the estimated slip angle) against the simulator's true secant stiffness (axle force /
axle slip angle, shown where |slip| > 0.3 deg), both as fractions of the vehicle TOML's
nominal value, with the paper's free secant stiffnesses (``saturating_tires = false``)
for comparison, and the rear slip angle below. Prints, per drive and axle, the median and
90th percentile of |adapted / true - 1| over the samples with |rear slip| > 1 deg.

  python tools/stiffness_figure.py [-o docs/figures] [--drives track_laps_dry,slow_j_turn_snow]
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from smo_can.estimation.registry import make_estimator
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.scoring.evaluate import run_estimator
from smo_can.sim.maneuvers import make_drive, vehicle_config_for

DRIVES = ("track_laps_dry", "slow_j_turn_snow")


def paper_mode(config: VehicleConfig) -> VehicleConfig:
    """The same vehicle with the paper's free secant stiffnesses."""
    return dataclasses.replace(
        config, observer=dataclasses.replace(config.observer, saturating_tires=False))


def stiffness_errors(
    drive_extra: dict[str, np.ndarray], trace: EstimateTrace, mask: np.ndarray, axle: str
) -> tuple[float, float]:
    """(median, p90) of |adapted / true - 1| where ``mask`` and the truth is known."""
    true = drive_extra[f"{axle}_secant_cornering_stiffness"]
    adapted = trace.columns[f"{axle}_cornering_stiffness"]
    known = mask & np.isfinite(true)
    error = np.abs(adapted[known] / true[known] - 1.0)
    return float(np.median(error)), float(np.percentile(error, 90))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-o", "--output", default="docs/figures", help="output directory")
    parser.add_argument("--drives", default=",".join(DRIVES), help="comma-separated drives")
    args = parser.parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    for name in args.drives.split(","):
        drive = make_drive(name)
        config = vehicle_config_for(name)
        smo = run_estimator(make_estimator("smo", config), drive)
        paper = run_estimator(make_estimator("smo", paper_mode(config)), drive)
        cornering = np.abs(drive.reference["rear_slip_angle"]) > math.radians(1.0)
        fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
        for ax, axle in zip(axes[:2], ("front", "rear"), strict=True):
            nominal = getattr(config.vehicle, f"{axle}_cornering_stiffness")
            ax.plot(drive.time, drive.extra[f"{axle}_secant_cornering_stiffness"] / nominal, "k",
                    lw=2, label="true secant (simulator)")
            ax.plot(drive.time, smo.columns[f"{axle}_cornering_stiffness"] / nominal, "C3",
                    label="SMO, saturating tires (default)")
            ax.plot(drive.time, paper.columns[f"{axle}_cornering_stiffness"] / nominal, "C0",
                    lw=0.8, alpha=0.7, label="SMO, free secant stiffnesses (paper)")
            ax.set(ylabel=f"{axle} stiffness / nominal", ylim=(0.0, 1.6))
            ax.grid(True)
            for label, trace in (("saturating", smo), ("paper", paper)):
                median, p90 = stiffness_errors(drive.extra, trace, cornering, axle)
                print(f"{name:20s} {axle:5s} {label:10s} |adapted/true - 1| median {median:.2f}"
                      f" p90 {p90:.2f} (|rear slip| > 1 deg)")
        axes[0].legend(loc="lower right", fontsize=8)
        axes[0].set_title(f"{name}: adapted against true secant cornering stiffness")
        axes[2].plot(drive.time, np.degrees(drive.reference["rear_slip_angle"]), "k", lw=2,
                     label="reference")
        axes[2].plot(drive.time, np.where(smo.valid > 0.5,
                                          np.degrees(smo.columns["rear_slip_angle"]), np.nan),
                     "C3", label="SMO")
        axes[2].set(xlabel="time [s]", ylabel="rear slip angle [deg]")
        axes[2].grid(True)
        axes[2].legend(loc="best", fontsize=8)
        fig.tight_layout()
        path = out / f"stiffness_{name}.png"
        fig.savefig(path, dpi=80)
        plt.close(fig)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
