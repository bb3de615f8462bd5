"""Frame encoders: estimates -> the observer's output frames, with the checks cantools does
not make (clamped into range, counter and CRC, never NaN); :class:`FrameEncoder` packs any
message (also the input frames of :mod:`smo_can.can.input_encoder`).

Pure: no bus, no loop, no clock. Messages and signal ranges are looked up once at
construction. The input side is :mod:`smo_can.can.decoder`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Literal, NamedTuple

from cantools.database.can import Message

from smo_can.can.config import CanConfig, MessageSettings, invalid_raw
from smo_can.can.layout import BitField, IntegerLayout, bit_field
from smo_can.can.ranges import RANGE_TOLERANCE, dbc_range, decorative_reason, raw_span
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
from smo_can.errors import ConfigError
from smo_can.estimation.records import Estimate


def encodable_range(message: Message, name: str) -> tuple[float, float]:
    """The range [DBC unit] a value of ``message.name`` is clamped into before encoding: the
    DBC's within the raw bits' span, the span where the DBC's is decoration or absent at an
    end (:mod:`smo_can.can.ranges`; without one, a value beyond the bits was an
    OverflowError)."""
    signal = message.get_signal_by_name(name)
    span = raw_span(signal)
    if span is None:
        return dbc_range(signal)
    if decorative_reason(signal) is not None:
        return span.low - RANGE_TOLERANCE, span.high + RANGE_TOLERANCE
    low, high = dbc_range(signal)
    # (a DBC range wider than the bits carry, FCA's [0|2047] on an 11-bit speed of 0.017 m/s
    # per count: the bits' end, else a value beyond it wrapped around, 56.6 m/s sent as 21.8)
    return (max(low, span.low - RANGE_TOLERANCE), min(high, span.high + RANGE_TOLERANCE))


class FrameEncoder:
    """Encodes one message with clamping, alive counter and checksum: values are packed into
    the frame as one integer, which :meth:`finish` makes the frame of (the one place of the
    counter and the checksum, also for the SMO_Trust fast path)."""

    def __init__(self, message: Message, settings: MessageSettings) -> None:
        self.message = message
        self.settings = settings
        self.ranges = {s.name: encodable_range(message, s.name) for s in message.signals}
        self.layout = IntegerLayout(message) if IntegerLayout.supports(message) else None
        self.checksum = settings.checksum
        self.counter_value = 0
        """The alive counter's next count."""
        self.counter_modulo = 1
        counter = None if settings.counter is None else message.get_signal_by_name(settings.counter)
        self.byte_order: Literal["little", "big"] = (
            self.layout.byte_order if self.layout is not None  # type: ignore[assignment]
            else "big" if counter is not None and counter.byte_order == "big_endian"
            else "little")
        """How :meth:`finish` reads a packed frame's integer (the layout's, else the
        counter's: its bits are where :func:`bit_field` has them)."""
        self._length = message.length
        self._fill = None if self.checksum is None else self.checksum.fill
        self._counter: BitField | None = None
        """The counter's bits (None: no counter)."""
        self._keep = -1
        """The packed frame's bits but the counter's."""
        self._shift = -1
        """The counter's shift when its raw value is the count (scale 1, offset 0), else -1."""
        self._counter_zero = 0.0
        """The counter's physical value of raw 0 (the cantools path packs every signal)."""
        if counter is not None:
            if counter.is_float:
                raise ConfigError(f"{message.name}.{counter.name}: an alive counter is an "
                                  "integer signal, not a float one")
            self.counter_modulo = 1 << counter.length
            field = self._counter = bit_field(counter, message.length)
            self._keep = ~(field.mask << field.start)
            if field.scale == 1.0 and field.offset == 0.0:
                self._shift = field.start
            self._counter_zero = field.offset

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
                values[name] = low + RANGE_TOLERANCE
                clamped = True
            elif value > high:
                values[name] = high - RANGE_TOLERANCE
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
        alive counter and the checksum set (:meth:`finish`; the CRC signal packed as 0)."""
        settings = self.settings
        if settings.crc is not None:
            values[settings.crc] = 0
        if self.layout is not None:
            return self.finish(self.layout.pack_word(values))
        if settings.counter is not None:
            values[settings.counter] = self._counter_zero
        data = self.message.encode(values, scaling=True, padding=False, strict=False)
        return self.finish(int.from_bytes(data, self.byte_order))

    def finish(self, word: int) -> bytes:
        """The frame data of a packed frame: ``word`` the frame as one integer in
        :attr:`byte_order` (the CRC's bits as packed, the counter's any); the alive
        counter's count in its field, then advanced (modulo its bits), and the checksum
        set last (it may cover the counter)."""
        counter = self._counter
        if counter is not None:
            count = self.counter_value
            self.counter_value = (count + 1) % self.counter_modulo
            shift = self._shift  # the count < 2 ** bits: no mask
            word = (word & self._keep) | (count << shift if shift >= 0 else counter.insert(count))
        data = bytearray(word.to_bytes(self._length, self.byte_order))
        fill = self._fill
        if fill is not None:
            fill(data)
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
        self.frame = FrameEncoder(message, settings)
        """The general path, and the counter and checksum of both (:meth:`FrameEncoder.finish`)."""
        self.fields = tuple(_trust_field(message, s) for s in TRUST_SIGNALS)
        self.names = tuple(s.name for s in TRUST_SIGNALS)
        self._unavailable = tuple(f.not_available for f in self.fields)
        layout = self.frame.layout
        self._shifts: tuple[tuple[int, int], ...] | None = None
        """(start, mask) of each value on the fast path, else None."""
        if (layout is not None and layout.byte_order == "little" and settings.counter is not None
                and settings.crc is not None):
            fields = layout.fields
            self._shifts = tuple((fields[name].start, fields[name].mask) for name in self.names)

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
        (s0, m0), (s1, m1), (s2, m2), (s3, m3) = shifts
        r0, r1, r2, r3 = raws  # a signed raw value in its two's complement (the mask)
        return frame.finish(((r0 & m0) << s0) | ((r1 & m1) << s1) | ((r2 & m2) << s2)
                            | ((r3 & m3) << s3))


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
        self.estimate_period = estimate.known_period
        self.parameters_period = parameters.known_period
        self._estimate = FrameEncoder(database.get_message_by_name(estimate.name), estimate)
        self._parameters = FrameEncoder(database.get_message_by_name(parameters.name), parameters)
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
        self.trust_period = math.inf if trust is None else trust.known_period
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


