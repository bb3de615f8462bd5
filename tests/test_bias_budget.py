"""tools/bias_budget.py: the SMO with the true bias in place of its learned one."""

from __future__ import annotations

from types import ModuleType

import numpy as np
import pytest

from conftest import drive, load_tool, score
from smo_can.scoring.evaluate import run_estimator, score_mask
from smo_can.sim.maneuvers import vehicle_config_for


@pytest.fixture(scope="module")
def budget_tool() -> ModuleType:
    return load_tool("bias_budget")


def test_the_true_bias_is_what_the_observer_uses_and_reports(budget_tool: ModuleType) -> None:
    d = drive("slow_j_turn_snow")
    truth = d.extra["true_lateral_acceleration_bias"]
    estimator = budget_tool.with_true_bias(vehicle_config_for("slow_j_turn_snow"), truth)
    trace = run_estimator(estimator, d)
    mask = score_mask(d, trace)
    assert mask.mean() > 0.8
    # the reported bias is the bank estimator's plus the residual correction, which is off
    np.testing.assert_allclose(trace.columns["lateral_acceleration_bias"][mask], truth[mask],
                               rtol=0.0, atol=1e-12)


def test_after_a_standstill_the_true_bias_counts_the_learned_yaw_rate_offset(
    budget_tool: ModuleType,
) -> None:
    """The observer takes the yaw-rate offset it learned at the stop out of r_m before the
    bias: the bias it needs is the true one of a_y - u r_m plus u times that offset."""
    d = drive("standstill_drive_off_stop")
    truth = d.extra["true_lateral_acceleration_bias"]
    estimator = budget_tool.with_true_bias(vehicle_config_for("standstill_drive_off_stop"),
                                           truth)
    trace = run_estimator(estimator, d, probes=budget_tool.probes(estimator))
    reported = trace.columns["lateral_acceleration_bias"]
    offset = trace.probed["yaw_rate_offset"]
    assert np.max(np.abs(offset)) > 1e-3  # it did learn one (the drive's 0.15 deg/s)
    moving = d.vehicle_speed > 5.0
    np.testing.assert_allclose(reported[moving], (truth + d.vehicle_speed * offset)[moving],
                               rtol=0.0, atol=1e-12)


def test_the_slow_j_turns_error_is_mostly_its_bias_estimates(budget_tool: ModuleType) -> None:
    """Seed 4, the library's worst of seeds 1-6: 0.71 / 2.67 deg with the bias the SMO
    learns (0.015 m/s^2 low, as the mean of its quasi-steady rows is: 0.0125), 0.20 / 0.72
    with the true one."""
    row = budget_tool.budget(("slow_j_turn_snow", 4))
    assert row.true_rms <= 0.30 and row.true_peak <= 1.0, row
    assert row.learned_rms > row.true_rms + 0.2, row
    assert abs(row.quasi_steady_mean_error) < 0.03 and row.quasi_steady_seconds > 3.0, row


def test_the_learned_row_is_the_accuracy_tables(budget_tool: ModuleType) -> None:
    row = budget_tool.budget(("slow_j_turn_snow", 1))
    table = score("slow_j_turn_snow", "smo")
    assert (row.learned_rms, row.learned_peak) == (table.rear_slip_rms_deg,
                                                   table.rear_slip_peak_deg)


def test_unknown_drives_and_bad_seeds_are_refused_by_name(
    budget_tool: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exit_info:
        budget_tool.main(["--drives", "slow_j_turn_snow,no_such_drive"])
    assert exit_info.value.code == 2
    assert "unknown drive(s) no_such_drive" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        budget_tool.main(["--seeds", "1,two"])
    assert exit_info.value.code == 2
    assert "--seeds must be comma-separated integers, got '1,two'" in capsys.readouterr().err


def test_it_prints_one_line_per_drive_and_seed(
    budget_tool: ModuleType, capsys: pytest.CaptureFixture[str]
) -> None:
    assert budget_tool.main(["--drives", "bank_straight", "--seeds", "1,2", "--jobs", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines[2:]] == ["bank_straight:1", "bank_straight:2"]
