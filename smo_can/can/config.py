"""The CAN configuration: which DBC, which signal carries each input role, E2E settings.

A TOML file (see ``smo_can/data/can_default.toml``)::

    [can]
    dbc = "smo_can.dbc"          # the car's DBC (relative to this file, or a bundled name)
    output_dbc = "smo_can.dbc"   # the DBC with SMO_Estimate / SMO_Parameters (default: ours)
                                 # and optionally SMO_Trust (an output DBC without it loads:
                                 # then SMO_Trust is not sent)
    stale_periods = 4            # a role is stale after this many expected periods
    max_counter_skips = 2        # alive-counter jumps tolerated (missed frames)

    [messages.SAS_Steering]      # E2E of a message: counter / CRC signal names, data ID, period
    counter = "AliveCounter"
    crc = "Checksum"             # CRC-8 SAE J1850 over data ID + payload (smo_can.can.e2e)
    status = "SAS_Status"        # the sender's own status signal (optional) ...
    usable = [0]                 # ... and the raw values that mean usable (default [0])

    [signals.steering_wheel_angle]   # role -> message + signal, SI = raw * scale + offset
    message = "SAS_Steering"
    signal = "SteeringWheelAngle"
    scale = 0.017453292519943295     # deg -> rad; a negative scale flips the sign convention

Input roles: ``steering_wheel_angle``, ``yaw_rate``, ``lateral_acceleration``,
``longitudinal_acceleration``, and ``vehicle_speed`` or the rear wheel speeds
``wheel_speed_rear_left`` + ``wheel_speed_rear_right`` (their mean; fronts optional).
``[reference.*]`` maps the optional reference sensor (lateral_velocity,
body_slip_angle, rear_slip_angle, bank_angle), never used by the observer.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cantools
from cantools.database.can import Database, Message
from cantools.database.errors import Error as CantoolsError

from smo_can.can.schema import (
    COUNTER_SIGNAL,
    CRC_SIGNAL,
    OPTIONAL_OUTPUT_MESSAGES,
    OUTPUT_SIGNAL_NAMES,
    REQUIRED_OUTPUT_MESSAGES,
    TRUST_MESSAGE,
    TRUST_SIGNALS,
)
from smo_can.errors import ConfigError
from smo_can.estimation.roles import REFERENCE_ROLES, ROLE_UNITS, SENSOR_ROLES, WHEEL_ROLES
from smo_can.io.toml_files import read_toml

_SIGNAL_KEYS = {
    "message", "signal", "scale", "offset", "reverse_signal", "reverse_value", "forward_value",
}
_MESSAGE_KEYS = {"counter", "crc", "data_id", "period", "status", "usable"}
_CAN_KEYS = {"dbc", "output_dbc", "stale_periods", "max_counter_skips"}


@dataclass(frozen=True)
class SignalMapping:
    """One role: ``SI = raw * scale + offset`` from ``message.signal``."""

    role: str
    message: str
    signal: str
    scale: float
    offset: float
    reverse_signal: str | None = None
    """A signal that, when equal to ``reverse_value``, negates the value (driving direction)."""
    reverse_value: float | None = None
    forward_value: float | None = None
    """What ``reverse_signal`` carries when not reversing (used when encoding)."""


@dataclass(frozen=True)
class MessageSettings:
    """Timing and E2E of one message."""

    name: str
    frame_id: int
    period: float
    """Expected period [s] (from GenMsgCycleTime unless configured)."""
    counter: str | None = None
    crc: str | None = None
    data_id: int = 0
    status: str | None = None
    """The sender's status signal: a frame whose status is not in ``usable`` faults its roles."""
    usable: frozenset[int] = frozenset()
    """Raw values of ``status`` that mean the frame's values are usable."""
    extended: bool = False
    """True for a 29-bit (extended) frame ID: a frame's identity is (ID, extended flag)."""


@dataclass(frozen=True)
class CanConfig:
    """A validated CAN configuration with its DBC databases loaded (codecs compiled once)."""

    source: str
    dbc_path: Path
    output_dbc_path: Path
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

    @property
    def uses_wheel_speeds(self) -> bool:
        """True when the speed is the mean of the rear wheel speeds."""
        return "vehicle_speed" not in self.inputs


def bundled_dbc_directory() -> Path:
    """Where the project's own DBC files are (source tree, or installed data files)."""
    candidates = [
        Path(__file__).resolve().parents[2] / "dbc",
        Path(sys.prefix) / "share" / "smo-can" / "dbc",
    ]
    for candidate in candidates:
        if (candidate / "smo_can.dbc").exists():
            return candidate
    raise ConfigError(
        "cannot find the bundled dbc/smo_can.dbc (looked in "
        + ", ".join(str(c) for c in candidates) + ")"
    )


def _resolve_dbc(name: str, base: Path) -> Path:
    path = Path(name)
    if not path.is_absolute():
        local = base / path
        path = local if local.exists() else bundled_dbc_directory() / path
    if not path.exists():
        raise ConfigError(f"DBC file {name!r} not found (looked beside the config and in dbc/)")
    return path


def _load_dbc(path: Path) -> Database:
    try:
        database = cantools.database.load_file(str(path), strict=True)
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: cannot load DBC: not UTF-8 text ({exc.reason} at byte "
                          f"{exc.start})") from None
    except (OSError, CantoolsError, ValueError, KeyError, IndexError, TypeError) as exc:
        raise ConfigError(f"{path}: cannot load DBC: {exc}") from None
    if not isinstance(database, Database):
        raise ConfigError(f"{path}: not a CAN database")
    _check_database(database, path)
    return database


def _message(database: Database, name: object, where: str, dbc: Path) -> Message:
    if not isinstance(name, str):
        raise ConfigError(f"{where}: message must be a string naming a message of {dbc.name}")
    try:
        return database.get_message_by_name(name)
    except KeyError:
        known = ", ".join(sorted(m.name for m in database.messages))
        raise ConfigError(f"{where}: no message {name!r} in {dbc.name}; it has: {known}") from None


def _signal_name(message: Message, name: object, where: str) -> str:
    names = [s.name for s in message.signals]
    if not isinstance(name, str) or name not in names:
        raise ConfigError(
            f"{where}: no signal {name!r} in message {message.name}; it has: {', '.join(names)}"
        )
    return name


def _number(table: Mapping[str, Any], key: str, default: float, where: str, unit: str) -> float:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}: {key} = {value!r}: expected a finite number ({unit})")
    return float(value)


def _mapping(role: str, table: object, database: Database, dbc: Path, section: str) -> SignalMapping:
    where = f"[{section}.{role}]"
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table with message and signal")
    unknown = sorted(set(table) - _SIGNAL_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; expected: "
                          f"{', '.join(sorted(_SIGNAL_KEYS))}")
    message = _message(database, table.get("message"), where, dbc)
    signal = _signal_name(message, table.get("signal"), where)
    unit = ROLE_UNITS[role]
    scale = _number(table, "scale", 1.0, where, f"{unit} per DBC unit")
    if not 1e-9 <= abs(scale) <= 1e9:
        raise ConfigError(f"{where}: scale = {scale!r}: expected a factor of magnitude 1e-9 to "
                          f"1e9 ({unit} per DBC unit; negative flips the sign)")
    offset = _number(table, "offset", 0.0, where, unit)
    if abs(offset) > 1e6:
        raise ConfigError(f"{where}: offset = {offset!r}: expected -1e6 to 1e6 {unit}")
    reverse_signal = table.get("reverse_signal")
    if reverse_signal is not None:
        reverse_signal = _signal_name(message, reverse_signal, where)
        if "reverse_value" not in table:
            raise ConfigError(f"{where}: reverse_signal needs reverse_value")
    return SignalMapping(
        role, message.name, signal, scale, offset,
        reverse_signal,
        _number(table, "reverse_value", 0.0, where, "raw value") if reverse_signal else None,
        _number(table, "forward_value", 1.0, where, "raw value") if reverse_signal else None,
    )


def _check_message(message: Message, where: str, dbc: Path) -> None:
    """Refuse signals that cannot be decoded or encoded (factor 0, non-finite factor/offset)."""
    for signal in message.signals:
        scale, offset = float(signal.scale), float(signal.offset)
        if scale == 0.0 or not math.isfinite(scale) or not math.isfinite(offset):
            raise ConfigError(
                f"{where}: {dbc.name}: signal {message.name}.{signal.name} has factor {scale:g} "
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


def _check_database(database: Database, path: Path) -> None:
    """Refuse a DBC whose messages share a frame identity (ID and 11/29-bit format)."""
    seen: dict[tuple[int, bool], str] = {}
    for message in database.messages:
        key = (message.frame_id, bool(message.is_extended_frame))
        if key in seen:
            raise ConfigError(
                f"{path}: messages {seen[key]} and {message.name} share the "
                f"{'29' if key[1] else '11'}-bit frame ID {key[0]:#x}; every frame ID must "
                "belong to one message"
            )
        seen[key] = message.name


def _table(value: object, where: str, what: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where} = {value!r}: expected a table ({what})")
    return value


def _settings(
    message: Message, table: Mapping[str, Any], where: str, dbc: Path
) -> MessageSettings:
    table = _table(table, where, "counter, crc, data_id, period, status, usable")
    unknown = sorted(set(table) - _MESSAGE_KEYS)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}; expected: "
                          f"{', '.join(sorted(_MESSAGE_KEYS))}")
    _check_message(message, where, dbc)
    cycle = message.cycle_time
    if "period" in table:
        period = _number(table, "period", 0.0, where, "s")
    elif cycle:
        period = cycle / 1000.0
    else:
        raise ConfigError(f"{where}: {message.name} has no GenMsgCycleTime; give period [s]")
    if not 1e-4 <= period <= 10.0:
        raise ConfigError(f"{where}: period = {period}: expected 0.0001 to 10 s")
    counter = table.get("counter")
    if counter is not None:
        counter = _signal_name(message, counter, where)
    crc = table.get("crc")
    if crc is not None:
        crc = _signal_name(message, crc, where)
        signal = message.get_signal_by_name(crc)
        whole_byte_start = 0 if signal.byte_order == "little_endian" else 7
        if signal.length != 8 or signal.start % 8 != whole_byte_start:
            raise ConfigError(f"{where}: CRC signal {crc} must be one whole byte")
    data_id = table.get("data_id", message.frame_id)
    if isinstance(data_id, bool) or not isinstance(data_id, int) or not 0 <= data_id <= 0xFFFF:
        raise ConfigError(f"{where}: data_id = {data_id!r}: expected an integer 0..65535")
    status = table.get("status")
    usable: frozenset[int] = frozenset()
    if status is not None:
        status = _signal_name(message, status, where)
        signal = message.get_signal_by_name(status)
        if signal.is_float or signal.scale != 1 or signal.offset != 0:
            raise ConfigError(f"{where}: status signal {status} must be a plain integer "
                              "(factor 1, offset 0)")
        values = table.get("usable", [0])
        low = -(1 << (signal.length - 1)) if signal.is_signed else 0
        high = (1 << (signal.length - 1)) - 1 if signal.is_signed else (1 << signal.length) - 1
        if (not isinstance(values, list) or not values or any(
                isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high
                for v in values)):
            raise ConfigError(f"{where}: usable = {values!r}: expected a non-empty list of the "
                              f"integers {low}..{high} of {status} that mean usable")
        usable = frozenset(values)
    elif "usable" in table:
        raise ConfigError(f"{where}: usable needs status (the status signal's name)")
    return MessageSettings(message.name, message.frame_id, period, counter, crc, data_id,
                           status, usable, bool(message.is_extended_frame))


def parse_can_config(document: Mapping[str, Any], source: str, base: Path) -> CanConfig:
    """Validate a parsed CAN TOML document; DBC paths are relative to ``base``."""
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
            raise ConfigError(f"{source}: [can] {key} = {can_table[key]!r}: expected a file name")
    dbc_path = _resolve_dbc(str(can_table.get("dbc", "smo_can.dbc")), base)
    output_dbc_path = _resolve_dbc(str(can_table.get("output_dbc", "smo_can.dbc")), base)
    database = _load_dbc(dbc_path)
    output_database = database if output_dbc_path == dbc_path else _load_dbc(output_dbc_path)

    signals = _table(document.get("signals", {}), f"{source}: signals",
                     "one [signals.ROLE] table per input role")
    allowed = set(SENSOR_ROLES) | set(WHEEL_ROLES)
    unknown = sorted(set(signals) - allowed)
    if unknown:
        raise ConfigError(f"{source}: unknown role(s) {', '.join(unknown)} in [signals]; "
                          f"roles: {', '.join(SENSOR_ROLES + WHEEL_ROLES)}")
    inputs = {role: _mapping(role, table, database, dbc_path, "signals")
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
    references = {role: _mapping(role, table, database, dbc_path, "reference")
                  for role, table in reference_table.items()}

    message_tables = _table(document.get("messages", {}), f"{source}: messages",
                            "one [messages.NAME] table per message")
    used = {m.message for m in inputs.values()} | {m.message for m in references.values()}
    for name in message_tables:
        if name not in used:
            _message(database, name, f"[messages.{name}]", dbc_path)  # names what exists
            raise ConfigError(f"{source}: [messages.{name}] is not used by any mapped role")
    messages = {
        name: _settings(database.get_message_by_name(name), message_tables.get(name, {}),
                        f"[messages.{name}]", dbc_path)
        for name in sorted(used)
    }
    numbers: dict[int, str] = {}
    for settings in messages.values():
        other = numbers.setdefault(settings.frame_id, settings.name)
        if other != settings.name:
            raise ConfigError(f"{source}: mapped messages {other} and {settings.name} share the "
                              f"ID number {settings.frame_id:#x} (one 11-bit, one 29-bit); "
                              "map messages with distinct ID numbers")
    output_messages = {}
    present = {m.name for m in output_database.messages}
    for name in (*REQUIRED_OUTPUT_MESSAGES,
                 *(n for n in OPTIONAL_OUTPUT_MESSAGES if n in present)):
        message = _message(output_database, name, "[can] output_dbc", output_dbc_path)
        _check_output_message(message, f"[can] output_dbc {output_dbc_path.name}")
        output_messages[name] = _settings(
            message, {"counter": COUNTER_SIGNAL, "crc": CRC_SIGNAL}, f"output {name}",
            output_dbc_path,
        )
    stale = _number(can_table, "stale_periods", 4.0, "[can]", "periods")
    skips = can_table.get("max_counter_skips", 2)
    if not 1.0 <= stale <= 100.0:
        raise ConfigError(f"{source}: [can] stale_periods = {stale}: expected 1 to 100 periods")
    if isinstance(skips, bool) or not isinstance(skips, int) or not 0 <= skips <= 14:
        raise ConfigError(f"{source}: [can] max_counter_skips = {skips!r}: expected an integer "
                          "0 to 14")
    for name, settings in messages.items():
        if settings.counter is None:
            continue
        modulo = 1 << database.get_message_by_name(name).get_signal_by_name(settings.counter).length
        if skips + 2 > modulo:
            raise ConfigError(f"{source}: [can] max_counter_skips = {skips}: the {modulo}-value "
                              f"counter {name}.{settings.counter} allows at most {modulo - 2}")
    return CanConfig(source, dbc_path, output_dbc_path, database, output_database, inputs,
                     references, messages, output_messages, stale, skips)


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
    document.setdefault("can", {})["dbc"] = str(Path(dbc).resolve())
    return parse_can_config(document, str(path), path.parent)
