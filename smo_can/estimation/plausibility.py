"""Physical plausibility of the ESC inputs: what a car cannot do is not fed to an observer.

A sensor value that is finite and inside the DBC range, with a valid CRC and counter, can
still be impossible: a speed that jumps by 80 m/s in 10 ms, a yaw rate of 2.6 rad/s for two
samples in a J-turn at 10 m/s. Each input is checked against an absolute range and a rate
of change from the last accepted value (``max_rate * dt + step``, the step covering sensor
noise and vibration); an implausible value is replaced by the last accepted one, counted by
input, and the sample is flagged so the estimate of that tick is marked invalid. A value
that stays away from the held one for longer than ``reanchor_time`` is taken as a real
change (a sensor back from a fault) and accepted from then on, still flagged until then.
Pure numerics: no I/O, no CAN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from smo_can.estimation.compiled import mypyc_attr
from smo_can.estimation.records import SensorSample
from smo_can.estimation.state import PlausibilityState

INPUTS = ("steering_wheel_angle", "yaw_rate", "lateral_acceleration",
          "longitudinal_acceleration", "vehicle_speed")
"""The checked inputs, in :class:`SensorSample` order."""


@mypyc_attr(serializable=True)
@dataclass(frozen=True, slots=True)
class InputLimit:
    """What one input can physically do: |value| <= maximum, |change| <= rate * dt + step."""

    maximum: float
    """Largest magnitude [unit of the input]."""
    rate: float
    """Largest rate of change [unit/s]."""
    step: float
    """Allowed change on top of rate * dt between two samples (noise) [unit]."""


@mypyc_attr(serializable=True)
@dataclass(frozen=True, slots=True)
class PlausibilityLimits:
    """Limits of the ESC inputs (SI). Generous for any road car: they catch the impossible."""

    steering_wheel_angle: InputLimit = field(default_factory=lambda: InputLimit(15.0, 35.0, 0.05))
    """[rad]: +-860 deg, 2000 deg/s (a steering robot's rate)."""
    yaw_rate: InputLimit = field(default_factory=lambda: InputLimit(3.0, 8.0, 0.1))
    """[rad/s]: 170 deg/s, 8 rad/s^2 (a spin)."""
    lateral_acceleration: InputLimit = field(default_factory=lambda: InputLimit(20.0, 300.0, 8.0))
    """[m/s^2]: 2 g; the step covers ~1 m/s^2 RMS of vibration."""
    longitudinal_acceleration: InputLimit = field(
        default_factory=lambda: InputLimit(20.0, 300.0, 8.0))
    """[m/s^2]: 2 g."""
    vehicle_speed: InputLimit = field(default_factory=lambda: InputLimit(100.0, 15.0, 0.5))
    """[m/s]: 360 km/h, 1.5 g of braking or traction."""
    reanchor_time: float = 0.3
    """How long [s] a value must stay away from the held one, its successive values agreeing
    with each other (the same rate limits), to be taken as a real change: a sensor back from
    a fault is, random frames never are."""
    confirm_samples: int = 2
    """After a rejected value, how many successive plausible values an input needs before
    they are used again (random frames that pass E2E rarely land twice in a row inside the
    band: without this they walked the held value by single lucky frames)."""
    hold_time: float = 0.1
    """Longest time [s] an implausible input is bridged by its held value; beyond it the input
    is faulted (:attr:`InputPlausibility.faulted`) and the estimator stops integrating, as
    for a stale sensor (a held yaw rate over a 4 s flood put 12 deg into the estimate)."""
    lateral_consistency: float = 15.0
    """Largest |a_y - u r| [m/s^2], the lateral velocity's rate of change (1.5 g: a spin)."""


@mypyc_attr(serializable=True)
class InputPlausibility:
    """Replaces physically impossible input values by the last accepted ones."""

    __slots__ = ("_away", "_bounds", "_candidate", "_confirm", "_held", "_limits", "_quiet",
                 "_since_accepted", "counts", "faulted", "implausible", "inconsistent")

    def __init__(self, limits: PlausibilityLimits | None = None) -> None:
        self._limits = limits or PlausibilityLimits()
        self._bounds = tuple(
            (limit.maximum, limit.rate, limit.step)
            for limit in (getattr(self._limits, name) for name in INPUTS))
        """(maximum, rate, step) per input, in INPUTS order, read once from the limits."""
        self._quiet = False
        """True while no input is away, unconfirmed or bridged: the next sample may take the
        fast path of :meth:`check` (every value within its limits leaves this state as is)."""
        self._held: list[float] | None = None
        self._away = [0.0] * len(INPUTS)
        self._candidate = [math.nan] * len(INPUTS)
        self._confirm = [0] * len(INPUTS)
        self._since_accepted = [0.0] * len(INPUTS)
        self.faulted = False
        """True while an input has been implausible for longer than ``hold_time``."""
        self.counts = dict.fromkeys(INPUTS, 0)
        """Rejected values per input since construction."""
        self.inconsistent = 0
        """Samples whose a_y and u r disagreed beyond ``lateral_consistency`` (not replaced:
        which input is wrong is unknown; the estimator holds its state instead)."""
        self.implausible = False
        """True when the last sample had an implausible value or an inconsistent pair."""

    def reset(self) -> None:
        """Forget the accepted values (the counts stay)."""
        self._held = None
        self._quiet = False
        self._away = [0.0] * len(INPUTS)
        self._candidate = [math.nan] * len(INPUTS)
        self._confirm = [0] * len(INPUTS)
        self._since_accepted = [0.0] * len(INPUTS)
        self.faulted = False
        self.implausible = False

    def snapshot(self) -> PlausibilityState:
        """The held values, the time away from them and the counts as a frozen record."""
        return PlausibilityState(
            None if self._held is None else tuple(self._held), tuple(self._away),
            self.implausible, tuple(self.counts[name] for name in INPUTS),
            tuple(self._candidate), self.inconsistent, tuple(self._confirm),
            tuple(self._since_accepted), self.faulted,
        )

    def restore(self, state: PlausibilityState) -> None:
        """Continue from ``state``."""
        self._held = None if state.held is None else list(state.held)
        self._away = list(state.away)
        self.implausible = state.implausible
        self.counts.update(zip(INPUTS, state.counts, strict=True))
        self._candidate = list(state.candidate)
        self.inconsistent = state.inconsistent
        self._confirm = list(state.confirm) or [0] * len(INPUTS)
        self._since_accepted = list(state.since_accepted) or [0.0] * len(INPUTS)
        self.faulted = state.faulted
        self._quiet = self._held is not None and self._settled()  # as after reset() when None

    def check(self, sample: SensorSample, dt: float) -> SensorSample:
        """The sample with implausible values replaced; sets :attr:`implausible`.

        ``sample`` must be finite and ``dt`` [s] >= 0.
        """
        steering = sample.steering_wheel_angle
        yaw_rate = sample.yaw_rate
        lateral = sample.lateral_acceleration
        longitudinal = sample.longitudinal_acceleration
        speed = sample.vehicle_speed
        values = [steering, yaw_rate, lateral, longitudinal, speed]
        held = self._held
        if self._quiet and held is not None:  # the common case: every value plausible
            # unrolled: a loop over the inputs costs more (the hot path; docs/decisions/0004,
            # 'hot-path inlining')
            (max0, rate0, step0), (max1, rate1, step1), (max2, rate2, step2), (
                max3, rate3, step3), (max4, rate4, step4) = self._bounds
            held0, held1, held2, held3, held4 = held
            if not (abs(steering) > max0 or abs(steering - held0) > rate0 * dt + step0
                    or abs(yaw_rate) > max1 or abs(yaw_rate - held1) > rate1 * dt + step1
                    or abs(lateral) > max2 or abs(lateral - held2) > rate2 * dt + step2
                    or abs(longitudinal) > max3
                    or abs(longitudinal - held3) > rate3 * dt + step3
                    or abs(speed) > max4 or abs(speed - held4) > rate4 * dt + step4):
                self._held = values
                self.implausible = False
                return sample
        limits = self._limits
        implausible = False
        for i, name in enumerate(INPUTS):
            maximum, rate, step = self._bounds[i]
            value = values[i]
            if abs(value) > maximum:
                ok = False
            elif held is None:
                ok = True
            else:
                allowed = rate * dt + step
                ok = abs(value - held[i]) <= allowed
                if not ok:
                    candidate = self._candidate[i]
                    # away only while the rejected values agree with each other: a new level
                    self._away[i] = (self._away[i] + dt if abs(value - candidate) <= allowed
                                     else 0.0)  # (a NaN candidate compares False)
                    self._candidate[i] = value
                    if self._away[i] > limits.reanchor_time:
                        ok = True  # it stayed there: a real change, not a spike
            if ok and self._away[i] > limits.reanchor_time:
                self._away[i] = 0.0  # a new level: taken at once
                self._candidate[i] = math.nan
                self._confirm[i] = 0
            elif ok:
                self._away[i] = 0.0
                self._candidate[i] = math.nan
                if self._confirm[i] > 0 and held is not None:
                    # plausible again, but not yet confirmed: still the held value, flagged
                    self._confirm[i] -= 1
                    implausible = True
                    values[i] = held[i]
                    ok = False
            else:
                implausible = True
                self.counts[name] += 1
                self._confirm[i] = limits.confirm_samples
                values[i] = held[i] if held is not None else max(
                    -maximum, min(maximum, value))
            # how long this input's own values have not been used
            self._since_accepted[i] = 0.0 if ok else self._since_accepted[i] + dt
        self._held = values
        self.implausible = implausible
        self.faulted = max(self._since_accepted) > limits.hold_time
        self._quiet = self._settled()
        if not implausible:
            return sample
        return SensorSample(*values)

    def faulted_inputs(self) -> tuple[str, ...]:
        """The inputs implausible for longer than ``hold_time``, in :data:`INPUTS` order."""
        hold_time = self._limits.hold_time
        return tuple(name for name, since in zip(INPUTS, self._since_accepted, strict=True)
                     if since > hold_time)

    def _settled(self) -> bool:
        """No input away, unconfirmed, bridged or with a rejected candidate (a derived state:
        what :meth:`check`'s fast path needs; a value used in place of a sample's, dt > 0,
        leaves its input's time since accepted above 0)."""
        return not (any(self._away) or any(self._confirm)
                    or any(self._since_accepted)
                    or not all(math.isnan(c) for c in self._candidate))

    def consistent(self, sample: SensorSample) -> bool:
        """False (counted) when |a_y - u r| exceeds what a car can do: one of the three is
        wrong, which one is unknown."""
        if abs(sample.lateral_acceleration - sample.vehicle_speed * sample.yaw_rate) <= (
                self._limits.lateral_consistency):
            return True
        self.inconsistent += 1
        self.implausible = True
        return False
