"""The maneuver library: named, seeded scenarios (paper Sections 4 and 5, and beyond).

Every drive starts with straight driving so the bias estimator has seen
quasi-steady conditions, as a logged test drive does.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields, replace

from smo_can.estimation.vehicle import VehicleConfig, VehicleParameters
from smo_can.io.drive_csv import Drive
from smo_can.sim import lti
from smo_can.sim.drivers import DriftDriver, OpenLoopDriver, PathDriver, TrackDriver
from smo_can.sim.sensors import VIBRATING, SensorParameters
from smo_can.sim.simulate import Scenario, simulate
from smo_can.sim.tire import TireParameters
from smo_can.sim.track import Corner, Straight, Track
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


def smoother_step(x: float) -> float:
    """0 for x <= 0, 1 for x >= 1, C2-smooth between."""
    x = min(1.0, max(0.0, x))
    return x * x * x * (x * (6.0 * x - 15.0) + 10.0)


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
    """"section4", "section5", "beyond", "other_vehicle" or "dry_track"."""
    description: str
    make: Callable[[int], Drive]
    """Seed -> drive."""
    vehicle: SimVehicleParameters
    """The simulated car; its ``nominal_bicycle()`` is the drive's vehicle TOML."""
    toml_errors: Mapping[str, float] = field(default_factory=dict)
    """How the vehicle TOML an engineer wrote for this car is off: factors on fields of
    :class:`~smo_can.estimation.vehicle.VehicleParameters` (e.g. ``{"yaw_inertia": 1.15}``: the TOML's
    yaw inertia 15% above the simulated car's). Empty: the TOML is the car's nominal bicycle."""
    scenario: Callable[[int], Scenario] | None = None
    """Seed -> the scenario that :attr:`make` simulates (None for the LTI drives): how a
    lapping drive is made for another duration (:func:`make_drive`)."""

    def __post_init__(self) -> None:
        known = {f.name for f in fields(VehicleParameters)}
        unknown = sorted(set(self.toml_errors) - known)
        if unknown:
            raise ValueError(f"maneuver {self.name}: toml_errors names no vehicle field: "
                             f"{', '.join(unknown)}")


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
        return -(ramp(t, t0 + 4, t0 + 6, 0.0, 4.0) + ramp(t, t0 + 6, t0 + 8.5, 0.0, 10.0)) * DEG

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
    """Slalom on dry asphalt on a banked road (6 deg, varying +-2 deg); rear slip ~5 deg."""
    steer = sine_steer(5.0, 0.6, [85 * DEG] * 10)

    def bank(t: float) -> float:
        varying = 2.0 * math.sin(2.0 * math.pi * (t - 5.0) / 8.0) if t > 5.0 else 0.0
        return (6.0 * smooth_step((t - 0.5) / 2.0) + varying) * DEG

    return Scenario(
        "slalom_bank_high_mu", 16.0,
        lambda p: OpenLoopDriver(p, constant(19.0), steer), 19.0, mu=constant(1.0), bank=bank,
        seed=seed,
    )


def sine_path(
    start: float, wavelength: float, amplitude: float, cycles: int, preview: float = 0.0
) -> tuple[Callable[[float, float], float], Callable[[float, float], float]]:
    """Slalom path along X: ``cycles`` sine periods of ``wavelength`` [m] and ``amplitude``
    [m] from X = ``start`` [m], faded in and out over a period: (lateral error,
    curvature ``preview`` [m] ahead)."""
    k = 2.0 * math.pi / wavelength
    end = start + cycles * wavelength

    def target(x: float) -> float:
        if x <= start or x >= end:
            return 0.0
        fade = smoother_step((x - start) / wavelength) * smoother_step((end - x) / wavelength)
        return amplitude * fade * math.sin(k * (x - start))

    def curvature(x: float, y: float) -> float:
        h = 0.5
        xp = x + preview
        slope = (target(xp + h) - target(xp - h)) / (2.0 * h)
        second = (target(xp + h) - 2.0 * target(xp) + target(xp - h)) / (h * h)
        return second / math.pow(1.0 + slope * slope, 1.5)

    return (lambda x, y: target(x) - y), curvature


def slalom_bank_ramp_dry(seed: int) -> Scenario:
    """Closed-loop slalom on dry asphalt (mu 1.0) at 20 m/s, 0.5 Hz, up to 0.75 g, while the
    road bank ramps 0 -> 6 -> 0 deg during it (no quasi-steady driving on the bank)."""
    error, curvature = sine_path(60.0, 40.0, 1.0, 7, preview=3.0)

    def bank(t: float) -> float:
        return 6.0 * DEG * (smooth_step((t - 5.0) / 4.0) - smooth_step((t - 11.0) / 4.0))

    return Scenario(
        "slalom_bank_ramp_dry", 20.0,
        lambda p: PathDriver(p, constant(20.0), error, curvature, preview_time=0.3),
        20.0, mu=constant(1.0), bank=bank, seed=seed,
        description="slalom while the bank ramps 0 -> 6 -> 0 deg",
    )


def bank_straight(seed: int) -> Scenario:
    """Straight driving at 22 m/s over a bank changing 0 -> 7 deg -> 0 (driver holds the lane)."""

    def bank(t: float) -> float:
        return 7.0 * DEG * (smooth_step((t - 3.0) / 4.0) - smooth_step((t - 11.0) / 4.0))

    return Scenario(
        "bank_straight", 18.0,
        lambda p: PathDriver(p, constant(22.0), lane_path([])), 22.0, bank=bank, seed=seed,
    )


def brake_in_turn(seed: int) -> Scenario:
    """Steady 100 m circle at 24 m/s on dry asphalt, then braking at 6 m/s^2 in the turn."""
    error, curvature = circle_path(100.0)
    return Scenario(
        "brake_in_turn", 10.0,
        lambda p: PathDriver(
            p, constant(24.0), error, curvature,
            brake_deceleration=lambda t: 6.0 if 6.0 < t < 9.0 else 0.0,
        ),
        24.0, seed=seed,
    )


def standstill_drive_off_stop(seed: int) -> Scenario:
    """Standing still, driving off to 15 m/s with a curve, and stopping again."""
    steer = sine_steer(7.0, 0.2, [40 * DEG, 40 * DEG])

    def speed(t: float) -> float:
        return ramp(t, 2.0, 9.5, 0.0, 15.0) if t < 14.0 else ramp(t, 14.0, 19.0, 15.0, 0.0)

    return Scenario(
        "standstill_drive_off_stop", 22.0,
        lambda p: OpenLoopDriver(
            p, speed, steer, brake_deceleration=lambda t: 3.5 if t > 14.0 and t < 19.5 else 0.0
        ),
        0.0, seed=seed,
    )


def low_speed_maneuvering(seed: int) -> Scenario:
    """Parking-lot driving at 1-3 m/s with large steering, below the observer's range."""
    steer = sine_steer(2.0, 0.1, [400 * DEG, 450 * DEG])
    return Scenario(
        "low_speed_maneuvering", 14.0,
        lambda p: OpenLoopDriver(p, lambda t: ramp(t, 0.0, 3.0, 1.0, 3.0), steer), 1.0,
        seed=seed,
    )


def circle_to_limit(seed: int) -> Scenario:
    """Steady 60 m circle, front-wheel drive, speed rising 12 -> 25 m/s past the dry limit."""
    error, curvature = circle_path(60.0)
    return Scenario(
        "circle_to_limit", 30.0,
        lambda p: PathDriver(p, lambda t: ramp(t, 3.0, 28.0, 12.0, 25.0), error, curvature),
        12.0, seed=seed, vehicle=SimVehicleParameters(drive="front"),
    )


def sensor_offset(seed: int) -> Scenario:
    """Lane changes at 20 m/s on dry asphalt with large sensor offsets (0.5 m/s^2, 1 deg/s)."""
    path = lane_path([(80.0, 40.0, 3.5), (160.0, 40.0, -3.5), (240.0, 40.0, 3.5)])
    return Scenario(
        "sensor_offset", 16.0,
        lambda p: PathDriver(p, constant(20.0), path), 20.0, seed=seed,
        sensors=SensorParameters(lateral_acceleration_offset=0.5, yaw_rate_offset=1.0 * DEG),
    )


def lane_change_ice(seed: int) -> Scenario:
    """Lane changes on ice (mu 0.15) at 12 m/s with the rear stepping out (~8 deg)."""
    yaw, slip = drift_lane_changes(3.0, 0.22, 10 * DEG, 9 * DEG, 3)
    return Scenario(
        "lane_change_ice", 14.0,
        lambda p: DriftDriver(p, constant(12.0), yaw, slip, 3.0), 12.0, mu=constant(0.15),
        seed=seed,
    )


SUV = SimVehicleParameters(
    mass=2300.0, yaw_inertia=4400.0, cg_to_front_axle=1.35, cg_to_rear_axle=1.60,
    track_front=1.65, track_rear=1.65, cg_height=0.72, steering_ratio=17.5,
    roll_stiffness_front_share=0.6, drag_coefficient=0.55, drive="rear", brake_front_share=0.7,
    front_tire=TireParameters(stiffness_peak=105000.0, stiffness_load=9500.0, shape=1.35,
                              curvature=-0.3, nominal_load=5500.0, relaxation_length=0.55),
    rear_tire=TireParameters(stiffness_peak=115000.0, stiffness_load=9500.0, shape=1.35,
                             curvature=-0.3, nominal_load=5500.0, relaxation_length=0.55),
)
"""A second, different car: heavier, taller, longer, other tires and steering."""


SUV_TRACK = replace(SUV, roll_stiffness_front_share=0.5).with_tires(grip=1.6)
"""The SUV prepared for a track day: performance tires (same linear-range stiffness, so
the same vehicle TOML) and a rear anti-roll bar that balances its load transfer."""


@functools.cache
def suv_track() -> Track:
    """A 3.2 km circuit for the SUV: four corners of 70-160 m radius (three left, one
    right) held 5-10 s at 0.82 g, straights up to 50 m/s; 86 s a lap."""
    return Track(
        [Straight(470.0), Corner(160 * DEG, 70.0), Straight(200.0), Corner(-100 * DEG, 160.0),
         Straight(200.0), Corner(170 * DEG, 120.0), Straight(670.0), Corner(130 * DEG, 90.0),
         Straight(200.0)],
        closing=(0, 6), corner_acceleration=0.82 * 9.81, top_speed=50.0,
    )


def suv_track_laps_dry(seed: int) -> Scenario:
    """110 s of lapping a dry 3.2 km track (mu 1.0) with the SUV on performance tires:
    corners of 70-160 m radius both ways held 5-10 s at 0.82 g, 23-50 m/s, secant
    cornering stiffness 0.65-0.67 of nominal, vibrating sensors, TOML yaw inertia x1.15."""
    track = suv_track()
    return Scenario(
        "suv_track_laps_dry", 110.0, lambda p: TrackDriver(p, track), track.speed_at(0.0)[0],
        sensors=VIBRATING, seed=seed, vehicle=SUV_TRACK,
        description="the SUV lapping near the dry limit (secant stiffness ~0.7 nominal)",
    )


def suv_slow_j_turn_snow(seed: int) -> Scenario:
    """The slow J-turn on snow with the SUV."""
    return replace(slow_j_turn_snow(seed), name="suv_slow_j_turn_snow", vehicle=SUV)


def suv_slalom_bank_high_mu(seed: int) -> Scenario:
    """The banked slalom with the SUV (lower amplitude: the SUV's slower steering)."""
    steer = sine_steer(5.0, 0.5, [80 * DEG] * 8)
    return replace(
        slalom_bank_high_mu(seed), name="suv_slalom_bank_high_mu", vehicle=SUV,
        make_driver=lambda p: OpenLoopDriver(p, constant(19.0), steer),
    )


def suv_continuous_lane_changes_snow(seed: int) -> Scenario:
    """Continuous lane changes on packed snow with the SUV."""
    return replace(
        continuous_lane_changes_snow(seed), name="suv_continuous_lane_changes_snow", vehicle=SUV
    )


@functools.cache
def dry_track(
    corner_acceleration: float | None = None, braking: float = 6.0
) -> Track:
    """A 4.7 km circuit: long straights up to 60 m/s, six corners of 60-250 m radius (four
    left, two right) held 5-10 s at 0.86 g (``corner_acceleration`` [m/s^2]), braking at
    6 m/s^2 (``braking``) before each; 115 s a lap."""
    return Track(
        [Straight(300.0), Corner(130 * DEG, 100.0), Straight(300.0), Corner(-80 * DEG, 250.0),
         Straight(200.0), Corner(180 * DEG, 60.0), Straight(700.0), Corner(-100 * DEG, 130.0),
         Straight(250.0), Corner(140 * DEG, 180.0), Straight(400.0), Corner(90 * DEG, 150.0),
         Straight(300.0)],
        closing=(0, 6), braking=braking,
        corner_acceleration=TRACK_CORNER_ACCELERATION if corner_acceleration is None else (
            corner_acceleration),
    )


PERFORMANCE_TIRE = TireParameters(grip=1.35)
"""The sedan's tire with the grip of a performance tire on a dry track: the same
linear-range stiffness (so the same vehicle TOML), a limit near 1.15 g (the measured
track drive reached 13 m/s^2)."""
TRACK_CAR = SimVehicleParameters(cg_height=0.50, front_tire=PERFORMANCE_TIRE,
                                 rear_tire=PERFORMANCE_TIRE)
"""The sedan as a track car: lower, on performance tires."""
TRACK_CORNER_ACCELERATION = 0.86 * 9.81
"""Lateral acceleration of the dry track's corners [m/s^2]."""
RACE_TIRE = TireParameters(grip=1.9)
"""Slicks on a dry road: ~1.4 g before the car slides, a secant stiffness down to ~0.5 of the
linear one at the 1.25 g the race drive corners at."""
RACE_CAR = SimVehicleParameters(cg_height=0.45, front_tire=RACE_TIRE, rear_tire=RACE_TIRE)
"""The sedan as a race car: lower still, on slicks."""
RACE_CORNER_ACCELERATION = 1.25 * 9.81
"""Lateral acceleration of the race drive's corners [m/s^2] (the measured drive's |a_y|
reached 13 m/s^2)."""
TRACK_TOML_ERRORS = {"yaw_inertia": 1.15}
"""The lapping drives' vehicle TOML: yaw inertia 15% above the car's (as measured data had)."""


def track_laps_dry(seed: int) -> Scenario:
    """Three minutes of lapping a dry 4.7 km track (mu 1.0) on performance tires: corners of
    60-250 m radius both ways held 5-10 s at 0.86 g, 22-60 m/s, secant cornering stiffness
    0.70-0.74 of nominal, vibrating sensors, TOML yaw inertia x1.15."""
    track = dry_track()
    return Scenario(
        "track_laps_dry", 180.0, lambda p: TrackDriver(p, track), track.speed_at(0.0)[0],
        sensors=VIBRATING, seed=seed, vehicle=TRACK_CAR,
        description="continuous lapping near the dry limit (secant stiffness ~0.7 nominal)",
    )


def race_laps_dry(seed: int) -> Scenario:
    """Three minutes of lapping the dry 4.7 km track in a race car on slicks: corners held
    4-8 s at 1.25 g (|a_y| up to 13.7 m/s^2, as the measured drive reached), braking at
    9 m/s^2, 26-60 m/s, secant cornering stiffness 0.5-0.7 of nominal in the corners,
    vibrating sensors, TOML yaw inertia x1.15."""
    track = dry_track(RACE_CORNER_ACCELERATION, braking=9.0)
    return Scenario(
        "race_laps_dry", 180.0, lambda p: TrackDriver(p, track), track.speed_at(0.0)[0],
        sensors=VIBRATING, seed=seed, vehicle=RACE_CAR,
        description="continuous lapping at 1.25 g on slicks (secant stiffness ~0.6 nominal)",
    )


TOML_ERRORS: dict[str, Mapping[str, float]] = {
    "track_laps_dry": TRACK_TOML_ERRORS, "suv_track_laps_dry": TRACK_TOML_ERRORS,
    "race_laps_dry": TRACK_TOML_ERRORS,
}
"""Maneuvers whose vehicle TOML is off (see :attr:`Maneuver.toml_errors`)."""

MANEUVERS: dict[str, Maneuver] = {}
"""The library, by name."""


def _lti(event: str) -> Callable[[int], Drive]:
    def make(seed: int) -> Drive:
        drive = lti.section4_drive(SimVehicleParameters().nominal_bicycle(), event)
        drive.name = f"lti_{event}"
        return drive

    return make


for _event, _doc in (
    ("step_steer", "Section 4 step steer on the LTI model with ideal sensors"),
    ("slalom_and_turn", "Section 4 slalom and turn on the LTI model with ideal sensors"),
):
    MANEUVERS[f"lti_{_event}"] = Maneuver(
        f"lti_{_event}", "section4", _doc, _lti(_event), SimVehicleParameters()
    )

for _group, _scenarios in (
    ("section4", (step_steer, slalom_and_turn)),
    ("section5", (slow_j_turn_snow, wide_lane_change_low_mu, continuous_lane_changes_snow,
                  slalom_bank_high_mu)),
    ("beyond", (bank_straight, brake_in_turn, standstill_drive_off_stop, low_speed_maneuvering,
                circle_to_limit, sensor_offset, lane_change_ice, slalom_bank_ramp_dry)),
    ("other_vehicle", (suv_slow_j_turn_snow, suv_slalom_bank_high_mu,
                       suv_continuous_lane_changes_snow)),
    ("dry_track", (track_laps_dry, suv_track_laps_dry, race_laps_dry)),
):
    for _scenario in _scenarios:
        MANEUVERS[_scenario.__name__] = Maneuver(
            _scenario.__name__, _group, " ".join((_scenario.__doc__ or "").split()),
            (lambda f: lambda seed: simulate(f(seed)))(_scenario), _scenario(1).vehicle,
            TOML_ERRORS.get(_scenario.__name__, {}), _scenario,
        )

LAPPING = tuple(name for name, maneuver in MANEUVERS.items() if maneuver.group == "dry_track")
"""The lapping drives: the ones :func:`make_drive` makes for any duration."""
MINIMUM_DURATION = 1.0
"""Shortest lapping drive :func:`make_drive` makes [s] (100 rows)."""
MAXIMUM_DURATION = 3600.0
"""Longest lapping drive :func:`make_drive` makes [s] (an hour: 360,000 rows at 100 Hz)."""


def make_drive(name: str, seed: int = 1, duration: float | None = None) -> Drive:
    """The named maneuver's drive for a seed; a lapping drive (:data:`LAPPING`) lasts
    ``duration`` [s] when given (the same car, track and driver for longer: minutes of
    lapping, as a measured test drive has), instead of its own. Its true motion is the
    library drive's over their common time; its sensor noise is another draw (a drive's
    noise is drawn for its whole length)."""
    try:
        maneuver = MANEUVERS[name]
    except KeyError:
        raise KeyError(f"unknown maneuver {name!r}; expected one of: {', '.join(MANEUVERS)}") from None
    if duration is None:
        return maneuver.make(seed)
    check_duration(name, duration)
    assert maneuver.scenario is not None  # (every lapping drive has one)
    return simulate(replace(maneuver.scenario(seed), duration=duration))


def check_duration(name: str, duration: float) -> None:
    """Raise ValueError unless the maneuver ``name`` is a lapping drive (:data:`LAPPING`) and
    ``duration`` [s] a time from MINIMUM_DURATION to MAXIMUM_DURATION."""
    if name not in LAPPING:
        raise ValueError(f"maneuver {name!r} has an end of its own, it takes no duration; the "
                         f"lapping drives do: {', '.join(LAPPING)}")
    if isinstance(duration, bool) or not MINIMUM_DURATION <= duration <= MAXIMUM_DURATION:
        raise ValueError(f"duration {duration!r}: expected a time from {MINIMUM_DURATION:g} to "
                         f"{MAXIMUM_DURATION:g} s")  # (a NaN fails it too)


def vehicle_config_for(name: str) -> VehicleConfig:
    """The vehicle TOML an engineer would write for the maneuver's car (default tuning),
    with the maneuver's ``toml_errors`` in it."""
    maneuver = MANEUVERS[name]
    vehicle = maneuver.vehicle.nominal_bicycle()
    vehicle = replace(vehicle, **{key: getattr(vehicle, key) * factor
                                  for key, factor in maneuver.toml_errors.items()})
    return VehicleConfig(vehicle, name=name)
