"""The ``smo-can`` command: one sub-command per module in :mod:`smo_can.cli.subparsers`."""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Sequence

from smo_can import __version__
from smo_can.cli.common import HelpFormatter, every_exit_code
from smo_can.cli.subparsers import (
    csv2log,
    demo,
    draft,
    estimate,
    inspect,
    log2csv,
    maneuvers,
    replay,
    run,
    score,
    section4,
    simulate,
    tune,
)
from smo_can.errors import SmoCanError
from smo_can.exit_codes import EXIT_CONFIG, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE

_SUBCOMMANDS = (run, demo, section4, simulate, estimate, maneuvers, csv2log, replay, draft,
                inspect, log2csv, score, tune)


class _VersionAction(argparse.Action):
    """``--version``: the version and the estimator's build (pure Python or compiled),
    looked up only when asked (it imports the estimator's modules)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        from smo_can.estimation import build_description

        print(f"smo-can {__version__} ({build_description()})")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command registered."""
    parser = argparse.ArgumentParser(
        prog="smo-can",
        description="Lateral velocity and side slip estimation from ESC sensors "
        "(Tseng's adaptive sliding-mode observer).",
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action=_VersionAction, nargs=0,
                        help="print the version and how the estimator runs, and exit")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for module in _SUBCOMMANDS:
        module.add_subparser(subparsers)
    parser.epilog = _exit_codes(subparsers.choices)
    return parser


def _exit_codes(verbs: dict[str, argparse.ArgumentParser]) -> str:
    """The top-level help's exit codes, each with the verbs that return it (each verb's own
    list: its ``exit_codes`` default, :func:`smo_can.cli.common.set_exits`)."""
    returned_by: dict[int, list[str]] = {}
    for name, verb in verbs.items():
        for code in verb.get_default("exit_codes"):
            returned_by.setdefault(code, []).append(name)
    return every_exit_code(returned_by, list(verbs))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code (2: usage, 3: a bad file or input, 70: a
    bug)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: usage errors (2), --help and --version (0)
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    try:
        result: int = args.func(args)
    except SmoCanError as exc:
        print(f"smo-can {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    except BrokenPipeError:  # e.g. piped into head
        return EXIT_OK
    except KeyboardInterrupt:  # Ctrl-C in a batch verb (the daemon's verbs stop cleanly on it)
        print(f"smo-can {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception:  # a bug: its traceback, and a code no verb gives otherwise
        traceback.print_exc()
        print(f"smo-can {args.command}: internal error (a bug of smo-can, traceback above); "
              "please report it with the command line", file=sys.stderr)
        return EXIT_INTERNAL
    return result


if __name__ == "__main__":
    sys.exit(main())
