"""The maneuver library: named, seeded scenarios (paper Sections 4 and 5, and beyond).

Every drive starts with straight driving so the bias estimator has seen
quasi-steady conditions, as a logged test drive does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from smo_can.drive import Drive
from smo_can.sim import lti
from smo_can.sim.drivers import DriftDriver, OpenLoopDriver, PathDriver
from smo_can.sim.sensors import SensorParameters
from smo_can.sim.simulate import Scenario, simulate
from smo_can.sim.tire import TireParameters
from smo_can.sim.vehicle_model import SimVehicleParameters

DEG = math.pi / 180.0


def ramp(t: float, t0: float, t1: float, v0: float, v1: float) -> float:
    """Linear ramp from v0 at t0 to v1 at t1, held outside."""
    if t <= t0:
        return v0
    if t >= t1:
        return v1
    return v0 + (v1 - v0) * (t - t0) / (t1 - t0)


def smooth_step(x: float) -> float:
    """0 for x <= 0, 1 for x >= 1, C1-smooth between."""
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


def constant(value: float) -> Callable[[float], float]:
    """A profile that is ``value`` at every time."""
    return lambda t: value


def lane_path(changes: list[tuple[float, float, float]]) -> Callable[[float, float], float]:
    """Straight path along X with lane changes (start X [m], length [m], lateral offset [m]).

    Returns the signed lateral error (how far the point lies right of the path).
    """

    def target(x: float) -> float:
        return sum(offset * smooth_step((x - start) / length) for start, length, offset in changes)

    return lambda x, y: target(x) - y


def circle_path(radius: float) -> tuple[Callable[[float, float], float], Callable[[float, float], float]]:
    """Counter-clockwise circle through the origin, heading +X: (error, curvature)."""

    def error(x: float, y: float) -> float:
        return math.hypot(x, y - radius) - radius

    return error, lambda x, y: 1.0 / radius


def sine_steer(start: float, frequency: float, amplitudes: list[float]) -> Callable[[float], float]:
    """Sine steering [rad]: one half-period per amplitude [rad], starting at ``start`` [s]."""
    half = 0.5 / frequency

    def profile(t: float) -> float:
        k = int((t - start) // half)
        if t < start or k >= len(amplitudes):
            return 0.0
        return amplitudes[k] * math.sin(math.pi * (t - start - k * half) / half) * (
            1.0 if k % 2 == 0 else -1.0
        )

    return profile


@dataclass(frozen=True)
class Maneuver:
    """A named drive: how to make it and what it is."""

    name: str
    group: str
    """"section4", "section5" or "beyond"."""
    description: str
    make: Callable[[int], Drive]
    """Seed -> drive."""


def _lti(event: str) -> Callable[[int], Drive]:
    def make(seed: int) -> Drive:
        drive = lti.section4_drive(SimVehicleParameters().nominal_bicycle(), event)
        drive.name = f"lti_{event}"
        return drive

    return make


def _sim(scenario: Callable[[int], Scenario]) -> Callable[[int], Drive]:
    return lambda seed: simulate(scenario(seed))


def step_steer(seed: int) -> Scenario:
    """Step steer of 30 deg at 25 m/s on dry asphalt."""
    return Scenario(
        "step_steer", 10.0,
        lambda p: OpenLoopDriver(p, constant(25.0), lambda t: 30 * DEG * smooth_step((t - 3) / 0.2)),
        25.0, seed=seed,
    )


def slalom_and_turn(seed: int) -> Scenario:
    """0.5 Hz slalom of 40 deg then a steady 40 deg turn, 22 m/s, dry."""
    slalom = sine_steer(3.0, 0.5, [40 * DEG] * 8)
    return Scenario(
        "slalom_and_turn", 15.0,
        lambda p: OpenLoopDriver(
            p, constant(22.0), lambda t: slalom(t) if t < 11 else 40 * DEG * smooth_step(t - 11)
        ),
        22.0, seed=seed,
    )


def slow_j_turn_snow(seed: int) -> Scenario:
    """Slow J-turn / side drift on packed snow (mu 0.35): rear slip builds to ~15 deg, then brake."""

    def target_rear_slip(t: float) -> float:
        # ~2 deg/s from 4 to 6 s and ~5 deg/s from 6 to 8 s into the maneuver (paper Fig. 5.1)
        t0 = 3.0
        return -(ramp(t, t0 + 4, t0 + 6, 0.0, 4.0) + ramp(t, t0 + 6, t0 + 8.5, 0.0, 12.0)) * DEG

    def driver(p: SimVehicleParameters) -> DriftDriver:
        return DriftDriver(
            p, constant(10.5),
            target_yaw_rate=lambda t: ramp(t, 3.0, 5.5, 0.0, 16 * DEG) * (1.0 - smooth_step(t - 13.0)),
            target_rear_slip=target_rear_slip,
            drift_start=7.0,
            brake_deceleration=lambda t: 2.5 if t > 13.0 else 0.0,
        )

    return Scenario(
        "slow_j_turn_snow", 17.0, driver, 10.5, mu=constant(0.35), seed=seed,
        description="slow drift: rear slip 2 deg/s then 5 deg/s up to ~15 deg, then brake",
    )


def drift_lane_changes(
    start: float, frequency: float, yaw_rate: float, rear_slip: float, half_periods: int
) -> tuple[Callable[[float], float], Callable[[float], float]]:
    """Yaw rate and rear slip magnitude targets [rad/s, rad] of lane changes with a drifting rear."""
    half = 0.5 / frequency

    def phase(t: float) -> float | None:
        k = (t - start) / half
        return None if t < start or k >= half_periods else k

    def yaw(t: float) -> float:
        k = phase(t)
        return 0.0 if k is None else yaw_rate * math.sin(math.pi * k)

    def slip(t: float) -> float:
        k = phase(t)
        return 0.0 if k is None else rear_slip * math.sin(math.pi * k) ** 2

    return yaw, slip


def wide_lane_change_low_mu(seed: int) -> Scenario:
    """Wide lane change on a low-mu surface (mu 0.3) at 14 m/s; rear slip ~10 deg."""
    yaw, slip = drift_lane_changes(3.0, 0.2, 15 * DEG, 10 * DEG, 2)
    return Scenario(
        "wide_lane_change_low_mu", 16.0,
        lambda p: DriftDriver(p, constant(14.0), yaw, slip, 3.0), 14.0, mu=constant(0.3),
        seed=seed,
    )


def continuous_lane_changes_snow(seed: int) -> Scenario:
    """Continuous lane changes on packed snow (mu 0.4) at 14 m/s; rear slip up to ~20 deg."""
    yaw, slip = drift_lane_changes(3.0, 0.3, 25 * DEG, 26 * DEG, 5)
    return Scenario(
        "continuous_lane_changes_snow", 15.0,
        lambda p: DriftDriver(p, constant(14.0), yaw, slip, 3.0), 14.0, mu=constant(0.4),
        seed=seed,
    )


def slalom_bank_high_mu(seed: int) -> Scenario:
    """Slalom on dry asphalt over a road bank that varies up to 8 deg; rear slip ~5 deg."""
    steer = sine_steer(3.0, 0.6, [85 * DEG] * 10)
    return Scenario(
        "slalom_bank_high_mu", 14.0,
        lambda p: OpenLoopDriver(p, constant(19.0), steer), 19.0, mu=constant(1.0),
        bank=lambda t: 8 * DEG * smooth_step((t - 2.0) / 4.0) * (1.0 - 0.5 * smooth_step((t - 9) / 3)),
        seed=seed,
    )


MANEUVERS: dict[str, Maneuver] = {}


def _register(name: str, group: str, description: str, make: Callable[[int], Drive]) -> None:
    MANEUVERS[name] = Maneuver(name, group, description, make)


_register("lti_step_steer", "section4", "Section 4 step steer on the LTI model, ideal sensors",
          _lti("step_steer"))
_register("lti_slalom_and_turn", "section4", "Section 4 slalom and turn on the LTI model",
          _lti("slalom_and_turn"))
_register("step_steer", "section4", step_steer.__doc__ or "", _sim(step_steer))
_register("slalom_and_turn", "section4", slalom_and_turn.__doc__ or "", _sim(slalom_and_turn))
_register("slow_j_turn_snow", "section5", slow_j_turn_snow.__doc__ or "", _sim(slow_j_turn_snow))
_register("wide_lane_change_low_mu", "section5", wide_lane_change_low_mu.__doc__ or "",
          _sim(wide_lane_change_low_mu))
_register("continuous_lane_changes_snow", "section5", continuous_lane_changes_snow.__doc__ or "",
          _sim(continuous_lane_changes_snow))
_register("slalom_bank_high_mu", "section5", slalom_bank_high_mu.__doc__ or "",
          _sim(slalom_bank_high_mu))

_unused = (replace, PathDriver, SensorParameters, TireParameters)


def make_drive(name: str, seed: int = 1) -> Drive:
    """The named maneuver's drive for a seed."""
    return MANEUVERS[name].make(seed)
