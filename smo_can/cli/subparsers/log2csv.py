"""``smo-can log2csv``: decode a CAN log into the logged-drive CSV (or the estimate CSV).

Without ``--estimates``: the sensor and reference frames, sampled at the loop
rate through the same decoder as the daemon (bad frames rejected), from the
first tick at which every input has been seen. With ``--estimates``: the
observer's SMO_Estimate / SMO_Parameters frames, one row per estimate frame,
so a ``candump -L`` capture of the live daemon is scored like a replay.
A jump of the log's clock is reported and bridged as in ``smo-can replay``.
A log without a single usable frame is an error (exit 3). The CSV is written
to a temporary file and renamed when complete.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from smo_can.can.drive_log import estimates_from_frames
from smo_can.can.logs import read_log
from smo_can.can.replay import MAX_GAP, describe_discontinuities, first_complete_row, replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.common import (
    add_can_arguments,
    atomic_output,
    check_outputs,
    config_files,
    gap_type,
    load_can,
    rate_type,
)
from smo_can.cli.subparsers.replay import no_usable_frame
from smo_can.drive import write_drive_csv
from smo_can.errors import ConfigError
from smo_can.estimate_csv import write_estimate_csv
from smo_can.estimators import make_estimator
from smo_can.vehicle import load_default_vehicle_config


def _run(args: argparse.Namespace) -> int:
    config = load_can(args.config)
    check_outputs([args.output], [args.log, args.config, *config_files(config)])
    if args.estimates:
        decoded = estimates_from_frames(read_log(args.log), config)
        if len(decoded.trace.time) == 0:
            raise ConfigError(f"{args.log}: no intact SMO_Estimate frame "
                              f"({decoded.rejected} output frames rejected); nothing to write")
        with atomic_output(args.output) as temporary:
            write_estimate_csv(decoded.trace, temporary)
        print(f"{args.log}: {len(decoded.trace.time)} estimate rows to {args.output}"
              f" ({decoded.rejected} output frames rejected)")
        return 0
    vehicle = load_default_vehicle_config()  # the estimate is not used, only the decoded inputs
    processor = TickProcessor(config, make_estimator("linear", vehicle), rate=args.rate,
                              minimum_speed=vehicle.observer.minimum_speed)
    result = replay(read_log(args.log), processor, max_gap=args.max_gap)
    for line in describe_discontinuities(args.log, result.discontinuities):
        print(line)
    d = processor.decoder.counters
    if d.accepted == 0:
        raise no_usable_frame(args.log, result.frames_read, processor)
    drive = result.drive
    first = first_complete_row(drive)
    trimmed = drive.rows(slice(first, None))
    if len(trimmed) == 0:
        raise ConfigError(f"{args.log}: no tick with every input role received ({d.accepted} "
                          "frames accepted); nothing to write")
    trimmed.reference = {k: np.nan_to_num(v, nan=0.0) for k, v in trimmed.reference.items()}
    write_drive_csv(trimmed, args.output)  # atomic
    print(f"{args.log}: {len(trimmed)} rows to {args.output} (frames accepted {d.accepted}, "
          f"rejected {d.rejected}, ignored {d.ignored} of which {d.lookalikes} 11/29-bit "
          f"look-alikes, bad timestamps {result.bad_timestamps})")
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
    parser.add_argument("--rate", type=rate_type, default=100.0,
                        help="sampling rate [Hz], 1 to 1000 (100)")
    parser.add_argument("--max-gap", type=gap_type, default=MAX_GAP,
                        help=f"a longer jump of the log's clock [s] is bridged (default "
                             f"{MAX_GAP:g})")
    parser.add_argument("--estimates", action="store_true",
                        help="decode the observer's output frames instead")
    parser.set_defaults(func=_run)
