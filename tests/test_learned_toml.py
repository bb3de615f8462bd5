"""The stiffness a replay learned: corners counted, the summary's verdict, --learned-toml."""

import dataclasses
import os
import re
from pathlib import Path

import numpy as np
import pytest

from conftest import drive as library_drive
from smo_can.cli.main import main
from smo_can.estimation.findings import stiffness_factors
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import write_drive_csv
from smo_can.io.vehicle_toml import load_vehicle_config, vehicle_config_to_toml
from smo_can.sim.maneuvers import vehicle_config_for
from smo_can.tuning.learned import (
    CORNER_ACCELERATION,
    CornerCounter,
    LearnedStiffness,
    describe,
    learned_stiffness,
)

LEARNED = re.compile(r"learned linear-range stiffness x([0-9.]+) front, x([0-9.]+) rear .* over "
                     r"(\d+) dry corners? \(\d+ s\): (.*)")
RMS = re.compile(r"\ssmo\s+([0-9.]+)\s")


def _corners(lateral_acceleration: np.ndarray, valid: np.ndarray | None = None,
             split: int | None = None) -> CornerCounter:
    """Count at 100 Hz, in one block or two."""
    counter = CornerCounter()
    t = 0.01 * np.arange(len(lateral_acceleration))
    v = np.ones(len(t)) if valid is None else valid
    if split is None:
        counter.add(t, lateral_acceleration, v)
    else:
        counter.add(t[:split], lateral_acceleration[:split], v[:split])
        counter.add(t[split:], lateral_acceleration[split:], v[split:])
    return counter


def _hold(value: float, seconds: float) -> np.ndarray:
    return np.full(round(100 * seconds), value)


def test_corners_count_through_vibration_and_each_turn_of_a_slalom() -> None:
    rng = np.random.default_rng(3)
    # a left corner of 6 s at 5 m/s^2 with 1 m/s^2 RMS of vibration, a straight, a right one
    drive = np.concatenate([_hold(0.0, 2), _hold(5.0, 6), _hold(0.0, 3), _hold(-5.0, 6),
                            _hold(0.0, 2)])
    noisy = drive + rng.normal(0.0, 1.0, len(drive))
    counted = _corners(noisy)
    assert counted.corners == 2  # (the raw a_y crosses 2 and 4 m/s^2 dozens of times)
    assert 11.0 < counted.cornering_time < 12.5
    assert _corners(noisy, split=500).corners == 2  # the filter and hysteresis carry
    # a slalom: every turn is a corner, though |a_y| never falls below the re-arm level
    slalom = 6.0 * np.sin(2 * np.pi * 0.5 * 0.01 * np.arange(1000))
    assert _corners(slalom).corners == 10
    # a corner too gentle for a dry road's forces counts nothing
    assert _corners(_hold(CORNER_ACCELERATION - 0.5, 5)).corners == 0
    # invalid ticks and stale inputs count nothing
    assert _corners(noisy, valid=np.zeros(len(noisy))).corners == 0
    stale = noisy.copy()
    stale[200:] = np.nan
    assert _corners(stale).corners == 0
    # a 10 s silence mid-corner adds none of its time
    corner = np.concatenate([_hold(5.0, 3), _hold(np.nan, 10), _hold(5.0, 3)])
    assert 5.0 < _corners(corner).cornering_time < 6.0


def test_the_verdict_needs_enough_corners_and_a_factor_outside_the_band() -> None:
    off = LearnedStiffness(0.70, 0.74, 7.0e4, 7.4e4, corners=9, cornering_time=75.0)
    assert "the TOML is off: correct it (--learned-toml)" in describe(off)
    assert describe(off, writing=True).endswith("the TOML is off: correct it")  # (it is)
    assert "keep it" in describe(dataclasses.replace(off, front_factor=0.9, rear_factor=1.1))
    assert "not yet a measurement" in describe(dataclasses.replace(off, corners=3))
    assert "not yet a measurement" in describe(dataclasses.replace(off, cornering_time=20.0))
    assert "replay again" in describe(dataclasses.replace(off, at_limit=True))


def test_a_factor_at_its_box_edge_is_flagged() -> None:
    config = vehicle_config_for("track_laps_dry")
    estimator = make_estimator("smo", config)
    estimator.rear_stiffness_factor = config.stiffness_bounds.max_fraction
    learned = learned_stiffness(config, stiffness_factors(estimator), CornerCounter())
    assert learned is not None and learned.at_limit
    estimator.rear_stiffness_factor = 1.2
    learned = learned_stiffness(config, stiffness_factors(estimator), CornerCounter())
    assert learned is not None and not learned.at_limit


def test_only_the_smo_with_saturating_tires_learns_a_stiffness() -> None:
    config = vehicle_config_for("track_laps_dry")
    learned = learned_stiffness(config, stiffness_factors(make_estimator("smo", config)),
                                CornerCounter())
    assert learned is not None
    assert learned.front_cornering_stiffness == config.vehicle.front_cornering_stiffness
    assert stiffness_factors(make_estimator("linear", config)) is None
    free = dataclasses.replace(config, observer=dataclasses.replace(
        config.observer, saturating_tires=False))
    assert stiffness_factors(make_estimator("smo", free)) is None


def _replay(log: Path, vehicle: Path, capsys: pytest.CaptureFixture[str],
            *extra: str, said: list[str] | None = None) -> tuple[float, float, int, str, float]:
    """(front, rear factor, corners, verdict, rear slip RMS) a replay's summary says (its
    whole output appended to ``said``)."""
    assert main(["replay", str(log), "--vehicle", str(vehicle), *extra]) == 0
    out = capsys.readouterr().out
    if said is not None:
        said.append(out)
    found = LEARNED.search(out)
    rms = RMS.search(out)
    assert found is not None and rms is not None, out
    if "--learned-toml" in extra:
        assert f"wrote {extra[extra.index('--learned-toml') + 1]}" in out
    return (float(found[1]), float(found[2]), int(found[3]), found[4], float(rms[1]))


def test_a_toml_40_percent_too_stiff_is_corrected_by_one_replay(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """docs/accuracy.md: the dry track with both stiffnesses x1.4 in the TOML scores 0.40 deg
    rear slip RMS; one replay learns x0.74 / x0.70, and the TOML it writes scores 0.13 (the
    true TOML 0.11), where the learned factors are within the band."""
    truth = vehicle_config_for("track_laps_dry")
    wrong = dataclasses.replace(truth, vehicle=dataclasses.replace(
        truth.vehicle, front_cornering_stiffness=1.4 * truth.vehicle.front_cornering_stiffness,
        rear_cornering_stiffness=1.4 * truth.vehicle.rear_cornering_stiffness))
    write_drive_csv(library_drive("track_laps_dry"), tmp_path / "track.csv")
    assert main(["csv2log", str(tmp_path / "track.csv"), "-o", str(tmp_path / "track.log")]) == 0
    (tmp_path / "wrong.toml").write_text(vehicle_config_to_toml(wrong))
    corrected = tmp_path / "corrected.toml"
    front, rear, corners, verdict, wrong_rms = _replay(
        tmp_path / "track.log", tmp_path / "wrong.toml", capsys, "--learned-toml", str(corrected))
    assert front < 0.85 and rear < 0.85 and corners >= 8
    assert verdict.startswith("the TOML is off") and "--learned-toml" not in verdict, verdict
    learned = load_vehicle_config(corrected)
    assert learned.observer == truth.observer and learned.vehicle.mass == truth.vehicle.mass
    for axle in ("front_cornering_stiffness", "rear_cornering_stiffness"):
        ratio = getattr(learned.vehicle, axle) / getattr(truth.vehicle, axle)
        assert 0.9 < ratio < 1.1, (axle, ratio)
    assert "learned by smo-can replay" in corrected.read_text()
    kept = tmp_path / "kept.toml"
    said: list[str] = []
    *_, verdict, corrected_rms = _replay(tmp_path / "track.log", corrected, capsys,
                                         "--learned-toml", str(kept), said=said)
    assert verdict.startswith("within 15%")
    assert wrong_rms > 0.3 and corrected_rms < 0.2
    # "keep": the file keeps the TOML's stiffnesses (it wrote the learned ones, which on
    # this drive's true TOML score 0.14 deg against the TOML's 0.11: docs/accuracy.md)
    assert load_vehicle_config(kept) == load_vehicle_config(corrected)
    assert "keep it; the stiffnesses written are the TOML's" in kept.read_text()
    assert "(the vehicle as given: what the replay learned is within the band" in said[0]


def test_learned_toml_is_refused_before_any_work(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "a.log"
    log.write_text("(0.000000) can0 123#00\n")
    out = tmp_path / "out.toml"
    for extra, message in (
            (["--estimator", "linear"], "the linear estimator learns no linear-range stiffness"),
            ([str(log)], "takes one log, not 2"),
    ):
        assert main(["replay", str(log), *extra, "--learned-toml", str(out)]) == 3
        assert message in capsys.readouterr().err
    for target in ("-", "/dev/null"):  # (a device would get the TOML, then fail its read-back)
        assert main(["replay", str(log), "--learned-toml", target]) == 3
        assert "names a regular file" in capsys.readouterr().err
    assert main(["replay", str(log), "--learned-toml", str(tmp_path / "missing" / "x.toml")]) == 3
    assert "does not exist" in capsys.readouterr().err
    assert main(["replay", str(log), "--learned-toml", str(log)]) == 3  # an input
    assert main(["replay", str(log), "--learned-toml", str(tmp_path / ("a" * 300))]) == 3
    assert "not a usable output path: File name too long" in capsys.readouterr().err
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    assert main(["replay", str(log), "--learned-toml", str(fifo)]) == 3  # (no reader: no hang)
    assert "names a regular file" in capsys.readouterr().err
    assert not out.exists() and log.read_text() == "(0.000000) can0 123#00\n"


def test_any_log_name_is_safe_in_the_header(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """A file name may hold a newline or a control character: the header escapes it, and a
    name written as TOML cannot become a table of the written file."""
    write_drive_csv(library_drive("lane_change_ice"), tmp_path / "ice.csv")
    log = tmp_path / "x\n[observer]\nsaturating_tires = false\x01.log"
    assert main(["csv2log", str(tmp_path / "ice.csv"), "-o", str(log)]) == 0
    vehicle = tmp_path / "ice.toml"
    vehicle.write_text(vehicle_config_to_toml(vehicle_config_for("lane_change_ice")))
    out = tmp_path / "learned.toml"
    said: list[str] = []
    *_, verdict, _ = _replay(log, vehicle, capsys, "--learned-toml", str(out), said=said)
    assert verdict.startswith("too few to tell")  # snow and ice: no dry corner
    learned = load_vehicle_config(out)
    assert learned.observer.saturating_tires
    given = load_vehicle_config(vehicle).vehicle
    assert learned.vehicle.mass == given.mass
    # too few corners: the TOML's own stiffnesses (a review: it wrote the run's noise)
    assert learned.vehicle.rear_cornering_stiffness == round(given.rear_cornering_stiffness)
    assert learned.vehicle.front_cornering_stiffness == round(given.front_cornering_stiffness)
    assert "the stiffnesses written are the TOML's" in out.read_text()
    assert "(the vehicle as given: too few corners to learn its stiffnesses from)" in said[0]
    assert "\\n[observer]\\nsaturating_tires = false\\x01.log" in out.read_text()
