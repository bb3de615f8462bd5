"""The input decoder: CAN frames -> role values, with the checks cantools does not make.

Pure: no bus, no loop, no clock. Messages, ranges and checksums are looked up once at
construction; plain little-endian messages are decoded from one integer (the fast path),
the others through cantools' compiled codecs.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from cantools.database.can import Message
from cantools.database.errors import DecodeError

from smo_can.can.checksums import Checksum
from smo_can.can.config import CanConfig, MessageSettings, SignalMapping, invalid_raw
from smo_can.can.e2e import CounterCheck
from smo_can.can.layout import BitField, IntegerLayout
from smo_can.can.periods import MISMATCH_RATIO, MeasuredPeriod, PeriodMeter, period_of
from smo_can.can.ranges import ClipEnds, clip_ends
from smo_can.estimation.records import SensorSample
from smo_can.estimation.roles import REFERENCE_ROLES, SENSOR_ROLES, WHEEL_ROLES

REJECT_CLASSES = ("fd", "dlc", "crc", "counter", "status", "range", "nan", "decode")
"""Why an input frame was rejected (each counted in :attr:`DecoderCounters.rejects`); ``fd``:
a CAN FD frame on the ID of a message the DBC has as a classic one."""

_NO_RAW = -(1 << 80)
"""A raw value no signal has (the fast path's "no invalid value")."""


class _Part(NamedTuple):
    """One signal of a role on the general (cantools) path."""

    signal: str
    weight: float
    low: float
    high: float
    """Accepted range of value x weight (see :class:`smo_can.can.config.SignalPart`)."""
    absent: float | None
    """Physical value that means absent (None if the DBC names none)."""


class _Role(NamedTuple):
    """One role of an input message on the general (cantools) path."""

    slot: int
    """Index in the decoder's value cache."""
    parts: tuple[_Part, ...]
    scale: float
    offset: float
    low: float
    high: float
    """Accepted range of the parts' sum (a composite's min / max)."""
    reverse_signal: str | None
    reverse_value: float | None


class _FastPart(NamedTuple):
    """A composite's further signal on the fast path: its bit field inlined."""

    start: int
    mask: int
    sign: int
    dbc_scale: float
    dbc_offset: float
    """value x weight = raw x dbc_scale + dbc_offset."""
    low: float
    high: float
    absent: int


class _FastRole(NamedTuple):
    """One role of a plain little-endian input message: its (first) bit field inlined (the
    hot loop unpacks it like a plain tuple)."""

    slot: int
    """Index in the decoder's value cache."""
    start: int
    mask: int
    sign: int
    """Sign bit (0 for an unsigned signal)."""
    dbc_scale: float
    dbc_offset: float
    """The first signal's value x weight = raw x dbc_scale + dbc_offset."""
    low: float
    high: float
    """Accepted range of the first signal's value x weight."""
    scale: float
    offset: float
    """SI = sum x scale + offset (the CAN config's mapping)."""
    reverse: BitField | None
    reverse_value: float | None
    absent: int
    """Raw value that means absent, or _NO_RAW."""
    extra: tuple[_FastPart, ...]
    """A composite's other signals (empty for a single signal)."""
    total_low: float
    total_high: float
    """Accepted range of a composite's sum."""


@dataclass(slots=True)
class _Handler:
    """Everything needed to check and decode one input message, built once."""

    message: Message
    settings: MessageSettings
    checksum: Checksum | None
    counter: CounterCheck | None
    length: int = 0
    roles: list[_Role] = field(default_factory=list)
    mappings: list[SignalMapping] = field(default_factory=list)
    """The mapping of each role, in ``roles`` order (a reject names its signal)."""
    layout: IntegerLayout | None = None
    """The fast path, for plain little-endian messages."""
    fast_roles: list[_FastRole] = field(default_factory=list)
    counter_field: BitField | None = None
    status_field: BitField | None = None
    """The sender's status signal on the fast path (``settings.status`` on the slow one)."""
    usable: frozenset[int] = frozenset()
    role_indices: list[int] = field(default_factory=list)
    """Cache indices of the roles of this message (faulted by a bad status)."""
    meter: PeriodMeter | None = None
    """The period meter of every role (not multiplexed: each frame carries them all; a
    multiplexed message's roles have one each, in ``InputDecoder._meters``)."""
    byte_order: str = "little"
    """How the fast path reads the frame as one integer (its layout's byte order)."""
    fd: bool = False
    """The DBC has the message as a CAN FD frame (``Message.is_fd``): else an FD frame on
    its ID is another sender's, not this message."""


@dataclass
class RejectDetail:
    """Rejects of one class at one message or signal."""

    count: int
    example: str
    """What the first one was, in words (``KINEMATICS.ACCEL_Y = -0.75 outside [0, 65535]``)."""


@dataclass
class DecoderCounters:
    """Frames seen by the decoder."""

    accepted: int = 0
    ignored: int = 0
    """Frames with an ID that no mapped role uses (not an error)."""
    lookalikes: int = 0
    """Of the ignored: frames whose ID number is an input's in the other format (11/29-bit)."""
    rejects: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_CLASSES, 0))
    details: dict[tuple[str, str], RejectDetail] = field(default_factory=dict)
    """(class, MESSAGE or MESSAGE.SIGNAL) -> count and first example of those rejects."""

    @property
    def rejected(self) -> int:
        """All rejected frames."""
        return sum(self.rejects.values())

    def reject(self, reason: str, where: str, example: str) -> bool:
        """Count one rejected frame (always False: what ``decode`` returns for it)."""
        self.rejects[reason] += 1
        detail = self.details.get((reason, where))
        if detail is None:
            self.details[(reason, where)] = RejectDetail(1, example)
        else:
            detail.count += 1
        return False

    def describe_rejects(self, limit: int = 6) -> list[str]:
        """One line per (class, signal) of rejects, most frequent first."""
        ranked = sorted(self.details.items(), key=lambda item: -item[1].count)
        lines = [f"{reason} {detail.count} at {where}: first {detail.example}"
                 for (reason, where), detail in ranked[:limit]]
        if len(ranked) > limit:
            lines.append(f"... and {len(ranked) - limit} more kinds")
        return lines


def _finite(low: float, high: float) -> tuple[float, float]:
    """An accepted range with an open end (a decorative DBC range: +-inf) closed at the
    largest float, so that the fast path's one range test also refuses an infinite value (a
    raw value times an absurd DBC factor), as the general path does (counted ``nan``)."""
    return max(low, -sys.float_info.max), min(high, sys.float_info.max)


def _range_text(low: float, high: float) -> str:
    return f"[{low:g}, {high:g}]"


CLIPPED_FRAMES = 3
"""Frames in a row an input must sit on an end of its signal's range to be lost: a noise
spike that touches the end for a frame or two carries no lost force worth a restart (the dry
track's vibrating a_y touched 10.23 m/s^2 106 times for 10-20 ms, and losing each restarted
the estimate: 26% of the lap invalid), a corner held beyond it does (the race car's: valid
3.4 deg off when stepped with the clipped value, 0.5 when lost from the third frame)."""
_CLIP_SPAN = CLIPPED_FRAMES - 1.5
"""Periods from the first frame on an end to the CLIPPED_FRAMES-th (half a period of slack
for jitter)."""


class InputDecoder:
    """Decodes input and reference frames into a latest-value cache of the roles.

    A frame that fails a check (DLC, checksum, alive counter, DBC range, NaN, decode)
    updates nothing and is counted by class and by signal (:class:`DecoderCounters`). A
    frame whose sender status says not usable (``status``/``usable`` of the message) is
    counted as ``status`` and faults the message's input roles at once (they read as stale
    until a usable frame comes). A frame's identity is (ID, extended flag): a 29-bit frame
    whose number equals an 11-bit input's ID (or the reverse) is ignored and counted in
    ``lookalikes``. Values are SI and ISO 8855 after the mapping's scale and offset. A role
    whose message has no period (none in the config nor the DBC) is not fresh until its
    period has been measured from its first frames (:mod:`smo_can.can.periods`); the
    measured periods of every role land in :attr:`measured` (and, once each, in
    :attr:`new_periods` for the caller to report).
    """

    def __init__(self, config: CanConfig) -> None:
        self.config = config
        self.roles: list[str] = [*config.inputs, *config.references]
        """Role names by cache index."""
        self.values: list[float] = [math.nan] * len(self.roles)
        """Latest accepted value per role (SI), NaN until first received."""
        self.updated: list[float] = [-math.inf] * len(self.roles)
        """Timestamp [s] of the latest accepted value per role."""
        self.counters = DecoderCounters()
        self._handlers: dict[int, _Handler] = {}
        """Handlers of 11-bit frame IDs."""
        self._extended: dict[int, _Handler] = {}
        """Handlers of 29-bit frame IDs."""
        self.status_faulted: list[bool] = [False] * len(self.roles)
        """Per role: the latest frame of its message had a not-usable status."""
        self.limits: list[float] = [-math.inf] * len(self.roles)
        """Per role: how long [s] a value stays fresh, stale_periods x its period (-inf: no
        period yet, never fresh); changes when a period is measured."""
        self._meters: dict[int, PeriodMeter] = {}
        """Per role of a multiplexed message: its period meter."""
        self.measured: dict[str, MeasuredPeriod] = {}
        """The measured period of each role that has one."""
        self._changing: dict[int, float] = {}
        """Per role: the latest window's period that differed from the one in use."""
        self.new_periods: list[MeasuredPeriod] = []
        """Measured periods not yet reported (the caller empties it)."""
        mappings = {**config.inputs, **config.references}
        for index, role in enumerate(self.roles):
            self._add_role(index, mappings[role])
        self._index = {role: i for i, role in enumerate(self.roles)}
        self._sensor_indices = [self._index.get(role, -1) for role in SENSOR_ROLES]
        self._all_sensors = min(self._sensor_indices) >= 0
        """Every sensor role mapped (the speed too, not from the wheels)."""
        self.clip_ends: dict[str, ClipEnds] = {}
        """The range ends of each input role watched for clipping (single integer signals)."""
        self._clip_slots = self._clipping(config)
        """(cache index, position in SENSOR_ROLES, low end + tolerance, high end - tolerance)
        [SI] of each single-signal integer sensor role (:class:`~smo_can.can.ranges.ClipEnds`;
        a stored value is never beyond an end: the range check rejects it)."""
        self._clip_since = [math.nan] * len(self._clip_slots)
        """Per clip slot: the time [s] of the first frame of its run on an end (NaN: off)."""
        self._stale_periods = config.stale_periods
        self._rear_wheels = (
            self._index.get("wheel_speed_rear_left", -1),
            self._index.get("wheel_speed_rear_right", -1),
        )
        self.input_roles = [r for r in self.roles if r in SENSOR_ROLES or r in WHEEL_ROLES]
        """Roles the estimator depends on (references excluded)."""
        self.input_ids = sorted({config.messages[m.message].frame_id for m in mappings.values()})
        """Frame ID numbers the decoder uses (for kernel receive filters; see ``extended_ids``)."""
        self.extended_ids = sorted(self._extended)
        """Of ``input_ids``, those that are 29-bit IDs."""
        self.frame_keys = sorted({(i, False) for i in self._handlers}
                                 | {(i, True) for i in self._extended})
        """(ID, 29-bit flag) of every frame the decoder uses (the kernel's receive filters)."""
        self._freshness: list[tuple[int, float]] = []
        self._refresh_limits()

    def _handler(self, message: Message, settings: MessageSettings) -> _Handler:
        """The handler of a message, made on its first role."""
        table = self._extended if settings.extended else self._handlers
        handler = table.get(message.frame_id)
        if handler is not None:
            return handler
        modulo = (None if settings.counter is None
                  else 1 << message.get_signal_by_name(settings.counter).length)
        handler = _Handler(
            message, settings, settings.checksum,
            None if modulo is None else CounterCheck(modulo, self.config.max_counter_skips),
            message.length, usable=settings.usable, fd=bool(message.is_fd),
        )
        if IntegerLayout.supports(message):
            handler.layout = IntegerLayout(message)
            handler.byte_order = handler.layout.byte_order
            if settings.counter is not None:
                handler.counter_field = handler.layout.fields[settings.counter]
            if settings.status is not None:
                handler.status_field = handler.layout.fields[settings.status]
        if not message.is_multiplexed():
            handler.meter = PeriodMeter()
        table[message.frame_id] = handler
        return handler

    def _add_role(self, index: int, mapping: SignalMapping) -> None:
        """Register one role with its message's handler (both paths)."""
        settings = self.config.messages[mapping.message]
        message = self.config.database.get_message_by_name(mapping.message)
        handler = self._handler(message, settings)
        handler.role_indices.append(index)
        handler.mappings.append(mapping)
        parts = []
        for part in mapping.parts:
            signal = message.get_signal_by_name(part.signal)
            absent = invalid_raw(message, part.signal)
            parts.append(_Part(part.signal, part.weight, part.low, part.high,
                               None if absent is None
                               else absent * float(signal.scale) + float(signal.offset)))
        handler.roles.append(_Role(index, tuple(parts), mapping.scale, mapping.offset,
                                   mapping.low, mapping.high, mapping.reverse_signal,
                                   mapping.reverse_value))
        if handler.layout is not None:
            handler.fast_roles.append(self._fast_role(index, mapping, handler.layout, message))
        if settings.period is not None:
            self.limits[index] = settings.period * self.config.stale_periods
        if handler.meter is None:
            self._meters[index] = PeriodMeter()

    @staticmethod
    def _fast_role(index: int, mapping: SignalMapping, layout: IntegerLayout,
                   message: Message) -> _FastRole:
        fields = layout.fields

        def fast_part(name: str, weight: float, low: float, high: float) -> _FastPart:
            bits = fields[name]
            absent = invalid_raw(message, name)
            return _FastPart(bits.start, bits.mask, bits.sign_bit, bits.scale * weight,
                             bits.offset * weight, *_finite(low, high),
                             _NO_RAW if absent is None else absent)

        first, *others = (fast_part(p.signal, p.weight, p.low, p.high) for p in mapping.parts)
        return _FastRole(
            index, first.start, first.mask, first.sign, first.dbc_scale, first.dbc_offset,
            first.low, first.high, mapping.scale, mapping.offset,
            None if mapping.reverse_signal is None else fields[mapping.reverse_signal],
            mapping.reverse_value, first.absent, tuple(others), *_finite(mapping.low, mapping.high),
        )

    def _refresh_limits(self) -> None:
        """The hot path's (index, limit) of every input role, after a limit changed."""
        self._freshness = [(self._index[r], self.limits[self._index[r]]) for r in self.input_roles]

    def reset(self) -> None:
        """Forget every value and counter state (counters of frames and measured periods are
        kept; a period being measured starts over)."""
        self.values[:] = [math.nan] * len(self.roles)
        self.updated[:] = [-math.inf] * len(self.roles)
        self.status_faulted[:] = [False] * len(self.roles)
        self._clip_since[:] = [math.nan] * len(self._clip_slots)
        for handler in [*self._handlers.values(), *self._extended.values()]:
            if handler.counter is not None:
                handler.counter.reset()
            if handler.meter is not None:
                handler.meter.clear()
        for meter in self._meters.values():
            meter.clear()

    def carry_over(self, old: InputDecoder) -> None:
        """After a reload with the same roles: the old decoder's values, their times, the
        sender-status faults and the measured periods of roles whose period is still unknown."""
        if old.roles != self.roles:
            return
        self.values[:] = old.values
        self.updated[:] = old.updated
        self.status_faulted[:] = old.status_faulted
        for role, measured in old.measured.items():
            index = self._index[role]
            mapping = {**self.config.inputs, **self.config.references}[role]
            if self.config.messages[mapping.message].period is None and (
                    measured.message == mapping.message):
                self._adopt(index, measured)

    def _adopt(self, index: int, measured: MeasuredPeriod) -> None:
        """Use a measured period for a role that has none configured."""
        self.measured[measured.role] = measured
        self.limits[index] = measured.period * self.config.stale_periods
        self._refresh_limits()

    def _measure(self, handler: _Handler, indices: list[int], timestamp: float) -> None:
        """One more frame of ``handler``, carrying the roles ``indices``: each full window of
        intervals is a measurement (:mod:`smo_can.can.periods`)."""
        meter = handler.meter
        if meter is not None:
            intervals = meter.add(timestamp)
            if intervals is not None:
                period, jitter = period_of(intervals)
                for index in handler.role_indices:
                    self._measured(handler, index, period, jitter, len(intervals))
            return
        for index in indices:
            role_meter = self._meters.get(index)
            intervals = None if role_meter is None else role_meter.add(timestamp)
            if intervals is not None:
                period, jitter = period_of(intervals)
                self._measured(handler, index, period, jitter, len(intervals))

    def _measured(self, handler: _Handler, index: int, period: float, jitter: float,
                  intervals: int) -> None:
        """A window's period for one role. With a configured (or DBC) period only the first
        is taken, to report a mismatch, and measuring stops. Without one the first valid
        window is taken, and a later one when two windows in a row agree with each other
        and differ from the period in use by more than MISMATCH_RATIO (a bursty bus's
        windows differ from each other: no change then); NaN or a period outside
        0.1 ms..10 s never is."""
        if not 1e-4 <= period <= 10.0:
            return
        role = self.roles[index]
        current = self.measured.get(role)
        if current is not None and 1.0 / MISMATCH_RATIO <= period / current.period <= (
                MISMATCH_RATIO):
            self._changing.pop(index, None)
            return
        if current is not None:
            previous = self._changing.get(index)
            self._changing[index] = period
            if previous is None or not 1.0 / MISMATCH_RATIO <= period / previous <= (
                    MISMATCH_RATIO):
                return  # a change shows in two windows that agree
            del self._changing[index]
        measured = MeasuredPeriod(role, handler.message.name, period, jitter, intervals,
                                  handler.settings.period)
        self.measured[role] = measured
        self.new_periods.append(measured)
        if handler.settings.period is not None:  # the configured one wins: told once
            handler.meter = None
            self._meters.pop(index, None)
            return
        self.limits[index] = period * self.config.stale_periods
        self._refresh_limits()

    def _status_fault(self, handler: _Handler, state: object) -> bool:
        """A frame whose sender says its values are not usable: fault the message's roles."""
        updated = self.updated
        faulted = self.status_faulted
        for index in handler.role_indices:
            updated[index] = -math.inf
            faulted[index] = True
        settings = handler.settings
        return self.counters.reject(
            "status", f"{settings.name}.{settings.status}",
            f"{settings.name}.{settings.status} = {state} (usable: "
            f"{', '.join(map(str, sorted(settings.usable)))})")

    def _ignore(self, arbitration_id: int, is_extended_id: bool) -> bool:
        counters = self.counters
        counters.ignored += 1
        if arbitration_id in (self._handlers if is_extended_id else self._extended):
            counters.lookalikes += 1
        return False

    def _range_reject(self, handler: _Handler, position: int, part: int, value: float) -> bool:
        """Count a value outside its accepted range (``part`` -1: a composite's sum), which
        the reject names as the mapping has it (an open end shown as inf)."""
        mapping = handler.mappings[position]
        if part < 0:
            where = f"{mapping.message}.{'+'.join(mapping.signals)}"
            shown, low, high = value, mapping.low, mapping.high
        else:
            piece = mapping.parts[part]
            where = f"{mapping.message}.{piece.signal}"
            shown, low, high = value / piece.weight, *sorted((piece.low / piece.weight,
                                                                piece.high / piece.weight))
        reason = "nan" if value != value or value in (math.inf, -math.inf) else "range"
        bounds = "" if reason == "nan" else f" outside the accepted range {_range_text(low, high)}"
        return self.counters.reject(reason, where, f"{where} = {shown:g}{bounds} ({mapping.role})")

    def _checksum_reject(self, handler: _Handler, data: bytes | bytearray) -> bool:
        checksum = handler.checksum
        algorithm = "?" if checksum is None else checksum.algorithm
        return self.counters.reject("crc", handler.message.name,
                                    f"{handler.message.name} {bytes(data).hex().upper()} fails "
                                    f"its {algorithm} checksum ({handler.settings.crc})")

    def _counter_reject(self, handler: _Handler, value: int) -> bool:
        name = f"{handler.message.name}.{handler.settings.counter}"
        return self.counters.reject("counter", name, f"{name} = {value}: not the next count")

    def decode(self, arbitration_id: int, data: bytes | bytearray, timestamp: float,
               is_extended_id: bool = False, is_fd: bool = False) -> bool:
        """Check and decode one frame; True when it updated the cache. ``is_fd``: a CAN FD
        frame, rejected (``fd``) unless the DBC has its message as one."""
        handler = (self._extended if is_extended_id else self._handlers).get(arbitration_id)
        if handler is None:
            return self._ignore(arbitration_id, is_extended_id)
        if is_fd and not handler.fd:
            name = handler.message.name
            return self.counters.reject("fd", name, f"{name}: a CAN FD frame ({len(data)} "
                                                    "bytes); the DBC has it as classic CAN")
        if len(data) != handler.length:
            name = handler.message.name
            return self.counters.reject("dlc", name, f"{name}: {len(data)} bytes, "
                                                     f"{handler.length} expected")
        checksum = handler.checksum
        if checksum is not None and not checksum.valid(data):
            return self._checksum_reject(handler, data)
        if handler.layout is not None:
            return self._decode_fast(handler, data, timestamp)
        return self._decode_slow(handler, data, timestamp)

    def _decode_slow(self, handler: _Handler, data: bytes | bytearray, timestamp: float) -> bool:
        """The checks and updates of :meth:`decode` through cantools."""
        try:
            decoded = handler.message.decode_simple(
                data if isinstance(data, bytes) else bytes(data), decode_choices=False
            )
        except (DecodeError, ValueError, KeyError, IndexError) as exc:
            name = handler.message.name
            return self.counters.reject("decode", name, f"{name}: {exc}")
        counter = handler.counter
        if counter is not None:
            count = int(decoded[handler.settings.counter])  # type: ignore[index, arg-type]
            if not counter.accept(count):
                return self._counter_reject(handler, count)
        status = handler.settings.status
        if status is not None:
            state = decoded.get(status)
            if state is not None:
                if state not in handler.usable:
                    return self._status_fault(handler, state)
                if any(self.status_faulted[i] for i in handler.role_indices):
                    for i in handler.role_indices:
                        self.status_faulted[i] = False
        present: list[tuple[_Role, float]] = []
        absent = []
        for position, role in enumerate(handler.roles):
            total = 0.0
            missing = False
            for k, (signal, weight, low, high, absent_value) in enumerate(role.parts):
                raw = decoded.get(signal)
                if raw is None:  # another page of a multiplexed message
                    missing = True
                    break
                if absent_value is not None and abs(raw - absent_value) < 1e-9:  # type: ignore[operator]
                    absent.append(role.slot)  # the sender says: not available in this frame
                    missing = True
                    break
                value = float(raw) * weight  # type: ignore[arg-type]
                if not low <= value <= high or value - value != 0.0:  # (also NaN, inf)
                    return self._range_reject(handler, position, k, value)
                total += value
            if missing:
                continue
            if not role.low <= total <= role.high:
                return self._range_reject(handler, position, -1, total)
            present.append((role, total))
        values = self.values
        updated = self.updated
        for role, total in present:
            value = total * role.scale + role.offset
            if (role.reverse_signal is not None
                    and decoded.get(role.reverse_signal) == role.reverse_value):
                value = -value
            values[role.slot] = value
            updated[role.slot] = timestamp
        for index in absent:
            values[index] = math.nan
            updated[index] = -math.inf
        self._measure(handler, [role.slot for role, _ in present] + absent, timestamp)
        self.counters.accepted += 1
        return True

    def _decode_fast(self, handler: _Handler, data: bytes | bytearray, timestamp: float) -> bool:
        """The checks and updates of :meth:`decode` on the fast path (one integer)."""
        word = int.from_bytes(data, handler.byte_order)  # type: ignore[arg-type]
        counter_field = handler.counter_field
        if counter_field is not None:
            count = (word >> counter_field.start) & counter_field.mask
            if not handler.counter.accept(count):  # type: ignore[union-attr]
                return self._counter_reject(handler, count)
        status_field = handler.status_field
        if status_field is not None:  # (BitField.extract inlined)
            bits = (word >> status_field.start) & status_field.mask
            if status_field.sign_bit and bits & status_field.sign_bit:
                bits -= status_field.sign_bit << 1
            state = bits * status_field.scale + status_field.offset
            if state not in handler.usable:
                return self._status_fault(handler, int(state))
            self._end_status_fault(handler)
        found: list[float | None] = []
        """Per role, in ``fast_roles`` order: its SI value, None where absent (the checks of
        every role pass before any is stored)."""
        # BitField.extract inlined over plain tuples: this is the hottest loop
        for (_, start, mask, sign, dbc_scale, dbc_offset, low, high, scale, offset, reverse,
             reverse_value, absent, extra, total_low, total_high) in handler.fast_roles:
            raw = (word >> start) & mask
            if sign and raw & sign:
                raw -= sign << 1
            if raw == absent:  # the sender says: not available in this frame
                found.append(None)
                continue
            physical = raw * dbc_scale + dbc_offset
            if not low <= physical <= high:
                return self._range_reject(handler, len(found), 0, physical)
            if extra:  # a composite: the sum of its signals
                for k, part in enumerate(extra, start=1):
                    raw = (word >> part.start) & part.mask
                    if part.sign and raw & part.sign:
                        raw -= part.sign << 1
                    if raw == part.absent:
                        physical = math.nan
                        break
                    value = raw * part.dbc_scale + part.dbc_offset
                    if not part.low <= value <= part.high:
                        return self._range_reject(handler, len(found), k, value)
                    physical += value
                if physical != physical:
                    found.append(None)
                    continue
                if not total_low <= physical <= total_high:
                    return self._range_reject(handler, len(found), -1, physical)
            physical = physical * scale + offset
            if reverse is not None and reverse.extract(word) == reverse_value:
                physical = -physical
            found.append(physical)
        return self._store(handler, found, timestamp)

    def _store(self, handler: _Handler, found: Sequence[float | None], timestamp: float) -> bool:
        """A fast-path frame that passed every check: its roles' SI values (None: absent)
        into the cache at ``timestamp``, its period measured, counted accepted."""
        values = self.values
        updated = self.updated
        for index, si in zip(handler.role_indices, found, strict=True):
            if si is None:
                values[index] = math.nan
                updated[index] = -math.inf
            else:
                values[index] = si
                updated[index] = timestamp
        if handler.meter is not None or self._meters:  # (a configured period: told once)
            self._measure(handler, handler.role_indices, timestamp)
        self.counters.accepted += 1
        return True

    def apply(self, handler: _Handler, count: int | None, found: Sequence[float],
              timestamp: float) -> bool:
        """What :meth:`decode` does with a frame of ``handler`` whose checksum, sender status
        and ranges were checked beforehand (:mod:`smo_can.can.batch_decode`), ``count`` its
        alive counter (None: none) and ``found`` its roles' SI values: the checks that
        depend on the frames before it (the counter's continuity, a status fault's end),
        then the update."""
        if count is not None and not handler.counter.accept(count):  # type: ignore[union-attr]
            return self._counter_reject(handler, count)
        if handler.status_field is not None:
            self._end_status_fault(handler)
        return self._store(handler, found, timestamp)

    def _end_status_fault(self, handler: _Handler) -> None:
        """A usable status on the fast path: the message's roles, faulted together by an
        earlier frame (:meth:`_status_fault`), are no longer."""
        indices = handler.role_indices
        faulted = self.status_faulted
        if indices and faulted[indices[0]]:
            for i in indices:
                faulted[i] = False

    def handlers(self) -> list[tuple[tuple[int, bool], _Handler]]:
        """((ID, 29-bit flag), handler) of every message the decoder uses."""
        return [*(((i, False), h) for i, h in self._handlers.items()),
                *(((i, True), h) for i, h in self._extended.items())]

    def value(self, role: str) -> float:
        """Latest value of a role (SI), NaN before the first frame."""
        return self.values[self._index[role]]

    def stale_roles(self, now: float) -> list[str]:
        """Input roles without an accepted frame within stale_periods x their period (or
        without a period yet)."""
        return [
            role for role in self.input_roles
            if not now - self.updated[self._index[role]] <= self.limits[self._index[role]]
        ]

    def unmeasured_roles(self) -> list[str]:
        """Roles whose period is neither configured nor measured yet (never fresh)."""
        return [role for index, role in enumerate(self.roles) if self.limits[index] == -math.inf]

    def faulted_roles(self) -> list[str]:
        """Roles whose latest frame had a not-usable sender status (they are also stale)."""
        return [role for role, faulted in zip(self.roles, self.status_faulted, strict=True)
                if faulted]

    def inputs_fresh(self, now: float) -> bool:
        """True when every input role is fresh (the hot path of the tick)."""
        updated = self.updated
        for index, limit in self._freshness:  # noqa: SIM110 (all() of a generator costs more)
            if not now - updated[index] <= limit:
                return False
        return True

    def sample(self) -> SensorSample:
        """The cached inputs as an estimator sample (NaN where never received)."""
        values = self.values
        if self._all_sensors:
            a, b, c, d, e = self._sensor_indices
            return SensorSample(values[a], values[b], values[c], values[d], values[e])
        swa, yaw, ay, ax, speed = (values[i] if i >= 0 else math.nan for i in self._sensor_indices)
        if self._sensor_indices[4] < 0:
            left, right = self._rear_wheels
            speed = 0.5 * (values[left] + values[right])
        return SensorSample(swa, yaw, ay, ax, speed)

    def _clipping(self, config: CanConfig) -> tuple[tuple[int, int, float, float], ...]:
        slots = []
        for position, role in enumerate(SENSOR_ROLES):
            mapping = config.inputs.get(role)
            if mapping is None or len(mapping.parts) != 1:
                continue
            part = mapping.parts[0]
            signal = config.database.get_message_by_name(mapping.message).get_signal_by_name(
                part.signal)
            ends = clip_ends(signal, part.low, part.high, mapping.scale, mapping.offset,
                             sign_bit=mapping.reverse_signal is not None)
            if ends is not None:
                self.clip_ends[role] = ends
                slots.append((self._index[role], position, ends.low + ends.tolerance,
                              ends.high - ends.tolerance))
        return tuple(slots)

    def clipped(self) -> list[int]:
        """The positions in SENSOR_ROLES of the inputs that have sat on an end of their
        signal's range for ``CLIPPED_FRAMES`` frames in a row (their first such frame at
        least ``CLIPPED_FRAMES`` - 1.5 periods before the latest: jitter-proof; the sender
        clips there, the car's value is at least that); empty as a rule (the tick's hot
        path). Counted in frames, not ticks, so that it does not depend on the loop rate."""
        values = self.values
        since = self._clip_since
        lost = []
        for k, (index, position, low, high) in enumerate(self._clip_slots):
            value = values[index]
            if value <= low or value >= high:
                stamp = self.updated[index]
                first = since[k]
                if first != first:  # (NaN) its first frame on the end
                    since[k] = first = stamp
                limit = self.limits[index]
                if limit > 0.0 and stamp - first >= _CLIP_SPAN * limit / self._stale_periods:
                    lost.append(position)
            elif since[k] == since[k]:
                since[k] = math.nan
        return lost

    def rear_wheels(self) -> tuple[float, float] | None:
        """(left, right) rear wheel speeds [m/s] where both are mapped, else None."""
        left, right = self._rear_wheels
        if left < 0 or right < 0:
            return None
        return self.values[left], self.values[right]

    def fresh_sample(self, now: float) -> SensorSample:
        """The inputs fresh at ``now`` as a sample, NaN where a role is stale (a stale input is
        a gap, never its last value held)."""
        values = self.values
        updated = self.updated
        limits = self.limits

        def fresh(index: int) -> float:
            return values[index] if index >= 0 and now - updated[index] <= limits[index] else (
                math.nan)

        swa, yaw, ay, ax, speed = (fresh(i) for i in self._sensor_indices)
        if self._sensor_indices[4] < 0:
            left, right = self._rear_wheels
            speed = 0.5 * (fresh(left) + fresh(right))
        return SensorSample(swa, yaw, ay, ax, speed)

    def reference(self, now: float | None = None) -> dict[str, float]:
        """Latest reference values by role (SI); with ``now``, NaN where stale (no frame with
        the value within stale_periods x its period: a reference dropout is a gap)."""
        return {role: self.reference_value(role, now) for role in REFERENCE_ROLES
                if role in self._index}

    def stale_limit(self, role: str) -> float:
        """How long [s] a role's value is fresh after its frame (stale_periods x period;
        -inf while its period is unknown)."""
        return self.limits[self._index[role]]

    def reference_value(self, role: str, now: float | None = None) -> float:
        """A role's latest value; with ``now``, NaN when it is stale at that time."""
        index = self._index[role]
        if now is not None and not now - self.updated[index] <= self.limits[index]:
            return math.nan
        return self.values[index]
