"""An estimator's state as a frozen, versioned record, and its learned part as a state file.

- :class:`EstimatorState` is everything an estimator keeps between two steps (the observer
  state, its learned parameters, its filters, the bank estimator's delay line and means,
  the plausibility filter's held values): ``estimator.restore(estimator.snapshot())`` into a
  fresh estimator of the same vehicle continues bit for bit as the original would. It is
  what a SIGHUP reload carries over (:mod:`smo_can.daemon.loop`).
- :class:`LearnedState` is the part that outlives a restart: what the estimator has learned
  about the car and the road, not where the car is now (for the SMO: friction per axle,
  linear-range stiffness factors, residual bias, accelerometer gain error; for every
  estimator the bank estimator's bias and the yaw-rate offset learned at standstill).
  ``smo-can run --state FILE`` keeps it in a small JSON file (:mod:`smo_can.io.state_file`).

Both name the estimator and carry a fingerprint of the vehicle they belong to (the
``[vehicle]`` parameters, not its name or tuning), so a state is never restored into
another car. Pure data: no file, no CAN, no loop.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass

from smo_can.estimation.records import Estimate
from smo_can.estimation.trust import TrustState
from smo_can.estimation.vehicle import (
    ObserverTuning,
    VehicleConfig,
    VehicleParameters,
    physical_range,
)

STATE_VERSION = 1
"""Version of :class:`EstimatorState`, :class:`LearnedState` and the state file's layout."""


def _fingerprint(data: object) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def vehicle_fingerprint(vehicle: VehicleParameters) -> str:
    """A short hash of the ``[vehicle]`` parameters (the name is not part of it)."""
    return _fingerprint(dataclasses.asdict(vehicle))


def tuning_fingerprint(config: VehicleConfig) -> str:
    """A short hash of the tuning tables (``[stiffness_bounds]``, ``[observer]``,
    ``[bank_estimator]``)."""
    return _fingerprint([dataclasses.asdict(config.stiffness_bounds),
                         dataclasses.asdict(config.observer),
                         dataclasses.asdict(config.bank_estimator)])


class StateRejected(ValueError):
    """A state does not fit this estimator (another vehicle, version, estimator, bad values)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class StateFileMissing(StateRejected):
    """There is no state file (yet): the first start."""


@dataclass(frozen=True, slots=True)
class BankState:
    """:class:`smo_can.estimation.bank.BankBiasEstimator` between two updates."""

    bias: float
    """Output bias [m/s^2] (learned)."""
    learning: bool
    initialized: bool
    filtered_yaw_rate: float
    filtered_steering: float
    yaw_acceleration: float
    steering_rate: float
    quasi_steady_time: float
    learned_time: float
    fast_bias: float
    noise_variance: float
    pending: tuple[tuple[float, float, float, float], ...]
    """The delay line: (arrival time [s], a_y - u r_m [m/s^2], |u r_m| [m/s^2], dt [s])."""
    following: bool = False
    """The last update followed a change of the bank (``BankBiasEstimator.following``)."""


@dataclass(frozen=True, slots=True)
class YawRateOffsetState:
    """:class:`smo_can.estimation.yaw_offset.YawRateOffsetEstimator` between two updates."""

    offset: float = 0.0
    """Learned yaw-rate sensor offset [rad/s]."""
    standstill_time: float = 0.0
    """How long [s] the car has stood still."""
    learned_time: float = 0.0
    """Time [s] of the stops merged into the offset since construction or a reset."""
    trusted: bool = False
    """The current stop may still be learned from."""
    committed: bool = False
    """The current stop's mean has been merged."""
    filtered: float = math.nan
    """Low-passed reading of the current stop [rad/s] (NaN before its first)."""
    reference: float = math.nan
    """The low-passed reading when the stop's learning began [rad/s] (NaN before)."""
    released_sum: float = 0.0
    """Integral [rad] of the current stop's learned readings."""
    released_time: float = 0.0
    """Time [s] of the current stop's learned readings."""
    trail: tuple[tuple[float, float], ...] = ()
    """The stop's latest readings, not yet learned: (yaw rate [rad/s], dt [s])."""
    trail_time: float = 0.0
    """Time [s] the trail spans."""
    last_speed: float = 0.0
    """|speed| [m/s] last seen (across a dropout), from which the next stop is reached."""
    steering_limit: float = 0.0
    """Largest |road wheel angle| [rad] learned in the current stop."""


@dataclass(frozen=True, slots=True)
class PlausibilityState:
    """:class:`smo_can.estimation.plausibility.InputPlausibility` between two checks."""

    held: tuple[float, ...] | None
    """The last accepted value of each input (``INPUTS`` order), None before the first."""
    away: tuple[float, ...]
    """How long [s] each input has stayed away from its held value."""
    implausible: bool
    counts: tuple[int, ...]
    """Rejected values per input (``INPUTS`` order)."""
    candidate: tuple[float, ...]
    """The last rejected value of each input (NaN when none): a new level is taken only
    when the rejected values agree with each other for ``reanchor_time``."""
    inconsistent: int = 0
    """Samples whose a_y and u r disagreed beyond what a car can do."""
    confirm: tuple[int, ...] = ()
    """Plausible values each input still needs after a rejection before it is used again."""
    since_accepted: tuple[float, ...] = ()
    """How long [s] each input has been replaced by its held value."""
    faulted: bool = False
    """An input has been replaced for longer than ``hold_time``."""


@dataclass(frozen=True, slots=True)
class SlidingModeState:
    """What :class:`smo_can.estimation.observer.SlidingModeObserver` keeps beside the common state."""

    virtual_error: float
    """z [m/s]."""
    front_friction: float
    """Learned front axle friction coefficient [-]."""
    rear_friction: float
    """Learned rear axle friction coefficient [-]."""
    front_stiffness_factor: float
    """Learned front linear-range stiffness / nominal [-]."""
    rear_stiffness_factor: float
    """Learned rear linear-range stiffness / nominal [-]."""
    accelerometer_gain_error: float
    """Learned relative gain error of the lateral accelerometer [-]."""
    front_force: float
    rear_force: float
    measured_yaw_acceleration: float
    excitation_derivative: float
    excitation_yaw_acceleration: float
    last_measured_yaw_rate: float | None
    reference_yaw_rate: float
    saturation_evidence: float
    trust: TrustState | None = None
    """The trust bounds' and friction's state (None: not kept, as in a free-secant observer)."""
    dry_road: float = 0.0
    """How far [0..1] the road has recently shown a dry road's axle force (remembered)."""
    settling: int = 0
    """How far a restart has settled: 1 adaptation frozen, 2 adapting, invalid; 0 done."""
    settle_pinning: float = 0.0
    """Time constants [-] of the tire model's pull on v since the restart."""
    settle_time: float = 0.0
    """Time [s] since the restart (while settling)."""


@dataclass(frozen=True, slots=True)
class KinematicState:
    """What :class:`smo_can.estimation.baselines.KinematicObserver` keeps beside the common state."""

    longitudinal_velocity: float
    filtered_speed: float
    speed_derivative: float
    model: EstimatorState
    """The fixed-stiffness model observer it blends with near zero yaw rate."""


@dataclass(frozen=True, slots=True)
class SensorWatchState:
    """What :class:`smo_can.estimation.sensor_watch.SensorWatch` keeps between two samples."""

    inputs: tuple[tuple[float, ...], ...] = ()
    """Per watched input: (value, time unchanged, reference range low/high, second range
    low/high, quantum, mean square change, noise learning time); () as after reset()."""
    references: tuple[float, ...] | None = None
    """The low-passed (a_y / u - r, steady-state yaw rate - r, u r - a_y)."""
    counts: tuple[int, ...] = ()
    stuck: str | None = None


@dataclass(frozen=True, slots=True)
class YawDriftState:
    """What :class:`smo_can.estimation.yaw_drift.YawRateDriftCheck` keeps between samples."""

    baseline: float = 0.0
    """[rad/s] the residual's slow mean."""
    fast: float = 0.0
    """[rad/s] the residual's fast mean."""
    learned: float = 0.0
    """[s] qualifying time seen."""
    steering: float = math.nan
    """[rad] the last steering wheel angle (NaN: none since a gap)."""
    steering_rate: float = 0.0
    """[rad/s] the low-passed steering wheel rate."""
    offset: float = 0.0
    """[rad/s] the yaw-rate offset taken out of the last sample."""
    drifting: bool = False
    ticks: int = 0
    reference: float = math.nan
    """[rad/s] the steady-state yaw rate, lagged (NaN: none since a gap)."""
    reference_rate: float = math.inf
    """[rad/s^2] its low-passed rate of change (infinite: none since a gap)."""
    kinematic: float = 0.0
    """[rad/s] the slow mean of ``r - a_y / u`` on the same samples as the baseline."""


@dataclass(frozen=True, slots=True)
class EstimatorState:
    """Everything an :class:`smo_can.estimation.base.EstimatorBase` keeps between two steps."""

    version: int
    """:data:`STATE_VERSION` of the code that took it."""
    estimator: str
    """The estimator's name (``smo``, ``fw``, ...)."""
    vehicle: str
    """:func:`vehicle_fingerprint` of the vehicle it belongs to."""
    vehicle_name: str
    tuning: str
    """:func:`tuning_fingerprint` of the tuning it ran with."""
    lateral_velocity: float
    yaw_rate: float
    front_cornering_stiffness: float
    """[N/rad]: the model's secant stiffness (saturating tires) or the adapted one."""
    rear_cornering_stiffness: float
    virtual_lateral_velocity: float
    bias_correction: float
    """Residual bias [m/s^2] learned on top of the bank estimator's."""
    recovering: float
    active: bool
    last: Estimate | None
    previous_sample: tuple[float, float, float, float, float] | None
    """The previous sensor sample (``SensorSample`` field order)."""
    previous_yaw_rate: float | None
    yaw_acceleration: float
    bank: BankState
    plausibility: PlausibilityState
    own: SlidingModeState | KinematicState | None = None
    """The estimator's own part (None: it has none)."""
    interrupted: bool = False
    """An input was faulted (implausible too long) or inconsistent: restart on the next step."""
    bias_handed_over: float = 0.0
    """Residual bias [m/s^2] handed over to the bank estimator in its first learning."""
    bias_stand_in: bool = True
    """The residual bias stands in for the bank estimator: until the bank estimator's first
    learning is over (never for a residual bias restored with the learned values)."""
    yaw_rate_offset: YawRateOffsetState = YawRateOffsetState()
    """The yaw-rate offset learner (standstill)."""
    sensor_watch: SensorWatchState = SensorWatchState()
    """The stuck-input watch."""
    yaw_drift: YawDriftState = YawDriftState()
    """The yaw-rate drift check."""
    degraded: bool = False
    """The last steps propagated v without the steering angle."""
    degraded_time: float = 0.0
    """[s] propagated so since the last full sample."""
    held_time: float = 0.0
    """[s] of the steps held since the last full sample."""


@dataclass(frozen=True, slots=True)
class LearnedState:
    """The learned part of an estimator's state: what a restart resumes from."""

    version: int
    estimator: str
    vehicle: str
    """:func:`vehicle_fingerprint` of the vehicle it belongs to."""
    vehicle_name: str
    tuning: str
    """:func:`tuning_fingerprint` of the tuning it was learned with (informative)."""
    values: tuple[tuple[str, float], ...]
    """(name, value) of each learned parameter, SI (see the estimator's ``learned()``)."""

    def as_dict(self) -> dict[str, float]:
        """The learned values by name."""
        return dict(self.values)


def check_identity(version: object, estimator: object, vehicle: object,
                   expected: LearnedState | EstimatorState) -> None:
    """Raise :class:`StateRejected` unless version, estimator and vehicle are ``expected``'s."""
    if version != STATE_VERSION:
        raise StateRejected(f"version {version!r}, expected {STATE_VERSION}")
    if estimator != expected.estimator:
        raise StateRejected(f"state of the {estimator!r} estimator, this one is "
                            f"{expected.estimator!r}")
    if vehicle != expected.vehicle:
        raise StateRejected(f"another vehicle (fingerprint {vehicle!r}, this one is "
                            f"{expected.vehicle!r} of {expected.vehicle_name!r})")


LATER_LEARNED_VALUES: dict[str, float] = {"yaw_rate_offset": 0.0}
"""Learned values added after :data:`STATE_VERSION` first shipped, with what a state that
lacks them (written before) means: nothing learned. Such a state is taken, not refused."""

CLAMPED_LEARNED_VALUES: dict[str, float] = {
    "yaw_rate_offset": physical_range(ObserverTuning, "standstill_yaw_rate_offset_limit")[1],
}
"""Learned values clamped into the running tuning's bounds instead of refused, with their
physical limit (the largest bound any tuning may set, in the value's unit): a sensor's
property that a tuning may bound more tightly (``standstill_yaw_rate_offset_limit``, whose 0
turns the learning off). Beyond its physical limit a value is no sensor's (1e308 rad/s): the
whole state is refused, never clamped to a limit and used. Any other value out of bounds
refuses the whole state."""


def finite_number(value: object) -> float | None:
    """``value`` as a float if it is a finite real number (not a bool), else None (a string,
    NaN, or an integer too large for a float such as 10**400)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def _not_a_value(name: str, value: object) -> StateRejected:
    """Why ``value`` (not a :func:`finite_number`) is refused."""
    if isinstance(value, int) and not isinstance(value, bool):
        return StateRejected(f"{name} = an integer of {value.bit_length()} bits, too large for "
                             "a number")
    if isinstance(value, float):
        return StateRejected(f"{name} = {value!r} is not finite")
    return StateRejected(f"{name} = {value!r} is not a number")


def normalized_values(values: Mapping[str, object],
                      bounds: Mapping[str, tuple[float, float]]) -> dict[str, object]:
    """``values`` with the :data:`LATER_LEARNED_VALUES` of ``bounds`` that it lacks, and the
    finite :data:`CLAMPED_LEARNED_VALUES` within their physical limit clamped into
    ``bounds`` (then :func:`check_values` them). Raises :class:`StateRejected` for one
    beyond its physical limit."""
    normalized = {**{name: value for name, value in LATER_LEARNED_VALUES.items()
                     if name in bounds and name not in values}, **values}
    for name, limit in CLAMPED_LEARNED_VALUES.items():
        value = finite_number(normalized.get(name))
        if name not in bounds or value is None:
            continue  # refused by check_values, if at all
        if abs(value) > limit:
            raise StateRejected(f"{name} = {value!r} outside its physical range "
                                f"[{-limit!r}, {limit!r}] (refused, not clamped)")
        low, high = bounds[name]
        normalized[name] = low if value < low else high if value > high else value
    return normalized


def check_values(values: Mapping[str, object], bounds: Mapping[str, tuple[float, float]]) -> None:
    """Raise :class:`StateRejected` unless ``values`` are the finite, in-bounds numbers of
    exactly the names of ``bounds``."""
    missing = [name for name in bounds if name not in values]
    unknown = sorted(name for name in values if name not in bounds)
    if missing or unknown:
        raise StateRejected(
            "learned values of another kind"
            + (f", missing {', '.join(missing)}" if missing else "")
            + (f", unexpected {', '.join(unknown)}" if unknown else ""))
    for name, (low, high) in bounds.items():
        value = finite_number(values[name])
        if value is None:
            raise _not_a_value(name, values[name])
        if not low <= value <= high:
            raise StateRejected(f"{name} = {value!r} outside its tuning bounds [{low!r}, {high!r}]")
