"""``smo-can csv2log``: encode a logged-drive CSV into CAN frames (counters, CRCs, timing).

Every input message goes out at the rows' own times, at most once per cycle
time (GenMsgCycleTime); where rows are sparser than a message's cycle the latest
row is repeated at the cycle time. Reference columns go into the reference
frame; a reference column that is missing (no bank_angle) or an empty cell is
sent as the signal's NotAvailable value, and a row without any reference sends
no reference frame. The output format follows the suffix: ``.log`` is candump
``-L`` (for canplayer and ``cantools decode``), ``.asc``, ``.blf``, ``.csv``,
``.trc``, ``.db``, ``.mf4`` (extra mf4), ``.log.gz`` ...: any python-can writer.
A step between rows longer than ``--max-gap`` is reported
and left as a silence in the log (no frames are sent across it). The log is
written to a temporary file and renamed when complete.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from smo_can.can.drive_log import MAX_GAP, drive_frames, drive_gaps, uncarried_inputs
from smo_can.cli.common import (
    STDOUT,
    add_can_arguments,
    add_verb,
    check_outputs,
    config_files,
    gap_type,
    load_can,
    output_file,
    start_type,
)
from smo_can.daemon.loop import DaemonSettings
from smo_can.errors import ConfigError
from smo_can.io.drive_csv import TIME_LIMIT, read_drive_csv
from smo_can.io.logs import check_fd_log, check_log_writable, frame, open_log_writer


def _run(args: argparse.Namespace) -> int:
    config = load_can(args.config, args.dbc)
    check_outputs([args.output], [args.drive, args.config, args.dbc, *config_files(config)])
    if config.fd_messages:
        check_fd_log(args.output, ", ".join(config.fd_messages))
    if args.output != STDOUT:
        check_log_writable(args.output)  # on the user's path, not the temporary file's
    drive = read_drive_csv(args.drive)
    for t in (float(drive.time[0]), float(drive.time[-1])):
        if abs(args.start + t) > TIME_LIMIT:
            raise ConfigError(f"{args.drive}: --start {args.start:g} s + drive time {t:g} s is "
                              f"beyond the timestamp limit +-{TIME_LIMIT:g} s")
    report = sys.stderr if args.output == STDOUT else sys.stdout
    for row, before, after in drive_gaps(drive, args.max_gap):
        print(f"{args.drive}: rows {row + 1}-{row + 2}: time jumps {after - before:+.6g} s "
              f"({before:.6f} -> {after:.6f} s, beyond --max-gap {args.max_gap:g} s); "
              "no frames are sent across it", file=report)
    count = 0
    fd = config.fd_keys
    with output_file(args.output, ".log") as temporary:
        writer = open_log_writer(temporary)
        try:
            for t, arbitration_id, data, extended in drive_frames(
                drive, config, references=not args.no_reference, max_gap=args.max_gap
            ):
                writer.on_message_received(frame(arbitration_id, data, args.start + t,
                                                 args.channel, is_extended_id=extended,
                                                 is_fd=(arbitration_id, extended) in fd))
                count += 1
        finally:
            writer.stop()
    print(f"{args.drive}: wrote {count} frames ({drive.time[-1] - drive.time[0]:.2f} s) "
          f"to {args.output}", file=report)
    for warning in uncarried_inputs(drive, config):
        print(f"smo-can csv2log: warning: {warning}", file=sys.stderr)
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register ``csv2log``."""
    parser = add_verb(subparsers, "csv2log", "encode a logged-drive CSV into a CAN log", __doc__)
    parser.add_argument("drive", help="logged-drive CSV")
    parser.add_argument("-o", "--output", required=True,
                        help="log file, any format python-can writes (.log candump -L, .asc, "
                             ".blf, .csv, .trc, .db, .mf4; .gz compressed; '-': candump -L "
                             "on stdout)")
    add_can_arguments(parser)
    parser.add_argument("--dbc", help="DBC replacing the config's [can] dbc")
    parser.add_argument("--channel", default=DaemonSettings().channel,
                        help="channel name in the log")
    parser.add_argument("--start", type=start_type, default=0.0,
                        help="timestamp of the drive's time 0 [s]")
    parser.add_argument("--max-gap", type=gap_type, default=MAX_GAP,
                        help="a longer step between rows [s] is a gap without frames")
    parser.add_argument("--no-reference", action="store_true", help="leave out reference frames")
    parser.set_defaults(func=_run)
