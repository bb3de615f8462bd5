"""The SMO's brush-axle step as it reads with its building blocks called, not inlined.

:class:`ReferenceObserver` is :class:`SlidingModeObserver` with ``_advance`` written with
``brush_secant``, ``brush_gradients``, ``observer_state_step``, ``_switch`` and
``steady_state_yaw_rate`` (the step before the hot path inlined them). The observer must match
it bit for bit (``tests/test_observer.py``): the inline copy cannot drift from the tested
building blocks unnoticed.
"""

from __future__ import annotations

from smo_can.estimation.bicycle import observer_state_step
from smo_can.estimation.observer import (
    DRY_ROAD_MEMORY,
    FAST_BIAS_FULL_USE,
    FAST_BIAS_NO_USE,
    REFERENCE_YAW_SHARE,
    REFERENCE_YAW_SPAN,
    REFERENCE_YAW_TIME,
    REFERENCE_YAW_TOLERANCE,
    SLIP_DEAD_ZONE_SATURATING,
    YAW_ACCELERATION_TIME,
    SlidingModeObserver,
    _switch,
    brush_gradients,
    brush_secant,
)
from smo_can.estimation.records import SensorSample
from smo_can.estimation.vehicle import steady_state_yaw_rate


class ReferenceObserver(SlidingModeObserver):
    """The SMO with its brush-axle step in the readable form (slow; for tests)."""

    __slots__ = ()

    def _advance(
        self, sample: SensorSample, road_wheel_angle: float, bias: float, dt: float
    ) -> None:
        """The brush-axle step with its building blocks called (the hot path inlines them)."""
        if not self._saturating:
            self._advance_free_secant(sample, road_wheel_angle, bias, dt)
            return
        vehicle = self.vehicle
        a = vehicle.cg_to_front_axle
        b = vehicle.cg_to_rear_axle
        speed = sample.vehicle_speed
        inv_speed = 1.0 / speed
        measured_yaw_rate = sample.yaw_rate
        measured_acceleration = sample.lateral_acceleration
        v = self.lateral_velocity
        r = self.yaw_rate
        front_load = self._front_load
        rear_load = self._rear_load
        front_linear = self.front_stiffness_factor * vehicle.front_cornering_stiffness
        rear_linear = self.rear_stiffness_factor * vehicle.rear_cornering_stiffness
        front_capacity = self.front_friction * front_load
        rear_capacity = self.rear_friction * rear_load
        # The model's stiffness over this step: the secant at the current slip angles.
        cf = brush_secant(front_linear, front_capacity, road_wheel_angle - (v + a * r) * inv_speed)
        cr = brush_secant(rear_linear, rear_capacity, (b * r - v) * inv_speed)
        v_new, r_new = observer_state_step(
            vehicle, v, r, cf, cr, road_wheel_angle, speed,
            measured_yaw_rate, self._yaw_rate_gain, dt, self._bank_share * bias,
        )
        lateral_acceleration = measured_acceleration * (1.0 - self.accelerometer_gain_error)
        # The virtual measurement error z after the step, backward Euler (as _virtual_error,
        # with the gain-corrected a_y; inline: the hot path).
        measured_derivative = lateral_acceleration - speed * measured_yaw_rate - bias
        z = (self.virtual_error + dt * measured_derivative - (v_new - v)) / (
            1.0 + dt * self._bandwidth)
        # Measured axle forces and excitation (low-passed).
        previous = self._last_measured_yaw_rate
        self._last_measured_yaw_rate = measured_yaw_rate
        if previous is not None:
            k = dt / (YAW_ACCELERATION_TIME + dt)
            self._measured_yaw_acceleration += k * (
                (measured_yaw_rate - previous) / dt - self._measured_yaw_acceleration)
        yaw_acceleration = self._measured_yaw_acceleration
        k = dt / (self._force_time + dt)
        mass_ay = vehicle.mass * measured_acceleration
        yaw_moment = vehicle.yaw_inertia * yaw_acceleration
        wheelbase = a + b
        front_force = self._front_force
        front_force += k * ((mass_ay * b + yaw_moment) / wheelbase - front_force)
        self._front_force = front_force
        rear_force = self._rear_force
        rear_force += k * ((mass_ay * a - yaw_moment) / wheelbase - rear_force)
        self._rear_force = rear_force
        k = dt / (self._excitation_time + dt)
        excitation_derivative = self._excitation_derivative
        excitation_derivative += k * (measured_derivative - excitation_derivative)
        self._excitation_derivative = excitation_derivative
        self._excitation_yaw_acceleration += k * (
            yaw_acceleration - self._excitation_yaw_acceleration)
        # Conditionals in place of min() and max() here and below: the same results, NaN
        # included, at a tenth of the builtins' cost (the hot path).
        excitation = 1.0
        yaw_excitation = 1.0
        if self._excitation_acceleration > 0.0:
            excitation = abs(excitation_derivative) / self._excitation_acceleration
            if self._excitation_yaw > 0.0:
                yaw_excitation = abs(self._excitation_yaw_acceleration) / self._excitation_yaw
                if yaw_excitation > excitation:
                    excitation = yaw_excitation
            if not excitation < 1.0:
                excitation = 1.0
        # Evidence of saturation: the yaw rate leaves the linear steady state (lagged like
        # the car's yaw response). Without it the car handles linearly and the parameters
        # adapt at a share of the rate (a bank or an offset cannot walk them).
        steady = steady_state_yaw_rate(self._wheelbase, self._understeer_gradient,
                                       road_wheel_angle, speed)
        reference = self._reference_yaw_rate
        reference += dt / (REFERENCE_YAW_TIME + dt) * (steady - reference)
        self._reference_yaw_rate = reference
        tolerance = REFERENCE_YAW_TOLERANCE + REFERENCE_YAW_SHARE * abs(reference)
        evidence = (abs(measured_yaw_rate - reference) - tolerance) / (
            REFERENCE_YAW_SPAN * tolerance)
        evidence = 0.0 if evidence < 0.0 else 1.0 if evidence > 1.0 else evidence
        self.saturation_evidence = evidence
        full_excitation = excitation
        excitation *= self._quiet_share + self._saturated_share * evidence
        front_coefficient = abs(front_force) / front_load
        rear_coefficient = abs(rear_force) / rear_load
        onset = self._margin_onset  # the margin's method only where it applies (hot path)
        # Residual bias: while the car handles linearly the model is trusted, so what the
        # virtual measurement keeps integrating (z settles at bias error / lambda) is a bias
        # the bank estimator missed (a bank met in a maneuver, vibration-noisy learning).
        # Faster on a road that has shown a dry road's force while both axles use little of
        # their friction: there the tire model is surest (on a low-mu road the first
        # saturation's transient would be learned as a bias).
        residual_step = dt * (1.0 - evidence) * self._bandwidth * z  # both learners' [m/s]
        coefficient = front_coefficient if front_coefficient > rear_coefficient else (
            rear_coefficient)  # the more loaded axle's
        # how far it is into a dry road's range: the dry road's memory and the stiffness
        # dead zone (the method only above the onset: the hot path)
        dry_share = 0.0 if coefficient <= onset else self._dry_share(coefficient)
        if self._bias_learning_time > 0.0:
            correction = self.bias_correction
            rate = 0.0  # 1 / the time constant [1/s], where the dry road's applies
            if self._fast_bias:
                dry_road = self._dry_road
                if dry_road > 0.0:  # 3 s time constant (DRY_ROAD_MEMORY), 0 below 0.001
                    dry_road -= dt / (DRY_ROAD_MEMORY + dt) * dry_road
                    if dry_road < 1e-3:
                        dry_road = 0.0
                if dry_share > dry_road:
                    dry_road = dry_share
                self._dry_road = dry_road
                if dry_road > 0.0:
                    front_use = front_coefficient / self.front_friction
                    rear_use = rear_coefficient / self.rear_friction
                    use = front_use if front_use > rear_use else rear_use
                    if use < FAST_BIAS_NO_USE:  # 1 / time blended, by the memory and the use
                        share = (FAST_BIAS_NO_USE - use) / (FAST_BIAS_NO_USE - FAST_BIAS_FULL_USE)
                        rate = self._bias_rate
                        rate += dry_road * (share if share < 1.0 else 1.0) * (
                            self._dry_bias_rate - rate)
            if rate > 0.0:
                correction += residual_step * rate
            else:
                correction += residual_step / self._bias_learning_time
            limit = self._bias_limit
            self.bias_correction = limit if correction > limit else -limit if correction < -limit else (
                correction)
        # Accelerometer gain error (uncompensated roll pick-up, sensitivity, camber): the part
        # of the same residual that grows with a_y, left and right corners alike (an LMS step
        # on residual = bias + gain a_y).
        if self._gain_learning_time > 0.0:
            gain = self.accelerometer_gain_error + residual_step * (
                lateral_acceleration / self._gain_learning_scale)
            limit = self._gain_limit
            self.accelerometer_gain_error = limit if gain > limit else -limit if gain < -limit else (
                gain)
        # Sign law through the chain rule: d theta = Gamma^-1 (dF/dtheta) W_row^T P sat(x').
        front_slip = road_wheel_angle - (v_new + a * r_new) * inv_speed
        rear_slip = (b * r_new - v_new) * inv_speed
        front_dmu, front_dc = brush_gradients(front_linear, front_capacity, front_slip)
        rear_dmu, rear_dc = brush_gradients(rear_linear, rear_capacity, rear_slip)
        # dF/dC scaled by min(1, |alpha| / SLIP_DEAD_ZONE_SATURATING): a smooth dead zone
        share = abs(front_slip) / SLIP_DEAD_ZONE_SATURATING
        if share < 1.0:
            front_dc *= share
        share = abs(rear_slip) / SLIP_DEAD_ZONE_SATURATING
        if share < 1.0:
            rear_dc *= share
        s_lateral = excitation * _switch(z, self._boundary_lateral)
        s_yaw = excitation * _switch(measured_yaw_rate - r_new, self._boundary_yaw)
        front_push = dt * (self._front_lateral * s_lateral + self._front_yaw * s_yaw)
        rear_push = dt * (self._rear_lateral * s_lateral + self._rear_yaw * s_yaw)
        # the friction, in linear handling below a dry road's force: the yaw motion's
        # excitation only
        friction_share = 1.0
        if yaw_excitation < full_excitation:
            gate = (1.0 - evidence) * (1.0 - dry_share)
            friction_share = (full_excitation + gate * (yaw_excitation - full_excitation)) / (
                full_excitation)
        front_mu = self.front_friction + self._front_friction_rate * front_dmu * (
            front_push * friction_share)
        rear_mu = self.rear_friction + self._rear_friction_rate * rear_dmu * (
            rear_push * friction_share)
        front_floor = front_coefficient * (self._floor_margin if front_coefficient <= onset else (
            self._friction_margin(front_coefficient, evidence)))
        rear_floor = rear_coefficient * (self._floor_margin if rear_coefficient <= onset else (
            self._friction_margin(rear_coefficient, evidence)))
        lo, hi = self._friction_min, self._friction_max
        if front_floor < lo:
            front_floor = lo
        if rear_floor < lo:
            rear_floor = lo
        if hi < front_floor:
            front_floor = hi
        if hi < rear_floor:
            rear_floor = hi
        front_friction = front_floor if front_mu < front_floor else hi if front_mu > hi else (
            front_mu)
        rear_friction = rear_floor if rear_mu < rear_floor else hi if rear_mu > hi else rear_mu
        self.front_friction = front_friction
        self.rear_friction = rear_friction
        # On a dry road's forces the linear-range stiffness learns from the virtual measurement
        # only beyond a dead zone: a steady offset (accelerometer gain or bias error) settles z
        # at error / lambda and would otherwise walk k in every long corner; a wrong stiffness
        # shows as a larger transient at each corner's entry and exit.
        dead_zone = self._stiffness_dead_zone
        if dead_zone > 0.0 and coefficient > onset:
            dead_zone *= dry_share
            outside = z - dead_zone if z > dead_zone else z + dead_zone if z < -dead_zone else 0.0
            s_lateral = excitation * _switch(outside, self._boundary_lateral)
            front_push = dt * (self._front_lateral * s_lateral + self._front_yaw * s_yaw)
            rear_push = dt * (self._rear_lateral * s_lateral + self._rear_yaw * s_yaw)
        # The linear-range stiffness is observable where the tire is linear: near its limit
        # the force is set by mu and k, confounded with it, walked on any offset (a race
        # car's 1.25 g corners). Its rate is scaled by the measured unused share of the grip,
        # (1 - |F| / (mu Fz))^exponent (inline: the hot path).
        exponent = self._grip_exponent
        if exponent > 0.0:
            unused = 1.0 - front_coefficient / front_friction
            front_dc = front_dc * unused ** exponent if unused > 0.0 else 0.0
            unused = 1.0 - rear_coefficient / rear_friction
            rear_dc = rear_dc * unused ** exponent if unused > 0.0 else 0.0
        lo, hi = self._factor_min, self._factor_max
        front_k = self.front_stiffness_factor + self._factor_rate_front * front_dc * front_push
        rear_k = self.rear_stiffness_factor + self._factor_rate_rear * rear_dc * rear_push
        front_k = lo if front_k < lo else hi if front_k > hi else front_k
        rear_k = lo if rear_k < lo else hi if rear_k > hi else rear_k
        self.front_stiffness_factor = front_k
        self.rear_stiffness_factor = rear_k
        # Report the model's secant stiffness this step used.
        self.front_cornering_stiffness = cf
        self.rear_cornering_stiffness = cr
        self.lateral_velocity = v_new
        self.yaw_rate = r_new
        self.virtual_error = z
        self.virtual_lateral_velocity = v_new + z
        # the trust estimator once its update period has passed
        self.trust.elapsed += dt
        if self.trust.elapsed < self.trust.update_after:
            return
        self._trust_outputs = self.trust.update(
            self.trust.elapsed, speed, front_k * vehicle.front_cornering_stiffness,
            rear_k * vehicle.rear_cornering_stiffness, abs(front_slip), abs(rear_slip),
            front_friction, rear_friction, front_force, rear_force,
            sample.longitudinal_acceleration, measured_acceleration, z, excitation_derivative)

