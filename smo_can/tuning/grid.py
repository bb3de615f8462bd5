"""The tuning grid: ``TABLE.KEY=V1,V2,...`` axes, their combinations, and a tuned vehicle TOML.

Keys are those of the vehicle TOML's tuning tables (``[observer]``,
``[stiffness_bounds]``, ``[bank_estimator]``), validated against the tuning
dataclasses of :mod:`smo_can.estimation.vehicle`. A combination is applied by writing its
values into the vehicle's document and parsing it again, so a tuned vehicle is
checked exactly like a vehicle TOML (positive gains, bounds in order, ...).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from smo_can.errors import ConfigError
from smo_can.estimation.vehicle import (
    BankEstimatorTuning,
    ObserverTuning,
    StiffnessBounds,
    VehicleConfig,
    parse_vehicle_config,
)

TUNING_TABLES: dict[str, type[Any]] = {
    "observer": ObserverTuning,
    "stiffness_bounds": StiffnessBounds,
    "bank_estimator": BankEstimatorTuning,
}
"""The vehicle TOML's tuning tables and the dataclass each one is parsed into."""

Value = float | bool


def _fields(table: str) -> dict[str, dataclasses.Field[Any]]:
    return {f.name: f for f in dataclasses.fields(TUNING_TABLES[table])}


def valid_keys() -> list[str]:
    """Every key a grid axis can name, ``table.key``."""
    return [f"{table}.{name}" for table in TUNING_TABLES for name in _fields(table)]


@dataclass(frozen=True)
class GridAxis:
    """One ``--grid TABLE.KEY=V1,V2,...``: the key as given and its values."""

    key: str
    """``table.field`` exactly as given (the results column's name)."""
    table: str
    field: str
    values: tuple[Value, ...]
    texts: tuple[str, ...]
    """The values as written on the command line (the results cells)."""


def _parse_value(text: str, table: str, name: str, default: object) -> Value:
    where = f"{table}.{name}"
    if isinstance(default, bool):
        if text in ("true", "false"):
            return text == "true"
        raise ConfigError(f"{where} = {text!r}: expected true or false")
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if "_" in text or not math.isfinite(value):
        f = _fields(table)[name]
        raise ConfigError(f"{where} = {text!r}: expected a finite number in {f.metadata['unit']} "
                          f"({f.metadata['doc']})")
    return value


def parse_axis(text: str) -> GridAxis:
    """``TABLE.KEY=V1,V2,...`` as a :class:`GridAxis`; a :class:`ConfigError` names the
    valid keys when the key is not one."""
    key, equals, values_text = text.partition("=")
    key = key.strip()
    if not equals or not key:
        raise ConfigError(f"{text!r}: expected TABLE.KEY=V1,V2,... (e.g. "
                          "observer.adaptation_rate=4,6,8)")
    table, dot, name = key.partition(".")
    if not dot or table not in TUNING_TABLES or name not in _fields(table):
        raise ConfigError(f"{key!r} is not a tuning key; valid keys: {', '.join(valid_keys())}")
    texts = tuple(part.strip() for part in values_text.split(","))
    if not values_text.strip() or any(not part for part in texts):
        raise ConfigError(f"{key}={values_text}: expected one or more comma-separated values")
    default = _fields(table)[name].default
    values = tuple(_parse_value(part, table, name, default) for part in texts)
    for i, value in enumerate(values):
        if value in values[:i]:
            raise ConfigError(f"{key}={values_text}: value {texts[i]!r} is given twice")
    return GridAxis(key, table, name, values, texts)


def check_axes(axes: Sequence[GridAxis]) -> None:
    """Refuse a key given by two axes."""
    seen: set[str] = set()
    for axis in axes:
        full = f"{axis.table}.{axis.field}"
        if full in seen:
            raise ConfigError(f"--grid {full} is given twice; give all its values in one --grid")
        seen.add(full)


@dataclass(frozen=True)
class Combination:
    """One point of the grid: an index into every axis."""

    index: int
    """Position in :func:`combinations` order (the first axis varies slowest)."""
    choice: tuple[int, ...]

    def values(self, axes: Sequence[GridAxis]) -> dict[str, Value]:
        """``table.field`` -> value."""
        return {f"{a.table}.{a.field}": a.values[i] for a, i in zip(axes, self.choice, strict=True)}

    def texts(self, axes: Sequence[GridAxis]) -> list[str]:
        """The values as given, one per axis."""
        return [a.texts[i] for a, i in zip(axes, self.choice, strict=True)]

    def label(self, axes: Sequence[GridAxis]) -> str:
        """``key=value, key=value``."""
        return ", ".join(f"{a.key}={a.texts[i]}" for a, i in zip(axes, self.choice, strict=True))


def combinations(axes: Sequence[GridAxis]) -> list[Combination]:
    """Every combination of the axes' values, the first axis varying slowest."""
    ranges = [range(len(axis.values)) for axis in axes]
    return [Combination(i, choice) for i, choice in enumerate(itertools.product(*ranges))]


def config_document(config: VehicleConfig) -> dict[str, dict[str, Any]]:
    """The whole configuration as a TOML document (every key, as parsed)."""
    document: dict[str, dict[str, Any]] = {
        "vehicle": {"name": config.name, **dataclasses.asdict(config.vehicle)},
    }
    for table in TUNING_TABLES:
        document[table] = dataclasses.asdict(getattr(config, table))
    return document


def apply_combination(config: VehicleConfig, values: Mapping[str, Value], source: str) -> VehicleConfig:
    """``config`` with the tuning values (``table.field`` -> value) set, validated like a vehicle
    TOML (``source`` names the combination in an error)."""
    document = config_document(config)
    for key, value in values.items():
        table, _, name = key.partition(".")
        document[table][name] = value
    return parse_vehicle_config(document, source)


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # finite (validated): repr is a TOML float, read back exactly
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    raise TypeError(f"no TOML form for {value!r}")


def tuned_vehicle_toml(config: VehicleConfig, explicit: Mapping[str, Any], tuned: Sequence[str],
                       header: Sequence[str] = ()) -> str:
    """The vehicle TOML of a tuned configuration: ``[vehicle]``, then in each tuning table the
    keys the source document set (``explicit``, as read) and the ``tuned`` ones
    (``table.field``), with the configuration's values. It reads back to ``config``."""
    lines = [f"# {line}" for line in header]
    lines += ["[vehicle]", f"name = {_toml_value(config.name)}"]
    for f in dataclasses.fields(config.vehicle):
        lines.append(f"{f.name} = {_toml_value(getattr(config.vehicle, f.name))}  "
                     f"# {f.metadata['unit']}")
    for table in TUNING_TABLES:
        given = explicit.get(table, {})
        names = [f.name for f in dataclasses.fields(TUNING_TABLES[table])
                 if (isinstance(given, Mapping) and f.name in given) or f"{table}.{f.name}" in tuned]
        if not names:
            continue
        lines += ["", f"[{table}]"]
        fields = _fields(table)
        for name in names:
            marker = "  (tuned)" if f"{table}.{name}" in tuned else ""
            lines.append(f"{name} = {_toml_value(getattr(getattr(config, table), name))}  "
                         f"# {fields[name].metadata['unit']}{marker}")
    text = "\n".join(lines) + "\n"
    if parse_vehicle_config(tomllib.loads(text), "<tuned vehicle>") != config:
        raise AssertionError("the tuned vehicle TOML does not read back to its configuration")
    return text
