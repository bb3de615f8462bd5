"""Offline replay throughput against a bare cantools decode loop, in one run.

Makes a candump -L log of a simulated drive (``smo-can csv2log``), then times
(1) a bare loop: python-can LogReader + cantools ``decode_message`` of every
frame, and (2) the replay: the same reader feeding the daemon's tick code
(decode with E2E/range checks, SMO step, encode with counter/CRC) at 100 Hz.
Prints ticks/s and frames/s of both and their ratio. Goals: replay >= 20,000
ticks/s on one core and >= 0.3x the bare-decode rate.

Usage: python tools/bench_replay.py [--maneuver NAME] [--repeat 5] [--minutes 2]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import can
import numpy as np

from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import frames_from_drive
from smo_can.can.replay import replay
from smo_can.can.tick import TickProcessor
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import frame, open_log_writer, read_log
from smo_can.sim.maneuvers import make_drive, vehicle_config_for

GOAL_TICKS_PER_SECOND = 20_000.0
"""Replay goal: ticks per second on one core."""
GOAL_RATIO = 0.3
"""Replay goal: at least this fraction of the bare cantools decode rate."""


def goal_line(tick_rate: float, ratio: float) -> str:
    """The goal and whether this run met it."""
    met = tick_rate >= GOAL_TICKS_PER_SECOND and ratio >= GOAL_RATIO
    return (f"goal: replay >= {GOAL_TICKS_PER_SECOND:,.0f} ticks/s on one core and >= "
            f"{GOAL_RATIO:g}x the bare-decode rate: {'met' if met else 'NOT met'} "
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--maneuver", default="continuous_lane_changes_snow")
    parser.add_argument("--minutes", type=float, default=2.0, help="log length [min]")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    config = load_default_can_config()
    vehicle = vehicle_config_for(args.maneuver)
    drive = repeat_drive(make_drive(args.maneuver), args.minutes)
    with tempfile.TemporaryDirectory() as directory:
        log = Path(directory) / "drive.log"
        writer = open_log_writer(log)
        for t, arbitration_id, data in frames_from_drive(drive, config):
            writer.on_message_received(frame(arbitration_id, data, t, "can0"))
        writer.stop()
        database = config.database
        bare, full = [], []
        frames = ticks = 0
        for _ in range(args.repeat):
            start = time.perf_counter()
            frames = 0
            for message in can.LogReader(str(log)):
                database.decode_message(message.arbitration_id, bytes(message.data))
                frames += 1
            bare.append(time.perf_counter() - start)
            processor = TickProcessor(config, make_estimator("smo", vehicle), rate=100.0,
                                      minimum_speed=vehicle.observer.minimum_speed)
            start = time.perf_counter()
            replay(read_log(log), processor)
            full.append(time.perf_counter() - start)
            ticks = processor.counters.ticks
    bare_s, full_s = statistics.median(bare), statistics.median(full)
    log_seconds = float(drive.time[-1] - drive.time[0])
    print(f"log: {args.maneuver} x{args.minutes:g} min, {frames} frames, {ticks} ticks at 100 Hz "
          f"({frames / ticks:.2f} frames/tick), median of {args.repeat}")
    print(f"bare cantools loop : {frames / bare_s:10,.0f} frames/s  "
          f"{ticks / bare_s:10,.0f} tick-equivalents/s")
    print(f"replay (tick code) : {frames / full_s:10,.0f} frames/s  {ticks / full_s:10,.0f} ticks/s"
          f"  = {log_seconds / full_s:,.0f}x real time")
    print(f"replay / bare      : {bare_s / full_s:.2f}")
    print(goal_line(ticks / full_s, bare_s / full_s))


if __name__ == "__main__":
    main()
