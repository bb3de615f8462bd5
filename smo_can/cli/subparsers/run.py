"""``smo-can run``: the daemon (SocketCAN by default; any python-can interface by option).

It stops cleanly on SIGTERM or SIGINT. A bad command line (--rate outside 1-1000 Hz,
--health-interval not a positive number) is a usage error; a configuration error at
start-up is any file that does not load (missing, not UTF-8, not TOML, invalid, a FIFO
or a device), --state naming an input file, or the state file of a daemon still running
(the exit codes below). SIGHUP reloads the configuration in the background (the same
vehicle file: the whole observer state kept; only the tuning changed: the whole state
carried into the new tuning, the learned parameters clamped into its bounds; another
vehicle: fresh); a file that does not load is refused and logged, the old configuration
kept.

--state FILE keeps what the estimator learned (for the SMO: friction per axle,
linear-range stiffness factors, residual bias, accelerometer gain error, the bank
estimator's bias) across restarts: restored at start, written atomically every
--state-interval seconds when it changed and at stop. A state file of another
vehicle (a fingerprint of the [vehicle] parameters), estimator or version, older
than --state-max-age, with a value that is not finite or outside its tuning
bounds (a yaw-rate offset beyond a narrower limit is clamped, beyond its
physical range refused), or that does not parse is ignored with one
event=state_ignored line naming the file and the reason; the daemon starts fresh
and overwrites it. The file is written through a new temporary file beside it,
renamed over it; FILE.lock beside it is locked while the daemon runs (one
daemon per state file).
"""

from __future__ import annotations

import argparse
from typing import Any

from smo_can.cli.common import add_can_arguments, number_type, plain, rate_type, set_exits
from smo_can.daemon.events import EventLog, setup_logging
from smo_can.daemon.loop import Daemon, DaemonSettings
from smo_can.errors import SmoCanError
from smo_can.estimation.registry import ESTIMATORS
from smo_can.exit_codes import DAEMON_EXITS, EXIT_CONFIG
from smo_can.io.state_file import DEFAULT_MAX_AGE

interval_type = number_type("interval", lambda v: 0.0 < v <= 1e6,
                            "a positive number of seconds up to 1e6")
"""``--health-interval``: seconds (NaN never logged a health line, -1 one every tick)."""


def settings_from_args(args: argparse.Namespace) -> DaemonSettings:
    """DaemonSettings from the parsed arguments."""
    return DaemonSettings(
        config=args.config, vehicle=args.vehicle, interface=args.interface, channel=args.channel,
        rate=args.rate, estimator=args.estimator, health_interval=args.health_interval,
        state=args.state, state_interval=args.state_interval,
        state_max_age=args.state_max_age * 86400.0,
    )


def _run(args: argparse.Namespace) -> int:
    setup_logging()
    events = EventLog()
    if not (args.state_interval > 0.0 and args.state_max_age > 0.0):  # NaN too
        events.error("config_error", error=f"--state-interval {args.state_interval} and "
                     f"--state-max-age {args.state_max_age}: expected positive numbers")
        return EXIT_CONFIG
    try:
        daemon = Daemon(settings_from_args(args), events=events)
    except SmoCanError as exc:  # every loading failure is a ConfigError (daemon.loop)
        events.error("config_error", error=str(exc))
        return EXIT_CONFIG
    daemon.install_signal_handlers()
    return daemon.run()


def add_subparser(subparsers: Any) -> None:
    """Register ``run``."""
    parser = subparsers.add_parser("run", help="run the estimator daemon on a CAN bus",
                                   description=plain(__doc__),
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    set_exits(parser, DAEMON_EXITS)
    add_can_arguments(parser)
    parser.add_argument("--vehicle", help="vehicle TOML (default: the embedded sedan)")
    parser.add_argument("--interface", default="socketcan",
                        help="python-can interface (socketcan; virtual for tests)")
    parser.add_argument("--channel", default="can0", help="CAN channel (can0)")
    parser.add_argument("--rate", type=rate_type, default=100.0,
                        help="loop rate [Hz], 1 to 1000 (100)")
    parser.add_argument("--estimator", default="smo", choices=list(ESTIMATORS))
    parser.add_argument("--health-interval", type=interval_type, default=10.0,
                        help="seconds between health lines (10)")
    parser.add_argument("--state", metavar="FILE",
                        help="state file of the learned parameters (JSON), kept across restarts "
                             "(default: none)")
    parser.add_argument("--state-interval", type=float, default=5.0, metavar="SECONDS",
                        help="seconds between state file writes (5)")
    parser.add_argument("--state-max-age", type=float, default=DEFAULT_MAX_AGE / 86400.0,
                        metavar="DAYS",
                        help=f"ignore a state file older than this (days, "
                             f"{DEFAULT_MAX_AGE / 86400.0:g})")
    parser.set_defaults(func=_run)
