"""``smo-can section4``: the paper's Section 4 on the LTI model, small and large lambda."""

from __future__ import annotations

import argparse
import dataclasses
from typing import Any

import numpy as np

from smo_can.cli.common import add_verb, load_vehicle
from smo_can.estimation.observer import SlidingModeObserver
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.scoring.evaluate import error_stats, run_estimator
from smo_can.sim.lti import SECTION4_EVENTS, TRUE_STIFFNESS_FACTORS, section4_drive

SMALL_LAMBDA = 0.5
"""A small virtual-measurement bandwidth [1/s], as the paper's Section 4 uses it.

On Section 4's ideal sensors (no low-frequency error d in eq. 8) smaller is
better; the default (``ObserverTuning``, 2.0) trades the derivative
information against real sensors' offsets, noise and roll pick-up."""
LARGE_LAMBDA = 20.0
"""A bandwidth at which the observer ignores the derivative information [1/s]."""


@dataclasses.dataclass(frozen=True)
class Section4Result:
    """Errors of one event at one lambda (lateral velocity in m/s)."""

    event: str
    bandwidth: float
    rms: float
    peak: float
    final: float
    """Mean |error| over the last second [m/s]."""
    peak_lateral_velocity: float
    front_stiffness_ratio: float
    """Final c_f estimate / true c_f [-]."""
    rear_stiffness_ratio: float


def section4_config(config: VehicleConfig, bandwidth: float) -> VehicleConfig:
    """``config`` as the paper's Section 4 runs it: the given bandwidth [1/s], sign() and the
    paper's two free secant stiffnesses (the LTI model's tires never saturate)."""
    return dataclasses.replace(config, observer=dataclasses.replace(
        config.observer, virtual_measurement_bandwidth=bandwidth, boundary_layer=0.0,
        saturating_tires=False))


def run_section4(config: VehicleConfig, bandwidth: float, event: str) -> Section4Result:
    """Run one Section 4 event with the given virtual-measurement bandwidth [1/s]."""
    tuned = section4_config(config, bandwidth)
    drive = section4_drive(config.vehicle, event)
    trace = run_estimator(SlidingModeObserver(tuned), drive)
    estimate = trace.columns["lateral_velocity"]
    reference = drive.reference["lateral_velocity"]
    stats = error_stats(estimate, reference, np.ones(len(drive)))
    last = drive.time >= drive.time[-1] - 1.0
    return Section4Result(
        event, bandwidth, stats.rms, stats.peak,
        float(np.mean(np.abs(estimate[last] - reference[last]))),
        float(np.max(np.abs(reference))),
        float(trace.columns["front_cornering_stiffness"][-1]
              / drive.extra["true_front_cornering_stiffness"][0]),
        float(trace.columns["rear_cornering_stiffness"][-1]
              / drive.extra["true_rear_cornering_stiffness"][0]),
    )


def _run(args: argparse.Namespace) -> int:
    config = load_vehicle(args.vehicle)
    print(
        f"Section 4: LTI bicycle model '{config.name}', ideal sensors, true stiffness "
        f"{TRUE_STIFFNESS_FACTORS[0]:.2f}/{TRUE_STIFFNESS_FACTORS[1]:.2f} x nominal"
    )
    print(f"{'event':<17}{'lambda [1/s]':>13}{'RMS [m/s]':>11}{'peak [m/s]':>12}"
          f"{'final [m/s]':>13}{'|v|max [m/s]':>14}{'cf/true':>9}{'cr/true':>9}")
    for event in SECTION4_EVENTS:
        for bandwidth in (args.small_lambda, args.large_lambda):
            r = run_section4(config, bandwidth, event)
            print(f"{event:<17}{bandwidth:>13.2f}{r.rms:>11.4f}{r.peak:>12.4f}{r.final:>13.4f}"
                  f"{r.peak_lateral_velocity:>14.4f}{r.front_stiffness_ratio:>9.3f}"
                  f"{r.rear_stiffness_ratio:>9.3f}")
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register ``section4``."""
    parser = add_verb(subparsers, "section4",
                      "run the paper's Section 4 simulation and print its error table", __doc__)
    parser.add_argument("--vehicle", help="vehicle TOML (default: the embedded sedan)")
    parser.add_argument("--small-lambda", type=float, default=SMALL_LAMBDA,
                        help="small virtual-measurement bandwidth [1/s]")
    parser.add_argument("--large-lambda", type=float, default=LARGE_LAMBDA,
                        help="large virtual-measurement bandwidth [1/s]")
    parser.set_defaults(func=_run)
