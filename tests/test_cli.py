"""The CLI verbs that the other tests do not drive: section4, maneuvers, simulate, estimate, demo."""

import csv
import math
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import drive as library_drive
from smo_can.cli.main import main
from smo_can.cli.subparsers import demo
from smo_can.exit_codes import (
    EXIT_BUS,
    EXIT_CONFIG,
    EXIT_FINDINGS,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
)
from smo_can.io.drive_csv import read_drive_csv
from smo_can.io.estimate_csv import ESTIMATE_COLUMNS
from smo_can.sim.maneuvers import LAPPING, MANEUVERS, make_drive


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


def test_simulate_makes_a_lapping_drive_of_the_duration_asked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", "race_laps_dry", "--duration", "4", "-d", str(tmp_path)]) == 0
    short = read_drive_csv(tmp_path / "race_laps_dry.csv")
    assert 399 <= len(short) <= 401 and short.time[-1] == pytest.approx(4.0, abs=0.011)
    assert "(seed 1, 4 s)" in (tmp_path / "race_laps_dry.toml").read_text()
    # the same car, track and driver as the library's drive: its true motion, cut short
    library = library_drive("race_laps_dry")
    np.testing.assert_allclose(short.reference["lateral_velocity"],
                               library.reference["lateral_velocity"][: len(short)], atol=1e-9)
    assert library.time[-1] > 170.0
    # a maneuver with an end of its own takes no duration; nothing is written
    assert main(["simulate", "slow_j_turn_snow", "--duration", "30", "-d", str(tmp_path)]) == 3
    err = capsys.readouterr().err
    assert "'slow_j_turn_snow' has an end of its own" in err and ", ".join(LAPPING) in err
    assert not (tmp_path / "slow_j_turn_snow.csv").exists()
    assert main(["simulate", "all", "--duration", "30", "-d", str(tmp_path)]) == 3
    assert "not 'all'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="has an end of its own"):
        make_drive("lti_step_steer", duration=5.0)
    for bad in (float("nan"), 0.5, True):
        with pytest.raises(ValueError, match="expected a time from 1 to 3600 s"):
            make_drive("race_laps_dry", duration=bad)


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
    assert "nan" not in out  # the first line, before the reference's period is known: ref --
    assert "demo: the log ended, so the daemon stopped" in out
    assert figure.stat().st_size > 10000
    assert main(["demo", "--log", str(tmp_path / "none.log")]) == 3


def test_a_demo_stopped_early_says_so(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    """Stopped 0.5 s into a 4 s log (as Ctrl-C stops it): not "the log ended" (a newcomer's
    Ctrl-C read so)."""
    root = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
    lines = (root / "slow_j_turn_snow.log").read_text().splitlines(keepends=True)
    log = tmp_path / "short.log"
    log.write_text("".join(lines[: 350 * 4]))  # the first 4 s
    real = demo.run_virtual

    def stopped_early(messages: Any, settings: Any, **kwargs: Any) -> Any:
        stop = (0.5, lambda daemon: setattr(daemon, "stop_requested", True))
        return real(messages, settings, actions=[stop], **kwargs)

    monkeypatch.setattr(demo, "run_virtual", stopped_early)
    assert main(["demo", "--log", str(log), "--no-figure"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"demo: stopped before the log ended, after \d+ of its 1400 frames", out), out
    assert "the log ended, so" not in out


def test_demo_line_without_a_reference_reads_dashes() -> None:
    estimate = {demo.LATERAL_VELOCITY.name: 0.0, demo.BODY_SLIP_ANGLE.name: 0.0,
                demo.REAR_SLIP_ANGLE.name: 0.0, demo.ESTIMATE_VALID: 0.0}
    line = demo.live_line(0.04, math.nan, estimate, {}, math.nan)
    assert "u=   -- m/s" in line and "(ref     --, err    --)" in line and "nan" not in line
    line = demo.live_line(0.5, 10.5, estimate, {}, math.radians(-1.5))
    assert "(ref  -1.50, err +1.50)" in line


def test_demo_runs_with_a_short_tail_and_a_short_switch_interval(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """The demo's daemon stops before its inputs go stale at the log's end, and its loop
    thread waits less for the GIL held by the player, capture and live line (an overrun on
    a quiet machine); the interpreter's switch interval is restored after."""
    seen: dict[str, float] = {}
    before = sys.getswitchinterval()

    def fake_run_virtual(messages: object, settings: object, **kwargs: object) -> object:
        seen["tail"] = kwargs["tail"]  # type: ignore[assignment]
        seen["switch"] = sys.getswitchinterval()
        raise RuntimeError("stop here")

    monkeypatch.setattr(demo, "run_virtual", fake_run_virtual)
    assert main(["demo", "--no-figure"]) == EXIT_INTERNAL  # the error is this test's
    assert "RuntimeError: stop here" in capsys.readouterr().err
    assert seen["tail"] == demo.DEMO_TAIL < 0.04 - 0.01  # 4 periods of 10 ms, less one tick
    assert seen["switch"] == min(before, demo.DEMO_SWITCH_INTERVAL)
    assert sys.getswitchinterval() == before


def test_demo_figure_calls_the_reference_what_it_is(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("matplotlib")
    from matplotlib.figure import Figure

    legends: list[list[str]] = []
    save = Figure.savefig

    def savefig(self: Figure, *args: object, **kwargs: object) -> None:
        legends.append([t.get_text() for t in self.axes[0].get_legend().get_texts()])
        save(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Figure, "savefig", savefig)
    t = np.linspace(0.0, 1.0, 11)
    for bundled in (True, False):
        demo._figure(t, np.zeros_like(t), np.zeros_like(t), np.ones_like(t),
                     tmp_path / "demo.png", demo.reference_label(bundled=bundled))
    assert legends[0][0] == "reference (simulator truth)"
    assert legends[1][0] == "reference (the log's REF frames)"
    assert not any("measured" in text for legend in legends for text in legend)


VERBS = ["csv2log", "demo", "estimate", "maneuvers", "section4", "simulate", "log2csv", "replay",
         "score"]


@pytest.mark.parametrize("verb", VERBS)
def test_help_is_plain_with_defaults_every_option_and_exit_codes(
    verb: str, capsys: pytest.CaptureFixture[str]
) -> None:
    import argparse

    from smo_can.cli.main import build_parser

    assert main([verb, "--help"]) == 0
    text = capsys.readouterr().out
    assert "`" not in text  # no reStructuredText markup
    assert "exit codes:" in text and "  2  usage" in text  # (which codes: the test below)
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for action in sub.choices[verb]._actions:
        assert action.help, f"{verb} {action.option_strings or action.dest} has no help line"
        if (action.option_strings and action.default not in (None, False, argparse.SUPPRESS)
                and not isinstance(action.default, list)):
            assert f"(default: {action.default})" in " ".join(text.split()), action.dest


EXITS_OF = {verb: {EXIT_OK, EXIT_USAGE, EXIT_CONFIG} for verb in (
    "section4", "simulate", "estimate", "csv2log", "replay", "log2csv", "score", "tune", "draft")}
"""The codes each verb can return, read from its code (most read a file: 3 when it is bad)."""
EXITS_OF |= {
    "maneuvers": {EXIT_OK, EXIT_USAGE},  # reads no file
    "inspect": {EXIT_OK, EXIT_FINDINGS, EXIT_USAGE, EXIT_CONFIG},  # its findings
    "run": {EXIT_OK, EXIT_USAGE, EXIT_CONFIG, EXIT_BUS},  # the daemon opens a bus
    "demo": {EXIT_OK, EXIT_USAGE, EXIT_CONFIG, EXIT_BUS},
}
EXITS_OF = {verb: codes | {EXIT_INTERNAL} | ({EXIT_INTERRUPTED} if EXIT_BUS not in codes else set())
            for verb, codes in EXITS_OF.items()}  # (a bug: any; Ctrl-C: all but the daemon's)


def listed_exit_codes(help_text: str) -> dict[int, str]:
    """The codes of the "exit codes:" list that ends a --help, with their lines."""
    head, _, section = help_text.rstrip().rpartition("\nexit codes:\n")
    assert head, "no exit codes list"
    lines = section.splitlines()
    found = [re.fullmatch(r"  (\d+)  (.+)", line) for line in lines]
    assert all(found), lines  # the list is the end of the help
    return {int(m.group(1)): m.group(2) for m in found if m}


def test_each_verb_s_help_lists_the_exit_codes_it_can_return(
        capsys: pytest.CaptureFixture[str]) -> None:
    """Not one shared list: tune never returns inspect's 1 nor the daemon's 4."""
    import argparse

    from smo_can.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == set(EXITS_OF)
    for verb, expected in EXITS_OF.items():
        assert main([verb, "--help"]) == 0
        text = capsys.readouterr().out
        assert set(listed_exit_codes(text)) == expected, verb
        assert text.lower().count("exit codes:") == 1, verb  # the list, not a second one
    # the top-level help: every code, with the verbs that return it where not all do
    assert main(["--help"]) == 0
    listed = listed_exit_codes(capsys.readouterr().out)
    assert set(listed) == set().union(*EXITS_OF.values())
    for code, line in listed.items():
        verbs = sorted(verb for verb, codes in EXITS_OF.items() if code in codes)
        named = sorted(verb for verb in EXITS_OF if re.search(rf"\b{verb}\b", line))
        if len(verbs) == len(EXITS_OF):
            assert named == [], line
        elif "all verbs but" in line:
            assert named == sorted(set(EXITS_OF) - set(verbs)), line
        else:
            assert named == verbs, line


def test_no_verb_s_help_shows_markup(capsys: pytest.CaptureFixture[str]) -> None:
    """Every verb (run's too: it began with ``smo-can run``, as a newcomer read it)."""
    import argparse

    from smo_can.cli.main import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for verb in sub.choices:
        with pytest.raises(SystemExit):
            build_parser().parse_args([verb, "--help"])
        assert "`" not in capsys.readouterr().out, verb


def test_defaults_come_from_the_settings_dataclasses(capsys: pytest.CaptureFixture[str]) -> None:
    from smo_can.cli.main import build_parser
    from smo_can.daemon.loop import DaemonSettings

    args = build_parser().parse_args(["replay", "x.log"])
    assert (args.rate, args.estimator, args.channel) == (
        DaemonSettings().rate, DaemonSettings().estimator, DaemonSettings().channel)
    assert main(["--help"]) == 0
    assert "exit codes:" in capsys.readouterr().out
    assert main(["replay"]) == 2  # usage


def test_a_bug_exits_70_with_its_traceback_not_inspect_s_1(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from smo_can.cli.subparsers import maneuvers

    def broken(args: object) -> int:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(maneuvers, "_run", broken)
    assert main(["maneuvers"]) == EXIT_INTERNAL == 70
    err = capsys.readouterr().err
    assert "Traceback" in err and "ZeroDivisionError: a bug" in err
    assert "smo-can maneuvers: internal error" in err


def test_ctrl_c_in_a_batch_verb_is_exit_130_without_a_traceback(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """Ctrl-C during a replay printed a KeyboardInterrupt traceback (the temporary outputs
    were removed already); it is one line and the shell's 130."""
    from smo_can.cli.subparsers import replay

    def interrupted(*_: object, **__: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(replay, "replay_one", interrupted)
    bundled = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
    assert main(["replay", str(bundled / "slow_j_turn_snow.log")]) == EXIT_INTERRUPTED == 130
    err = capsys.readouterr().err
    assert err == "smo-can replay: interrupted\n"


def test_a_negative_seed_is_a_usage_error(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """A probe: simulate --seed -5 was an internal error (numpy takes no negative seed)."""
    assert main(["simulate", "step_steer", "--seed", "-5", "-d", str(tmp_path)]) == 2
    assert "argument --seed: '-5': expected a whole number >= 0" in capsys.readouterr().err
