"""Validity after a restart: how soon is the estimate valid again, and is it then right?

For each library drive (but the LTI ones) and seed: the SMO on the uninterrupted drive,
then with a 1 s dropout (every frame lost: ``smo_can.sim.faults.with_dropout``) starting
mid-corner, at the limit and in a drift, where the drive has them (:func:`cases`), and
with the steering angle's frames lost for 2 s in the drift: a stale input role, as the
daemon's tick delivers it (:func:`run_stale_input`: the estimator stepped with the steering
NaN, degraded, then going on from the propagated state), and with its frames carrying
garbage for 2 s in the drift (:func:`run_garbage_steering`: implausible values, every check
sum good; degraded likewise once the plausibility check faults the steering alone).

Per case: the share of valid rows (at the scoring speed) in the window after the frames
return (1-4 s for a dropout, 1-2 s for the steering fault), the worst excess |rear slip
error| [deg] of a valid row after the return over the uninterrupted run's at the same
time (up to the window's end: later the two runs are two estimates, not a restart's
effect), and the time to the first valid row [s]. The issue's goals: a dropout mid-corner
valid >= 99% and no excess > 0.3 deg; the steering fault in slow_j_turn_snow's drift
valid >= 95% and no excess > 0.5 deg.

Usage: python tools/restart_benchmark.py [--drives a,b] [--seeds 3,4] [--jobs 2]
           [--markdown FILE]
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from smo_can.estimation.records import Estimator
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.scoring.evaluate import SCORING_SPEED, run_estimator
from smo_can.sim import faults
from smo_can.sim.maneuvers import MANEUVERS, make_drive, vehicle_config_for
from smo_can.testing.scripts import written_by

SKIPPED_GROUPS = ("section4",)
"""The LTI drives of the paper's section 4: no corner, limit or drift to restart in."""
DROPOUT = 1.0
"""Length [s] of the dropout."""
STALE_STEERING = 2.0
"""Length [s] of the steering angle's fault."""
DROPOUT_WINDOW = (1.0, 4.0)
"""Window [s after the frames return] over which a dropout's valid share is taken."""
STALE_WINDOW = (1.0, 2.0)
"""Window [s after the steering returns] over which its valid share is taken."""
SETTLE_BEFORE = 3.0
"""Time [s] into the drive before which no case starts (the observer's own start)."""
MID_CORNER = (0.5, 0.8)
"""True friction utilization [-] range of a steady corner's row, with |a_y| at least
CORNER_ACCELERATION of the drive's largest."""
CORNER_ACCELERATION = 0.5
"""Share [-] of the drive's largest |a_y| that makes a corner."""
AT_THE_LIMIT = 0.9
"""True friction utilization [-] from which a row is at the limit."""
DRIFT_SLIP = math.radians(5.0)
"""True |rear slip| [rad] from which a row is in a drift."""
GOALS = {"mid-corner": (0.99, 0.3), "steering 2 s, drift": (0.95, 0.5)}
"""Case -> (least valid share [-], largest excess [deg]): the issue's goals."""


@dataclass(frozen=True)
class Case:
    """One restart: what it is, its fault's start and length [s]."""

    kind: str
    start: float
    duration: float

    @property
    def stale(self) -> bool:
        """True for the steering angle's fault (frames keep coming for the others)."""
        return self.kind.startswith("steering")


def _first(mask: npt.NDArray[np.bool_], time: npt.NDArray[np.float64], earliest: float,
           latest: float) -> float | None:
    """The first time in [earliest, latest] where ``mask`` holds for the next 0.5 s."""
    period = float(np.median(np.diff(time)))
    run = max(1, round(0.5 / period))
    held = np.convolve(mask.astype(float), np.ones(run), mode="full")[run - 1:] >= run
    rows = np.flatnonzero(held & (time >= earliest) & (time <= latest))
    return float(time[rows[0]]) if rows.size else None


def cases(drive: Drive) -> list[Case]:
    """The restarts a drive has room for, from its true motion: mid-corner (a steady corner
    at MID_CORNER utilization), at the limit (AT_THE_LIMIT), in a drift (DRIFT_SLIP), each
    at the first such row after SETTLE_BEFORE that stays so for 0.5 s and leaves 4 s after
    the frames return; and the steering fault at the drift's."""
    time = drive.time
    extra = drive.extra
    utilization = extra.get("true_friction_utilization", np.zeros(len(drive)))
    acceleration = np.abs(extra.get("true_lateral_acceleration", drive.lateral_acceleration))
    moving = drive.vehicle_speed >= SCORING_SPEED + 1.0
    earliest = float(time[0]) + SETTLE_BEFORE
    latest = float(time[-1]) - DROPOUT - DROPOUT_WINDOW[1]
    found: list[Case] = []
    corner = (moving & (acceleration >= CORNER_ACCELERATION * acceleration.max())
              & (utilization >= MID_CORNER[0]) & (utilization <= MID_CORNER[1]))
    limit = moving & (utilization >= AT_THE_LIMIT)
    drift = moving & (np.abs(drive.reference["rear_slip_angle"]) >= DRIFT_SLIP)
    for kind, mask in (("mid-corner", corner), ("at the limit", limit), ("drift", drift)):
        start = _first(mask, time, earliest, latest)
        if start is not None:
            found.append(Case(kind, start, DROPOUT))
    start = _first(drift, time, earliest, float(time[-1]) - STALE_STEERING - STALE_WINDOW[1])
    if start is not None:
        found.append(Case("steering 2 s, drift", start, STALE_STEERING))
        found.append(Case("steering garbage 2 s, drift", start, STALE_STEERING))
    return found


def run_stale_input(estimator: Estimator, drive: Drive, window: npt.NDArray[np.bool_]
                    ) -> EstimateTrace:
    """As :func:`smo_can.scoring.evaluate.run_estimator`, with the steering angle stale
    over ``window``'s rows as the tick (``smo_can.can.tick``) runs the estimator then:
    every tick stepped with its own dt, the fresh inputs and NaN for the steering angle
    (degraded: v propagated by the kinematics, invalid)."""
    lost = faults.copy_drive(drive)
    lost.steering_wheel_angle[window] = math.nan  # a drive's NaN is the tick's stale role
    return run_estimator(estimator, lost)


GARBAGE_STEERING = 10.0
"""[rad] the steering garbage's span: uniform in +- this, a new value every row."""


def run_garbage_steering(estimator: Estimator, drive: Drive, window: npt.NDArray[np.bool_],
                         seed: int) -> EstimateTrace:
    """As :func:`smo_can.scoring.evaluate.run_estimator`, with the steering angle random in
    +- :data:`GARBAGE_STEERING` over ``window``'s rows (a sensor sending garbage in frames
    whose counter and CRC are good: only the plausibility check can tell)."""
    broken = faults.copy_drive(drive)
    rng = np.random.default_rng(seed)
    broken.steering_wheel_angle[window] = rng.uniform(-GARBAGE_STEERING, GARBAGE_STEERING,
                                                      int(window.sum()))
    return run_estimator(estimator, broken)


@dataclass(frozen=True)
class Result:
    """One case's figures."""

    drive: str
    seed: int
    kind: str
    start: float
    """Fault start [s into the drive]."""
    valid_share: float
    """Share [-] of the window's rows at the scoring speed that are valid."""
    worst_excess: float
    """Largest excess |rear slip error| [deg] of a valid row from the return to the window's
    end (0: none)."""
    time_to_valid: float
    """Time [s] from the return to the first valid row (inf: none)."""

    @property
    def goal(self) -> tuple[float, float] | None:
        """(least share, largest excess [deg]) the issue asks of this case, if any."""
        if self.kind == "mid-corner":
            return GOALS["mid-corner"]
        if self.kind.startswith("steering") and self.drive == "slow_j_turn_snow":
            return GOALS["steering 2 s, drift"]
        return None


def score_case(drive: Drive, clean: EstimateTrace, name: str, seed: int, case: Case) -> Result:
    """Run one case and score it against the uninterrupted ``clean`` trace."""
    config = vehicle_config_for(name)
    window = faults.fault_window(drive, case.start, case.duration)
    if case.stale:
        faulted = drive
        estimator = make_estimator("smo", config)
        trace = (run_garbage_steering(estimator, drive, window, seed)
                 if "garbage" in case.kind else run_stale_input(estimator, drive, window))
        clean_rows = np.arange(len(drive))
        after = np.zeros(len(drive), dtype=bool)
        after[int(np.flatnonzero(window)[-1]) + 1:] = True
        seconds = STALE_WINDOW
    else:
        faulted = faults.with_dropout(drive, case.start, case.duration)
        trace = run_estimator(make_estimator("smo", config), faulted)
        clean_rows = np.flatnonzero(~window)
        after = faulted.time > case.start
        seconds = DROPOUT_WINDOW
    back = float(faulted.time[np.flatnonzero(after)[0]])
    since = faulted.time - back
    reference = np.degrees(faulted.reference["rear_slip_angle"])
    excess = (np.abs(np.degrees(trace.columns["rear_slip_angle"]) - reference)
              - np.abs(np.degrees(clean.columns["rear_slip_angle"][clean_rows]) - reference))
    valid = trace.valid > 0.5
    scored = faulted.vehicle_speed >= SCORING_SPEED
    rows = scored & (since >= seconds[0]) & (since < seconds[1])
    share = float(np.mean(valid[rows])) if rows.any() else math.nan
    chosen = valid & scored & after & (since < seconds[1])
    worst = float(max(0.0, excess[chosen].max())) if chosen.any() else 0.0
    first = np.flatnonzero(valid & after)
    to_valid = float(since[first[0]]) if first.size else math.inf
    return Result(name, seed, case.kind, case.start - float(drive.time[0]), share, worst,
                  to_valid)


def score_drive(name: str, seed: int) -> list[Result]:
    """Every case of one drive and seed."""
    drive = make_drive(name, seed)
    clean = run_estimator(make_estimator("smo", vehicle_config_for(name)), drive)
    return [score_case(drive, clean, name, seed, case) for case in cases(drive)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--drives", default="", help="comma-separated (default: all but LTI)")
    parser.add_argument("--seeds", default="3,4", help="comma-separated noise seeds")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--markdown", help="also write the table to this file")
    args = parser.parse_args()
    names = ([n for n in args.drives.split(",") if n] or
             [n for n, m in MANEUVERS.items() if m.group not in SKIPPED_GROUPS])
    seeds = [int(s) for s in args.seeds.split(",") if s]
    header = ("| drive | seed | case | start [s] | valid share | worst excess [deg] "
              "| time to valid [s] | goal |")
    lines = [header, "|" + "---|" * 8]
    print(header, flush=True)
    results: list[Result] = []
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(score_drive, n, s) for s in seeds for n in names]
        for future in futures:
            for r in future.result():
                results.append(r)
                goal = r.goal
                verdict = "" if goal is None else (
                    "met" if r.valid_share >= goal[0] and r.worst_excess <= goal[1]
                    else "missed")
                line = (f"| {r.drive} | {r.seed} | {r.kind} | {r.start:.2f} | "
                        f"{100 * r.valid_share:.1f}% | {r.worst_excess:.2f} | "
                        f"{r.time_to_valid:.2f} | {verdict} |")
                lines.append(line)
                print(line, flush=True)
    shares = [r.valid_share for r in results if not math.isnan(r.valid_share)]
    goals = [r for r in results if r.goal is not None]
    met = sum(r.valid_share >= r.goal[0] and r.worst_excess <= r.goal[1]  # type: ignore[index]
              for r in goals)
    summary = (f"{len(results)} cases, seeds {args.seeds}: mean valid share "
               f"{100 * float(np.mean(shares)):.1f}%, worst excess "
               f"{max(r.worst_excess for r in results):.2f} deg, goals met {met}/{len(goals)}")
    print(summary)
    if args.markdown:
        command = f"python tools/restart_benchmark.py --seeds {args.seeds} --markdown {args.markdown}"
        title = f"# Validity after a restart\n\n{written_by(command)}\n"
        with open(args.markdown, "w", encoding="utf-8") as out:
            out.write("\n".join([title, *lines, "", summary, ""]))


if __name__ == "__main__":
    main()
