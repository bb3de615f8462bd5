"""Road bank / lateral-acceleration bias estimator.

In quasi-steady, linear-region driving the lateral velocity derivative is
close to zero, so a_y - u r_m is the disturbance: the gravity component of
the road bank plus the accelerometer offset. Sign convention (ISO roll):
v_dot = a_y - u r - g sin(phi), phi > 0 when the vehicle's left side is
higher, so the bias is g sin(phi) + offset [m/s^2]. The estimator low-passes
that where the driving is quasi-steady and holds it elsewhere.
"""

from __future__ import annotations

import math
from collections import deque

from smo_can.estimation.bicycle import bank_angle_from_bias
from smo_can.estimation.compiled import mypyc_attr
from smo_can.estimation.state import BankState
from smo_can.estimation.vehicle import (
    BankEstimatorTuning,
    VehicleParameters,
    steady_state_yaw_rate,
)

_isfinite = math.isfinite
_sqrt = math.sqrt

_SIGNAL_FILTER_TIME = 0.1
"""Time constant of the low-pass on yaw rate and steering before differentiating [s]."""
_DERIVATIVE_FILTER_TIME = 0.2
"""Time constant of the low-pass on their difference quotients [s]."""


@mypyc_attr(serializable=True, allow_interpreted_subclasses=True)
class BankBiasEstimator:
    """Estimates the lateral-acceleration bias [m/s^2] and its bank angle [rad]."""

    __slots__ = (
        "_averaging_time",
        "_change_threshold",
        "_cornering_acceleration",
        "_fast_bias",
        "_filtered_steering",
        "_filtered_yaw_rate",
        "_initialized",
        "_lateral_acceleration_limit",
        "_learning_after",
        "_maximum_bias",
        "_minimum_speed",
        "_noise_variance",
        "_pending",
        "_quasi_steady_time",
        "_settle_time",
        "_steering_rate",
        "_steering_rate_limit",
        "_steering_ratio",
        "_time_constant",
        "_tuning",
        "_understeer_gradient",
        "_wheelbase",
        "_yaw_acceleration",
        "_yaw_acceleration_limit",
        "_yaw_rate_tolerance",
        "bias",
        "following",
        "learned_time",
        "learning",
    )

    def __init__(
        self, vehicle: VehicleParameters, tuning: BankEstimatorTuning, minimum_speed: float
    ) -> None:
        self._wheelbase = vehicle.wheelbase
        self._understeer_gradient = vehicle.understeer_gradient
        self._steering_ratio = vehicle.steering_ratio
        self._tuning = tuning
        self._minimum_speed = minimum_speed
        # the tuning's values as plain attributes (the hot path)
        self._steering_rate_limit = tuning.steering_rate_limit
        self._yaw_acceleration_limit = tuning.yaw_acceleration_limit
        self._lateral_acceleration_limit = tuning.lateral_acceleration_limit
        self._yaw_rate_tolerance = tuning.yaw_rate_tolerance
        self._settle_time = tuning.settle_time
        self._learning_after = 2.0 * tuning.settle_time
        self._maximum_bias = tuning.maximum_bias
        self._cornering_acceleration = tuning.cornering_acceleration
        self._time_constant = tuning.time_constant
        self._averaging_time = tuning.averaging_time
        self._change_threshold = tuning.change_threshold
        self._pending: deque[tuple[float, float, float, float]] = deque()
        """Quasi-steady samples awaiting release: (arrival time in the window [s],
        a_y - u r_m [m/s^2], |u r_m| [m/s^2], dt [s])."""
        self.reset()

    def reset(self) -> None:
        """Forget the bias and the derivative filters."""
        self.bias = 0.0
        """Current lateral acceleration bias estimate [m/s^2]."""
        self.learning = False
        """True while the conditions have held long enough for samples to be learned."""
        self.following = False
        """True when the last :meth:`update` learned a sample with the fast mean beyond the
        change threshold (``change_threshold`` or the fast mean's 3 sigma noise band, the
        larger) from the output: the road's bank changes and the output follows it (each
        update sets it; snapshot and restored like the rest; during the first learning the
        running mean's start sets it too)."""
        self._initialized = False
        self._filtered_yaw_rate = 0.0
        self._filtered_steering = 0.0
        self._yaw_acceleration = 0.0
        self._steering_rate = 0.0
        self._quasi_steady_time = 0.0
        self.learned_time = 0.0
        """Time [s] of the quasi-steady samples learned since construction or a reset."""
        self._fast_bias = 0.0
        self._noise_variance = 0.0
        self._pending.clear()

    def snapshot(self) -> BankState:
        """The whole state (filters, delay line, means) as a frozen record."""
        return BankState(
            bias=self.bias, learning=self.learning, initialized=self._initialized,
            filtered_yaw_rate=self._filtered_yaw_rate, filtered_steering=self._filtered_steering,
            yaw_acceleration=self._yaw_acceleration, steering_rate=self._steering_rate,
            quasi_steady_time=self._quasi_steady_time, learned_time=self.learned_time,
            fast_bias=self._fast_bias, noise_variance=self._noise_variance,
            pending=tuple(self._pending), following=self.following,
        )

    def restore(self, state: BankState) -> None:
        """Continue from ``state`` (the biases clamped to this tuning's ``maximum_bias``)."""
        limit = self._tuning.maximum_bias
        self.bias = min(max(state.bias, -limit), limit)
        self.learning = state.learning
        self._initialized = state.initialized
        self._filtered_yaw_rate = state.filtered_yaw_rate
        self._filtered_steering = state.filtered_steering
        self._yaw_acceleration = state.yaw_acceleration
        self._steering_rate = state.steering_rate
        self._quasi_steady_time = state.quasi_steady_time
        self.learned_time = state.learned_time
        self._fast_bias = min(max(state.fast_bias, -limit), limit)
        self._noise_variance = state.noise_variance
        self._pending.clear()
        self._pending.extend(state.pending)
        self.following = state.following

    def restore_bias(self, bias: float) -> None:
        """Start from a learned ``bias`` [m/s^2] (a restart): the output and the fast mean.

        The means' sample time is not restored: the first quasi-steady samples are again
        learned with the fast start, so the current road's bank soon replaces the prior.
        """
        self.bias = bias
        self._fast_bias = bias

    @property
    def first_learning(self) -> bool:
        """True while the bias comes from less than ``time_constant`` [s] of learned samples:
        the running mean's start since construction or a reset, when the bias is learned for
        the first time (as after :meth:`restore_bias` on a new estimator: a restart)."""
        return self.learned_time < self._tuning.time_constant

    @property
    def bank_angle(self) -> float:
        """Bank angle [rad] equivalent to the current bias (left side higher > 0)."""
        return bank_angle_from_bias(self.bias)

    def update(
        self,
        steering_wheel_angle: float,
        yaw_rate: float,
        lateral_acceleration: float,
        speed: float,
        dt: float,
    ) -> float:
        """Advance by ``dt`` [s] and return the bias [m/s^2].

        Inputs: steering wheel angle [rad], measured yaw rate [rad/s],
        measured lateral acceleration [m/s^2], speed [m/s]. In stages: the derivative
        filters (:meth:`_filter_derivatives`), the quasi-steady gate (:meth:`_quasi_steady`),
        the delay line, the delayed learning (:meth:`_learn_released`) with its output
        follower (:meth:`_fast_mean_moved_away`).
        """
        if not self._initialized:
            self._filtered_yaw_rate = yaw_rate
            self._filtered_steering = steering_wheel_angle
            self._initialized = True
        self._filter_derivatives(steering_wheel_angle, yaw_rate, dt)
        pending = self._pending
        if not self._quasi_steady(steering_wheel_angle, yaw_rate, lateral_acceleration, speed):
            # The filtered derivatives lag: samples just before the break are suspect too.
            if pending:  # (the call only where there is something to clear)
                pending.clear()
            self._quasi_steady_time = 0.0
            self.learning = False
            self.following = False
            return self.bias
        now = self._quasi_steady_time + dt
        self._quasi_steady_time = now
        pending.append((now, lateral_acceleration - speed * yaw_rate, abs(speed * yaw_rate), dt))
        self.learning = now >= self._learning_after
        # A sample is learned only once the conditions held for settle_time before it
        # and for settle_time after it (a delay line, released when old enough).
        if not (pending and now - pending[0][0] >= self._settle_time):
            self.following = False
            return self.bias
        return self._learn_released(now)

    def _filter_derivatives(self, steering_wheel_angle: float, yaw_rate: float,
                            dt: float) -> None:
        """One step of ``dt`` [s] of the low-passed yaw rate [rad/s] and steering wheel angle
        [rad] (_SIGNAL_FILTER_TIME) and of their low-passed difference quotients, the yaw
        acceleration [rad/s^2] and steering rate [rad/s] (_DERIVATIVE_FILTER_TIME; held
        for a ``dt`` that is not positive): differentiated raw, the sensors' noise would
        dominate them."""
        # locals in place of the attributes' repeated loads: the same operations in the
        # same order (the hot path)
        filtered_yaw = self._filtered_yaw_rate
        filtered_steering = self._filtered_steering
        k = dt / (_SIGNAL_FILTER_TIME + dt)
        new_yaw = filtered_yaw + k * (yaw_rate - filtered_yaw)
        new_steer = filtered_steering + k * (steering_wheel_angle - filtered_steering)
        if dt > 0.0:
            yaw_acceleration = self._yaw_acceleration
            steering_rate = self._steering_rate
            kd = dt / (_DERIVATIVE_FILTER_TIME + dt)
            self._yaw_acceleration = yaw_acceleration + kd * (
                (new_yaw - filtered_yaw) / dt - yaw_acceleration)
            self._steering_rate = steering_rate + kd * (
                (new_steer - filtered_steering) / dt - steering_rate)
        self._filtered_yaw_rate = new_yaw
        self._filtered_steering = new_steer

    def _quasi_steady(self, steering_wheel_angle: float, yaw_rate: float,
                      lateral_acceleration: float, speed: float) -> bool:
        """True when the driving is quasi-steady and linear: at the operating speed [m/s],
        the filtered steering rate, yaw acceleration and |a_y| [m/s^2] within the tuning's
        limits and the measured yaw rate [rad/s] within ``yaw_rate_tolerance`` (plus 10%) of
        the steady-state one for the steering wheel angle [rad]. There v_dot ~ 0, so
        a_y - u r_m is the bias."""
        # the steady-state yaw rate only where the cheaper conditions hold
        if not (
            speed >= self._minimum_speed
            and abs(self._steering_rate) <= self._steering_rate_limit
            and abs(self._yaw_acceleration) <= self._yaw_acceleration_limit
            and abs(lateral_acceleration) <= self._lateral_acceleration_limit
        ):
            return False
        reference = steady_state_yaw_rate(self._wheelbase, self._understeer_gradient,
                                          steering_wheel_angle / self._steering_ratio, speed)
        return abs(yaw_rate - reference) <= self._yaw_rate_tolerance + 0.1 * abs(reference)

    def _learn_released(self, now: float) -> float:
        """Learn every pending sample that has waited ``settle_time`` [s] by ``now`` [s] (the
        window's time) and return the bias [m/s^2]: a fast mean (``time_constant``, a
        running mean until that much is learned) and the output, averaging longer
        (``averaging_time``) unless it follows the fast mean (:meth:`_fast_mean_moved_away`);
        both slower when cornering, both clamped to ``maximum_bias``.

        A sample that arrived within ``settle_time`` of the window's start, or a non-finite
        one, is dropped.
        """
        # locals in place of the attributes, conditionals for min() (the hot path: straight
        # driving learns every step)
        pending = self._pending
        settle = self._settle_time
        averaging_time = self._averaging_time
        bias = self.bias
        fast_bias = self._fast_bias
        learned_time = self.learned_time
        noise_variance = self._noise_variance
        following = False
        while pending and now - pending[0][0] >= settle:
            arrival, raw, centripetal, sample_dt = pending.popleft()
            if arrival < settle or not _isfinite(raw):
                continue
            # Straight driving is the most trustworthy; learn more slowly when cornering.
            slowdown = 1.0 + centripetal / self._cornering_acceleration
            # Until enough samples are learned, a running mean: a fast start.
            learned_time += sample_dt
            fast_time = self._time_constant * slowdown
            fast_time = learned_time if learned_time < fast_time else fast_time  # min()
            fast = fast_bias + sample_dt / (fast_time + sample_dt) * (raw - fast_bias)
            fast_bias = fast
            slow_time = averaging_time * slowdown
            slow_time = learned_time if learned_time < slow_time else slow_time  # min()
            residual = raw - fast
            noise_variance += sample_dt / (averaging_time + sample_dt) * (
                residual * residual - noise_variance
            )
            if self._fast_mean_moved_away(fast - bias, noise_variance, sample_dt, fast_time):
                slow_time = fast_time
                following = True
            bias = bias + sample_dt / (slow_time + sample_dt) * (raw - bias)
            limit = self._maximum_bias
            bias = limit if bias > limit else -limit if bias < -limit else bias
            fast_bias = limit if fast > limit else -limit if fast < -limit else fast
        self.bias = bias
        self._fast_bias = fast_bias
        self.learned_time = learned_time
        self._noise_variance = noise_variance
        self.following = following
        return bias

    def _fast_mean_moved_away(self, distance: float, noise_variance: float,
                              sample_dt: float, fast_time: float) -> bool:
        """The output follower: True when the fast mean is ``distance`` [m/s^2] from the
        output, beyond ``change_threshold`` and its own noise's 3 sigma, sigma_fast =
        sigma_raw sqrt(dt / (2 tau_fast)) (``noise_variance`` [(m/s^2)^2] of the raw samples,
        ``sample_dt`` [s], ``fast_time`` [s]; it grows at lower sample rates). Then the road
        bank is changing and the output follows the fast mean."""
        threshold = 3.0 * _sqrt(noise_variance * sample_dt / (2.0 * fast_time))
        change_threshold = self._change_threshold
        threshold = threshold if threshold > change_threshold else change_threshold  # max()
        return abs(distance) > threshold
