"""Scores to trust: reference gaps on every route, partial references, per-log vehicles,
captures scored like replays, and the CSV route agreeing with csv2log + replay."""

from __future__ import annotations

import csv
import math
import re
from pathlib import Path

import can
import numpy as np
import pytest

from conftest import drive as library_drive
from smo_can.can.config import load_default_can_config
from smo_can.can.decoder import InputDecoder
from smo_can.can.drive_log import frames_from_drive
from smo_can.can.input_encoder import InputEncoder
from smo_can.can.replay import replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive, read_drive_csv, write_drive_csv
from smo_can.io.estimate_csv import read_estimate_csv
from smo_can.io.logs import frame, open_log_writer, read_log
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.scoring.evaluate import run_estimator, score_trace
from smo_can.sim.maneuvers import vehicle_config_for

CONFIG = load_default_can_config()
REF_ID = CONFIG.database.get_message_by_name("REF_Correvit").frame_id
NAME = "slow_j_turn_snow"


def _write(path: Path, frames: list[tuple[float, int, bytes]]) -> None:
    writer = open_log_writer(path)
    try:
        for t, arbitration_id, data in frames:
            writer.on_message_received(frame(arbitration_id, data, t, "can0"))
    finally:
        writer.stop()


def _replay(messages: object, name: str = NAME) -> tuple[Drive, object]:
    vehicle = vehicle_config_for(name)
    processor = TickProcessor(CONFIG, make_estimator("smo", vehicle), rate=100.0,
                              minimum_speed=vehicle.observer.minimum_speed)
    result = replay(messages, processor)  # type: ignore[arg-type]
    return result.drive, result.trace


def _messages(frames: list[tuple[float, int, bytes]]) -> list[can.Message]:
    return [frame(i, d, t, "can0") for t, i, d in frames]


def test_reference_dropout_is_a_gap_in_replay_and_log2csv(tmp_path: Path) -> None:
    drive = library_drive(NAME)
    frames = list(frames_from_drive(drive, CONFIG))
    cut = [f for f in frames if not (f[1] == REF_ID and 4.0 <= f[0] < 6.0)]
    decoded, trace = _replay(_messages(cut))
    rear = decoded.reference["rear_slip_angle"]
    inside = (decoded.time > 4.05) & (decoded.time < 6.0)
    assert np.all(np.isnan(rear[inside]))  # stale after 4 periods: never the last value held
    outside = (decoded.time < 3.9) | (decoded.time > 6.05)
    assert np.all(np.isfinite(rear[outside]))
    full_drive, full_trace = _replay(_messages(frames))
    assert np.array_equal(full_trace.columns["rear_slip_angle"], trace.columns["rear_slip_angle"])
    masked = full_drive.rows(slice(None))
    masked.reference = {k: np.where(np.isnan(rear), np.nan, v)
                        for k, v in full_drive.reference.items()}
    gap, held = score_trace(decoded, trace, "smo"), score_trace(masked, full_trace, "smo")
    # equal but for the 40 ms before the dropout, where the cut log holds a fresh older frame
    assert gap.rear_slip_rms_deg == pytest.approx(held.rear_slip_rms_deg, abs=1e-3)
    assert gap.rear_slip_peak_deg == pytest.approx(held.rear_slip_peak_deg, abs=1e-3)
    # the old hold: the last reference value scored through the dropout
    holding = full_drive.rows(slice(None))
    holding.reference = {k: v.copy() for k, v in full_drive.reference.items()}
    last = int(np.flatnonzero(np.isfinite(rear) & (decoded.time < 4.1))[-1])
    for v in holding.reference.values():
        v[np.isnan(rear)] = v[last]
    assert score_trace(holding, full_trace, "smo").rear_slip_rms_deg > gap.rear_slip_rms_deg
    # log2csv: the gap is an empty cell, read back as a gap
    _write(tmp_path / "cut.log", cut)
    assert main(["log2csv", str(tmp_path / "cut.log"), "-o", str(tmp_path / "cut.csv")]) == 0
    with (tmp_path / "cut.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    gap = [r for r in rows if 4.1 < float(r["time"]) < 5.9]
    assert gap and all(r["rear_slip_angle"] == "" for r in gap)
    assert all(len(r["time"].split(".")[-1]) <= 6 for r in rows)  # times rounded
    back = read_drive_csv(tmp_path / "cut.csv")
    assert np.isnan(back.reference["rear_slip_angle"][(back.time > 4.1) & (back.time < 5.9)]).all()


def test_score_capture_reference_goes_stale() -> None:
    drive = library_drive(NAME)
    frames = [f for f in frames_from_drive(drive, CONFIG) if not (f[1] == REF_ID and f[0] > 3.0)]
    decoder = InputDecoder(CONFIG)
    for t, i, d in frames:
        decoder.decode(i, d, t)
    assert math.isfinite(decoder.reference()["rear_slip_angle"])  # the latest value
    assert math.isnan(decoder.reference(now=3.5)["rear_slip_angle"])  # stale at 3.5 s


def test_partial_reference_is_encoded_and_marked_absent(tmp_path: Path) -> None:
    drive = library_drive(NAME).rows(slice(0, 600))
    del drive.reference["bank_angle"]  # an optical sensor gives no bank
    drive.reference["rear_slip_angle"] = drive.reference["rear_slip_angle"].copy()
    drive.reference["rear_slip_angle"][300:310] = np.nan  # empty cells
    frames = list(frames_from_drive(drive, CONFIG))
    assert any(f[1] == REF_ID for f in frames)
    decoded, _ = _replay(_messages(frames))
    assert set(decoded.reference) == {"lateral_velocity", "body_slip_angle", "rear_slip_angle"}
    t_gap = drive.time[305]
    near = np.abs(decoded.time - t_gap) < 0.03
    assert np.isnan(decoded.reference["rear_slip_angle"][near]).all()
    assert np.isfinite(decoded.reference["body_slip_angle"][near]).all()
    # the decoder takes a NotAvailable signal as absent, the others of the frame as values
    encoder = InputEncoder(CONFIG)
    assert encoder.can_mark_absent("bank_angle")
    data = encoder.encode((REF_ID, False), {"lateral_velocity": 0.5, "body_slip_angle": 0.01,
                                   "rear_slip_angle": math.nan, "bank_angle": math.nan})
    decoder = InputDecoder(CONFIG)
    assert decoder.decode(REF_ID, data, 1.0)
    reference = decoder.reference()
    assert reference["lateral_velocity"] == pytest.approx(0.5)
    assert math.isnan(reference["rear_slip_angle"]) and math.isnan(reference["bank_angle"])
    message = CONFIG.database.get_message_by_name("REF_Correvit")
    raw = message.decode_simple(data, decode_choices=False, scaling=False)
    assert raw["RefBankAngle"] == -2048 and raw["RefRearSlipAngle"] == -32768


def _drive_files(directory: Path, name: str = NAME) -> Path:
    directory.mkdir(exist_ok=True)
    csv_path = directory / f"{name}.csv"
    write_drive_csv(library_drive(name), csv_path)
    (directory / f"{name}.toml").write_text(vehicle_config_to_toml(vehicle_config_for(name)))
    return csv_path


def test_replay_takes_the_vehicle_beside_each_log_and_names_outputs_uniquely(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv_path = _drive_files(tmp_path)
    logs = [tmp_path / f"{NAME}.log", tmp_path / f"{NAME}.asc"]
    for log in logs:
        assert main(["csv2log", str(csv_path), "-o", str(log)]) == 0
    capsys.readouterr()
    assert main(["replay", *map(str, logs), "--csv", str(tmp_path / "out"), "--jobs", "1"]) == 0
    text = capsys.readouterr().out
    assert text.count(f"vehicle {tmp_path / NAME}.toml (slow_j_turn_snow)") == 2
    assert "rejected 0:" not in text and "rejected 0;" in text
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        f"{NAME}.asc.csv", f"{NAME}.log.csv"]
    table = [line.split()[0] for line in text.splitlines() if line.endswith("%")]
    assert table == [f"{NAME}.log", f"{NAME}.asc"]
    # --vehicle wins over the sibling; without either, the embedded default
    (tmp_path / "bare").mkdir()
    bare = tmp_path / "bare" / "x.log"
    bare.write_bytes(logs[0].read_bytes())
    assert main(["replay", str(bare)]) == 0
    assert "vehicle <embedded default>" in capsys.readouterr().out
    assert main(["replay", str(bare), "--vehicle", f"{tmp_path / NAME}.toml"]) == 0
    assert f"vehicle {tmp_path / NAME}.toml" in capsys.readouterr().out


def test_csv_route_and_log_route_agree_within_quantization(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """estimate on the CSV and csv2log + replay step on the same rows (csv2log sends frames
    at the rows' own, jittered times; replay's ticks sit midway between them)."""
    drive = library_drive(NAME)
    vehicle = vehicle_config_for(NAME)
    direct = score_trace(drive, run_estimator(make_estimator("smo", vehicle), drive), "smo")
    decoded, trace = _replay(_messages(list(frames_from_drive(drive, CONFIG))))
    via_log = score_trace(decoded, trace, "smo")
    assert via_log.rear_slip_rms_deg == pytest.approx(direct.rear_slip_rms_deg, abs=0.02)
    assert via_log.rear_slip_peak_deg == pytest.approx(direct.rear_slip_peak_deg, abs=0.1)
    assert via_log.body_slip_rms_deg == pytest.approx(direct.body_slip_rms_deg, abs=0.02)
    assert via_log.scored_fraction == pytest.approx(direct.scored_fraction, abs=0.01)


def test_log2csv_estimates_and_the_score_verb(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    csv_path = _drive_files(tmp_path)
    log = tmp_path / "drive.log"
    out = tmp_path / "out.log"
    assert main(["csv2log", str(csv_path), "-o", str(log)]) == 0
    vehicle = str(tmp_path / f"{NAME}.toml")
    assert main(["replay", str(log), "--vehicle", vehicle, "-o", str(out),
                 "--csv", str(tmp_path / "r.csv")]) == 0
    replayed = [line for line in capsys.readouterr().out.splitlines() if line.endswith("%")][-1]
    capture = sorted([*read_log(log), *read_log(out)], key=lambda m: m.timestamp)
    writer = open_log_writer(tmp_path / "capture.log")
    for message in capture:
        writer.on_message_received(message)
    writer.stop()
    assert main(["log2csv", "--estimates", str(tmp_path / "capture.log"),
                 "-o", str(tmp_path / "est.csv")]) == 0
    text = capsys.readouterr().out
    assert "capture" in text and text.rstrip().endswith("%")  # a score table
    _, reference, speed = read_estimate_csv(tmp_path / "est.csv")
    assert speed is not None and np.nanmax(speed) > 5.0
    assert {"rear_slip_angle", "body_slip_angle", "lateral_velocity"} <= set(reference)
    captured = [line for line in text.splitlines() if line.endswith("%")][-1].split()
    # the capture scores like the replay (frames quantized to 0.01 deg)
    assert float(captured[2]) == pytest.approx(float(replayed.split()[2]), abs=0.02)
    # score: an estimate CSV against a drive CSV, a CAN log, or its own reference columns
    for args in ([str(tmp_path / "r.csv"), str(csv_path)], [str(tmp_path / "r.csv"), str(log)],
                 [str(tmp_path / "est.csv")]):
        assert main(["score", *args]) == 0
        row = [line for line in capsys.readouterr().out.splitlines() if line.endswith("%")][-1]
        assert float(row.split()[2]) == pytest.approx(float(replayed.split()[2]), abs=0.03), args
    assert main(["estimate", str(csv_path), "--csv", str(tmp_path / "e.csv")]) == 0
    direct = [line for line in capsys.readouterr().out.splitlines() if line.endswith("%")][-1]
    assert main(["score", str(tmp_path / "e.csv"), str(csv_path)]) == 0
    row = [line for line in capsys.readouterr().out.splitlines() if line.endswith("%")][-1]
    assert row.split()[2:7] == direct.split()[2:7]  # the same rows: exactly the same score
    assert main(["score", str(tmp_path / "e.csv")]) == 3  # no reference anywhere


def test_score_warns_when_the_estimate_and_the_drive_are_not_one_drive(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's probe scored a 110 s estimate against another car's 180 s drive, and got
    numbers without a word. The spans, and the speeds where the estimate CSV has them, now
    say so (a warning: the scores are still printed)."""
    from smo_can.cli.subparsers.score import _same_drive_warnings
    from smo_can.scoring.evaluate import drive_at

    for name in ("step_steer", "track_laps_dry"):
        assert main(["simulate", name, "-d", str(tmp_path)]) == 0
    own = tmp_path / "step_steer.csv"
    assert main(["estimate", str(own), "--csv", str(tmp_path / "e.csv")]) == 0
    capsys.readouterr()
    assert main(["score", str(tmp_path / "e.csv"), str(own)]) == 0
    assert "warning" not in capsys.readouterr().err
    assert main(["score", str(tmp_path / "e.csv"), str(tmp_path / "track_laps_dry.csv")]) == 0
    captured = capsys.readouterr()
    assert re.search(r"warning: \S+e.csv spans [\d.]+ s, \S+track_laps_dry.csv 180.0 s: not the "
                     r"same drive\?", captured.err), captured.err
    assert captured.out.rstrip().endswith("%")
    whole = read_drive_csv(own)
    at = drive_at(whole, whole.time)
    assert _same_drive_warnings("e.csv", whole.time, whole.vehicle_speed + 0.1, "d", whole,
                                at) == []
    found = _same_drive_warnings("e.csv", whole.time, whole.vehicle_speed + 2.0, "d", whole, at)
    assert len(found) == 1 and "vehicle_speed is 2 m/s (median) from d's" in found[0], found


def test_score_against_a_log_it_cannot_score_says_why(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's probe scored against make_capture's log (no reference frames) without
    --config: 'no tick with every input role received'. Both refusals now say what to do."""
    from conftest import load_tool

    mapping = Path(__file__).resolve().parents[1] / "dbc" / "examples" / "toyota_new_mc_pt.toml"
    periods = ["--period", "KINEMATICS=0.0125", "--period", "STEER_ANGLE_SENSOR=0.0125",
               "--period", "SPEED=0.025"]
    log = tmp_path / "cap.log"
    assert load_tool("make_capture").main(["step_steer", "--config", str(mapping), *periods,
                                           "-o", str(log)]) == 0
    assert main(["estimate", str(tmp_path / "cap.csv"), "--csv", str(tmp_path / "e.csv")]) == 0
    capsys.readouterr()
    assert main(["score", str(tmp_path / "e.csv"), str(log)]) == 3
    assert ("decoded with the bundled mapping (dbc/smo_can.toml); nothing to score (a capture "
            "of another layout: --config its mapping;") in capsys.readouterr().err
    assert main(["score", str(tmp_path / "e.csv"), str(log), "--config", str(mapping)]) == 3
    assert "score against the drive CSV beside a simulated capture" in capsys.readouterr().err


def test_stdout_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv_path = _drive_files(tmp_path)
    log = tmp_path / "d.log"
    assert main(["csv2log", str(csv_path), "-o", str(log)]) == 0
    capsys.readouterr()
    assert main(["replay", str(log), "--csv", "-"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("time,lateral_velocity,")
    assert "ticks" in captured.err and not (tmp_path / "-").exists()
    assert main(["log2csv", str(log), "-o", "-"]) == 0
    assert capsys.readouterr().out.startswith("time,steering_wheel_angle,")
    assert main(["estimate", str(csv_path), "--csv", "-"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("time,lateral_velocity,") and "rear slip RMS" in captured.err
    assert main(["replay", str(log), str(log), "--csv", "-"]) == 3  # one stdout, two logs
    assert main(["replay", str(log), "--csv", "-", "-o", "-"]) == 3
    capsys.readouterr()
    assert main(["csv2log", str(csv_path), "-o", "-"]) == 0
    captured = capsys.readouterr()
    assert captured.out.startswith("(0.000") and " can0 0C5#" in captured.out
    assert "wrote" in captured.err
    assert main(["replay", str(log), "-o", "-"]) == 0
    assert " can0 300#" in capsys.readouterr().out


@pytest.mark.parametrize("rows_at_once", [1, 7, 4096])
def test_run_estimator_keeps_every_estimate_of_every_row(
        rows_at_once: int, monkeypatch: pytest.MonkeyPatch) -> None:
    from smo_can.scoring import evaluate

    monkeypatch.setattr(evaluate, "ROWS_AT_ONCE", rows_at_once)
    drive = library_drive("lane_change_ice").rows(slice(0, 1003))
    vehicle = vehicle_config_for("lane_change_ice")
    trace = evaluate.run_estimator(make_estimator("smo", vehicle), drive)
    estimator = make_estimator("smo", vehicle)
    previous = None
    for i, (t, sample) in enumerate(drive.samples()):  # the rows one by one, as the daemon
        e = estimator.step(sample, 0.01 if previous is None else t - previous)
        previous = t
        assert np.array_equal([trace.columns[c][i] for c in trace.columns],
                              [getattr(e, c) for c in trace.columns], equal_nan=True)
        assert trace.valid[i] == (1.0 if e.valid else 0.0)
    assert len(trace.valid) == len(drive) == 1003
