"""CAN FD frames on an input's ID (issue 31): not the classic message the DBC describes, so
rejected and counted ``fd``, in the replay and in the daemon alike (both through
``TickProcessor.receive``), unless the DBC has the message as FD (``Message.is_fd``)."""

from __future__ import annotations

import math
from pathlib import Path

import can
import numpy as np
import pytest

from smo_can.can.config import CanConfig, default_can_config_path, load_can_config
from smo_can.can.drive_log import frames_from_drive
from smo_can.can.replay import replay, replay_log
from smo_can.can.tick import TickProcessor
from smo_can.daemon.loop import DaemonSettings
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.io.logs import open_log_writer
from smo_can.io.vehicle_toml import load_default_vehicle_config
from smo_can.testing.harness import run_stepped, virtual_channel

VEHICLE = load_default_vehicle_config()
STEERING = "SAS_Steering"


def config(fd: bool = False) -> CanConfig:
    """The bundled mapping, loaded afresh; ``fd``: its steering message an FD one."""
    loaded = load_can_config(default_can_config_path())
    loaded.database.get_message_by_name(STEERING).is_fd = fd
    return loaded


def drive(steering: float) -> Drive:
    t = np.arange(0.0, 3.0, 0.01)
    return Drive(t, np.full_like(t, steering), 0.05 + 0 * t, 1.0 + 0 * t, 0 * t, 15.0 + 0 * t,
                 name="straight")


def messages(fd_frames: bool) -> tuple[list[can.Message], int]:
    """A straight drive, with (``fd_frames``) FD copies of the steering frames of a 90 deg
    drive between 1.0 and 1.5 s, 1 ms after the real ones; (messages, FD frames)."""
    mapping = config()
    steering_id = mapping.messages[STEERING].frame_id
    items = [can.Message(timestamp=t, arbitration_id=i, data=data, is_extended_id=False)
             for t, i, data in frames_from_drive(drive(0.0), mapping, references=False)]
    fd = [can.Message(timestamp=t + 0.001, arbitration_id=i, data=data, is_extended_id=False,
                      is_fd=True)
          for t, i, data in frames_from_drive(drive(math.radians(90)), mapping, references=False)
          if i == steering_id and 1.0 <= t < 1.5] if fd_frames else []
    return sorted(items + fd, key=lambda m: m.timestamp), len(fd)


def processor(mapping: CanConfig) -> TickProcessor:
    return TickProcessor(mapping, make_estimator("smo", VEHICLE), rate=100.0,
                         minimum_speed=VEHICLE.observer.minimum_speed)


def test_fd_frames_on_an_input_id_are_rejected_in_a_replay() -> None:
    items, fd = messages(True)
    p = processor(config())
    result = replay(items, p)
    counters = p.decoder.counters
    assert fd >= 45 and counters.rejects["fd"] == fd
    assert counters.accepted == len(items) - fd
    assert np.abs(result.drive.steering_wheel_angle).max() < 1e-3  # never the 90 deg
    assert "fd" in counters.describe_rejects()[0] and STEERING in counters.describe_rejects()[0]
    assert result.trace.valid[100:].all()  # (as without them)


def test_fd_frames_read_from_a_log_are_rejected(tmp_path: Path) -> None:
    items, fd = messages(True)
    writer = open_log_writer(tmp_path / "fd.log")
    for message in items:
        writer.on_message_received(message)
    writer.stop()
    assert "##" in (tmp_path / "fd.log").read_text()  # candump's FD lines
    p = processor(config())
    replay_log(tmp_path / "fd.log", p)
    assert p.decoder.counters.rejects["fd"] == fd


def test_fd_frames_of_a_message_the_dbc_has_as_fd_are_decoded() -> None:
    items, _ = messages(False)
    mapping = config(fd=True)
    steering = [m for m in items if m.arbitration_id == mapping.messages[STEERING].frame_id]
    for message in steering:
        message.is_fd = True
    p = processor(mapping)
    replay(items, p)
    assert p.decoder.counters.rejects["fd"] == 0 and len(steering) > 200
    assert p.decoder.counters.rejects["dlc"] == 0
    assert p.decoder.counters.accepted > 0 and p.counters.estimator_steps > 200


@pytest.mark.parametrize("fd_frames", [True, False])
def test_fd_frames_on_an_input_id_are_rejected_by_the_daemon(fd_frames: bool) -> None:
    items, fd = messages(fd_frames)
    settings = DaemonSettings(interface="virtual", channel=virtual_channel(),
                              health_interval=1.0)
    run = run_stepped(items, settings)
    assert run.exit_code == 0
    counters = run.daemon.processor.decoder.counters
    assert counters.rejects["fd"] == fd
    assert np.nanmax(np.abs(run.drive.steering_wheel_angle)) < 1e-3  # never the 90 deg
