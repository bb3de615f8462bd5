"""Tseng's adaptive sliding-mode lateral velocity observer.

State x = [v, r] (lateral velocity [m/s], yaw rate [rad/s]). With the
bicycle model x_dot = W(x, delta, u) theta + [-u r, 0]:

- observer (eq. 1): x_hat_dot = W(x_hat) theta_hat + [-u r_hat, 0] + L (r_m - r_hat),
  L = [-u, l2] (stable for every positive stiffness and speed, see
  :func:`smo_can.estimation.bicycle.observer_state_step`);
- virtual measurement (eqs. 3-4): z_dot = -lambda z + (v_dot_m - v_hat_dot),
  v_dot_m = a_y - u r_m - bias_hat, z(0) = 0; x_tilde' = [z, r_m - r_hat];
- adaptation (Sec. 3.3): theta_hat_dot = Gamma^-1 (dF/dtheta)^T P sat(x_tilde'),
  projected onto a box.

Two parametrizations of the axle forces F_f, F_r (``ObserverTuning.saturating_tires``):

- **free secant stiffnesses** (the paper, ``saturating_tires = false``): theta = [c_f, c_r],
  F = c alpha, Gamma^-1 = gamma diag(c_f0^2, c_r0^2), projected onto
  ``[min_fraction, max_fraction]`` of nominal. Fast and exact on an LTI model (Section 4),
  but on a dry road nearly any (c_f, c_r) matches a_y and r in a long corner, so the sign
  law walks them across the box on any offset (bank, noise, model error).
- **saturating tires** (default): a brush (Fiala) curve per axle,
  F = mu Fz (1 - (1 - x)^3) sign(alpha) with x = k C0 |alpha| / (3 mu Fz) (F = mu Fz beyond
  x = 1), C0 the TOML's nominal stiffness and Fz the static axle load. The adapted
  parameters are the axle friction mu (fast: it only matters near the limit, where
  dF/dmu is large) and the linear-range stiffness factor k (slow: it only matters in the
  linear range, where dF/dk is large). Both follow the same chain-rule sign law, so the
  gradient itself gates each parameter to the region where it is observable; the model's
  secant stiffness F / alpha is what the estimate reports. Constraints from physics:
  mu never below ``friction_floor_margin`` x the measured axle force / Fz (a tire cannot
  carry more than its friction; up to ``linear_friction_margin`` x it for a dry axle whose
  yaw rate shows no sign of saturation, see :meth:`SlidingModeObserver._friction_margin`;
  F_f = (m b a_y + I r_dot) / l, F_r = (m a a_y - I r_dot) / l),
  k in ``[linear_min_fraction, max_fraction]``, k's adaptation fades out below 0.01 rad of
  slip, and both adapt only with excitation (low-passed |v_dot_m| or |r_dot|): in a steady
  corner the virtual measurement carries no news about v, only offsets.

Normalization (so one tuning serves any vehicle): P = diag(1/g, w_r I / (m l g)) with l
the wheelbase and w_r the ``yaw_rate_weight``; a nominal axle force of 0.1 g moves a free
stiffness by 0.1 gamma of nominal per second, and a saturated axle's friction by 0.1 x
``friction_adaptation_rate`` x (Fz / m g) per second.
"""

from __future__ import annotations

from collections.abc import Mapping

from smo_can.estimation.base import NO_TRUST, EstimatorBase
from smo_can.estimation.bicycle import brush_gradients, brush_secant, observer_state_step
from smo_can.estimation.records import SensorSample
from smo_can.estimation.state import KinematicState, LearnedState, SlidingModeState, StateRejected
from smo_can.estimation.trust import TrustEstimator, TrustVehicle
from smo_can.estimation.vehicle import GRAVITY, VehicleConfig, steady_state_yaw_rate

SLIP_DEAD_ZONE_SATURATING = 0.01
"""Slip angle [rad] below which the linear-range stiffness learning fades out."""
REFERENCE_YAW_TIME = 0.15
"""Lag [s] of the linear steady-state yaw rate that the measured one is compared with."""
REFERENCE_YAW_TOLERANCE = 0.02
"""Yaw rate deviation [rad/s] (plus REFERENCE_YAW_SHARE of the reference) still linear."""
REFERENCE_YAW_SHARE = 0.1
"""Share of the reference yaw rate [-] that a deviation may reach and still be linear."""
REFERENCE_YAW_SPAN = 0.5
"""Deviation beyond the tolerance, in tolerances, at which the evidence is complete [-]."""
GAIN_REFERENCE_ACCELERATION = 5.0
"""Lateral acceleration [m/s^2] at which the gain learner moves as fast as the bias learner."""
LINEAR_UTILIZATION = 0.5
"""Share of an axle's friction force [-] below which its tire is taken as linear."""
YAW_ACCELERATION_TIME = 0.05
"""Low-pass time constant [s] of the measured yaw acceleration (axle forces, excitation)."""
DRY_ROAD_MEMORY = 3.0
"""Time constant [s] with which the dry road's force an axle has shown is forgotten (a
first-order decay, set to 0 below 0.001)."""
FAST_BIAS_FULL_USE = 0.3
"""Largest use of the adapted friction [-] (the more used axle's) at which the residual bias
learns at ``dry_residual_bias_time`` in full."""
FAST_BIAS_NO_USE = 0.6
"""Use of the adapted friction [-] from which the residual bias learns at
``residual_bias_time`` only (just below the 1 / 1.6 = 0.625 of its force that the default
``linear_friction_margin`` keeps a dry axle in linear handling at)."""

RESTART_FREEZE_PINNING = 1.0
"""Time constants [-] of the tire model's pull on v after a restart during which the
adaptation is frozen (the parameters of before it): the integral over time of
(C_f + C_r) (1 - x)^2 / (m u), x the more saturated axle's brush slip over its sliding slip
(the trust bound's pinning rate without its floor). The held state's error is a state
error, not a tire's: learned, it walked the race track's front friction 1.05 -> 0.45."""
RESTART_PINNING = 3.0
"""Time constants [-] of that pull after which the restarted estimate is valid again: e^-3,
5% of the held state's error, is left if the model is right; an axle in a slide pulls
nothing, so a restart in a drift stays invalid (a restart in the snow drifts, valid on the
front axle's pull alone, was 2-5 deg off)."""
RESTART_MINIMUM_TIME = 0.2
"""Shortest time [s] from a restart to a valid estimate (the 0.1 s filters of the measured
axle forces and of the excitation, twice)."""


def _switch(error: float, boundary: float) -> float:
    """sign(error), or the boundary-layer sat(error / boundary) when boundary > 0."""
    if boundary > 0.0:
        ratio = error / boundary
        return 1.0 if ratio > 1.0 else -1.0 if ratio < -1.0 else ratio
    return 1.0 if error > 0.0 else -1.0 if error < 0.0 else 0.0


class SlidingModeObserver(EstimatorBase):
    """Adaptive sliding-mode observer of lateral velocity, friction and cornering stiffness."""

    name = "smo"

    __slots__ = (
        "_bandwidth", "_bank_share", "_bias_learning_time", "_bias_limit", "_bias_rate",
        "_boundary_lateral", "_boundary_yaw", "_dry_bias_rate", "_dry_road",
        "_excitation_acceleration", "_excitation_derivative", "_excitation_time", "_excitation_yaw",
        "_excitation_yaw_acceleration", "_factor_max", "_factor_min", "_factor_rate_front",
        "_factor_rate_rear", "_fast_bias", "_floor_margin", "_force_time", "_friction_max",
        "_friction_min", "_front_arm", "_front_arm_squared", "_front_force", "_front_friction_rate",
        "_front_lateral", "_front_load", "_front_max", "_front_min", "_front_nominal", "_front_yaw",
        "_gain_front", "_gain_learning_scale", "_gain_learning_time", "_gain_limit", "_gain_rear",
        "_grip_exponent", "_initial_friction", "_last_measured_yaw_rate", "_linear_margin",
        "_margin_onset", "_margin_span", "_mass", "_measured_yaw_acceleration", "_quiet_share",
        "_rear_arm", "_rear_arm_squared", "_rear_force", "_rear_friction_rate", "_rear_lateral",
        "_rear_load", "_rear_max", "_rear_min", "_rear_nominal", "_rear_yaw", "_reference_yaw_rate",
        "_saturated_share", "_saturating", "_settle_pinning", "_settle_time", "_settling",
        "_slip_dead_zone", "_stiffness_dead_zone", "_understeer_gradient", "_wheelbase",
        "_yaw_inertia", "_yaw_rate_gain", "accelerometer_gain_error", "front_friction",
        "front_stiffness_factor", "rear_friction", "rear_stiffness_factor", "saturation_evidence",
        "trust", "virtual_error"
    )

    virtual_error: float
    """Virtual measurement error z = v' - v_hat [m/s]."""
    front_friction: float
    """Adapted front axle friction coefficient [-] (saturating tires)."""
    rear_friction: float
    """Adapted rear axle friction coefficient [-] (saturating tires)."""
    front_stiffness_factor: float
    """Learned front linear-range stiffness / nominal [-] (saturating tires)."""
    rear_stiffness_factor: float
    """Learned rear linear-range stiffness / nominal [-] (saturating tires)."""
    accelerometer_gain_error: float
    """Learned relative gain error of the lateral accelerometer [-] (a_y is divided by 1 + it,
    to first order; saturating tires)."""
    saturation_evidence: float
    """How far [0..1] the measured yaw rate leaves the linear model's (lagged) steady-state yaw
    rate: the paper's Fig. 5.1 sign of an axle beyond its linear range."""
    _front_force: float
    _rear_force: float
    _measured_yaw_acceleration: float
    _excitation_derivative: float
    _excitation_yaw_acceleration: float
    _last_measured_yaw_rate: float | None
    _reference_yaw_rate: float
    _dry_road: float

    def __init__(self, config: VehicleConfig) -> None:
        vehicle = config.vehicle
        tuning = config.observer
        bounds = config.stiffness_bounds
        front = vehicle.front_cornering_stiffness
        rear = vehicle.rear_cornering_stiffness
        self._saturating = tuning.saturating_tires
        self._front_min = bounds.min_fraction * front
        self._front_max = bounds.max_fraction * front
        self._rear_min = bounds.min_fraction * rear
        self._rear_max = bounds.max_fraction * rear
        self._factor_min = bounds.linear_min_fraction
        self._factor_max = bounds.max_fraction
        wheelbase = vehicle.wheelbase
        self._wheelbase = wheelbase
        # the bicycle model's constants, read once (the hot path's inline observer step)
        self._mass = vehicle.mass
        self._yaw_inertia = vehicle.yaw_inertia
        self._front_arm = vehicle.cg_to_front_axle
        self._rear_arm = vehicle.cg_to_rear_axle
        self._front_arm_squared = vehicle.cg_to_front_axle * vehicle.cg_to_front_axle
        self._rear_arm_squared = vehicle.cg_to_rear_axle * vehicle.cg_to_rear_axle
        self._front_nominal = front
        self._rear_nominal = rear
        self._understeer_gradient = vehicle.understeer_gradient
        weight = vehicle.mass * GRAVITY
        self._front_load = weight * vehicle.cg_to_rear_axle / wheelbase
        """Static front axle load Fz_f [N]."""
        self._rear_load = weight * vehicle.cg_to_front_axle / wheelbase
        """Static rear axle load Fz_r [N]."""
        # W^T P per unit of dF/dtheta: the lateral and yaw rows of each axle's force.
        p_lateral = 1.0 / GRAVITY
        p_yaw = tuning.yaw_rate_weight * vehicle.yaw_inertia / (vehicle.mass * wheelbase * GRAVITY)
        self._front_lateral = p_lateral / vehicle.mass
        self._front_yaw = p_yaw * vehicle.cg_to_front_axle / vehicle.yaw_inertia
        self._rear_lateral = p_lateral / vehicle.mass
        self._rear_yaw = -p_yaw * vehicle.cg_to_rear_axle / vehicle.yaw_inertia
        rate = tuning.adaptation_rate
        self._gain_front = rate * front * front
        self._gain_rear = rate * rear * rear
        # mu's rate per unit of dF/dmu / Fz times the push: friction rate x Fz
        self._front_friction_rate = tuning.friction_adaptation_rate * self._front_load
        self._rear_friction_rate = tuning.friction_adaptation_rate * self._rear_load
        self._factor_rate_front = tuning.linear_stiffness_adaptation_rate * front
        self._factor_rate_rear = tuning.linear_stiffness_adaptation_rate * rear
        self._friction_min = tuning.minimum_friction
        self._friction_max = tuning.maximum_friction
        self._initial_friction = tuning.initial_friction
        self._floor_margin = tuning.friction_floor_margin
        self._linear_margin = tuning.linear_friction_margin
        self._margin_onset = tuning.linear_margin_onset_force
        self._margin_span = max(1e-6, tuning.linear_margin_full_force
                                - tuning.linear_margin_onset_force)
        self._stiffness_dead_zone = tuning.linear_stiffness_dead_zone
        self._grip_exponent = tuning.linear_stiffness_grip_exponent
        self._force_time = tuning.axle_force_time
        self._excitation_acceleration = tuning.excitation_acceleration
        self._excitation_yaw = tuning.excitation_yaw_acceleration
        self._excitation_time = tuning.excitation_time
        self._quiet_share = tuning.linear_handling_rate_share
        self._saturated_share = 1.0 - self._quiet_share
        """The rest of the adaptation rate [-], given with the saturation evidence."""
        self._bias_learning_time = tuning.residual_bias_time
        self._fast_bias = (tuning.residual_bias_time > 0.0
                           and tuning.dry_residual_bias_time > 0.0
                           and tuning.dry_residual_bias_time != tuning.residual_bias_time)
        """The residual bias learns faster on a dry road (dry_residual_bias_time in use)."""
        self._bias_rate = 1.0 / tuning.residual_bias_time if self._fast_bias else 0.0
        """1 / residual_bias_time [1/s] (0 where unused)."""
        self._dry_bias_rate = 1.0 / tuning.dry_residual_bias_time if self._fast_bias else 0.0
        """1 / dry_residual_bias_time [1/s] (0 where unused)."""
        self._bias_limit = config.bank_estimator.maximum_bias
        self._gain_learning_time = tuning.accelerometer_gain_time
        self._gain_learning_scale = (GAIN_REFERENCE_ACCELERATION * GAIN_REFERENCE_ACCELERATION
                                     * self._gain_learning_time)
        """a_y^2 x time [m^2/s^3] the gain learner's step is divided by (precomputed)."""
        self._gain_limit = tuning.accelerometer_gain_limit
        self._yaw_rate_gain = tuning.yaw_rate_gain
        self._bank_share = tuning.bias_in_model
        self._slip_dead_zone = tuning.adaptation_slip_dead_zone
        self._bandwidth = tuning.virtual_measurement_bandwidth
        self._boundary_lateral = tuning.boundary_layer
        # The yaw-rate boundary layer matches the lateral one through the wheelbase.
        self._boundary_yaw = tuning.boundary_layer / wheelbase
        self.trust = TrustEstimator(TrustVehicle(
            vehicle.mass, self._front_load, self._rear_load, tuning.minimum_friction,
            tuning.maximum_friction, tuning.dry_road_friction,
            tuning.virtual_measurement_bandwidth, tuning.excitation_acceleration,
            tuning.initial_friction, tuning.linear_margin_onset_force))
        """Bounds on the slip angles, road friction and utilization (saturating tires)."""
        super().__init__(config)  # reset() sets the state below (_reset_state)

    def _reset_state(self) -> None:
        self.virtual_error = 0.0
        self.front_friction = self._initial_friction
        self.rear_friction = self._initial_friction
        self.front_stiffness_factor = 1.0
        self.rear_stiffness_factor = 1.0
        self._front_force = 0.0
        self._rear_force = 0.0
        self._measured_yaw_acceleration = 0.0
        self._excitation_derivative = 0.0
        self._excitation_yaw_acceleration = 0.0
        self._last_measured_yaw_rate = None
        self.accelerometer_gain_error = 0.0
        self._reference_yaw_rate = 0.0
        self.saturation_evidence = 0.0
        self._dry_road = 0.0
        self._settling = 0
        self._settle_pinning = 0.0
        self._settle_time = 0.0
        self.trust.reset()

    # state ----------------------------------------------------------------------------------
    def _own_state(self) -> SlidingModeState:
        return SlidingModeState(
            self.virtual_error, self.front_friction, self.rear_friction,
            self.front_stiffness_factor, self.rear_stiffness_factor,
            self.accelerometer_gain_error, self._front_force, self._rear_force,
            self._measured_yaw_acceleration, self._excitation_derivative,
            self._excitation_yaw_acceleration, self._last_measured_yaw_rate,
            self._reference_yaw_rate, self.saturation_evidence,
            self.trust.snapshot() if self._saturating else None, self._dry_road,
            self._settling, self._settle_pinning, self._settle_time,
        )

    def _restore_own(self, own: SlidingModeState | KinematicState | None) -> None:
        if not isinstance(own, SlidingModeState):
            raise StateRejected(f"the smo estimator's state, got {type(own).__name__}")
        self.virtual_error = own.virtual_error
        self.front_friction = own.front_friction
        self.rear_friction = own.rear_friction
        self.front_stiffness_factor = own.front_stiffness_factor
        self.rear_stiffness_factor = own.rear_stiffness_factor
        self.accelerometer_gain_error = own.accelerometer_gain_error
        self._front_force = own.front_force
        self._rear_force = own.rear_force
        self._measured_yaw_acceleration = own.measured_yaw_acceleration
        self._excitation_derivative = own.excitation_derivative
        self._excitation_yaw_acceleration = own.excitation_yaw_acceleration
        self._last_measured_yaw_rate = own.last_measured_yaw_rate
        self._reference_yaw_rate = own.reference_yaw_rate
        if own.trust is not None:
            self.trust.restore(own.trust)
            # (a free-secant tuning restored from a saturating one's snapshot, as on a
            # reload, never updates the trust estimator: its outputs would stand frozen)
            self._trust_outputs = self.trust.outputs() if self._saturating else NO_TRUST
        else:
            self.trust.reset()
            self._trust_outputs = NO_TRUST
        self.saturation_evidence = own.saturation_evidence
        self._dry_road = own.dry_road
        self._settling = own.settling
        self._settle_pinning = own.settle_pinning
        self._settle_time = own.settle_time

    def learned_bounds(self) -> dict[str, tuple[float, float]]:
        """Saturating tires: the bank and residual biases [m/s^2], the accelerometer gain
        error [-], the axle frictions [-] and linear-range stiffness factors [-]; the
        paper's free secant stiffnesses: the bank bias and the two stiffnesses [N/rad]."""
        bounds = super().learned_bounds()
        if not self._saturating:
            bounds["front_cornering_stiffness"] = (self._front_min, self._front_max)
            bounds["rear_cornering_stiffness"] = (self._rear_min, self._rear_max)
            return bounds
        bias, gain = self._bias_limit, self._gain_limit
        friction = (self._friction_min, self._friction_max)
        factor = (self._factor_min, self._factor_max)
        bounds.update(residual_bias=(-bias, bias), accelerometer_gain_error=(-gain, gain),
                      front_friction=friction, rear_friction=friction,
                      front_stiffness_factor=factor, rear_stiffness_factor=factor)
        return bounds

    def _learned_values(self) -> dict[str, float]:
        values = super()._learned_values()
        if not self._saturating:
            values["front_cornering_stiffness"] = self.front_cornering_stiffness
            values["rear_cornering_stiffness"] = self.rear_cornering_stiffness
            return values
        values.update(residual_bias=self.bias_correction,
                      accelerometer_gain_error=self.accelerometer_gain_error,
                      front_friction=self.front_friction, rear_friction=self.rear_friction,
                      front_stiffness_factor=self.front_stiffness_factor,
                      rear_stiffness_factor=self.rear_stiffness_factor)
        return values

    def _set_learned(self, values: Mapping[str, float]) -> None:
        super()._set_learned(values)
        for name in ("front_cornering_stiffness", "rear_cornering_stiffness",
                     "accelerometer_gain_error", "front_friction", "rear_friction",
                     "front_stiffness_factor", "rear_stiffness_factor"):
            if name in values:
                setattr(self, name, values[name])
        if "residual_bias" in values:
            self.bias_correction = values["residual_bias"]

    def restore_learned(self, state: LearnedState) -> None:
        super().restore_learned(state)
        if self._saturating:  # the model's secant stiffness at zero slip, until the first step
            self.front_cornering_stiffness = (
                self.front_stiffness_factor * self.vehicle.front_cornering_stiffness)
            self.rear_cornering_stiffness = (
                self.rear_stiffness_factor * self.vehicle.rear_cornering_stiffness)

    def _substepping(self, dt: float, substeps: int) -> None:
        # a trust update that falls due in this row lands on its last substep, the row's own
        # sample (not on an interpolated one: at 50 Hz every update would otherwise be half a
        # row old)
        if not self._saturating:  # (the paper's free secant stiffnesses: no trust outputs)
            return
        trust = self.trust
        due = trust.elapsed + dt
        if due >= trust.update_after:
            trust.update_after = due - 0.5 * dt / substeps

    def _propagated(self, yaw_rate: float) -> None:
        self._last_measured_yaw_rate = yaw_rate  # (no r_dot across the propagation's start)

    def _enter_operating_range(self, sample: SensorSample) -> None:
        if self._saturating:
            self.trust.restart(sample.longitudinal_acceleration)
        self.virtual_error = 0.0  # z(0) = 0 on every (re)entry
        if self._recovering > 0.0 and self._saturating:  # a restart: settle before learning
            self._settling = 1
            self._settle_pinning = 0.0
            self._settle_time = 0.0
        self._dry_road = 0.0  # after a stop or a dropout the road may be another
        self.yaw_rate = sample.yaw_rate
        self._last_measured_yaw_rate = sample.yaw_rate
        self._reference_yaw_rate = sample.yaw_rate

    def _recovery_left(self, dt: float) -> float:
        """The restart rule (docs/validity.md). ``_settling``: 1 from a restart, the
        adaptation frozen (the parameters of before it) until the tire model has pulled v
        for RESTART_FREEZE_PINNING time constants (the more saturated axle's tangent
        stiffness: nothing in a slide; see :meth:`_advance`); then z restarts at 0 from
        that v and the adaptation resumes (2); valid (0) once the pull has reached
        RESTART_PINNING. Never before RESTART_MINIMUM_TIME. The paper's free secant
        stiffnesses: the base rule (linear handling)."""
        if not self._saturating:
            return super()._recovery_left(dt)
        settling = self._settling
        if not settling:  # (a state restored without the settling: start it now)
            self._settling = 1
            self._settle_pinning = 0.0
            self._settle_time = 0.0
            return 1.0
        pinning = self._settle_pinning
        if self._settle_time < RESTART_MINIMUM_TIME or pinning < RESTART_FREEZE_PINNING:
            return 1.0
        if settling == 1:  # the state has settled: z restarts from it, the adaptation resumes
            self._settling = 2
            self.virtual_error = 0.0
            self.virtual_lateral_velocity = self.lateral_velocity
            return 1.0
        if pinning < RESTART_PINNING:
            return 1.0
        self._settling = 0
        return 0.0

    def _handling_is_linear(self) -> bool:
        """No sign of saturation in the yaw rate, and both axles' measured forces well below
        the learned friction (LINEAR_UTILIZATION)."""
        if not self._saturating:
            return True
        return (
            self.saturation_evidence == 0.0
            and abs(self._front_force) < LINEAR_UTILIZATION * self.front_friction * self._front_load
            and abs(self._rear_force) < LINEAR_UTILIZATION * self.rear_friction * self._rear_load
        )

    def _virtual_error(self, measured_derivative: float, dt: float, v_old: float,
                       v_new: float) -> float:
        """z [m/s]: the virtual measurement error after a step of ``dt`` [s] from ``v_old`` to
        ``v_new`` [m/s], backward Euler, with v_dot_m = ``measured_derivative`` [m/s^2]
        (paper eqs. 3-4)."""
        return (self.virtual_error + dt * measured_derivative - (v_new - v_old)) / (
            1.0 + dt * self._bandwidth
        )

    def _advance_free_secant(
        self, sample: SensorSample, road_wheel_angle: float, bias: float, dt: float
    ) -> None:
        """The paper's observer: theta = [c_f, c_r] adapted freely within the box."""
        vehicle = self.vehicle
        speed = sample.vehicle_speed
        measured_yaw_rate = sample.yaw_rate
        v = self.lateral_velocity
        cf = self.front_cornering_stiffness
        cr = self.rear_cornering_stiffness
        v_new, r_new = observer_state_step(
            vehicle, lateral_velocity=v, yaw_rate=self.yaw_rate, front_cornering_stiffness=cf,
            rear_cornering_stiffness=cr, road_wheel_angle=road_wheel_angle, speed=speed,
            measured_yaw_rate=measured_yaw_rate, yaw_rate_gain=self._yaw_rate_gain, dt=dt,
            lateral_disturbance=self._bank_share * bias)
        z = self._virtual_error(
            sample.lateral_acceleration - speed * measured_yaw_rate - bias, dt, v, v_new)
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
        cf += dt * self._gain_front * front_slip * (
            self._front_lateral * s_lateral + self._front_yaw * s_yaw)
        cr += dt * self._gain_rear * rear_slip * (
            self._rear_lateral * s_lateral + self._rear_yaw * s_yaw)
        lo, hi = self._front_min, self._front_max
        self.front_cornering_stiffness = lo if cf < lo else hi if cf > hi else cf
        lo, hi = self._rear_min, self._rear_max
        self.rear_cornering_stiffness = lo if cr < lo else hi if cr > hi else cr
        self.lateral_velocity = v_new
        self.yaw_rate = r_new
        self.virtual_error = z
        self.virtual_lateral_velocity = v_new + z

    def _dry_share(self, coefficient: float) -> float:
        """How far [0..1] an axle force coefficient |F| / Fz is into a dry road's range: 0 up
        to ``linear_margin_onset_force``, 1 from ``linear_margin_full_force`` (the ramp of
        the friction margin and of the linear stiffness's dead zone)."""
        if coefficient <= self._margin_onset:
            return 0.0
        ramp = (coefficient - self._margin_onset) / self._margin_span
        return 1.0 if ramp > 1.0 else ramp

    def _friction_margin(self, coefficient: float, evidence: float) -> float:
        """The friction floor's multiple of an axle's measured force coefficient |F| / Fz.

        A tire cannot carry more than its friction: ``friction_floor_margin`` (0.9). A dry
        tire that carries a large coefficient while the yaw rate shows no sign of saturation
        is far from its limit: up to ``linear_friction_margin`` (1.6), ramped in between
        ``linear_margin_onset_force`` and ``linear_margin_full_force`` (0.4 -> 0.6, above
        any low-mu road's) and faded out by the saturation evidence. Without it the sign law
        pushes a dry axle's friction down to the floor on any offset (a bank met in a
        slalom, an accelerometer gain error), where the model saturates, stops pinning v and
        lets it follow the integrated error.
        """
        base = self._floor_margin
        if self._linear_margin <= base:
            return base
        return base + (self._linear_margin - base) * self._dry_share(coefficient) * (
            1.0 - evidence)

    def _advance(
        self, sample: SensorSample, road_wheel_angle: float, bias: float, dt: float
    ) -> None:
        """One step of the brush-axle observer, stage by stage as docs/observer.md reads it:
        tire secants, state step and virtual error, axle forces and excitation, saturation
        evidence, residual learners, sign law and projection, estimate and trust (the
        paper's free secant stiffnesses: :meth:`_advance_free_secant`)."""
        if not self._saturating:
            self._advance_free_secant(sample, road_wheel_angle, bias, dt)
            return
        speed = sample.vehicle_speed
        v = self.lateral_velocity
        r = self.yaw_rate
        front_linear = self.front_stiffness_factor * self._front_nominal
        rear_linear = self.rear_stiffness_factor * self._rear_nominal
        front_capacity = self.front_friction * self._front_load
        rear_capacity = self.rear_friction * self._rear_load
        inv_speed = 1.0 / speed
        front_slip = road_wheel_angle - (v + self._front_arm * r) * inv_speed
        rear_slip = (self._rear_arm * r - v) * inv_speed
        # 1. The model's stiffness over this step: the secant at the current slip angles.
        cf = brush_secant(front_linear, front_capacity, front_slip)
        cr = brush_secant(rear_linear, rear_capacity, rear_slip)
        learning = self._settle(front_slip, rear_slip, speed, dt)
        # 2. State step (paper eq. 1, backward Euler) and the virtual measurement's error z.
        v_new, r_new = observer_state_step(
            self.vehicle, lateral_velocity=v, yaw_rate=r, front_cornering_stiffness=cf,
            rear_cornering_stiffness=cr, road_wheel_angle=road_wheel_angle, speed=speed,
            measured_yaw_rate=sample.yaw_rate, yaw_rate_gain=self._yaw_rate_gain, dt=dt,
            lateral_disturbance=self._bank_share * bias)
        lateral_acceleration = sample.lateral_acceleration * (1.0 - self.accelerometer_gain_error)
        measured_derivative = lateral_acceleration - speed * sample.yaw_rate - bias
        z = self._virtual_error(measured_derivative, dt, v, v_new)
        # 3. Measured axle forces and the excitation.
        front_force, rear_force = self._measured_axle_forces(sample, dt)
        excitation, yaw_excitation = self._excitation(measured_derivative, dt)
        # 4. Evidence of saturation; the linear handling's share of the adaptation rate.
        evidence = self._saturation_evidence(road_wheel_angle, speed, sample.yaw_rate, dt)
        full_excitation = excitation  # before the rate share (the friction's gate)
        excitation *= self._quiet_share + self._saturated_share * evidence
        front_coefficient = abs(front_force) / self._front_load
        rear_coefficient = abs(rear_force) / self._rear_load
        coefficient = front_coefficient if front_coefficient > rear_coefficient else (
            rear_coefficient)  # the more loaded axle's
        dry_share = self._dry_share(coefficient)
        # 5. Residual learners: what z keeps integrating in linear handling is a bias.
        residual_step = dt * (1.0 - evidence) * self._bandwidth * z  # both learners' [m/s]
        self._learn_residual_bias(residual_step, dt, front_coefficient, rear_coefficient,
                                  dry_share, learning)
        self._learn_gain_error(residual_step, lateral_acceleration, learning)
        # 6. Sign law through the chain rule, d theta = Gamma^-1 (dF/dtheta) W_row^T P sat(x'),
        # projected onto the parameters' boxes.
        new_front_slip = road_wheel_angle - (v_new + self._front_arm * r_new) * inv_speed
        new_rear_slip = (self._rear_arm * r_new - v_new) * inv_speed
        front_dmu, front_dc = self._dead_zoned_gradients(front_linear, front_capacity,
                                                         new_front_slip)
        rear_dmu, rear_dc = self._dead_zoned_gradients(rear_linear, rear_capacity, new_rear_slip)
        s_yaw = excitation * _switch(sample.yaw_rate - r_new, self._boundary_yaw)
        s_lateral = excitation * _switch(z, self._boundary_lateral)
        front_push = dt * (self._front_lateral * s_lateral + self._front_yaw * s_yaw)
        rear_push = dt * (self._rear_lateral * s_lateral + self._rear_yaw * s_yaw)
        friction_share = self._friction_share(full_excitation, yaw_excitation, evidence,
                                              dry_share)
        front_friction, rear_friction = self._project_friction(
            self.front_friction + self._front_friction_rate * front_dmu * (
                front_push * friction_share),
            self.rear_friction + self._rear_friction_rate * rear_dmu * (
                rear_push * friction_share),
            front_coefficient, rear_coefficient, evidence, learning)
        if self._stiffness_dead_zone > 0.0 and coefficient > self._margin_onset:
            front_push, rear_push = self._dead_zoned_pushes(z, excitation, s_yaw, dry_share, dt)
        self._project_stiffness_factors(
            self.front_stiffness_factor + self._factor_rate_front * self._grip_scaled(
                front_dc, front_coefficient, front_friction) * front_push,
            self.rear_stiffness_factor + self._factor_rate_rear * self._grip_scaled(
                rear_dc, rear_coefficient, rear_friction) * rear_push, learning)
        # 7. The estimate: the secant stiffness this step used (the paper's theta_hat), the
        # new state, and the trust estimator's slow filters once its period has passed.
        self.front_cornering_stiffness = cf
        self.rear_cornering_stiffness = cr
        self.lateral_velocity = v_new
        self.yaw_rate = r_new
        self.virtual_error = z
        self.virtual_lateral_velocity = v_new + z
        trust = self.trust
        elapsed = trust.elapsed + dt
        if elapsed < trust.update_after:
            trust.elapsed = elapsed
            return
        self._update_trust(elapsed, sample, new_front_slip, new_rear_slip)

    def _update_trust(self, elapsed: float, sample: SensorSample, front_slip: float,
                      rear_slip: float) -> None:
        """The trust estimator's update over ``elapsed`` [s], from the step's new slip angles
        [rad] and what the step left: the learned parameters, the measured axle forces, z."""
        self._trust_outputs = self.trust.update(
            elapsed, speed=sample.vehicle_speed,
            front_linear_stiffness=self.front_stiffness_factor * self._front_nominal,
            rear_linear_stiffness=self.rear_stiffness_factor * self._rear_nominal,
            front_abs_slip=abs(front_slip), rear_abs_slip=abs(rear_slip),
            front_friction=self.front_friction, rear_friction=self.rear_friction,
            front_force=self._front_force, rear_force=self._rear_force,
            longitudinal_acceleration=sample.longitudinal_acceleration,
            lateral_acceleration=sample.lateral_acceleration, virtual_error=self.virtual_error,
            excitation_derivative=self._excitation_derivative,
            straight_yaw_residual=self.yaw_drift.seen_offset(),
            accelerometer_gain_error=self.accelerometer_gain_error)

    def _dead_zoned_pushes(self, z: float, excitation: float, s_yaw: float, dry_share: float,
                           dt: float) -> tuple[float, float]:
        """The axles' pushes for the linear-range stiffness on a dry road's forces: z counts
        only beyond a dead zone (``linear_stiffness_dead_zone`` x the dry share). A steady
        offset (an accelerometer gain or bias error) settles z at error / lambda and would
        otherwise walk k in every long corner; a wrong stiffness shows as a larger transient
        at each corner's entry and exit."""
        dead_zone = self._stiffness_dead_zone * dry_share
        outside = z - dead_zone if z > dead_zone else z + dead_zone if z < -dead_zone else 0.0
        s_lateral = excitation * _switch(outside, self._boundary_lateral)
        return (dt * (self._front_lateral * s_lateral + self._front_yaw * s_yaw),
                dt * (self._rear_lateral * s_lateral + self._rear_yaw * s_yaw))

    def _settle(self, front_slip: float, rear_slip: float, speed: float, dt: float) -> bool:
        """False while a restart's state settles (the adaptation frozen); meanwhile adds how
        hard the tire model pulls v, the more saturated axle's tangent stiffness
        (C_f + C_r) (1 - x)^2 / (m u), to the settling's integral (:meth:`_recovery_left`)."""
        settling = self._settling
        if settling:
            front_linear = self.front_stiffness_factor * self._front_nominal
            rear_linear = self.rear_stiffness_factor * self._rear_nominal
            front_x = front_linear * abs(front_slip) / (
                3.0 * (self.front_friction * self._front_load))
            rear_x = rear_linear * abs(rear_slip) / (3.0 * (self.rear_friction * self._rear_load))
            ratio = front_x if front_x > rear_x else rear_x
            tangent = 0.0 if ratio >= 1.0 else (1.0 - ratio) * (1.0 - ratio)
            self._settle_pinning += dt * (front_linear + rear_linear) * tangent / (
                self._mass * speed)
            self._settle_time += dt
        return settling != 1

    def _measured_axle_forces(self, sample: SensorSample, dt: float) -> tuple[float, float]:
        """The axle forces [N] that a_y and the yaw acceleration say the tires carry:
        F_f = (m a_y b + I r_dot) / L, F_r = (m a_y a - I r_dot) / L, low-passed (r_dot from
        the measured yaw rate, low-passed too)."""
        yaw_rate = sample.yaw_rate
        previous = self._last_measured_yaw_rate
        self._last_measured_yaw_rate = yaw_rate
        if previous is not None:
            k = dt / (YAW_ACCELERATION_TIME + dt)
            self._measured_yaw_acceleration += k * (
                (yaw_rate - previous) / dt - self._measured_yaw_acceleration)
        a, b = self._front_arm, self._rear_arm
        k = dt / (self._force_time + dt)
        mass_ay = self._mass * sample.lateral_acceleration
        yaw_moment = self._yaw_inertia * self._measured_yaw_acceleration
        wheelbase = a + b
        self._front_force += k * ((mass_ay * b + yaw_moment) / wheelbase - self._front_force)
        self._rear_force += k * ((mass_ay * a - yaw_moment) / wheelbase - self._rear_force)
        return self._front_force, self._rear_force

    def _excitation(self, measured_derivative: float, dt: float) -> tuple[float, float]:
        """(excitation, its yaw share) [0..1]: the low-passed |v_dot_m| over
        ``excitation_acceleration``, or the low-passed |r_dot| over
        ``excitation_yaw_acceleration`` if more (a transient makes the parameters
        observable); 1 without a scale. (Conditionals in place of min() and max(): the same
        results, NaN included, at a tenth of the builtins' cost.)"""
        k = dt / (self._excitation_time + dt)
        self._excitation_derivative += k * (measured_derivative - self._excitation_derivative)
        self._excitation_yaw_acceleration += k * (
            self._measured_yaw_acceleration - self._excitation_yaw_acceleration)
        excitation = 1.0
        yaw_excitation = 1.0  # the yaw motion's share of it (1: no yaw excitation scale)
        if self._excitation_acceleration > 0.0:
            excitation = abs(self._excitation_derivative) / self._excitation_acceleration
            if self._excitation_yaw > 0.0:
                yaw_excitation = abs(self._excitation_yaw_acceleration) / self._excitation_yaw
                if yaw_excitation > excitation:
                    excitation = yaw_excitation
            if not excitation < 1.0:
                excitation = 1.0
        return excitation, yaw_excitation

    def _saturation_evidence(self, road_wheel_angle: float, speed: float, yaw_rate: float,
                             dt: float) -> float:
        """How far [0..1] the measured yaw rate leaves the linear steady state, lagged by
        REFERENCE_YAW_TIME like the car's yaw response (the paper's Fig. 5.1 sign of an axle
        beyond its linear range): without it the parameters adapt at a share of the rate, so
        that a bank or an offset cannot walk them. Kept in :attr:`saturation_evidence`."""
        steady = steady_state_yaw_rate(self._wheelbase, self._understeer_gradient,
                                       road_wheel_angle, speed)
        reference = self._reference_yaw_rate
        reference += dt / (REFERENCE_YAW_TIME + dt) * (steady - reference)
        self._reference_yaw_rate = reference
        tolerance = REFERENCE_YAW_TOLERANCE + REFERENCE_YAW_SHARE * abs(reference)
        evidence = (abs(yaw_rate - reference) - tolerance) / (REFERENCE_YAW_SPAN * tolerance)
        evidence = 0.0 if evidence < 0.0 else 1.0 if evidence > 1.0 else evidence
        self.saturation_evidence = evidence
        return evidence

    def _learn_residual_bias(self, residual_step: float, dt: float, front_coefficient: float,
                             rear_coefficient: float, dry_share: float, learning: bool) -> None:
        """The residual bias [m/s^2] (while learning): what the virtual measurement keeps
        integrating in linear handling (z settles at bias error / lambda) is a bias the bank
        estimator missed (a bank met in a maneuver, vibration-noisy learning). Faster on a
        road that has shown a dry road's force while both axles use little of their friction:
        there the tire model is surest (on a low-mu road the first saturation's transient
        would be learned as a bias)."""
        if self._bias_learning_time <= 0.0:
            return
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
        correction = self.bias_correction
        if rate > 0.0:
            correction += residual_step * rate
        else:
            correction += residual_step / self._bias_learning_time
        limit = self._bias_limit
        if learning:
            self.bias_correction = limit if correction > limit else -limit if (
                correction < -limit) else correction

    def _learn_gain_error(self, residual_step: float, lateral_acceleration: float,
                          learning: bool) -> None:
        """The accelerometer's gain error [-] (while learning; uncompensated roll pick-up,
        sensitivity, camber): the part of the same residual that grows with a_y, left and
        right corners alike (an LMS step on residual = bias + gain a_y)."""
        if self._gain_learning_time <= 0.0:
            return
        gain = self.accelerometer_gain_error + residual_step * (
            lateral_acceleration / self._gain_learning_scale)
        limit = self._gain_limit
        if learning:
            self.accelerometer_gain_error = limit if gain > limit else -limit if (
                gain < -limit) else gain

    @staticmethod
    def _dead_zoned_gradients(linear_stiffness: float, friction_force: float,
                              slip_angle: float) -> tuple[float, float]:
        """:func:`brush_gradients` with dF/dC scaled by min(1, |alpha| /
        SLIP_DEAD_ZONE_SATURATING): small slip angles carry little information against sensor
        and bias errors (a smooth dead zone)."""
        dmu, dc = brush_gradients(linear_stiffness, friction_force, slip_angle)
        share = abs(slip_angle) / SLIP_DEAD_ZONE_SATURATING
        if share < 1.0:
            dc *= share
        return dmu, dc

    @staticmethod
    def _friction_share(full_excitation: float, yaw_excitation: float, evidence: float,
                        dry_share: float) -> float:
        """The share [0..1] of the push the friction takes. In linear handling and below a
        dry road's force it moves with the yaw motion's excitation only: a bank met on a
        straight moves v_dot_m without any yaw and would walk a friction that starts below a
        dry road's down to the floor, where the model saturates. Near the limit, or at a dry
        road's force (where the friction floor holds it), v_dot_m counts in full."""
        if yaw_excitation < full_excitation:  # (so full_excitation > 0)
            gate = (1.0 - evidence) * (1.0 - dry_share)
            return (full_excitation + gate * (yaw_excitation - full_excitation)) / full_excitation
        return 1.0

    def _project_friction(self, front_mu: float, rear_mu: float, front_coefficient: float,
                          rear_coefficient: float, evidence: float,
                          learning: bool) -> tuple[float, float]:
        """The axle frictions [-] after the sign law's step, projected onto [the floor,
        maximum_friction]: the floor is the measured force coefficient times
        :meth:`_friction_margin` (a tire cannot carry more than its friction), within
        [minimum_friction, maximum_friction]. Returned (and kept while learning; else the
        frictions of before)."""
        lo, hi = self._friction_min, self._friction_max
        onset = self._margin_onset
        front_floor = front_coefficient * (self._floor_margin if front_coefficient <= onset else (
            self._friction_margin(front_coefficient, evidence)))
        rear_floor = rear_coefficient * (self._floor_margin if rear_coefficient <= onset else (
            self._friction_margin(rear_coefficient, evidence)))
        if front_floor < lo:
            front_floor = lo
        if rear_floor < lo:
            rear_floor = lo
        if hi < front_floor:
            front_floor = hi
        if hi < rear_floor:
            rear_floor = hi
        if not learning:
            return self.front_friction, self.rear_friction
        front = front_floor if front_mu < front_floor else hi if front_mu > hi else front_mu
        rear = rear_floor if rear_mu < rear_floor else hi if rear_mu > hi else rear_mu
        self.front_friction = front
        self.rear_friction = rear
        return front, rear

    def _grip_scaled(self, gradient: float, coefficient: float, friction: float) -> float:
        """dF/dC scaled by the measured unused share of the grip, (1 - |F| / (mu Fz)) to the
        ``linear_stiffness_grip_exponent``: the linear-range stiffness is observable where
        the tire is linear; near its limit the force is set by mu and k, confounded with it,
        walked on any offset (a race car's 1.25 g corners)."""
        exponent = self._grip_exponent
        if exponent <= 0.0:
            return gradient
        unused = 1.0 - coefficient / friction
        return gradient * unused ** exponent if unused > 0.0 else 0.0

    def _project_stiffness_factors(self, front_k: float, rear_k: float,
                                   learning: bool) -> tuple[float, float]:
        """The linear-range stiffness factors k [-] after the sign law's step, projected onto
        their box; returned (and kept while learning; else the factors of before)."""
        if not learning:
            return self.front_stiffness_factor, self.rear_stiffness_factor
        lo, hi = self._factor_min, self._factor_max
        front_k = lo if front_k < lo else hi if front_k > hi else front_k
        rear_k = lo if rear_k < lo else hi if rear_k > hi else rear_k
        self.front_stiffness_factor = front_k
        self.rear_stiffness_factor = rear_k
        return front_k, rear_k
