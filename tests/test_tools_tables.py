"""The tools' tables: chattering.py's default layers, bench_replay.py's goal line."""

from __future__ import annotations

import pytest

from conftest import load_tool
from smo_can.estimation.vehicle import ObserverTuning


def test_chattering_default_layers_include_the_default_boundary_layer() -> None:
    chattering = load_tool("chattering")
    layers = chattering.default_layers()
    assert ObserverTuning().boundary_layer in layers and 0.0 in layers
    assert layers == sorted(layers)


def test_bench_replay_prints_its_goal_and_verdict() -> None:
    bench = load_tool("bench_replay")
    assert bench.goal_line(25_000.0, 0.4).endswith("met (25,000 ticks/s, 0.40x)")
    assert "NOT met" in bench.goal_line(19_000.0, 0.4)
    assert "NOT met" in bench.goal_line(25_000.0, 0.2)
    assert "goal: replay >= 20,000 ticks/s" in bench.goal_line(1.0, 1.0)


@pytest.mark.parametrize("layers", ["0,0.03"])
def test_chattering_runs_on_given_layers(layers: str, capsys: pytest.CaptureFixture[str],
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    chattering = load_tool("chattering")
    monkeypatch.setattr(chattering, "DRIVES", ("lti_slalom_and_turn",))
    chattering.main(["--layers", layers])
    out = capsys.readouterr().out
    assert out.count("lti_slalom_and_turn") == 2 and "(default)" in out
