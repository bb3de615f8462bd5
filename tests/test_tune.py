"""``smo-can tune`` and fleet replay: the grid, serial sweeps, and a real Dask cluster on loopback
(a ``dask scheduler`` and two ``dask worker`` processes started and stopped here)."""

from __future__ import annotations

import csv
import gzip
from pathlib import Path
from typing import Any

import pytest

from conftest import dask_cluster
from smo_can.can.config import load_can
from smo_can.can.replay import replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.errors import ConfigError
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import SENSOR_COLUMNS, read_drive_csv, write_drive_csv
from smo_can.io.logs import read_log
from smo_can.io.vehicle_toml import load_vehicle_config, vehicle_config_to_toml
from smo_can.scoring.evaluate import run_estimator, score_trace
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.tuning.engine import DaskEngine, SerialEngine
from smo_can.tuning.fleet import replay_logs
from smo_can.tuning.grid import apply_combination, combinations, parse_axis, tuned_vehicle_toml
from smo_can.tuning.results import parse_metric
from smo_can.tuning.tasks import SCORE_COLUMNS, score_values

BUNDLED = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
GRID = ["--grid", "observer.friction_adaptation_rate=40,60",
        "--grid", "observer.linear_handling_rate_share=0.7,0.5"]
"""Four combinations; the first is the default tuning."""


@pytest.fixture(scope="module")
def drives(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A directory of drives: two simulated CSVs (with their TOMLs), the first 6 s of the
    bundled CAN log with reference frames, a CAN log of another bus (fails on a worker), a
    drive CSV with a bad cell (fails on the client) and a file that is no drive."""
    root = tmp_path_factory.mktemp("drives")
    for name in ("lti_step_steer", "lti_slalom_and_turn"):
        write_drive_csv(make_drive(name), root / f"{name}.csv")
        (root / f"{name}.toml").write_text(vehicle_config_to_toml(vehicle_config_for(name)))
    lines = (BUNDLED / "slow_j_turn_snow.log").read_text().splitlines(keepends=True)
    (root / "j_turn.log").write_text("".join(lines[: 350 * 6]))
    (root / "j_turn.toml").write_text((BUNDLED / "slow_j_turn_snow.toml").read_text())
    (root / "other_bus.log").write_text("(1.000000) can0 7FF#00\n(1.010000) can0 7FF#00\n")
    (root / "broken.csv").write_text(",".join(SENSOR_COLUMNS) + "\n0,0,0,0,0,10\n0.01,0,x,0,0,10\n")
    (root / "notes.txt").write_text("not a drive\n")
    return root


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def test_grid_keys_are_checked_against_the_tuning_tables(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    axis = parse_axis("observer.adaptation_rate=4,6,8")
    assert (axis.key, axis.values, axis.texts) == ("observer.adaptation_rate", (4.0, 6.0, 8.0),
                                                   ("4", "6", "8"))
    assert parse_axis("observer.saturating_tires=true,false").values == (True, False)
    assert len(combinations([axis, parse_axis("bank_estimator.time_constant=0.2,0.3")])) == 6
    for bad, message in (("observer.adaptation_rat=1", "valid keys: observer.virtual_"),
                         ("vehicle.mass=1500", "is not a tuning key"),
                         ("observer.adaptation_rate", "expected TABLE.KEY=V1,V2"),
                         ("observer.adaptation_rate=1,,2", "comma-separated"),
                         ("observer.adaptation_rate=1,nan", "finite number in 1/s"),
                         ("observer.adaptation_rate=2,2", "given twice"),
                         ("observer.saturating_tires=1", "true or false")):
        with pytest.raises(ConfigError, match=message):
            parse_axis(bad)
    drive = tmp_path / "d.csv"
    drive.write_text("time\n")
    assert main(["tune", str(drive), "--grid", "observer.nope=1", "-o", str(tmp_path / "r.csv")]) == 2
    err = capsys.readouterr().err
    assert "'observer.nope' is not a tuning key" in err and "stiffness_bounds.min_fraction" in err
    assert main(["tune", str(drive), "--grid", "observer.adaptation_rate=1", "--metric", "yaw:rms",
                 "-o", str(tmp_path / "r.csv")]) == 2
    assert main(["tune", str(drive), "--grid", "observer.adaptation_rate=1", "--top", "-1",
                 "-o", str(tmp_path / "r.csv")]) == 2  # (it was taken as "all")
    assert "'-1': expected a whole number of combinations (0: all)" in capsys.readouterr().err
    with pytest.raises(ConfigError, match=r"min_fraction < 1 < max_fraction"):  # checked as a TOML
        apply_combination(vehicle_config_for("lti_step_steer"),
                          {"stiffness_bounds.min_fraction": 1.5}, "combination")
    assert parse_metric("body_slip_angle:peak").column == "body_slip_angle_peak"


def test_serial_sweep_scores_like_estimate_and_replay(
        drives: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = tmp_path / "results.csv"
    best = tmp_path / "best.toml"
    vehicle = drives / "lti_step_steer.toml"
    status = main(["tune", str(drives), *GRID, "--workers", "0", "-o", str(results)])
    out, err = capsys.readouterr()
    assert status == 3  # broken.csv and other_bus.log failed their own rows; the sweep ran
    assert "5 drives x 4 combinations: 16 tasks in this process" in out
    assert "ranked by the mean rear_slip_angle_rms over 5 drives" in out
    assert "3/5 (2 failed)" in out and "8 of 20 rows failed" in err
    assert "broken.csv: row 3, column yaw_rate: 'x' is not a number" in err
    assert "skipping" in err and "notes.txt" in err
    rows = _rows(results)
    assert list(rows[0]) == ["drive", "observer.friction_adaptation_rate",
                             "observer.linear_handling_rate_share", *SCORE_COLUMNS, "error"]
    assert len(rows) == 20
    by_drive = {Path(r["drive"]).name: r for r in rows
                if (r["observer.friction_adaptation_rate"], r["observer.linear_handling_rate_share"])
                == ("40", "0.7")}
    failed = by_drive["other_bus.log"]
    assert "other_bus.log: no usable frame: 2 frames read, 0 accepted" in failed["error"]
    assert all(failed[c] == "" for c in SCORE_COLUMNS)
    assert "'x' is not a number" in by_drive["broken.csv"]["error"]
    # the default combination scores exactly what smo-can estimate scores ...
    for name in ("lti_step_steer", "lti_slalom_and_turn"):
        drive = read_drive_csv(drives / f"{name}.csv")
        config = load_vehicle_config(drives / f"{name}.toml")
        expected = score_values(score_trace(drive, run_estimator(make_estimator("smo", config),
                                                                 drive), "smo"))
        assert config.observer.friction_adaptation_rate == 60.0  # (the default is in the grid)
        row = next(r for r in rows if r["drive"].endswith(f"{name}.csv")
                   and r["observer.friction_adaptation_rate"] == "60"
                   and r["observer.linear_handling_rate_share"] == "0.7")
        assert {c: float(row[c]) for c in SCORE_COLUMNS} == expected
    # ... and a CAN log what smo-can replay scores
    config = load_vehicle_config(drives / "j_turn.toml")
    processor = TickProcessor(load_can(None), make_estimator("smo", config), rate=100.0,
                              minimum_speed=config.observer.minimum_speed)
    result = replay(read_log(drives / "j_turn.log"), processor, name="j_turn")
    expected = score_values(score_trace(result.drive, result.trace, "smo"))
    row = next(r for r in rows if r["drive"].endswith("j_turn.log")
               and r["observer.friction_adaptation_rate"] == "60"
               and r["observer.linear_handling_rate_share"] == "0.7")
    assert {c: float(row[c]) for c in SCORE_COLUMNS} == expected
    # --best-toml: the vehicle with the best combination, read back by load_vehicle_config
    assert main(["tune", str(drives / "lti_step_steer.csv"), str(drives / "j_turn.log"), *GRID,
                 "--workers", "0", "--vehicle", str(vehicle), "-o", str(results),
                 "--best-toml", str(best), "--metric", "body_slip_angle:rms"]) == 0
    out = capsys.readouterr().out
    ranking = out[out.index("rank "):].splitlines()
    best_values = ranking[1].split()[1:3]
    tuned = load_vehicle_config(best)
    assert [f"{tuned.observer.friction_adaptation_rate:g}",
            f"{tuned.observer.linear_handling_rate_share:g}"] == best_values
    assert tuned.vehicle == load_vehicle_config(vehicle).vehicle
    assert "(tuned)" in best.read_text()
    assert main(["tune", str(drives / "lti_step_steer.csv"), *GRID, "--workers", "0",
                 "-o", str(results), "--best-toml", str(best)]) == 2  # needs --vehicle
    assert main(["tune", str(drives / "lti_step_steer.csv"), *GRID, "--workers", "0",
                 "-o", str(vehicle)]) == 3  # an input is never an output


def test_a_campaign_without_a_reference_says_why_nothing_scored(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A capture of the car's own bus has no reference: tuning on it scores nothing, and the
    error says what a drive is scored against."""
    drive = read_drive_csv(str(_library_csv(tmp_path)))
    drive.reference.clear()
    bare = tmp_path / "bare.csv"
    write_drive_csv(drive, bare)
    vehicle = tmp_path / "v.toml"
    vehicle.write_text(vehicle_config_to_toml(vehicle_config_for("lti_step_steer")))
    assert main(["tune", str(bare), *GRID, "--workers", "0", "--vehicle", str(vehicle),
                 "-o", str(tmp_path / "r.csv"), "--best-toml", str(tmp_path / "t.toml")]) == 3
    assert "scored against its reference" in capsys.readouterr().err
    assert not (tmp_path / "t.toml").exists()


def _library_csv(directory: Path) -> Path:
    """lti_step_steer as a drive CSV in ``directory``."""
    path = directory / "lti_step_steer.csv"
    write_drive_csv(make_drive("lti_step_steer"), path)
    return path


def test_help_is_plain_with_every_option(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "`" not in text and "exit codes:" in text
    assert "(default: rear_slip_angle:rms)" in text and "(default: 20)" in text
    assert "--scheduler tcp://HOST:PORT" in text


def test_tuned_toml_keeps_the_keys_the_vehicle_file_set() -> None:
    config = vehicle_config_for("lti_step_steer")
    tuned = apply_combination(config, {"observer.adaptation_rate": 4.0}, "c")
    text = tuned_vehicle_toml(tuned, {"bank_estimator": {"time_constant": 0.3}},
                              ["observer.adaptation_rate"], ["header"])
    assert text.startswith("# header\n[vehicle]\n")
    assert "[bank_estimator]\ntime_constant = 0.3" in text
    assert "adaptation_rate = 4.0  # 1/s  (tuned)" in text


# --- a real cluster on loopback ----------------------------------------------------------------


def test_cluster_sweep_equals_the_serial_run(drives: Path, tmp_path: Path, scheduler: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    serial = tmp_path / "serial.csv"
    cluster = tmp_path / "cluster.csv"
    assert main(["tune", str(drives), *GRID, "--workers", "0", "-o", str(serial)]) == 3
    capsys.readouterr()
    assert main(["tune", str(drives), *GRID, "--scheduler", scheduler, "-o", str(cluster)]) == 3
    out, err = capsys.readouterr()
    assert f"16 tasks on the cluster at {scheduler}" in out
    assert "8 of 20 rows failed" in err and "Traceback" not in err
    assert cluster.read_bytes() == serial.read_bytes()  # bit for bit, the failures' reasons too
    rows = _rows(cluster)
    assert sum(bool(r["error"]) for r in rows) == 8
    assert all(r["error"] == "" and r["rear_slip_angle_rms"] for r in rows
               if not r["drive"].endswith(("other_bus.log", "broken.csv")))


def test_cluster_replay_equals_a_local_replay(drives: Path, scheduler: str) -> None:
    config = load_vehicle_config(drives / "j_turn.toml")
    can_config = load_can(None)
    logs = [str(drives / "j_turn.log"), str(drives / "other_bus.log"), str(drives / "none.log")]
    remote = replay_logs(logs, vehicles=config, can_config=can_config, scheduler=scheduler)
    local = replay_logs(logs, vehicles=[config] * 3, can_config=can_config, engine=SerialEngine())
    assert [r.log for r in remote] == logs
    first = remote[0]
    assert first.result is not None and first.processor is not None and not first.error
    assert local[0].result is not None
    for name, column in first.result.trace.columns.items():
        assert column.tobytes() == local[0].result.trace.columns[name].tobytes(), name
    assert first.result.output_frames == local[0].result.output_frames
    assert first.processor.counters == local[0].processor.counters  # type: ignore[union-attr]
    assert remote[1].result is not None and remote[1].processor is not None
    assert remote[1].processor.decoder.counters.accepted == 0  # replay.py reports it
    assert remote[2].result is None and "log file not found" in remote[2].error
    with pytest.raises(ConfigError, match="log file not found"):
        remote[2].unpack()
    result, _, seconds = first.unpack()
    assert seconds > 0.0 and result.drive.name == "j_turn"


def test_a_scheduler_killed_mid_sweep_is_exit_3_without_a_traceback(
        drives: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Our one-line error only: the Dask library's own logged tracebacks stay out of stderr."""
    with dask_cluster(tmp_path / "cluster", workers=1) as (address, processes):
        original = DaskEngine.map

        def kill_then_map(engine: DaskEngine, *args: Any, **kwargs: Any) -> Any:
            processes[0].kill()  # the scheduler dies as the sweep starts
            processes[0].wait()
            return original(engine, *args, **kwargs)

        monkeypatch.setattr(DaskEngine, "map", kill_then_map)
        capfd.readouterr()
        code = main(["tune", str(drives), *GRID, "--scheduler", address,
                     "-o", str(tmp_path / "out.csv")])
        err = capfd.readouterr().err
    assert code == 3
    assert "smo-can tune: error:" in err and "Traceback" not in err, err
    assert not (tmp_path / "out.csv").exists()


def test_a_compressed_log_is_a_drive(drives: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    """j_turn.log.gz scores as j_turn.log (tune took only the last suffix: "not a drive"
    given by name, "skipping" in a directory), as replay reads SUFFIX.gz."""
    plain = drives / "j_turn.log"
    (tmp_path / "in").mkdir()
    packed = tmp_path / "in" / "j_turn.log.gz"
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    (tmp_path / "in" / "j_turn.toml").write_text((drives / "j_turn.toml").read_text())
    scores = []
    for path, out in ((plain, "plain.csv"), (packed, "packed.csv"), (tmp_path / "in", "dir.csv")):
        assert main(["tune", str(path), "--grid", "observer.friction_adaptation_rate=40",
                     "--workers", "0", "-o", str(tmp_path / out)]) == 0, path
        err = capsys.readouterr().err
        assert "skipping" not in err
        (row,) = _rows(tmp_path / out)
        scores.append([row[c] for c in SCORE_COLUMNS])
    assert scores[1] == scores[0] == scores[2] and scores[0][0] != ""
