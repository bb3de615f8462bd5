"""Benchmark of ``smo-can tune`` on Dask: tasks per second with 1 and 2 local worker processes
(the speed-up), and the scheduling overhead per task against the task's own work.

Small simulated drives (``smo_can.sim.maneuvers.make_drive``) are written as drive CSVs and
read back by the sweep's client, as ``smo-can tune`` does; the sweep is run in this process
(the work per task), then on a LocalCluster of 1 and of 2 workers (one thread each), and an
empty task is mapped the same way for the cost of a task that does nothing. Every cluster
run is checked equal to the serial one.

    .venv/bin/python tools/bench_tune.py [--combinations 12] [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.append(str(Path(__file__).resolve().parents[1]))  # a build first on the path wins

from smo_can.estimation.vehicle import VehicleConfig
from smo_can.io.drive_csv import write_drive_csv
from smo_can.sim.maneuvers import make_drive
from smo_can.tuning.engine import Call, DaskEngine, Engine, SerialEngine
from smo_can.tuning.grid import parse_axis
from smo_can.tuning.results import ResultRow
from smo_can.tuning.sweep import Sweep, prepare_sweep, run_sweep
from smo_can.tuning.tasks import Payload, run_task

DRIVES = ("lti_step_steer", "lti_slalom_and_turn", "lane_change_ice", "step_steer")


def nothing(shared: object) -> None:
    """A task that does nothing (its cost is the scheduling)."""
    return None


def timed_task(payload: Payload, config: VehicleConfig, estimator: str) -> float:
    """One sweep task, timed where it runs [s]."""
    start = time.perf_counter()
    run_task(payload, config, estimator)
    return time.perf_counter() - start


def timed_work(sweep: Sweep, engine: Engine, repeat: int) -> tuple[float, float]:
    """The sweep's tasks, each timed where it runs: (best wall time [s], mean time a task took
    inside its worker in that run [s]: the work, without the scheduling)."""
    calls: list[Call] = [(k, (sweep.configs[(d.vehicle, c.index)], "smo"))
                         for k, d in enumerate(sweep.drives) for c in sweep.combinations]
    best = (float("inf"), 0.0)
    for _ in range(repeat):
        start = time.perf_counter()
        seconds = engine.map(timed_task, [d.payload for d in sweep.drives], calls)
        wall = time.perf_counter() - start
        best = min(best, (wall, float(sum(seconds)) / len(seconds)))
    return best


def canonical(rows: list[ResultRow]) -> list[str]:
    """The rows as text, exact (repr of every float; NaN equals NaN)."""
    return [f"{r.drive} {r.combination.index} {sorted(r.scores.items())!r} {r.error}" for r in rows]


def timed_sweep(sweep: Sweep, engine: Engine, repeat: int) -> tuple[float, list[ResultRow]]:
    """Best wall time [s] of ``repeat`` runs of the sweep, and its rows."""
    best = float("inf")
    rows: list[ResultRow] = []
    for _ in range(repeat):
        start = time.perf_counter()
        rows = run_sweep(sweep, engine)
        best = min(best, time.perf_counter() - start)
    return best, rows


def timed_empty(engine: Engine, tasks: int, repeat: int) -> float:
    """Best wall time [s] of ``tasks`` empty tasks."""
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        engine.map(nothing, [None], [(0, ())] * tasks)
        best = min(best, time.perf_counter() - start)
    return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--combinations", type=int, choices=(4, 6, 12, 24), default=12,
                        help="grid size (observer.friction_adaptation_rate x "
                             "observer.linear_handling_rate_share)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per figure (the best counts)")
    args = parser.parse_args()
    rates = {4: "40,60", 6: "40,60,80", 12: "30,45,60,75", 24: "30,40,50,60,70,80"}[args.combinations]
    shares = "0.5,0.7" if args.combinations in (4, 6) else ("0.5,0.6,0.7" if args.combinations == 12
                                                             else "0.4,0.5,0.6,0.7")
    axes = [parse_axis(f"observer.friction_adaptation_rate={rates}"),
            parse_axis(f"observer.linear_handling_rate_share={shares}")]
    with tempfile.TemporaryDirectory() as directory:
        rows_per_drive = []
        for name in DRIVES:
            drive = make_drive(name)
            rows_per_drive.append(len(drive))
            write_drive_csv(drive, Path(directory) / f"{name}.csv")
        sweep = prepare_sweep([directory], axes)
    tasks = sweep.tasks
    print(f"{len(DRIVES)} simulated drives ({', '.join(map(str, rows_per_drive))} rows) x "
          f"{len(sweep.combinations)} combinations = {tasks} tasks")
    serial_time, serial_rows = timed_sweep(sweep, SerialEngine(), args.repeat)
    figures = {}
    for workers in (1, 2):
        start = time.perf_counter()
        with DaskEngine(workers=workers) as engine:
            startup = time.perf_counter() - start
            rows = run_sweep(sweep, engine)
            if canonical(rows) != canonical(serial_rows):
                print(f"MISMATCH: {workers} workers differ from the serial run", file=sys.stderr)
                return 1
            elapsed, inside = timed_work(sweep, engine, args.repeat)
            empty = timed_empty(engine, tasks, args.repeat)
        figures[workers] = (elapsed, startup, empty, inside)
    # the serial run again: the machine is shared, its best time is the work
    serial_time = min(serial_time, timed_sweep(sweep, SerialEngine(), args.repeat)[0])
    work = serial_time / tasks
    print(f"in this process: {serial_time:.2f} s, {tasks / serial_time:.1f} tasks/s, "
          f"work {1e3 * work:.1f} ms per task")
    for workers, (elapsed, startup, empty, inside) in figures.items():
        overhead = elapsed * workers / tasks - inside  # worker-seconds per task beyond its work
        print(f"{workers} worker{'s' if workers > 1 else ' '}: {elapsed:.2f} s, "
              f"{tasks / elapsed:.1f} tasks/s (cluster start {startup:.1f} s); work on the "
              f"worker {1e3 * inside:.1f} ms per task, overhead {1e3 * overhead:+.1f} ms "
              f"({100 * overhead / inside:+.0f}% of the work); an empty task "
              f"{1e3 * empty / tasks:.2f} ms; results equal to the serial run")
    print(f"speed-up 1 -> 2 workers: {figures[1][0] / figures[2][0]:.2f}x")
    return 0

if __name__ == "__main__":
    sys.exit(main())
