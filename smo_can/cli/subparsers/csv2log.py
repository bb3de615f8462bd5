"""``smo-can csv2log``: encode a logged-drive CSV into CAN frames (counters, CRCs, timing).

Every input message goes out at its own cycle time (GenMsgCycleTime) with the
latest CSV row at or before that time; reference columns go into the
reference frame. The output format follows the suffix: ``.log`` is candump
``-L`` (for canplayer and ``cantools decode``), ``.asc``, ``.blf`` ... any
python-can writer.
"""

from __future__ import annotations

import argparse
from typing import Any

from smo_can.can.drive_log import frames_from_drive
from smo_can.can.logs import frame, open_log_writer
from smo_can.cli.common import add_can_arguments, load_can
from smo_can.drive import read_drive_csv


def _run(args: argparse.Namespace) -> int:
    config = load_can(args.config, args.dbc)
    drive = read_drive_csv(args.drive)
    writer = open_log_writer(args.output)
    count = 0
    try:
        for t, arbitration_id, data in frames_from_drive(drive, config,
                                                         references=not args.no_reference):
            writer.on_message_received(frame(arbitration_id, data, args.start + t, args.channel))
            count += 1
    finally:
        writer.stop()
    print(f"{args.drive}: wrote {count} frames ({drive.time[-1] - drive.time[0]:.2f} s) "
          f"to {args.output}")
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register ``csv2log``."""
    parser = subparsers.add_parser(
        "csv2log", help="encode a logged-drive CSV into a CAN log", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("drive", help="logged-drive CSV")
    parser.add_argument("-o", "--output", required=True, help="log file (.log, .asc, .blf, ...)")
    add_can_arguments(parser)
    parser.add_argument("--dbc", help="DBC replacing the config's [can] dbc")
    parser.add_argument("--channel", default="can0", help="channel name in the log (can0)")
    parser.add_argument("--start", type=float, default=0.0,
                        help="timestamp of the drive's time 0 [s] (default 0)")
    parser.add_argument("--no-reference", action="store_true", help="leave out reference frames")
    parser.set_defaults(func=_run)
