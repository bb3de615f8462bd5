"""Simulated drivers: steering and pedal commands from the true state."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from smo_can.estimation.vehicle import GRAVITY
from smo_can.sim.track import Track
from smo_can.sim.vehicle_model import SimVehicleParameters, VehicleState

Profile = Callable[[float], float]


@dataclass(slots=True)
class Command:
    """Driver output: steering wheel angle [rad], drive and brake force [N] (both >= 0)."""

    steering_wheel_angle: float = 0.0
    drive_force: float = 0.0
    brake_force: float = 0.0


class Driver:
    """Base driver: a PI speed controller; subclasses add steering."""

    def __init__(
        self,
        vehicle: SimVehicleParameters,
        target_speed: Profile,
        *,
        brake_deceleration: Profile | None = None,
        max_drive_acceleration: float = 3.0,
        speed_gain: float = 1.5,
    ) -> None:
        self.vehicle = vehicle
        self.target_speed = target_speed
        self.brake_deceleration = brake_deceleration
        self.max_drive_acceleration = max_drive_acceleration
        self.speed_gain = speed_gain
        self._integral = 0.0

    def pedals(self, t: float, s: VehicleState, dt: float) -> tuple[float, float]:
        """(drive force, brake force) [N]."""
        p = self.vehicle
        if self.brake_deceleration is not None:
            decel = self.brake_deceleration(t)
            if decel > 0.0:
                self._integral = 0.0
                return 0.0, p.mass * decel
        error = self.target_speed(t) - s.u
        self._integral = max(-2.0, min(2.0, self._integral + 0.3 * error * dt))
        acceleration = self.speed_gain * error + self._integral
        resistance = p.drag_coefficient * s.u * abs(s.u) + p.rolling_resistance * p.mass * GRAVITY
        force = p.mass * acceleration + (resistance if s.u > 0.1 else 0.0)
        if force >= 0.0:
            return min(force, p.mass * self.max_drive_acceleration), 0.0
        return 0.0, -force

    def steering(self, t: float, s: VehicleState) -> float:
        """Steering wheel angle [rad]."""
        return 0.0

    def command(self, t: float, s: VehicleState, dt: float) -> Command:
        """Everything the driver does at time t [s] (called every dt [s])."""
        drive, brake = self.pedals(t, s, dt)
        return Command(self.steering(t, s), drive, brake)


class OpenLoopDriver(Driver):
    """Steering wheel angle as a function of time."""

    def __init__(
        self, vehicle: SimVehicleParameters, target_speed: Profile, steering: Profile, **kw: object
    ) -> None:
        super().__init__(vehicle, target_speed, **kw)  # type: ignore[arg-type]
        self._steering = steering

    def steering(self, t: float, s: VehicleState) -> float:
        return self._steering(t)


class PathDriver(Driver):
    """Pure-pursuit path follower; the path is a signed lateral error function.

    ``lateral_error(x, y)`` returns how far [m] the point (x, y) lies to the
    right of the path (positive: steer left); ``curvature(x, y)`` the path's
    curvature [1/m] as feed-forward.
    """

    def __init__(
        self,
        vehicle: SimVehicleParameters,
        target_speed: Profile,
        lateral_error: Callable[[float, float], float],
        curvature: Callable[[float, float], float] | None = None,
        *,
        preview_time: float = 0.9,
        yaw_rate_feedback: float = 0.15,
        **kw: object,
    ) -> None:
        super().__init__(vehicle, target_speed, **kw)  # type: ignore[arg-type]
        self.lateral_error = lateral_error
        self.curvature = curvature
        self.preview_time = preview_time
        self.yaw_rate_feedback = yaw_rate_feedback
        """Counter-steer on yaw rate error [rad road wheel per rad/s]: a skilled driver."""

    def steering(self, t: float, s: VehicleState) -> float:
        p = self.vehicle
        lookahead = max(4.0, self.preview_time * s.u)
        course = s.heading + math.atan2(s.v, max(s.u, 1.0))
        xa = s.x + lookahead * math.cos(course)
        ya = s.y + lookahead * math.sin(course)
        error = self.lateral_error(xa, ya)
        kappa = self.curvature(s.x, s.y) if self.curvature is not None else 0.0
        kappa_command = kappa + 2.0 * error / (lookahead * lookahead)
        delta = p.wheelbase * kappa_command + self.yaw_rate_feedback * (
            s.u * kappa_command - s.r
        )
        limit = math.radians(600.0) / p.steering_ratio
        delta = max(-limit, min(limit, delta))
        return delta * p.steering_ratio


class DriftDriver(Driver):
    """Holds a yaw rate with the steering and meters rear-axle slip with rear drive force.

    For the slow J-turn / side drift: the driver keeps turning at
    ``target_yaw_rate(t)`` and lets the rear step out at the pace of
    ``target_rear_slip(t)`` by throttle, cutting back the steering as it goes.
    """

    def __init__(
        self,
        vehicle: SimVehicleParameters,
        target_speed: Profile,
        target_yaw_rate: Profile,
        target_rear_slip: Profile,
        drift_start: float,
        **kw: object,
    ) -> None:
        super().__init__(vehicle, target_speed, **kw)  # type: ignore[arg-type]
        self.target_yaw_rate = target_yaw_rate
        self.target_rear_slip = target_rear_slip
        self.drift_start = drift_start
        self._steer = 0.0
        self._throttle = 0.0
        self.throttle_gain = 60000.0
        """Rear drive force per rad of rear slip shortfall [N/rad]."""
        self.throttle_integral_gain = 10000.0
        """[N/(rad s)]"""
        self.throttle_damping = 40000.0
        """Rear drive force per rad/s of rear slip growth [N s/rad]."""
        self.steering_gain = 1.0
        """Proportional steering on yaw rate error [rad per rad/s]."""
        self._last_slip: float | None = None
        self.powertrain_lag = 0.1
        """Lag of the drive force behind the pedal demand [s]."""
        self._drive = 0.0

    def command(self, t: float, s: VehicleState, dt: float) -> Command:
        p = self.vehicle
        r_target = self.target_yaw_rate(t)
        # steering: feed-forward plus integral action on yaw rate
        feedforward = p.wheelbase * r_target / max(s.u, 1.0)
        self._steer += dt * 1.2 * (r_target - s.r)
        limit = math.radians(600.0) / p.steering_ratio
        self._steer = max(-limit, min(limit, self._steer))
        delta = feedforward + self._steer + self.steering_gain * (r_target - s.r)
        delta = max(-limit, min(limit, delta))
        swa = delta * p.steering_ratio
        if t < self.drift_start or (
            self.brake_deceleration is not None and self.brake_deceleration(t) > 0
        ):
            drive, brake = self.pedals(t, s, dt)
            return Command(swa, drive, brake)
        rear_slip = math.atan2(s.v - p.cg_to_rear_axle * s.r, max(s.u, 1.0))
        slip_error = abs(self.target_rear_slip(t)) - abs(rear_slip)
        slip_rate = (abs(rear_slip) - self._last_slip) / dt if self._last_slip is not None else 0.0
        self._last_slip = abs(rear_slip)
        self._throttle = max(0.0, self._throttle + dt * self.throttle_integral_gain * slip_error)
        demand = min(
            self._throttle + self.throttle_gain * slip_error - self.throttle_damping * slip_rate,
            p.mass * 4.0,
        )
        # The powertrain follows the pedal with a lag (no chatter at the command rate).
        self._drive += dt / (self.powertrain_lag + dt) * (max(0.0, demand) - self._drive)
        return Command(swa, self._drive, 0.0)


class TrackDriver(Driver):
    """Laps a closed :class:`~smo_can.sim.track.Track` at its speed profile.

    Steering: the track's curvature ``curvature_preview`` [s] ahead as feed-forward,
    plus a correction that brings the car's lateral and course errors to the centre
    line as a damped second-order system (``path_frequency`` [rad/s], ``path_damping``),
    turned into a yaw rate target held by PI action on the steering: so that the car
    holds the line near the friction limit, where a kinematic feed-forward understeers.
    Pedals: PI on the speed profile ``speed_preview`` [s] ahead with its acceleration
    as feed-forward (brakes before corners, accelerates out of them).
    """

    def __init__(
        self,
        vehicle: SimVehicleParameters,
        track: Track,
        *,
        curvature_preview: float = 0.2,
        path_frequency: float = 1.0,
        path_damping: float = 0.9,
        speed_preview: float = 0.3,
        yaw_rate_gain: float = 0.4,
        yaw_rate_integral_gain: float = 1.0,
        max_drive_acceleration: float = 4.5,
    ) -> None:
        super().__init__(vehicle, lambda t: 0.0, max_drive_acceleration=max_drive_acceleration)
        self.track = track
        self.curvature_preview = curvature_preview
        self.path_frequency = path_frequency
        self.path_damping = path_damping
        self.speed_preview = speed_preview
        self.yaw_rate_gain = yaw_rate_gain
        """[rad road wheel per rad/s]"""
        self.yaw_rate_integral_gain = yaw_rate_integral_gain
        """[rad road wheel per rad]"""
        self.station = 0.0
        """Where the car is along the track [m, counting on over laps]."""
        self._steer = 0.0

    def command(self, t: float, s: VehicleState, dt: float) -> Command:
        p = self.vehicle
        track = self.track
        self.station = track.locate(s.x, s.y, self.station)
        u = max(s.u, 1.0)
        error = track.lateral_error(s.x, s.y, self.station)
        course_error = track.heading_at(self.station) - (s.heading + math.atan2(s.v, u))
        course_error = math.remainder(course_error, 2.0 * math.pi)
        w, z = self.path_frequency, self.path_damping
        correction = w * w * error + 2.0 * z * w * u * course_error  # [m/s^2] toward the line
        kappa = track.curvature_at(self.station + self.curvature_preview * u)
        kappa_command = kappa + correction / (u * u)
        yaw_error = u * kappa_command - s.r
        limit = math.radians(600.0) / p.steering_ratio
        self._steer = max(-0.5 * limit, min(
            0.5 * limit, self._steer + dt * self.yaw_rate_integral_gain * yaw_error))
        delta = p.wheelbase * kappa_command + self._steer + self.yaw_rate_gain * yaw_error
        delta = max(-limit, min(limit, delta))
        # pedals: the speed profile a little ahead, its acceleration as feed-forward
        target, feedforward = track.speed_at(self.station + self.speed_preview * u)
        speed_error = target - s.u
        self._integral = max(-2.0, min(2.0, self._integral + 0.3 * speed_error * dt))
        acceleration = feedforward + self.speed_gain * speed_error + self._integral
        resistance = p.drag_coefficient * s.u * abs(s.u) + p.rolling_resistance * p.mass * GRAVITY
        force = p.mass * acceleration + resistance
        swa = delta * p.steering_ratio
        if force >= 0.0:
            return Command(swa, min(force, p.mass * self.max_drive_acceleration), 0.0)
        return Command(swa, 0.0, -force)
