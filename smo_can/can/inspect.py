"""What a capture says about a CAN mapping: per role, and the inputs against each other.

The first thing to run on a new car (``smo-can inspect LOG --config CAN.toml``). The log is
decoded as a replay decodes it; then, per mapped role: its message's frames, period and
jitter, its values in SI units, its rejects (each with the message, the signal and a
value), its stale ticks. Then the checks the data make of the mapping
(:mod:`smo_can.estimation.consistency` over the whole log: the signs and gains of steering,
yaw rate and the accelerations against each other and, where the DBC has them, the rear
wheel speeds), the yaw-rate offset at standstill, the a_y offset on straights, the speed
against the wheel speeds, and the checksums a message carries but the mapping leaves
unchecked. Every finding comes with its fix; every period not pinned with the TOML line
that pins it.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, cast

import can
import numpy as np
from cantools.database.can import Message
from cantools.database.errors import Error as CantoolsError

from smo_can.can.checksums import ALGORITHMS, CHECKSUM_NAME, WITHOUT_DATA_ID, make_checksum
from smo_can.can.config import CanConfig, SignalMapping
from smo_can.can.draft import DIMENSIONS, UNIT_SCALES, unit_scale, wheel_position
from smo_can.can.layout import bit_field
from smo_can.can.periods import MeasuredPeriod, period_of
from smo_can.can.ranges import dbc_range, decorative_reason
from smo_can.can.replay import ReplayResult, complete_rows, log_filter, replay
from smo_can.can.tick import TickProcessor
from smo_can.errors import ConfigError
from smo_can.estimation.consistency import (
    WHEELS,
    MappingConsistency,
    PairCheck,
    findings,
    sign_witnesses,
)
from smo_can.estimation.plausibility import INPUTS, PlausibilityLimits
from smo_can.estimation.records import SensorSample
from smo_can.estimation.registry import make_estimator
from smo_can.estimation.roles import ROLE_UNITS, SENSOR_ROLES
from smo_can.estimation.vehicle import VehicleConfig, steady_state_yaw_rate
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import FrameFilter, read_log

REJECT_SHARE = 0.01
"""A kind of reject on more than this share of its message's frames is a finding."""
STALE_SHARE = 0.05
"""A role stale on more than this share of the ticks (after the first complete one) is one."""
SPEED_GAIN_TOLERANCE = 0.05
"""The speed against the rear wheels' mean: a finding beyond this relative gain error."""
STRAIGHT_YAW_RATE = 0.01
"""|r| [rad/s] below which a row at speed counts as straight driving (a_y offset)."""
YAW_OFFSET_LIMIT = math.radians(0.5)
"""[rad/s] a yaw-rate offset on straights beyond which it is a finding: the observer learns
one only at a stop, and a probe's 2-3 deg/s gave valid estimates 5-9 deg off."""
LATERAL_OFFSET_LIMIT = 0.5
"""|a_y - u r| [m/s^2] on straights beyond which the offset is a finding (a bank of 3 deg:
a sensor's zero or its mounting, worth a look)."""
STEERING_OFFSET_LIMIT = math.radians(10.0)
"""[rad] the steering wheel's median on straights (picked by the yaw rate and a_y) beyond
which it is an offset: a car's wheel sits within a few degrees of centre driving straight
(the library's drives: 0.0, the sensor_offset drive -0.85 deg); a probe's 0.5 rad (29 deg)
offset read 'agree'."""
STANDSTILL_SPEED = 0.05
"""Rows below this speed [m/s] are standstill (the yaw-rate offset)."""
KEPT_FRAMES = 400
"""Frames kept per message for the checksum trials."""
TRIAL_FRAMES = 20
"""Distinct frames of the DBC's length a checksum trial needs to name a family: 20 frames
pass a 4-bit checksum by chance once in 16^20; frames all alike say nothing (a steering
sensor's all-zero frames on a straight pass a nibble sum)."""

_TRIED = tuple(a for a in ALGORITHMS if not a.startswith("autosar-"))
"""Checksum families a trial can check without a data ID (the AUTOSAR profiles need one, or
P2 a list of 16)."""


@dataclass(frozen=True)
class RoleReport:
    """One mapped role in the capture."""

    role: str
    message: str
    signals: tuple[str, ...]
    frames: int
    """Frames of its message in the log."""
    period: MeasuredPeriod | None
    """Over the whole log (None: fewer than two frames)."""
    values: tuple[float, float, float, float, float] | None
    """min, 1st, 50th, 99th percentile, max [SI] over the ticks it was fresh (a mapped wheel
    speed, which has no per-tick column: over its frames in range; None: none)."""
    stale_ticks: int | None

    def describe(self) -> str:
        """One line per role."""
        unit = ROLE_UNITS[self.role]
        period = ("no period" if self.period is None else
                  f"period {1e3 * self.period.period:.3g} ms (jitter "
                  f"{1e3 * self.period.jitter:.2g} ms)")
        values = ("no value" if self.values is None else
                  "min/p1/p50/p99/max " + "/".join(f"{v:.4g}" for v in self.values) + f" {unit}")
        stale = "" if self.stale_ticks is None else f", stale {self.stale_ticks} ticks"
        return (f"{self.role}: {self.message}.{'+'.join(self.signals)}: {self.frames} frames, "
                f"{period}, {values}{stale}")


@dataclass(frozen=True)
class Issue:
    """A finding: what the data say is wrong, and what to change."""

    subject: str
    text: str
    fix: str

    def describe(self) -> str:
        return f"{self.subject}: {self.text}\n    fix: {self.fix}"


@dataclass
class Inspection:
    """What :func:`inspect_log` found."""

    result: ReplayResult
    processor: TickProcessor
    roles: list[RoleReport]
    checks: dict[str, PairCheck]
    issues: list[Issue] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    pins: list[str] = field(default_factory=list)
    """TOML lines that pin the measured periods."""
    unjudged: str = ""
    """Why the signs could not be checked (empty: they were)."""


@dataclass
class _Tee:
    """What inspect keeps of the frames on their way to the replay: every frame time per
    ID, the first frames of each (checksum trials), every frame of the IDs in ``whole`` (the
    wheels; a mapped multiplexed message, whose pages are told apart frame by frame to time
    each page over the whole capture)."""

    whole: frozenset[tuple[int, bool]] = frozenset()
    times: dict[tuple[int, bool], list[float]] = field(default_factory=dict)
    kept: dict[tuple[int, bool], list[bytes]] = field(default_factory=dict)

    def watch(self, messages: Iterator[can.Message]) -> Iterator[can.Message]:
        times, kept, whole = self.times, self.kept, self.whole
        for message in messages:
            if not (message.is_error_frame or message.is_remote_frame):
                key = (message.arbitration_id, message.is_extended_id)
                times.setdefault(key, []).append(message.timestamp)
                frames = kept.setdefault(key, [])
                if key in whole or len(frames) < KEPT_FRAMES:
                    frames.append(bytes(message.data))
            yield message


@dataclass(frozen=True)
class _Wheels:
    """Where the rear wheel speeds are (mapped, or found by name in the DBC)."""

    message: Message
    left: str
    right: str
    scale: tuple[float, float]
    """SI per DBC unit, (rear left, rear right): each mapped wheel its own (a probe's left
    wheel in mph beside a right one in km/h was decoded with the left's, and its fix was a
    wrong scale for the right)."""
    offset: tuple[float, float]
    """[m/s], likewise."""
    how: str

    @property
    def key(self) -> tuple[int, bool]:
        return self.message.frame_id, bool(self.message.is_extended_frame)


def find_rear_wheels(config: CanConfig) -> _Wheels | None:
    """The rear wheel speeds: the mapped roles, else a DBC message with one wheel-speed
    signal per rear wheel (by name: WHEEL_SPEED_RL, WHL_SPD_RR, ESP_HL_Radgeschw_02 ...) in
    a unit known here."""
    left = config.inputs.get("wheel_speed_rear_left")
    right = config.inputs.get("wheel_speed_rear_right")
    if left is not None and right is not None:
        if left.message != right.message:
            return None
        return _Wheels(config.database.get_message_by_name(left.message), left.signal,
                       right.signal, (left.scale, right.scale), (left.offset, right.offset),
                       "mapped")
    for message in config.database.messages:
        speeds = [s for s in message.signals if re.search(r"(?i)(wheel|whl|rad)", s.name)
                  and re.search(r"(?i)(speed|spd|geschw|vel)", s.name)]
        lefts = [s for s in speeds if wheel_position(s.name, True)]
        rights = [s for s in speeds if wheel_position(s.name, False)]
        if len(lefts) != 1 or len(rights) != 1:
            continue
        scale = unit_scale(lefts[0])
        if scale in DIMENSIONS["vehicle_speed"]:
            return _Wheels(message, lefts[0].name, rights[0].name, (scale, scale), (0.0, 0.0),
                           f"found by name in the DBC: {message.name}.{lefts[0].name} / "
                           f"{rights[0].name} [{lefts[0].unit}]")
    return None


def _accepted(message: Message, name: str) -> tuple[float, float]:
    """The range a wheel speed found by name is taken in [DBC unit]: its DBC range unless
    that is decoration (Toyota's 16-bit field carries a flag in its top bit: a value past
    the range is no speed)."""
    signal = message.get_signal_by_name(name)
    if decorative_reason(signal) is not None:
        return -math.inf, math.inf
    return dbc_range(signal)


def _wheel_series(wheels: _Wheels, tee: _Tee) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times, rear left, rear right) [s, m/s] of every wheel-speed frame that decodes with
    both speeds in their accepted range."""
    times, lefts, rights = [], [], []
    left_low, left_high = _accepted(wheels.message, wheels.left)
    right_low, right_high = _accepted(wheels.message, wheels.right)
    for t, data in zip(tee.times.get(wheels.key, []), tee.kept.get(wheels.key, []),
                       strict=False):
        try:
            decoded = wheels.message.decode_simple(data, decode_choices=False)
        except Exception:
            continue
        left, right = float(decoded[wheels.left]), float(decoded[wheels.right])  # type: ignore[arg-type]
        if not (left_low <= left <= left_high and right_low <= right <= right_high):
            continue
        times.append(t)
        lefts.append(left * wheels.scale[0] + wheels.offset[0])
        rights.append(right * wheels.scale[1] + wheels.offset[1])
    return np.asarray(times), np.asarray(lefts), np.asarray(rights)


def _at_ticks(ticks: np.ndarray, times: np.ndarray, values: np.ndarray, fresh: float
              ) -> np.ndarray:
    """The latest value at or before each tick, NaN where older than ``fresh`` [s]."""
    if times.size == 0:
        return np.full(ticks.shape, np.nan)
    index = np.searchsorted(times, ticks, side="right") - 1
    picked = values[np.clip(index, 0, None)]
    age = ticks - times[np.clip(index, 0, None)]
    return np.where((index >= 0) & (age <= fresh), picked, np.nan)


# --- the report ------------------------------------------------------------------------------


def _percentiles(values: np.ndarray) -> tuple[float, float, float, float, float] | None:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return None
    low, p1, p50, p99, high = np.percentile(finite, [0.0, 1.0, 50.0, 99.0, 100.0])
    return float(low), float(p1), float(p50), float(p99), float(high)


def _page_stamps(message: Message, signal: str, stamps: list[float], frames: list[bytes]
                 ) -> list[float]:
    """The frame times of ``signal``'s page of a multiplexed ``message`` (a page's period is
    the mapping's, the message's own is shorter: other_layout's CHASSIS_SENSORS sends each of
    its two pages every 10 ms, the message every 5 ms), over the frames kept; all ``stamps``
    for a message without pages."""
    field = message.get_signal_by_name(signal)
    if not field.multiplexer_ids or field.multiplexer_signal is None:
        return stamps
    # (the multiplexer's bits alone, not a cantools decode per frame: every frame is kept)
    selector = message.get_signal_by_name(field.multiplexer_signal)
    bits = bit_field(selector, message.length)
    order: Literal["little", "big"] = (
        "little" if selector.byte_order == "little_endian" else "big")
    pages, length = frozenset(field.multiplexer_ids), message.length
    return [t for t, data in zip(stamps, frames, strict=False)
            if len(data) == length and (int.from_bytes(data, order) >> bits.start) & bits.mask
            in pages]


def _raw(message: Message, data: bytes) -> dict[str, int] | None:
    """The raw values of a frame of ``message`` (None: a frame cantools cannot decode)."""
    try:
        return cast("dict[str, int]", message.decode(data, decode_choices=False, scaling=False))
    except (CantoolsError, ValueError, KeyError):
        return None


def _period(role: str, mapping: SignalMapping, config: CanConfig, tee: _Tee
            ) -> MeasuredPeriod | None:
    settings = config.messages[mapping.message]
    key = (settings.frame_id, settings.extended)
    stamps = _page_stamps(config.database.get_message_by_name(mapping.message),
                          mapping.signals[0], tee.times.get(key, []), tee.kept.get(key, []))
    if len(stamps) < 2:
        return None
    period, jitter = period_of(np.diff(np.asarray(stamps)).tolist())
    return MeasuredPeriod(role, mapping.message, period, jitter, len(stamps) - 1,
                          settings.period)


def _role_reports(config: CanConfig, result: ReplayResult, tee: _Tee) -> list[RoleReport]:
    drive = result.drive
    started = np.flatnonzero(complete_rows(drive))
    after = slice(int(started[0]) if started.size else len(drive), None)
    reports = []
    for role, mapping in config.inputs.items():
        settings = config.messages[mapping.message]
        column = drive.column(role) if role in SENSOR_ROLES else None
        reports.append(RoleReport(
            role, mapping.message, mapping.signals,
            len(tee.times.get((settings.frame_id, settings.extended), [])),
            _period(role, mapping, config, tee),
            None if column is None else _percentiles(column),
            None if column is None else int(np.count_nonzero(~np.isfinite(column[after]))),
        ))
    return reports


def _consistency(vehicle: VehicleConfig, result: ReplayResult, wheels: tuple[np.ndarray, ...]
                 | None, track_width: float | None) -> tuple[dict[str, PairCheck], str | None]:
    """The pairs of inputs over the whole log (every tick with every input fresh), and the
    fast contradiction the log showed where a_y's pair does not agree over it (replay and
    the daemon flag a log by it before the pairs can judge: a short log)."""
    drive = result.drive
    monitor = MappingConsistency(vehicle.vehicle, memory=math.inf, track_width=track_width)
    columns = [drive.steering_wheel_angle, drive.yaw_rate, drive.lateral_acceleration,
               drive.longitudinal_acceleration, drive.vehicle_speed]
    rows = np.column_stack(columns).tolist()
    times = drive.time.tolist()
    left, right = (None, None) if wheels is None else (wheels[0].tolist(), wheels[1].tolist())
    for k in range(1, len(times)):
        pair = None if left is None or right is None else (left[k], right[k])
        if pair is not None and not (math.isfinite(pair[0]) and math.isfinite(pair[1])):
            pair = None
        monitor.update(SensorSample(*rows[k]), times[k] - times[k - 1], pair)
    checks = monitor.checks()
    return checks, monitor.confirm(checks)


_WHAT_IS_WRONG = {
    "sign": "its sign is flipped",
    "stuck": "it stays flat while what it is compared with changes: a stuck sensor, or a signal "
             "that is not it",
    "unrelated": "it does not follow the car at all: the wrong signal (a_x and a_y swapped?)",
}
OTHER_TWO = {"steering_wheel_angle": ("yaw_rate", "lateral_acceleration"),
              "lateral_acceleration": ("yaw_rate", "steering_wheel_angle"),
              "yaw_rate": ("steering_wheel_angle", "lateral_acceleration")}
"""A flipped sign of one of three reads like the other two flipped together."""


def _fix(config: CanConfig, role: str, kind: str, factor: float,
         medians: dict[str, float] | None = None) -> str:
    """What to change for one role of a finding (``medians``: each role's median SI value,
    which tells whether an offset goes with the scale: :func:`_rescaled`)."""
    mapping = config.inputs.get(role)
    median = (medians or {}).get(role)
    if role == WHEELS:
        found = ("mapped" if "wheel_speed_rear_left" in config.inputs else
                 "found by name in the DBC, they may not be what they say")
        return (f"check the rear wheel speeds: left and right swapped? ({found}; or steering, "
                "yaw rate and a_y are all flipped)")
    if mapping is None and role == "vehicle_speed" and config.uses_wheel_speeds:
        # the speed is the rear wheels' mean: their scales are the speed's
        return " and ".join(_fix(config, wheel, kind, factor, medians)
                            for wheel in ("wheel_speed_rear_left", "wheel_speed_rear_right"))
    if mapping is None:
        return f"map {role}"
    if kind == "gain":
        unit = unit_factor(role, abs(factor))
        if unit is not None:
            sign, flipped = (-1.0, ", and its sign flipped") if factor < 0.0 else (1.0, "")
            known, (source, read_as) = unit
            return (f"{_rescaled(mapping, known * sign, median)} in [signals.{role}] (now "
                    f"{_now(mapping)}: {_unit_label(source, read_as, known, mapping.scale)}"
                    f"{flipped})")
    if kind in ("sign", "gain"):
        return f"{_rescaled(mapping, factor, median)} in [signals.{role}] (now {_now(mapping)})"
    return (f"check [signals.{role}] ({mapping.message}.{'+'.join(mapping.signals)}): the "
            "sensor, or another signal")


ZERO_CENTRED = frozenset({"steering_wheel_angle", "yaw_rate", "lateral_acceleration",
                          "longitudinal_acceleration"})
"""Roles whose median over a drive lies near 0 (corners both ways, accelerating and braking)."""


def _rescaled(mapping: SignalMapping, factor: float, median: float | None = None) -> str:
    """The lines that multiply the role's SI value by ``factor`` [-]: its scale, and its
    offset too where it has one (SI = DBC value x scale + offset: a sign flipped by the
    scale alone leaves the offset's sign, as a Honda's yaw rate at -214 rad/s). Where the
    role's ``median`` [SI] lies nearer 0 with the scale alone multiplied, the offset stays: it
    was right, the scale a typo (a probe's yaw scale 12.2 with the offset right: both
    multiplied, the median went to 108 rad/s)."""
    if mapping.offset == 0.0:
        return f"scale = {mapping.scale * factor!r}"
    both = f"scale = {mapping.scale * factor!r} and offset = {mapping.offset * factor!r}"
    if median is None or mapping.role not in ZERO_CENTRED:
        return both
    scale_alone = factor * (median - mapping.offset) + mapping.offset
    return f"scale = {mapping.scale * factor!r}" if abs(scale_alone) < abs(
        factor * median) else both


def _now(mapping: SignalMapping) -> str:
    """The role's scale (and offset, where it has one) as the mapping has them."""
    if mapping.offset == 0.0:
        return f"{mapping.scale!r}"
    return f"{mapping.scale!r}, offset {mapping.offset!r}"


def wheels_settle(checks: dict[str, PairCheck], role: str) -> bool:
    """True when the rear wheel speeds say that ``role`` alone is flipped, not the other two
    (the yaw rate against them: contradicting when it is the flipped one, agreeing else)."""
    wheels = checks.get("wheel_yaw")
    if wheels is None or wheels.verdict == 0:
        return False
    return wheels.verdict == (-1 if role == "yaw_rate" else 1)


_READ_AS = {unit: UNIT_SCALES[unit] for unit in ("km/h", "m/s", "mph", "degrees", "radians", "g",
                                                 "m/s^2")}
"""The SI factor [-] a mapping's scale has when it reads a signal in each unit (the draft's:
the units UNIT_FACTORS converts between)."""


def _unit_label(source: str, read_as: str, factor: float, scale: float) -> str:
    """"the signal is in ``source``, read as ``read_as``" where the mapping's ``scale`` is
    the one that reads ``read_as`` (within 1%); else only the conversion ``factor`` the scale
    is off by (a signal mapped as ``source`` already and off by that factor again is not
    "read as" the other)."""
    if abs(abs(scale) / _READ_AS[read_as] - 1.0) <= 0.01:
        return f"the signal is in {source}, read as {read_as}"
    return f"the scale is off by the {source} / {read_as} factor {factor:.4g}"


_SPEED_UNITS = {
    ("km/h", "m/s"): 1.0 / 3.6,
    ("m/s", "km/h"): 3.6,
    ("mph", "m/s"): 0.44704,
    ("m/s", "mph"): 1.0 / 0.44704,
    ("mph", "km/h"): 1.609344,
    ("km/h", "mph"): 1.0 / 1.609344,
}
_ANGLE_UNITS = {
    ("degrees", "radians"): math.pi / 180.0,
    ("radians", "degrees"): 180.0 / math.pi,
}
_ACCELERATION_UNITS = {
    ("g", "m/s^2"): 9.80665,
    ("m/s^2", "g"): 1.0 / 9.80665,
}
UNIT_FACTORS = {
    "steering_wheel_angle": _ANGLE_UNITS, "yaw_rate": _ANGLE_UNITS,
    "lateral_acceleration": _ACCELERATION_UNITS,
    "longitudinal_acceleration": _ACCELERATION_UNITS,
    "vehicle_speed": _SPEED_UNITS, "wheel_speed_rear_left": _SPEED_UNITS,
    "wheel_speed_rear_right": _SPEED_UNITS,
}
"""Per role, the unit conversions of its quantity a gain finding is snapped to (the factor
the scale needs), each by (the unit the signal is in, the unit the mapping reads it as)."""
UNIT_FACTOR_TOLERANCE = {"steering_wheel_angle": 0.4}
"""Relative distance [-] of a measured factor from a conversion within which it is taken as
that conversion, per role (default DEFAULT_UNIT_TOLERANCE). A measured factor carries the
fit's bias (bank, the v_dot in a_y - u r, noise: a yaw rate in rad/s read as deg/s measured
3.6% off the 57.3, a_y in g 3.8% off the 9.81, on a probe's race laps); the steering's,
through the vehicle model's steering ratio and understeer, 25%. A role's conversions lie
1.39x apart or more (mph / km/h against mph / m/s), deg / rad 57x: no factor is within
reach of two."""
DEFAULT_UNIT_TOLERANCE = 0.1


def unit_factor(role: str, factor: float) -> tuple[float, tuple[str, str]] | None:
    """The unit conversion of ``role``'s quantity ``factor`` [-] is within its tolerance of
    (UNIT_FACTOR_TOLERANCE), if any."""
    tolerance = UNIT_FACTOR_TOLERANCE.get(role, DEFAULT_UNIT_TOLERANCE)
    for name, known in UNIT_FACTORS.get(role, {}).items():
        if abs(factor / known - 1.0) <= tolerance:
            return known, name
    return None


def _sign_issues(config: CanConfig, checks: dict[str, PairCheck],
                 passed_over: tuple[str, ...] = (), beyond: frozenset[str] = frozenset(),
                 untold: frozenset[str] = frozenset(),
                 medians: dict[str, float] | None = None) -> list[Issue]:
    """The consistency findings as issues, each with its fix (those of the kinds
    ``passed_over`` left out, all but a gain on a role ``beyond`` any car's values: a sign
    read there is the offset's, not the car's; and every one on a role ``untold``, whose
    values another finding explains)."""
    issues = []
    for finding in findings(checks):
        if finding.kind in passed_over or untold.intersection(finding.roles()) or (
                finding.kind != "gain" and beyond.intersection(finding.roles())):
            continue
        alternatives = finding.alternatives or tuple((r,) for r in finding.roles())
        roles = finding.roles()
        joined = ("; or " if finding.alternatives else " or ").join(
            " and ".join(_fix(config, role, finding.kind, finding.factor, medians)
                         for role in alternative)
            for alternative in alternatives)
        what = "two signs are flipped" if finding.alternatives else _WHAT_IS_WRONG.get(
            finding.kind, f"its gain is off by a factor {1.0 / finding.factor:.3g}")
        if finding.alternatives:  # two flipped together, more than one way
            hint = ("; the checks cannot tell which two: check one sign on a known left turn "
                    "(the steering wheel turned left reads positive)")
        elif len(alternatives) > 1:
            hint = ("; the checks cannot tell which (map the rear wheel speeds, or drive with "
                    "more steering in linear handling)")
        else:
            hint = ""
        if finding.kind == "sign" and len(roles) == 1 and roles[0] in OTHER_TWO and not (
                wheels_settle(checks, roles[0])):
            first, second = OTHER_TWO[roles[0]]
            hint += (f"; unless {first} and {second} are both flipped instead: check one sign "
                     "on a known left turn")
        issues.append(Issue(finding.role, f"{finding.kind}: {what}: {finding.evidence}{hint}",
                            joined))
    return issues


def _trials(message: Message, signal: str, frames: list[bytes]) -> dict[str, int]:
    """How many of ``frames`` pass each checksum family a trial can check."""
    passed = {}
    for algorithm in _TRIED:
        try:
            checksum = make_checksum(algorithm=algorithm, message=message, crc_signal=signal,
                                     where="trial")
        except ConfigError:
            continue
        passed[algorithm] = sum(1 for data in frames if len(data) == message.length
                                and checksum.valid(data))
    return passed


def _constant_crc_fix(message: Message, crc: str, frames: list[bytes]) -> str:
    """The fix for a checksum that fails on frames whose CRC signal never changes while the
    rest does (empty: it changes): the car sends none there (opendbc's "legacy" Hyundais
    leave WHL_SPD11's 0)."""
    values = {d[crc] for d in (_raw(message, data) for data in frames) if d is not None}
    if len(values) != 1:
        return ""
    return (f"remove crc (and a counter that stands still too) from [messages.{message.name}]: "
            f"{crc} is {values.pop()} in all {len(frames)} distinct frames, so the car sends "
            "no checksum there (as opendbc's legacy Hyundais in WHL_SPD11)")


def _checksum_notes(config: CanConfig, tee: _Tee) -> tuple[list[Issue], list[str]]:
    """Checksums that fail, with the family that passes; checksums the mapping leaves
    unchecked, with the lines that check them."""
    issues, notes = [], []
    for name, settings in config.messages.items():
        message = config.database.get_message_by_name(name)
        # (a frame of another length is the DLC check's; the same frame twice tells no more)
        frames = list(dict.fromkeys(
            data for data in tee.kept.get((settings.frame_id, settings.extended), [])[:KEPT_FRAMES]
            if len(data) == message.length))
        if len(frames) < TRIAL_FRAMES:
            continue
        if settings.crc is not None and settings.checksum is not None:
            failing = sum(1 for data in frames if not settings.checksum.valid(data))
            if failing > REJECT_SHARE * len(frames):
                passed = _trials(message, settings.crc, frames)
                best = [a for a, n in passed.items() if n == len(frames)]
                keys = ("crc and crc_algorithm" if settings.checksum.algorithm in WITHOUT_DATA_ID
                        else "crc, crc_algorithm and data_id")
                fix = (f'crc_algorithm = "{best[0]}" in [messages.{name}]' if best else
                       _constant_crc_fix(message, settings.crc, frames) or
                       f"check {keys} in [messages.{name}] (or an AUTOSAR profile with its "
                       "data ID)")
                issues.append(Issue(name, f"{failing} of {len(frames)} distinct frames fail "
                                          f"the {settings.checksum.algorithm} checksum", fix))
            continue
        for signal in message.signals:
            if not CHECKSUM_NAME.search(signal.name):
                continue
            passed = _trials(message, signal.name, frames)
            best = [a for a, n in passed.items() if n == len(frames)]
            if best:
                notes.append(f"{name}.{signal.name} passes the {best[0]} checksum on all "
                             f"{len(frames)} distinct frames tried; check it: "
                             f"[messages.{name}] crc = "
                             f'"{signal.name}", crc_algorithm = "{best[0]}"')
                break  # (one checksum a message: WHL_SPD11's other half passes as well)
    return issues, notes


_COUNTER_NAME = re.compile(r"(?i)(counter|alive|msgcount|rolling|(^|_)cnt$|_no_cnt$|cnt\d*$)")
COUNTER_SHARE = 0.98
"""Share of a candidate's steps between kept frames that must be +1 (modulo its bits) for
inspect to name it as the message's alive counter (a capture may drop a frame or two)."""


def _count_steps(message: Message, signal: str, frames: list[bytes]) -> tuple[int, int]:
    """(steps by one modulo its bits, steps) of ``signal`` of ``message`` from frame to
    frame; (0, 0) unless it takes every value of its bits."""
    modulo = 1 << message.get_signal_by_name(signal).length
    decoded = [_raw(message, data) for data in frames if len(data) == message.length]
    if any(d is None or signal not in d for d in decoded):  # a frame cantools cannot decode
        return 0, 0
    values = [int(d[signal]) for d in decoded if d is not None]
    if len(set(values)) != modulo:
        return 0, 0
    steps = [(b - a) % modulo for a, b in itertools.pairwise(values)]
    return steps.count(1), len(steps)


def _counter_notes(config: CanConfig, tee: _Tee) -> tuple[list[Issue], list[str]]:
    """Alive counters a mapped message carries but the mapping leaves unchecked, with the
    line that checks them: a counter is what tells a sender that repeats its last frame
    (frozen) from one that measures."""
    notes = []
    for name, settings in config.messages.items():
        if settings.counter is not None:
            continue
        message = config.database.get_message_by_name(name)
        frames = tee.kept.get((settings.frame_id, settings.extended), [])[:KEPT_FRAMES]
        if len(frames) < 20:
            continue
        for signal in message.signals:
            if not (2 <= signal.length <= 8 and not signal.is_signed
                    and signal.name != settings.crc and _COUNTER_NAME.search(signal.name)):
                continue
            ones, steps = _count_steps(message, signal.name, frames)
            if steps >= 19 and ones >= COUNTER_SHARE * steps:
                notes.append(f"{name}.{signal.name} counts by one (modulo {1 << signal.length}) "
                             f"on {ones} of the {steps} steps of the first {len(frames)} "
                             f"frames: check it, it tells a frozen sender: [messages.{name}] "
                             f'counter = "{signal.name}"')
                break
    return [], notes


def _reject_issues(processor: TickProcessor, config: CanConfig, tee: _Tee
                   ) -> tuple[list[Issue], list[str]]:
    issues, notes = [], []
    frames = {name: len(tee.times.get((s.frame_id, s.extended), []))
              for name, s in config.messages.items()}
    roles = {m.message: role for role, m in config.inputs.items()}
    details = processor.decoder.counters.details
    failing_crc = {where.split(".", 1)[0] for (reason, where), detail in details.items()
                   if reason == "crc" and detail.count > REJECT_SHARE * max(
                       frames.get(where.split(".", 1)[0], 0), 1)}
    for (reason, where), detail in details.items():
        message = where.split(".", 1)[0]
        total = max(frames.get(message, 0), 1)
        text = f"{reason}: {detail.count} of {total} frames, first {detail.example}"
        if detail.count <= REJECT_SHARE * total or reason == "crc":  # crc: see the trials
            notes.append(f"{where}: {text}")
            continue
        role = roles.get(message, "ROLE")
        fix = {
            "range": f"check the signal's factor, offset and sign; or give min / max (in the "
                     f"DBC's unit) in [signals.{role}]",
            "counter": (f"fix {message}'s checksum first: a frame it rejects leaves a gap in "
                        "the counter's sequence" if message in failing_crc else
                        _counter_fix(config, message, tee)),
            "dlc": f"check that {message} is this car's message (its length in the DBC)",
            "status": f"check status / usable in [messages.{message}]",
        }.get(reason, "check the mapping of this message")
        issues.append(Issue(where, text, fix))
    return issues, notes


def _counter_fix(config: CanConfig, name: str, tee: _Tee) -> str:
    """What to do of a message's counter rejects: a repeated count is a sender that repeats
    its frame (a frozen ECU, or two on one ID), which no tolerance fixes; a jump is missed
    frames, up to the counter's ``max_counter_skips`` limit."""
    settings = config.messages[name]
    message = config.database.get_message_by_name(name)
    assert settings.counter is not None
    modulo = 1 << message.get_signal_by_name(settings.counter).length
    decoded = [_raw(message, data) for data in
               tee.kept.get((settings.frame_id, settings.extended), [])[:KEPT_FRAMES]]
    values = [int(d[settings.counter]) for d in decoded if d is not None]
    steps = [(b - a) % modulo for a, b in itertools.pairwise(values)]
    repeats = steps.count(0)
    if repeats and repeats >= sum(1 for step in steps if step > 1 + config.max_counter_skips):
        return (f"{settings.counter} repeats its count ({repeats} of the first {len(steps)} "
                f"steps): the sender repeats frames (frozen, or two senders on one ID), which "
                f"no max_counter_skips forgives; check counter in [messages.{name}]")
    if config.max_counter_skips >= modulo - 2:
        return (f"check counter in [messages.{name}] (its {modulo} values allow no more "
                "max_counter_skips)")
    return f"check counter in [messages.{name}] or raise [can] max_counter_skips"


def _range_end_notes(config: CanConfig, processor: TickProcessor
                     ) -> tuple[list[Issue], list[str]]:
    """An input lost on ticks for sitting on an end of its signal's range (``CLIPPED_FRAMES``
    frames in a row, :meth:`~smo_can.can.decoder.InputDecoder.clipped`): the sender clips
    there, so the input reads less than the car does (a Hyundai's LAT_ACCEL at 10.23 m/s^2)."""
    notes = []
    for role, ticks in processor.counters.clipped.items():
        mapping = config.inputs[role]
        ends = processor.decoder.clip_ends[role]
        where = f" ({ends.low:.4g} / {ends.high:.4g} {ROLE_UNITS[role]})"
        notes.append(f"{role}: held on an end of {mapping.message}.{mapping.signal}'s range"
                     f"{where} on {ticks} ticks, each lost (an input fault): the sender clips "
                     "there, and the input reads less than the car does")
    return [], notes


BOTH_WAYS = {"steering_wheel_angle": 0.05, "yaw_rate": 0.02, "lateral_acceleration": 0.5}
"""|value| [SI] that a role's 1st and 99th percentiles must pass, one on each side, for the
capture to be driven both ways (corners left and right)."""
_SIGN_BIT = re.compile(r"(?i)(^|_)(vz|sign|vorzeichen)(_|$)")


def _beyond_issues(config: CanConfig, reports: list[RoleReport],
                   limits: PlausibilityLimits | None = None) -> list[Issue]:
    """A role whose median lies beyond what any car does (the plausibility maximum): the
    observer refuses every such tick, so it is the mapping's scale or offset, not the car.
    A nonzero offset that, negated, brings the median within reach is named: a scale
    negated to flip a sign without its offset (a Honda's yaw rate read -214 rad/s)."""
    limits = limits or PlausibilityLimits()
    issues = []
    for report in reports:
        mapping = config.inputs.get(report.role)
        limited = "vehicle_speed" if report.role in WHEEL_ROLES else report.role
        if report.values is None or mapping is None or limited not in INPUTS:
            continue
        maximum = getattr(limits, limited).maximum
        median = report.values[2]
        if abs(median) <= maximum:
            continue
        unit = ROLE_UNITS[report.role]
        fix = (f"check [signals.{report.role}]: its scale ({mapping.scale!r}) and offset "
               f"({mapping.offset!r}) against the DBC's unit, or another signal")
        if mapping.offset != 0.0 and abs(median - 2.0 * mapping.offset) <= maximum:
            fix = (f"offset = {-mapping.offset!r} in [signals.{report.role}] (now "
                   f"{mapping.offset!r}: a sign flipped by the scale alone? SI = DBC value x "
                   "scale + offset: both change sign)")
        issues.append(Issue(report.role, f"beyond any car's: median {median:.4g} {unit} "
                                         f"(min {report.values[0]:.4g}, max "
                                         f"{report.values[4]:.4g}) where the observer takes at "
                                         f"most {maximum:g} {unit}: every tick refused as "
                                         "implausible", fix))
    return issues


REVERSED_MEDIAN = 3.0
"""A speed (or rear wheel speed) whose median over a capture is below minus this [m/s] has
its sign flipped: a car reverses seldom and at walking pace. Without it a negative scale
read as a car that never drove ('too little driving'; replay: 'never had the driving')."""


def _reversed_issues(config: CanConfig, reports: list[RoleReport]) -> list[Issue]:
    """A speed that reads negative over most of the capture: its sign."""
    issues = []
    for report in reports:
        mapping = config.inputs.get(report.role)
        if (report.role not in ("vehicle_speed", *WHEEL_ROLES) or mapping is None
                or report.values is None or report.values[2] >= -REVERSED_MEDIAN):
            continue
        low, _, median, _, high = report.values
        issues.append(Issue(report.role, f"negative while the car drives: median {median:.4g} "
                            f"m/s (min {low:.4g}, max {high:.4g}): its sign is flipped",
                            f"{_rescaled(mapping, -1.0)} in [signals.{report.role}] (now "
                            f"{_now(mapping)})"))
    return issues


WHEEL_RATIO_LIMITS = (0.9, 1.11)
"""The median ratio of the rear wheel speeds (right / left) a car makes at speed, the
tightest corner and a worn tire included; outside it one wheel's scale is wrong."""
WHEEL_ROLES = ("wheel_speed_rear_left", "wheel_speed_rear_right")
STUCK_WHEEL = 0.5
"""A mapped rear wheel whose speed varies less than this [m/s] (max - min) while the other
turns above 5 m/s and varies 10 times as much, or reads half of it or less (not a steady
cruise, where both stand still) is stuck: a
newcomer's rear right mapped to a wheel the capture left at 0 was told 'gain off by
0.505' on both wheels."""


def _wheel_ratio_issue(config: CanConfig, wheels: _Wheels | None,
                       series: tuple[np.ndarray, np.ndarray, np.ndarray] | None) -> Issue | None:
    """Mapped rear wheel speeds that disagree by a factor (one in km/h read as m/s): the
    wheel whose scale is not its DBC unit's is named, else both ways. Without it the pairs
    blamed the yaw rate's gain (the wheel-speed difference) and gave both wheels the
    mean's factor (the speed)."""
    if wheels is None or series is None or wheels.how != "mapped":
        return None
    _, left, right = series
    for role, own, other in ((WHEEL_ROLES[0], left, right), (WHEEL_ROLES[1], right, left)):
        going = np.abs(other) > 5.0
        if np.count_nonzero(going) < 100 or float(np.ptp(own[going])) >= STUCK_WHEEL:
            continue
        typical = float(np.median(np.abs(other[going])))
        if (float(np.ptp(other[going])) >= 10.0 * STUCK_WHEEL
                or abs(float(np.median(own[going])) - typical) > 0.5 * typical):
            mapping = config.inputs[role]
            side = "left" if role == WHEEL_ROLES[0] else "right"
            return Issue("rear wheel speeds", f"{role} ({mapping.message}."
                         f"{'+'.join(mapping.signals)}) stays at {float(own[going][0]):.3g} m/s "
                         f"where the other rear wheel moves ({np.count_nonzero(going)} frames "
                         "above 5 m/s): another wheel's signal, or a dead sensor",
                         f"map the rear {side} wheel's speed in [signals.{role}]")
    moving = (np.abs(left) > 5.0) & (np.abs(right) > 5.0)
    if np.count_nonzero(moving) < 100:
        return None
    ratio = float(np.median(right[moving] / left[moving]))
    low, high = WHEEL_RATIO_LIMITS
    if low <= ratio <= high:
        return None
    fixes = {"wheel_speed_rear_left": ratio, "wheel_speed_rear_right": 1.0 / ratio}
    # (a wheel whose scale is not its DBC unit's by more than 5%: the one to fix, to that)
    units = {role: _unit_scale_of(config, role) for role in WHEEL_ROLES}
    off = {role: unit for role, unit in units.items() if unit is not None
           and abs(abs(config.inputs[role].scale) / unit - 1.0) > 0.05}
    chosen = list(off) if len(off) == 1 else list(WHEEL_ROLES)
    for role, unit in off.items():  # (its unit's scale exactly, the sign the ratio says)
        fixes[role] = math.copysign(unit / abs(config.inputs[role].scale), fixes[role])
    fix = " or ".join(f"{_rescaled(config.inputs[role], fixes[role])} in [signals.{role}] (now "
                      f"{_now(config.inputs[role])})" for role in chosen)
    return Issue("rear wheel speeds", f"the rear wheels disagree: right / left = {ratio:.3g} "
                 f"(median over {np.count_nonzero(moving)} frames above 5 m/s), where a car "
                 f"makes {low:g}-{high:g}: one wheel's scale or sign", fix)


def _unit_scale_of(config: CanConfig, role: str) -> float | None:
    """SI per DBC unit that ``role``'s DBC signal's unit says (None: not known here)."""
    mapping = config.inputs[role]
    message = config.database.get_message_by_name(mapping.message)
    return unit_scale(message.get_signal_by_name(mapping.signals[0]))


def _one_sided_issues(config: CanConfig, reports: list[RoleReport]) -> list[Issue]:
    """A role that never changes sign on a capture that another role says was driven both
    ways: a magnitude whose sign bit is not mapped (MEB's ESC_50.Yaw_Rate beside
    Yaw_Rate_Sign), or a range that cuts one side off. The pairs cannot say so: a yaw rate
    that is 0 in right turns agrees with the rest in left ones."""
    values = {r.role: r.values for r in reports if r.role in BOTH_WAYS and r.values}
    both = [role for role, (_, p1, _, p99, _) in values.items()
            if p1 <= -BOTH_WAYS[role] and p99 >= BOTH_WAYS[role]]
    issues = []
    for role, (low, *_, high) in values.items():
        if not both or role in both or not (low >= 0.0 or high <= 0.0) or low == high:
            continue
        mapping = config.inputs[role]
        message = config.database.get_message_by_name(mapping.message)
        bits = [s.name for s in message.signals if s.length == 1 and _SIGN_BIT.search(s.name)
                and s.name not in mapping.signals and s.name != mapping.reverse_signal]
        fix = (f'reverse_signal = "{bits[0]}" in [signals.{role}] (with reverse_value = 1, '
               "forward_value = 0: its sign bit?)" if bits else
               f"check [signals.{role}]: a sign bit the DBC has elsewhere, or its min / max")
        side = "negative" if low >= 0.0 else "positive"
        other = both[0]
        issues.append(Issue(role, f"never {side} (min {low:.4g}, max {high:.4g}) while "
                                  f"{other} goes both ways (p1 {values[other][1]:.4g}, p99 "
                                  f"{values[other][3]:.4g}): a magnitude without its sign",
                            fix))
    return issues


def _yaw_offset_driving(drive: Drive, vehicle: VehicleConfig
                        ) -> tuple[float, float, float, int] | None:
    """The yaw rate's offset on straights picked by the steering and a_y, not by the yaw rate
    itself (an offset takes it out of any |r| window): (offset, against a_y / u, against the
    steering's steady-state yaw rate [rad/s], rows), or None unless both agree beyond
    YAW_OFFSET_LIMIT. A bank moves only the first, a steering offset only the second (the
    library's drives: both within 0.27 deg/s; a 7 deg bank 0.54 and 0.10)."""
    parameters = vehicle.vehicle
    speed, yaw = drive.vehicle_speed, drive.yaw_rate
    lateral = drive.lateral_acceleration
    delta = drive.steering_wheel_angle / parameters.steering_ratio
    with np.errstate(invalid="ignore"):
        rows = (np.isfinite(speed) & np.isfinite(yaw) & np.isfinite(lateral) & (speed > 10.0)
                & (np.abs(delta) < math.radians(0.5)) & (np.abs(lateral) < 1.0))
    if np.count_nonzero(rows) < 100:
        return None
    u, r = speed[rows], yaw[rows]
    kinematic = float(np.mean(r - lateral[rows] / u))
    steady = np.array([steady_state_yaw_rate(parameters.wheelbase,
                                             parameters.understeer_gradient, d, v)
                       for d, v in zip(delta[rows].tolist(), u.tolist(), strict=True)])
    steering = float(np.mean(r - steady))
    if min(abs(kinematic), abs(steering)) < YAW_OFFSET_LIMIT or kinematic * steering < 0.0:
        return None
    return 0.5 * (kinematic + steering), kinematic, steering, int(np.count_nonzero(rows))


def _steering_offset_issues(drive: Drive, config: CanConfig) -> list[Issue]:
    """The steering wheel's offset on straights picked by a_y and the yaw rate, beyond
    STEERING_OFFSET_LIMIT."""
    speed, yaw, lateral = drive.vehicle_speed, drive.yaw_rate, drive.lateral_acceleration
    with np.errstate(invalid="ignore"):
        rows = (np.isfinite(speed) & (speed > 10.0) & (np.abs(lateral) < 0.5)
                & (np.abs(yaw) < 2.0 * STRAIGHT_YAW_RATE)
                & np.isfinite(drive.steering_wheel_angle))
    if np.count_nonzero(rows) < 100 or "steering_wheel_angle" not in config.inputs:
        return []
    offset = float(np.median(drive.steering_wheel_angle[rows]))
    if abs(offset) <= STEERING_OFFSET_LIMIT:
        return []
    mapping = config.inputs["steering_wheel_angle"]
    return [Issue("steering_wheel_angle", f"offset while driving straight "
                  f"{math.degrees(offset):+.1f} deg (median over {np.count_nonzero(rows)} ticks "
                  "where a_y and the yaw rate say straight), where a car's wheel sits within "
                  f"{math.degrees(STEERING_OFFSET_LIMIT):.0f} deg of centre",
                  f"offset = {mapping.offset - offset!r} in [signals.steering_wheel_angle] (now "
                  f"{mapping.offset!r}), or the sensor's zero")]


def _offset_notes(result: ReplayResult, vehicle: VehicleConfig, config: CanConfig,
                  found: list[Issue]) -> tuple[list[Issue], list[str]]:
    """The yaw rate's offsets (at standstill, while driving) and a_y's on straights; the
    offset while driving only where no finding of ``found`` names the yaw rate already (a
    magnitude without its sign, or one beyond any car's, reads as an offset too)."""
    drive = result.drive
    issues, notes = _steering_offset_issues(drive, config), []
    speed, yaw = drive.vehicle_speed, drive.yaw_rate
    still = np.isfinite(speed) & np.isfinite(yaw) & (np.abs(speed) < STANDSTILL_SPEED)
    if np.count_nonzero(still) >= 100:
        offset = float(np.mean(yaw[still]))
        limit = vehicle.observer.standstill_yaw_rate_offset_limit
        text = (f"yaw-rate offset at standstill {math.degrees(offset):+.3f} deg/s over "
                f"{np.count_nonzero(still)} ticks")
        if limit > 0.0 and abs(offset) > limit:
            issues.append(Issue("yaw_rate", text + f", beyond the {math.degrees(limit):.2f} "
                                "deg/s the observer learns", "check the sensor's zero or the "
                                "mapping's offset in [signals.yaw_rate]"))
        else:
            notes.append(text + " (the observer learns it at each stop)")
    else:
        notes.append("yaw-rate offset at standstill: not judged (no stop in the log)")
    ratio = vehicle.vehicle.steering_ratio
    driving = None if any("yaw_rate" in issue.subject for issue in found) else (
        _yaw_offset_driving(drive, vehicle))
    if driving is not None:
        offset, kinematic, steering, rows = driving
        mapping = config.inputs["yaw_rate"]
        issues.append(Issue("yaw_rate", f"offset while driving straight {math.degrees(offset):+.2f} "
                            f"deg/s over {rows} ticks (against a_y / u {math.degrees(kinematic):+.2f}, "
                            f"against the steering {math.degrees(steering):+.2f}: both, so not a "
                            "bank or a steering offset); the observer learns a yaw-rate offset "
                            "only at a stop", f"offset = {mapping.offset - offset!r} in "
                            f"[signals.yaw_rate] (now {mapping.offset!r}), or the sensor's zero"))
        notes.append("a_y offset on straights: not judged (the yaw rate's offset above is in "
                     "a_y - u r)")
        return issues, notes
    straight = (np.isfinite(speed) & (speed > 10.0) & (np.abs(yaw) < STRAIGHT_YAW_RATE)
                & (np.abs(drive.steering_wheel_angle / ratio) < math.radians(0.5)))
    if np.count_nonzero(straight) >= 100:
        residual = drive.lateral_acceleration - speed * yaw
        offset = float(np.nanmean(residual[straight]))
        text = (f"a_y offset on straights {offset:+.3f} m/s^2 over "
                f"{np.count_nonzero(straight)} ticks (a bank or the sensor's zero)")
        if abs(offset) > LATERAL_OFFSET_LIMIT:
            issues.append(Issue("lateral_acceleration", text, "check the sensor's zero and "
                                "mounting, or the mapping's offset in [signals.lateral_acceleration]"))
        else:
            notes.append(text + "; the observer learns such a bias")
    return issues, notes


def _speed_notes(result: ReplayResult, wheels: tuple[np.ndarray, np.ndarray] | None,
                 how: str, config: CanConfig) -> tuple[list[Issue], list[str]]:
    if "vehicle_speed" not in config.inputs:
        return [], ["speed against the wheel speeds: not judged (the speed is the rear "
                    "wheels' mean: no vehicle speed is mapped to hold them against)"]
    if wheels is None:
        return [], ["speed against the wheel speeds: not judged (" + (
            f"no wheel-speed frame in range: {how}" if how else
            "no rear wheel speeds mapped or found in the DBC") + ")"]
    speed = result.drive.vehicle_speed
    mean = 0.5 * (wheels[0] + wheels[1])
    moving = np.isfinite(speed) & np.isfinite(mean) & (mean > 5.0)
    if np.count_nonzero(moving) < 100:
        return [], ["speed against the wheel speeds: not judged (too little driving)"]
    gain = float(np.median(speed[moving] / mean[moving]))
    text = f"vehicle speed / rear wheels' mean speed = {gain:.4f} (wheel speeds {how})"
    if abs(gain - 1.0) > SPEED_GAIN_TOLERANCE:
        # (the scale that makes it their mean, a unit where it is one, as a gain finding
        # says it: a newcomer's speed already at km/h's 0.2778 was told 'km/h -> m/s: 0.2778')
        fix = _fix(config, "vehicle_speed", "gain", 1.0 / gain)
        return [Issue("vehicle_speed", text, f"{fix}, if the wheel speeds are right (else "
                      "theirs)")], []
    return [], [text]


def _kept_whole(config: CanConfig, wheels: _Wheels | None) -> frozenset[tuple[int, bool]]:
    """The IDs :class:`_Tee` keeps every frame of: the rear wheels', and each mapped message
    with pages (multiplexed)."""
    keys = {wheels.key} if wheels is not None else set()
    for mapping in config.inputs.values():
        if config.database.get_message_by_name(mapping.message).is_multiplexed():
            settings = config.messages[mapping.message]
            keys.add((settings.frame_id, settings.extended))
    return frozenset(keys)


def _no_frame_issue(report: RoleReport, config: CanConfig, frames: FrameFilter | None
                    ) -> Issue:
    """A role whose message never came: its ID in the other 11/29-bit format is named (a DBC
    whose extended flag is not the car's)."""
    settings = config.messages[report.message]
    bits = ("29-bit", "11-bit") if settings.extended else ("11-bit", "29-bit")
    if frames is not None and (settings.frame_id, not settings.extended) in frames.lookalike_ids:
        return Issue(report.role, f"no frame of {report.message} (0x{settings.frame_id:X}, "
                     f"{bits[0]} in the DBC) in the log, but 0x{settings.frame_id:X} as a "
                     f"{bits[1]} ID (of the log's {frames.lookalikes} look-alike frames)",
                     f"check {report.message}'s BO_ ID in the DBC (a 29-bit ID is written "
                     "with 0x80000000 added)")
    return Issue(report.role, f"no frame of {report.message} in the log",
                 "check the message, or --input-channel for a capture of several buses")


def inspect_log(log: str | Path, config: CanConfig, vehicle: VehicleConfig, *,
                rate: float = 100.0, input_channel: str | None = None,
                max_gap: float = 10.0) -> Inspection:
    """Decode ``log`` with ``config`` as a replay does and judge the mapping from the data."""
    wheels = find_rear_wheels(config)
    frames = log_filter(config, input_channel)
    if wheels is not None and frames.ids is not None:
        frames.ids = frozenset(frames.ids) | {wheels.key}
    tee = _Tee(whole=_kept_whole(config, wheels))
    processor = TickProcessor(config, make_estimator("linear", vehicle), rate=rate,
                              minimum_speed=vehicle.observer.minimum_speed, encode_frames=False)
    result = replay(tee.watch(read_log(log, frames)), processor, name=Path(log).stem,
                    max_gap=max_gap)
    result.log_frames = frames
    series = None if wheels is None else _wheel_series(wheels, tee)
    at_ticks = None
    if series is not None and series[0].size:
        fresh = 0.25
        at_ticks = (_at_ticks(result.drive.time, series[0], series[1], fresh),
                    _at_ticks(result.drive.time, series[0], series[2], fresh))
    track = None
    checks, contradiction = _consistency(vehicle, result, at_ticks, track)
    roles = _role_reports(config, result, tee)
    if series is not None and wheels is not None and wheels.how == "mapped":
        # (the wheel roles have no per-tick column: their values from their frames)
        values = {"wheel_speed_rear_left": series[1], "wheel_speed_rear_right": series[2]}
        roles = [dataclasses.replace(r, values=_percentiles(values[r.role]))
                 if r.role in values else r for r in roles]
    inspection = Inspection(result, processor, roles, checks)
    issues = inspection.issues
    notes = inspection.notes
    beyond = _beyond_issues(config, inspection.roles)
    beyond += [issue for issue in _reversed_issues(config, inspection.roles)
               if issue.subject not in {b.subject for b in beyond}]
    beyond_roles = frozenset(issue.subject for issue in beyond)
    untold: frozenset[str] = frozenset()
    ratio = None if beyond_roles.intersection(WHEEL_ROLES) else (
        _wheel_ratio_issue(config, wheels, series))  # (a wheel beyond any car's: that alone)
    judged = checks
    if ratio is not None:  # (what the pairs say of the wheels, and of a speed made of them)
        issues.append(ratio)
        untold = frozenset({"rear wheel speeds", *WHEEL_ROLES} | (
            set() if "vehicle_speed" in config.inputs else {"vehicle_speed"}))
        judged = {**checks, "wheel_yaw": dataclasses.replace(
            checks["wheel_yaw"], verdict=0, correlation=0.0, time=0.0)}
    one_sided = _one_sided_issues(
        config, [r for r in inspection.roles if r.role not in beyond_roles])
    # (a magnitude without its sign is half a signal: what the pairs say of it follows)
    medians = {r.role: r.values[2] for r in inspection.roles if r.values is not None}
    pairs = _sign_issues(config, judged, ("unrelated", "stuck") if one_sided else (),
                         beyond_roles, untold, medians)
    if contradiction is not None and not (pairs or beyond or one_sided):  # (too few corners
        # for the pairs; a magnitude without its sign mirrors a_y too: that one says why)
        pairs.append(Issue("lateral_acceleration or yaw_rate", f"contradicted by the data: "
                           f"{contradiction}", "a sign flipped (the yaw rate or a_y) or a unit "
                           "(a_y in g read as m/s^2): a capture with 10 s of corners both ways "
                           "lets the pairs say which"))
    # (a gain the pairs measure brings a role beyond reach back: km/h read as m/s)
    gained = {issue.subject for issue in pairs if issue.text.startswith("gain")}
    issues += [issue for issue in beyond if issue.subject not in gained] + pairs
    issues += one_sided
    wheel = checks["wheel_yaw"]
    if wheel.verdict > 0 and wheel.slope > 0.0:
        notes.append(f"the rear wheel-speed difference divided by the yaw rate gives a rear "
                     f"track width of {1.0 / wheel.slope:.2f} m (1/track = {wheel.slope:.3f} 1/m)")
    lateral = sign_witnesses(checks)["lateral_acceleration"]
    if lateral.verdict == 0:
        inspection.unjudged = (f"the signs were not judged, too little driving: "
                               f"{lateral.describe()}; capture a drive with corners both ways "
                               "(a minute above 20 km/h)")
    for report in inspection.roles:
        if report.frames == 0:
            issues.append(_no_frame_issue(report, config, result.log_frames))
        elif report.values is None and report.stale_ticks is not None:
            issues.append(Issue(report.role, f"{report.frames} frames of {report.message}, "
                                "but no tick with its value fresh", "see its rejects and "
                                f"period; check [signals.{report.role}]"))
        elif report.stale_ticks is not None and report.stale_ticks > STALE_SHARE * len(
                result.drive):
            issues.append(Issue(report.role, f"stale on {report.stale_ticks} of "
                                f"{len(result.drive)} ticks", "see its rejects; check period "
                                f"in [messages.{report.message}]"))
        if report.period is not None and report.period.mismatch and report.message not in {
                issue.subject for issue in issues}:  # (once a message, not once a role)
            shared = [r.role for r in inspection.roles if r.message == report.message]
            issues.append(Issue(report.message, report.period.describe(shared),
                                f"[messages.{report.message}] period = "
                                f"{round(report.period.period, 4):g}"))
    for group in (_reject_issues(processor, config, tee), _checksum_notes(config, tee),
                  _counter_notes(config, tee),
                  _range_end_notes(config, processor), _offset_notes(result, vehicle, config, issues),
                  _speed_notes(result, at_ticks, "" if wheels is None else wheels.how,
                               config)):
        issues += group[0]
        notes += group[1]
    notes += list(config.warnings)
    pinned = {}
    for report in inspection.roles:
        if report.period is not None and report.period.expected is None:
            pinned[report.message] = (f"period = {round(report.period.period, 4):g} in "
                                      f"[messages.{report.message}] (measured "
                                      f"{1e3 * report.period.period:.3g} ms, jitter "
                                      f"{1e3 * report.period.jitter:.2g} ms)")
    inspection.pins = list(pinned.values())
    return inspection
