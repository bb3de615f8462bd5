"""smo-can log2csv: decode a CAN log into the logged-drive CSV (or the estimate CSV).

Without --estimates: the sensor and reference frames, sampled at the loop
rate through the same decoder as the daemon (bad frames rejected), from the
first tick at which every input has been seen (a later tick without every
input, e.g. after a jump of the clock, is left out); times are rounded to the
microsecond (a log's resolution), and a reference that is absent or stale
(no frame with it for stale_periods of its period) is an empty cell (a gap,
not scored).

With --estimates: the observer's SMO_Estimate / SMO_Parameters / SMO_Trust
frames, one row per estimate frame with the other frames of its tick (a tick
without SMO_Parameters: the latest before it; the bounds, road friction and
friction utilization nan where NotAvailable, or in a log without SMO_Trust
frames), with the reference at that time as reference_<role> columns and the measured
vehicle_speed (when the capture has reference frames), and the error summary:
a candump -L capture of the live daemon is scored like a replay.

A jump of the log's clock is reported and bridged as in smo-can replay. A log
without a single usable frame is an error (exit 3). The CSV is written to a
temporary file and renamed when complete; -o - writes it to stdout.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from smo_can.can.drive_log import score_capture
from smo_can.can.replay import (
    MAX_GAP,
    complete_rows,
    first_complete_row,
    replay_log,
)
from smo_can.can.schema import ESTIMATE_MESSAGE
from smo_can.can.tick import TickProcessor
from smo_can.cli.common import (
    STDOUT,
    add_can_arguments,
    add_input_channel_argument,
    add_verb,
    check_csv_output,
    check_outputs,
    config_files,
    decoding_lines,
    frames_summary,
    gap_type,
    load_can,
    output_file,
    rate_type,
    score_table,
)
from smo_can.cli.subparsers.replay import no_usable_frame
from smo_can.errors import ConfigError
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import write_drive_csv
from smo_can.io.estimate_csv import write_estimate_csv
from smo_can.io.logs import read_log
from smo_can.io.vehicle_toml import load_default_vehicle_config
from smo_can.scoring.evaluate import score_trace

TIME_DECIMALS = 6
"""log2csv's times are rounded to this many decimals [s] (a log's microseconds)."""


def _run(args: argparse.Namespace) -> int:
    config = load_can(args.config)
    check_csv_output(args.output, "-o")
    check_outputs([args.output], [args.log, args.config, *config_files(config)])
    report = sys.stderr if args.output == STDOUT else sys.stdout
    if args.estimates:
        drive, trace = score_capture(read_log(args.log), config)
        if len(trace.time) == 0:
            raise ConfigError(f"{args.log}: no intact {ESTIMATE_MESSAGE} frame; nothing to write")
        with output_file(args.output) as target:
            write_estimate_csv(trace, target, reference=drive.reference,
                               speed=drive.vehicle_speed if drive.reference else None)
        print(f"{args.log}: {len(trace.time)} estimate rows to {args.output} (reference: "
              f"{', '.join(drive.reference) or 'none'})", file=report)
        if drive.reference:
            print(score_table([score_trace(drive, trace, "capture")]), file=report)
        return 0
    vehicle = load_default_vehicle_config()  # the estimate is not used, only the decoded inputs
    processor = TickProcessor(config, make_estimator("linear", vehicle), rate=args.rate,
                              minimum_speed=vehicle.observer.minimum_speed, encode_frames=False)
    result = replay_log(args.log, processor, max_gap=args.max_gap,
                        input_channel=args.input_channel)
    for line in decoding_lines(args.log, result, processor):
        print(line, file=report)
    d = processor.decoder.counters
    if d.accepted == 0:
        raise no_usable_frame(args.log, result, processor)
    drive = result.drive
    first = first_complete_row(drive)
    trimmed = drive.rows(slice(first, None))
    complete = complete_rows(trimmed)
    dropped = int(np.count_nonzero(~complete))
    trimmed = trimmed.rows(complete)
    if len(trimmed) == 0:
        raise ConfigError(f"{args.log}: no tick with every input role received ({d.accepted} "
                          "frames accepted); nothing to write")
    trimmed.time = np.round(trimmed.time, TIME_DECIMALS)
    with output_file(args.output) as target:
        write_drive_csv(trimmed, target)
    print(f"{args.log}: {len(trimmed)} rows to {args.output}, {frames_summary(result, processor)}, "
          f"bad timestamps {result.bad_timestamps}"
          + (f"; {dropped} ticks with a stale input left out (a gap)" if dropped else ""),
          file=report)
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register log2csv."""
    parser = add_verb(subparsers, "log2csv",
                      "decode a CAN log into a logged-drive (or estimate) CSV", __doc__)
    parser.add_argument("log", help="CAN log, any format python-can reads")
    parser.add_argument("-o", "--output", required=True, help="CSV to write ('-': stdout)")
    add_can_arguments(parser)
    parser.add_argument("--rate", type=rate_type, default=100.0,
                        help="sampling rate [Hz], 1 to 1000")
    parser.add_argument("--max-gap", type=gap_type, default=MAX_GAP,
                        help="a longer jump of the log's clock [s] is bridged")
    add_input_channel_argument(parser)
    parser.add_argument("--estimates", action="store_true",
                        help="decode the observer's output frames, with the reference and "
                             "the error summary")
    parser.set_defaults(func=_run)
