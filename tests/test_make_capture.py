"""tools/make_capture.py: a simulated capture of a car's bus from its mapping, that the
mapping's own replay reads back (opendbc's Toyota DBC, unmodified)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from conftest import load_tool
from smo_can.cli.main import main as smo_can

make_capture = load_tool("make_capture")
TOYOTA = str(Path(__file__).parent.parent / "dbc" / "examples" / "toyota_new_mc_pt.toml")
TOYOTA_PERIODS = ["--period", "KINEMATICS=0.0125", "--period", "STEER_ANGLE_SENSOR=0.0125",
                  "--period", "SPEED=0.025"]
OTHER = str(Path(__file__).parent.parent / "dbc" / "examples" / "other_layout.toml")


def test_a_capture_of_the_toyota_mapping_replays_and_scores(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    capture = tmp_path / "rav4.log"
    assert make_capture.main([
        "step_steer", "--config", TOYOTA, "-o", str(capture), "--period", "KINEMATICS=0.0125",
        "--period", "STEER_ANGLE_SENSOR=0.0125", "--period", "SPEED=0.025",
        "--wheels", "WHEEL_SPEEDS,WHEEL_SPEED_RL,WHEEL_SPEED_RR",
        "--filler", "4"]) == 0
    assert capture.with_suffix(".csv").is_file() and capture.with_suffix(".toml").is_file()
    capsys.readouterr()
    estimates = tmp_path / "est.csv"
    assert smo_can(["replay", str(capture), "--config", TOYOTA, "--vehicle",
                    str(capture.with_suffix(".toml")), "--csv", str(estimates)]) == 0
    out = capsys.readouterr().out
    assert "pin it: period = 0.0125 in [messages.KINEMATICS]" in out  # as the car sends it
    assert smo_can(["score", str(estimates), str(capture.with_suffix(".csv"))]) == 0
    row = capsys.readouterr().out.strip().splitlines()[-1].split()
    assert float(row[2]) < 0.5  # [deg] rear slip RMS (measured 0.1-0.4 on such captures)


@pytest.mark.parametrize("argument", ["--period=KINEMATICS", "--wheels=ONE,TWO",
                                      "--period=KINEMATICS=-1", "--seed=-5"])
def test_a_malformed_option_is_a_usage_error(argument: str, tmp_path: Path) -> None:
    with pytest.raises(SystemExit) as exit_info:
        make_capture.main(["step_steer", "--config", TOYOTA, "-o", str(tmp_path / "c.log"),
                           argument])
    assert exit_info.value.code == 2


def test_a_mapping_that_is_not_there_is_named(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "none.toml"
    assert make_capture.main(["step_steer", "--config", str(missing),
                              "-o", str(tmp_path / "c.log")]) == 3
    assert str(missing) in capsys.readouterr().err


def test_mapped_wheel_speeds_carry_the_yaw_rate(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """A mapping whose speed is the rear wheels' mean (other_layout): the capture's wheels
    differ by r t (before, both were the speed, and inspect could not judge the wheels'
    witness of the yaw rate's sign); inspect reads the track back."""
    capture = tmp_path / "c.log"
    assert make_capture.main(["slalom_and_turn", "--config", OTHER, "-o", str(capture),
                              "--track-width", "1.5"]) == 0
    capsys.readouterr()
    code = smo_can(["inspect", str(capture), "--config", OTHER, "--vehicle",
                    str(capture.with_suffix(".toml"))])
    out = capsys.readouterr().out
    # (a probe: the period of a page, 10 ms, was measured on the message's every frame, 5 ms)
    assert code == 0 and "findings: none" in out, out
    found = re.search(r"yaw rate against the rear wheel-speed difference: correlation "
                      r"([-+.0-9]+), slope 1/track = \S+ 1/m \(track width ([.0-9]+) m\)", out)
    assert found is not None, out
    assert float(found[1]) > 0.95 and abs(float(found[2]) - 1.5) < 0.05


def test_a_pages_period_is_timed_over_the_whole_capture(tmp_path: Path) -> None:
    """A review: a multiplexed message's page was timed over the first 400 frames kept for
    the checksum trials (2 s of a 5 ms message), however long the capture. Every frame of a
    mapped multiplexed message is kept now: the yaw rate's page (every 10 ms) is timed over
    the whole slalom."""
    from smo_can.can.config import load_can_config
    from smo_can.can.inspect import inspect_log
    from smo_can.io.vehicle_toml import load_vehicle_config

    capture = tmp_path / "c.log"
    assert make_capture.main(["slalom_and_turn", "--config", OTHER, "-o", str(capture)]) == 0
    inspection = inspect_log(capture, load_can_config(OTHER),
                             load_vehicle_config(capture.with_suffix(".toml")))
    period = next(r.period for r in inspection.roles if r.role == "yaw_rate")
    assert period is not None and period.period == pytest.approx(0.01, rel=0.05)
    pages = sum(1 for line in capture.read_text().splitlines() if " 091#" in line)
    assert pages > 1000
    assert period.intervals > 0.9 * pages / 2, (period.intervals, pages)


def test_wheels_in_a_mapped_message_is_refused(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    """--wheels naming a mapped message wrote a second stream of it, silently."""
    assert make_capture.main(["step_steer", "--config", OTHER, "-o", str(tmp_path / "c.log"),
                              "--wheels", "WHEEL_SPEED,WHL_SPD_RL,WHL_SPD_RR"]) == 3
    assert "wheel speeds' message WHEEL_SPEED is mapped" in capsys.readouterr().err
    assert not (tmp_path / "c.log").exists()


def test_a_capture_named_as_its_truth_or_vehicle_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """-o capture.csv: the truth CSV written beside it had the same name, and overwrote it."""
    for name in ("capture.csv", "capture.toml"):
        assert make_capture.main(["step_steer", "--config", TOYOTA,
                                  "-o", str(tmp_path / name)]) == 3
        assert "name the capture .log, .asc or .blf" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_the_files_beside_the_capture_never_replace_a_users_own(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's probe: -o my-car.log replaced their vehicle TOML my-car.toml, and
    --config cap.toml -o cap.log the mapping being read. Both are refused, untouched; this
    maneuver's own vehicle TOML, from a run before, is replaced as before."""
    mine = tmp_path / "my-car.toml"
    mine.write_text("mass = 1500.0\n")
    mapping = tmp_path / "cap.toml"
    mapping.write_text(Path(TOYOTA).read_text())
    assert make_capture.main(["step_steer", "--config", str(mapping), *TOYOTA_PERIODS,
                              "-o", str(tmp_path / "my-car.log")]) == 3
    assert "my-car.toml: exists and is not this maneuver's vehicle TOML" in (
        capsys.readouterr().err)
    assert make_capture.main(["step_steer", "--config", str(mapping), *TOYOTA_PERIODS,
                              "-o", str(tmp_path / "cap.log")]) == 3
    assert "output file is also an input" in capsys.readouterr().err
    assert mine.read_text() == "mass = 1500.0\n"
    assert mapping.read_text() == Path(TOYOTA).read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cap.toml", "my-car.toml"]
    for _ in range(2):
        assert make_capture.main(["step_steer", "--config", str(mapping), *TOYOTA_PERIODS,
                                  "-o", str(tmp_path / "run.log")]) == 0


def test_values_the_mapping_cannot_carry_are_a_warning(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's ID.4 draft without ESC_50.Yaw_Rate_Sign: every negative yaw rate was
    written as 0, silently. The capture is still written (a sender may clip), with a
    warning naming the role, how many values and what the signal carries."""
    pytest.importorskip("e2e")
    mapping = tmp_path / "meb.toml"
    assert smo_can(["draft", "opendbc:vw_meb", "-o", str(mapping)]) == 0
    periods = ["--period", "ESC_50=0.01", "--period", "LWI_01=0.01", "--period", "ESP_21=0.02"]
    capsys.readouterr()
    assert make_capture.main(["slalom_and_turn", "--config", str(mapping), *periods,
                              "-o", str(tmp_path / "a.log")]) == 0
    assert "warning" not in capsys.readouterr().err
    text = mapping.read_text()
    mapping.write_text(text.replace('reverse_signal = "Yaw_Rate_Sign"', ""))
    assert make_capture.main(["slalom_and_turn", "--config", str(mapping), *periods,
                              "-o", str(tmp_path / "b.log")]) == 0
    err = capsys.readouterr().err
    assert re.search(r"warning: yaw_rate: \d+ of \d+ values \(-[\d.]+ \.\. [\d.]+ rad/s\) "
                     r"outside what ESC_50.Yaw_Rate carries through the mapping \(0 \.\. [\d.]+ rad/s\): "
                     r"written clamped; it carries no negative value: a sign bit the mapping "
                     r"lacks\?", err), err
    assert (tmp_path / "b.log").stat().st_size > 0


def test_a_period_of_a_message_not_mapped_names_the_option(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's probe: --period ESP21=0.02 (for ESP12) was reported as the mapping's
    error, '[messages.ESP21]: no message'. The option is named, with the close name."""
    assert make_capture.main(["step_steer", "--config", TOYOTA, "--period", "KINEMATIC=0.0125",
                              "-o", str(tmp_path / "c.log")]) == 3
    err = capsys.readouterr().err
    assert "--period KINEMATIC=...: " in err and "maps no message 'KINEMATIC'; did you mean " \
        "KINEMATICS?" in err, err
    assert list(tmp_path.iterdir()) == []


def test_every_message_without_a_period_is_named_at_once(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """opendbc's Toyota DBC gives no cycle times: the first run named STEER_ANGLE_SENSOR, the
    second KINEMATICS, the third SPEED. One run names all three, then only what is left."""
    pytest.importorskip("opendbc")
    assert make_capture.main(["step_steer", "--config", TOYOTA, "-o",
                              str(tmp_path / "c.log")]) == 3
    err = capsys.readouterr().err
    assert "STEER_ANGLE_SENSOR, KINEMATICS, SPEED have no GenMsgCycleTime and no period" in err
    assert "--period MESSAGE=SECONDS" in err
    assert make_capture.main(["step_steer", "--config", TOYOTA, *TOYOTA_PERIODS[:4], "-o",
                              str(tmp_path / "c.log")]) == 3
    assert "[messages.SPEED]: SPEED has no GenMsgCycleTime" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_standstill_with_mapped_wheel_speeds_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A probe: at a standstill u - r t / 2 went negative on the yaw rate's noise, and the
    Hyundai CAN FD wheel speeds (DBC range [0|0]: nothing clamps) overflowed into a
    traceback (exit 1). A wheel's speed is never below 0."""
    hyundai = str(Path(TOYOTA).parent / "hyundai_canfd.toml")
    assert make_capture.main(["standstill_drive_off_stop", "--config", hyundai,
                              "--period", "STEERING_SENSORS=0.01", "--period", "ESC_02_10ms=0.01",
                              "--period", "WHEEL_SPEEDS=0.01", "-o", str(tmp_path / "s.log")]) == 0
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize(("wheels", "said"), [
    ("WHEEL_SPEEDS,NOPE,WHEEL_SPEED_RR", "message WHEEL_SPEEDS has no signal 'NOPE'; it has: "),
    ("WHEEL_SPEED,A,B", "the DBC has no message 'WHEEL_SPEED'; did you mean WHEEL_SPEEDS"),
])
def test_wheels_that_are_not_in_the_dbc_are_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], wheels: str, said: str) -> None:
    """A probe: a misspelt --wheels signal was left at 0 (half the speed: a false finding of
    inspect's), a misspelt message said only make_capture: 'PCS_HUD'."""
    assert make_capture.main(["step_steer", "--config", TOYOTA, *TOYOTA_PERIODS, "--wheels",
                              wheels, "-o", str(tmp_path / "c.log")]) == 3
    assert f"--wheels {wheels}: {said}" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_wheels_too_narrow_for_the_speeds_is_a_clear_refusal(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A --wheels signal that cannot carry the speeds (CLUTCH.ACCEL_NET: +-6.55 at most):
    exit 3 naming --wheels, not a traceback."""
    assert make_capture.main(["step_steer", "--config", TOYOTA, "-o", str(tmp_path / "c.log"),
                              "--wheels", "CLUTCH,ACCEL_NET,ACCEL_NET", *TOYOTA_PERIODS]) == 3
    err = capsys.readouterr().err
    assert err.startswith("make_capture: --wheels CLUTCH: ") and "cannot carry" in err, err


def test_an_fd_mapping_is_refused_in_a_format_that_drops_fd_frames(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("opendbc")
    mapping = str(Path(TOYOTA).parent / "hyundai_canfd.toml")
    periods = ["--period", "ESC_02_10ms=0.01", "--period", "STEERING_SENSORS=0.01",
               "--period", "WHEEL_SPEEDS=0.02"]
    assert make_capture.main(["step_steer", "--config", mapping, "-o", str(tmp_path / "c.trc"),
                              *periods]) == 3
    assert "drops CAN FD frames, and ESC_02_10ms, STEERING_SENSORS, WHEEL_SPEEDS are CAN FD" in (
        capsys.readouterr().err)
    assert make_capture.main(["step_steer", "--config", mapping, "-o", str(tmp_path / "c.log"),
                              *periods[:2]]) == 3
    assert "give period [s] (here: --period MESSAGE=SECONDS)" in capsys.readouterr().err
    assert make_capture.main(["step_steer", "--config", mapping, "-o", str(tmp_path / "c.blf"),
                              *periods]) == 0


def test_a_lapping_capture_lasts_its_duration(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """--duration makes a lapping drive that long (a minute, as a first real capture); a
    maneuver with an end of its own refuses it, a usage error naming the lapping drives."""
    capture = tmp_path / "minute.log"
    assert make_capture.main(["track_laps_dry", "--config", TOYOTA, *TOYOTA_PERIODS, "-o",
                              str(capture), "--duration", "20"]) == 0
    assert "(seed 1, 20 s)" in capsys.readouterr().out
    stamps = [float(line.split()[0].strip("()")) for line in
              capture.read_text().splitlines()]
    assert 19.9 < stamps[-1] - stamps[0] <= 20.01
    truth = capture.with_suffix(".csv").read_text().splitlines()
    assert len(truth) == 1 + 2001  # (a header, 100 Hz for 20 s and its last row)
    with pytest.raises(SystemExit) as exit_info:
        make_capture.main(["step_steer", "--config", TOYOTA, "-o", str(tmp_path / "s.log"),
                           "--duration", "20"])
    assert exit_info.value.code == 2
    assert "has an end of its own" in capsys.readouterr().err


def _other_layout_with(tmp_path: Path, wheel: str, line: str) -> Path:
    """other_layout's mapping (its DBCs by absolute path) with ``wheel``'s scale line made
    ``line``."""
    examples = Path(OTHER).parent
    text = (Path(OTHER).read_text()
            .replace('dbc = "other_layout.dbc"', f'dbc = "{examples / "other_layout.dbc"}"')
            .replace('output_dbc = "smo_can.dbc"',
                     f'output_dbc = "{examples.parent / "smo_can.dbc"}"'))
    table = f"[signals.{wheel}]"
    head, tail = text.split(table)
    mapping = tmp_path / "wheel.toml"
    mapping.write_text(head + table + tail.replace("scale = 0.2777777777777778", line, 1))
    return mapping


@pytest.mark.parametrize("wheel", ["wheel_speed_rear_left", "wheel_speed_rear_right"])
def test_a_rear_wheel_in_km_h_read_as_m_s_is_named_alone(
        wheel: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A probe's rear wheel in km/h read as m/s beside a right one: inspect decoded both with
    the left's scale, blamed the yaw rate's gain (the wheel-speed difference) and gave both
    wheels the mean's factor (the speed made of them). Now the wheels' ratio names the one
    whose scale is not its DBC unit's, with that unit's scale, and nothing else."""
    capture = tmp_path / "c.log"
    assert make_capture.main(["slalom_and_turn", "--config", OTHER, "-o", str(capture),
                              "--track-width", "1.5"]) == 0
    mapping = _other_layout_with(tmp_path, wheel, "scale = 1.0")
    capsys.readouterr()
    assert smo_can(["inspect", str(capture), "--config", str(mapping), "--vehicle",
                    str(capture.with_suffix(".toml"))]) == 1
    out = capsys.readouterr().out
    findings = out[out.index("findings"):]
    assert findings.startswith("findings (1):\n  rear wheel speeds: the rear wheels disagree: "
                               "right / left = "), findings
    assert f"fix: scale = 0.2777777777777778 in [signals.{wheel}] (now 1.0)\n" in findings


def test_a_rear_wheel_that_never_turns_is_named_not_a_gain_of_both(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's rear right mapped to a wheel the capture left at 0: inspect said the
    speed's gain was off by 0.505 and scaled both wheels by 1.98."""
    capture = tmp_path / "c.log"
    assert make_capture.main(["slalom_and_turn", "--config", OTHER, "-o", str(capture)]) == 0
    mapping = _other_layout_with(tmp_path, "wheel_speed_rear_right", "scale = 1e-9")
    capsys.readouterr()
    assert smo_can(["inspect", str(capture), "--config", str(mapping), "--vehicle",
                    str(capture.with_suffix(".toml"))]) == 1
    findings = capsys.readouterr().out.split("findings")[1]
    assert findings.startswith(" (1):\n  rear wheel speeds: wheel_speed_rear_right ("), findings
    assert re.search(r"\) stays at [-0-9.e+]+ m/s where the other rear wheel moves", findings)
    assert "fix: map the rear right wheel's speed in [signals.wheel_speed_rear_right]" in findings


def _toyota_inspected(tmp_path: Path, capsys: pytest.CaptureFixture[str], line: str,
                      changed: str, *extra: str) -> str:
    """inspect's output on a slalom_and_turn capture of the RAV4 mapping (``extra``:
    make_capture's options beside its periods), with the mapping's ``line`` made
    ``changed``: one finding or more (exit 1)."""
    capture = tmp_path / "c.log"
    assert make_capture.main(["slalom_and_turn", "--config", TOYOTA, "-o", str(capture),
                              *TOYOTA_PERIODS, *extra]) == 0
    mapping = tmp_path / "changed.toml"
    mapping.write_text(Path(TOYOTA).read_text().replace(line, changed, 1))
    capsys.readouterr()
    assert smo_can(["inspect", str(capture), "--config", str(mapping), "--vehicle",
                    str(capture.with_suffix(".toml"))]) == 1
    return capsys.readouterr().out


def test_a_speed_against_the_wheels_is_fixed_the_way_back(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's speed read as km/h where it was m/s: the speed-against-wheels finding
    said 'km/h -> m/s: 0.2778', the scale it already had. Here the RAV4's km/h speed read as
    m/s: the fix is km/h's scale, named so, as the pairs' gain finding says."""
    out = _toyota_inspected(tmp_path, capsys, "scale = 0.2777777777777778     # km/h -> m/s",
                            "scale = 1.0", "--wheels", "WHEEL_SPEEDS,WHEEL_SPEED_RL,WHEEL_SPEED_RR")
    line = next(x for x in out.splitlines() if "rear wheels' mean speed = 3.6" in x)
    fix = out.splitlines()[out.splitlines().index(line) + 1]
    assert fix.strip() == ("fix: scale = 0.2777777777777778 in [signals.vehicle_speed] (now 1.0: "
                           "the signal is in km/h, read as m/s), if the wheel speeds are right "
                           "(else theirs)"), fix


def test_a_speed_with_its_sign_flipped_is_named_not_too_little_driving(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A probe's speed scale negated: inspect said 'too little driving', replay 'never had
    the driving'. The speed's sign is the finding, with the scale that undoes it."""
    findings = _toyota_inspected(tmp_path, capsys, "scale = 0.2777777777777778     # km/h -> m/s",
                                 "scale = -0.2777777777777778").split("findings")[1]
    assert findings.startswith(" (1):\n  vehicle_speed: negative while the car drives: "
                               "median -"), findings
    assert ("fix: scale = 0.2777777777777778 in [signals.vehicle_speed] (now "
            "-0.2777777777777778)") in findings


def test_a_steering_offset_on_straights_is_named(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """A probe's steering offset of 0.5 rad (29 deg at the wheel) read 'agree'."""
    out = _toyota_inspected(tmp_path, capsys, "scale = 0.017453292519943295   # deg -> rad, "
                            "positive left", "scale = 0.017453292519943295\noffset = 0.5")
    capture = tmp_path / "c.log"
    assert re.search(r"steering_wheel_angle: offset while driving straight \+28\.[5-7] deg", out)
    assert "fix: offset = 0.0 in [signals.steering_wheel_angle] (now 0.5)" in out
    assert smo_can(["inspect", str(capture), "--config", TOYOTA, "--vehicle",
                    str(capture.with_suffix(".toml"))]) == 0  # (right: no such finding)


def test_a_short_capture_with_its_yaw_rate_flipped_is_named_by_the_fast_check(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A review's case: replay flags a short log by the fast check and sends to inspect,
    whose pairs lacked the 10 s of corners to say anything."""
    out = _toyota_inspected(tmp_path, capsys, "scale = 0.017453292519943295   # deg/s -> "
                            "rad/s, positive left", "scale = -0.017453292519943295")
    assert "  lateral_acceleration or yaw_rate: contradicted by the data: low-passed a_y " in out
    assert "mirrored" in out and "a capture with 10 s of corners both ways" in out


def test_a_rear_wheel_beyond_any_car_is_named_by_inspect_and_replay(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A probe's rear wheel offset by -1e5: inspect said only 'the signs were not judged, too
    little driving', and replay sent the user to [signals.vehicle_speed], a table the mapping
    has not (its speed is the rear wheels' mean)."""
    capture = tmp_path / "c.log"
    assert make_capture.main(["slalom_and_turn", "--config", OTHER, "-o", str(capture)]) == 0
    mapping = _other_layout_with(tmp_path, "wheel_speed_rear_left",
                                 "scale = 0.2777777777777778\noffset = -100000.0")
    capsys.readouterr()
    vehicle = str(capture.with_suffix(".toml"))
    assert smo_can(["inspect", str(capture), "--config", str(mapping), "--vehicle", vehicle]) == 1
    out = capsys.readouterr().out
    findings = out[out.index("findings"):]
    assert findings.startswith("findings (1):\n  wheel_speed_rear_left: beyond any car's: "
                               "median -9.99"), findings
    assert smo_can(["replay", str(capture), "--config", str(mapping), "--vehicle", vehicle]) == 0
    assert ("its scale or offset in [signals.wheel_speed_rear_left] / "
            "[signals.wheel_speed_rear_right]") in capsys.readouterr().out


def test_wheels_that_are_not_speeds_are_refused(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's Ford wheel speeds in rad/s were written as km/h, silently: its inspect
    then said 'no rear wheel speeds' beside a wheel check it had not judged."""
    assert make_capture.main(["step_steer", "--config", TOYOTA, *TOYOTA_PERIODS, "-o",
                              str(tmp_path / "c.log"), "--wheels",
                              "STEER_ANGLE_SENSOR,STEER_ANGLE,STEER_RATE"]) == 3
    assert ("--wheels STEER_ANGLE_SENSOR,STEER_ANGLE,STEER_RATE: STEER_ANGLE is in deg, not a "
            "speed (km/h, m/s or mph)") in capsys.readouterr().err


def test_wheels_at_a_steady_cruise_are_not_stuck() -> None:
    """A review's case: 20 s at 27.8 +- 0.1 m/s, both rear wheels right, read as the left
    one stuck; a wheel at 0 beside a steady 27.8 still is."""
    from smo_can.can import inspect as inspection
    from smo_can.can.config import load_can_config

    config = load_can_config(Path(OTHER).parent / "vw_pq.toml")

    class Mapped:
        how = "mapped"

    rng = np.random.default_rng(1)
    left = 27.8 + 0.1 * np.sin(np.linspace(0.0, 6.0, 2000)) + rng.normal(0.0, 0.02, 2000)
    times = np.arange(2000) / 100.0
    assert inspection._wheel_ratio_issue(config, Mapped(), (times, left, left * 1.001)) is None
    issue = inspection._wheel_ratio_issue(config, Mapped(), (times, left, 0.0 * left))
    assert issue is not None and "wheel_speed_rear_right (Bremse_3.Radgeschw__HR_4_1) stays" in (
        issue.text)
