"""What a replay learned about the car's tires, as a vehicle TOML (no I/O, no CAN).

The observer learns the linear-range cornering stiffness of each axle as a factor ``k`` on
the TOML's (docs/observer.md), from the transients of dry-road corners. A TOML guessed from
a data sheet or from openpilot's scaling is often 30% off; one replay of a capture with
enough corners tells by how much, and the TOML it implies (each stiffness times its ``k``)
starts the next drive where this one ended. A corner is counted each time |a_y|, low-passed,
reaches ``CORNER_ACCELERATION`` after a_y has been below ``CORNER_REARM`` on that side (valid
ticks only): k learns at corner entries and exits on a dry road's forces (measured in
docs/accuracy.md, "A TOML corrected by a replay").
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from smo_can.estimation.vehicle import VehicleConfig
from smo_can.tuning.grid import tuned_vehicle_toml

CORNER_ACCELERATION = 4.0
"""|a_y| [m/s^2] at which a corner is counted: about where an axle carries a dry road's force
(``linear_margin_onset_force`` 0.4), the only place the linear-range stiffness learns."""
CORNER_REARM = 2.0
"""a_y [m/s^2] on the last corner's side below which the next corner may be counted
(hysteresis against noise; a slalom's next turn passes it)."""
CORNER_FILTER_TIME = 0.3
"""Time constant [s] of the low-pass on a_y the corners are counted on."""
ENOUGH_CORNERS = 8
"""Dry corners, and ``ENOUGH_CORNERING`` seconds in them, after which the learned factors have
settled (docs/accuracy.md: the lapping drives' 9-11 corners and 75-81 s took a TOML 30-40%
off to within 13%; the SUV track's 5 corners and 44 s and the slalom's 10 and 4 s about half
way, the circle's 1 and 20 s nothing)."""
ENOUGH_CORNERING = 60.0
"""Seconds [s] of valid ticks with |a_y| (low-passed) at ``CORNER_ACCELERATION`` or more."""
KEEP_BAND = 0.15
"""A learned factor within 1 +- this is the TOML's stiffness as well as it can be told: on
the library's drives with the true stiffness in the TOML, k ends at 0.89-1.05."""


class CornerCounter:
    """Counts dry-road corners over consecutive blocks of ticks (the filter and the hysteresis
    carry from one block to the next)."""

    def __init__(self) -> None:
        self.corners = 0
        self.cornering_time = 0.0
        """[s] of valid ticks with the low-passed |a_y| at CORNER_ACCELERATION or more."""
        self._armed = True
        self._side = 0.0
        """The sign of the last corner's a_y (0 before the first)."""
        self._filtered = 0.0
        self._last_time: float | None = None

    def add(self, time: np.ndarray, lateral_acceleration: np.ndarray,
            valid: np.ndarray) -> None:
        """Count the corners in the next ticks: their times [s], the measured a_y [m/s^2] (NaN
        where stale) and the estimate's validity (0/1): invalid ticks count nothing, not even
        their time. a_y is low-passed over ``CORNER_FILTER_TIME`` first (a vibrating
        accelerometer, 1 m/s^2 RMS, would cross the thresholds within a corner); a slalom's
        every turn is a corner."""
        armed, side, corners = self._armed, self._side, self.corners
        filtered, last, cornering = self._filtered, self._last_time, self.cornering_time
        for t, a, v in zip(time.tolist(), lateral_acceleration.tolist(), valid.tolist(),
                           strict=True):
            if not v >= 0.5 or math.isnan(a):  # (an invalid tick, or a NaN flag)
                last = None  # (a silence or a fault counts no time; the filter holds)
                continue
            step = 0.0 if last is None else max(0.0, t - last)
            last = t
            filtered += step / (CORNER_FILTER_TIME + step) * (a - filtered)
            in_corner = abs(filtered) >= CORNER_ACCELERATION
            if in_corner:
                cornering += step
            if armed and in_corner:
                corners += 1
                armed = False
                side = 1.0 if filtered > 0.0 else -1.0
            elif side * filtered < CORNER_REARM:  # (out of the corner, or into the next one)
                armed = True
        self._armed, self._side, self.corners = armed, side, corners
        self._filtered, self._last_time, self.cornering_time = filtered, last, cornering


@dataclass(frozen=True)
class LearnedStiffness:
    """The linear-range stiffness factors a run ended with and the stiffnesses they imply."""

    front_factor: float
    """Learned k of the front axle [-] (1: the TOML's stiffness)."""
    rear_factor: float
    """Learned k of the rear axle [-]."""
    front_cornering_stiffness: float
    """The TOML's front stiffness times its factor [N/rad, per axle]."""
    rear_cornering_stiffness: float
    """The TOML's rear stiffness times its factor [N/rad, per axle]."""
    corners: int
    """Dry-road corners the run had (:class:`CornerCounter`)."""
    cornering_time: float = 0.0
    """[s] the run spent in them (:attr:`CornerCounter.cornering_time`)."""
    at_limit: bool = False
    """A factor ended at its projection box's edge (``[stiffness_bounds]``): the TOML is off by
    more than the learner may correct in one run."""

    @property
    def settled(self) -> bool:
        """True when the run had :data:`ENOUGH_CORNERS` and :data:`ENOUGH_CORNERING` for the
        factors to be read."""
        return self.corners >= ENOUGH_CORNERS and self.cornering_time >= ENOUGH_CORNERING

    @property
    def worth_applying(self) -> bool:
        """True when a factor is outside 1 +- :data:`KEEP_BAND`: the TOML is measurably off."""
        return any(abs(f - 1.0) > KEEP_BAND for f in (self.front_factor, self.rear_factor))

    @property
    def applies(self) -> bool:
        """True when the summary says to correct the TOML (:attr:`advice` "apply" or "apply,
        replay again"): only then does ``--learned-toml`` write the learned stiffnesses. With
        too few corners they are the run's noise; within the band, applying them is as likely
        to hurt as to help (docs/accuracy.md: the dry track's "keep" 0.11 -> 0.14 deg)."""
        return self.settled and self.worth_applying

    @property
    def advice(self) -> str:
        """What to do with the factors, in a word: one of :data:`VERDICTS`' keys."""
        if not self.settled:
            return "too few corners"
        if not self.worth_applying:
            return "keep"
        return "apply, replay again" if self.at_limit else "apply"


def learned_stiffness(config: VehicleConfig, factors: tuple[float, float] | None,
                      counter: CornerCounter) -> LearnedStiffness | None:
    """The :func:`~smo_can.estimation.findings.stiffness_factors` of a run with ``config``
    applied to its stiffnesses, with ``counter``'s corners; None without factors."""
    if factors is None:
        return None
    front, rear = factors
    bounds = config.stiffness_bounds
    edges = (bounds.linear_min_fraction, bounds.max_fraction)
    at_limit = any(abs(f - edge) < 1e-6 for f in (front, rear) for edge in edges)
    return LearnedStiffness(front, rear, front * config.vehicle.front_cornering_stiffness,
                            rear * config.vehicle.rear_cornering_stiffness, counter.corners,
                            counter.cornering_time, at_limit)


VERDICTS = {
    "too few corners": f"too few to tell ({ENOUGH_CORNERS} corners and {ENOUGH_CORNERING:.0f} s "
                       "in them settle it): not yet a measurement",
    "keep": f"within {KEEP_BAND:.0%} of the TOML: keep it",
    "apply": "the TOML is off: correct it (--learned-toml)",
    "apply, replay again": "the TOML is off by more than one run corrects (a factor at its "
                           "limit): correct it (--learned-toml) and replay again with the "
                           "corrected one",
}
"""The summary's sentence for each :attr:`LearnedStiffness.advice`."""


def verdict(learned: LearnedStiffness, writing: bool = False) -> str:
    """What to make of the factors: too few corners, keep the TOML, or correct it (without
    the flag that does it when ``writing``: the run is already doing it)."""
    text = VERDICTS[learned.advice]
    return text.replace(" (--learned-toml)", "") if writing else text


def corners_text(learned: LearnedStiffness) -> str:
    """``9 dry corners (75 s)``, ``1 dry corner (0 s)``."""
    plural = "" if learned.corners == 1 else "s"
    return f"{learned.corners} dry corner{plural} ({learned.cornering_time:.0f} s)"


def describe(learned: LearnedStiffness, writing: bool = False) -> str:
    """One summary line: the factors, the stiffnesses, the corners and what to make of it
    (``writing``: --learned-toml was given)."""
    return (f"learned linear-range stiffness x{learned.front_factor:.2f} front, "
            f"x{learned.rear_factor:.2f} rear of the TOML's, i.e. "
            f"{learned.front_cornering_stiffness:.0f} / {learned.rear_cornering_stiffness:.0f}"
            f" N/rad per axle, over {corners_text(learned)}: {verdict(learned, writing)}")


def _comment(text: str) -> str:
    """``text`` safe in a TOML comment: no newline, control character or lone surrogate (a
    file name may hold any), escaped as Python does (``ascii``)."""
    return ascii(text)[1:-1]


def learned_vehicle_toml(config: VehicleConfig, explicit: Mapping[str, Any],
                         learned: LearnedStiffness, header: Sequence[str] = ()) -> str:
    """``config``'s vehicle TOML with both cornering stiffnesses replaced by the learned ones
    (the tuning tables as ``explicit`` set them; what smo-can does not read, comments and
    other tools' keys, is not copied); it reads back to that configuration. Raises
    :class:`~smo_can.errors.ConfigError` for a stiffness outside its physical range."""
    vehicle = dataclasses.replace(
        config.vehicle, front_cornering_stiffness=float(round(learned.front_cornering_stiffness)),
        rear_cornering_stiffness=float(round(learned.rear_cornering_stiffness)))
    return tuned_vehicle_toml(dataclasses.replace(config, vehicle=vehicle), explicit, (),
                              [_comment(line) for line in header])
