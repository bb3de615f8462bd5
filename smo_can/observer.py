"""Tseng's adaptive sliding-mode lateral velocity observer.

State x = [v, r] (lateral velocity [m/s], yaw rate [rad/s]); unknown
parameters theta = [c_f, c_r] (axle cornering stiffness [N/rad]). With the
linear-tire bicycle model x_dot = W(x, delta, u) theta + [-u r, 0]:

- observer (eq. 1): x_hat_dot = W(x_hat) theta_hat + [-u r_hat, 0] + L (r_m - r_hat),
  L = [-u, l2] (stable for every stiffness and speed, see
  :func:`smo_can.bicycle.observer_state_step`);
- virtual measurement (eqs. 3-4): z_dot = -lambda z + (v_dot_m - v_hat_dot),
  v_dot_m = a_y - u r_m - bias_hat, z(0) = 0; x_tilde' = [z, r_m - r_hat];
- adaptation (Sec. 3.3): theta_hat_dot = Gamma^-1 W^T P sign(x_tilde'),
  projected onto the stiffness box.

Normalization (so one tuning serves any vehicle): Gamma^-1 = gamma diag(c_f0^2, c_r0^2),
P = diag(1/g, w_r I / (m l g)) where c_f0, c_r0 are the nominal stiffnesses,
l the wheelbase, w_r the ``yaw_rate_weight`` and gamma the ``adaptation_rate``
[1/s]. Then a nominal axle force of 0.1 g moves its stiffness by 0.1 gamma of
nominal per second.
"""

from __future__ import annotations

from smo_can.bicycle import observer_state_step
from smo_can.estimate import SensorSample
from smo_can.estimator_base import EstimatorBase
from smo_can.vehicle import GRAVITY, VehicleConfig


def _switch(error: float, boundary: float) -> float:
    """sign(error), or the boundary-layer sat(error / boundary) when boundary > 0."""
    if boundary > 0.0:
        ratio = error / boundary
        return 1.0 if ratio > 1.0 else -1.0 if ratio < -1.0 else ratio
    return 1.0 if error > 0.0 else -1.0 if error < 0.0 else 0.0


class SlidingModeObserver(EstimatorBase):
    """Adaptive sliding-mode observer of lateral velocity and cornering stiffness."""

    name = "smo"

    def __init__(self, config: VehicleConfig) -> None:
        vehicle = config.vehicle
        tuning = config.observer
        bounds = config.stiffness_bounds
        front = vehicle.front_cornering_stiffness
        rear = vehicle.rear_cornering_stiffness
        self._front_min = bounds.min_fraction * front
        self._front_max = bounds.max_fraction * front
        self._rear_min = bounds.min_fraction * rear
        self._rear_max = bounds.max_fraction * rear
        # Gamma^-1 W^T P, with the slip angle factored out of W (see module docstring).
        p_lateral = 1.0 / GRAVITY
        p_yaw = tuning.yaw_rate_weight * vehicle.yaw_inertia / (
            vehicle.mass * vehicle.wheelbase * GRAVITY
        )
        rate = tuning.adaptation_rate
        self._gain_front_lateral = rate * front * front * p_lateral / vehicle.mass
        self._gain_front_yaw = rate * front * front * p_yaw * vehicle.cg_to_front_axle / (
            vehicle.yaw_inertia
        )
        self._gain_rear_lateral = rate * rear * rear * p_lateral / vehicle.mass
        self._gain_rear_yaw = -rate * rear * rear * p_yaw * vehicle.cg_to_rear_axle / (
            vehicle.yaw_inertia
        )
        self._yaw_rate_gain = tuning.yaw_rate_gain
        self._bank_share = tuning.bias_in_model
        self._slip_dead_zone = tuning.adaptation_slip_dead_zone
        self._bandwidth = tuning.virtual_measurement_bandwidth
        self._boundary_lateral = tuning.boundary_layer
        # The yaw-rate boundary layer matches the lateral one through the wheelbase.
        self._boundary_yaw = tuning.boundary_layer / vehicle.wheelbase
        self.virtual_error = 0.0
        """Virtual measurement error z = v' - v_hat [m/s]."""
        super().__init__(config)

    def _reset_state(self) -> None:
        self.virtual_error = 0.0

    def _enter_operating_range(self, sample: SensorSample) -> None:
        self.virtual_error = 0.0  # z(0) = 0 on every (re)entry
        self.yaw_rate = sample.yaw_rate

    def _advance(
        self, sample: SensorSample, road_wheel_angle: float, bias: float, dt: float
    ) -> None:
        vehicle = self.vehicle
        speed = sample.vehicle_speed
        measured_yaw_rate = sample.yaw_rate
        v = self.lateral_velocity
        cf = self.front_cornering_stiffness
        cr = self.rear_cornering_stiffness
        v_new, r_new = observer_state_step(
            vehicle, v, self.yaw_rate, cf, cr, road_wheel_angle, speed,
            measured_yaw_rate, self._yaw_rate_gain, dt, self._bank_share * bias,
        )
        # Virtual measurement: z_dot = -lambda z + (v_dot_m - v_hat_dot), backward Euler.
        measured_derivative = sample.lateral_acceleration - speed * measured_yaw_rate - bias
        z = (self.virtual_error + dt * measured_derivative - (v_new - v)) / (
            1.0 + dt * self._bandwidth
        )
        # Adaptation: theta_dot = Gamma^-1 W(x_hat)^T P sign(x_tilde'), then projection.
        inv_speed = 1.0 / speed
        front_slip = road_wheel_angle - (v_new + vehicle.cg_to_front_axle * r_new) * inv_speed
        rear_slip = (vehicle.cg_to_rear_axle * r_new - v_new) * inv_speed
        # Small slip angles carry little information against sensor and bias errors:
        # a smooth dead zone scales the adaptation by min(1, |alpha| / alpha_0).
        dead_zone = self._slip_dead_zone
        if dead_zone > 0.0:
            front_slip *= min(1.0, abs(front_slip) / dead_zone)
            rear_slip *= min(1.0, abs(rear_slip) / dead_zone)
        s_lateral = _switch(z, self._boundary_lateral)
        s_yaw = _switch(measured_yaw_rate - r_new, self._boundary_yaw)
        cf += dt * front_slip * (self._gain_front_lateral * s_lateral + self._gain_front_yaw * s_yaw)
        cr += dt * rear_slip * (self._gain_rear_lateral * s_lateral + self._gain_rear_yaw * s_yaw)
        lo, hi = self._front_min, self._front_max
        self.front_cornering_stiffness = lo if cf < lo else hi if cf > hi else cf
        lo, hi = self._rear_min, self._rear_max
        self.rear_cornering_stiffness = lo if cr < lo else hi if cr > hi else cr
        self.lateral_velocity = v_new
        self.yaw_rate = r_new
        self.virtual_error = z
        self.virtual_lateral_velocity = v_new + z
