"""Helpers shared by the sub-commands (formatting, common arguments)."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from smo_can.can.config import load_can
from smo_can.evaluate import DriveScore
from smo_can.vehicle import load_vehicle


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


def add_can_arguments(parser: object) -> None:
    """--config (the CAN mapping TOML) for the CAN verbs."""
    parser.add_argument(  # type: ignore[attr-defined]
        "--config", help="CAN config TOML (default: dbc/smo_can.toml for dbc/smo_can.dbc)"
    )


__all__ = ["add_can_arguments", "load_can", "load_vehicle", "score_table"]
