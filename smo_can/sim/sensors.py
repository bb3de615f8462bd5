"""ESC sensor models: noise, offsets, quantization, message rates and jitter."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SensorParameters:
    """How the ESC sensor cluster sees the true motion (SI units)."""

    steering_resolution: float = math.radians(0.1)
    """Steering wheel angle quantization [rad]."""
    yaw_rate_noise: float = math.radians(0.2)
    """Yaw rate white noise RMS [rad/s]."""
    yaw_rate_offset: float = math.radians(0.15)
    """Yaw rate constant offset [rad/s]."""
    lateral_acceleration_noise: float = 0.15
    """Lateral acceleration white noise RMS [m/s^2]."""
    lateral_acceleration_offset: float = 0.08
    """Lateral acceleration constant offset [m/s^2]."""
    longitudinal_acceleration_noise: float = 0.15
    """Longitudinal acceleration white noise RMS [m/s^2]."""
    longitudinal_acceleration_offset: float = -0.05
    """Longitudinal acceleration constant offset [m/s^2]."""
    speed_noise: float = 0.03
    """Vehicle speed white noise RMS [m/s]."""
    steering_period: float = 0.01
    """Steering angle message period [s]."""
    inertial_period: float = 0.01
    """Yaw rate / acceleration message period [s]."""
    speed_period: float = 0.02
    """Wheel speed message period [s]."""
    timestamp_jitter: float = 0.0005
    """Uniform +- jitter of each row's timestamp [s]."""
