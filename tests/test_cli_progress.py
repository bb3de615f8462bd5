"""Progress of long work: a bar on a terminal's stderr, nothing in a pipe or a file."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from conftest import drive as library_drive
from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import frames_from_drive
from smo_can.can.replay import replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.cli.progress import progress_bar
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import write_drive_csv
from smo_can.io.logs import frame
from smo_can.io.vehicle_toml import load_default_vehicle_config

CONFIG = load_default_can_config()


def test_quiet_when_stderr_is_not_a_terminal(capsys: pytest.CaptureFixture[str]) -> None:
    with progress_bar(total=3, desc="drives") as bar:
        bar.update(3)
    assert bar.n == 3
    assert capsys.readouterr().err == ""


def test_a_bar_on_a_terminal(monkeypatch: pytest.MonkeyPatch,
                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    with progress_bar(total=2, desc="drives", mininterval=0) as bar:
        bar.update(1)
        bar.update(1)
    assert "drives" in capsys.readouterr().err


def test_replay_reports_its_progress_in_log_time() -> None:
    messages = [frame(i, d, t, "can0")
                for t, i, d in frames_from_drive(library_drive("slow_j_turn_snow"), CONFIG)]
    vehicle = load_default_vehicle_config()
    seen: list[float] = []
    replay(messages, TickProcessor(CONFIG, make_estimator("smo", vehicle), rate=100.0,
                                   minimum_speed=vehicle.observer.minimum_speed),
           progress=seen.append, progress_every=1000)
    assert len(seen) == len(messages) // 1000
    assert seen == sorted(seen) and seen[-1] > 10.0


def test_replay_cli_bar_only_on_a_terminal(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    write_drive_csv(library_drive("slow_j_turn_snow"), tmp_path / "d.csv")
    assert main(["csv2log", str(tmp_path / "d.csv"), "-o", str(tmp_path / "d.log")]) == 0
    capsys.readouterr()
    assert main(["replay", str(tmp_path / "d.log")]) == 0
    assert capsys.readouterr().err == ""  # a pipe: quiet
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    import smo_can.cli.subparsers.replay as verb

    original = verb.replay_log_into

    def often(*args: object, **kwargs: object) -> object:
        kwargs["progress_every"] = 500
        return original(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(verb, "replay_log_into", often)
    assert main(["replay", str(tmp_path / "d.log")]) == 0
    assert "d.log:" in capsys.readouterr().err  # the bar, on the terminal
