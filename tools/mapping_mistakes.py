"""What a mapping mistake costs before the mapping check flags it: a capture simulated in a
mapping's layout (tools/make_capture.py), replayed with each mistake made in the mapping
(a role's scale and offset multiplied by a factor), its valid ticks scored against the
truth. The figures of docs/decisions/0010 (not a test).

  .venv/bin/python tools/mapping_mistakes.py dbc/examples/vw_pq.toml --period Lenkwinkel_1=0.01 \\
      --period Bremse_5=0.01 --period Bremse_2=0.01 --period Bremse_8=0.02 --period Bremse_3=0.01

prints, per mistake: the valid ticks, those more than 1 deg off (rear slip), the worst
valid tick and the last valid time. Options after the mapping go to make_capture.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from smo_can.can.config import load_can_config

WHEELS = ("wheel_speed_rear_left", "wheel_speed_rear_right")
MISTAKES: dict[str, dict[str, float]] = {
    "right": {},
    "yaw rate flipped": {"yaw_rate": -1.0},
    "a_y flipped": {"lateral_acceleration": -1.0},
    "steering flipped": {"steering_wheel_angle": -1.0},
    "a_y in g read as m/s^2": {"lateral_acceleration": 1 / 9.80665},
    "speed in km/h read as mph": {"vehicle_speed": 0.44704 * 3.6},
}
"""Each mistake: the factor on each role's SI value (the speed: on the rear wheels where
the mapping makes it of them)."""


def _make_capture() -> object:
    spec = importlib.util.spec_from_file_location(
        "make_capture", Path(__file__).resolve().parent / "make_capture.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def mistaken(path: Path, factors: dict[str, float]) -> str:
    """The mapping's text with each role's scale and offset multiplied by its factor."""
    text = path.read_text()
    config = load_can_config(path)
    for role, factor in factors.items():
        roles = WHEELS if role == "vehicle_speed" and role not in config.inputs else (role,)
        for name in roles:
            mapping = config.inputs[name]
            head = f"[signals.{name}]"
            start = text.index(head)
            end = text.find("\n[", start + 1)
            end = len(text) if end < 0 else end
            table = re.sub(r"\n(scale|offset) = [^\n]*", "", text[start:end])
            lines = f"\nscale = {mapping.scale * factor!r}\noffset = {mapping.offset * factor!r}"
            text = text[:start] + table.replace(head, head + lines, 1) + text[end:]
    return text


def scored(estimates: Path, truth: Path) -> str:
    """Valid ticks, those more than 1 deg off in rear slip, the worst and the last valid."""
    rows = list(csv.DictReader(truth.open()))
    times = np.array([float(r["time"]) for r in rows])
    slip = np.array([float(r["rear_slip_angle"]) for r in rows])
    out = list(csv.DictReader(estimates.open()))
    t = np.array([float(r["time"]) for r in out])
    valid = np.array([r["valid"] == "1" for r in out])
    error = np.degrees(np.array([float(r["rear_slip_angle"]) for r in out])
                       - np.interp(t, times, slip))
    if not valid.any():
        return f"valid 0 of {len(t)}"
    return (f"valid {int(valid.sum())} of {len(t)}, {int(np.sum(valid & (abs(error) > 1.0)))} "
            f"more than 1 deg off, worst {float(abs(error[valid]).max()):.2f} deg, last valid "
            f"at {float(t[valid].max()):.1f} s")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", type=Path, help="the right mapping (TOML)")
    parser.add_argument("--maneuver", default="track_laps_dry")
    args, capture_options = parser.parse_known_args(argv)
    smo_can = Path(sys.executable).with_name("smo-can")
    with tempfile.TemporaryDirectory() as folder:
        work = Path(folder)
        capture = work / "capture.log"
        config = work / "right.toml"  # (a copy: the mistakes are written beside it)
        text = args.config.read_text()
        if 'dbc = "opendbc:' not in text:  # a DBC file beside the mapping: by its full path
            text = text.replace('dbc = "', f'dbc = "{args.config.resolve().parent}/', 1)
        config.write_text(text)
        status = _make_capture().main([args.maneuver, "--config", str(config), "-o",  # type: ignore[attr-defined]
                                       str(capture), *capture_options])
        if status != 0:
            return int(status)
        for name, factors in MISTAKES.items():
            wrong = work / "wrong.toml"
            wrong.write_text(mistaken(config, factors))
            done = subprocess.run([str(smo_can), "replay", str(capture), "--config", str(wrong),
                                   "--vehicle", str(capture.with_suffix(".toml")), "--csv",
                                   str(work / "e.csv")], capture_output=True, text=True)
            if done.returncode != 0:
                print(f"{name:28s} replay exit {done.returncode}: {done.stderr.strip()[-200:]}")
                continue
            print(f"{name:28s} {scored(work / 'e.csv', capture.with_suffix('.csv'))}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
