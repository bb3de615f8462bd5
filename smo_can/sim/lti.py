"""Section 4 of the paper: an LTI bicycle model with ideal sensors.

The true stiffness differs from the observer's nominal guess; the steering
inputs are a step steer and a slalom followed by a steady turn (Fig. 4.1).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from smo_can.estimation.vehicle import VehicleParameters
from smo_can.io.drive_csv import Drive

TRUE_STIFFNESS_FACTORS = (0.7, 0.85)
"""True front and rear stiffness as fractions of the vehicle's nominal values."""

SECTION4_SPEED = 20.0
"""Constant speed of both Section 4 events [m/s]."""


def step_steer(t: float) -> float:
    """Steering wheel angle [rad]: 40 deg step (0.1 s ramp) at t = 1 s."""
    amplitude = math.radians(40.0)
    return amplitude * min(1.0, max(0.0, (t - 1.0) / 0.1))


def slalom_and_turn(t: float) -> float:
    """Steering wheel angle [rad]: 0.5 Hz slalom of 40 deg from 1 s to 7 s, then a 40 deg turn."""
    amplitude = math.radians(40.0)
    if t < 1.0:
        return 0.0
    if t < 7.0:
        return amplitude * math.sin(math.pi * (t - 1.0))
    return amplitude * min(1.0, (t - 7.0) / 0.5)


SECTION4_EVENTS: dict[str, tuple[Callable[[float], float], float]] = {
    "step_steer": (step_steer, 8.0),
    "slalom_and_turn": (slalom_and_turn, 12.0),
}
"""Event name -> (steering wheel angle profile, duration [s])."""


def simulate_lti(
    vehicle: VehicleParameters,
    steering: Callable[[float], float],
    duration: float,
    *,
    speed: float = SECTION4_SPEED,
    stiffness_factors: tuple[float, float] = TRUE_STIFFNESS_FACTORS,
    sample_period: float = 0.01,
    integration_step: float = 0.001,
    name: str = "lti",
) -> Drive:
    """Integrate the LTI bicycle model (RK4) and sample ideal sensors.

    Returns a drive with the reference columns and the true stiffness as
    extra columns ``true_front_cornering_stiffness``/``true_rear_cornering_stiffness``.
    """
    m, inertia = vehicle.mass, vehicle.yaw_inertia
    a, b = vehicle.cg_to_front_axle, vehicle.cg_to_rear_axle
    cf = stiffness_factors[0] * vehicle.front_cornering_stiffness
    cr = stiffness_factors[1] * vehicle.rear_cornering_stiffness
    u = speed
    ratio = vehicle.steering_ratio

    def derivative(v: float, r: float, swa: float) -> tuple[float, float]:
        delta = swa / ratio
        front = cf * (delta - (v + a * r) / u)
        rear = cr * (-(v - b * r) / u)
        return (front + rear) / m - u * r, (a * front - b * rear) / inertia

    substeps = round(sample_period / integration_step)
    h = sample_period / substeps
    n = round(duration / sample_period) + 1
    out = np.zeros((5, n))
    v = r = 0.0
    for i in range(n):
        t = i * sample_period
        swa = steering(t)
        dv, _ = derivative(v, r, swa)
        out[:, i] = (t, swa, r, dv + u * r, v)
        for k in range(substeps):
            tk = t + k * h
            s0, s1, s2 = steering(tk), steering(tk + 0.5 * h), steering(tk + h)
            k1 = derivative(v, r, s0)
            k2 = derivative(v + 0.5 * h * k1[0], r + 0.5 * h * k1[1], s1)
            k3 = derivative(v + 0.5 * h * k2[0], r + 0.5 * h * k2[1], s1)
            k4 = derivative(v + h * k3[0], r + h * k3[1], s2)
            v += h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            r += h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    time, swa_col, yaw, lat_acc, lat_vel = out
    return Drive(
        time=time,
        steering_wheel_angle=swa_col,
        yaw_rate=yaw,
        lateral_acceleration=lat_acc,
        longitudinal_acceleration=np.zeros(n),
        vehicle_speed=np.full(n, u),
        reference={
            "lateral_velocity": lat_vel,
            "body_slip_angle": np.arctan2(lat_vel, u),
            "rear_slip_angle": np.arctan2(lat_vel - b * yaw, u),
            "bank_angle": np.zeros(n),
        },
        extra={
            "true_front_cornering_stiffness": np.full(n, cf),
            "true_rear_cornering_stiffness": np.full(n, cr),
        },
        name=name,
    )


def section4_drive(vehicle: VehicleParameters, event: str) -> Drive:
    """The named Section 4 event ("step_steer" or "slalom_and_turn") as a drive."""
    steering, duration = SECTION4_EVENTS[event]
    return simulate_lti(vehicle, steering, duration, name=event)
