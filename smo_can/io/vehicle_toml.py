"""The vehicle TOML: a file (or the embedded sedan) read into a validated :class:`VehicleConfig`."""

from __future__ import annotations

import dataclasses
import tomllib
from importlib import resources
from pathlib import Path

from smo_can.estimation.vehicle import VehicleConfig, parse_vehicle_config
from smo_can.io.logs import beside
from smo_can.io.toml_files import read_toml


def load_vehicle_config(path: str | Path) -> VehicleConfig:
    """Read and validate a vehicle TOML file."""
    return parse_vehicle_config(read_toml(path, "vehicle file"), str(path))


DEFAULT_VEHICLE_RESOURCE = "sedan.toml"


def load_default_vehicle_config() -> VehicleConfig:
    """The embedded default vehicle (a mid-size sedan)."""
    text = resources.files("smo_can.data").joinpath(DEFAULT_VEHICLE_RESOURCE).read_text("utf-8")
    return parse_vehicle_config(tomllib.loads(text), f"<embedded {DEFAULT_VEHICLE_RESOURCE}>")


def vehicle_config_to_toml(config: VehicleConfig) -> str:
    """Serialize the ``[vehicle]`` table (and name) of a config as TOML text."""
    lines = ["[vehicle]", f'name = "{config.name}"']
    for f in dataclasses.fields(config.vehicle):
        lines.append(f"{f.name} = {getattr(config.vehicle, f.name)!r}  # {f.metadata['unit']}")
    return "\n".join(lines) + "\n"


def load_vehicle(path: str | Path | None) -> VehicleConfig:
    """The vehicle TOML at ``path``, or the embedded default vehicle when None."""
    return load_default_vehicle_config() if path is None else load_vehicle_config(path)


def vehicle_beside(path: str | Path, vehicle: str | None = None) -> str | None:
    """``vehicle`` if given, else the vehicle TOML beside a drive or log if it exists: its
    name with the format's suffix replaced (``drive.log`` and ``drive.log.gz`` ->
    ``drive.toml``), else None (the embedded default)."""
    if vehicle is not None:
        return vehicle
    sibling = beside(path, ".toml")
    return str(sibling) if sibling.is_file() else None
