"""Yaw-rate sensor offset, learned at standstill (pure numerics: no I/O, no CAN).

A car that stands still does not yaw, so what its yaw-rate sensor reads there is the
sensor's offset plus noise; ESC systems learn the offset there, and so does this. Driving
straight is no such reference here: without wheel speeds, a straight cannot be told from a
gentle curve but by the steering angle, and the steady-state yaw rate from steering moves
with a road bank (0.4 deg/s per 3 deg of bank at 20 m/s for the sedan, through the
understeer) and a steering-angle offset as much as with the offset sought.

The estimators subtract the learned offset from the measured yaw rate before anything else
sees it (the bank estimator's ``a_y - u r_m``, the model, the virtual measurement).
"""

from __future__ import annotations

from smo_can.estimation.state import YawRateOffsetState

STANDSTILL_SPEED = 0.15
"""|speed| [m/s] below which the car stands still (an ESC reports 0 there; the simulator's
speed noise is 0.03 m/s RMS, so 5 sigma)."""

STANDSTILL_SETTLE_TIME = 1.0
"""How long [s] the car must have stood still before its yaw rate is learned (the body
rocks on its springs for a moment after the stop)."""

LEARNING_SPAN = 3.0
"""How long each standstill learns, in ``learning_time``s (the offset is then within 5% of
a new value); after it the offset is held, so a long stop with the ignition on does not
rewrite the learned state every few seconds."""


class YawRateOffsetEstimator:
    """Learns the yaw-rate sensor's offset [rad/s] while the car stands still.

    After :data:`STANDSTILL_SETTLE_TIME` of standstill each sample is learned, for
    :data:`LEARNING_SPAN` ``learning_time``s: a running mean at first, then a low-pass with
    the time constant ``learning_time`` [s], so every standstill of a few seconds renews it
    (the offset drifts with temperature). A reading
    beyond ``limit`` [rad/s] is no sensor offset but motion the speed does not show (a car
    creeping below the speed sensor's resolution, a turntable, a ferry): that standstill is
    not learned from until it has settled again. ``limit`` 0 turns the learning off.
    """

    __slots__ = ("_learning_end", "learned_time", "learning_time", "limit", "offset",
                 "standstill_time")

    def __init__(self, limit: float, learning_time: float) -> None:
        self.limit = limit
        self.learning_time = learning_time
        self._learning_end = STANDSTILL_SETTLE_TIME + LEARNING_SPAN * learning_time
        self.reset()

    def reset(self) -> None:
        """Forget the offset."""
        self.offset = 0.0
        """Learned yaw-rate sensor offset [rad/s] (subtract it from the measured yaw rate)."""
        self.standstill_time = 0.0
        """How long [s] the car has stood still (0 while it moves)."""
        self.learned_time = 0.0
        """Time [s] of the samples learned since construction or a reset."""

    def snapshot(self) -> YawRateOffsetState:
        """The whole state as a frozen record."""
        return YawRateOffsetState(self.offset, self.standstill_time, self.learned_time)

    def restore(self, state: YawRateOffsetState) -> None:
        """Continue from ``state`` (the offset clamped into this ``limit``)."""
        limit = self.limit
        offset = state.offset
        self.offset = limit if offset > limit else -limit if offset < -limit else offset
        self.standstill_time = state.standstill_time
        self.learned_time = state.learned_time

    def interrupt(self) -> None:
        """The inputs were lost for a while (a dropout): a standstill starts over."""
        self.standstill_time = 0.0

    def update(self, yaw_rate: float, speed: float, dt: float) -> float:
        """Advance by ``dt`` [s] with the measured yaw rate [rad/s] and speed [m/s]; return
        the offset [rad/s]."""
        if not -STANDSTILL_SPEED < speed < STANDSTILL_SPEED or self.limit <= 0.0:
            self.standstill_time = 0.0
            return self.offset
        standstill = self.standstill_time + dt
        self.standstill_time = standstill
        if standstill < STANDSTILL_SETTLE_TIME or standstill > self._learning_end:
            return self.offset
        if abs(yaw_rate) > self.limit:  # it moves: not a standstill, settle again
            self.standstill_time = 0.0
            return self.offset
        learned = self.learned_time + dt
        self.learned_time = learned
        # a running mean at first (the first sample weighs 1), then a low-pass
        memory = learned if learned < self.learning_time else self.learning_time
        self.offset += dt / memory * (yaw_rate - self.offset)
        return self.offset
