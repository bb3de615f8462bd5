"""Role values -> input and reference frames: the inverse of the mapping, for csv2log, the
test captures and the tests (never on the daemon's path)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from cantools.database.can import Message

from smo_can.can.codec import FrameEncoder
from smo_can.can.config import CanConfig, SignalMapping, invalid_raw
from smo_can.errors import ConfigError
from smo_can.estimation.records import SensorSample
from smo_can.estimation.roles import REFERENCE_ROLES, WHEEL_ROLES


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

    encoder: FrameEncoder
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


def split_composite(total: float, mapping: SignalMapping, encoder: FrameEncoder
                    ) -> dict[str, float]:
    """The DBC values of a composite role's signals whose weighted sum is ``total`` [DBC
    unit]: each signal but the last takes the multiple of its step nearest to what is left
    (within its encodable range), the last the rest (Toyota's STEER_ANGLE in 1.5 deg steps,
    then STEER_FRACTION in 0.1 deg)."""
    values = {}
    left = total
    for k, part in enumerate(mapping.parts):
        signal = encoder.message.get_signal_by_name(part.signal)
        low, high = encoder.ranges[part.signal]
        value = left / part.weight
        if k < len(mapping.parts) - 1:
            step = abs(float(signal.scale))
            value = round((value - float(signal.offset)) / step) * step + float(signal.offset)
        value = min(max(value, low), high)
        values[part.signal] = value
        left -= value * part.weight
    return values


class InputEncoder:
    """Role values -> input and reference frames (the inverse mapping, for csv2log and tests).

    Messages are keyed by their frame identity (ID, 29-bit flag), as the decoder's
    ``frame_keys``: a DBC may have one ID number as an 11-bit and as a 29-bit frame."""

    def __init__(self, config: CanConfig) -> None:
        self.config = config
        self._messages: dict[tuple[int, bool], _InputMessage] = {}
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
                for signal_name in mapping.signals:
                    raw = invalid_raw(message, signal_name)
                    if raw is not None:
                        signal = message.get_signal_by_name(signal_name)
                        absent[signal_name] = raw * float(signal.scale) + float(signal.offset)
            settings = config.messages[name]
            self._messages[(message.frame_id, settings.extended)] = _InputMessage(
                FrameEncoder(message, settings), mapped, selector, used_pages,
                pages, set().union(*pages.values()) if pages else set(), absent,
            )

    def periods(self) -> dict[tuple[int, bool], float]:
        """Transmit period [s] per frame key (GenMsgCycleTime, else the configured period);
        a ConfigError naming every message that has neither (a car's DBC often gives none:
        one run names them all, not one per run)."""
        out = {}
        missing = []
        for key, entry in self._messages.items():
            cycle = entry.encoder.message.cycle_time
            period = entry.encoder.settings.period
            if not cycle and period is None:
                missing.append(entry.encoder.message.name)
                continue
            out[key] = (
                cycle / 1000.0 if cycle else period / max(1, len(entry.pages))  # type: ignore[operator]
            )
        if missing:
            tables = ", ".join(f"[messages.{name}]" for name in missing)
            has = "has" if len(missing) == 1 else "have"
            raise ConfigError(f"{tables}: {', '.join(missing)} {has} no GenMsgCycleTime and no "
                              "period; frames cannot be sent without one: give period [s]")
        return out

    def frame_keys(self, *, references: bool) -> list[tuple[int, bool]]:
        """(ID, 29-bit flag) of the input messages, and of the reference messages when
        asked, in the mapping's order."""
        return [
            key for key, entry in self._messages.items()
            if references or not all(m.role in REFERENCE_ROLES for m in entry.mapped)
        ]

    def encode(self, key: tuple[int, bool], values: dict[str, float]) -> bytes:
        """One frame of the message ``key`` (ID, 29-bit flag) from role values (SI); pages
        of a multiplexed message alternate from one call to the next."""
        entry = self._messages.get(key)
        if entry is None:
            frame_id, extended = key
            raise KeyError(f"no input message with the {'29' if extended else '11'}-bit "
                           f"frame ID {frame_id:#x}")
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
                for name in mapping.signals:
                    if name in entry.absent:
                        unavailable[name] = entry.absent[name]
                continue
            if mapping.reverse_signal is not None:
                reversing = value < 0.0
                signals[mapping.reverse_signal] = float(
                    mapping.reverse_value if reversing else mapping.forward_value  # type: ignore[arg-type]
                )
                value = abs(value)
            total = (value - mapping.offset) / mapping.scale
            if len(mapping.parts) == 1:
                signals[mapping.signal] = total
            else:
                signals.update(split_composite(total, mapping, encoder))
        data, _ = encoder.encode(signals, unavailable)
        return data

    def carried(self, role: str) -> tuple[float, float] | None:
        """The SI values [low, high] of ``role`` its frames carry unclamped: its signal's
        encodable range through the mapping (a sign bit: either sign); None: not mapped, or
        summed from several parts."""
        for entry in self._messages.values():
            for mapping in entry.mapped:
                if mapping.role != role or len(mapping.parts) != 1:
                    continue
                low, high = (v * mapping.scale + mapping.offset
                             for v in entry.encoder.ranges[mapping.signal])
                low, high = min(low, high), max(low, high)
                if mapping.reverse_signal is not None:
                    top = max(abs(low), abs(high))
                    return -top, top
                return low, high
        return None

    def can_mark_absent(self, role: str) -> bool:
        """True when the role's signal has a not-available value (it can be left out)."""
        for entry in self._messages.values():
            for mapping in entry.mapped:
                if mapping.role == role:
                    return mapping.signal in entry.absent
        return False


def role_values(sample: SensorSample, reference: dict[str, float] | None = None, *,
                track_width: float = 0.0) -> dict[str, float]:
    """Role values from a sensor sample (+ reference); the wheel speeds are the speed -+ the
    yaw rate times half ``track_width`` [m] (left, right: the inner wheels turn slower; 0,
    the default: all equal to the speed), never below 0 (a wheel sensor measures a speed:
    at a standstill the yaw rate's noise made it negative, beyond what its signal carries)."""
    values = {
        "steering_wheel_angle": sample.steering_wheel_angle,
        "yaw_rate": sample.yaw_rate,
        "lateral_acceleration": sample.lateral_acceleration,
        "longitudinal_acceleration": sample.longitudinal_acceleration,
        "vehicle_speed": sample.vehicle_speed,
    }
    half = 0.5 * track_width * sample.yaw_rate
    for role in WHEEL_ROLES:
        speed = sample.vehicle_speed + (half if role.endswith("_right") else -half)
        values[role] = 0.0 if speed < 0.0 else speed  # a wheel's speed is no velocity (NaN stays)
    if reference:
        values.update(reference)
    return values
