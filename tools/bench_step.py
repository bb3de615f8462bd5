"""Per-step cost of the estimators in CPython [microseconds] (a benchmark, not a test).

Prints the median (and p90) of one ``step()`` of the SMO, of each baseline
and of the bank estimator alone, stepping through a real simulated drive,
plus the same 2x2 observer update written with numpy for comparison, and the SMO's step
once a yaw-rate offset has been learned at standstill (each sample is then corrected), and
the SMO's step on straight and track driving, where the bank estimator learns at every step
(the benchmark's lane changes on snow rarely let it).
Goal (issue 34): <= 8 us median per SMO step (trust and friction included) on this drive,
in the build that runs (compiled: docs/compiled.md; the first line names it).
Usage: python tools/bench_step.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np

from smo_can.estimation import build_description
from smo_can.estimation.bicycle import observer_state_step
from smo_can.estimation.records import SensorSample
from smo_can.estimation.registry import ESTIMATORS, make_estimator
from smo_can.sim.maneuvers import make_drive, vehicle_config_for

GOAL_STEP_US = 8.0
"""Issue 34's goal: the median SMO step [us]."""
DRIVE = "continuous_lane_changes_snow"
STRAIGHT_DRIVES = ("bank_straight", "track_laps_dry")
"""Drives of mostly quasi-steady driving, on which the SMO's step is also timed."""


def per_call_us(function: Callable[[int], object], calls: int, repeat: int) -> tuple[float, float]:
    """(median, p90) of the per-call time [us] over ``repeat`` batches of ``calls``."""
    batches = []
    for _ in range(repeat):
        start = time.perf_counter_ns()
        for i in range(calls):
            function(i)
        batches.append((time.perf_counter_ns() - start) / calls / 1000.0)
    batches.sort()
    return statistics.median(batches), batches[min(len(batches) - 1, int(0.9 * len(batches)))]


def drive_steps(name: str) -> tuple[list[SensorSample], list[float]]:
    """A library drive's samples and the dt [s] before each (0.01 s before the first)."""
    drive = make_drive(name)
    return ([s for _, s in drive.samples()],
            np.diff(drive.time, prepend=drive.time[0] - 0.01).tolist())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeat", type=int, default=7, help="batches per figure")
    args = parser.parse_args()
    config = vehicle_config_for(DRIVE)
    samples, dts = drive_steps(DRIVE)
    n = len(samples)
    print(build_description())
    print(f"{'what':<36}{'median [us]':>12}{'p90 [us]':>10}   ({n} steps of {DRIVE} per batch)")
    smo_median = float("nan")
    for name in ESTIMATORS:
        estimator = make_estimator(name, config)

        def step(i: int, e: object = estimator) -> object:
            return e.step(samples[i], dts[i])  # type: ignore[attr-defined]

        median, p90 = per_call_us(step, n, args.repeat)
        print(f"{name + '.step()':<36}{median:>12.2f}{p90:>10.2f}")
        if name == "smo":
            smo_median = median

    # after a standstill the yaw-rate offset is learned and every sample is corrected (a new
    # sample per tick): what a deployed car pays (the drive itself starts at speed)
    corrected = make_estimator("smo", config)
    corrected.yaw_offset.offset = 0.003  # type: ignore[attr-defined]

    def corrected_step(i: int) -> object:
        return corrected.step(samples[i], dts[i])

    median, p90 = per_call_us(corrected_step, n, args.repeat)
    print(f"{'smo.step(), yaw-rate offset learned':<36}{median:>12.2f}{p90:>10.2f}")

    for name in STRAIGHT_DRIVES:  # the bank estimator learning at (nearly) every step
        other_samples, other_dts = drive_steps(name)
        observer = make_estimator("smo", vehicle_config_for(name))

        def other_step(i: int, e: object = observer, rows: list[SensorSample] = other_samples,
                       steps: list[float] = other_dts) -> object:
            return e.step(rows[i], steps[i])  # type: ignore[attr-defined]

        median, p90 = per_call_us(other_step, len(other_samples), args.repeat)
        print(f"{'smo.step(), ' + name:<36}{median:>12.2f}{p90:>10.2f}")

    bank = make_estimator("smo", config).bank  # type: ignore[attr-defined]

    def bank_step(i: int) -> float:
        s = samples[i]
        return float(bank.update(s.steering_wheel_angle, s.yaw_rate, s.lateral_acceleration,
                                 s.vehicle_speed, dts[i]))

    median, p90 = per_call_us(bank_step, n, args.repeat)
    print(f"{'BankBiasEstimator.update()':<36}{median:>12.2f}{p90:>10.2f}")

    vehicle = config.vehicle

    def float_update(i: int) -> object:
        s = samples[i]
        return observer_state_step(
            vehicle, lateral_velocity=0.1, yaw_rate=s.yaw_rate, front_cornering_stiffness=1.2e5,
            rear_cornering_stiffness=1.3e5, road_wheel_angle=0.01,
            speed=max(s.vehicle_speed, 5.0), measured_yaw_rate=s.yaw_rate, yaw_rate_gain=40.0,
            dt=0.01)

    def numpy_update(i: int) -> object:
        s = samples[i]
        u = max(s.vehicle_speed, 5.0)
        m, inertia = vehicle.mass, vehicle.yaw_inertia
        a, b = vehicle.cg_to_front_axle, vehicle.cg_to_rear_axle
        cf, cr = 1.2e5, 1.3e5
        a_lc = np.array([[-(cf + cr) / (m * u), (b * cr - a * cf) / (m * u)],
                         [(b * cr - a * cf) / (inertia * u),
                          -(a * a * cf + b * b * cr) / (inertia * u) - 40.0]])
        f = np.array([cf * 0.01 / m - u * s.yaw_rate, a * cf * 0.01 / inertia + 40.0 * s.yaw_rate])
        return np.linalg.solve(np.eye(2) - 0.01 * a_lc, np.array([0.1, s.yaw_rate]) + 0.01 * f)

    for label, function in (("2x2 update, pure floats", float_update),
                            ("2x2 update, numpy", numpy_update)):
        median, p90 = per_call_us(function, n, args.repeat)
        print(f"{label:<36}{median:>12.2f}{p90:>10.2f}")
    met = "met" if smo_median <= GOAL_STEP_US else "NOT met"
    print(f"goal: SMO step <= {GOAL_STEP_US:g} us median: {met} ({smo_median:.2f} us)")


if __name__ == "__main__":
    main()
