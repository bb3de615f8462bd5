"""Run a maneuver through the two-track model and sample ESC sensors into a drive."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from smo_can.estimation.vehicle import GRAVITY
from smo_can.io.drive_csv import Drive
from smo_can.sim.drivers import Driver
from smo_can.sim.sensors import SensorParameters, vibration
from smo_can.sim.vehicle_model import Outputs, SimVehicleParameters, VehicleModel, VehicleState

INTEGRATION_STEP = 0.001
"""RK4 step of the vehicle model [s]."""
ROW_PERIOD = 0.01
"""Period of the drive's rows and of the driver's commands [s] (each sensor is held at its
own message rate)."""


@dataclass
class Scenario:
    """Everything that makes one simulated drive."""

    name: str
    duration: float
    """[s]"""
    make_driver: Callable[[SimVehicleParameters], Driver]
    initial_speed: float
    """[m/s]"""
    mu: Callable[[float], float] = field(default=lambda t: 1.0)
    """Road friction coefficient over time [-]."""
    bank: Callable[[float], float] = field(default=lambda t: 0.0)
    """Road bank angle over time [rad], positive with the left side higher."""
    vehicle: SimVehicleParameters = field(default_factory=SimVehicleParameters)
    sensors: SensorParameters = field(default_factory=SensorParameters)
    seed: int = 1
    description: str = ""


def _hold(samples: np.ndarray, times: np.ndarray, period: float, phase: float) -> np.ndarray:
    """Sample-and-hold a row series at a slower message period [s]."""
    ticks = np.floor((times - phase) / period + 1e-9)
    held = np.empty_like(samples)
    last_tick = None
    value = samples[0]
    for i, tick in enumerate(ticks):
        if tick != last_tick:
            value = samples[i]
            last_tick = tick
        held[i] = value
    return held


def simulate(scenario: Scenario) -> Drive:
    """Integrate the scenario and return its drive with ground truth columns.

    Besides the references, ``extra`` holds the truth: among others ``true_road_friction``
    (scenario mu x the rear tire's grip [-], the peak friction at the tire's nominal load),
    ``true_friction_utilization`` (the larger over the axles of the tires' summed |force| in
    the road plane, lateral and longitudinal, over the sum of their friction limits at their
    loads [-]: the share of the friction circle in use) and
    ``true_lateral_friction_utilization`` (the same with the lateral force only [-])."""
    p = scenario.vehicle
    model = VehicleModel(p)
    driver = scenario.make_driver(p)
    rng = np.random.default_rng(scenario.seed)
    state = VehicleState(u=scenario.initial_speed).as_list()
    substeps = round(ROW_PERIOD / INTEGRATION_STEP)
    n = round(scenario.duration / ROW_PERIOD) + 1
    names = (
        "time", "swa", "r", "ay", "ax", "wheel_speed", "u", "v", "bank", "mu",
        "front_force", "rear_force", "front_slip", "rear_slip", "x", "y", "front_peak",
        "rear_peak", "front_total", "rear_total",
    )
    rec = {name: np.zeros(n) for name in names}
    out = Outputs()
    for i in range(n):
        t = i * ROW_PERIOD
        s = VehicleState.from_list(state)
        command = driver.command(t, s, ROW_PERIOD)
        mu, bank = scenario.mu(t), scenario.bank(t)
        delta = command.steering_wheel_angle / p.steering_ratio
        model.derivative(state, delta, command.drive_force, command.brake_force, mu, bank, out)
        row = (
            t, command.steering_wheel_angle, s.r, out.specific_force_y, out.specific_force_x,
            out.wheel_speed_mean, s.u, s.v, bank, mu, out.front_axle_force, out.rear_axle_force,
            out.front_axle_slip, out.rear_axle_slip, s.x, s.y, out.front_axle_peak_force,
            out.rear_axle_peak_force, out.front_axle_total_force, out.rear_axle_total_force,
        )
        for name, value in zip(names, row, strict=True):
            rec[name][i] = value
        for _ in range(substeps):
            state = model.rk4_step(
                state, INTEGRATION_STEP, command.steering_wheel_angle / p.steering_ratio,
                command.drive_force, command.brake_force, mu, bank,
            )
        if not all(math.isfinite(x) for x in state):
            raise FloatingPointError(f"scenario {scenario.name}: simulation diverged at {t:.2f} s")
    return _sample_sensors(scenario, rec, rng)


def _lag(values: np.ndarray, time: np.ndarray, time_constant: float) -> np.ndarray:
    """First-order lag of a sampled signal (backward Euler), starting at its first value."""
    out = np.empty_like(values)
    out[0] = state = float(values[0])
    for i in range(1, len(values)):
        dt = float(time[i] - time[i - 1])
        state += dt / (time_constant + dt) * (float(values[i]) - state)
        out[i] = state
    return out


def _sample_sensors(
    scenario: Scenario, rec: dict[str, np.ndarray], rng: np.random.Generator
) -> Drive:
    sp = scenario.sensors
    p = scenario.vehicle
    time = rec["time"]
    n = len(time)
    swa = np.round(rec["swa"] / sp.steering_resolution) * sp.steering_resolution
    yaw = rec["r"] + sp.yaw_rate_offset + sp.yaw_rate_noise * rng.standard_normal(n)
    ay = rec["ay"] + sp.lateral_acceleration_offset + (
        sp.lateral_acceleration_noise * rng.standard_normal(n)
    )
    if p.accelerometer_x != 0.0:
        ay += p.accelerometer_x * np.gradient(rec["r"], time)
    if p.roll_gradient != 0.0:
        ay += GRAVITY * np.sin(p.roll_gradient * _lag(rec["ay"], time, p.load_transfer_time))
    ax = rec["ax"] + sp.longitudinal_acceleration_offset + (
        sp.longitudinal_acceleration_noise * rng.standard_normal(n)
    )
    speed = rec["wheel_speed"] + sp.speed_noise * rng.standard_normal(n)
    speed = np.where(np.abs(rec["wheel_speed"]) < 0.05, 0.0, speed)  # wheel sensors see nothing
    jitter = rng.uniform(-sp.timestamp_jitter, sp.timestamp_jitter, n)
    # drawn last and only when asked for: the quiet drives' noise stays what it was
    if sp.lateral_acceleration_vibration > 0.0:
        ay += vibration(rec["u"], ROW_PERIOD, sp.lateral_acceleration_vibration, rng)
    if sp.yaw_rate_vibration > 0.0:
        yaw += vibration(rec["u"], ROW_PERIOD, sp.yaw_rate_vibration, rng)
    swa = _hold(swa, time, sp.steering_period, 0.0)
    yaw = _hold(yaw, time, sp.inertial_period, 0.0)
    ay = _hold(ay, time, sp.inertial_period, 0.0)
    ax = _hold(ax, time, sp.inertial_period, 0.0)
    speed = _hold(speed, time, sp.speed_period, 0.0)
    stamped = time + jitter
    stamped[0] = 0.0
    u = rec["u"]
    v = rec["v"]
    r = rec["r"]
    safe_u = np.where(np.abs(u) < 0.1, 0.1, u)
    with np.errstate(divide="ignore", invalid="ignore"):
        front_secant = np.where(
            np.abs(rec["front_slip"]) > np.radians(0.3), rec["front_force"] / rec["front_slip"],
            np.nan,
        )
        rear_secant = np.where(
            np.abs(rec["rear_slip"]) > np.radians(0.3), rec["rear_force"] / rec["rear_slip"], np.nan
        )
    return Drive(
        time=stamped,
        steering_wheel_angle=swa,
        yaw_rate=yaw,
        lateral_acceleration=ay,
        longitudinal_acceleration=ax,
        vehicle_speed=speed,
        reference={
            "lateral_velocity": v,
            "body_slip_angle": np.arctan2(v, safe_u),
            "rear_slip_angle": np.arctan2(v - p.cg_to_rear_axle * r, safe_u),
            "bank_angle": rec["bank"],
        },
        extra={
            "true_longitudinal_velocity": u,
            "true_yaw_rate": r,
            "true_lateral_acceleration": rec["ay"],
            "mu": rec["mu"],
            "front_secant_cornering_stiffness": front_secant,
            "rear_secant_cornering_stiffness": rear_secant,
            "true_lateral_acceleration_bias": GRAVITY * np.sin(rec["bank"])
            + sp.lateral_acceleration_offset
            - rec["wheel_speed"] * sp.yaw_rate_offset,
            "position_x": rec["x"],
            "position_y": rec["y"],
            # the rear tire's grip: the library's cars have the same tire front and rear
            "true_road_friction": rec["mu"] * p.rear_tire.grip,
            "true_friction_utilization": np.maximum(
                rec["front_total"] / rec["front_peak"], rec["rear_total"] / rec["rear_peak"]
            ),
            "true_lateral_friction_utilization": np.maximum(
                np.abs(rec["front_force"]) / rec["front_peak"],
                np.abs(rec["rear_force"]) / rec["rear_peak"],
            ),
        },
        name=scenario.name,
    )
