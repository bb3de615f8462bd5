"""``smo-can tune``: score every drive with every combination of a tuning grid, on Dask.

Each drive (a logged-drive CSV, or a CAN log with reference frames; a directory means
every drive in it) times each combination of the ``--grid`` axes is one task; the client
reads the drives and ships them with the tasks, so the workers need the package, not the
files. Without ``--scheduler`` the tasks run on a local Dask cluster of ``--workers``
processes (default: one per core; 0: in this process, without Dask); with it, on that
cluster (``dask scheduler`` / ``dask worker``, Kubernetes, Slurm, ...). The results are the
same bit for bit wherever they run.

RESULTS.csv has one row per drive and combination: ``drive``, one column per grid key as
given, ``rear_slip_angle_rms``, ``rear_slip_angle_peak``, ``body_slip_angle_rms``,
``body_slip_angle_peak`` [deg] (empty: not scored) and ``error`` (why a drive failed: its
rows only; the exit status is then 3, the outputs are still written). The combinations
are printed ranked by the mean of ``--metric`` over the drives, each with its worst
drive; ``--best-toml`` writes the vehicle TOML with the best one.

A drive is scored exactly as ``smo-can estimate`` (a CSV) or ``smo-can replay`` (a log)
scores it: its vehicle is ``--vehicle``, else ``DRIVE.toml`` beside it, else the embedded
default, with the combination's values set.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from smo_can.can.replay import MAX_GAP
from smo_can.cli.common import add_verb, atomic_output, check_outputs, gap_type, rate_type
from smo_can.daemon.loop import DaemonSettings
from smo_can.errors import ConfigError
from smo_can.estimation.registry import ESTIMATORS
from smo_can.exit_codes import EXIT_CONFIG, EXIT_USAGE
from smo_can.io.toml_files import read_toml
from smo_can.io.vehicle_toml import load_vehicle_config
from smo_can.tuning.engine import MAX_WORKERS, open_engine, terminal_progress
from smo_can.tuning.grid import GridAxis, parse_axis, tuned_vehicle_toml
from smo_can.tuning.results import Metric, parse_metric, rank, ranking_table, write_results_csv
from smo_can.tuning.sweep import prepare_sweep, run_sweep


def grid_type(text: str) -> GridAxis:
    """``--grid TABLE.KEY=V1,V2,...``."""
    try:
        return parse_axis(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def metric_type(text: str) -> Metric:
    """``--metric QUANTITY:rms|peak``."""
    try:
        return parse_metric(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def workers_type(text: str) -> int:
    """``--workers``: 0 (this process) to 256."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number of worker processes "
                                         f"from 0 (this process, no Dask) to {MAX_WORKERS}")
    return value


def _run(args: argparse.Namespace) -> int:
    axes: list[GridAxis] = args.grid
    if args.best_toml is not None and args.vehicle is None:
        print("smo-can tune: error: --best-toml needs --vehicle (the TOML it tunes)",
              file=sys.stderr)
        return EXIT_USAGE
    check_outputs([args.output, args.best_toml], [*args.drives, args.vehicle, args.config])
    sweep = prepare_sweep(args.drives, axes, vehicle=args.vehicle, can_config=args.config,
                          rate=args.rate, max_gap=args.max_gap)
    # the drives found in directories and the vehicle TOMLs beside drives are inputs too
    check_outputs([args.output, args.best_toml],
                  [*(d.label for d in sweep.drives), *(d.vehicle for d in sweep.drives)])
    for path in sweep.skipped:
        print(f"smo-can tune: skipping {path}: not a drive CSV or CAN log", file=sys.stderr)
    for drive in sweep.drives:
        if drive.payload is None:
            print(f"smo-can tune: {drive.error}", file=sys.stderr)
    if sweep.tasks:
        engine = open_engine(workers=args.workers, scheduler=args.scheduler)
    else:  # every drive failed: nothing to ship
        engine = open_engine(workers=0)
    with engine:
        print(f"{len(sweep.drives)} drives x {len(sweep.combinations)} combinations: "
              f"{sweep.tasks} tasks {engine.description}")
        rows = run_sweep(sweep, engine, estimator=args.estimator,
                         progress=terminal_progress("tune"))
    with atomic_output(args.output) as temporary:
        write_results_csv(rows, axes, temporary)
    print(f"wrote {args.output} ({len(rows)} rows)")
    ranked = rank(rows, sweep.combinations, args.metric)
    print(f"ranked by the mean {args.metric.column} over {len(sweep.drives)} drives:")
    print(ranking_table(ranked, axes, args.metric, len(sweep.drives), args.top))
    failed = [row for row in rows if row.error]
    status = 0
    if failed:
        print(f"smo-can tune: {len(failed)} of {len(rows)} rows failed (see the error column of "
              f"{args.output})", file=sys.stderr)
        status = 3
    if args.best_toml is not None:
        best = ranked[0] if ranked and ranked[0].scored else None
        if best is None:
            print(f"smo-can tune: error: no combination scored {args.metric.column} on any "
                  f"drive (a drive is scored against its reference: REF frames in a log, "
                  f"reference columns in a CSV); {args.best_toml} not written", file=sys.stderr)
            return EXIT_CONFIG
        config = sweep.configs[(args.vehicle, best.combination.index)]
        header = [f"{args.vehicle} tuned by smo-can tune: {best.combination.label(axes)}",
                  f"mean {args.metric.column} {best.mean:.4f} deg over {best.scored} drives "
                  f"(worst {best.worst_drive}: {best.worst:.4f} deg)"]
        text = tuned_vehicle_toml(config, read_toml(args.vehicle, "vehicle file"),
                                  [f"{a.table}.{a.field}" for a in axes], header)
        with atomic_output(args.best_toml) as temporary:
            temporary.write_text(text, encoding="utf-8")
        load_vehicle_config(args.best_toml)  # reads back (checked in tuned_vehicle_toml too)
        print(f"wrote {args.best_toml} ({best.combination.label(axes)})")
    return status


def _top_type(text: str) -> int:
    """``--top``: a whole number of combinations, 0 for all."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a whole number of combinations "
                                         "(0: all)")
    return value


def add_subparser(subparsers: Any) -> None:
    """Register ``tune``."""
    defaults = DaemonSettings()
    parser = add_verb(subparsers, "tune", "sweep a tuning grid over drives (Dask: local or a "
                                          "cluster)", __doc__)
    parser.add_argument("drives", nargs="+", metavar="DRIVE",
                        help="logged-drive CSV or CAN log; a directory: every drive in it")
    parser.add_argument("--vehicle", help="vehicle TOML (if not given: DRIVE.toml beside each "
                                          "drive, else the embedded sedan)")
    parser.add_argument("--grid", action="append", type=grid_type, required=True,
                        metavar="TABLE.KEY=V1,V2,...",
                        help="a tuning key and its values, e.g. observer.adaptation_rate=4,6,8 "
                             "(repeat for more keys: every combination is run)")
    parser.add_argument("--metric", type=metric_type, default=Metric(),
                        metavar="QUANTITY:rms|peak",
                        help="rank by the mean of this over the drives (QUANTITY: "
                             "rear_slip_angle or body_slip_angle)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=workers_type, default=None,
                       help="local Dask worker processes (if not given: one per core; 0: in "
                            "this process, without Dask)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                       help="run on the Dask cluster of this scheduler")
    parser.add_argument("-o", "--output", required=True, metavar="RESULTS.csv",
                        help="results CSV: one row per drive and combination")
    parser.add_argument("--best-toml", metavar="BEST.toml",
                        help="write --vehicle with the best combination")
    parser.add_argument("--estimator", default=defaults.estimator, choices=list(ESTIMATORS),
                        help="the estimator the tuning is for")
    parser.add_argument("--top", type=_top_type, default=20,
                        help="print the best N combinations (0: all)")
    parser.add_argument("--config", help="CAN config TOML for CAN logs (if not given: "
                                         "dbc/smo_can.toml)")
    parser.add_argument("--rate", type=rate_type, default=defaults.rate,
                        help="loop rate [Hz] of a CAN log's replay, 1 to 1000")
    parser.add_argument("--max-gap", type=gap_type, default=MAX_GAP,
                        help="a longer jump of a log's clock [s] is bridged")
    parser.set_defaults(func=_run)


__all__ = ["add_subparser", "grid_type", "metric_type", "workers_type"]
