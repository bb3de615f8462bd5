"""The fast contradiction of the mapping check (smo_can.estimation.consistency, FAST_*): its
margin on every library drive mapped right, and how soon it sees the mistakes it is for.

Right mapping: per drive and seed, the longest run of samples [s] in which low-passed a_y
and u r are mirrored (FAST_*; without wheels, as here, it fires at FAST_TIME_ALONE) and
apart by a unit while the yaw rate follows the steering (APART_*; fires at APART_TIME),
counted whether or not a_y's pair has
confirmed the mapping (the margin is the whole drive's, not only its first seconds'), and
the time a check would fire before that confirmation (the one that flags estimates
invalid; "-": never).

Wrong mapping: on the lapping drives, per mistake, the time from the first corner (0.5 s of
|a_y| > 1 m/s^2 on average) to the fast flag (or to the pairs' first finding, if sooner), in
s (negative: flagged before it).

  .venv/bin/python tools/contradiction_benchmark.py [--seeds 1 2 3 4]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from smo_can.estimation import consistency as module
from smo_can.estimation.consistency import MappingConsistency, findings
from smo_can.estimation.records import SensorSample
from smo_can.io.drive_csv import Drive
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for

ROLES = ("steering_wheel_angle", "yaw_rate", "lateral_acceleration",
         "longitudinal_acceleration", "vehicle_speed")
DEG = math.pi / 180.0
MISTAKES = {
    "yaw rate flipped": {"yaw_rate": -1.0},
    "a_y flipped": {"lateral_acceleration": -1.0},
    "steering flipped": {"steering_wheel_angle": -1.0},
    "a_y in g read as m/s^2": {"lateral_acceleration": 1 / 9.80665},
    "speed in km/h read as mph": {"vehicle_speed": 0.44704 * 3.6},
}
"""The fast check is for the flips of a_y against u r; the others are the pairs' (10-20 s
of excited driving), listed for the comparison."""
LAPPING = ("track_laps_dry", "suv_track_laps_dry")


def _rows(drive: Drive, factors: dict[str, float]) -> tuple[list[list[float]], list[float]]:
    columns = [drive.column(role) * factors.get(role, 1.0) for role in ROLES]
    return np.column_stack(columns).tolist(), drive.time.tolist()


def right_mapping(name: str, seed: int) -> tuple[float, float, float | None]:
    """(longest mirror [s], longest unit apart [s], the time one fires before confirmation
    or None)."""
    drive = make_drive(name, seed)
    monitor = MappingConsistency(vehicle_config_for(name).vehicle)
    rows, t = _rows(drive, {})
    mirror, apart, fired = 0.0, 0.0, None
    for k in range(1, len(t)):
        if monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1]) and fired is None:
            fired = t[k] - t[0]
        mirror, apart = max(mirror, monitor._against), max(apart, monitor._apart)
        if k % 100 == 0:
            monitor.confirm(monitor.checks())
        if monitor._confirmed:  # keep measuring the margin past the confirmation
            monitor._confirmed, monitor.contradiction = False, "measured"
    return mirror, apart, fired


def wrong_mapping(name: str, seed: int, factors: dict[str, float]) -> float | None:
    """Seconds from the first 0.5 s of |a_y| > 1 m/s^2 on average (the first corner) to the
    first flag (fast or pairs)."""
    drive = make_drive(name, seed)
    monitor = MappingConsistency(vehicle_config_for(name).vehicle)
    rows, t = _rows(drive, factors)
    window = round(0.5 / float(np.median(np.diff(drive.time))))
    mean = np.convolve(np.asarray(drive.lateral_acceleration), np.ones(window) / window, "same")
    start = next(t[k] for k in range(len(t)) if abs(mean[k]) > 1.0)
    for k in range(1, len(t)):
        fast = monitor.update(SensorSample(*rows[k]), t[k] - t[k - 1])
        if fast or (k % 100 == 0 and findings(monitor.checks())):
            return t[k] - start
    return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4])
    args = parser.parse_args()
    print(f"mirror: FAST_LEVEL {module.FAST_LEVEL} m/s^2 for FAST_TIME_ALONE "
          f"{module.FAST_TIME_ALONE} s (no wheels here; {module.FAST_TIME} s where they say "
          "the yaw rate is flipped); "
          f"apart: APART_RATIO {module.APART_RATIO} above {module.APART_LEVEL} m/s^2 for "
          f"APART_TIME {module.APART_TIME} s; low-passed over {module.FAST_FILTER_TIME} s, "
          f"above {module.FAST_SPEED} m/s")
    print("\nright mapping, per seed: longest mirror [s] / longest apart [s] / fired at [s]")
    names = [n for n in MANEUVERS if not n.startswith("lti")]
    worst = [0.0, 0.0]
    for name in names:
        cells = []
        for seed in args.seeds:
            mirror, apart, fired = right_mapping(name, seed)
            worst = [max(worst[0], mirror), max(worst[1], apart)]
            cells.append(f"{mirror:4.2f}/{apart:4.2f}/{'-' if fired is None else f'{fired:.1f}'}")
        print(f"  {name:34s} " + "  ".join(cells), flush=True)
    print(f"  longest over every drive and seed: mirror {worst[0]:.2f} s (fires at "
          f"{module.FAST_TIME_ALONE} s), apart {worst[1]:.2f} s (fires at {module.APART_TIME} s)")
    print("\nwrong mapping: s from the first corner (0.5 s of |a_y| > 1 m/s^2) to the first flag")
    for mistake, factors in MISTAKES.items():
        cells = []
        for name in LAPPING:
            for seed in args.seeds:
                found = wrong_mapping(name, seed, factors)
                cells.append("never" if found is None else f"{found:.2f}")
        print(f"  {mistake:34s} " + "  ".join(cells), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
