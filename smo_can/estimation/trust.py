"""Trust bounds on the slip angle estimates and the road friction (beyond the paper).

Pure numerics, updated from what the observer knows; no I/O. The observer updates it once
at least ``UPDATE_PERIOD`` has passed (every second step of a 100 Hz drive, once a row at
50 Hz and slower, on the row's own sample, not on an interpolated substep; between updates
the last outputs stand): its time constants are 0.1 s and longer, so half the updates
cost the observer's step less and leave the coverage as it was (docs/decisions/0004,
'UPDATE_PERIOD').

**Bound.** The lateral velocity error e_v of the observer behaves like
``e_v' = -kappa e_v + d`` with d the unmodelled part of v_dot_m (bias, model and sensor
error) and kappa how hard the tire model pins v: ``(C_f + C_r) (1 - x)^2 / (m u)`` with
x the brush model's slip over the sliding slip on the more saturated axle (its tangent
stiffness falls as (1 - x)^2 and is 0 in a slide), plus a share for excitation (a
transient makes the parameters observable) and a floor. The bound on e_v follows the same
equation with ``d`` replaced by its envelope ``beta = VELOCITY_GROWTH + (ACCELERATION_GROWTH
+ GAIN_GROWTH |g|) |a_y| + RESIDUAL_GROWTH lambda |z| + YAW_OFFSET_GROWTH u max(0, |r_s| -
YAW_OFFSET_DEADBAND) + UNSHOWN_FRICTION_GROWTH sum dF/dmu (mu - c) / m`` (|z|
low-passed: the virtual measurement's residual, z settles at the bias error / lambda, is
direct evidence of an error; g the accelerometer gain error the observer has learned,
evidence of a gain error it has not yet learned in full; r_s the yaw drift check's baseline
of ``r - r_ref`` on near-straights, evidence of a yaw-rate or steering offset that nothing
takes out; the last term over the axles below a dry road's force, the model's force error
if the road's friction were only what the axles have carried lately: nothing has shown
more),
integrated by backward Euler. The angle bounds are
``COVERAGE_FACTOR e_v_bound / u + ANGLE_FLOOR`` (the yaw rate is measured, so rear and body
slip share the lateral velocity's error). Where the coverage and the width conflict the
bound covers (docs/decisions/0005-the-bound-covers-at-the-limit.md).

The constants were calibrated on the simulator's sedan drives with noise seed 2 (a grid over
them, keeping pooled coverage >= 93% and the fewest drives whose mean bound exceeds 2.5 x
their RMS error + 0.15 deg) and checked on seeds 1 and 3 and on the SUV drives
(``python tools/trust_benchmark.py --seed N``; README "Trust bounds and road friction").

**Road friction.** Identifiable only while an axle is demonstrably beyond its linear range:
its measured force F (from a_y and r_dot) is at most ``SECANT_DROP`` of what the learned
linear stiffness would give at the estimated slip angle, with the slip at least
``IDENTIFIABLE_SLIP``. Then the road's peak friction is the largest force coefficient
sqrt((F / Fz)^2 + (a_x / g)^2) either axle has shown over the last ``FRICTION_MEMORY`` seconds (a sliding tire
carries less than its peak, so the current value alone reads low). Otherwise NaN.
**Utilization** is given in the operating range: the more used axle's force coefficient
over the friction the road has shown while it is remembered, else over the adapted axle
friction held within the TOML's ``[initial_friction, dry_road_friction]`` (the start and the
prior), or over the coefficient
itself if larger: 0..1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from smo_can.estimation.bicycle import brush_gradients
from smo_can.estimation.compiled import mypyc_attr
from smo_can.estimation.vehicle import GRAVITY

_sqrt = math.sqrt
_GRAVITY_SQUARED = GRAVITY * GRAVITY

VELOCITY_GROWTH = 0.05
"""Constant part of the lateral velocity error's drive [m/s^2]."""
ACCELERATION_GROWTH = 0.06
"""Part of the error's drive per unit of |a_y| [-] (model error grows with the load)."""
RESIDUAL_GROWTH = 2.0
"""Weight [-] of the virtual measurement's residual lambda |z| [m/s^2] in the drive."""
GAIN_GROWTH = 1.0
"""Weight [-] in the drive of |the learned accelerometer gain error x a_y| [m/s^2]: a gain
error it has found (roll the TOML does not declare, a sensor off its calibration) is one it
has learned only in part so far; on low mu, where it does not learn, nothing shows it."""
YAW_OFFSET_DEADBAND = math.radians(0.3)
"""Near-straight yaw residual [rad/s] (0.3 deg/s) taken as clean: the simulator's 0.15 deg/s
gyro offset with its steering quantization and understeer error leave 0.06-0.24 deg/s on
every clean drive (seed 2)."""
YAW_OFFSET_GROWTH = 0.35
"""Weight [-] in the drive of u times the near-straight yaw residual beyond the deadband
[m/s^2]: a yaw-rate offset puts u times itself into v_dot_m (the bias learner takes most of
it while the speed holds), a steering offset biases the model's front slip."""
UNSHOWN_FRICTION_GROWTH = 0.25
"""Weight [-] in the drive of the axles' force error ``dF/dmu (mu - c)`` [N] / m, c the
largest force coefficient an axle has carried (fading over FRICTION_MEMORY): below a dry
road's force (``TrustVehicle.dry_force``) that is all the road has shown of its friction,
and an adapted friction above it is the sign law's guess, which the integrated bias error
walks where the model gives way (the slow J-turn on snow's build-up; docs/decisions/0004,
'UNSHOWN_FRICTION_GROWTH')."""
RESIDUAL_TIME = 0.5
"""Low-pass time constant [s] of |z|."""
PINNING_FLOOR = 1.0
"""Smallest decay rate [1/s] of the bound (a slide does not last forever)."""
EXCITATION_PINNING = 3.0
"""Extra decay rate [1/s] of the bound at full excitation (|low-passed v_dot_m| at the
observer's ``excitation_acceleration``)."""
COVERAGE_FACTOR = 3.0
"""Lateral velocity bound to angle bound factor [-] (the calibrated 95% multiplier)."""
ANGLE_FLOOR = math.radians(0.05)
"""Smallest angle bound [rad] (quantization, noise, the yaw rate's own error)."""
RESTART_VELOCITY_BOUND = 0.3
"""Lateral velocity bound [m/s] after a (re)start: the held state may be stale."""

SECANT_DROP = 0.5
"""An axle whose measured force is at most this share of its linear force at the estimated
slip is beyond its linear range: the friction is identifiable [-]."""
IDENTIFIABLE_SLIP = 0.02
"""Smallest slip angle [rad] at which an axle's friction is identifiable (below, the force
and slip estimates are too noisy to tell a secant drop)."""
FRICTION_MEMORY = 3.0
"""Time constant [s] over which the largest force coefficient seen is forgotten (and all of
it on a restart: after a stop or a dropout the road may be another)."""
LONGITUDINAL_TIME = 0.1
"""Low-pass time constant [s] of a_x in the force coefficient (as the measured axle forces':
a bump must not read as friction)."""
MAXIMUM_ANGLE_BOUND = math.pi / 2.0
"""Largest angle bound [rad]: beyond it the estimate says nothing."""
UPDATE_PERIOD = 0.015
"""Time [s] passed since the last update (``TrustEstimator.elapsed``) from which the
observer updates the trust estimator again: 0.02 s at 100 Hz (the step after the one
0.01 s short), every step at 50 Hz; a longer row's substeps update it once, on the last (the
row's own sample)."""


def _unshown_force(linear_stiffness: float, abs_slip: float, friction: float, force: float,
                   load: float, dry_force: float, carried: float) -> float:
    """The brush axle's force error [N] ``dF/dmu (mu - c)`` if the road's friction were only
    c, the larger of the force coefficient the axle carries and ``carried`` [-] (what the
    axles have carried lately), for an axle below ``dry_force`` [-] (else 0): linear-range
    stiffness [N/rad], |slip| [rad], adapted friction [-], measured force [N], axle load Fz
    [N]. ``dF/dmu`` is the observer's own (:func:`~smo_can.estimation.bicycle.brush_gradients`):
    0 in linear handling, Fz in a slide."""
    coefficient = abs(force) / load
    gap = friction - (carried if carried > coefficient else coefficient)
    if gap <= 0.0 or coefficient >= dry_force:
        return 0.0
    return gap * load * brush_gradients(linear_stiffness, friction * load, abs_slip)[0]


@mypyc_attr(serializable=True)
@dataclass(frozen=True, slots=True)
class TrustState:
    """What :class:`TrustEstimator` keeps between steps."""

    velocity_bound: float
    """Current bound on the lateral velocity error [m/s]."""
    residual: float
    """Low-passed |z| [m/s]."""
    peak_force_coefficient: float
    """Largest |F| / Fz seen while identifiable, fading over FRICTION_MEMORY [-]."""
    longitudinal_acceleration: float
    """Low-passed a_x [m/s^2]."""
    outputs: tuple[float, float, float, float]
    """The last (rear bound [rad], body bound [rad], road friction [-], utilization [-])."""
    elapsed: float = 0.0
    """Time [s] passed since the last update (not yet integrated)."""
    update_after: float = 0.0
    """Time passed [s] from which the next update is due."""
    carried_force_coefficient: float = 0.0
    """Largest |F| / Fz carried, fading over FRICTION_MEMORY [-]."""


@mypyc_attr(serializable=True)
@dataclass(frozen=True, slots=True)
class TrustVehicle:
    """What the trust estimator needs to know of the car and the observer's tuning."""

    mass: float
    """Vehicle mass [kg]."""
    front_load: float
    """Static front axle load Fz [N]."""
    rear_load: float
    """Static rear axle load Fz [N]."""
    minimum_friction: float
    """Smallest road friction coefficient reported [-]."""
    maximum_friction: float
    """Largest road friction coefficient reported [-]."""
    friction_prior: float
    """A dry road's friction coefficient [-]: the utilization's reference at most while none
    is identified (``dry_road_friction``)."""
    bandwidth: float
    """The virtual measurement's lambda [1/s]."""
    excitation_acceleration: float
    """|low-passed v_dot_m| [m/s^2] of full excitation (0: always full)."""
    friction_start: float = 0.0
    """The friction coefficient [-] the observer's adaptation starts from
    (``initial_friction``): the utilization's reference at least while none is identified
    (0: no such floor)."""
    dry_force: float = 0.0
    """Axle force coefficient |F| / Fz [-] from which the road has shown a dry road's grip
    (the observer's ``linear_margin_onset_force``): below it an adapted friction above the
    force carried is unshown and widens the bound (UNSHOWN_FRICTION_GROWTH); 0: never."""


@mypyc_attr(serializable=True)
class TrustEstimator:
    """Bounds on rear / body slip and the road friction, from the observer's quantities."""

    __slots__ = (
        "_bandwidth",
        "_dry_force",
        "_excitation_scale",
        "_friction_range",
        "_front_load",
        "_mass",
        "_prior",
        "_rear_load",
        "_start",
        "body_slip_angle_bound",
        "carried_force_coefficient",
        "elapsed",
        "friction_utilization",
        "longitudinal_acceleration",
        "peak_force_coefficient",
        "rear_slip_angle_bound",
        "residual",
        "road_friction",
        "update_after",
        "vehicle",
        "velocity_bound",
    )

    def __init__(self, vehicle: TrustVehicle) -> None:
        self.vehicle = vehicle
        # the hot path reads plain attributes
        self._mass = vehicle.mass
        self._front_load = vehicle.front_load
        self._rear_load = vehicle.rear_load
        self._friction_range = (vehicle.minimum_friction, vehicle.maximum_friction)
        self._prior = vehicle.friction_prior
        self._start = vehicle.friction_start
        self._bandwidth = vehicle.bandwidth
        self._dry_force = vehicle.dry_force
        self._excitation_scale = (1.0 / vehicle.excitation_acceleration
                                  if vehicle.excitation_acceleration > 0.0 else 0.0)
        self.reset()

    def reset(self) -> None:
        """Start as after a (re)start: a stale state, nothing identified."""
        self.velocity_bound = RESTART_VELOCITY_BOUND
        self.elapsed = 0.0
        """Time [s] passed since the last update, not yet integrated (the observer adds each
        step's dt and passes it as :meth:`update`'s ``dt`` from :attr:`update_after` on)."""
        self.update_after = 0.0
        """Time passed [s] from which the next update is due: UPDATE_PERIOD, or 0 after a
        (re)start (its first step updates: the outputs at once)."""
        self.residual = 0.0
        self.peak_force_coefficient = 0.0
        self.carried_force_coefficient = 0.0
        """Largest |F| / Fz either axle has carried, fading over FRICTION_MEMORY [-]: the
        least friction the road has shown."""
        self.longitudinal_acceleration = 0.0
        self.rear_slip_angle_bound = math.nan
        """Half-width [rad] of the 95% band around the rear slip angle."""
        self.body_slip_angle_bound = math.nan
        """Half-width [rad] of the 95% band around the body slip angle."""
        self.road_friction = math.nan
        """Peak road friction coefficient [-] while identifiable, else NaN."""
        self.friction_utilization = math.nan
        """Share of the available friction in use [-]."""

    def restart(self, longitudinal_acceleration: float) -> None:
        """The observer (re)enters its operating range from a held state (a start, a stop, a
        dropout, a fault): its error is not known, the road may be another."""
        if self.velocity_bound < RESTART_VELOCITY_BOUND:
            self.velocity_bound = RESTART_VELOCITY_BOUND
        self.peak_force_coefficient = 0.0
        self.carried_force_coefficient = 0.0
        self.longitudinal_acceleration = longitudinal_acceleration
        self.elapsed = 0.0  # (time before the restart is not integrated)
        self.update_after = 0.0  # the outputs at once

    def snapshot(self) -> TrustState:
        """The state as a frozen record."""
        return TrustState(self.velocity_bound, self.residual, self.peak_force_coefficient,
                          self.longitudinal_acceleration, self.outputs(), self.elapsed,
                          self.update_after, self.carried_force_coefficient)

    def outputs(self) -> tuple[float, float, float, float]:
        """(rear_slip_angle_bound [rad], body_slip_angle_bound [rad], road_friction [-],
        friction_utilization [-]) after the last update."""
        return (self.rear_slip_angle_bound, self.body_slip_angle_bound, self.road_friction,
                self.friction_utilization)

    def restore(self, state: TrustState) -> None:
        """Continue from ``state``."""
        self.velocity_bound = state.velocity_bound
        self.residual = state.residual
        self.peak_force_coefficient = state.peak_force_coefficient
        self.carried_force_coefficient = state.carried_force_coefficient
        self.longitudinal_acceleration = state.longitudinal_acceleration
        self.elapsed = state.elapsed
        self.update_after = state.update_after
        (self.rear_slip_angle_bound, self.body_slip_angle_bound, self.road_friction,
         self.friction_utilization) = state.outputs

    def update(
        self, dt: float, *, speed: float,
        front_linear_stiffness: float, rear_linear_stiffness: float,
        front_abs_slip: float, rear_abs_slip: float,
        front_friction: float, rear_friction: float,
        front_force: float, rear_force: float,
        longitudinal_acceleration: float, lateral_acceleration: float,
        virtual_error: float, excitation_derivative: float, straight_yaw_residual: float = 0.0,
        accelerometer_gain_error: float = 0.0,
    ) -> tuple[float, float, float, float]:
        """Advance by ``dt`` [s] (the time passed since the last update; resets
        :attr:`elapsed`; the next is due after UPDATE_PERIOD) and return :meth:`outputs`.

        Speed [m/s], learned linear-range axle stiffnesses k C0 [N/rad], slip angle
        magnitudes |alpha| [rad] (the observer has both at hand: the hot path), adapted axle
        friction coefficients [-], measured axle forces [N], accelerations [m/s^2], z [m/s],
        low-passed v_dot_m [m/s^2], the near-straight yaw residual [rad/s]
        (:meth:`~smo_can.estimation.yaw_drift.YawRateDriftCheck.seen_offset`), the
        accelerometer gain error the observer has learned [-]. A speed below
        1 m/s counts as 1 m/s (the observer runs above its minimum speed; a long row's
        interpolation may start lower).
        """
        self.elapsed = 0.0
        self.update_after = UPDATE_PERIOD
        if speed < 1.0:
            speed = 1.0
        pinning = self._pinning(speed, front_linear_stiffness * front_abs_slip / (
            3.0 * front_friction * self._front_load), rear_linear_stiffness * rear_abs_slip / (
            3.0 * rear_friction * self._rear_load), front_linear_stiffness + rear_linear_stiffness,
            excitation_derivative)
        residual = self.residual
        residual += dt / (RESIDUAL_TIME + dt) * (abs(virtual_error) - residual)
        self.residual = residual
        load = ACCELERATION_GROWTH + GAIN_GROWTH * abs(accelerometer_gain_error)
        drive = (VELOCITY_GROWTH + load * abs(lateral_acceleration)
                 + RESIDUAL_GROWTH * self._bandwidth * residual)
        offset = abs(straight_yaw_residual) - YAW_OFFSET_DEADBAND
        if offset > 0.0:  # (an offset seen on the straights: u times it enters v_dot_m)
            drive += YAW_OFFSET_GROWTH * speed * offset
        dry = self._dry_force
        if dry > 0.0:  # (the friction the road has not shown)
            carried = self._carried(dt, front_force, rear_force)
            drive += UNSHOWN_FRICTION_GROWTH * (
                _unshown_force(front_linear_stiffness, front_abs_slip, front_friction,
                               front_force, self._front_load, dry, carried)
                + _unshown_force(rear_linear_stiffness, rear_abs_slip, rear_friction,
                                 rear_force, self._rear_load, dry, carried)) / self._mass
        bound = (self.velocity_bound + dt * drive) / (1.0 + dt * pinning)
        self.velocity_bound = bound
        angle = COVERAGE_FACTOR * bound / speed + ANGLE_FLOOR
        if angle > MAXIMUM_ANGLE_BOUND:
            angle = MAXIMUM_ANGLE_BOUND
        self.rear_slip_angle_bound = angle
        self.body_slip_angle_bound = angle
        # Friction: identifiable where an axle's secant has dropped well below its linear
        # value; the coefficient combines the lateral force with a_x / g (a braking or driven
        # tire carries less laterally: the friction ellipse).
        filtered = self.longitudinal_acceleration
        filtered += dt / (LONGITUDINAL_TIME + dt) * (longitudinal_acceleration - filtered)
        self.longitudinal_acceleration = filtered
        along = filtered * filtered / _GRAVITY_SQUARED
        front_coefficient = front_force / self._front_load
        rear_coefficient = rear_force / self._rear_load
        front_coefficient = _sqrt(front_coefficient * front_coefficient + along)
        rear_coefficient = _sqrt(rear_coefficient * rear_coefficient + along)
        identifiable = (
            front_abs_slip >= IDENTIFIABLE_SLIP
            and abs(front_force) <= SECANT_DROP * front_linear_stiffness * front_abs_slip
        ) or (
            rear_abs_slip >= IDENTIFIABLE_SLIP
            and abs(rear_force) <= SECANT_DROP * rear_linear_stiffness * rear_abs_slip
        )
        peak = self._road_friction(dt, front_coefficient, rear_coefficient, identifiable)
        if identifiable:
            front_friction = rear_friction = peak
        utilization = self._utilization(front_coefficient, rear_coefficient, front_friction,
                                        rear_friction, identifiable)
        self.friction_utilization = utilization
        return (angle, angle, self.road_friction, utilization)

    def _carried(self, dt: float, front_force: float, rear_force: float) -> float:
        """The largest force coefficient |F| / Fz [-] either axle has carried, fading over
        FRICTION_MEMORY (sets :attr:`carried_force_coefficient`): the road has shown at
        least that much friction."""
        carried = self.carried_force_coefficient
        carried -= dt / (FRICTION_MEMORY + dt) * carried
        front = abs(front_force) / self._front_load
        rear = abs(rear_force) / self._rear_load
        if front > carried:
            carried = front
        if rear > carried:
            carried = rear
        self.carried_force_coefficient = carried
        return carried

    def _pinning(self, speed: float, front_ratio: float, rear_ratio: float,
                 linear_stiffness: float, excitation_derivative: float) -> float:
        """How hard [1/s] the tire model pins v: the more saturated axle's tangent stiffness
        ``(C_f + C_r) (1 - x)^2 / (m u)`` (x: its brush slip over the sliding slip, the
        ratios given), plus the excitation's share and the floor."""
        ratio = front_ratio if front_ratio > rear_ratio else rear_ratio
        tangent = 0.0 if ratio >= 1.0 else (1.0 - ratio) * (1.0 - ratio)
        excitation = 1.0
        if self._excitation_scale > 0.0:
            excitation = abs(excitation_derivative) * self._excitation_scale
            if excitation > 1.0:
                excitation = 1.0
        return (linear_stiffness * tangent / (self._mass * speed)
                + PINNING_FLOOR + EXCITATION_PINNING * excitation)

    def _road_friction(self, dt: float, front_coefficient: float, rear_coefficient: float,
                       identifiable: bool) -> float:
        """The remembered peak force coefficient [-] (fading over FRICTION_MEMORY), raised by
        the more used axle's while the friction is identifiable; sets :attr:`road_friction`
        (within the reported range while identifiable, else NaN)."""
        peak = self.peak_force_coefficient * (1.0 - dt / (FRICTION_MEMORY + dt))
        if identifiable:
            coefficient = front_coefficient if front_coefficient > rear_coefficient else (
                rear_coefficient)
            if coefficient > peak:
                peak = coefficient
            lowest, highest = self._friction_range
            self.road_friction = lowest if peak < lowest else highest if peak > highest else peak
        else:
            self.road_friction = math.nan
        self.peak_force_coefficient = peak
        return peak

    def _utilization(self, front_coefficient: float, rear_coefficient: float,
                     front_friction: float, rear_friction: float, identifiable: bool) -> float:
        """The more used axle's force coefficient over its friction [0..1]: the road's peak
        while identifiable (the frictions given are then that peak), else the adapted axle
        friction within [the observer's start, the prior] (the adapted one is lifted far
        above the force in linear dry handling, and an offset can walk it down there), or the
        force in use if more (the road offers at least what it carries). Not against the
        remembered peak once the slide is over: it decays toward 0, and the utilization of a
        straight after a slide read 1.0."""
        if not identifiable:
            start = self._start
            if front_friction < start:
                front_friction = start
            if rear_friction < start:
                rear_friction = start
            prior = self._prior
            if front_friction > prior:
                front_friction = prior
            if rear_friction > prior:
                rear_friction = prior
        front_use = front_coefficient / front_friction if front_coefficient < front_friction else 1.0
        rear_use = rear_coefficient / rear_friction if rear_coefficient < rear_friction else 1.0
        return front_use if front_use > rear_use else rear_use
