"""``smo-can log2csv``: decode a CAN log into the logged-drive CSV (or the estimate CSV).

Without ``--estimates``: the sensor and reference frames, sampled at the loop
rate through the same decoder as the daemon (bad frames rejected), from the
first tick at which every input has been seen. With ``--estimates``: the
observer's SMO_Estimate / SMO_Parameters frames, one row per estimate frame,
so a ``candump -L`` capture of the live daemon is scored like a replay.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from smo_can.can.drive_log import estimates_from_frames
from smo_can.can.logs import read_log
from smo_can.can.replay import first_complete_row, replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.common import add_can_arguments, load_can
from smo_can.drive import write_drive_csv
from smo_can.estimate_csv import write_estimate_csv
from smo_can.estimators import make_estimator
from smo_can.vehicle import load_default_vehicle_config


def _run(args: argparse.Namespace) -> int:
    config = load_can(args.config)
    if args.estimates:
        decoded = estimates_from_frames(read_log(args.log), config)
        write_estimate_csv(decoded.trace, args.output)
        print(f"{args.log}: {len(decoded.trace.time)} estimate rows to {args.output}"
              f" ({decoded.rejected} output frames rejected)")
        return 0
    vehicle = load_default_vehicle_config()  # the estimate is not used, only the decoded inputs
    processor = TickProcessor(config, make_estimator("linear", vehicle), rate=args.rate,
                              minimum_speed=vehicle.observer.minimum_speed)
    result = replay(read_log(args.log), processor)
    drive = result.drive
    first = first_complete_row(drive)
    trimmed = drive.rows(slice(first, None))
    trimmed.reference = {k: np.nan_to_num(v, nan=0.0) for k, v in trimmed.reference.items()}
    write_drive_csv(trimmed, args.output)
    d = processor.decoder.counters
    print(f"{args.log}: {len(trimmed)} rows to {args.output} (frames accepted {d.accepted}, "
          f"rejected {d.rejected}, ignored {d.ignored})")
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register ``log2csv``."""
    parser = subparsers.add_parser(
        "log2csv", help="decode a CAN log into a logged-drive (or estimate) CSV",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("log", help="CAN log, any python-can format")
    parser.add_argument("-o", "--output", required=True, help="CSV to write")
    add_can_arguments(parser)
    parser.add_argument("--rate", type=float, default=100.0, help="sampling rate [Hz] (100)")
    parser.add_argument("--estimates", action="store_true",
                        help="decode the observer's output frames instead")
    parser.set_defaults(func=_run)
