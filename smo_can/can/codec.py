"""Frame codecs: CAN frames <-> role values, with the checks cantools does not make.

Pure: no bus, no loop, no clock. Messages and signal ranges are looked up once
at construction; decoding uses cantools' compiled codecs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

from cantools.database.can import Message
from cantools.database.errors import DecodeError

from smo_can.can.config import CanConfig, MessageSettings, SignalMapping, invalid_raw
from smo_can.can.e2e import CounterCheck, checksum_seed, checksum_with_seed
from smo_can.can.layout import BitField, LittleEndianLayout
from smo_can.can.schema import (
    BELOW_MINIMUM_SPEED,
    DEGREES,
    ESTIMATE_MESSAGE,
    ESTIMATE_SIGNALS,
    ESTIMATE_VALID,
    INPUT_FAULT,
    OUTPUT_CLAMPED,
    PARAMETER_SIGNALS,
    PARAMETERS_MESSAGE,
    PARAMETERS_VALID,
    TRUST_BOUNDS,
    TRUST_MESSAGE,
    TRUST_SIGNALS,
    OutputSignal,
)
from smo_can.estimation.records import Estimate, SensorSample
from smo_can.estimation.roles import REFERENCE_ROLES, SENSOR_ROLES, WHEEL_ROLES

REJECT_CLASSES = ("dlc", "crc", "counter", "status", "range", "nan", "decode")
"""Why an input frame was rejected (each counted in :attr:`InputDecoder.rejects`)."""

_RANGE_TOLERANCE = 1e-9


def _checksum_byte(message: Message, crc_signal: str | None) -> int:
    if crc_signal is None:
        return -1
    return int(message.get_signal_by_name(crc_signal).start // 8)


def _signal_range(message: Message, name: str) -> tuple[float, float]:
    signal = message.get_signal_by_name(name)
    lowest = -math.inf if signal.minimum is None else float(signal.minimum)
    highest = math.inf if signal.maximum is None else float(signal.maximum)
    return lowest - _RANGE_TOLERANCE, highest + _RANGE_TOLERANCE


_NO_RAW = -(1 << 80)
"""A raw value no signal has (the fast path's "no invalid value")."""


class _Role(NamedTuple):
    """One role of an input message on the general (cantools) path."""

    slot: int
    """Index in the decoder's value cache."""
    signal: str
    scale: float
    offset: float
    low: float
    high: float
    """DBC range (physical, with tolerance)."""
    reverse_signal: str | None
    reverse_value: float | None
    absent: float | None
    """Physical value that means absent (None if the DBC names none)."""


class _FastRole(NamedTuple):
    """One role of a plain little-endian input message: the bit field inlined (the hot loop
    unpacks it like a plain tuple)."""

    slot: int
    """Index in the decoder's value cache."""
    start: int
    mask: int
    sign: int
    """Sign bit (0 for an unsigned signal)."""
    dbc_scale: float
    dbc_offset: float
    low: float
    high: float
    """DBC range (physical, with tolerance)."""
    scale: float
    offset: float
    """SI = physical x scale + offset (the CAN config's mapping)."""
    reverse: BitField | None
    reverse_value: float | None
    absent: int
    """Raw value that means absent, or _NO_RAW."""


@dataclass
class _Handler:
    """Everything needed to check and decode one input message, built once."""

    message: Message
    settings: MessageSettings
    checksum_byte: int
    counter: CounterCheck | None
    length: int = 0
    seed: int = 0
    """CRC state after the data ID bytes."""
    roles: list[_Role] = field(default_factory=list)
    layout: LittleEndianLayout | None = None
    """The fast path, for plain little-endian messages."""
    fast_roles: list[_FastRole] = field(default_factory=list)
    counter_field: BitField | None = None
    status_field: BitField | None = None
    """The sender's status signal on the fast path (``settings.status`` on the slow one)."""
    usable: frozenset[int] = frozenset()
    role_indices: list[int] = field(default_factory=list)
    """Cache indices of the roles of this message (faulted by a bad status)."""


@dataclass
class DecoderCounters:
    """Frames seen by the decoder."""

    accepted: int = 0
    ignored: int = 0
    """Frames with an ID that no mapped role uses (not an error)."""
    lookalikes: int = 0
    """Of the ignored: frames whose ID number is an input's in the other format (11/29-bit)."""
    rejects: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REJECT_CLASSES, 0))

    @property
    def rejected(self) -> int:
        """All rejected frames."""
        return sum(self.rejects.values())


class InputDecoder:
    """Decodes input and reference frames into a latest-value cache of the roles.

    A frame that fails a check (DLC, CRC, alive counter, DBC range, NaN, decode)
    updates nothing and is counted by class. A frame whose sender status says
    not usable (``status``/``usable`` of the message) is counted as ``status``
    and faults the message's input roles at once (they read as stale until a
    usable frame comes). A frame's identity is (ID, extended flag): a 29-bit
    frame whose number equals an 11-bit input's ID (or the reverse) is ignored
    and counted in ``lookalikes``. Values are SI and ISO 8855 after the
    mapping's scale and offset.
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
        self._periods: list[float] = [0.0] * len(self.roles)
        mappings = {**config.inputs, **config.references}
        for index, role in enumerate(self.roles):
            mapping = mappings[role]
            settings = config.messages[mapping.message]
            message = config.database.get_message_by_name(mapping.message)
            table = self._extended if settings.extended else self._handlers
            handler = table.get(message.frame_id)
            if handler is None:
                modulo = (
                    None if settings.counter is None
                    else 1 << message.get_signal_by_name(settings.counter).length
                )
                handler = _Handler(
                    message, settings, _checksum_byte(message, settings.crc),
                    None if modulo is None else CounterCheck(modulo, config.max_counter_skips),
                    message.length, checksum_seed(settings.data_id),
                    usable=settings.usable,
                )
                if LittleEndianLayout.supports(message):
                    handler.layout = LittleEndianLayout(message)
                    if settings.counter is not None:
                        handler.counter_field = handler.layout.fields[settings.counter]
                    if settings.status is not None:
                        handler.status_field = handler.layout.fields[settings.status]
                table[message.frame_id] = handler
            handler.role_indices.append(index)
            low, high = _signal_range(message, mapping.signal)
            absent = invalid_raw(message, mapping.signal)
            signal = message.get_signal_by_name(mapping.signal)
            handler.roles.append(_Role(index, mapping.signal, mapping.scale, mapping.offset, low, high,
                                       mapping.reverse_signal, mapping.reverse_value,
                                       None if absent is None
                                       else absent * float(signal.scale) + float(signal.offset)))
            if handler.layout is not None:
                fields = handler.layout.fields
                bits = fields[mapping.signal]
                handler.fast_roles.append(_FastRole(
                    index, bits.start, bits.mask, bits.sign_bit, bits.scale, bits.offset, low, high,
                    mapping.scale, mapping.offset,
                    None if mapping.reverse_signal is None else fields[mapping.reverse_signal],
                    mapping.reverse_value, _NO_RAW if absent is None else absent,
                ))
            self._periods[index] = settings.period * config.stale_periods
        self._index = {role: i for i, role in enumerate(self.roles)}
        self._sensor_indices = [self._index.get(role, -1) for role in SENSOR_ROLES]
        self._rear_wheels = (
            self._index.get("wheel_speed_rear_left", -1),
            self._index.get("wheel_speed_rear_right", -1),
        )
        self.input_roles = [r for r in self.roles if r in SENSOR_ROLES or r in WHEEL_ROLES]
        """Roles the estimator depends on (references excluded)."""
        self.input_ids = sorted({
            self.config.database.get_message_by_name(self.config.inputs[r].message).frame_id
            for r in self.input_roles
        } | {
            self.config.database.get_message_by_name(m.message).frame_id
            for m in self.config.references.values()
        })
        """Frame IDs the decoder uses (for kernel receive filters; see ``extended_ids``)."""
        self.extended_ids = sorted(self._extended)
        """Of ``input_ids``, those that are 29-bit IDs."""
        self._freshness = [(self._index[r], self._periods[self._index[r]]) for r in self.input_roles]

    def reset(self) -> None:
        """Forget every value and counter state (counters of frames are kept)."""
        self.values[:] = [math.nan] * len(self.roles)
        self.updated[:] = [-math.inf] * len(self.roles)
        self.status_faulted[:] = [False] * len(self.roles)
        for handler in [*self._handlers.values(), *self._extended.values()]:
            if handler.counter is not None:
                handler.counter.reset()

    def _status_fault(self, handler: _Handler) -> bool:
        """A frame whose sender says its values are not usable: fault the message's roles."""
        self.counters.rejects["status"] += 1
        updated = self.updated
        faulted = self.status_faulted
        for index in handler.role_indices:
            updated[index] = -math.inf
            faulted[index] = True
        return False

    def _ignore(self, arbitration_id: int, is_extended_id: bool) -> bool:
        counters = self.counters
        counters.ignored += 1
        if arbitration_id in (self._handlers if is_extended_id else self._extended):
            counters.lookalikes += 1
        return False

    def decode(self, arbitration_id: int, data: bytes | bytearray, timestamp: float,
               is_extended_id: bool = False) -> bool:
        """Check and decode one frame; True when it updated the cache."""
        handler = (self._extended if is_extended_id else self._handlers).get(arbitration_id)
        if handler is None:
            return self._ignore(arbitration_id, is_extended_id)
        if len(data) != handler.length:
            self.counters.rejects["dlc"] += 1
            return False
        checksum_byte = handler.checksum_byte
        if checksum_byte >= 0 and checksum_with_seed(handler.seed, data, checksum_byte) != data[
            checksum_byte
        ]:
            self.counters.rejects["crc"] += 1
            return False
        if handler.layout is not None:
            return self._decode_fast(handler, data, timestamp)
        try:
            decoded = handler.message.decode_simple(
                data if isinstance(data, bytes) else bytes(data), decode_choices=False
            )
        except (DecodeError, ValueError, KeyError, IndexError):
            self.counters.rejects["decode"] += 1
            return False
        counter = handler.counter
        if counter is not None and not counter.accept(
            int(decoded[handler.settings.counter])  # type: ignore[index, arg-type]
        ):
            self.counters.rejects["counter"] += 1
            return False
        status = handler.settings.status
        if status is not None:
            state = decoded.get(status)
            if state is not None:
                if state not in handler.usable:
                    return self._status_fault(handler)
                if any(self.status_faulted[i] for i in handler.role_indices):
                    for i in handler.role_indices:
                        self.status_faulted[i] = False
        present = []
        absent = []
        for role in handler.roles:
            raw = decoded.get(role.signal)
            if raw is None:  # another page of a multiplexed message
                continue
            if role.absent is not None and abs(raw - role.absent) < 1e-9:  # type: ignore[operator]
                absent.append(role.slot)  # the sender says: not available in this frame
                continue
            if not role.low <= raw <= role.high:  # type: ignore[operator]
                value = float(raw)  # type: ignore[arg-type]
                reason = "nan" if value != value or value in (math.inf, -math.inf) else "range"
                self.counters.rejects[reason] += 1
                return False
            present.append((role, raw))
        values = self.values
        updated = self.updated
        for (index, _, scale, offset, _, _, reverse_signal, reverse_value, _), raw in present:
            value = raw * scale + offset  # type: ignore[operator]
            if reverse_signal is not None and decoded[reverse_signal] == reverse_value:
                value = -value
            values[index] = value
            updated[index] = timestamp
        for index in absent:
            values[index] = math.nan
            updated[index] = -math.inf
        self.counters.accepted += 1
        return True

    def _decode_fast(self, handler: _Handler, data: bytes | bytearray, timestamp: float) -> bool:
        """The checks and updates of :meth:`decode` on the little-endian fast path."""
        word = int.from_bytes(data, "little")
        counter_field = handler.counter_field
        if counter_field is not None and not handler.counter.accept(  # type: ignore[union-attr]
            (word >> counter_field.start) & counter_field.mask
        ):
            self.counters.rejects["counter"] += 1
            return False
        status_field = handler.status_field
        if status_field is not None:
            if status_field.extract(word) not in handler.usable:
                return self._status_fault(handler)
            faulted = self.status_faulted
            if faulted[handler.role_indices[0]] if handler.role_indices else False:
                for i in handler.role_indices:
                    faulted[i] = False
        present: list[float | None] = []
        # BitField.extract inlined over plain tuples: this is the hottest loop
        for _, start, mask, sign, dbc_scale, dbc_offset, low, high, _, _, _, _, absent in (
            handler.fast_roles
        ):
            raw = (word >> start) & mask
            if sign and raw & sign:
                raw -= sign << 1
            if raw == absent:  # the sender says: not available in this frame
                present.append(None)
                continue
            physical = raw * dbc_scale + dbc_offset
            if not low <= physical <= high:
                self.counters.rejects["range"] += 1
                return False
            present.append(physical)
        values = self.values
        updated = self.updated
        for (index, _, _, _, _, _, _, _, scale, offset, reverse, reverse_value, _), found in zip(
            handler.fast_roles, present, strict=True
        ):
            if found is None:
                values[index] = math.nan
                updated[index] = -math.inf
                continue
            value = found * scale + offset
            if reverse is not None and reverse.extract(word) == reverse_value:
                value = -value
            values[index] = value
            updated[index] = timestamp
        self.counters.accepted += 1
        return True

    def value(self, role: str) -> float:
        """Latest value of a role (SI), NaN before the first frame."""
        return self.values[self._index[role]]

    def stale_roles(self, now: float) -> list[str]:
        """Input roles without an accepted frame within stale_periods x their period."""
        return [
            role for role in self.input_roles
            if now - self.updated[self._index[role]] > self._periods[self._index[role]]
        ]

    def faulted_roles(self) -> list[str]:
        """Roles whose latest frame had a not-usable sender status (they are also stale)."""
        return [role for role, faulted in zip(self.roles, self.status_faulted, strict=True)
                if faulted]

    def inputs_fresh(self, now: float) -> bool:
        """True when every input role is fresh (the hot path of the tick)."""
        updated = self.updated
        return all(now - updated[index] <= limit for index, limit in self._freshness)

    def sample(self) -> SensorSample:
        """The cached inputs as an estimator sample (NaN where never received)."""
        values = self.values
        swa, yaw, ay, ax, speed = (values[i] if i >= 0 else math.nan for i in self._sensor_indices)
        if self._sensor_indices[4] < 0:
            left, right = self._rear_wheels
            speed = 0.5 * (values[left] + values[right])
        return SensorSample(swa, yaw, ay, ax, speed)

    def reference(self, now: float | None = None) -> dict[str, float]:
        """Latest reference values by role (SI); with ``now``, NaN where stale (no frame with
        the value within stale_periods x its period: a reference dropout is a gap)."""
        return {role: self.reference_value(role, now) for role in REFERENCE_ROLES
                if role in self._index}

    def stale_limit(self, role: str) -> float:
        """How long [s] a role's value is fresh after its frame (stale_periods x period)."""
        return self._periods[self._index[role]]

    def reference_value(self, role: str, now: float | None = None) -> float:
        """A role's latest value; with ``now``, NaN when it is stale at that time."""
        index = self._index[role]
        if now is not None and now - self.updated[index] > self._periods[index]:
            return math.nan
        return self.values[index]


class _FrameEncoder:
    """Encodes one message with clamping, alive counter and checksum."""

    def __init__(self, message: Message, settings: MessageSettings) -> None:
        self.message = message
        self.settings = settings
        self.checksum_byte = _checksum_byte(message, settings.crc)
        self.ranges = {s.name: _signal_range(message, s.name) for s in message.signals}
        self.counter_modulo = (
            1 << message.get_signal_by_name(settings.counter).length if settings.counter else 1
        )
        self.counter_value = 0
        self.layout = LittleEndianLayout(message) if LittleEndianLayout.supports(message) else None
        self._seed = checksum_seed(settings.data_id)

    def clamp(self, values: dict[str, float]) -> bool:
        """Clamp values in place into their DBC range (NaN -> 0); True if any changed."""
        clamped = False
        ranges = self.ranges
        for name, value in values.items():
            low, high = ranges[name]
            if value != value:
                values[name] = 0.0
                clamped = True
            elif value < low:
                values[name] = low + _RANGE_TOLERANCE
                clamped = True
            elif value > high:
                values[name] = high - _RANGE_TOLERANCE
                clamped = True
        return clamped

    def encode(self, values: dict[str, float],
               absent: dict[str, float] | None = None) -> tuple[bytes, bool]:
        """(frame data, clamped): values clamped into the DBC range, counter and CRC set;
        ``absent``: signals set to their not-available value (physical, unclamped)."""
        clamped = self.clamp(values)
        if absent:
            values.update(absent)
        return self.pack(values), clamped

    def pack(self, values: dict[str, float]) -> bytes:
        """Frame data of ``values`` as they are (in range: see :meth:`clamp`), with the
        alive counter and the checksum set."""
        settings = self.settings
        if settings.counter is not None:
            values[settings.counter] = self.counter_value
            self.counter_value = (self.counter_value + 1) % self.counter_modulo
        if settings.crc is not None:
            values[settings.crc] = 0
        if self.layout is not None:
            data = self.layout.pack(values)
        else:
            data = bytearray(self.message.encode(values, scaling=True, padding=False, strict=False))
        if self.checksum_byte >= 0:
            data[self.checksum_byte] = checksum_with_seed(self._seed, data, self.checksum_byte)
        return bytes(data)


class _TrustField(NamedTuple):
    """How one SMO_Trust value goes out: its bus range as raw values and its NotAvailable."""

    factor: float
    """bus value = SI value x factor."""
    scale: float
    offset: float
    """The DBC's: bus value = raw x scale + offset (scale > 0, see the config's check)."""
    low: int
    high: int
    """The raw values of the DBC range (NotAvailable not among them)."""
    not_available: int
    """The NotAvailable raw value."""
    bound: bool
    """A bound: rounded up, and an infinite one sent at the top; else rounded to nearest,
    and a non-finite one not available."""


def available_values_decoder(
    message: Message, names: tuple[str, ...]
) -> Callable[[bytes], tuple[float, ...]]:
    """Frame data -> the named signals' values in the DBC's units, in ``names`` order, NaN
    where a signal carries its NotAvailable raw value (:func:`invalid_raw`): how SMO_Trust
    is read back (a capture's decoder, the demo's live line)."""
    fields = []
    for name in names:
        signal = message.get_signal_by_name(name)
        fields.append((name, invalid_raw(message, name), float(signal.scale),
                       float(signal.offset)))

    def decode(data: bytes) -> tuple[float, ...]:
        raw = message.decode_simple(data, decode_choices=False, scaling=False)
        return tuple(
            math.nan if raw[name] == absent else float(raw[name]) * scale + offset  # type: ignore[arg-type]
            for name, absent, scale, offset in fields
        )

    return decode


def _trust_raw(field: _TrustField, si: float) -> int:
    """The raw value of an SI value: NotAvailable for NaN or a value below the range, the
    range's top above it, a bound rounded up to the resolution (never smaller than it is)."""
    factor, scale, offset, low, high, not_available, bound = field
    value = si * factor
    if value != value:
        return not_available
    raw = (value - offset) / scale
    if raw < low - 0.5:  # a negative bound, friction or share: not a value
        return not_available
    if raw > high:
        return not_available if raw == math.inf and not bound else high
    # a bound up, but not a whole step for the last bits of a value on the grid
    whole = math.ceil(raw - 1e-9) if bound else round(raw)
    return whole if whole >= low else low


def _trust_field(message: Message, signal: OutputSignal) -> _TrustField:
    dbc = message.get_signal_by_name(signal.name)
    scale, offset = float(dbc.scale), float(dbc.offset)
    bits_low = -(1 << (dbc.length - 1)) if dbc.is_signed else 0
    bits_high = (1 << (dbc.length - 1)) - 1 if dbc.is_signed else (1 << dbc.length) - 1
    low = bits_low if dbc.minimum is None else max(bits_low, math.ceil(
        (float(dbc.minimum) - offset) / scale - 1e-9))
    high = bits_high if dbc.maximum is None else min(bits_high, math.floor(
        (float(dbc.maximum) - offset) / scale + 1e-9))
    not_available = invalid_raw(message, signal.name)
    if not_available is None:  # refused by the config
        raise ValueError(f"{message.name}.{signal.name} has no NotAvailable value")
    if not_available == low:
        low += 1
    if not_available == high:
        high -= 1
    return _TrustField(signal.factor, scale, offset, low, high, not_available,
                       signal in TRUST_BOUNDS)


class _TrustEncoder:
    """SMO_Trust's values (SI, TRUST_SIGNALS order) -> frame data, with counter and CRC; a
    plain little-endian message is packed from the raw values in one integer."""

    def __init__(self, message: Message, settings: MessageSettings) -> None:
        self.frame = _FrameEncoder(message, settings)
        """The general path, and the alive counter of both paths."""
        self.fields = tuple(_trust_field(message, s) for s in TRUST_SIGNALS)
        self.names = tuple(s.name for s in TRUST_SIGNALS)
        self._unavailable = tuple(f.not_available for f in self.fields)
        layout = self.frame.layout
        self._shifts: tuple[tuple[int, int], ...] | None = None
        """(start, mask) of each value on the fast path, else None."""
        if layout is not None and settings.counter is not None and settings.crc is not None:
            fields = layout.fields
            self._shifts = tuple((fields[name].start, fields[name].mask) for name in self.names)
            self._counter_start = fields[settings.counter].start
            self._length = message.length
            self._checksum_byte = self.frame.checksum_byte
            self._seed = checksum_seed(settings.data_id)

    def encode(self, values: tuple[float, float, float, float] | None) -> bytes:
        """The frame of ``values`` (None: every value NotAvailable)."""
        f0, f1, f2, f3 = fields = self.fields
        if values is None:
            raws = self._unavailable
        else:
            v0, v1, v2, v3 = values
            raws = (_trust_raw(f0, v0), _trust_raw(f1, v1), _trust_raw(f2, v2),
                    _trust_raw(f3, v3))
        frame = self.frame
        shifts = self._shifts
        if shifts is None:  # another layout: through cantools, physical values
            return frame.pack({name: raw * f.scale + f.offset
                               for name, f, raw in zip(self.names, fields, raws, strict=True)})
        counter = frame.counter_value
        frame.counter_value = (counter + 1) % frame.counter_modulo
        (s0, m0), (s1, m1), (s2, m2), (s3, m3) = shifts
        r0, r1, r2, r3 = raws  # a signed raw value in its two's complement (the mask)
        data = bytearray(((counter << self._counter_start) | ((r0 & m0) << s0) | ((r1 & m1) << s1)
                          | ((r2 & m2) << s2) | ((r3 & m3) << s3)).to_bytes(self._length, "little"))
        checksum_byte = self._checksum_byte
        data[checksum_byte] = checksum_with_seed(self._seed, data, checksum_byte)
        return bytes(data)


_LATERAL_VELOCITY, _BODY_SLIP_ANGLE, _REAR_SLIP_ANGLE = (s.name for s in ESTIMATE_SIGNALS)
(_FRONT_CORNERING_STIFFNESS, _REAR_CORNERING_STIFFNESS, _LATERAL_ACCELERATION_BIAS,
 _BANK_ANGLE) = (s.name for s in PARAMETER_SIGNALS)


class OutputEncoder:
    """Estimate -> SMO_Estimate, SMO_Parameters and SMO_Trust frames (counter, CRC, clamped,
    never NaN).

    Every output is checked before encoding: a non-finite value, a value outside
    its DBC range (clamped: ``OutputClamped``) or a non-positive stiffness never
    goes out flagged valid. ``EstimateValid`` needs the estimate in range and
    every parameter finite (a NaN stiffness means the observer state is lost);
    ``ParametersValid`` needs ``EstimateValid`` and every parameter in range.
    SMO_Trust (when the output DBC has it: ``has_trust``) carries its values only
    with ``EstimateValid``; NaN, a value below its range or an estimate that is
    not valid go out as NotAvailable, a value above the range at the top, a
    bound rounded up (:class:`_TrustField`).
    """

    def __init__(self, config: CanConfig) -> None:
        database = config.output_database
        estimate = config.output_messages[ESTIMATE_MESSAGE]
        parameters = config.output_messages[PARAMETERS_MESSAGE]
        self.estimate_id = estimate.frame_id
        self.parameters_id = parameters.frame_id
        self.estimate_extended = estimate.extended
        self.parameters_extended = parameters.extended
        self.estimate_period = estimate.period
        self.parameters_period = parameters.period
        self._estimate = _FrameEncoder(database.get_message_by_name(estimate.name), estimate)
        self._parameters = _FrameEncoder(database.get_message_by_name(parameters.name), parameters)
        def si_range(ranges: dict[str, tuple[float, float]], signal: OutputSignal
                     ) -> tuple[float, float]:
            low, high = ranges[signal.name]
            to_si = 1.0 / signal.factor
            return low * to_si, high * to_si

        # the DBC ranges in SI, as (low, high) of lateral velocity, body and rear slip
        self._estimate_limits = tuple(si_range(self._estimate.ranges, s) for s in ESTIMATE_SIGNALS)
        front, rear, bias, bank = (si_range(self._parameters.ranges, s) for s in PARAMETER_SIGNALS)
        self._parameter_limits = ((max(0.0, front[0]), front[1]), (max(0.0, rear[0]), rear[1]),
                                  bias, bank)
        trust = config.output_messages.get(TRUST_MESSAGE)
        self.has_trust = trust is not None
        """True when the output DBC has SMO_Trust (it is then sent)."""
        self.trust_id = -1 if trust is None else trust.frame_id
        self.trust_extended = False if trust is None else trust.extended
        self.trust_period = math.inf if trust is None else trust.period
        self._trust = (None if trust is None else _TrustEncoder(
            database.get_message_by_name(trust.name), trust))

    def estimate_ok(self, estimate: Estimate) -> bool:
        """True when the estimate's values fit their DBC ranges and the parameters are finite."""
        (v_low, v_high), (b_low, b_high), (r_low, r_high) = self._estimate_limits
        return (
            v_low <= estimate.lateral_velocity <= v_high
            and b_low <= estimate.body_slip_angle <= b_high
            and r_low <= estimate.rear_slip_angle <= r_high
            and math.isfinite(estimate.front_cornering_stiffness)
            and math.isfinite(estimate.rear_cornering_stiffness)
            and math.isfinite(estimate.lateral_acceleration_bias)
            and math.isfinite(estimate.bank_angle)
        )

    def parameters_ok(self, estimate: Estimate) -> bool:
        """True when every parameter fits its DBC range and the stiffnesses are positive."""
        (f_low, f_high), (r_low, r_high), (a_low, a_high), (p_low, p_high) = self._parameter_limits
        return (
            f_low < estimate.front_cornering_stiffness <= f_high
            and r_low < estimate.rear_cornering_stiffness <= r_high
            and a_low <= estimate.lateral_acceleration_bias <= a_high
            and p_low <= estimate.bank_angle <= p_high
        )

    def estimate_frame(
        self, estimate: Estimate, input_fault: bool, below_minimum_speed: bool,
        valid: bool | None = None,
    ) -> tuple[int, bytes]:
        """The SMO_Estimate frame; EstimateValid only when the estimate is valid, inputs OK and
        :meth:`estimate_ok` (``valid``: that verdict, when the caller has it already)."""
        if valid is None:
            valid = estimate.valid and not input_fault and self.estimate_ok(estimate)
        values = {
            _LATERAL_VELOCITY: estimate.lateral_velocity,
            _BODY_SLIP_ANGLE: estimate.body_slip_angle * DEGREES,
            _REAR_SLIP_ANGLE: estimate.rear_slip_angle * DEGREES,
        }
        clamped = self._estimate.clamp(values)  # the values only, once; the flags are 0/1
        values[INPUT_FAULT] = 1.0 if input_fault else 0.0
        values[BELOW_MINIMUM_SPEED] = 1.0 if below_minimum_speed else 0.0
        values[OUTPUT_CLAMPED] = 1.0 if clamped else 0.0
        values[ESTIMATE_VALID] = 1.0 if valid and not clamped else 0.0
        return self.estimate_id, self._estimate.pack(values)

    def parameters_frame(self, estimate: Estimate, valid: bool) -> tuple[int, bytes]:
        """The SMO_Parameters frame (stiffnesses, bias, bank angle); ParametersValid when
        ``valid`` (the EstimateValid verdict) and :meth:`parameters_ok`."""
        values = {
            _FRONT_CORNERING_STIFFNESS: estimate.front_cornering_stiffness,
            _REAR_CORNERING_STIFFNESS: estimate.rear_cornering_stiffness,
            _LATERAL_ACCELERATION_BIAS: estimate.lateral_acceleration_bias,
            _BANK_ANGLE: estimate.bank_angle * DEGREES,
        }
        ok = valid and self.parameters_ok(estimate)
        clamped = self._parameters.clamp(values)  # the values only, once
        values[PARAMETERS_VALID] = 1.0 if ok and not clamped else 0.0
        return self.parameters_id, self._parameters.pack(values)

    def trust_frame(self, estimate: Estimate, valid: bool) -> tuple[int, bytes]:
        """The SMO_Trust frame (bounds, road friction, friction utilization), its values
        NotAvailable unless ``valid`` (the EstimateValid verdict); only when ``has_trust``."""
        encoder = self._trust
        if encoder is None:
            raise ValueError(f"the output DBC has no {TRUST_MESSAGE}")
        return self.trust_id, encoder.encode((
            estimate.rear_slip_angle_bound, estimate.body_slip_angle_bound,
            estimate.road_friction, estimate.friction_utilization) if valid else None)


def _mux_pages(message: Message) -> tuple[str | None, dict[float, set[str]]]:
    """(multiplexer signal, page value -> signal names) of a message."""
    for node in message.signal_tree:
        if isinstance(node, dict):
            (selector, pages), = node.items()
            return selector, {
                float(value): {n for n in names if isinstance(n, str)}
                for value, names in pages.items()
            }
    return None, {}


@dataclass
class _InputMessage:
    """How one input or reference message is encoded, worked out once."""

    encoder: _FrameEncoder
    mapped: list[SignalMapping]
    selector: str | None
    """Multiplexer signal, or None."""
    pages: list[float]
    """Multiplexer values that carry a mapped signal (alternated from frame to frame)."""
    page_signals: dict[float, set[str]]
    """Multiplexer value -> the signals of that page."""
    paged: set[str]
    """Signals that belong to some page (left out of the other pages' frames)."""
    absent: dict[str, float] = field(default_factory=dict)
    """Signal -> the physical value of its not-available raw value (see :func:`invalid_raw`)."""


class InputEncoder:
    """Role values -> input and reference frames (the inverse mapping, for csv2log and tests)."""

    def __init__(self, config: CanConfig) -> None:
        self.config = config
        self._messages: dict[int, _InputMessage] = {}
        mappings = {**config.inputs, **config.references}
        by_message: dict[str, list[SignalMapping]] = {}
        for mapping in mappings.values():
            by_message.setdefault(mapping.message, []).append(mapping)
        for name, mapped in by_message.items():
            message = config.database.get_message_by_name(name)
            selector, pages = _mux_pages(message)
            used_pages = sorted(
                value for value, names in pages.items() if any(m.signal in names for m in mapped)
            )
            absent = {}
            for mapping in mapped:
                raw = invalid_raw(message, mapping.signal)
                if raw is not None:
                    signal = message.get_signal_by_name(mapping.signal)
                    absent[mapping.signal] = raw * float(signal.scale) + float(signal.offset)
            self._messages[message.frame_id] = _InputMessage(
                _FrameEncoder(message, config.messages[name]), mapped, selector, used_pages,
                pages, set().union(*pages.values()) if pages else set(), absent,
            )

    def periods(self) -> dict[int, float]:
        """Transmit period [s] per frame ID (GenMsgCycleTime, else the configured period)."""
        out = {}
        for frame_id, entry in self._messages.items():
            cycle = entry.encoder.message.cycle_time
            out[frame_id] = (
                cycle / 1000.0 if cycle else entry.encoder.settings.period / max(1, len(entry.pages))
            )
        return out

    def message_ids(self, *, references: bool) -> list[int]:
        """Frame IDs of the input messages, and of the reference messages when asked."""
        return [
            frame_id for frame_id, entry in self._messages.items()
            if references or not all(m.role in REFERENCE_ROLES for m in entry.mapped)
        ]

    def encode(self, frame_id: int, values: dict[str, float]) -> bytes:
        """One frame of ``frame_id`` from role values (SI); pages of a multiplexed message
        alternate from one call to the next."""
        entry = self._messages.get(frame_id)
        if entry is None:
            raise KeyError(f"no input message with frame ID {frame_id:#x}")
        encoder = entry.encoder
        signals: dict[str, float] = {s.name: 0.0 for s in encoder.message.signals}
        page_signals: set[str] | None = None
        if entry.selector is not None:
            page = entry.pages[encoder.counter_value % len(entry.pages)]
            page_signals = entry.page_signals[page]
            signals = {name: value for name, value in signals.items()
                       if name in page_signals or name not in entry.paged}
            signals[entry.selector] = page
        status = encoder.settings.status
        if status is not None and status in signals:
            signals[status] = float(min(encoder.settings.usable))
        unavailable: dict[str, float] = {}
        for mapping in entry.mapped:
            if page_signals is not None and mapping.signal not in page_signals:
                continue
            value = values.get(mapping.role, math.nan)
            if value != value and mapping.signal in entry.absent:
                unavailable[mapping.signal] = entry.absent[mapping.signal]
                continue
            if mapping.reverse_signal is not None:
                reversing = value < 0.0
                signals[mapping.reverse_signal] = float(
                    mapping.reverse_value if reversing else mapping.forward_value  # type: ignore[arg-type]
                )
                value = abs(value)
            signals[mapping.signal] = (value - mapping.offset) / mapping.scale
        data, _ = encoder.encode(signals, unavailable)
        return data

    def can_mark_absent(self, role: str) -> bool:
        """True when the role's signal has a not-available value (it can be left out)."""
        for entry in self._messages.values():
            for mapping in entry.mapped:
                if mapping.role == role:
                    return mapping.signal in entry.absent
        return False


def role_values(sample: SensorSample, reference: dict[str, float] | None = None) -> dict[str, float]:
    """Role values from a sensor sample (+ reference), wheel speeds all equal to the speed."""
    values = {
        "steering_wheel_angle": sample.steering_wheel_angle,
        "yaw_rate": sample.yaw_rate,
        "lateral_acceleration": sample.lateral_acceleration,
        "longitudinal_acceleration": sample.longitudinal_acceleration,
        "vehicle_speed": sample.vehicle_speed,
    }
    for role in WHEEL_ROLES:
        values[role] = sample.vehicle_speed
    if reference:
        values.update(reference)
    return values
