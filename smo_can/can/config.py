"""The CAN configuration: which DBC, which signal carries each input role, E2E settings.

A TOML file (see ``dbc/smo_can.toml`` and the opendbc mappings in ``dbc/examples/``)::

    [can]
    dbc = "smo_can.dbc"          # the car's DBC (relative to this file, or a bundled name),
                                 # or "opendbc:NAME" from the installed opendbc package
    output_dbc = "smo_can.dbc"   # the DBC with SMO_Estimate / SMO_Parameters (default: ours)
                                 # and optionally SMO_Trust (an output DBC without it loads:
                                 # then SMO_Trust is not sent)
    stale_periods = 4            # a role is stale after this many expected periods
    max_counter_skips = 2        # alive-counter jumps tolerated (missed frames)

    [messages.SAS_Steering]      # E2E of a message: counter / CRC signal names, data ID, period
    counter = "AliveCounter"
    crc = "Checksum"             # the checksum signal ...
    crc_algorithm = "j1850"      # ... and its family (smo_can.can.checksums; default j1850)
    status = "SAS_Status"        # the sender's own status signal (optional) ...
    usable = [0]                 # ... and the raw values that mean usable (default [0])
    period = 0.01                # [s]; default GenMsgCycleTime, else measured on the bus

    [signals.steering_wheel_angle]   # role -> message + signal, SI = DBC value * scale + offset
    message = "SAS_Steering"
    signal = "SteeringWheelAngle"    # or a list, summed: ["STEER_ANGLE", "STEER_FRACTION"]
    scale = 0.017453292519943295     # deg -> rad; a negative scale flips the sign convention
    # signal_scales = [1.0, 1.0]     # a composite's per-signal factors before the sum
    # min = -500.0                   # the accepted range of the DBC value (the sum), in the
    # max = 500.0                    # DBC's unit: replaces the DBC's range(s)

Input roles: ``steering_wheel_angle``, ``yaw_rate``, ``lateral_acceleration``,
``longitudinal_acceleration``, and ``vehicle_speed`` or the rear wheel speeds
``wheel_speed_rear_left`` + ``wheel_speed_rear_right`` (their mean; fronts optional).
``[reference.*]`` maps the optional reference sensor (lateral_velocity,
body_slip_angle, rear_slip_angle, bank_angle), never used by the observer.

A DBC is taken as published (:mod:`smo_can.can.dbc`): problems in messages the mapping does
not use are warnings (:attr:`CanConfig.warnings`); so is a DBC range that cannot be the
signal's own (:mod:`smo_can.can.ranges`), which is then not used to reject frames.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cantools.database.can import Database, Message

from smo_can.can.checksums import DEFAULT_ALGORITHM, Checksum, make_checksum
from smo_can.can.dbc import OPENDBC_PREFIX, bundled_dbc_directory, load_dbc
from smo_can.can.ranges import RANGE_TOLERANCE, decorative_reason, raw_span
from smo_can.can.schema import (
    COUNTER_SIGNAL,
    CRC_SIGNAL,
    OPTIONAL_OUTPUT_MESSAGES,
    OUTPUT_SIGNAL_NAMES,
    REQUIRED_OUTPUT_MESSAGES,
    TRUST_MESSAGE,
    TRUST_SIGNALS,
)
from smo_can.errors import ConfigError, toml_literal
from smo_can.estimation.roles import REFERENCE_ROLES, ROLE_UNITS, SENSOR_ROLES, WHEEL_ROLES
from smo_can.io.toml_files import read_toml

_SIGNAL_KEYS = {
    "message", "signal", "signal_scales", "scale", "offset", "min", "max",
    "reverse_signal", "reverse_value", "forward_value",
}
_MESSAGE_KEYS = {"counter", "crc", "crc_algorithm", "data_id", "data_id_list", "data_id_mode",
                 "period", "status", "usable"}
_CAN_KEYS = {"dbc", "output_dbc", "stale_periods", "max_counter_skips"}
_UNCHECKED = (-math.inf, math.inf)


@dataclass(frozen=True)
class SignalPart:
    """One DBC signal of a role: its DBC value x ``weight`` is added into the role's value."""

    signal: str
    weight: float = 1.0
    """The part's factor before the sum (``signal_scales``; 1 for a single signal)."""
    low: float = -math.inf
    high: float = math.inf
    """Accepted range of the signal's DBC value [DBC unit], with tolerance; (-inf, inf):
    not checked (no range, or a decorative one, or min / max given for a composite)."""


@dataclass(frozen=True)
class SignalMapping:
    """One role: ``SI = (sum of part value x weight) * scale + offset`` from ``message``."""

    role: str
    message: str
    parts: tuple[SignalPart, ...]
    scale: float
    offset: float
    reverse_signal: str | None = None
    """A signal that, when equal to ``reverse_value``, negates the value (driving direction,
    a sign bit)."""
    reverse_value: float | None = None
    forward_value: float | None = None
    """What ``reverse_signal`` carries when not reversing (used when encoding)."""
    low: float = -math.inf
    high: float = math.inf
    """Accepted range of a composite's summed DBC value (``min`` / ``max``), with tolerance."""

    @property
    def signal(self) -> str:
        """The (first) signal's name."""
        return self.parts[0].signal

    @property
    def signals(self) -> tuple[str, ...]:
        """Every signal of the role (one, or the parts of a composite)."""
        return tuple(part.signal for part in self.parts)


@dataclass(frozen=True)
class MessageSettings:
    """Timing and E2E of one message."""

    name: str
    frame_id: int
    period: float | None
    """Expected period [s] of each of its roles' values (from the config, else
    GenMsgCycleTime); None: measured on the bus (:mod:`smo_can.can.periods`)."""
    counter: str | None = None
    crc: str | None = None
    data_id: int = 0
    status: str | None = None
    """The sender's status signal: a frame whose status is not in ``usable`` faults its roles."""
    usable: frozenset[int] = frozenset()
    """Raw values of ``status`` that mean the frame's values are usable."""
    extended: bool = False
    """True for a 29-bit (extended) frame ID: a frame's identity is (ID, extended flag)."""
    checksum: Checksum | None = None
    """The checksum of ``crc`` (its family: ``crc_algorithm``), built once."""
    mapped_period: bool = False
    """True when ``period`` was given in the config (not taken from the DBC)."""
    fd: bool = False
    """True for a CAN FD message (the DBC's ``VFrameFormat``, or longer than 8 bytes:
    :mod:`smo_can.can.dbc`): its frames are sent and read as FD."""

    @property
    def known_period(self) -> float:
        """``period`` where one must be known (an output message: checked at load) [s]."""
        if self.period is None:
            raise ValueError(f"{self.name} has no period")
        return self.period


@dataclass(frozen=True)
class CanConfig:
    """A validated CAN configuration with its DBC databases loaded (codecs compiled once)."""

    source: str
    dbc_path: Path | None
    """The car's DBC file (None: composed in memory, e.g. an opendbc ``*_generated`` name)."""
    output_dbc_path: Path | None
    database: Database
    output_database: Database
    inputs: dict[str, SignalMapping]
    references: dict[str, SignalMapping]
    messages: dict[str, MessageSettings]
    """Settings of every input and reference message, by name."""
    output_messages: dict[str, MessageSettings]
    """Settings of the output messages the output DBC has, by name: SMO_Estimate and
    SMO_Parameters always, SMO_Trust when the output DBC has it (else it is not sent)."""
    stale_periods: float
    max_counter_skips: int
    dbc_source: str = ""
    """How the car's DBC was named (a path, or ``opendbc:NAME``)."""
    warnings: tuple[str, ...] = field(default=())
    """What was taken as published but is worth a look: problems of unused DBC messages,
    decorative ranges (one line each, for the CLI's stderr and the daemon's event log)."""

    @property
    def fd_keys(self) -> frozenset[tuple[int, bool]]:
        """(ID, 29-bit flag) of the input and reference messages that are CAN FD ones."""
        return frozenset((m.frame_id, m.extended) for m in self.messages.values() if m.fd)

    @property
    def fd_messages(self) -> tuple[str, ...]:
        """The names of the input and reference messages that are CAN FD ones, sorted."""
        return tuple(sorted(name for name, m in self.messages.items() if m.fd))

    @property
    def uses_wheel_speeds(self) -> bool:
        """True when the speed is the mean of the rear wheel speeds."""
        return "vehicle_speed" not in self.inputs


def _message(database: Database, name: object, where: str, dbc: str) -> Message:
    if not isinstance(name, str):
        raise ConfigError(f"{where}: message must be a string naming a message of {dbc}")
    try:
        return database.get_message_by_name(name)
    except KeyError:
        names = sorted(m.name for m in database.messages)
        raise ConfigError(f"{where}: no message {name!r} in {dbc}; "
                          f"{_known(name, names, 'message')}") from None


LISTED_NAMES = 20
"""Names an error lists whole; of more, the close matches only (a car's DBC has hundreds)."""


def _known(name: str, names: list[str], what: str) -> str:
    """What an error says of the ``names`` there are, ``name`` not among them: the close
    matches, and every name where there are few."""
    lower = {n.lower(): n for n in names}
    close = [lower[n] for n in difflib.get_close_matches(name.lower(), lower, n=5, cutoff=0.6)]
    if len(names) <= LISTED_NAMES:
        return (f"did you mean {', '.join(close)}? " if close else "") + (
            f"it has: {', '.join(names)}")
    if not close:
        close = [n for n in names if name.lower() in n.lower()][:5]
    if close:
        return f"did you mean {', '.join(close)}? (it has {len(names)} {what}s)"
    return f"none of its {len(names)} {what}s is named alike"


def _signal_name(message: Message, name: object, where: str) -> str:
    names = [s.name for s in message.signals]
    if not isinstance(name, str):
        raise ConfigError(f"{where}: {name!r}: expected one signal name (a string) of message "
                          f"{message.name}; only a role's signal may be a list (summed)")
    if name not in names:
        raise ConfigError(f"{where}: no signal {name!r} in message {message.name}; "
                          f"{_known(name, names, 'signal')}")
    return name


def _number(table: Mapping[str, Any], key: str, default: float, where: str, unit: str) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}: {key} = {toml_literal(value)}: expected a finite number ({unit})")
    return float(value)


def _signal_names(message: Message, table: Mapping[str, Any], where: str) -> list[str]:
    """The role's signal(s): one name, or a non-empty list of distinct names (a sum)."""
    names = table.get("signal")
    if isinstance(names, list):
        if not names or len(set(map(str, names))) != len(names):
            raise ConfigError(f"{where}: signal = {toml_literal(names)}: expected a signal name or a "
                              "non-empty list of distinct signal names (summed)")
        return [_signal_name(message, name, where) for name in names]
    return [_signal_name(message, names, where)]


def _page(message: Message, name: str) -> tuple[int, ...] | None:
    """The multiplexer values that carry ``name`` (None: every frame carries it)."""
    ids = message.get_signal_by_name(name).multiplexer_ids
    return None if ids is None else tuple(sorted(ids))


def _check_pages(message: Message, names: list[str], others: list[str], where: str) -> None:
    """A role's signals must come in the same frames (one page of a multiplexed message),
    and so must what decodes them (its sign signal): else a frame would carry half of it."""
    pages = {_page(message, name) for name in names}
    if len(pages) > 1:
        raise ConfigError(f"{where}: signals {', '.join(names)} of {message.name} are on "
                          "different multiplexer pages; a role's signals must come in the "
                          "same frames")
    (page,) = pages
    for other in others:
        if _page(message, other) not in (None, page):
            raise ConfigError(f"{where}: {other} is on another multiplexer page of "
                              f"{message.name} than {names[0]}; it must come in the same "
                              "frames")


def _weights(table: Mapping[str, Any], count: int, where: str) -> list[float]:
    """``signal_scales``: one finite non-zero factor per signal of a composite (default 1)."""
    if "signal_scales" not in table:
        return [1.0] * count
    weights = table["signal_scales"]
    if count == 1 or not isinstance(weights, list) or len(weights) != count or any(
            isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w)
            or not 1e-9 <= abs(w) <= 1e9 for w in weights):
        raise ConfigError(f"{where}: signal_scales = {toml_literal(weights)}: expected a list of {count} "
                          "factors of magnitude 1e-9 to 1e9, one per signal of signal = [...]"
                          if count > 1 else
                          f"{where}: signal_scales needs signal = [a list of signals]")
    return [float(w) for w in weights]


def _override(table: Mapping[str, Any], where: str) -> tuple[float, float] | None:
    """``min`` / ``max``: the accepted range of the role's DBC value (both or neither)."""
    if "min" not in table and "max" not in table:
        return None
    if "min" not in table or "max" not in table:
        raise ConfigError(f"{where}: min and max go together (the accepted range of the DBC "
                          "value, in the DBC's unit)")
    low = _number(table, "min", 0.0, where, "DBC unit")
    high = _number(table, "max", 0.0, where, "DBC unit")
    if not low < high:
        raise ConfigError(f"{where}: min = {low:g}, max = {high:g}: expected min < max")
    return low - RANGE_TOLERANCE, high + RANGE_TOLERANCE


def _part(message: Message, name: str, weight: float, checked: bool,
          warnings: list[str], where: str) -> SignalPart:
    """One signal of a role with the DBC range it is checked against (none if decorative)."""
    signal = message.get_signal_by_name(name)
    if not checked or signal.minimum is None or signal.maximum is None:
        return SignalPart(name, weight)
    reason = decorative_reason(signal)
    if reason is not None:
        unit = f" {signal.unit}" if signal.unit else ""
        warnings.append(
            f"{message.name}.{name}: DBC range [{float(signal.minimum):g}, "
            f"{float(signal.maximum):g}]{unit} not used for rejection ({reason}); give min / "
            f"max in {where} to check a range")
        return SignalPart(name, weight)
    ends = sorted((weight * (float(signal.minimum) - RANGE_TOLERANCE),
                   weight * (float(signal.maximum) + RANGE_TOLERANCE)))
    return SignalPart(name, weight, ends[0], ends[1])


def _mapping(role: str, table: object, database: Database, dbc: str, section: str,
             warnings: list[str]) -> SignalMapping:
    where = f"[{section}.{role}]"
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table with message and signal")
    unknown = sorted(set(table) - _SIGNAL_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; expected: "
                          f"{', '.join(sorted(_SIGNAL_KEYS))}")
    message = _message(database, table.get("message"), where, dbc)
    names = _signal_names(message, table, where)
    weights = _weights(table, len(names), where)
    override = _override(table, where)
    single = len(names) == 1
    parts = tuple(_part(message, name, weight, override is None, warnings, where)
                  for name, weight in zip(names, weights, strict=True))
    low, high = _UNCHECKED
    if override is not None and single:
        parts = (SignalPart(names[0], 1.0, *override),)
    elif override is not None:
        low, high = override
    unit = ROLE_UNITS[role]
    scale = _number(table, "scale", 1.0, where, f"{unit} per DBC unit")
    if not 1e-9 <= abs(scale) <= 1e9:
        raise ConfigError(f"{where}: scale = {toml_literal(scale)}: expected a factor of magnitude 1e-9 to "
                          f"1e9 ({unit} per DBC unit; negative flips the sign)")
    offset = _number(table, "offset", 0.0, where, unit)
    if abs(offset) > 1e6:
        raise ConfigError(f"{where}: offset = {toml_literal(offset)}: expected -1e6 to 1e6 {unit}")
    reverse_signal = table.get("reverse_signal")
    if reverse_signal is not None:
        reverse_signal = _signal_name(message, reverse_signal, f"{where} reverse_signal")
        if "reverse_value" not in table:
            raise ConfigError(f"{where}: reverse_signal needs reverse_value")
    _check_pages(message, names, [] if reverse_signal is None else [reverse_signal], where)
    return SignalMapping(
        role, message.name, parts, scale, offset, reverse_signal,
        _number(table, "reverse_value", 0.0, where, "raw value") if reverse_signal else None,
        _number(table, "forward_value", 1.0, where, "raw value") if reverse_signal else None,
        low, high,
    )


def _check_message(message: Message, where: str, dbc: str) -> None:
    """Refuse signals that cannot be decoded or encoded (factor 0, non-finite factor/offset)."""
    for signal in message.signals:
        scale, offset = float(signal.scale), float(signal.offset)
        if scale == 0.0 or not math.isfinite(scale) or not math.isfinite(offset):
            raise ConfigError(
                f"{where}: {dbc}: signal {message.name}.{signal.name} has factor {scale:g} "
                f"and offset {offset:g}; expected a finite non-zero factor and a finite offset"
            )


INVALID_VALUE_NAMES = frozenset({"sna", "notavailable", "not_available", "invalid", "novalue"})
"""Value-table names (VAL_, compared lower-case) that mark a signal's raw value as "this
value is absent" (signal not available): a frame may carry some signals and not others."""


def invalid_raw(message: Message, name: str) -> int | None:
    """The raw value the DBC's value table names not available / invalid (None if none)."""
    choices = message.get_signal_by_name(name).choices
    for raw, label in (choices or {}).items():
        if str(label).lower() in INVALID_VALUE_NAMES:
            return int(raw)
    return None


def _check_output_message(message: Message, where: str) -> None:
    """Refuse an output message that lacks a signal of the schema, or an SMO_Trust value
    signal that cannot say NotAvailable (NaN must never go out as a number)."""
    names = {s.name for s in message.signals}
    missing = [name for name in OUTPUT_SIGNAL_NAMES[message.name] if name not in names]
    if missing:
        raise ConfigError(f"{where}: message {message.name} has no signal(s) "
                          f"{', '.join(missing)}; it has: {', '.join(s.name for s in message.signals)}")
    if message.name != TRUST_MESSAGE:
        return
    for output in TRUST_SIGNALS:
        signal = message.get_signal_by_name(output.name)
        label = f"{where}: {message.name}.{signal.name}"
        if signal.is_float or not float(signal.scale) > 0.0:
            raise ConfigError(f"{label}: expected an integer signal with a positive factor")
        raw = invalid_raw(message, signal.name)
        if raw is None:
            raise ConfigError(f"{label}: needs a NotAvailable raw value (VAL_ ... \"NotAvailable\"):"
                              " a value that is not given goes out as it")
        physical = raw * float(signal.scale) + float(signal.offset)
        low = -math.inf if signal.minimum is None else float(signal.minimum)
        high = math.inf if signal.maximum is None else float(signal.maximum)
        if low <= physical <= high:
            raise ConfigError(f"{label}: its NotAvailable raw value {raw} ({physical:g}) lies in "
                              f"its range {low:g}..{high:g}; expected it outside the range")


def _table(value: object, where: str, what: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where} = {toml_literal(value)}: expected a table ({what})")
    return value


def _period(message: Message, table: Mapping[str, Any], where: str) -> float | None:
    """The configured period [s], else GenMsgCycleTime, else None (measured on the bus)."""
    if "period" in table:
        period = _number(table, "period", 0.0, where, "s")
        if not 1e-4 <= period <= 10.0:
            raise ConfigError(f"{where}: period = {period}: expected 0.0001 to 10 s")
        return period
    if not message.cycle_time:
        return None
    period = message.cycle_time / 1000.0
    if not 1e-4 <= period <= 10.0:
        raise ConfigError(f"{where}: {message.name}'s GenMsgCycleTime {message.cycle_time} ms: "
                          "expected 0.1 to 10000 ms; give period [s] to override it")
    return period


def _status(message: Message, table: Mapping[str, Any], where: str
            ) -> tuple[str | None, frozenset[int]]:
    """The sender's status signal and its usable raw values."""
    status = table.get("status")
    if status is None:
        if "usable" in table:
            raise ConfigError(f"{where}: usable needs status (the status signal's name)")
        return None, frozenset()
    status = _signal_name(message, status, where)
    signal = message.get_signal_by_name(status)
    if signal.is_float or signal.scale != 1 or signal.offset != 0:
        raise ConfigError(f"{where}: status signal {status} must be a plain integer "
                          "(factor 1, offset 0)")
    values = table.get("usable", [0])
    span = raw_span(signal)
    low, high = (0, 0) if span is None else (int(span.low), int(span.high))
    if (not isinstance(values, list) or not values or any(
            isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high
            for v in values)):
        raise ConfigError(f"{where}: usable = {toml_literal(values)}: expected a non-empty list of the "
                          f"integers {low}..{high} of {status} that mean usable")
    return status, frozenset(values)


def _checksum(message: Message, table: Mapping[str, Any], counter: str | None, where: str
              ) -> tuple[str | None, Checksum | None, int]:
    """(CRC signal, its checksum, data ID) of a message."""
    crc = table.get("crc")
    if crc is None:
        stray = sorted(k for k in ("crc_algorithm", "data_id", "data_id_list", "data_id_mode")
                       if k in table)
        if stray:
            raise ConfigError(f"{where}: {', '.join(stray)} needs crc (the checksum signal's name)")
        return None, None, message.frame_id
    crc = _signal_name(message, crc, where)
    algorithm = table.get("crc_algorithm", DEFAULT_ALGORITHM)
    data_id = table.get("data_id")
    checksum = make_checksum(algorithm=algorithm, message=message, crc_signal=crc,
                             data_id=data_id, data_id_list=table.get("data_id_list"),
                             data_id_mode=table.get("data_id_mode"), counter_signal=counter,
                             where=where)
    return crc, checksum, message.frame_id if data_id is None else int(data_id)


def _settings(
    message: Message, table: Mapping[str, Any], where: str, dbc: str
) -> MessageSettings:
    table = _table(table, where, ", ".join(sorted(_MESSAGE_KEYS)))
    unknown = sorted(set(table) - _MESSAGE_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; expected: "
                          f"{', '.join(sorted(_MESSAGE_KEYS))}")
    _check_message(message, where, dbc)
    period = _period(message, table, where)
    counter = table.get("counter")
    if counter is not None:
        counter = _signal_name(message, counter, f"{where} counter")
    crc, checksum, data_id = _checksum(message, table, counter, where)
    status, usable = _status(message, table, where)
    for key, name in (("counter", counter), ("crc", crc), ("status", status)):
        if name is not None and _page(message, name) is not None:
            raise ConfigError(f"{where}: {key} signal {name} is multiplexed; a message's {key} "
                              "must be in every frame of it")
    return MessageSettings(message.name, message.frame_id, period, counter, crc, data_id,
                           status, usable, bool(message.is_extended_frame), checksum,
                           "period" in table, bool(message.is_fd))


def _used_messages(document: Mapping[str, Any]) -> set[str]:
    """The message names a CAN TOML document refers to (before its DBC is loaded)."""
    used = set()
    for section in ("signals", "reference"):
        tables = document.get(section, {})
        if isinstance(tables, Mapping):
            used |= {t["message"] for t in tables.values()
                     if isinstance(t, Mapping) and isinstance(t.get("message"), str)}
    messages = document.get("messages", {})
    if isinstance(messages, Mapping):
        used |= {name for name in messages if isinstance(name, str)}
    return used


def _inputs(document: Mapping[str, Any], source: str, database: Database, dbc: str,
            warnings: list[str]) -> tuple[dict[str, SignalMapping], dict[str, SignalMapping]]:
    """The [signals] and [reference] mappings, every required role present."""
    signals = _table(document.get("signals", {}), f"{source}: signals",
                     "one [signals.ROLE] table per input role")
    allowed = set(SENSOR_ROLES) | set(WHEEL_ROLES)
    unknown = sorted(set(signals) - allowed)
    if unknown:
        raise ConfigError(f"{source}: unknown role(s) {', '.join(unknown)} in [signals]; "
                          f"roles: {', '.join(SENSOR_ROLES + WHEEL_ROLES)}")
    inputs = {role: _mapping(role, table, database, dbc, "signals", warnings)
              for role, table in signals.items()}
    needed = [r for r in SENSOR_ROLES if r != "vehicle_speed" and r not in inputs]
    if "vehicle_speed" not in inputs and not {
        "wheel_speed_rear_left", "wheel_speed_rear_right"
    } <= set(inputs):
        needed.append("vehicle_speed (or wheel_speed_rear_left + wheel_speed_rear_right)")
    if needed:
        raise ConfigError(f"{source}: role(s) not mapped in [signals]: {', '.join(needed)}")
    reference_table = _table(document.get("reference", {}), f"{source}: reference",
                             "one [reference.ROLE] table per reference role")
    unknown = sorted(set(reference_table) - set(REFERENCE_ROLES))
    if unknown:
        raise ConfigError(f"{source}: unknown reference role(s) {', '.join(unknown)}; roles: "
                          f"{', '.join(REFERENCE_ROLES)}")
    references = {role: _mapping(role, table, database, dbc, "reference", warnings)
                  for role, table in reference_table.items()}
    return inputs, references


def _message_settings(document: Mapping[str, Any], source: str, database: Database, dbc: str,
                      used: set[str]) -> dict[str, MessageSettings]:
    """The [messages] settings of every used message (defaults where it has no table)."""
    message_tables = _table(document.get("messages", {}), f"{source}: messages",
                            "one [messages.NAME] table per message")
    for name in message_tables:
        if name not in used:
            _message(database, name, f"[messages.{name}]", dbc)  # names what exists
            raise ConfigError(f"{source}: [messages.{name}] is not used by any mapped role")
    messages = {
        name: _settings(database.get_message_by_name(name), message_tables.get(name, {}),
                        f"[messages.{name}]", dbc)
        for name in sorted(used)
    }
    numbers: dict[int, str] = {}
    for settings in messages.values():
        other = numbers.setdefault(settings.frame_id, settings.name)
        if other != settings.name:
            raise ConfigError(f"{source}: mapped messages {other} and {settings.name} share the "
                              f"ID number {settings.frame_id:#x} (one 11-bit, one 29-bit); "
                              "map messages with distinct ID numbers")
    return messages


def _output_settings(output_database: Database, output_dbc: str) -> dict[str, MessageSettings]:
    """SMO_Estimate, SMO_Parameters and (when the output DBC has it) SMO_Trust."""
    output_messages = {}
    present = {m.name for m in output_database.messages}
    for name in (*REQUIRED_OUTPUT_MESSAGES,
                 *(n for n in OPTIONAL_OUTPUT_MESSAGES if n in present)):
        message = _message(output_database, name, "[can] output_dbc", output_dbc)
        _check_output_message(message, f"[can] output_dbc {output_dbc}")
        settings = _settings(message, {"counter": COUNTER_SIGNAL, "crc": CRC_SIGNAL},
                             f"output {name}", output_dbc)
        if settings.period is None:
            raise ConfigError(f"[can] output_dbc {output_dbc}: {name} has no GenMsgCycleTime; "
                              "an output message needs its cycle time in the DBC")
        output_messages[name] = settings
    return output_messages


def _timing(can_table: Mapping[str, Any], source: str, database: Database,
            messages: dict[str, MessageSettings]) -> tuple[float, int]:
    """[can] stale_periods and max_counter_skips, checked against the mapped counters."""
    stale = _number(can_table, "stale_periods", 4.0, "[can]", "periods")
    skips = can_table.get("max_counter_skips", 2)
    if not 1.0 <= stale <= 100.0:
        raise ConfigError(f"{source}: [can] stale_periods = {stale}: expected 1 to 100 periods")
    if isinstance(skips, bool) or not isinstance(skips, int) or not 0 <= skips <= 14:
        raise ConfigError(f"{source}: [can] max_counter_skips = {toml_literal(skips)}: expected an integer "
                          "0 to 14")
    for name, settings in messages.items():
        if settings.counter is None:
            continue
        modulo = 1 << database.get_message_by_name(name).get_signal_by_name(settings.counter).length
        if skips + 2 > modulo:
            raise ConfigError(f"{source}: [can] max_counter_skips = {skips}: the {modulo}-value "
                              f"counter {name}.{settings.counter} allows at most {modulo - 2}")
    return stale, skips


def parse_can_config(document: Mapping[str, Any], source: str, base: Path) -> CanConfig:
    """Validate a parsed CAN TOML document; DBC paths are relative to ``base``. An error in
    a table is named with ``source`` before it (``my-can.toml: [signals.yaw_rate]: ...``)."""
    try:
        return _parse_can_config(document, source, base)
    except ConfigError as exc:
        if not str(exc).startswith("["):
            raise
        raise type(exc)(f"{source}: {exc}") from None


def _parse_can_config(document: Mapping[str, Any], source: str, base: Path) -> CanConfig:
    unknown = sorted(set(document) - {"can", "messages", "signals", "reference"})
    if unknown:
        raise ConfigError(f"{source}: unknown table(s) {', '.join(unknown)}; expected: "
                          "can, messages, signals, reference")
    can_table = _table(document.get("can", {}), f"{source}: can",
                       "dbc, output_dbc, stale_periods, max_counter_skips")
    unknown = sorted(set(can_table) - _CAN_KEYS)
    if unknown:
        raise ConfigError(f"{source}: [can] unknown key(s) {', '.join(unknown)}; expected: "
                          f"{', '.join(sorted(_CAN_KEYS))}")
    for key in ("dbc", "output_dbc"):
        if not isinstance(can_table.get(key, ""), str):
            raise ConfigError(f"{source}: [can] {key} = {toml_literal(can_table[key])}: expected a file name")
    dbc_name = str(can_table.get("dbc", "smo_can.dbc"))
    output_name = str(can_table.get("output_dbc", "smo_can.dbc"))
    outputs = set(REQUIRED_OUTPUT_MESSAGES) | set(OPTIONAL_OUTPUT_MESSAGES)
    used = _used_messages(document)
    same = output_name == dbc_name
    car = load_dbc(dbc_name, base=base, used=used | outputs if same else used)
    output = car if same else load_dbc(output_name, base=base, used=outputs)
    warnings = list(car.warnings) + [w for w in output.warnings if output is not car]
    dbc = car.label
    inputs, references = _inputs(document, source, car.database, dbc, warnings)
    used = {m.message for m in inputs.values()} | {m.message for m in references.values()}
    messages = _message_settings(document, source, car.database, dbc, used)
    output_messages = _output_settings(output.database, output.label)
    stale, skips = _timing(can_table, source, car.database, messages)
    return CanConfig(source, car.path, output.path, car.database, output.database, inputs,
                     references, messages, output_messages, stale, skips, car.source,
                     tuple(warnings))


def load_can_config(path: str | Path) -> CanConfig:
    """Read and validate a CAN configuration TOML."""
    path = Path(path)
    return parse_can_config(read_toml(path, "CAN config file"), str(path), path.parent)


def default_can_config_path() -> Path:
    """The configuration for the project's own DBC."""
    return bundled_dbc_directory() / "smo_can.toml"


def load_default_can_config() -> CanConfig:
    """The default configuration (dbc/smo_can.toml for dbc/smo_can.dbc)."""
    return load_can_config(default_can_config_path())


def load_can(config: str | Path | None, dbc: str | Path | None = None) -> CanConfig:
    """The CAN config at ``config`` (None: the bundled one), its ``[can] dbc`` optionally replaced."""
    path = Path(config) if config is not None else default_can_config_path()
    if dbc is None:
        return load_can_config(path)
    document = read_toml(path, "CAN config file")
    name = str(dbc)
    document.setdefault("can", {})["dbc"] = name if name.startswith(OPENDBC_PREFIX) else str(
        Path(dbc).resolve())
    return parse_can_config(document, str(path), path.parent)
