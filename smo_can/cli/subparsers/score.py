"""smo-can score: score an estimate CSV against a drive (its reference columns or frames).

ESTIMATES is an estimate CSV (smo-can estimate --csv, replay --csv, log2csv
--estimates, or another tool's with the same columns). DRIVE is a logged-drive
CSV or a CAN log with reference frames (decoded as by log2csv); without DRIVE
the estimate CSV's own reference_<role> columns are used (log2csv --estimates).
At each estimate row the drive's latest row at or before it is taken (sample and
hold, as a tick sees its frames); a row older than --max-age, an empty
reference cell or a stale reference frame is a gap that is not scored. Rows are
scored where the estimate is valid and the drive's speed is at least 5 m/s, as
estimate and replay score.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from smo_can.can.replay import MAX_GAP, first_complete_row, replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.common import add_can_arguments, add_verb, load_can, score_table
from smo_can.errors import ConfigError
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive, read_drive_csv
from smo_can.io.estimate_csv import read_estimate_csv
from smo_can.io.logs import read_log
from smo_can.io.vehicle_toml import load_default_vehicle_config
from smo_can.scoring.evaluate import drive_at, score_trace


def _max_age(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 1e6:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a time from 0 to 1e6 s")
    return value


def load_drive(path: str, config_path: str | None) -> Drive:
    """A drive CSV (``.csv`` with a drive header) or a CAN log decoded like log2csv."""
    if Path(path).suffix.lower() == ".csv":
        head = b""
        if Path(path).is_file():
            with Path(path).open("rb") as handle:
                head = handle.readline()
        if b"steering_wheel_angle" in head:
            return read_drive_csv(path)
    config = load_can(config_path)
    vehicle = load_default_vehicle_config()
    processor = TickProcessor(config, make_estimator("linear", vehicle), rate=100.0,
                              minimum_speed=vehicle.observer.minimum_speed)
    result = replay(read_log(path), processor, name=Path(path).stem, max_gap=MAX_GAP)
    drive = result.drive.rows(slice(first_complete_row(result.drive), None))
    if len(drive) == 0:
        mapping = config_path or "the bundled mapping (dbc/smo_can.toml)"
        raise ConfigError(f"{path}: no tick with every input role received, decoded with "
                          f"{mapping}; nothing to score (a capture of another layout: --config "
                          "its mapping; a capture without reference frames: score against its "
                          "drive CSV)")
    return drive


SAME_DRIVE_SPEED = 0.5
"""Median |estimate CSV's vehicle_speed - the drive's| [m/s] at the same times beyond which
the two are not one drive (the same speed sensor: they agree to its resolution)."""
SAME_DRIVE_SPAN = 0.9
"""Share of the longer of the two time spans (estimate rows, drive rows) the shorter must
cover for the two to be one drive."""


def _same_drive_warnings(estimates: str, times: np.ndarray, speed: np.ndarray | None,
                         source: str, whole: Drive, drive: Drive) -> list[str]:
    """Why the estimate CSV and the drive may not be one drive (a newcomer's probe scored a
    110 s estimate against another car's 180 s drive, and got numbers): their time spans
    differ, or (where the CSV has it) their speeds do."""
    warnings = []
    spans = (float(times[-1] - times[0]) if times.size else 0.0,
             float(whole.time[-1] - whole.time[0]) if len(whole) else 0.0)
    if min(spans) < SAME_DRIVE_SPAN * max(spans):
        warnings.append(f"{estimates} spans {spans[0]:.1f} s, {source} {spans[1]:.1f} s: not "
                        "the same drive?")
    if speed is not None:
        shared = np.isfinite(speed) & (drive.vehicle_speed > 0.0)
        off = (float(np.median(np.abs(speed[shared] - drive.vehicle_speed[shared])))
               if np.count_nonzero(shared) else math.inf)
        if off > SAME_DRIVE_SPEED:
            warnings.append(f"{estimates}'s vehicle_speed is {off:.3g} m/s (median) from "
                            f"{source}'s at the same times: not the same drive, or not on one "
                            "time base?")
    return warnings


def _run(args: argparse.Namespace) -> int:
    trace, own_reference, speed = read_estimate_csv(args.estimates)
    if args.drive is not None:
        whole = load_drive(args.drive, args.config)
        drive = drive_at(whole, trace.time, args.max_age)
        source = args.drive
        for warning in _same_drive_warnings(args.estimates, trace.time, speed, source, whole,
                                            drive):
            print(f"smo-can score: warning: {warning} The scores compare them as they are.",
                  file=sys.stderr)
    elif own_reference:
        n = len(trace.time)
        nan = np.full(n, np.nan)
        drive = Drive(trace.time, nan, nan, nan, nan,
                      np.full(n, np.inf) if speed is None else np.nan_to_num(speed, nan=0.0),
                      reference=own_reference, name=Path(args.estimates).stem)
        source = f"{args.estimates} (its reference_ columns" + (
            "; no vehicle_speed column: every valid row)" if speed is None else ")")
    else:
        raise ConfigError(f"{args.estimates}: no reference_<role> columns; name the DRIVE "
                          "(a drive CSV or a CAN log with reference frames) to score against")
    if not {"rear_slip_angle", "body_slip_angle"} & set(drive.reference):
        raise ConfigError(f"{source}: no rear_slip_angle or body_slip_angle reference; "
                          "nothing to score (a CAN log has them only as reference frames, "
                          "which csv2log writes and a car's capture has not: score against "
                          "the drive CSV beside a simulated capture)")
    drive.name = Path(args.estimates).stem
    print(f"{args.estimates}: {len(trace.time)} estimate rows scored against {source}")
    print(score_table([score_trace(drive, trace, args.estimator)]))
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register score."""
    parser = add_verb(subparsers, "score", "score an estimate CSV against a drive CSV or a CAN log",
                      __doc__)
    parser.add_argument("estimates", help="estimate CSV")
    parser.add_argument("drive", nargs="?",
                        help="drive CSV or CAN log with the reference (default: the estimate "
                             "CSV's own reference_ columns)")
    add_can_arguments(parser)
    parser.add_argument("--max-age", type=_max_age, default=None,
                        help="a drive row older than this [s] at an estimate row is a gap "
                             "(default: twice the drive's median row step)")
    parser.add_argument("--estimator", default="estimate",
                        help="name of the estimator in the table")
    parser.set_defaults(func=_run)
