"""``smo-can maneuvers``: list the maneuver library."""

from __future__ import annotations

import argparse
from typing import Any

from smo_can.cli.common import add_verb
from smo_can.exit_codes import EXIT_OK, EXIT_USAGE
from smo_can.sim.maneuvers import MANEUVERS


def _run(args: argparse.Namespace) -> int:
    width = max(len(name) for name in MANEUVERS)
    for maneuver in MANEUVERS.values():
        print(f"{maneuver.name:<{width}}  {maneuver.group:<13}  {maneuver.description}")
    return EXIT_OK


def add_subparser(subparsers: Any) -> None:
    """Register ``maneuvers``."""
    parser = add_verb(subparsers, "maneuvers", "list the simulated maneuvers", __doc__,
                      exits=(EXIT_OK, EXIT_USAGE))  # no file read: never EXIT_CONFIG
    parser.set_defaults(func=_run)
