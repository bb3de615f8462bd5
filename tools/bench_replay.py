"""Offline replay throughput against a bare cantools decode loop, in one run.

Makes two candump -L logs of a simulated drive: our DBC's frames (``smo-can csv2log``), and
a real car's bus (a 2017 RAV4's powertrain bus as opendbc's DBC has it, with the mapping of
dbc/examples/toyota_new_mc_pt.toml: three quarters of its frames are of IDs no role uses,
smo_can.testing.capture). For each it times (1) a bare loop: python-can LogReader +
cantools ``decode_message`` of every frame, and (2) the replay as ``smo-can replay LOG
--csv`` runs it: the frames the mapping uses read and decoded with every check (E2E, range,
status, staleness), the SMO step at 100 Hz (no output frames: none asked for). Prints
ticks/s and frames/s of both and their ratio. Goals: replay >= 20,000 ticks/s on one core
and >= 0.3x the bare-decode rate.

Usage: python tools/bench_replay.py [--maneuver NAME] [--repeat 5] [--minutes 2]
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import tempfile
import time
from pathlib import Path

import can
import numpy as np

from smo_can.can.config import CanConfig, load_can_config, load_default_can_config
from smo_can.can.drive_log import drive_frames
from smo_can.can.replay import replay_log
from smo_can.can.tick import TickProcessor
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import frame
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.testing.capture import Traffic, WheelSpeeds, bus_frames, with_periods, write_capture

GOAL_TICKS_PER_SECOND = 20_000.0
"""Replay goal: ticks per second on one core."""
GOAL_RATIO = 0.3
"""Replay goal: at least this fraction of the bare cantools decode rate."""
TOYOTA = Path(__file__).resolve().parents[1] / "dbc" / "examples" / "toyota_new_mc_pt.toml"
TOYOTA_PERIODS = {"KINEMATICS": 0.0125, "STEER_ANGLE_SENSOR": 0.0125, "SPEED": 0.025}
BUSY = Traffic(WheelSpeeds("WHEEL_SPEEDS", "WHEEL_SPEED_RL", "WHEEL_SPEED_RR"),
               filler_messages=14, filler_period=0.025)
"""The RAV4's other traffic: its wheel speeds and 14 more messages at 40 Hz."""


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


def _time_logs(log: Path, config: CanConfig, vehicle: VehicleConfig, repeat: int
               ) -> tuple[int, int, float, float]:
    """(frames, ticks, bare seconds, replay seconds), medians of ``repeat`` alternated runs:
    the bare loop decodes every frame the DBC knows; the replay runs as ``smo-can replay
    LOG --csv`` does (no output frames encoded)."""
    database = config.database
    bare, full = [], []
    frames = ticks = 0
    for _ in range(repeat):
        start = time.perf_counter()
        frames = 0
        for message in can.LogReader(str(log)):
            with contextlib.suppress(KeyError):  # an ID the DBC lacks: nothing to decode
                database.decode_message(message.arbitration_id, bytes(message.data))
            frames += 1
        bare.append(time.perf_counter() - start)
        processor = TickProcessor(config, make_estimator("smo", vehicle), rate=100.0,
                                  minimum_speed=vehicle.observer.minimum_speed,
                                  encode_frames=False)
        start = time.perf_counter()
        replay_log(log, processor)
        full.append(time.perf_counter() - start)
        ticks = processor.counters.ticks
    return frames, ticks, statistics.median(bare), statistics.median(full)


def _report(title: str, frames: int, ticks: int, bare_s: float, full_s: float,
            log_seconds: float) -> None:
    print(f"{title}: {frames} frames, {ticks} ticks at 100 Hz ({frames / ticks:.2f} "
          "frames/tick)")
    print(f"  bare cantools loop : {frames / bare_s:10,.0f} frames/s  "
          f"{ticks / bare_s:10,.0f} tick-equivalents/s")
    print(f"  replay (tick code) : {frames / full_s:10,.0f} frames/s  {ticks / full_s:10,.0f} "
          f"ticks/s  = {log_seconds / full_s:,.0f}x real time")
    print(f"  replay / bare      : {bare_s / full_s:.2f}")
    print(f"  {goal_line(ticks / full_s, bare_s / full_s)}")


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
    log_seconds = float(drive.time[-1] - drive.time[0])
    print(f"drive: {args.maneuver} x{args.minutes:g} min, median of {args.repeat}")
    with tempfile.TemporaryDirectory() as directory:
        log = Path(directory) / "drive.log"
        write_capture([frame(i, d, t, "can0", is_extended_id=x)
                       for t, i, d, x in drive_frames(drive, config)], log)
        _report("our DBC, every frame mapped", *_time_logs(log, config, vehicle, args.repeat),
                log_seconds)
        toyota = load_can_config(TOYOTA)
        busy = Path(directory) / "toyota.log"
        write_capture(bus_frames(drive, with_periods(TOYOTA, TOYOTA_PERIODS), BUSY), busy)
        _report("a real bus: Toyota new_mc, opendbc's DBC, 3/4 of the frames unmapped",
                *_time_logs(busy, toyota, vehicle, args.repeat), log_seconds)


if __name__ == "__main__":
    main()
