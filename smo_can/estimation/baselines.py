"""Baseline estimators for comparison, behind the same protocol as the SMO.

- :class:`LinearObserver`: the bicycle-model observer with fixed nominal stiffness.
- :class:`KinematicObserver`: Farrelly & Wellstead's kinematic observer as the
  paper used it (gain scheduled on |r|, blended with a model-based observer
  near zero yaw rate, same bias compensation).
- :class:`IntegrationEstimator`: leaky integration of v_dot_m.
"""

from __future__ import annotations

import math

from smo_can.estimation.base import EstimatorBase
from smo_can.estimation.bicycle import observer_state_step
from smo_can.estimation.records import SensorSample
from smo_can.estimation.state import KinematicState, SlidingModeState, StateRejected
from smo_can.estimation.vehicle import VehicleConfig


class LinearObserver(EstimatorBase):
    """Fixed-stiffness Luenberger observer on the bicycle model, L = [-u, l2]."""

    name = "linear"
    __slots__ = ()

    def _enter_operating_range(self, sample: SensorSample) -> None:
        self.yaw_rate = sample.yaw_rate

    def _advance(
        self, sample: SensorSample, road_wheel_angle: float, bias: float, dt: float
    ) -> None:
        v, r = observer_state_step(
            self.vehicle, lateral_velocity=self.lateral_velocity, yaw_rate=self.yaw_rate,
            front_cornering_stiffness=self.front_cornering_stiffness,
            rear_cornering_stiffness=self.rear_cornering_stiffness,
            road_wheel_angle=road_wheel_angle, speed=sample.vehicle_speed,
            measured_yaw_rate=sample.yaw_rate, yaw_rate_gain=self.config.observer.yaw_rate_gain,
            dt=dt)
        self.lateral_velocity = v
        self.yaw_rate = r
        self.virtual_lateral_velocity = v


class KinematicObserver(EstimatorBase):
    """Farrelly & Wellstead kinematic observer, as adapted in the paper.

    u_dot = a_x + r v, v_dot = a_y - bias - r u, speed measured. Gains
    k1 = 2 alpha |r|, k2 = (alpha^2 - 1) r place both error poles at
    -alpha |r|; near zero yaw rate (unobservable) the estimate is pulled
    toward a fixed-stiffness model-based observer. Like the paper, a_x is by
    default emulated by the derivative of the measured speed (the ESC sensor
    set); ``use_accelerometer=True`` takes the longitudinal accelerometer.
    """

    name = "fw"

    __slots__ = (
        "_filtered_speed", "_model", "_speed_derivative", "longitudinal_velocity",
        "use_accelerometer"
    )

    POLE_FACTOR = 2.0
    """alpha: error poles at -alpha |r| [-]."""
    BLEND_YAW_RATE = 0.05
    """Yaw rate [rad/s] below which the model-based observer dominates."""
    BLEND_GAIN = 2.0
    """Pull toward the model-based estimate at zero yaw rate [1/s]."""
    SPEED_DERIVATIVE_TIME = 0.05
    """Filter time constant of the emulated a_x = d(speed)/dt [s]."""

    def __init__(self, config: VehicleConfig, *, use_accelerometer: bool = False) -> None:
        self.use_accelerometer = use_accelerometer
        self._model = LinearObserver(config)
        self.longitudinal_velocity = 0.0
        """Estimated longitudinal velocity [m/s]."""
        self._filtered_speed = 0.0
        self._speed_derivative = 0.0
        super().__init__(config)

    def _reset_state(self) -> None:
        self._model.reset()
        self.longitudinal_velocity = 0.0
        self._filtered_speed = 0.0
        self._speed_derivative = 0.0

    def _own_state(self) -> KinematicState:
        return KinematicState(longitudinal_velocity=self.longitudinal_velocity,
                              filtered_speed=self._filtered_speed,
                              speed_derivative=self._speed_derivative,
                              model=self._model.snapshot())

    def _restore_own(self, own: SlidingModeState | KinematicState | None) -> None:
        if not isinstance(own, KinematicState):
            raise StateRejected(f"the fw estimator's state, got {type(own).__name__}")
        self.longitudinal_velocity = own.longitudinal_velocity
        self._filtered_speed = own.filtered_speed
        self._speed_derivative = own.speed_derivative
        self._model.restore(own.model)

    def _enter_operating_range(self, sample: SensorSample) -> None:
        self.longitudinal_velocity = sample.vehicle_speed
        self._filtered_speed = sample.vehicle_speed
        self._speed_derivative = 0.0
        self.yaw_rate = sample.yaw_rate

    def _advance(
        self, sample: SensorSample, road_wheel_angle: float, bias: float, dt: float
    ) -> None:
        model = self._model.step(sample, dt)
        speed = sample.vehicle_speed
        r = sample.yaw_rate
        if self.use_accelerometer:
            longitudinal_acceleration = sample.longitudinal_acceleration
        else:
            k = dt / (self.SPEED_DERIVATIVE_TIME + dt)
            filtered = self._filtered_speed + k * (speed - self._filtered_speed)
            self._speed_derivative = (filtered - self._filtered_speed) / dt
            self._filtered_speed = filtered
            longitudinal_acceleration = self._speed_derivative
        alpha = self.POLE_FACTOR
        k1 = 2.0 * alpha * abs(r)
        k2 = (alpha * alpha - 1.0) * r
        u_hat = self.longitudinal_velocity
        v_hat = self.lateral_velocity
        speed_error = speed - u_hat
        blend = self.BLEND_GAIN * math.exp(-((r / self.BLEND_YAW_RATE) ** 2))
        u_dot = longitudinal_acceleration + r * v_hat + k1 * speed_error
        v_dot = (
            sample.lateral_acceleration - bias - r * u_hat + k2 * speed_error
            + blend * (model.lateral_velocity - v_hat)
        )
        # Semi-implicit Euler: the skew-symmetric r coupling stays bounded.
        self.longitudinal_velocity = u_hat + dt * u_dot
        self.lateral_velocity = (v_hat + dt * (v_dot + blend * v_hat)) / (1.0 + dt * blend)
        self.yaw_rate = r
        self.virtual_lateral_velocity = self.lateral_velocity


class IntegrationEstimator(EstimatorBase):
    """Leaky integration of the measured lateral velocity derivative a_y - u r_m - bias."""

    name = "integration"
    __slots__ = ()

    LEAK_TIME = 3.0
    """Time constant of the leak toward zero [s]."""

    def _advance(
        self, sample: SensorSample, road_wheel_angle: float, bias: float, dt: float
    ) -> None:
        derivative = sample.lateral_acceleration - sample.vehicle_speed * sample.yaw_rate - bias
        self.lateral_velocity = (self.lateral_velocity + dt * derivative) / (
            1.0 + dt / self.LEAK_TIME
        )
        self.yaw_rate = sample.yaw_rate
        self.virtual_lateral_velocity = self.lateral_velocity
