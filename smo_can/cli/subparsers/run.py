"""``smo-can run``: the daemon (SocketCAN by default; any python-can interface by option).

Exit codes: 0 stopped cleanly (SIGTERM/SIGINT), 3 configuration error at
start-up (any file that does not load: missing, not UTF-8, not TOML, invalid),
4 the bus could not be opened at start-up. SIGHUP reloads the configuration in
the background (keeping the observer state when the vehicle is unchanged); a
file that does not load is refused and logged, the old configuration kept.
"""

from __future__ import annotations

import argparse
from typing import Any

from smo_can.cli.common import add_can_arguments
from smo_can.daemon.events import EventLog, setup_logging
from smo_can.daemon.loop import Daemon, DaemonSettings
from smo_can.errors import SmoCanError
from smo_can.estimators import ESTIMATORS
from smo_can.exit_codes import EXIT_CONFIG


def settings_from_args(args: argparse.Namespace) -> DaemonSettings:
    """DaemonSettings from the parsed arguments."""
    return DaemonSettings(
        config=args.config, vehicle=args.vehicle, interface=args.interface, channel=args.channel,
        rate=args.rate, estimator=args.estimator, health_interval=args.health_interval,
    )


def _run(args: argparse.Namespace) -> int:
    setup_logging()
    events = EventLog()
    if not 1.0 <= args.rate <= 2000.0:
        events.error("config_error", error=f"--rate {args.rate}: expected 1..2000 Hz")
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
                                   description=__doc__,
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    add_can_arguments(parser)
    parser.add_argument("--vehicle", help="vehicle TOML (default: the embedded sedan)")
    parser.add_argument("--interface", default="socketcan",
                        help="python-can interface (socketcan; virtual for tests)")
    parser.add_argument("--channel", default="can0", help="CAN channel (can0)")
    parser.add_argument("--rate", type=float, default=100.0, help="loop rate [Hz] (100)")
    parser.add_argument("--estimator", default="smo", choices=list(ESTIMATORS))
    parser.add_argument("--health-interval", type=float, default=10.0,
                        help="seconds between health lines (10)")
    parser.set_defaults(func=_run)
