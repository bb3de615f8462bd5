"""``smo-can estimate``: run an estimator over a logged-drive CSV.

Writes the estimate CSV and, when the drive has reference columns, prints
the RMS/peak error summary. The vehicle TOML defaults to the one beside the
drive (same name, ``.toml``), else the embedded default vehicle. The CSV is
written to a temporary file and renamed when complete; it must not be an input.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from smo_can.cli.common import (
    STDOUT,
    add_verb,
    check_csv_output,
    check_outputs,
    load_vehicle,
    output_file,
    score_table,
)
from smo_can.estimation.registry import ESTIMATORS, make_estimator
from smo_can.io.drive_csv import read_drive_csv
from smo_can.io.estimate_csv import write_estimate_csv
from smo_can.io.vehicle_toml import vehicle_beside
from smo_can.scoring.evaluate import run_estimator, score_trace


def _run(args: argparse.Namespace) -> int:
    vehicle_path = vehicle_beside(args.drive, args.vehicle)
    check_csv_output(args.csv, "--csv")
    check_outputs([args.csv], [args.drive, vehicle_path])
    drive = read_drive_csv(args.drive)
    config = load_vehicle(vehicle_path)
    report = sys.stderr if args.csv == STDOUT else sys.stdout
    print(f"{drive.name}: {len(drive)} rows, vehicle {vehicle_path or '<embedded default>'}",
          file=report)
    estimators = args.estimator or ["smo"]
    scores = []
    for name in estimators:
        trace = run_estimator(make_estimator(name, config), drive)
        if args.csv is not None and name == estimators[0]:
            with output_file(args.csv) as temporary:
                write_estimate_csv(trace, temporary, all_columns=args.all_columns)
            print(f"wrote {args.csv} ({name})", file=report)
        scores.append(score_trace(drive, trace, name))
    if "rear_slip_angle" in drive.reference or "body_slip_angle" in drive.reference:
        print(score_table(scores), file=report)
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register ``estimate``."""
    parser = add_verb(subparsers, "estimate", "run estimators over a logged-drive CSV", __doc__)
    parser.add_argument("drive", help="logged-drive CSV")
    parser.add_argument("--vehicle", help="vehicle TOML (default: DRIVE.toml beside the drive, "
                                          "else the embedded sedan)")
    parser.add_argument(
        "--estimator", action="append", choices=list(ESTIMATORS),
        help="estimator (repeat to compare several; the first one is written; default smo)",
    )
    parser.add_argument("--csv", help="write the estimate CSV here ('-': stdout)")
    parser.add_argument("--all-columns", action="store_true",
                        help="add front_slip_angle, virtual_lateral_velocity, bank_angle")
    parser.set_defaults(func=_run)
