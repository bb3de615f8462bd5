"""The CLI verbs that the other tests do not drive: section4, maneuvers, simulate, estimate, demo."""

import csv
from pathlib import Path

import pytest

from smo_can.cli.main import main
from smo_can.estimate_csv import ESTIMATE_COLUMNS
from smo_can.sim.maneuvers import MANEUVERS


def test_section4_prints_the_error_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["section4"]) == 0
    out = capsys.readouterr().out
    assert "step_steer                0.50" in out and "slalom_and_turn          20.00" in out


def test_maneuvers_lists_the_library(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["maneuvers"]) == 0
    out = capsys.readouterr().out
    assert all(name in out for name in MANEUVERS)


def test_simulate_then_estimate(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "lti_step_steer", "-d", str(tmp_path)]) == 0
    assert (tmp_path / "lti_step_steer.toml").exists()
    assert main(["estimate", str(tmp_path / "lti_step_steer.csv"), "--estimator", "smo",
                 "--estimator", "fw", "--csv", str(tmp_path / "est.csv")]) == 0
    out = capsys.readouterr().out
    assert f"vehicle {tmp_path / 'lti_step_steer.toml'}" in out  # the TOML beside the drive
    assert "smo " in out and "fw " in out
    with (tmp_path / "est.csv").open() as handle:
        assert tuple(next(csv.reader(handle))) == ESTIMATE_COLUMNS
    assert main(["simulate", "no_such_maneuver", "-d", str(tmp_path)]) == 3
    assert "unknown maneuver 'no_such_maneuver'" in capsys.readouterr().err


def test_demo_on_a_short_log(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
    lines = (root / "slow_j_turn_snow.log").read_text().splitlines(keepends=True)
    log = tmp_path / "short.log"
    log.write_text("".join(lines[: 350 * 4]))  # the first 4 s
    (tmp_path / "short.toml").write_text((root / "slow_j_turn_snow.toml").read_text())
    figure = tmp_path / "demo.png"
    assert main(["demo", "--log", str(log), "--figure", str(figure)]) == 0
    out = capsys.readouterr().out
    assert "u= 10." in out and "valid=1" in out
    assert "rear slip RMS [deg]" in out
    assert figure.stat().st_size > 10000
    assert main(["demo", "--log", str(tmp_path / "none.log")]) == 3
