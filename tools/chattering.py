"""Chattering trade-off of sign() against the boundary-layer sat() in the adaptation law.

For each boundary layer (0 = sign) prints, per drive: the rear slip RMS error
[deg] and two chattering measures: the RMS step-to-step change of the rear
stiffness estimate [% of nominal per step] and the RMS of the lateral
velocity estimate's high-frequency part (minus its 0.1 s moving average)
[mm/s]. The default layers include the observer's default boundary layer
(ObserverTuning.boundary_layer), marked "(default)".
Usage: python tools/chattering.py [--layers 0,0.02,0.05,0.1,0.3]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from smo_can.estimation.observer import SlidingModeObserver
from smo_can.estimation.vehicle import ObserverTuning
from smo_can.scoring.evaluate import run_estimator, score_trace
from smo_can.sim.maneuvers import make_drive, vehicle_config_for

DRIVES = (
    "lti_slalom_and_turn",
    "slow_j_turn_snow",
    "wide_lane_change_low_mu",
    "continuous_lane_changes_snow",
    "slalom_bank_high_mu",
)


def chattering(name: str, boundary_layer: float) -> tuple[float, float, float]:
    """(rear slip RMS [deg], stiffness chatter [%/step], lateral velocity chatter [mm/s])."""
    config = vehicle_config_for(name)
    config = dataclasses.replace(
        config, observer=dataclasses.replace(config.observer, boundary_layer=boundary_layer)
    )
    drive = make_drive(name)
    trace = run_estimator(SlidingModeObserver(config), drive)
    score = score_trace(drive, trace, "smo")
    rear = trace.columns["rear_cornering_stiffness"] / config.vehicle.rear_cornering_stiffness
    stiffness_chatter = float(np.sqrt(np.mean(np.diff(rear) ** 2)) * 100.0)
    v = trace.columns["lateral_velocity"]
    smooth = np.convolve(v, np.ones(11) / 11.0, mode="same")
    velocity_chatter = float(np.sqrt(np.mean((v - smooth)[10:-10] ** 2)) * 1000.0)
    return score.rear_slip_rms_deg, stiffness_chatter, velocity_chatter


DEFAULT_LAYER = ObserverTuning().boundary_layer
"""The observer's default boundary layer [m/s]."""


def default_layers() -> list[float]:
    """0 (sign), a spread of layers, and the default one, sorted."""
    return sorted({0.0, 0.02, DEFAULT_LAYER, 0.05, 0.1, 0.3})


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--layers", default=",".join(f"{x:g}" for x in default_layers()),
                        help="boundary layers [m/s], comma separated (0 = sign) "
                             "(default: %(default)s)")
    args = parser.parse_args(argv)
    layers = [float(x) for x in args.layers.split(",")]
    print(f"{'drive':<30}{'layer [m/s]':>12}{'rear RMS [deg]':>16}{'dc_r [%/step]':>15}"
          f"{'v chatter [mm/s]':>18}")
    for name in DRIVES:
        for layer in layers:
            rms, stiffness, velocity = chattering(name, layer)
            mark = "  (default)" if layer == DEFAULT_LAYER else ""
            print(f"{name:<30}{layer:>12.2f}{rms:>16.3f}{stiffness:>15.3f}{velocity:>18.2f}{mark}")


if __name__ == "__main__":
    main()
