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

from dataclasses import dataclass, field

from smo_can.estimation.records import SensorSample
from smo_can.estimation.state import PlausibilityState

INPUTS = ("steering_wheel_angle", "yaw_rate", "lateral_acceleration",
          "longitudinal_acceleration", "vehicle_speed")
"""The checked inputs, in :class:`SensorSample` order."""


@dataclass(frozen=True, slots=True)
class InputLimit:
    """What one input can physically do: |value| <= maximum, |change| <= rate * dt + step."""

    maximum: float
    """Largest magnitude [unit of the input]."""
    rate: float
    """Largest rate of change [unit/s]."""
    step: float
    """Allowed change on top of rate * dt between two samples (noise) [unit]."""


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
    """How long [s] a value must stay away from the held one to be taken as a real change."""


class InputPlausibility:
    """Replaces physically impossible input values by the last accepted ones."""

    __slots__ = ("_away", "_held", "_limits", "counts", "implausible")

    def __init__(self, limits: PlausibilityLimits | None = None) -> None:
        self._limits = limits or PlausibilityLimits()
        self._held: list[float] | None = None
        self._away = [0.0] * len(INPUTS)
        self.counts = dict.fromkeys(INPUTS, 0)
        """Rejected values per input since construction."""
        self.implausible = False
        """True when the last sample had an implausible value."""

    def reset(self) -> None:
        """Forget the accepted values (the counts stay)."""
        self._held = None
        self._away = [0.0] * len(INPUTS)
        self.implausible = False

    def snapshot(self) -> PlausibilityState:
        """The held values, the time away from them and the counts as a frozen record."""
        return PlausibilityState(
            None if self._held is None else tuple(self._held), tuple(self._away),
            self.implausible, tuple(self.counts[name] for name in INPUTS),
        )

    def restore(self, state: PlausibilityState) -> None:
        """Continue from ``state``."""
        self._held = None if state.held is None else list(state.held)
        self._away = list(state.away)
        self.implausible = state.implausible
        self.counts.update(zip(INPUTS, state.counts, strict=True))

    def check(self, sample: SensorSample, dt: float) -> SensorSample:
        """The sample with implausible values replaced; sets :attr:`implausible`.

        ``sample`` must be finite and ``dt`` [s] >= 0.
        """
        values = [sample.steering_wheel_angle, sample.yaw_rate, sample.lateral_acceleration,
                  sample.longitudinal_acceleration, sample.vehicle_speed]
        limits = self._limits
        held = self._held
        implausible = False
        for i, name in enumerate(INPUTS):
            limit: InputLimit = getattr(limits, name)
            value = values[i]
            if abs(value) > limit.maximum:
                ok = False
            elif held is None:
                ok = True
            else:
                ok = abs(value - held[i]) <= limit.rate * dt + limit.step
                if not ok:
                    self._away[i] += dt
                    if self._away[i] > limits.reanchor_time:
                        ok = True  # it stayed there: a real change, not a spike
            if ok:
                self._away[i] = 0.0
            else:
                implausible = True
                self.counts[name] += 1
                values[i] = held[i] if held is not None else max(
                    -limit.maximum, min(limit.maximum, value))
        self._held = values
        self.implausible = implausible
        if not implausible:
            return sample
        return SensorSample(*values)
