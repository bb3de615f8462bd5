"""``smo-can replay``: run the daemon's tick code over CAN logs as fast as the CPU allows.

Ticks run at the loop rate on each log's own timestamps. Writes the estimate
CSV (``--csv``) and/or the output frames (``-o``, any python-can format);
when the log carries reference frames, prints the RMS/peak error summary.
Several logs are processed in parallel processes; then ``--csv`` and ``-o``
name directories that get one file per log.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from smo_can.can.logs import frame, open_log_writer, read_log
from smo_can.can.replay import replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.common import add_can_arguments, load_can, load_vehicle, score_table
from smo_can.estimate_csv import write_estimate_csv
from smo_can.estimators import ESTIMATORS, make_estimator
from smo_can.evaluate import DriveScore, score_trace


def _progress(path: str) -> Any:
    if not sys.stderr.isatty():
        return None
    start = time.monotonic()

    def show(log_time: float) -> None:
        print(f"\r{path}: log time {log_time:10.1f} s, {time.monotonic() - start:6.1f} s elapsed",
              end="", file=sys.stderr, flush=True)

    return show


def replay_one(log: str, args: argparse.Namespace, csv_path: str | None,
               log_path: str | None) -> tuple[str, DriveScore | None, int, float]:
    """Replay one log; (summary line, score or None, ticks, seconds)."""
    config = load_can(args.config)
    vehicle = load_vehicle(args.vehicle)
    estimator = make_estimator(args.estimator, vehicle)
    processor = TickProcessor(config, estimator, rate=args.rate,
                              minimum_speed=vehicle.observer.minimum_speed)
    progress = _progress(log) if args.jobs == 1 else None
    start = time.perf_counter()
    result = replay(read_log(log), processor, name=Path(log).stem, progress=progress)
    seconds = time.perf_counter() - start
    if progress is not None:
        print(file=sys.stderr)
    if csv_path is not None:
        write_estimate_csv(result.trace, csv_path)
    if log_path is not None:
        writer = open_log_writer(log_path)
        try:
            for t, arbitration_id, data in result.output_frames:
                writer.on_message_received(frame(arbitration_id, data, t, args.channel))
        finally:
            writer.stop()
    ticks = processor.counters.ticks
    d = processor.decoder.counters
    line = (f"{log}: {ticks} ticks in {seconds:.2f} s ({ticks / max(seconds, 1e-9):,.0f} ticks/s), "
            f"frames in {d.accepted + d.rejected + d.ignored} (accepted {d.accepted}, rejected "
            f"{d.rejected}: " + ", ".join(f"{k} {v}" for k, v in d.rejects.items() if v)
            + f"), out {processor.counters.frames_out}, input-fault ticks "
            f"{processor.counters.input_fault_ticks}")
    score = None
    if "rear_slip_angle" in result.drive.reference:
        score = score_trace(result.drive, result.trace, args.estimator)
    return line, score, ticks, seconds


def _outputs(logs: list[str], target: str | None, suffix: str) -> list[str | None]:
    if target is None:
        return [None] * len(logs)
    if len(logs) == 1:
        return [target]
    os.makedirs(target, exist_ok=True)
    return [str(Path(target) / (Path(log).stem + suffix)) for log in logs]


def _run(args: argparse.Namespace) -> int:
    logs: list[str] = args.logs
    load_can(args.config)  # fail fast on a bad config, before any process starts
    load_vehicle(args.vehicle)
    csvs = _outputs(logs, args.csv, ".csv")
    outs = _outputs(logs, args.output, ".log")
    if len(logs) == 1:
        results = [replay_one(logs[0], args, csvs[0], outs[0])]
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            results = list(pool.map(replay_one, logs, [args] * len(logs), csvs, outs))
    for line, _, _, _ in results:
        print(line)
    scores = [score for _, score, _, _ in results if score is not None]
    if scores:
        print(score_table(scores))
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register ``replay``."""
    parser = subparsers.add_parser(
        "replay", help="replay CAN logs through the daemon's tick code", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("logs", nargs="+", metavar="LOG", help="CAN log(s), any python-can format")
    parser.add_argument("--vehicle", help="vehicle TOML (default: the embedded sedan)")
    add_can_arguments(parser)
    parser.add_argument("--estimator", default="smo", choices=list(ESTIMATORS))
    parser.add_argument("--rate", type=float, default=100.0, help="loop rate [Hz] (100)")
    parser.add_argument("--csv", help="estimate CSV (a directory with several logs)")
    parser.add_argument("-o", "--output", help="output frames log (a directory with several logs)")
    parser.add_argument("--channel", default="can0", help="channel name of written frames")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="parallel processes for several logs (default: all cores)")
    parser.set_defaults(func=_run)
