"""Regenerate the paper's Section 4 figures (Figs. 4.1-4.4) as PNG.

Usage: python tools/section4_figures.py [-o docs/figures]
Needs the ``plot`` extra (matplotlib).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from smo_can.cli.subparsers.section4 import LARGE_LAMBDA, SMALL_LAMBDA, section4_config
from smo_can.estimation.observer import SlidingModeObserver
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.io.vehicle_toml import load_default_vehicle_config
from smo_can.scoring.evaluate import run_estimator
from smo_can.sim.lti import section4_drive


def run(config: VehicleConfig, event: str, bandwidth: float) -> EstimateTrace:
    tuned = section4_config(config, bandwidth)
    return run_estimator(SlidingModeObserver(tuned), section4_drive(config.vehicle, event))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("-o", "--output", default="docs/figures", help="output directory")
    args = parser.parse_args()
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    config = load_default_vehicle_config()
    drives = {event: section4_drive(config.vehicle, event)
              for event in ("step_steer", "slalom_and_turn")}

    fig, ax = plt.subplots(figsize=(7, 3.2))
    for event, drive in drives.items():
        ax.plot(drive.time, np.degrees(drive.steering_wheel_angle), label=event.replace("_", " "))
    ax.set(xlabel="time [s]", ylabel="steering wheel angle [deg]",
           title="Fig. 4.1 Steering input of the two simulated events")
    ax.grid(True)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig4_1_steering.png", dpi=110)
    plt.close(fig)

    for number, event in (("4_2", "step_steer"), ("4_3", "slalom_and_turn")):
        drive = drives[event]
        fig, ax = plt.subplots(figsize=(7, 3.6))
        ax.plot(drive.time, drive.reference["lateral_velocity"], "k", lw=2, label="true")
        for bandwidth, style in ((SMALL_LAMBDA, "-"), (LARGE_LAMBDA, "--")):
            trace = run(config, event, bandwidth)
            ax.plot(drive.time, trace.columns["lateral_velocity"], style,
                    label=f"SMO, lambda = {bandwidth:g} 1/s")
        ax.set(xlabel="time [s]", ylabel="lateral velocity [m/s]",
               title=f"Fig. {number.replace('_', '.')} Lateral velocity estimate, "
               f"{event.replace('_', ' ')}")
        ax.grid(True)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / f"fig{number}_{event}.png", dpi=110)
        plt.close(fig)

    drive = drives["slalom_and_turn"]
    trace = run(config, "slalom_and_turn", SMALL_LAMBDA)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for axle, color in (("front", "C0"), ("rear", "C1")):
        ax.plot(drive.time, trace.columns[f"{axle}_cornering_stiffness"] / 1000.0, color,
                label=f"{axle} estimate")
        ax.plot(drive.time, drive.extra[f"true_{axle}_cornering_stiffness"] / 1000.0,
                color + "--", label=f"{axle} true")
    ax.set(xlabel="time [s]", ylabel="cornering stiffness [kN/rad]",
           title="Fig. 4.4 Parameter convergence during the slalom")
    ax.grid(True)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "fig4_4_stiffness.png", dpi=110)
    plt.close(fig)
    print(f"wrote Figs. 4.1-4.4 to {out}/")


if __name__ == "__main__":
    main()
