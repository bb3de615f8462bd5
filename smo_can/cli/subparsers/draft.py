"""``smo-can draft``: a first mapping of your car's DBC, from its signal names and units.

For each input role the signal whose name says what it is (STEER_ANGLE, SAS_Angle,
LWI_Lenkradwinkel; YAW_RATE, ESP_Gierrate; LAT_ACCEL, ACCEL_Y ...) with the scale its unit
gives (deg, deg/s, g, km/h to SI), a sign bit beside it as reverse_signal (VW's VZ), the
speed from the rear wheels where no vehicle speed is named, and for opendbc's DBCs the
checksum family and counter opendbc itself checks (Toyota, Honda, Hyundai / Kia CAN's wheel
speeds, Hyundai CAN FD, FCA Giorgio, VW MQB with its data IDs). Other candidates are listed
as comments. It is a draft: which candidate is your car's sensor, and every sign, are for
``smo-can inspect`` on a capture of the car, which names each fix. Bits a DBC names
otherwise are drafted where they are known (a Honda's yaw rate in KINEMATICS.LAT_ACCEL); a
role no signal is named as is left for you.
A file at -o that is not this same draft, nor a draft of the same DBC left as written (your
edited mapping, a kept draft of another car), is never replaced.

  smo-can draft opendbc:hyundai_canfd_generated -o my-can.toml
  smo-can inspect capture.log --config my-can.toml --vehicle my-car.toml
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from smo_can.can.dbc import OPENDBC_PREFIX, load_dbc
from smo_can.can.draft import draft_mapping, draft_toml, replaces_draft
from smo_can.cli.common import STDOUT, add_verb, check_outputs, check_replaceable, output_file
from smo_can.exit_codes import EXIT_CONFIG, EXIT_OK, EXIT_USAGE


def _dbc_name(dbc: str, output: str) -> str:
    """How the mapping names the DBC: ``opendbc:NAME``, or its path from the mapping's
    folder (where the loader looks first)."""
    if dbc.startswith(OPENDBC_PREFIX):
        return dbc
    folder = Path.cwd() if output == STDOUT else Path(output).resolve().parent
    try:
        return Path(os.path.relpath(Path(dbc).resolve(), folder)).as_posix()
    except ValueError:  # another drive (Windows)
        return str(Path(dbc).resolve())


def _run(args: argparse.Namespace) -> int:
    check_outputs([args.output], [None if args.dbc.startswith(OPENDBC_PREFIX) else args.dbc])
    loaded = load_dbc(args.dbc, base=Path.cwd(), used=())
    draft = draft_mapping(loaded.database, _dbc_name(args.dbc, args.output))
    text = draft_toml(draft)
    if args.output != STDOUT:
        check_replaceable(args.output, text, "this draft", "remove it first, or draft to "
                          "another -o (then diff the two)",
                          written_before=lambda old: replaces_draft(text, old))
    with output_file(args.output, ".toml") as temporary:
        temporary.write_text(text, encoding="utf-8")
    report = sys.stderr if args.output == STDOUT else sys.stdout
    for role in draft.roles:
        chosen = role.chosen
        found = ("none named so: map it by hand" if chosen is None else
                 f"{chosen.where}" + (f" + {chosen.fraction}" if chosen.fraction else "")
                 + f" [{chosen.unit_said}]"
                 + ("; its scale to give (unit unknown)" if chosen.scale is None else "")
                 + (f"; the DBC doubts it: {chosen.doubt!r}" if chosen.doubt else "")
                 + (f", {len(role.others)} other candidate(s) in comments" if role.others else ""))
        print(f"{role.role}: {found}", file=report)
    checked = [m.message for m in draft.messages if m.algorithm is not None]
    if checked:
        legacy = any(m.algorithm == "hyundai" for m in draft.messages)
        print(f"checksums as opendbc checks them: {', '.join(checked)}"
              + (" (but not on its legacy cars: see the mapping's comment)" if legacy else ""),
              file=report)
    mapping = "THIS.toml" if args.output == STDOUT else args.output
    print(f"{'the mapping' if args.output == STDOUT else args.output}: drafted; its signs are "
          f"not checked: smo-can inspect CAPTURE.log --config {mapping} --vehicle YOUR-CAR.toml",
          file=report)
    return EXIT_OK


def add_subparser(subparsers: Any) -> None:
    """Register ``draft``."""
    parser = add_verb(subparsers, "draft", "draft a CAN mapping of a DBC from its signal names",
                      __doc__, exits=(EXIT_OK, EXIT_USAGE, EXIT_CONFIG))
    parser.add_argument("dbc", help="the car's DBC: a file, or opendbc:NAME")
    parser.add_argument("-o", "--output", required=True,
                        help="the mapping TOML to write ('-': standard output)")
    parser.set_defaults(func=_run)
