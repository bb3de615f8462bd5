"""Helpers shared by the sub-commands (formatting, vehicle loading)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

from smo_can.can.config import CanConfig, load_can_config, load_default_can_config
from smo_can.errors import ConfigError
from smo_can.evaluate import DriveScore
from smo_can.vehicle import VehicleConfig, load_default_vehicle_config, load_vehicle_config


def load_vehicle(path: str | Path | None) -> VehicleConfig:
    """The vehicle TOML at ``path``, or the embedded default vehicle."""
    return load_default_vehicle_config() if path is None else load_vehicle_config(path)


def _cell(value: float) -> str:
    return "-" if math.isnan(value) else f"{value:.2f}"


def score_table(scores: Iterable[DriveScore], *, markdown: bool = False) -> str:
    """A table of scores: rear and body slip RMS/peak [deg], bias RMS [m/s^2]."""
    header: Sequence[str] = (
        "drive", "estimator", "rear slip RMS [deg]", "rear slip peak [deg]",
        "body slip RMS [deg]", "body slip peak [deg]", "bias RMS [m/s^2]", "scored",
    )
    rows = [
        (
            s.drive, s.estimator, _cell(s.rear_slip_rms_deg), _cell(s.rear_slip_peak_deg),
            _cell(s.body_slip_rms_deg), _cell(s.body_slip_peak_deg), _cell(s.bias_rms),
            f"{100.0 * s.scored_fraction:.0f}%",
        )
        for s in scores
    ]
    if markdown:
        lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(row) + " |" for row in rows]
        return "\n".join(lines)
    widths = [max(len(str(c)) for c in column) for column in zip(header, *rows, strict=True)]
    fmt = "  ".join(f"{{:<{w}}}" if i < 2 else f"{{:>{w}}}" for i, w in enumerate(widths))
    return "\n".join(fmt.format(*row) for row in [tuple(header), *rows])


def load_can(config: str | None, dbc: str | None = None) -> CanConfig:
    """The CAN config at ``config`` (default: the bundled one), its DBC optionally replaced."""
    if dbc is None:
        return load_default_can_config() if config is None else load_can_config(config)
    import dataclasses
    import tomllib

    from smo_can.can.config import default_can_config_path, parse_can_config

    path = Path(config) if config is not None else default_can_config_path()
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read CAN config: {exc}") from None
    document.setdefault("can", {})["dbc"] = str(Path(dbc).resolve())
    parsed = parse_can_config(document, str(path), path.parent)
    return dataclasses.replace(parsed)


def add_can_arguments(parser: object) -> None:
    """--config (the CAN mapping TOML) for the CAN verbs."""
    parser.add_argument(  # type: ignore[attr-defined]
        "--config", help="CAN config TOML (default: dbc/smo_can.toml for dbc/smo_can.dbc)"
    )
