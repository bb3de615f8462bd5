"""Offline replay throughput against a bare cantools decode loop, in one run, and the
tuning sweep's tasks/s.

Makes two candump -L logs of a simulated drive: our DBC's frames (``smo-can csv2log``), and
a real car's bus (a 2017 RAV4's powertrain bus as opendbc's DBC has it, with the mapping of
dbc/examples/toyota_new_mc_pt.toml: three quarters of its frames are of IDs no role uses,
smo_can.testing.capture). For each it times, alternated, (1) a bare loop: python-can
LogReader + cantools ``decode_message`` of every frame; (2) the replay as ``smo-can replay
LOG`` runs it: the frames the mapping uses read and decoded with every check (E2E, range,
status, staleness), the SMO step at 100 Hz, no output asked for; (3) the same with the
estimate CSV written, as ``smo-can replay LOG --csv FILE``. Prints ticks/s and frames/s of
each and their ratio to the bare loop, then the serial tasks/s of tools/bench_tune.py's
sweep. Goals (issue 34): replay >= 20,000 ticks/s on one core and >= 1.0x the bare-decode
rate. The estimator's step runs as installed: the first line says whether
smo_can.estimation is compiled.

Usage: python tools/bench_replay.py [--maneuver NAME] [--repeat 5] [--minutes 2] [--no-tune]
       [--markdown docs/replay_speed.md]   # also its build's section of that page
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import shlex
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import can
import numpy as np

from smo_can.can.config import CanConfig, load_can_config, load_default_can_config
from smo_can.can.drive_log import drive_frames
from smo_can.can.replay import replay_log_into
from smo_can.can.replay_sinks import estimate_csv_sink
from smo_can.can.tick import TickProcessor
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.drive_csv import Drive, write_drive_csv
from smo_can.io.logs import frame
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.testing.capture import Traffic, WheelSpeeds, bus_frames, with_periods, write_capture
from smo_can.testing.scripts import load_script, written_by
from smo_can.tuning.engine import SerialEngine
from smo_can.tuning.grid import parse_axis
from smo_can.tuning.sweep import prepare_sweep

GOAL_TICKS_PER_SECOND = 20_000.0
"""Replay goal: ticks per second on one core."""
GOAL_RATIO = 1.0
"""Replay goal: at least this fraction of the bare cantools decode rate."""
TOYOTA = Path(__file__).resolve().parents[1] / "dbc" / "examples" / "toyota_new_mc_pt.toml"
TOYOTA_PERIODS = {"KINEMATICS": 0.0125, "STEER_ANGLE_SENSOR": 0.0125, "SPEED": 0.025}
BUSY = Traffic(WheelSpeeds("WHEEL_SPEEDS", "WHEEL_SPEED_RL", "WHEEL_SPEED_RR"),
               filler_messages=14, filler_period=0.025)
"""The RAV4's other traffic: its wheel speeds and 14 more messages at 40 Hz."""


def goal_met(tick_rate: float, ratio: float) -> bool:
    """Whether a replay at ``tick_rate`` [ticks/s], ``ratio`` x the bare loop, meets the goal."""
    return tick_rate >= GOAL_TICKS_PER_SECOND and ratio >= GOAL_RATIO


def goal_line(tick_rate: float, ratio: float) -> str:
    """The goal and whether this run met it."""
    return (f"goal: replay >= {GOAL_TICKS_PER_SECOND:,.0f} ticks/s on one core and >= "
            f"{GOAL_RATIO:.1f}x the bare-decode rate: "
            f"{'met' if goal_met(tick_rate, ratio) else 'NOT met'} "
            f"({tick_rate:,.0f} ticks/s, {ratio:.2f}x)")


def repeat_drive(drive: Drive, minutes: float) -> Drive:
    """The drive repeated back to back until it lasts ``minutes``."""
    span = float(drive.time[-1] - drive.time[0]) + 0.01
    copies = max(1, int(np.ceil(minutes * 60.0 / span)))
    def tile(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a] * copies)
    time_column = np.concatenate([drive.time + k * span for k in range(copies)])
    return Drive(time_column, tile(drive.steering_wheel_angle), tile(drive.yaw_rate),
                 tile(drive.lateral_acceleration), tile(drive.longitudinal_acceleration),
                 tile(drive.vehicle_speed),
                 reference={k: tile(v) for k, v in drive.reference.items()}, name=drive.name)


def estimation_build() -> str:
    """Whether the estimation package runs compiled (an extension module) or as Python."""
    import smo_can.estimation.observer as observer

    return "compiled" if not observer.__file__.endswith(".py") else "pure Python"


@dataclass
class Timings:
    """Medians of alternated runs over one log [s], and its counts."""

    frames: int
    ticks: int
    bare: float
    """The bare loop: python-can's reader and cantools' decode of every frame."""
    replay: float
    """``smo-can replay LOG``: no output."""
    replay_csv: float
    """``smo-can replay LOG --csv FILE``."""


def _bare(log: Path, config: CanConfig) -> int:
    """The bare loop over ``log``; the frames read."""
    database = config.database
    frames = 0
    for message in can.LogReader(str(log)):
        with contextlib.suppress(KeyError):  # an ID the DBC lacks: nothing to decode
            database.decode_message(message.arbitration_id, bytes(message.data))
        frames += 1
    return frames


def _replay(log: Path, config: CanConfig, vehicle: VehicleConfig, csv: Path | None) -> int:
    """One replay of ``log`` as the CLI runs it (no output frames encoded), the estimate CSV
    written to ``csv`` when given; its ticks."""
    processor = TickProcessor(config, make_estimator("smo", vehicle), rate=100.0,
                              minimum_speed=vehicle.observer.minimum_speed, encode_frames=False)
    if csv is None:
        replay_log_into(log, processor, [])
    else:
        with estimate_csv_sink(csv) as sink:
            replay_log_into(log, processor, [sink])
    return processor.counters.ticks


def _time_logs(log: Path, config: CanConfig, vehicle: VehicleConfig, repeat: int) -> Timings:
    """The three runs over ``log``, alternated ``repeat`` times (medians)."""
    bare, full, with_csv = [], [], []
    frames = ticks = 0
    for _ in range(repeat):
        start = time.perf_counter()
        frames = _bare(log, config)
        bare.append(time.perf_counter() - start)
        start = time.perf_counter()
        ticks = _replay(log, config, vehicle, None)
        full.append(time.perf_counter() - start)
        start = time.perf_counter()
        _replay(log, config, vehicle, log.with_suffix(".csv"))
        with_csv.append(time.perf_counter() - start)
    return Timings(frames, ticks, statistics.median(bare), statistics.median(full),
                   statistics.median(with_csv))


def _report(title: str, t: Timings, log_seconds: float) -> list[str]:
    """Print the figures of one log; its rows of the markdown table."""
    print(f"{title}: {t.frames} frames, {t.ticks} ticks at 100 Hz ({t.frames / t.ticks:.2f} "
          "frames/tick)")
    print(f"  bare cantools loop     : {t.frames / t.bare:10,.0f} frames/s  "
          f"{t.ticks / t.bare:10,.0f} tick-equivalents/s")
    rows = [f"| {title} | bare cantools loop | {t.frames / t.bare:,.0f} | {t.ticks / t.bare:,.0f} "
            "| | 1.00x | |"]
    for label, seconds in (("replay, no output", t.replay), ("replay --csv", t.replay_csv)):
        print(f"  {label:23}: {t.frames / seconds:10,.0f} frames/s  {t.ticks / seconds:10,.0f} "
              f"ticks/s  = {log_seconds / seconds:,.0f}x real time, {t.bare / seconds:.2f}x "
              "the bare loop")
        met = goal_met(t.ticks / seconds, t.bare / seconds)
        rows.append(f"| {title} | {label} | {t.frames / seconds:,.0f} | {t.ticks / seconds:,.0f} "
                    f"| {log_seconds / seconds:,.0f}x | {t.bare / seconds:.2f}x | "
                    f"{'met' if met else 'NOT met'} |")
    print(f"  {goal_line(t.ticks / t.replay, t.bare / t.replay)} (no output)")
    print(f"  {goal_line(t.ticks / t.replay_csv, t.bare / t.replay_csv)} (--csv)")
    return rows


def _tune(repeat: int) -> str:
    """tools/bench_tune.py's sweep (its 12 combinations) in this process: its line of tasks/s."""
    tune = load_script(Path(__file__).resolve().parent / "bench_tune.py")
    axes = [parse_axis("observer.friction_adaptation_rate=30,45,60,75"),
            parse_axis("observer.linear_handling_rate_share=0.5,0.6,0.7")]
    with tempfile.TemporaryDirectory() as directory:
        for name in tune.DRIVES:
            write_drive_csv(make_drive(name), Path(directory) / f"{name}.csv")
        sweep = prepare_sweep([directory], axes)
    seconds, _ = tune.timed_sweep(sweep, SerialEngine(), repeat)
    line = (f"tuning sweep (tools/bench_tune.py's drives and grid, serial, best of {repeat}): "
            f"{sweep.tasks} tasks in {seconds:.2f} s = {sweep.tasks / seconds:.1f} tasks/s")
    print(line)
    return line


TABLE_HEAD = ("| log | run | frames/s | ticks/s | x real time | x the bare loop | goal |\n"
              "| --- | --- | ---: | ---: | ---: | ---: | --- |")


def markdown_section(build: str, command: str, rows: list[str], tune: str | None) -> str:
    """The figures of one build as a section of its own, between its markers."""
    return "\n".join([
        _marker(build), f"## {build}", "", f"{written_by(command)} {machine()}", "",
        TABLE_HEAD, *rows, "", *([f"{tune}.", ""] if tune else []), _marker(build, end=True)])


def _marker(build: str, *, end: bool = False) -> str:
    return f"<!-- {'/' if end else ''}bench_replay: {build} -->"


def machine() -> str:
    """This machine in a few words (the figures are its own)."""
    return (f"Python {platform.python_version()} on {platform.machine()}, "
            f"{os.cpu_count()} cores.")


PAGE_HEAD = """# Replay speed

Written by `tools/bench_replay.py --markdown`, a section per build of the estimation package
(pure Python, compiled: docs/compiled.md), each rewritten by a run in that build. Goals (issue
34): a replay >= 20,000 ticks/s on one core and >= 1.0x the bare decode loop (python-can's
LogReader and cantools' `decode_message` of every frame) timed in the same run. Compare ratios
across sections: the two were not timed side by side.
"""


def write_section(path: Path, build: str, section: str) -> None:
    """Put ``section`` in the page at ``path`` in place of its build's (the other build's
    section and everything else kept; the page made when missing)."""
    text = path.read_text(encoding="utf-8") if path.exists() else PAGE_HEAD
    start, end = text.find(_marker(build)), text.find(_marker(build, end=True))
    if start >= 0 and end > start:
        text = text[:start] + section + text[end + len(_marker(build, end=True)):]
    else:
        text = text.rstrip("\n") + "\n\n" + section + "\n"
    path.write_text(text, encoding="utf-8")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--maneuver", default="continuous_lane_changes_snow")
    parser.add_argument("--minutes", type=float, default=2.0, help="log length [min]")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--no-tune", action="store_true", help="leave out the tuning sweep")
    parser.add_argument("--markdown", metavar="FILE",
                        help="also write the figures to FILE (docs/replay_speed.md), in the "
                             "section of this build")
    args = parser.parse_args()
    config = load_default_can_config()
    vehicle = vehicle_config_for(args.maneuver)
    drive = repeat_drive(make_drive(args.maneuver), args.minutes)
    log_seconds = float(drive.time[-1] - drive.time[0])
    build = estimation_build()
    print(f"drive: {args.maneuver} x{args.minutes:g} min, median of {args.repeat}; estimation "
          f"package: {build}")
    with tempfile.TemporaryDirectory() as directory:
        log = Path(directory) / "drive.log"
        write_capture([frame(i, d, t, "can0", is_extended_id=x)
                       for t, i, d, x in drive_frames(drive, config)], log)
        rows = _report(f"{args.maneuver} x{args.minutes:g} min, our DBC, every frame mapped",
                       _time_logs(log, config, vehicle, args.repeat), log_seconds)
        toyota = load_can_config(TOYOTA)
        busy = Path(directory) / "toyota.log"
        write_capture(bus_frames(drive, with_periods(TOYOTA, TOYOTA_PERIODS), BUSY), busy)
        rows += _report("the same drive on a real bus: Toyota new_mc, opendbc's DBC, 3/4 of "
                        "the frames unmapped", _time_logs(busy, toyota, vehicle, args.repeat),
                        log_seconds)
    tune = None if args.no_tune else _tune(args.repeat)
    if args.markdown:
        command = " ".join(["python tools/bench_replay.py", *map(shlex.quote, sys.argv[1:])])
        write_section(Path(args.markdown), build, markdown_section(build, command, rows, tune))
        print(f"wrote the {build} section of {args.markdown}")


if __name__ == "__main__":
    main()
