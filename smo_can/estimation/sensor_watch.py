"""Stuck inputs: a value that cannot stay unchanged while the other inputs say the car moves.

A sensor that dies behind a gateway keeps its frames coming, with a good counter and CRC,
carrying its last value. Nothing in the frames shows it, and the observer integrates the
frozen value into an estimate flagged valid (docs/decisions/0004, 'sensor_watch'). A live
sensor's value changes from sample to sample (noise, or at least its CAN resolution,
whenever the quantity moves); so the check, per watched input, is the time its value has
been exactly unchanged and how far the quantities that the car's kinematics tie it to have
moved in that time:

- ``yaw_rate``: a_y / u (v_dot aside, a_y = u r) and the steering's steady-state yaw rate,
  both low-passed over REFERENCE_FILTER_TIME; stuck once both moved by more than
  ``yaw_rate_motion`` (a car at the limit may stop following its steering, and a_y / u
  alone is noisy at low speed: both must say it);
- ``lateral_acceleration``: u r, low-passed; stuck once it moved by more than
  ``lateral_acceleration_motion``.

Each motion limit is at least QUANTA times the input's quantum, the smallest change it has
shown (on a real bus its resolution: 0.24 deg/s for a Toyota's YAW_RATE; before its first
change, the coarsest resolution an ESC sends, ``*_quantum_unknown``: a signal that has never
moved is not a coarse one, it is stuck or not the sensor), and counts only
above MINIMUM_SPEED and after ``minimum_time`` unchanged (an ECU that repeats a value for a
frame or two). Motion alone misses a sensor frozen in a steady drift, where the quantities
it is tied to hardly move while the one it measures does; so an input whose noise spans
many quanta (NOISE_QUANTA: the RMS change from one sample to the next, learned while it
lives) is also stuck once it repeats one value for ``repeat_time``: its noise cannot stop.
A coarse signal (a yaw rate that sits on one step along a straight) is never judged so.
The fault ends when the value changes. The steering angle, a_x and the speed
are not watched here: a held steering wheel is normal driving (a step steer, a drift), a
frozen a_x only moves the mounting correction, and a frozen speed goes with a car that
cruises; the mapping check (:mod:`smo_can.estimation.consistency`) sees those stuck over
tens of seconds. Pure numerics: samples in, verdicts out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from smo_can.estimation.compiled import mypyc_attr
from smo_can.estimation.records import SensorSample
from smo_can.estimation.state import SensorWatchState
from smo_can.estimation.vehicle import VehicleParameters, steady_state_yaw_rate

WATCHED = ("yaw_rate", "lateral_acceleration")
"""The inputs watched, in :attr:`SensorWatch.counts` order."""
REFERENCE_FILTER_TIME = 0.1
"""Low-pass time constant [s] of the references (vibration out, a lane change kept)."""
MINIMUM_SPEED = 5.0
"""Below this speed [m/s] the references' motion does not count (a_y / u is noise there)."""
QUANTA = 4.0
"""A motion limit is at least this many quanta of the input (a coarse signal stays put
while the quantity moves less than one)."""
NOISE_QUANTA = 5.0
"""An input whose RMS change per sample is this many quanta or more is noisy: a repeated
value is then a stuck one (a real accelerometer's vibration: ~8 quanta of a Toyota's)."""
NOISE_FILTER_TIME = 0.2
"""Time constant [s] over which the RMS change per sample is learned (while moving and
live): the noise of just before a repeat, so a smooth signal settling on a value (a
noise-free simulation) has shown changes of a few quanta only."""
NOISE_LEARNING_TIME = 1.0
"""Moving time [s] before the noise is trusted."""


@mypyc_attr(serializable=True)
@dataclass(frozen=True, slots=True)
class WatchLimits:
    """How much the references must move under an unchanged input before it is stuck."""

    yaw_rate_motion: float = 0.05
    """[rad/s] (2.9 deg/s), of both a_y / u and the steering's steady-state yaw rate."""
    lateral_acceleration_motion: float = 1.0
    """[m/s^2] of u r."""
    minimum_time: float = 0.1
    """[s] an input must be unchanged before it can be stuck."""
    yaw_rate_noise: float = 0.001
    """[rad/s] RMS change per sample below which the yaw rate is never noisy (0.06 deg/s:
    the settling of a noise-free signal is not noise)."""
    lateral_acceleration_noise: float = 0.01
    """[m/s^2], likewise for a_y."""
    yaw_rate_quantum_unknown: float = 0.0175
    """[rad/s] the yaw rate's quantum before it has changed once (1 deg/s: coarser than any
    ESC's, a Toyota's 0.24 deg/s; a Ford's constant yaw request mapped as the yaw rate was
    never judged, its quantum unknown, and gave estimates valid and 3 deg off)."""
    lateral_acceleration_quantum_unknown: float = 0.1
    """[m/s^2], likewise for a_y (a Toyota's 0.036)."""
    repeat_time: float = 0.15
    """[s] a noisy input may repeat one value (15 samples at 100 Hz: a live sensor whose noise
    spans NOISE_QUANTA quanta does so with a probability far below 1e-9)."""


@mypyc_attr(serializable=True)
class _Unchanged:
    """One input: how long its value has been unchanged, and its references' range since."""

    __slots__ = ("floor", "high", "high2", "learned", "low", "low2", "motion", "quantum",
                 "square", "time", "unknown", "value")

    def __init__(self, motion: float, noise: float, unknown: float) -> None:
        self.motion = motion
        """The motion limit [the references' unit] before quanta."""
        self.unknown = unknown
        """The quantum the motion limit takes before the input's first change [unit]."""
        self.floor = noise * noise
        """The smallest mean square change per sample that is noise [unit^2]."""
        self.quantum = math.inf
        self.value = math.nan
        self.time = 0.0
        self.low = self.high = self.low2 = self.high2 = 0.0
        self.square = 0.0
        """Mean square change per sample [unit^2], learned while moving and live."""
        self.learned = 0.0
        """Moving time [s] that :attr:`square` has learned over."""

    def restart(self, value: float, reference: float, second: float) -> None:
        """Its value changed (or nothing is known yet): the clock and the ranges start over."""
        change = abs(value - self.value)
        if 0.0 < change < self.quantum:  # (NaN at the first: not taken)
            self.quantum = change
        self.value = value
        self.time = 0.0
        self.low = self.high = reference
        self.low2 = self.high2 = second

    def changed(self, value: float, reference: float, second: float, dt: float,
                learning: float, minimum_time: float) -> None:
        """A sample whose value differs from the last one (the common case): the change is
        learned as noise while the input lives (``learning``: the filter's gain), then the
        clock and the ranges start over."""
        # restart() written out below: the call would cost most of the watch's time per
        # sample (the hot path; docs/decisions/0004, 'hot-path inlining')
        change = value - self.value
        if change == change:  # (NaN at the first sample: nothing to learn)
            if self.time < minimum_time:
                self.square += learning * (change * change - self.square)
                self.learned += dt
            magnitude = abs(change)
            if magnitude < self.quantum:
                self.quantum = magnitude
        self.value = value
        self.time = 0.0
        self.low = self.high = reference
        self.low2 = self.high2 = second

    def noisy(self) -> bool:
        """True when the input's noise spans NOISE_QUANTA quanta (it cannot repeat a value)."""
        square = self.square
        return self.learned >= NOISE_LEARNING_TIME and square >= self.floor and (
            square >= (NOISE_QUANTA * self.quantum) ** 2)

    def stuck(self, reference: float, second: float, dt: float, learning: float,
              limits: WatchLimits) -> bool:
        """A sample with the same value as the last one: True when both references moved
        enough meanwhile, or when a noisy input cannot have repeated it."""
        minimum_time = limits.minimum_time
        if self.time < minimum_time:  # still live: a repeat is part of its noise
            self.square -= learning * self.square
            self.learned += dt
        self.time += dt
        if self.time >= limits.repeat_time and self.noisy():
            return True
        if reference < self.low:
            self.low = reference
        elif reference > self.high:
            self.high = reference
        if second < self.low2:
            self.low2 = second
        elif second > self.high2:
            self.high2 = second
        if self.time < minimum_time:
            return False
        quantum = self.quantum if self.quantum < math.inf else self.unknown
        limit = max(self.motion, QUANTA * quantum)
        return self.high - self.low > limit and self.high2 - self.low2 > limit


@mypyc_attr(serializable=True)
class SensorWatch:
    """Watches the inputs for values that stay while the car moves (:attr:`stuck`)."""

    __slots__ = ("_inputs", "_limits", "_ratio", "_references", "_understeer", "_wheelbase",
                 "counts", "stuck")

    def __init__(self, vehicle: VehicleParameters, limits: WatchLimits | None = None) -> None:
        self._limits = limits or WatchLimits()
        self._wheelbase = vehicle.wheelbase
        self._understeer = vehicle.understeer_gradient
        self._ratio = vehicle.steering_ratio
        self.counts = dict.fromkeys(WATCHED, 0)
        """Samples each input was stuck, since construction."""
        self.reset()

    def reset(self) -> None:
        """Forget the inputs' history (after a gap nothing is known of what they did)."""
        limits = self._limits
        quanta = getattr(self, "_inputs", None)
        self._inputs = (_Unchanged(limits.yaw_rate_motion, limits.yaw_rate_noise,
                                   limits.yaw_rate_quantum_unknown),
                        _Unchanged(limits.lateral_acceleration_motion,
                                   limits.lateral_acceleration_noise,
                                   limits.lateral_acceleration_quantum_unknown))
        if quanta is not None:  # a sensor's resolution and noise outlive a gap
            for new, old in zip(self._inputs, quanta, strict=True):
                new.quantum, new.square, new.learned = old.quantum, old.square, old.learned
        self._references: tuple[float, ...] | None = None
        self.stuck: str | None = None
        """The stuck input of the last sample (the first of WATCHED), None when none."""

    def snapshot(self) -> SensorWatchState:
        """The watch's state as a frozen record (:meth:`restore` continues from it)."""
        return SensorWatchState(
            tuple((i.value, i.time, i.low, i.high, i.low2, i.high2, i.quantum, i.square,
                   i.learned) for i in self._inputs),
            self._references, tuple(self.counts[name] for name in WATCHED), self.stuck)

    def restore(self, state: SensorWatchState) -> None:
        """Continue from ``state`` (an empty one: as after :meth:`reset`)."""
        self.reset()
        for watched, values in zip(self._inputs, state.inputs, strict=False):
            (watched.value, watched.time, watched.low, watched.high, watched.low2,
             watched.high2, watched.quantum, watched.square, watched.learned) = values
        self._references = state.references
        self.counts.update(zip(WATCHED, state.counts, strict=False))
        self.stuck = state.stuck

    def update(self, sample: SensorSample, dt: float) -> str | None:
        """One finite sample after ``dt`` [s] > 0 (SI, ISO 8855): the stuck input or None."""
        speed = sample.vehicle_speed
        yaw = sample.yaw_rate
        lateral = sample.lateral_acceleration
        yaw_input, lateral_input = self._inputs
        if speed < MINIMUM_SPEED:  # motion counts only while moving
            self._references = None
            yaw_input.restart(yaw, 0.0, 0.0)
            lateral_input.restart(lateral, 0.0, 0.0)
            self.stuck = None
            return None
        # each reference against its input, low-passed (one filter of the difference: a
        # filter's lag after a ramp that ended is not motion, only a disagreement that moves)
        kinematic = lateral / speed - yaw
        steady = steady_state_yaw_rate(self._wheelbase, self._understeer,
                                       sample.steering_wheel_angle / self._ratio, speed) - yaw
        centripetal = speed * yaw - lateral
        previous = self._references
        if previous is None:
            self._references = (kinematic, steady, centripetal)
            yaw_input.restart(yaw, kinematic, steady)
            lateral_input.restart(lateral, centripetal, centripetal)
            self.stuck = None
            return None
        k = dt / (REFERENCE_FILTER_TIME + dt)
        p0, p1, p2 = previous
        kinematic = p0 + k * (kinematic - p0)
        steady = p1 + k * (steady - p1)
        centripetal = p2 + k * (centripetal - p2)
        self._references = (kinematic, steady, centripetal)
        limits = self._limits
        minimum_time = limits.minimum_time
        learning = dt / (NOISE_FILTER_TIME + dt)
        stuck = None
        if yaw != yaw_input.value:
            yaw_input.changed(yaw, kinematic, steady, dt, learning, minimum_time)
        elif yaw_input.stuck(kinematic, steady, dt, learning, limits):
            stuck = "yaw_rate"
        if lateral != lateral_input.value:
            lateral_input.changed(lateral, centripetal, centripetal, dt, learning, minimum_time)
        elif lateral_input.stuck(centripetal, centripetal, dt, learning, limits):
            stuck = stuck or "lateral_acceleration"
        if stuck is not None:
            self.counts[stuck] += 1
        self.stuck = stuck
        return stuck
