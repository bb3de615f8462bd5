"""smo-can inspect: check a CAN mapping against a capture of the car, the first thing to run.

Decodes the log as smo-can replay does and reports, per mapped role: its message's frames,
period and jitter, its values in SI units, its stale ticks; then what the data say of the
mapping: the signs and gains of the inputs against each other (steering against yaw rate,
low-passed a_y against u r, a_x against du/dt, the rear wheel-speed difference against the
yaw rate where the DBC has the wheel speeds), the yaw-rate offset at standstill, the a_y
offset on straights, the speed against the wheel speeds, each kind of reject with its
message, signal and a value, and checksums that fail or go unchecked. Each finding names
the role and its fix (a flipped sign: the scale to use). Ends with the TOML lines that pin
the periods it measured.

Exit 0: the mapping and the capture agree; 1: findings; 3: a bad file.
"""

from __future__ import annotations

import argparse
from typing import Any

from smo_can.can.inspect import inspect_log
from smo_can.can.replay import MAX_GAP
from smo_can.cli.common import (
    add_can_arguments,
    add_input_channel_argument,
    add_verb,
    frames_summary,
    gap_type,
    load_can,
    load_vehicle,
    rate_type,
)
from smo_can.cli.subparsers.replay import no_usable_frame
from smo_can.exit_codes import COMMON_EXITS, EXIT_FINDINGS, EXIT_OK
from smo_can.io.vehicle_toml import vehicle_beside


def _run(args: argparse.Namespace) -> int:
    config = load_can(args.config, warn=False)  # (its warnings are among the notes)
    vehicle_path = vehicle_beside(args.log, args.vehicle)  # (as replay finds it)
    vehicle = load_vehicle(vehicle_path)
    found = inspect_log(args.log, config, vehicle, rate=args.rate,
                        input_channel=args.input_channel, max_gap=args.max_gap)
    result = found.result
    if found.processor.decoder.counters.accepted == 0:
        raise no_usable_frame(args.log, result, found.processor)
    print(f"{args.log}: {config.source} ({config.dbc_source or 'smo_can.dbc'}), vehicle "
          f"{vehicle_path or '<embedded default>'}; {len(result.drive)} ticks at "
          f"{args.rate:g} Hz, {frames_summary(result, found.processor)}")
    print("roles:")
    for report in found.roles:
        print(f"  {report.describe()}")
    print("checks:")
    for check in found.checks.values():
        print(f"  {check.describe()}")
    if found.notes:
        print("notes:")
        for note in found.notes:
            print(f"  {note}")
    if found.pins:
        print("periods measured: pin them by adding each line to its [messages.NAME] table "
              "(a new table where the config has none):")
        for pin in found.pins:
            print(f"  {pin}")
    if not found.issues:
        print(f"findings: none, but {found.unjudged}" if found.unjudged else
              "findings: none: the mapping and the capture agree")
        return EXIT_OK
    print(f"findings ({len(found.issues)}):")
    for issue in found.issues:
        print("  " + issue.describe().replace("\n", "\n  "))
    return EXIT_FINDINGS


def add_subparser(subparsers: Any) -> None:
    """Register ``inspect``."""
    parser = add_verb(subparsers, "inspect", "check a CAN mapping against a capture of the car",
                      __doc__, exits=(*COMMON_EXITS, EXIT_FINDINGS))
    parser.add_argument("log", help="CAN log of the car's bus, any format python-can reads")
    add_can_arguments(parser)
    parser.add_argument("--vehicle", help="vehicle TOML (default: LOG.toml beside the log, as "
                                          "replay takes it, else the embedded sedan; the checks "
                                          "use its wheelbase and steering ratio)")
    parser.add_argument("--rate", type=rate_type, default=100.0,
                        help="tick rate [Hz], 1 to 1000")
    parser.add_argument("--max-gap", type=gap_type, default=MAX_GAP,
                        help="a longer jump of the log's clock [s] is bridged")
    add_input_channel_argument(parser)
    parser.set_defaults(func=_run)
