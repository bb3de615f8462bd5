"""A Honda (Bosch) end to end: opendbc's honda_civic_hatchback_ex_2017_can DBC unmodified and
the example mapping, whose yaw rate has a nonzero offset (the DBC's LAT_ACCEL bits read as
0.244 deg/s per count, zero at count 513). A sign fixed by the scale alone leaves the
offset's sign: -214 rad/s on every tick, refused as implausible. Inspect and replay must say
so, and name both lines that flip a sign there."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import pytest

from conftest import first_minute, simulated_vehicle
from smo_can.cli.main import main
from smo_can.testing.capture import Traffic, WheelSpeeds, bus_frames, with_periods, write_capture

pytest.importorskip("opendbc")

ROOT = Path(__file__).resolve().parents[1]
HONDA = ROOT / "dbc" / "examples" / "honda_civic_hatchback_ex_2017_can.toml"
PERIODS = {"STEERING_SENSORS": 0.01, "KINEMATICS": 0.01, "VEHICLE_DYNAMICS": 0.01,
           "ENGINE_DATA": 0.01}
MANEUVER = "track_laps_dry"


@pytest.fixture(scope="module")
def capture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """60 s of the dry track laps as the car sends them, its rear wheel speeds unmapped."""
    path = tmp_path_factory.mktemp("honda") / "civic.log"
    traffic = Traffic(WheelSpeeds("WHEEL_SPEEDS", "WHEEL_SPEED_RL", "WHEEL_SPEED_RR"),
                      filler_messages=6, filler_period=0.02)
    write_capture(bus_frames(first_minute(MANEUVER), with_periods(HONDA, PERIODS), traffic), path)
    return path


@pytest.fixture(scope="module")
def vehicle_toml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulated_vehicle(tmp_path_factory, MANEUVER)


def _yaw(tmp_path: Path, scale_factor: float, offset_factor: float) -> tuple[Path, float, float]:
    """The example mapping with its yaw rate's scale and offset multiplied; (path, the right
    scale, the right offset)."""
    text = HONDA.read_text()
    yaw = tomllib.loads(text)["signals"]["yaw_rate"]
    scale, offset = yaw["scale"], yaw["offset"]
    changed = (text.replace(f"scale = {scale!r}", f"scale = {scale * scale_factor!r}", 1)
               .replace(f"offset = {offset!r}", f"offset = {offset * offset_factor!r}", 1))
    assert changed.count(f"scale = {scale * scale_factor!r}") == 1
    assert changed.count(f"offset = {offset * offset_factor!r}") == 1
    path = tmp_path / "civic.toml"
    path.write_text(changed)
    return path, scale, offset


def _inspect(capture: Path, mapping: Path, vehicle: Path, capsys: pytest.CaptureFixture[str],
             ) -> tuple[int, str]:
    code = main(["inspect", str(capture), "--config", str(mapping), "--vehicle", str(vehicle)])
    out = capsys.readouterr().out
    return code, out[out.index("findings"):]


def test_the_example_mapping_is_clean_on_its_own_layout(
        capture: Path, vehicle_toml: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, findings = _inspect(capture, HONDA, vehicle_toml, capsys)
    assert code == 0 and findings.startswith("findings: none"), findings


def test_a_flipped_yaw_rate_with_an_offset_is_fixed_by_scale_and_offset(
        capture: Path, vehicle_toml: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Scale and offset both negated (the sign wrong, the zero right): the fix negates both
    back; the scale alone would read -214 rad/s."""
    mapping, scale, offset = _yaw(tmp_path, -1.0, -1.0)
    code, findings = _inspect(capture, mapping, vehicle_toml, capsys)
    assert code == 1 and "yaw_rate: sign: its sign is flipped" in findings, findings
    assert (f"fix: scale = {scale!r} and offset = {offset!r} in [signals.yaw_rate] (now "
            f"{-scale!r}, offset {-offset!r})") in findings
    assert main(["replay", str(capture), "--config", str(mapping), "--vehicle",
                 str(vehicle_toml)]) == 0
    out = capsys.readouterr().out
    assert "multiply its scale and its offset by -1" in out
    # (inspect's caveat, which a newcomer missed in replay's line: no rear wheels settle it)
    assert ("by -1; unless steering_wheel_angle and lateral_acceleration are both flipped "
            "instead: check one sign on a known left turn") in out


def test_a_sign_flipped_by_the_scale_alone_is_named_with_the_offset_to_use(
        capture: Path, vehicle_toml: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The scale negated, the offset not: every yaw rate near -214 rad/s. Inspect names the
    offset that completes the flip (not "a magnitude without its sign", which it also looks
    like); replay says why no tick is valid."""
    mapping, _, offset = _yaw(tmp_path, -1.0, 1.0)
    code, findings = _inspect(capture, mapping, vehicle_toml, capsys)
    assert code == 1 and findings.startswith("findings (1):"), findings
    assert "yaw_rate: beyond any car's: median -21" in findings
    assert f"fix: offset = {-offset!r} in [signals.yaw_rate] (now {offset!r}" in findings
    assert "magnitude without its sign" not in findings
    assert main(["replay", str(capture), "--config", str(mapping), "--vehicle",
                 str(vehicle_toml)]) == 0
    out = capsys.readouterr().out
    assert "valid ticks 0" in out
    assert "no tick valid: yaw_rate implausible on " in out and "[signals.yaw_rate]" in out


def test_an_offset_off_by_far_is_beyond_any_car_without_a_sign_to_blame(
        capture: Path, vehicle_toml: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The offset 100x its value (the scale right): beyond, and the fix points at scale and
    offset, not at a negated offset that would not bring it back; no pair check beside it."""
    mapping, _, _ = _yaw(tmp_path, 1.0, 100.0)
    code, findings = _inspect(capture, mapping, vehicle_toml, capsys)
    assert code == 1 and findings.startswith("findings (1):"), findings
    assert "yaw_rate: beyond any car's" in findings
    assert "fix: check [signals.yaw_rate]: its scale (" in findings


@pytest.mark.parametrize("error", [2.0, -3.0])
def test_a_yaw_rate_offset_is_named_not_blamed_on_a_y(
        error: float, capture: Path, vehicle_toml: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Two probes: the offset a few deg/s off (a capture without a stop, where the observer
    learns none). Inspect said 'the mapping and the capture agree', or blamed a_y's offset
    on straights (its straights were picked by |r| small, which the offset moves); replay's
    valid estimates were 5-9 deg off. Straights picked by the steering and a_y show it
    against both a_y / u and the steering: the yaw rate's, with the offset to use."""
    text = HONDA.read_text()
    offset = tomllib.loads(text)["signals"]["yaw_rate"]["offset"]
    mapping = tmp_path / "civic.toml"
    mapping.write_text(text.replace(f"offset = {offset!r}",
                                    f"offset = {offset + math.radians(error)!r}", 1))
    code, findings = _inspect(capture, mapping, vehicle_toml, capsys)
    assert code == 1 and findings.startswith("findings (1):\n  yaw_rate: offset while driving "
                                             "straight "), findings
    found = re.search(r"straight ([-+.0-9]+) deg/s.*\n      fix: offset = ([-.0-9]+) in "
                      r"\[signals.yaw_rate\]", findings)
    assert found is not None, findings
    assert abs(float(found[1]) - error) < 0.3
    assert abs(float(found[2]) - offset) < math.radians(0.3)


def test_a_scale_typo_with_the_offset_right_keeps_the_offset(
        capture: Path, vehicle_toml: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A probe's yaw scale 57x (rad/s taken for deg/s) with the offset right: the gain fix
    multiplied the offset too, and applied it read 108 rad/s. The median says which: here the
    scale alone."""
    mapping, scale, _ = _yaw(tmp_path, 180.0 / math.pi, 1.0)
    code, findings = _inspect(capture, mapping, vehicle_toml, capsys)
    assert code == 1 and "yaw_rate: gain: its gain is off by a factor 57.3" in findings, findings
    assert f"fix: scale = {scale!r} in [signals.yaw_rate]" in findings
    assert "and offset =" not in findings
