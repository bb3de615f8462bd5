"""Samples in, estimates out: the protocol every estimator follows.

SI units and ISO 8855 axes (x forward, y left, z up; yaw rate and steering
wheel angle positive to the left).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

from smo_can.estimation.compiled import mypyc_attr

_isfinite = math.isfinite  # one global load instead of two (the per-tick checks)


@mypyc_attr(serializable=True)
@dataclass(slots=True)
class SensorSample:
    """One set of ESC sensor values as seen by the estimator at a tick."""

    steering_wheel_angle: float
    """Steering wheel angle [rad], positive to the left."""
    yaw_rate: float
    """Measured yaw rate [rad/s], positive to the left."""
    lateral_acceleration: float
    """Measured lateral acceleration (specific force) [m/s^2], positive to the left."""
    longitudinal_acceleration: float
    """Measured longitudinal acceleration [m/s^2], positive forward."""
    vehicle_speed: float
    """Vehicle speed over ground [m/s], negative when reversing."""

    def towards(self, other: SensorSample, weight: float) -> SensorSample:
        """The sample ``weight`` (0..1) of the way from this one to ``other`` (linear)."""
        return SensorSample(
            self.steering_wheel_angle + weight * (other.steering_wheel_angle - self.steering_wheel_angle),
            self.yaw_rate + weight * (other.yaw_rate - self.yaw_rate),
            self.lateral_acceleration + weight * (other.lateral_acceleration - self.lateral_acceleration),
            self.longitudinal_acceleration
            + weight * (other.longitudinal_acceleration - self.longitudinal_acceleration),
            self.vehicle_speed + weight * (other.vehicle_speed - self.vehicle_speed),
        )

    def is_finite(self) -> bool:
        """True when every value is a finite number."""
        # A NaN or an infinity anywhere makes the sum non-finite; only a finite sum that
        # overflowed needs the values one by one (one call instead of five: the hot path).
        if _isfinite(self.steering_wheel_angle + self.yaw_rate + self.lateral_acceleration
                     + self.longitudinal_acceleration + self.vehicle_speed):
            return True
        return (
            _isfinite(self.steering_wheel_angle)
            and _isfinite(self.yaw_rate)
            and _isfinite(self.lateral_acceleration)
            and _isfinite(self.longitudinal_acceleration)
            and _isfinite(self.vehicle_speed)
        )


class Estimate(NamedTuple):
    """What an estimator reports after one step (immutable: a named tuple, built in a
    fraction of a frozen dataclass's time on the per-tick path; ``_replace`` copies it)."""

    lateral_velocity: float
    """Lateral velocity at the CG [m/s]."""
    yaw_rate: float
    """Estimated yaw rate [rad/s]."""
    body_slip_angle: float
    """Body side slip angle beta = atan2(v, u) [rad]."""
    rear_slip_angle: float
    """Rear-axle side slip angle atan2(v - b r, u) [rad]."""
    front_slip_angle: float
    """Front tire slip angle delta - atan2(v + a r, u) [rad] (positive gives a left force)."""
    front_cornering_stiffness: float
    """Front axle cornering stiffness in use [N/rad]."""
    rear_cornering_stiffness: float
    """Rear axle cornering stiffness in use [N/rad]."""
    virtual_lateral_velocity: float
    """Virtual measurement v_hat + z [m/s] (equals lateral_velocity where not defined)."""
    lateral_acceleration_bias: float
    """Removed lateral acceleration bias (bank plus sensor offset) [m/s^2]."""
    bank_angle: float
    """Bank angle equivalent to the bias [rad], positive when the left side is higher."""
    valid: bool
    """False below the operating speed, on non-finite input, or before the first step."""
    rear_slip_angle_bound: float = math.nan
    """Half-width [rad] of the band around rear_slip_angle that holds the true value 95% of
    the time (calibrated on the simulator's drives); NaN from an estimator that has none."""
    body_slip_angle_bound: float = math.nan
    """Half-width [rad] of the 95% band around body_slip_angle; NaN when not computed."""
    road_friction: float = math.nan
    """Peak tire-road friction coefficient [-], given only while it is identifiable (an axle
    near saturation); NaN otherwise."""
    friction_utilization: float = math.nan
    """Share [-] of the available friction the car uses now (the more used axle's force
    against its friction capacity); NaN from an estimator that has no friction model."""


class Estimator(Protocol):
    """A lateral velocity estimator: call :meth:`step` once per tick."""

    name: str

    def step(self, sample: SensorSample, dt: float) -> Estimate:
        """Advance by ``dt`` seconds with ``sample`` and return the new estimate."""
        ...

    def reset(self) -> None:
        """Return to the initial state (straight driving, nominal stiffness)."""
        ...
