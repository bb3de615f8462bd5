"""Drives <-> logs, the tick, and the replay CLI contract."""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from conftest import drive as library_drive
from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import frames_from_drive
from smo_can.can.replay import replay
from smo_can.can.schema import ESTIMATE_MESSAGE, PARAMETER_SIGNALS, PARAMETERS_MESSAGE
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive, read_drive_csv, write_drive_csv
from smo_can.io.estimate_csv import ESTIMATE_COLUMNS, read_estimate_csv
from smo_can.io.logs import read_log
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.scoring.evaluate import run_estimator, score_trace
from smo_can.sim.maneuvers import vehicle_config_for

CONFIG = load_default_can_config()


def smooth_drive(seconds: float = 6.0) -> Drive:
    t = np.arange(0.0, seconds, 0.01)
    w = 2 * math.pi * 0.3
    return Drive(
        t, 0.6 * np.sin(w * t), 0.2 * np.sin(w * t - 0.3), 3.0 * np.sin(w * t - 0.4),
        -0.5 + 0.2 * np.cos(w * t), 15.0 + 2.0 * np.sin(0.5 * t),
        reference={"lateral_velocity": -0.5 * np.sin(w * t), "body_slip_angle": -0.03 * np.sin(w * t),
                   "rear_slip_angle": -0.06 * np.sin(w * t), "bank_angle": 0.02 * np.cos(t)},
        name="smooth",
    )


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_csv_to_log_to_csv_round_trip_within_quantization(tmp_path: Path, suffix: str) -> None:
    original = smooth_drive()
    write_drive_csv(original, tmp_path / "d.csv")
    assert main(["csv2log", str(tmp_path / "d.csv"), "-o", str(tmp_path / f"d{suffix}")]) == 0
    assert main(["log2csv", str(tmp_path / f"d{suffix}"), "-o", str(tmp_path / "back.csv")]) == 0
    back = read_drive_csv(tmp_path / "back.csv")
    assert len(back) > 0.95 * len(original)
    # each value is the latest frame before the tick: the drive at most one period earlier
    # quantization + the change over two message periods: csv2log holds the latest row at
    # each frame's send time, the tick holds the latest frame (10 ms messages, speed 20 ms)
    held = 0.02
    tolerance = {
        "steering_wheel_angle": math.radians(0.05) + 0.6 * 1.9 * held,
        "yaw_rate": math.radians(0.0025) + 0.2 * 1.9 * held,
        "lateral_acceleration": 0.0005 + 3.0 * 1.9 * held,
        "longitudinal_acceleration": 0.0005 + 0.2 * 1.9 * held,
        "vehicle_speed": 0.005 / 3.6 + 1.0 * 2 * held,
        "rear_slip_angle": math.radians(0.005) + 0.06 * 1.9 * held,
        "bank_angle": math.radians(0.005) + 0.02 * held,
    }
    for name, limit in tolerance.items():
        expected = np.interp(back.time, original.time, original.column(name))
        error = np.max(np.abs(back.column(name) - expected))
        assert error <= limit, (name, error, limit)


def test_frames_follow_each_message_cycle_time() -> None:
    frames = list(frames_from_drive(smooth_drive(2.0), CONFIG))
    by_id: dict[int, list[float]] = {}
    for t, frame_id, _ in frames:
        by_id.setdefault(frame_id, []).append(t)
    assert np.allclose(np.diff(by_id[0x0C5]), 0.01)
    assert np.allclose(np.diff(by_id[0x1B0]), 0.02)
    assert 0x500 in by_id  # the reference frame
    assert [t for t, _, _ in frames] == sorted(t for t, _, _ in frames)


def processor() -> TickProcessor:
    vehicle = vehicle_config_for("wide_lane_change_low_mu")
    return TickProcessor(CONFIG, make_estimator("smo", vehicle), rate=100.0,
                         minimum_speed=vehicle.observer.minimum_speed)


def test_replay_reproduces_the_pure_numerics(tmp_path: Path) -> None:
    d = library_drive("wide_lane_change_low_mu")
    frames = [(t, i, data) for t, i, data in frames_from_drive(d, CONFIG)]
    import can

    messages = [can.Message(timestamp=t, arbitration_id=i, data=data, is_extended_id=False)
                for t, i, data in frames]
    result = replay(messages, processor())
    pure = run_estimator(make_estimator("smo", vehicle_config_for("wide_lane_change_low_mu")), d)
    replayed = np.degrees(result.trace.columns["rear_slip_angle"])
    expected = np.degrees(np.interp(result.trace.time, pure.time, pure.columns["rear_slip_angle"]))
    moving = result.drive.vehicle_speed > 5.0
    difference = replayed[moving] - expected[moving]
    # quantization and up to two periods of sample-and-hold latency (measured 0.11 / 0.3 deg)
    assert np.sqrt(np.mean(difference**2)) < 0.15
    assert np.max(np.abs(difference)) < 0.5
    assert result.trace.valid[moving].mean() > 0.99
    # and it scores the same against the reference frames
    replay_score = score_trace(result.drive, result.trace, "smo")
    pure_score = score_trace(d, pure, "smo")
    assert abs(replay_score.rear_slip_rms_deg - pure_score.rear_slip_rms_deg) < 0.05


def run_ticks(p: TickProcessor, frames: list[tuple[float, int, bytes]], until: float,
              period: float = 0.01) -> list:
    outputs = []
    frames = sorted(frames)
    k = 0
    now = period
    while now <= until + 1e-9:
        while k < len(frames) and frames[k][0] < now:
            p.receive(frames[k][1], frames[k][2], frames[k][0])
            k += 1
        outputs.append(p.tick(now))
        now += period
    return outputs


def test_stale_input_flags_invalid_holds_values_and_recovers() -> None:
    d = smooth_drive(6.0)
    frames = [f for f in frames_from_drive(d, CONFIG, references=False)
              if not (f[1] == 0x130 and 2.0 <= f[0] < 3.0)]  # no yaw-rate frames for 1 s
    outputs = run_ticks(processor(), frames, 5.9)
    t = np.array([o.time for o in outputs])
    valid = np.array([o.valid for o in outputs])
    fault = np.array([o.input_fault for o in outputs])
    assert valid[(t > 1.0) & (t < 2.0)].all()
    assert fault[(t > 2.05) & (t < 3.0)].all() and not valid[(t > 2.05) & (t < 3.0)].any()
    # back after the observer's restart rule (docs/validity.md): invalid until its tire model
    # has pulled v for 3 time constants on the fresh inputs (measured: valid from 5.76 s;
    # the former rule, 0.5 s of linear handling, made it valid from 3.6 s while it was 1-4
    # deg off the uninterrupted run)
    assert not valid[(t > 3.0) & (t < 3.4)].any()
    assert valid[(t > 5.8)].all()
    # the frames keep coming, invalid, with the last values held
    during = [o for o in outputs if 2.1 < o.time < 2.9]
    assert all(len(o.frames) >= 1 for o in during)
    assert len({o.estimate.lateral_velocity for o in during}) == 1


def test_a_stale_steering_angle_is_bridged_degraded_and_valid_on_its_return() -> None:
    """No steering frames (0xC5) for 1 s: InputFault 1 and invalid while they are missing,
    v propagated by the kinematics (not held), and valid again with the first fresh
    steering angle (the observer goes on from the propagated state: no restart)."""
    d = smooth_drive(6.0)
    frames = [f for f in frames_from_drive(d, CONFIG, references=False)
              if not (f[1] == 0xC5 and 2.0 <= f[0] < 3.0)]
    outputs = run_ticks(processor(), frames, 5.9)
    clean = run_ticks(processor(), list(frames_from_drive(d, CONFIG, references=False)), 5.9)
    t = np.array([o.time for o in outputs])
    valid = np.array([o.valid for o in outputs])
    fault = np.array([o.input_fault for o in outputs])
    stale = (t > 2.1) & (t < 3.0)
    assert fault[stale].all() and not valid[stale].any()
    assert len({o.estimate.lateral_velocity for o in outputs if 2.1 < o.time < 2.9}) > 10
    assert valid[t > 3.1].all()
    v = np.array([o.estimate.lateral_velocity for o in outputs])
    v_clean = np.array([o.estimate.lateral_velocity for o in clean])
    assert np.abs(v - v_clean)[t > 2.0].max() < 0.05  # [m/s]


def test_error_frames_are_counted_and_outputs_keep_their_rates() -> None:
    p = processor()
    frames = list(frames_from_drive(smooth_drive(3.0), CONFIG, references=False))
    p.receive(0x20000080, b"\x00" * 8, 0.5, is_error_frame=True)
    outputs = run_ticks(p, frames, 2.95)
    assert p.counters.error_frames == 1
    ids = [frame_id for o in outputs for frame_id, _ in o.frames]
    assert ids.count(0x300) == len(outputs)
    assert ids.count(0x302) == len(outputs)  # SMO_Trust at SMO_Estimate's period
    assert abs(ids.count(0x301) - len(outputs) / 10) <= 1


def test_no_burst_after_a_gap_in_ticks() -> None:
    p = processor()
    # SMO_Trust (0x302) right after SMO_Estimate, every tick like it
    assert [i for i, _ in p.tick(0.01).frames] == [0x300, 0x302, 0x301]
    assert [i for i, _ in p.tick(0.02).frames] == [0x300, 0x302]
    after_gap = p.tick(1.0)  # 98 ticks missed: one frame each, not a catch-up burst
    assert [i for i, _ in after_gap.frames] == [0x300, 0x302, 0x301]
    assert [i for i, _ in p.tick(1.01).frames] == [0x300, 0x302]


def test_replay_cli_contract(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d = library_drive("lane_change_ice")
    write_drive_csv(d, tmp_path / "ice.csv")
    (tmp_path / "ice.toml").write_text(vehicle_config_to_toml(vehicle_config_for("lane_change_ice")))
    assert main(["csv2log", str(tmp_path / "ice.csv"), "-o", str(tmp_path / "ice.log")]) == 0
    assert main(["replay", str(tmp_path / "ice.log"), "--vehicle", str(tmp_path / "ice.toml"),
                 "--csv", str(tmp_path / "est.csv"), "-o", str(tmp_path / "est.log")]) == 0
    out = capsys.readouterr().out
    assert "rear slip RMS [deg]" in out and "ticks/s" in out
    with (tmp_path / "est.csv").open() as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == ESTIMATE_COLUMNS
    assert len(rows) > 1000
    # a capture of the output frames decodes to the same estimates (within quantization)
    assert main(["log2csv", str(tmp_path / "est.log"), "-o", str(tmp_path / "cap.csv"),
                 "--estimates"]) == 0
    with (tmp_path / "cap.csv").open() as handle:
        captured = list(csv.reader(handle))
    assert tuple(captured[0]) == ESTIMATE_COLUMNS
    a = np.array([[float(x) for x in r] for r in rows[1:]])
    b = np.array([[float(x) for x in r] for r in captured[1:]])
    assert a.shape == b.shape
    assert np.max(np.abs(a[:, 3] - b[:, 3])) < math.radians(0.006)  # rear slip angle
    assert np.array_equal(a[:, 7], b[:, 7])  # valid
    assert len(list(read_log(tmp_path / "est.log"))) > len(rows)


BUNDLED = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"


def _output_frames(log: Path) -> tuple[list[float], list[tuple[float, dict[str, float]]]]:
    """The SMO_Estimate times [s] of a log, and (time, values in SI by quantity) of each of
    its SMO_Parameters frames, decoded frame by frame with cantools."""
    database = CONFIG.output_database
    parameters = database.get_message_by_name(PARAMETERS_MESSAGE)
    estimate_id = database.get_message_by_name(ESTIMATE_MESSAGE).frame_id
    times: list[float] = []
    sent: list[tuple[float, dict[str, float]]] = []
    for message in read_log(log):
        if message.arbitration_id == estimate_id:
            times.append(message.timestamp)
        elif message.arbitration_id == parameters.frame_id:
            values = parameters.decode(bytes(message.data), decode_choices=False)
            sent.append((message.timestamp, {s.quantity: float(values[s.name]) * s.to_si
                                             for s in PARAMETER_SIGNALS}))
    return times, sent


def test_log2csv_estimates_takes_the_parameters_of_each_row_s_own_tick(
        tmp_path: Path) -> None:
    """SMO_Parameters follows SMO_Estimate in its tick: each row gets its own tick's values
    (the first row's are no longer NaN), a tick without one the latest before it."""
    seconds = 3.0  # a short drive: the bundled one's first seconds
    lines = (BUNDLED / "slow_j_turn_snow.log").read_text().splitlines(keepends=True)
    start = float(lines[0][1:lines[0].index(")")])
    short = [line for line in lines if float(line[1:line.index(")")]) < start + seconds]
    (tmp_path / "short.log").write_text("".join(short))
    assert main(["replay", str(tmp_path / "short.log"), "--vehicle",
                 str(BUNDLED / "slow_j_turn_snow.toml"), "-o", str(tmp_path / "out.log"),
                 "--csv", str(tmp_path / "replay.csv")]) == 0
    assert main(["log2csv", "--estimates", str(tmp_path / "out.log"),
                 "-o", str(tmp_path / "cap.csv")]) == 0
    trace, _, _ = read_estimate_csv(tmp_path / "cap.csv")
    replayed, _, _ = read_estimate_csv(tmp_path / "replay.csv")
    times, sent = _output_frames(tmp_path / "out.log")
    assert np.array_equal(trace.time, times) and len(sent) < len(times)
    own = np.isin(times, [t for t, _ in sent])  # the ticks that send SMO_Parameters
    assert own[0] and own.sum() == len(sent)
    parameters = CONFIG.output_database.get_message_by_name(PARAMETERS_MESSAGE)
    for signal in (s for s in PARAMETER_SIGNALS if s.quantity in ESTIMATE_COLUMNS):
        name = signal.quantity
        # row by row: the values of the latest frame of the row's tick or before it ...
        expected = [next(v[name] for t, v in reversed(sent) if t <= time) for time in times]
        assert np.array_equal(trace.columns[name], expected), name
        # ... so the first row is complete, a row without its own frame keeps the latest
        # before its tick (as before), one with it holds what the estimator had at that tick
        assert np.isfinite(trace.columns[name][0]), name
        before = [next((v[name] for t, v in reversed(sent) if t < time), math.nan)
                  for time in times]
        assert np.array_equal(trace.columns[name][~own], np.asarray(before)[~own]), name
        resolution = parameters.get_signal_by_name(signal.name).scale * signal.to_si
        error = np.abs(trace.columns[name][own] - replayed.columns[name][own])
        assert np.max(error) <= 0.5 * resolution * (1.0 + 1e-9), name


def test_replay_of_several_logs_in_parallel(tmp_path: Path) -> None:
    for name in ("bank_straight", "sensor_offset"):
        write_drive_csv(library_drive(name), tmp_path / f"{name}.csv")
        assert main(["csv2log", str(tmp_path / f"{name}.csv"), "-o",
                     str(tmp_path / f"{name}.blf")]) == 0
    assert main(["replay", str(tmp_path / "bank_straight.blf"), str(tmp_path / "sensor_offset.blf"),
                 "--csv", str(tmp_path / "out"), "--jobs", "2"]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "bank_straight.csv", "sensor_offset.csv"
    ]


def test_cli_errors_exit_with_the_config_code(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(tmp_path / "none.log")]) == 3
    assert "log file not found" in capsys.readouterr().err
    (tmp_path / "x.txt").write_text("")
    assert main(["log2csv", str(tmp_path / "x.txt"), "-o", str(tmp_path / "y.csv")]) == 3
    assert "unknown log format '.txt'" in capsys.readouterr().err
    assert main(["csv2log", str(tmp_path / "none.csv"), "-o", str(tmp_path / "a.log")]) == 3
