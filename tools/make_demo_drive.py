"""Regenerate the demo's bundled drive: smo_can/data/drives/slow_j_turn_snow.{log,toml}.

Usage: python tools/make_demo_drive.py
"""

from __future__ import annotations

from pathlib import Path

from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import drive_frames
from smo_can.io.logs import frame, open_log_writer
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.sim.maneuvers import make_drive, vehicle_config_for

NAME = "slow_j_turn_snow"


def main() -> None:
    out = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
    out.mkdir(parents=True, exist_ok=True)
    drive = make_drive(NAME)
    writer = open_log_writer(out / f"{NAME}.log")
    for t, arbitration_id, data, extended in drive_frames(drive, load_default_can_config()):
        writer.on_message_received(frame(arbitration_id, data, t, "can0",
                                         is_extended_id=extended))
    writer.stop()
    (out / f"{NAME}.toml").write_text(
        f"# Vehicle of the bundled demo drive {NAME} (simulated, seed 1)\n"
        + vehicle_config_to_toml(vehicle_config_for(NAME)), encoding="utf-8")
    print(f"wrote {out / NAME}.log and .toml")


if __name__ == "__main__":
    main()
