"""What every estimator shares: input checks, bias removal, low speed, validity.

Subclasses implement :meth:`EstimatorBase._advance` (one step in the
operating range) and :meth:`EstimatorBase._reset_state`; one that keeps state of its own
also :meth:`EstimatorBase._own_state` / :meth:`EstimatorBase._restore_own` (for
:meth:`EstimatorBase.snapshot` / :meth:`EstimatorBase.restore`), and one that learns more
than the bank estimator's bias ``_learned_values`` / ``learned_bounds`` / ``_set_learned``
(for :meth:`EstimatorBase.learned` / :meth:`EstimatorBase.restore_learned`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from smo_can.estimation.bank import BankBiasEstimator
from smo_can.estimation.bicycle import build_estimate
from smo_can.estimation.compiled import mypyc_attr
from smo_can.estimation.plausibility import InputPlausibility
from smo_can.estimation.records import Estimate, SensorSample
from smo_can.estimation.sensor_watch import SensorWatch
from smo_can.estimation.state import (
    STATE_VERSION,
    EstimatorState,
    KinematicState,
    LearnedState,
    SlidingModeState,
    StateRejected,
    check_identity,
    check_values,
    normalized_values,
    tuning_fingerprint,
    vehicle_fingerprint,
)
from smo_can.estimation.vehicle import GRAVITY, VehicleConfig
from smo_can.estimation.yaw_drift import YawRateDriftCheck
from smo_can.estimation.yaw_offset import YawRateOffsetEstimator

_isfinite = math.isfinite  # one global load instead of two (the per-tick checks)

MAXIMUM_STEP = 0.25
"""Longest dt [s] integrated, in substeps (a 10 Hz drive with its timestamp jitter, down to
4 Hz); a longer gap is a dropout: the estimate goes on from the held state as on re-entering
the operating range, invalid until it has settled (GAP_RECOVERY_TIME)."""

INTEGRATION_STEP = 0.0125
"""Longest step [s] of the estimator's own update. A longer dt (a 50, 20 or 10 Hz drive)
is split into equal substeps with the inputs interpolated from the previous sample, so the
sliding mode's discrete chattering (gamma dt of nominal stiffness per step) does not grow
with the sample period (docs/decisions/0004, 'INTEGRATION_STEP')."""

YAW_ACCELERATION_FILTER_TIME = 0.02
"""Low-pass time constant [s] of the yaw acceleration for the accelerometer's lever arm
(short: the integrated correction is x (r - r0) whatever the noise, a lag is what costs;
docs/decisions/0004, 'YAW_ACCELERATION_FILTER_TIME')."""

DEGRADED_YAW_RATE = 2.5
"""[rad/s] largest |yaw rate| propagated without the steering angle (a spin is beyond)."""
DEGRADED_LATERAL_ACCELERATION = 15.0
"""[m/s^2] largest |a_y| propagated without the steering angle (1.5 g)."""
DEGRADED_SPEED = 100.0
"""[m/s] largest speed propagated without the steering angle."""
DEGRADED_TIME = 3.0
"""[s] longest propagation without the steering angle: the learned bias's error, integrated
(0.1 m/s^2 over 3 s: 0.3 m/s), grows past what the observer corrects at once; after it the
estimate holds, and restarts when the steering returns."""
DRIFT_UTILIZATION = 0.5
"""Share [-] of the road friction (of the last estimate) that |a_y| may use in a sample of
the yaw-rate drift check: the steady-state relation it checks holds for linear tyres only
(braking does not count: on a straight it leaves the relation as it is)."""
GAP_RECOVERY_TIME = 0.5
"""After a dropout the estimate is invalid until it has run this long [s] in uninterrupted
linear handling, where the model pins the lateral velocity again (about four time constants
m u / (c_f + c_r) ~ 0.14 s at 20 m/s; see :meth:`EstimatorBase._handling_is_linear`). The
default rule (:meth:`EstimatorBase._recovery_left`); the SMO with saturating tires counts
its tire model's pull on v instead (docs/validity.md)."""
STEERING_ONLY = ("steering_wheel_angle",)
"""The faulted inputs of an implausible steering angle alone (a degraded stretch)."""

MAXIMUM_SLIP_ANGLE = math.radians(30.0)
"""An estimate whose body or rear slip angle [rad] is beyond this is never valid: road tires
reach their peak force by ~10 deg and a car kept on the road stays well inside it; beyond it
the estimate is more likely an input's fault than a drift (docs/decisions/0004,
'MAXIMUM_SLIP_ANGLE')."""
SPEED_HYSTERESIS = 0.5
"""Extra speed [m/s] above ``minimum_speed`` needed to become valid again."""

NO_TRUST = (math.nan, math.nan, math.nan, math.nan)
"""The trust outputs of an estimator that computes none of them (and below the operating
speed): see :attr:`EstimatorBase._trust_outputs`."""


@mypyc_attr(serializable=True)
class EstimatorBase:
    """Template for the estimators: bias, low-speed hold and validity in one place."""

    name = "base"

    __slots__ = (
        "_accelerometer_x",
        "_active",
        "_bias_handed_over",
        "_bias_stand_in",
        "_corrects_mounting",
        "_decay_time",
        "_degraded",
        "_degraded_time",
        "_fingerprints",
        "_held_time",
        "_interrupted",
        "_last",
        "_previous_sample",
        "_previous_yaw_rate",
        "_recovering",
        "_roll_pickup",
        "_slip_limit",
        "_steering_ratio",
        "_trust_outputs",
        "_yaw_acceleration",
        "bank",
        "bias_correction",
        "config",
        "front_cornering_stiffness",
        "lateral_velocity",
        "minimum_speed",
        "plausibility",
        "rear_cornering_stiffness",
        "sensor_watch",
        "vehicle",
        "virtual_lateral_velocity",
        "yaw_drift",
        "yaw_offset",
        "yaw_rate"
    )

    lateral_velocity: float
    """Estimated lateral velocity [m/s]."""
    yaw_rate: float
    """Estimated yaw rate [rad/s]."""
    front_cornering_stiffness: float
    """Front axle cornering stiffness in use [N/rad]."""
    rear_cornering_stiffness: float
    """Rear axle cornering stiffness in use [N/rad]."""
    virtual_lateral_velocity: float
    """Virtual measurement [m/s] (the lateral velocity where an estimator has none)."""
    bias_correction: float
    """Residual bias [m/s^2] an estimator learns on top of the bank estimator's (0 here)."""
    _recovering: float
    _interrupted: bool
    _degraded: bool
    """The last steps propagated v without the steering angle (:meth:`_propagate`)."""
    _degraded_time: float
    """[s] propagated so since the last full sample."""
    _held_time: float
    """[s] of the steps held since the last full sample (their time passed all the same)."""
    _active: bool
    _last: Estimate | None
    _previous_sample: SensorSample | None
    _previous_yaw_rate: float | None
    _yaw_acceleration: float
    _trust_outputs: tuple[float, float, float, float]
    """(rear_slip_angle_bound [rad], body_slip_angle_bound [rad], road_friction [-],
    friction_utilization [-]) reported in the operating range: NO_TRUST unless a subclass
    that computes them sets them (an attribute, not a method: the hot path)."""

    def __init__(self, config: VehicleConfig) -> None:
        self.config = config
        self.vehicle = config.vehicle
        self.minimum_speed = config.observer.minimum_speed
        self._decay_time = config.observer.low_speed_decay_time
        self._steering_ratio = config.vehicle.steering_ratio
        self._roll_pickup = config.vehicle.roll_pickup
        self._accelerometer_x = config.vehicle.accelerometer_x
        self._corrects_mounting = self._roll_pickup != 0.0 or self._accelerometer_x != 0.0
        """a_y is corrected for the accelerometer's roll pick-up or position (_at_the_cg)."""
        self.bank = BankBiasEstimator(config.vehicle, config.bank_estimator, self.minimum_speed)
        self.plausibility = InputPlausibility()
        """Replaces physically impossible input values (spikes) by the last accepted ones."""
        self.sensor_watch = SensorWatch(config.vehicle)
        """Faults an input whose value stays while the others say the car moves."""
        self._slip_limit = math.tan(MAXIMUM_SLIP_ANGLE)
        self.yaw_offset = YawRateOffsetEstimator(
            config.observer.standstill_yaw_rate_offset_limit,
            config.observer.standstill_learning_time, config.vehicle.wheelbase)
        """Learns the yaw-rate sensor's offset at standstill; subtracted from every sample."""
        self.yaw_drift = YawRateDriftCheck(config.vehicle.wheelbase,
                                           config.vehicle.understeer_gradient,
                                           config.vehicle.steering_ratio)
        """Faults a yaw rate that walks away from steering and a_y on near-straights."""
        self._fingerprints: tuple[str, str] | None = None
        self.reset()  # sets the state declared on the class

    def reset(self) -> None:
        """Straight driving, nominal stiffness, no bias: as constructed."""
        self.lateral_velocity = 0.0
        self.yaw_rate = 0.0
        self.front_cornering_stiffness = self.vehicle.front_cornering_stiffness
        self.rear_cornering_stiffness = self.vehicle.rear_cornering_stiffness
        self.virtual_lateral_velocity = 0.0
        self.bias_correction = 0.0
        self._bias_handed_over = 0.0
        self._bias_stand_in = True
        self._recovering = 0.0
        self._interrupted = False
        self._degraded = False
        self._degraded_time = 0.0
        self._held_time = 0.0
        self._active = False
        self._last = None
        self._previous_sample = None
        self._previous_yaw_rate = None
        self._yaw_acceleration = 0.0
        self._trust_outputs = NO_TRUST
        self.bank.reset()
        self.plausibility.reset()
        # as constructed (its reset() keeps a sensor's resolution and noise across a gap),
        # the same object (the tick holds it)
        self.sensor_watch.restore(SensorWatch(self.vehicle).snapshot())
        self.yaw_drift.reset()
        self.yaw_offset.reset()
        self._reset_state()

    def _reset_state(self) -> None:
        """Reset the subclass's own state."""

    # state ----------------------------------------------------------------------------------
    def _vehicle_and_tuning(self) -> tuple[str, str]:
        fingerprints = self._fingerprints
        if fingerprints is None:
            fingerprints = (vehicle_fingerprint(self.vehicle), tuning_fingerprint(self.config))
            self._fingerprints = fingerprints
        return fingerprints

    def snapshot(self) -> EstimatorState:
        """The whole state as a frozen record: :meth:`restore` continues from it bit for bit."""
        vehicle, tuning = self._vehicle_and_tuning()
        previous = self._previous_sample
        return EstimatorState(
            version=STATE_VERSION, estimator=self.name, vehicle=vehicle,
            vehicle_name=self.config.name, tuning=tuning,
            lateral_velocity=self.lateral_velocity, yaw_rate=self.yaw_rate,
            front_cornering_stiffness=self.front_cornering_stiffness,
            rear_cornering_stiffness=self.rear_cornering_stiffness,
            virtual_lateral_velocity=self.virtual_lateral_velocity,
            bias_correction=self.bias_correction, recovering=self._recovering,
            active=self._active, last=self._last,
            previous_sample=None if previous is None else (
                previous.steering_wheel_angle, previous.yaw_rate, previous.lateral_acceleration,
                previous.longitudinal_acceleration, previous.vehicle_speed),
            previous_yaw_rate=self._previous_yaw_rate, yaw_acceleration=self._yaw_acceleration,
            bank=self.bank.snapshot(), plausibility=self.plausibility.snapshot(),
            own=self._own_state(), interrupted=self._interrupted,
            bias_handed_over=self._bias_handed_over, bias_stand_in=self._bias_stand_in,
            yaw_rate_offset=self.yaw_offset.snapshot(), sensor_watch=self.sensor_watch.snapshot(),
            yaw_drift=self.yaw_drift.snapshot(), degraded=self._degraded,
            degraded_time=self._degraded_time, held_time=self._held_time,
        )

    def restore(self, state: EstimatorState) -> None:
        """Continue from ``state`` (a :meth:`snapshot` of an estimator of this vehicle).

        Raises :class:`StateRejected` for another version, estimator or vehicle. Another
        tuning of the same vehicle is taken: the whole state is restored and the learned
        parameters are clamped into this tuning's bounds (:meth:`learned_bounds`).
        """
        check_identity(state.version, state.estimator, state.vehicle, self.learned())
        self.lateral_velocity = state.lateral_velocity
        self.yaw_rate = state.yaw_rate
        self.front_cornering_stiffness = state.front_cornering_stiffness
        self.rear_cornering_stiffness = state.rear_cornering_stiffness
        self.virtual_lateral_velocity = state.virtual_lateral_velocity
        self.bias_correction = state.bias_correction
        self._recovering = state.recovering
        self._interrupted = state.interrupted
        self._degraded = state.degraded
        self._degraded_time = state.degraded_time
        self._held_time = state.held_time
        self._bias_handed_over = state.bias_handed_over
        self._bias_stand_in = state.bias_stand_in
        self._active = state.active
        self._last = state.last
        previous = state.previous_sample
        self._previous_sample = None if previous is None else SensorSample(*previous)
        self._previous_yaw_rate = state.previous_yaw_rate
        self._yaw_acceleration = state.yaw_acceleration
        self.bank.restore(state.bank)
        self.plausibility.restore(state.plausibility)
        self.yaw_offset.restore(state.yaw_rate_offset)
        self.sensor_watch.restore(state.sensor_watch)
        self.yaw_drift.restore(state.yaw_drift)
        self._restore_own(state.own)
        bounds = self.learned_bounds()
        outside = {name: min(max(value, bounds[name][0]), bounds[name][1])
                   for name, value in self._learned_values().items()
                   if not bounds[name][0] <= value <= bounds[name][1]}
        if outside:
            self._set_learned(outside)

    def _own_state(self) -> SlidingModeState | KinematicState | None:
        """The subclass's own state (None: it has none)."""
        return None

    def _restore_own(self, own: SlidingModeState | KinematicState | None) -> None:
        """Continue from the subclass's own state."""
        if own is not None:
            raise StateRejected(f"the {self.name} estimator keeps no {type(own).__name__}")

    def learned(self) -> LearnedState:
        """What the estimator has learned about the car and the road (what a restart keeps)."""
        vehicle, tuning = self._vehicle_and_tuning()
        return LearnedState(version=STATE_VERSION, estimator=self.name, vehicle=vehicle,
                            vehicle_name=self.config.name, tuning=tuning,
                            values=tuple(self._learned_values().items()))

    def learned_bounds(self) -> dict[str, tuple[float, float]]:
        """The range of each learned value under this tuning (what it is clamped to)."""
        limit = self.config.bank_estimator.maximum_bias
        offset = self.yaw_offset.limit
        return {"bank_bias": (-limit, limit), "yaw_rate_offset": (-offset, offset)}

    def _learned_values(self) -> dict[str, float]:
        """The learned values by name, SI, in :meth:`learned_bounds` order."""
        return {"bank_bias": self.bank.bias, "yaw_rate_offset": self.yaw_offset.offset}

    def _set_learned(self, values: Mapping[str, float]) -> None:
        """Set learned values (any of :meth:`learned_bounds`' names)."""
        if "bank_bias" in values:
            self.bank.restore_bias(values["bank_bias"])
        if "yaw_rate_offset" in values:
            self.yaw_offset.restore_offset(values["yaw_rate_offset"])

    def restore_learned(self, state: LearnedState) -> None:
        """Start from learned parameters (a restart; everything else as after :meth:`reset`).

        Raises :class:`StateRejected` for another version, estimator or vehicle, or unless
        the values are exactly this estimator's, finite and within :meth:`learned_bounds`
        (but a yaw-rate offset within its physical range: clamped into them, and taken as 0
        from a state without one; one beyond that range, 1e308, refuses the state:
        :func:`smo_can.estimation.state.normalized_values`).
        """
        check_identity(state.version, state.estimator, state.vehicle, self.learned())
        bounds = self.learned_bounds()
        values = normalized_values(state.as_dict(), bounds)
        check_values(values, bounds)
        self.reset()  # (after the checks: a refused state leaves the estimator as it was)
        self._set_learned(values)  # type: ignore[arg-type]  # (numbers: checked)
        # a restored residual bias holds what the restored bank bias did not: not a stand-in
        self._bias_stand_in = self.bias_correction == 0.0 and self.bank.first_learning

    def _enter_operating_range(self, sample: SensorSample) -> None:
        """Called on the first step at or above the operating speed."""

    def _substepping(self, dt: float, substeps: int) -> None:
        """Called before a long row of ``dt`` [s] is advanced in ``substeps`` equal substeps."""

    def _recovery_left(self, dt: float) -> float:
        """What is left of the recovery after a restart, one step of ``dt`` [s] later: it
        counts down only through uninterrupted linear handling (0: valid again)."""
        left = self._recovering - dt
        return left if self._handling_is_linear() else GAP_RECOVERY_TIME

    def _handling_is_linear(self) -> bool:
        """True when the car handles in its tires' linear range (no sign of saturation)."""
        return True

    def _advance(
        self, sample: SensorSample, road_wheel_angle: float, bias: float, dt: float
    ) -> None:
        """One step in the operating range (speed >= minimum, finite input)."""
        raise NotImplementedError

    def step(self, sample: SensorSample, dt: float) -> Estimate:
        """Advance by ``dt`` [s] with one sensor sample; return the estimate.

        The stages in order: a sample not whole (:meth:`_step_incomplete`), the plausibility
        checks (:meth:`_step_faulted`), a stuck input (:class:`SensorWatch`), a gap
        (:meth:`_restart_after_gap`), the accelerometer's mounting correction
        (:meth:`_at_the_cg`), the yaw-rate offset and drift checks (:meth:`_yaw_rate_checked`),
        the bank bias (:meth:`_bank_bias`), the advance and the validity
        (:meth:`_estimate_from`).
        """
        # one sum for the common case (inline: the hot path); only a sum that overflowed needs
        # the values one by one
        if not (_isfinite(sample.steering_wheel_angle + sample.yaw_rate
                          + sample.lateral_acceleration + sample.longitudinal_acceleration
                          + sample.vehicle_speed + dt)
                or (sample.is_finite() and _isfinite(dt))) or dt <= 0.0:
            return self._step_incomplete(sample, dt)
        span = dt  # since the last full sample (the plausibility's rates, a gap's length)
        if self._held_time or self._degraded:
            span = self._resume(dt)
        # A spike (an impossible change) is replaced by the last accepted value: the
        # estimate goes on from plausible inputs and is flagged invalid for this tick only.
        plausibility = self.plausibility
        sample = plausibility.check(sample, span)
        plausible = not plausibility.implausible
        if plausibility.faulted or not plausibility.consistent(sample):
            return self._step_faulted(sample, span)
        if self._degraded_time:  # a full sample ends a degraded stretch
            self._degraded_time = 0.0
        watch = self.sensor_watch
        if span > MAXIMUM_STEP:  # what the inputs did in the gap is unknown
            watch.reset()
            self.yaw_drift.interrupt()
        if watch.update(sample, dt) is not None:
            # a value frozen while the car moves (a dead sensor behind a gateway): as for a
            # stale one, hold (invalid, InputFault on the bus) and restart once it moves
            self._interrupted = True
            return self._hold_invalid()
        gap = span > MAXIMUM_STEP or self._interrupted
        self._interrupted = False
        if gap:
            dt = self._restart_after_gap()
            plausible = False
        if self._corrects_mounting:
            sample = self._at_the_cg(sample, dt)
        checked = self._yaw_rate_checked(sample, dt)
        if checked is None:
            return self._hold_invalid()
        sample = checked
        road_wheel_angle = sample.steering_wheel_angle / self._steering_ratio
        bank_bias = self._bank_bias(sample, dt)
        return self._estimate_from(sample, road_wheel_angle, bank_bias, dt, plausible)

    def _step_incomplete(self, sample: SensorSample, dt: float) -> Estimate:
        """The estimate after a sample with a value lost (NaN, infinite) or a ``dt`` [s] that
        is not positive (or not finite): the last one again if no time passed (a repeated
        timestamp: nothing to integrate), the degraded propagation if only the steering angle
        is lost (:meth:`_propagate`), the held one (invalid) otherwise, restarting after it.

        Nothing is known of what the car did meanwhile (a drive CSV's NaN rows, a stale
        input): the restart is the one after a gap in time, the time held counts for it.
        """
        if dt == 0.0 and self._last is not None and sample.is_finite():
            return self._last
        propagated = self._propagate(sample, dt)
        if propagated is not None:  # only the steering angle lost: degraded
            return propagated
        self.yaw_offset.skip()  # the car may move unseen: a standstill ends
        self._interrupted = True
        self._degraded = False
        if dt > 0.0 and _isfinite(dt):
            self._held_time += dt
        return self._hold_invalid()

    def _resume(self, dt: float) -> float:
        """The span [s] since the last full sample, ``dt`` [s] included, after held steps
        (their time passed all the same) or degraded ones (the steering is back: the
        observer goes on from the propagated state; the last accepted steering angle is of
        before the fault, so the plausibility checks start over)."""
        span = dt
        if self._held_time:
            span += self._held_time
            self._held_time = 0.0
        if self._degraded:
            self._degraded = False
            self._degraded_time = 0.0
            self.plausibility.reset()
        return span

    def _step_faulted(self, sample: SensorSample, span: float) -> Estimate:
        """The estimate after a sample the plausibility checks fault (``sample`` as they
        returned it, ``span`` [s] since the last full sample): an input implausible for
        longer than a spike, or a_y and u r disagreeing beyond a spin (one of them is wrong,
        which one is unknown).

        The steering angle alone implausible (the others consistent) is degraded as when it
        is lost (:meth:`_propagate`), the plausibility check going on to say when it is back;
        anything else is held (invalid) as a stale sensor is, rather than integrated, with a
        restart after it.
        """
        plausibility = self.plausibility
        if plausibility.faulted and plausibility.faulted_inputs() == STEERING_ONLY and (
                plausibility.consistent(sample)):
            propagated = self._propagate(
                SensorSample(math.nan, sample.yaw_rate, sample.lateral_acceleration,
                             sample.longitudinal_acceleration, sample.vehicle_speed), span)
            if propagated is not None:
                self._degraded = False  # (no plausibility reset when it is back)
                return propagated
        self._interrupted = True
        return self._hold_invalid()

    def _restart_after_gap(self) -> float:
        """Start over from the held state after lost frames (a logger dropout, a silent bus)
        or a held fault; returns the dt [s] of this tick's step (INTEGRATION_STEP).

        Nothing is known about the gap: as on re-entering the operating range (z = 0,
        measured yaw rate), invalid until it has settled (GAP_RECOVERY_TIME) if the state
        may be stale. Integrating stale inputs across the gap would put its whole v_dot
        error into the estimate, and the mounting correction's r_dot its whole yaw-rate
        change into one step's r_dot: both start over.
        """
        if self._active:
            self._recovering = GAP_RECOVERY_TIME
        self._active = False
        previous = self._previous_sample
        self.yaw_offset.interrupt(None if previous is None else previous.vehicle_speed)
        self._previous_sample = None
        self._previous_yaw_rate = None
        self._yaw_acceleration = 0.0
        return INTEGRATION_STEP

    def _yaw_rate_checked(self, sample: SensorSample, dt: float) -> SensorSample | None:
        """The sample with the yaw-rate sensor's offset [rad/s] out of its yaw rate (for all
        that follows), or None when the yaw rate drifts: one step of ``dt`` [s].

        Below the operating speed (a standstill is below it) the offset is learned first
        (:class:`YawRateOffsetEstimator`). At the operating speed, a yaw rate that walks away
        from what steering and a_y say on a near-straight (:class:`YawRateDriftCheck`; its
        samples count while |a_y| stays within DRIFT_UTILIZATION of the friction) is faulted
        as a stuck input is (InputFault), the estimate held until it is back.
        """
        speed = sample.vehicle_speed
        minimum_speed = self.minimum_speed
        yaw_offset = self.yaw_offset
        if speed < minimum_speed:
            previous = self._previous_sample
            yaw_offset.update(sample.yaw_rate, speed,
                              sample.steering_wheel_angle / self._steering_ratio, dt,
                              None if previous is None else previous.vehicle_speed)
        if yaw_offset.offset != 0.0:
            sample = SensorSample(
                sample.steering_wheel_angle, sample.yaw_rate - yaw_offset.offset,
                sample.lateral_acceleration, sample.longitudinal_acceleration, speed)
        lateral = sample.lateral_acceleration
        linear = not abs(lateral) > DRIFT_UTILIZATION * GRAVITY * self._trust_outputs[2]
        if self.yaw_drift.update(sample.yaw_rate, yaw_offset.offset, lateral,
                                 sample.longitudinal_acceleration, speed,
                                 sample.steering_wheel_angle, linear, dt) and (
                speed >= minimum_speed):
            self.sensor_watch.stuck = "yaw_rate"
            self._interrupted = True
            return None
        return sample

    def _bank_bias(self, sample: SensorSample, dt: float) -> float:
        """The bank estimator's bias [m/s^2] after one step of ``dt`` [s], with what it
        learned handed over from the residual correction (:meth:`_hand_over_bias` in its
        first learning, :meth:`_take_over_bias` after it, on a straight)."""
        bank = self.bank
        previous_bank_bias = bank.bias
        bank_bias = bank.update(
            sample.steering_wheel_angle, sample.yaw_rate, sample.lateral_acceleration,
            sample.vehicle_speed, dt
        )
        if self._bias_stand_in:  # until the bank estimator's first learning is over
            if bank_bias != previous_bank_bias:
                self._hand_over_bias(bank_bias - previous_bank_bias)
            if not bank.first_learning:  # (the sample that completed it counted)
                self._bias_stand_in = False
        elif bank.following and bank_bias != previous_bank_bias and not bank.first_learning and (
                abs(sample.vehicle_speed * sample.yaw_rate)
                < self.config.bank_estimator.cornering_acceleration):
            self._take_over_bias(bank_bias - previous_bank_bias)  # on a straight only
        return bank_bias

    def _estimate_from(self, sample: SensorSample, road_wheel_angle: float, bank_bias: float,
                       dt: float, plausible: bool) -> Estimate:
        """The estimate after one step of ``dt`` [s] from a checked and corrected sample at
        ``road_wheel_angle`` [rad], with the bank estimator's ``bank_bias`` [m/s^2]: below
        the operating speed (with hysteresis) the decay (:meth:`_below_operating_speed`),
        invalid; in it the advance (:meth:`_advance_with_substeps`), valid if ``plausible``,
        settled after a restart and with neither the body nor the rear slip angle beyond
        MAXIMUM_SLIP_ANGLE. A state gone non-finite resets the estimator and is held."""
        speed = sample.vehicle_speed
        if speed < self.minimum_speed + (0.0 if self._active else SPEED_HYSTERESIS):
            self._below_operating_speed(sample, dt)
            valid = False
            trust = NO_TRUST
        else:
            self._advance_with_substeps(sample, road_wheel_angle, bank_bias, dt)
            if self._recovering > 0.0:  # until the restart has settled (_recovery_left)
                self._recovering = self._recovery_left(dt)
            limit = self._slip_limit * speed  # (MAXIMUM_SLIP_ANGLE, body and rear)
            lateral_velocity = self.lateral_velocity
            valid = (plausible and self._recovering <= 0.0 and -limit <= lateral_velocity <= limit
                     and abs(lateral_velocity - self.vehicle.cg_to_rear_axle * self.yaw_rate)
                     <= limit)
            # the sum first (one call, the hot path): non-finite if any of them is, or if a
            # finite sum overflowed
            if not _isfinite(self.lateral_velocity + self.yaw_rate + self.virtual_lateral_velocity
                             ) and not (
                _isfinite(self.lateral_velocity)
                and _isfinite(self.yaw_rate)
                and _isfinite(self.virtual_lateral_velocity)
            ):  # cannot happen with finite input; never let it reach the bus
                self.reset()
                return self._hold_invalid()
            trust = self._trust_outputs
        self._previous_sample = sample
        estimate = build_estimate(
            vehicle=self.vehicle, lateral_velocity=self.lateral_velocity, yaw_rate=self.yaw_rate,
            road_wheel_angle=road_wheel_angle, speed=speed,
            front_cornering_stiffness=self.front_cornering_stiffness,
            rear_cornering_stiffness=self.rear_cornering_stiffness,
            virtual_lateral_velocity=self.virtual_lateral_velocity,
            lateral_acceleration_bias=bank_bias + self.bias_correction, valid=valid, trust=trust)
        self._last = estimate
        return estimate

    def _below_operating_speed(self, sample: SensorSample, dt: float) -> None:
        """One step of ``dt`` [s] below the operating speed: the adaptation frozen, the
        lateral velocity decaying (``low_speed_decay_time``), the measured yaw rate taken."""
        self._active = False
        self.lateral_velocity *= math.exp(-dt / self._decay_time)
        self.yaw_rate = sample.yaw_rate
        self.virtual_lateral_velocity = self.lateral_velocity

    def _advance_with_substeps(self, sample: SensorSample, road_wheel_angle: float,
                               bank_bias: float, dt: float) -> None:
        """Advance the estimator by ``dt`` [s] in the operating range (:meth:`_advance`, the
        bias [m/s^2] the bank estimator's plus the residual correction's), entering it first
        if it was not in it; a ``dt`` longer than INTEGRATION_STEP in equal substeps along
        the inputs' ramp from the previous sample (the sliding mode's chattering grows with
        the step)."""
        entering = not self._active
        if entering:
            self._active = True
            self._enter_operating_range(sample)
        if dt <= INTEGRATION_STEP:
            self._advance(sample, road_wheel_angle, bank_bias + self.bias_correction, dt)
            return
        substeps = math.ceil(dt / INTEGRATION_STEP)
        self._substepping(dt, substeps)
        # not from a sample below the operating speed (or of before a gap): its speed may be
        # ~0 or negative
        previous = sample if entering else (self._previous_sample or sample)
        ratio = self._steering_ratio
        for k in range(1, substeps + 1):
            between = previous.towards(sample, k / substeps)
            self._advance(between, between.steering_wheel_angle / ratio,
                          bank_bias + self.bias_correction, dt / substeps)

    def _hand_over_bias(self, learned: float) -> None:
        """The bank estimator, learning for the first time, has just learned ``learned``
        [m/s^2] more bias: the residual correction gives it back as far as it holds more than
        the bank estimator's ``change_threshold`` of the same sign, and takes back what it
        gave when the bank estimator's bias moves back (its noise: the net change counts).

        Until the bank estimator has learned, the correction stands in for it, and the bank
        estimator then learns the same bias a settle time later: kept, the sum counted it
        twice. Later the correction holds what the bank estimator does not see (a corner's
        model error, a bank met in a maneuver), and what is within the threshold is the bank
        estimator's own noise: both are left alone, and so is a restored one
        (docs/decisions/0004, '_hand_over_bias'). The one exception, once the bank
        estimator's first learning is over: a change of the bank it follows on a straight
        (:meth:`_take_over_bias`).
        """
        handed = self._bias_handed_over
        if handed * learned < 0.0:  # moving back: return what was given, up to |learned|
            back = -learned if abs(learned) < abs(handed) else handed
            self.bias_correction += back
            self._bias_handed_over = handed - back
            return
        given = self._correction_beyond_threshold(learned)
        if given == 0.0:
            return
        self.bias_correction -= given
        self._bias_handed_over = handed + given

    def _correction_beyond_threshold(self, learned: float) -> float:
        """How much of ``learned`` [m/s^2] the residual correction holds beyond the bank
        estimator's ``change_threshold`` of the same sign (0 if none): what it gives up to the
        bank estimator, at most ``learned``, never past the threshold nor changing sign."""
        correction = self.bias_correction
        keep = self.config.bank_estimator.change_threshold
        if correction > keep and learned > 0.0:
            return learned if correction - learned > keep else correction - keep
        if correction < -keep and learned < 0.0:
            return learned if correction - learned < -keep else correction + keep
        return 0.0

    def _take_over_bias(self, learned: float) -> None:
        """The bank estimator, after its first learning, following a change of the road's
        bank on a straight, has just learned ``learned`` [m/s^2] more bias: as much of it as
        the residual correction holds beyond the bank estimator's ``change_threshold`` of the
        same sign leaves the correction (which never passes the threshold nor changes sign).

        The correction learns a bank met on the move before the bank estimator sees it
        (it learns in quasi-steady driving only, and lags); once it has, the sum counted
        the change twice (docs/decisions/0004, '_take_over_bias'). Unlike the first
        learning's hand-over nothing is given back: a bank estimator that follows a change
        follows the road, not its own noise.
        """
        self.bias_correction -= self._correction_beyond_threshold(learned)

    def _at_the_cg(self, sample: SensorSample, dt: float) -> SensorSample:
        """The sample with the accelerometer's mounting errors taken out of a_y.

        Body roll tilts it: a_y_m = (1 + k) a_y_s with k = g * roll_gradient; ahead of
        the CG by x it reads a_y_s = a_y + x r_dot (r_dot: the measured yaw rate's
        derivative, low-passed over YAW_ACCELERATION_FILTER_TIME).
        """
        lateral_acceleration = sample.lateral_acceleration / (1.0 + self._roll_pickup)
        if self._accelerometer_x != 0.0:
            if self._previous_yaw_rate is not None:
                k = dt / (YAW_ACCELERATION_FILTER_TIME + dt)
                self._yaw_acceleration += k * (
                    (sample.yaw_rate - self._previous_yaw_rate) / dt - self._yaw_acceleration)
            self._previous_yaw_rate = sample.yaw_rate
            lateral_acceleration -= self._accelerometer_x * self._yaw_acceleration
        return SensorSample(sample.steering_wheel_angle, sample.yaw_rate, lateral_acceleration,
                            sample.longitudinal_acceleration, sample.vehicle_speed)

    def _propagate(self, sample: SensorSample, dt: float) -> Estimate | None:
        """Degraded: with the steering angle lost (NaN) and yaw rate, a_y, a_x and speed
        finite and plausible, v goes on by the kinematics alone, ``v_dot = a_y - u r - bias`` (the
        bias learned before), the model and the adaptation held; the estimate is invalid
        and the trust bounds NaN. The estimate when it did so; None (hold) otherwise: another
        input lost too, below the operating speed, after a gap or a held fault, or a step
        longer than MAXIMUM_STEP [s], or beyond DEGRADED_TIME. The observer goes on from
        the propagated state with the first full sample after it (its v, r, z and the
        adaptation as they were; the plausibility checks start over)."""
        yaw_rate = sample.yaw_rate
        lateral = sample.lateral_acceleration
        speed = sample.vehicle_speed
        if not (sample.steering_wheel_angle != sample.steering_wheel_angle
                and self._active and not self._interrupted and 0.0 < dt <= MAXIMUM_STEP
                and self._degraded_time + dt <= DEGRADED_TIME
                and abs(yaw_rate) <= DEGRADED_YAW_RATE
                and abs(lateral) <= DEGRADED_LATERAL_ACCELERATION
                and self.minimum_speed <= speed <= DEGRADED_SPEED  # (False for NaN)
                and _isfinite(sample.longitudinal_acceleration)):
            return None
        previous = self._previous_sample
        road_wheel_angle = 0.0 if previous is None else (
            previous.steering_wheel_angle / self._steering_ratio)
        yaw_rate -= self.yaw_offset.offset
        bias = self.bank.bias + self.bias_correction
        limit = self._slip_limit * speed
        self.lateral_velocity = max(-limit, min(limit, self.lateral_velocity + (
            lateral - speed * yaw_rate - bias) * dt))
        self.yaw_rate = yaw_rate
        self.virtual_lateral_velocity = self.lateral_velocity
        self._degraded = True
        self._degraded_time += dt
        self._previous_sample = SensorSample(
            road_wheel_angle * self._steering_ratio, yaw_rate, lateral,
            sample.longitudinal_acceleration, speed)
        self._previous_yaw_rate = None  # (the mounting correction's r_dot starts over)
        self._yaw_acceleration = 0.0
        self._propagated(yaw_rate)
        self._last = build_estimate(
            vehicle=self.vehicle, lateral_velocity=self.lateral_velocity, yaw_rate=yaw_rate,
            road_wheel_angle=road_wheel_angle, speed=speed,
            front_cornering_stiffness=self.front_cornering_stiffness,
            rear_cornering_stiffness=self.rear_cornering_stiffness,
            virtual_lateral_velocity=self.virtual_lateral_velocity,
            lateral_acceleration_bias=bias, valid=False, trust=NO_TRUST)
        return self._last

    def _propagated(self, yaw_rate: float) -> None:
        """A subclass's own state after a step of :meth:`_propagate` (``yaw_rate`` [rad/s]
        measured, offset out)."""

    def _hold_invalid(self) -> Estimate:
        """Repeat the last values flagged invalid (neutral values before the first step)."""
        if self._last is None:
            return build_estimate(
                vehicle=self.vehicle, lateral_velocity=0.0, yaw_rate=0.0, road_wheel_angle=0.0,
                speed=1.0, front_cornering_stiffness=self.front_cornering_stiffness,
                rear_cornering_stiffness=self.rear_cornering_stiffness,
                virtual_lateral_velocity=0.0, lateral_acceleration_bias=0.0, valid=False,
            )
        return self._last._replace(valid=False)
