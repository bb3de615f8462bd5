"""``smo-can simulate``: make a logged drive (CSV + vehicle TOML) from the maneuver library.

The lapping drives (track_laps_dry, suv_track_laps_dry, race_laps_dry) take --duration:
minutes of the same lapping, as a measured test drive has (1 s to an hour; the same true
motion as the library drive over their common time, another draw of the sensor noise)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from smo_can.cli.common import add_verb, atomic_output, number_type, seed_type
from smo_can.errors import ConfigError, OutputError
from smo_can.io.drive_csv import write_drive_csv
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.sim.maneuvers import (
    LAPPING,
    MANEUVERS,
    MAXIMUM_DURATION,
    MINIMUM_DURATION,
    check_duration,
    make_drive,
    vehicle_config_for,
)

duration_type = number_type("duration", lambda v: MINIMUM_DURATION <= v <= MAXIMUM_DURATION,
                            f"a time from {MINIMUM_DURATION:g} to {MAXIMUM_DURATION:g} s")
"""``--duration``: seconds."""


def write_maneuver(name: str, directory: Path, seed: int, duration: float | None = None
                   ) -> tuple[Path, Path]:
    """Simulate ``name`` (a lapping drive for ``duration`` [s] when given) and write
    ``<name>.csv`` and ``<name>.toml`` into ``directory``."""
    if directory.exists() and not directory.is_dir():
        raise ConfigError(f"{directory}: -d names an existing file, expected a directory")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{directory}: cannot create the directory: {exc.strerror}") from None
    drive = make_drive(name, seed, duration)
    csv_path = directory / f"{name}.csv"
    toml_path = directory / f"{name}.toml"
    write_drive_csv(drive, csv_path)
    with atomic_output(toml_path) as temporary:
        temporary.write_text(
            f"# Vehicle of the simulated drive {name} (seed {seed}"
            + ("" if duration is None else f", {duration:g} s") + ")\n"
            + vehicle_config_to_toml(vehicle_config_for(name)),
            encoding="utf-8",
        )
    return csv_path, toml_path


def _run(args: argparse.Namespace) -> int:
    if args.duration is not None and args.maneuver == "all":
        raise ConfigError(f"--duration: name one lapping drive, not 'all': {', '.join(LAPPING)}")
    names = list(MANEUVERS) if args.maneuver == "all" else [args.maneuver]
    for name in names:
        if name not in MANEUVERS:
            raise ConfigError(f"unknown maneuver {name!r}; expected one of: all, {', '.join(MANEUVERS)}")
        if args.duration is not None:
            try:
                check_duration(name, args.duration)  # before anything is written
            except ValueError as exc:
                raise ConfigError(f"--duration: {exc}") from None
    for name in names:
        csv_path, toml_path = write_maneuver(name, Path(args.directory), args.seed, args.duration)
        print(f"{name}: wrote {csv_path} and {toml_path}")
    return 0


def add_subparser(subparsers: Any) -> None:
    """Register ``simulate``."""
    parser = add_verb(subparsers, "simulate",
                      "simulate a maneuver into a logged-drive CSV and vehicle TOML", __doc__)
    parser.add_argument("maneuver", help="maneuver name (see 'smo-can maneuvers') or 'all'")
    parser.add_argument("-d", "--directory", default=".", help="output directory")
    parser.add_argument("--seed", type=seed_type, default=1, help="noise seed (>= 0)")
    parser.add_argument("--duration", type=duration_type, default=None,
                        help="seconds of lapping (lapping drives only; default: their own, "
                        "110-180 s)")
    parser.set_defaults(func=_run)
