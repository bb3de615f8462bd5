"""The tools' tables: chattering.py's default layers, bench_replay.py's goal line, the
header line of the Markdown pages the benchmarks write."""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import load_tool
from smo_can.estimation.vehicle import ObserverTuning
from smo_can.testing import scripts


def test_chattering_default_layers_include_the_default_boundary_layer() -> None:
    chattering = load_tool("chattering")
    layers = chattering.default_layers()
    assert ObserverTuning().boundary_layer in layers and 0.0 in layers
    assert layers == sorted(layers)


def test_bench_replay_prints_its_goal_and_verdict() -> None:
    bench = load_tool("bench_replay")
    assert bench.goal_line(25_000.0, 1.1).endswith("met (25,000 ticks/s, 1.10x)")
    assert "NOT met" in bench.goal_line(19_000.0, 1.1)
    assert "NOT met" in bench.goal_line(25_000.0, 0.9)
    assert "goal: replay >= 20,000 ticks/s" in bench.goal_line(1.0, 1.0)


def test_bench_replay_rewrites_only_its_own_builds_section(tmp_path: Path) -> None:
    bench = load_tool("bench_replay")
    page = tmp_path / "replay_speed.md"
    row = ["| log | replay, no output | 1 | 2 | 3x | 1.10x | met |"]
    bench.write_section(page, "pure Python", bench.markdown_section("pure Python", "c1", row, None))
    bench.write_section(page, "compiled", bench.markdown_section("compiled", "c2", row, "t 1"))
    bench.write_section(page, "pure Python", bench.markdown_section("pure Python", "c3", [], None))
    text = page.read_text(encoding="utf-8")
    assert text.startswith("# Replay speed")
    assert "`c1`" not in text and text.count("`c3`") == 1 and text.count("`c2`") == 1
    assert text.index("## pure Python") < text.index("## compiled")  # each stays in its place
    assert text.count(bench.TABLE_HEAD) == 2 and text.count("| log | replay") == 1
    assert "t 1." in text


@pytest.mark.parametrize("layers", ["0,0.03"])
def test_chattering_runs_on_given_layers(layers: str, capsys: pytest.CaptureFixture[str],
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    chattering = load_tool("chattering")
    monkeypatch.setattr(chattering, "DRIVES", ("lti_slalom_and_turn",))
    chattering.main(["--layers", layers])
    out = capsys.readouterr().out
    assert out.count("lti_slalom_and_turn") == 2 and "(default)" in out


def test_written_by_names_the_command_and_the_commit(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(scripts, "current_commit", lambda: "abc1234")
    assert scripts.written_by("python tools/x.py --seed 3") == \
        "Written by `python tools/x.py --seed 3` at commit abc1234."


def test_accuracy_benchmark_writes_its_table_with_the_command(tmp_path: Path) -> None:
    accuracy = load_tool("accuracy_benchmark")
    page = tmp_path / "page.md"  # not -o's accuracy.md
    argv = ["--only", "lti_step_steer", "--no-figures", "--jobs", "1", "-o", str(tmp_path),
            "--markdown", str(page)]
    assert accuracy.main(argv) == 0
    lines = page.read_text(encoding="utf-8").splitlines()
    assert lines[0] == "# Accuracy on the simulated drives"
    assert lines[2].startswith("Written by `python tools/accuracy_benchmark.py --only "
                               f"lti_step_steer --no-figures --jobs 1 -o {tmp_path} --markdown "
                               f"{page}` at commit ")
    assert sum(line.startswith("| lti_step_steer |") for line in lines) == 4  # the estimators
    page.write_text(page.read_text(encoding="utf-8") + f"{accuracy.KEEP_BELOW}\n## By hand\n",
                    encoding="utf-8")
    assert accuracy.main(argv) == 0  # rewritten: the table anew, what follows the line kept
    text = page.read_text(encoding="utf-8")
    assert text.startswith("# Accuracy on the simulated drives\n")
    assert text.endswith(f"|\n\n{accuracy.KEEP_BELOW}\n## By hand\n") and text.count("## By hand") == 1


def test_accuracy_figures_call_a_simulated_reference_the_simulator_s_truth() -> None:
    accuracy = load_tool("accuracy_benchmark")
    assert "measured" not in accuracy.reference_label(simulated=True)
    assert "measured" in accuracy.reference_label(simulated=False)
