"""Yaw-rate sensor offset, learned at standstill (pure numerics: no I/O, no CAN).

A car that stands still does not yaw, so what its yaw-rate sensor reads there is the
sensor's offset plus noise; ESC systems learn the offset there, and so does this. Driving
straight is no reference to learn from here: a steering-angle offset and the understeer's
error move the steering's yaw rate as much as the offset sought. It is one to *check*
against: a yaw rate that walks away from steering and a_y on near-straights is faulted
(:mod:`smo_can.estimation.yaw_drift`).

What looks like a standstill may not be one, and each case is refused:

- a car creeping below the speed sensor's resolution (its speed reads 0): learned only with
  the steering near the centre, where such a creep yaws less than
  :data:`CREEP_YAW_TOLERANCE`; the creep is taken as fast as the last speed seen before the
  stop, at least :data:`CREEP_SPEED` (a sensor that reads 0 below 2 km/h can hide a car
  rolling on at 0.5 m/s);
- a speed signal that jumps or sticks to 0 while the car drives on: a stop counts only when
  the last speed seen before it (across a dropout, or the input checks holding a sudden drop
  to 0) was below :data:`ARRIVAL_SPEED`;
- motion that starts or ends during a stop (a turntable, a car rolling off before its speed
  shows it): the whole stop is dropped if its low-passed reading leaves its value when the
  stop's learning began by :data:`STEADY_TOLERANCE`, or goes beyond the limit, and its last
  :data:`MOTION_TRAIL` is never learned.

A stop is learned as one mean, merged into the offset when the stop ends (or its learning
span is over): nothing of a stop that is dropped is kept. The estimators subtract the offset
from the measured yaw rate before the estimator proper sees it (the bank estimator's
``a_y - u r_m``, the model, the virtual measurement); the plausibility checks see the raw
reading.
"""

from __future__ import annotations

import math
from collections import deque

from smo_can.estimation.compiled import mypyc_attr
from smo_can.estimation.state import YawRateOffsetState

STANDSTILL_SPEED = 0.02
"""|speed| [m/s] below which the car may stand still (an ESC reads 0 at rest; the
simulator's wheel-speed sensors read 0 below 0.05 m/s)."""

ARRIVAL_SPEED = 1.0
"""A stop counts only if the last speed seen before it was below this [m/s]: a car comes to
rest through the low speeds, a speed signal that jumps to 0 while it drives on (stuck, then
re-anchored by the plausibility checks after 0.3 s) does not."""

STANDSTILL_SETTLE_TIME = 1.0
"""How long [s] the car must have stood still before its yaw rate is learned (the body
rocks on its springs for a moment after the stop)."""

MOTION_TRAIL = 0.3
"""The last part [s] of a stop that ends by the car moving off, never learned: a car starts
to move before its speed reads more than 0."""

MINIMUM_STOP_TIME = 0.5
"""Learned time [s] a stop needs to count."""

LEARNING_SPAN = 3.0
"""How long each stop learns, in ``learning_time``s (its weight is then 95%); after it the
offset is held, so a long stop with the ignition on does not rewrite the learned state."""

STEADY_FILTER_TIME = 0.5
"""Low-pass time constant [s] of the reading for the steadiness check."""

STEADY_TOLERANCE = 0.008
"""How far [rad/s] (0.46 deg/s) the low-passed reading may leave its value when the stop's
learning began before the stop counts as motion: 5 sigma of that difference with a 0.6 deg/s
RMS sensor at 100 Hz (three times the simulator's noise), 16 with the simulator's."""

CREEP_SPEED = 0.3
"""Speed [m/s] at which a creeping car may still read 0 (the last speed seen before the stop
instead, if that is more)."""

CREEP_YAW_TOLERANCE = 0.0087
"""Largest yaw rate [rad/s] (0.5 deg/s) a car creeping unseen may have where it is learned:
it bounds the road wheel angle to ``tolerance * wheelbase / creep speed`` (for the sedan 4.6
deg, 73 deg at the steering wheel, at :data:`CREEP_SPEED`; 1.4 deg after a last speed of 1
m/s)."""


@mypyc_attr(serializable=True)
class YawRateOffsetEstimator:
    """Learns the yaw-rate sensor's offset [rad/s] while the car stands still.

    Once a stop has lasted :data:`STANDSTILL_SETTLE_TIME` its readings are learned, for
    :data:`LEARNING_SPAN` ``learning_time``s, as the stop's mean. When the stop ends (or its
    span is over) the mean is merged: the first stop's replaces the offset, a later one's
    weighs ``1 - exp(-T / learning_time)`` (T: the stop's learned time), so each stop of a
    few seconds renews it (the offset drifts with temperature). A reading beyond ``limit``
    [rad/s] is motion, not an offset: that stop is dropped. ``limit`` 0 turns the learning
    off. ``wheelbase`` [m] bounds the steering angle (:data:`CREEP_YAW_TOLERANCE`).

    At a reset the car is taken to be parked: a car powered up on a platform that turns
    steadily (a ferry, a turntable) learns the platform's yaw, which yaw rate and speed
    cannot tell from an offset.
    """

    __slots__ = (
        "_committed", "_filtered", "_last_speed", "_learning_end", "_reference", "_released_sum",
        "_released_time", "_steering_limit", "_trail", "_trail_time", "_trusted", "_wheelbase",
        "learned_time", "learning_time", "limit", "offset", "standstill_time",
    )

    def __init__(self, limit: float, learning_time: float, wheelbase: float) -> None:
        self.limit = limit
        self.learning_time = learning_time
        self._learning_end = STANDSTILL_SETTLE_TIME + LEARNING_SPAN * learning_time
        self._wheelbase = wheelbase
        self._trail: deque[tuple[float, float]] = deque()
        """The stop's latest readings, not yet learned: (yaw rate [rad/s], dt [s])."""
        self.reset()

    def reset(self) -> None:
        """Forget the offset."""
        self.offset = 0.0
        """Learned yaw-rate sensor offset [rad/s] (subtract it from the measured yaw rate)."""
        self.learned_time = 0.0
        """Time [s] of the stops merged into the offset since construction or a reset (a
        restored offset counts as one ``learning_time``)."""
        self._last_speed = 0.0  # |speed| [m/s] last seen; at the start the car is parked
        self._begin_stop(trusted=False, steering_limit=0.0)

    def _begin_stop(self, *, trusted: bool, steering_limit: float) -> None:
        self.standstill_time = 0.0
        """How long [s] the car has stood still (0 while it moves)."""
        self._trusted = trusted
        self._steering_limit = steering_limit  # [rad] of road wheel angle, for this stop
        self._committed = False
        self._filtered = math.nan
        self._reference = math.nan
        self._released_sum = 0.0
        self._released_time = 0.0
        self._trail.clear()
        self._trail_time = 0.0

    def snapshot(self) -> YawRateOffsetState:
        """The whole state as a frozen record."""
        return YawRateOffsetState(
            self.offset, self.standstill_time, self.learned_time, self._trusted,
            self._committed, self._filtered, self._reference, self._released_sum,
            self._released_time, tuple(self._trail), self._trail_time, self._last_speed,
            self._steering_limit)

    def restore(self, state: YawRateOffsetState) -> None:
        """Continue from ``state`` (the offset clamped into this ``limit``)."""
        self.offset = self._clamped(state.offset)
        self.standstill_time = state.standstill_time
        self.learned_time = state.learned_time
        self._trusted = state.trusted
        self._committed = state.committed
        self._filtered = state.filtered
        self._reference = state.reference
        self._released_sum = state.released_sum
        self._released_time = state.released_time
        self._trail.clear()
        self._trail.extend(state.trail)
        self._trail_time = state.trail_time
        self._last_speed = state.last_speed
        self._steering_limit = state.steering_limit

    def restore_offset(self, offset: float) -> None:
        """Start from a learned ``offset`` [rad/s] (a restart): clamped into the limit, and
        counted as learned for one ``learning_time``, so the next stop refines it."""
        self.offset = self._clamped(offset)
        self.learned_time = self.learning_time if self.offset != 0.0 else 0.0

    def _clamped(self, offset: float) -> float:
        limit = self.limit
        return limit if offset > limit else -limit if offset < -limit else offset

    def interrupt(self, last_speed: float | None) -> None:
        """The inputs were lost for a while (a dropout, or an input held by the plausibility
        checks): the stop ends; ``last_speed`` [m/s] is the last sample's before (None: as
        known already), from which the next stop is reached."""
        self._end_stop()
        if last_speed is not None:
            self._last_speed = abs(last_speed)

    def skip(self) -> None:
        """No usable sample this tick (a non-finite one): the stop ends, the car may have
        moved (the sample before is still known, and with it how the next stop is reached)."""
        self._end_stop()

    def update(self, yaw_rate: float, speed: float, road_wheel_angle: float, dt: float,
               previous_speed: float | None) -> float:
        """Advance by ``dt`` [s] with the measured yaw rate [rad/s], speed [m/s] and road
        wheel angle [rad]; ``previous_speed`` [m/s] is the sample before's (None: none, as
        after a dropout). Return the offset [rad/s]."""
        arrival = self._last_speed if previous_speed is None else abs(previous_speed)
        self._last_speed = abs(speed)
        if not -STANDSTILL_SPEED < speed < STANDSTILL_SPEED or self.limit <= 0.0:
            self._end_stop()
            return self.offset
        if arrival >= STANDSTILL_SPEED:
            self._end_stop()  # it moved in between (unseen by this learner)
        if self.standstill_time == 0.0:  # a stop begins: how was it reached?
            creep = arrival if arrival > CREEP_SPEED else CREEP_SPEED
            self._begin_stop(trusted=arrival < ARRIVAL_SPEED,
                             steering_limit=CREEP_YAW_TOLERANCE * self._wheelbase / creep)
        standstill = self.standstill_time + dt
        self.standstill_time = standstill
        if not self._trusted or self._committed:
            return self.offset
        filtered = self._filtered
        filtered = yaw_rate if filtered != filtered else (  # NaN: the stop's first reading
            filtered + dt / (STEADY_FILTER_TIME + dt) * (yaw_rate - filtered))
        self._filtered = filtered
        if standstill < STANDSTILL_SETTLE_TIME:
            return self.offset
        if standstill > self._learning_end:  # the span is over, the car still standing
            self._release(0.0)
            self._commit()
            return self.offset
        steering = road_wheel_angle if road_wheel_angle >= 0.0 else -road_wheel_angle
        if steering > self._steering_limit:  # a creep there would yaw: not learned, not motion
            return self.offset
        reference = self._reference
        if reference != reference:  # NaN: learning begins, from the settled reading
            reference = self._reference = filtered
        if abs(filtered) > self.limit or abs(filtered - reference) > STEADY_TOLERANCE:
            self._trusted = False  # motion: nothing of this stop is learned
            return self.offset
        self._trail.append((yaw_rate, dt))
        self._trail_time += dt
        self._release(MOTION_TRAIL)
        return self.offset

    def _release(self, keep: float) -> None:
        """Learn the stop's readings older than ``keep`` [s]."""
        trail = self._trail
        while trail and self._trail_time - trail[0][1] >= keep:
            yaw_rate, dt = trail.popleft()
            self._trail_time -= dt
            self._released_sum += yaw_rate * dt
            self._released_time += dt
        if not trail:
            self._trail_time = 0.0

    def _end_stop(self) -> None:
        """The stop ends: the car moves off, or may have (its last MOTION_TRAIL not learned)."""
        if self.standstill_time == 0.0:
            return
        if self._trusted and not self._committed:
            self._release(MOTION_TRAIL)
            self._commit()
        self._begin_stop(trusted=False, steering_limit=0.0)

    def _commit(self) -> None:
        """Merge the stop's mean into the offset (if it learned long enough)."""
        self._committed = True
        time = self._released_time
        if time < MINIMUM_STOP_TIME:
            return
        mean = self._released_sum / time
        weight = 1.0 if self.learned_time == 0.0 else 1.0 - math.exp(-time / self.learning_time)
        self.offset = self._clamped(self.offset + weight * (mean - self.offset))
        self.learned_time += time
