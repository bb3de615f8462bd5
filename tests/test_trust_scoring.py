"""Scoring of the trust outputs (slip angle bounds, road friction) on synthetic traces with
known answers, and the simulator's friction truth."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from conftest import drive, load_tool
from smo_can.estimation.records import Estimate, SensorSample
from smo_can.io.drive_csv import Drive
from smo_can.io.estimate_csv import TRACE_COLUMNS, EstimateTrace
from smo_can.scoring.evaluate import OPTIONAL_COLUMNS, run_estimator, score_trace
from smo_can.scoring.trust import (
    NON_VACUITY_OFFSET,
    BoundScore,
    FrictionScore,
    TrustScore,
    bound_score,
    check_goals,
    friction_score,
    pooled_coverage,
    score_trust,
)
from smo_can.sim.drivers import OpenLoopDriver
from smo_can.sim.maneuvers import PERFORMANCE_TIRE, constant
from smo_can.sim.simulate import Scenario, simulate
from smo_can.sim.vehicle_model import Outputs, SimVehicleParameters, VehicleModel, VehicleState

DEG = math.radians(1.0)


def _bounded(n: int, sigma: float, width: float, seed: int = 7) -> tuple[np.ndarray, ...]:
    """(estimate, bound, reference, scored) with Gaussian errors of sigma and a fixed bound."""
    rng = np.random.default_rng(seed)
    reference = np.radians(5.0) * np.sin(np.linspace(0.0, 20.0, n))
    estimate = reference + sigma * rng.standard_normal(n)
    return estimate, np.full(n, width), reference, np.ones(n, dtype=bool)


def test_a_bound_at_1_96_sigma_covers_95_percent_of_gaussian_errors() -> None:
    sigma = 0.5 * DEG
    estimate, bound, reference, scored = _bounded(40_000, sigma, 1.96 * sigma)
    score = bound_score(estimate, bound, reference, scored)
    assert score.samples == 40_000 and score.unbounded == 0
    assert 0.945 < score.coverage < 0.955
    assert score.covered == round(score.coverage * score.samples)
    assert score.mean_bound == pytest.approx(1.96 * sigma)
    assert score.rms_error == pytest.approx(sigma, rel=0.01)
    assert score.non_vacuity == pytest.approx(1.96 * sigma / (2.5 * sigma + 0.15 * DEG),
                                              rel=0.01)
    # a bound of 1 sigma covers ~68%, one of 3 sigma ~99.7%
    assert 0.67 < bound_score(estimate, bound / 1.96, reference, scored).coverage < 0.69
    assert bound_score(estimate, bound * 3 / 1.96, reference, scored).coverage > 0.996


def test_a_vacuous_bound_covers_everything_and_fails_non_vacuity() -> None:
    sigma = 0.2 * DEG
    estimate, _, reference, scored = _bounded(2_000, sigma, 0.0)
    wide = bound_score(estimate, np.full(2_000, 5.0 * DEG), reference, scored)
    assert wide.coverage == 1.0
    assert wide.non_vacuity > 5.0
    # the limit: mean bound = 2.5 rms + 0.15 deg is a ratio of exactly 1
    limit = 2.5 * float(np.sqrt(np.mean((estimate - reference) ** 2))) + NON_VACUITY_OFFSET
    exact = bound_score(estimate, np.full(2_000, limit), reference, scored)
    assert exact.non_vacuity == pytest.approx(1.0)


def test_a_nan_bound_on_a_valid_sample_is_not_covered_and_counted() -> None:
    estimate = np.zeros(6)
    reference = np.array([0.0, 0.01, 0.0, 0.05, 0.0, np.nan])
    bound = np.array([0.02, 0.01, np.nan, 0.02, np.nan, 0.02])
    scored = np.array([True, True, True, True, False, True])
    score = bound_score(estimate, bound, reference, scored)
    # row 4 is not scored (invalid), row 5 has no reference; row 1's error equals its bound
    assert score.samples == 4
    assert score.covered == 2  # rows 0 and 1; row 2 has no bound, row 3 is outside
    assert score.unbounded == 1
    assert score.coverage == 0.5
    assert score.mean_bound == pytest.approx((0.02 + 0.01 + 0.02) / 3)
    assert score.rms_error == pytest.approx(math.sqrt((0.01**2 + 0.05**2) / 4))


def test_no_scored_sample_gives_nan_not_an_error() -> None:
    score = bound_score(np.zeros(3), np.zeros(3), np.full(3, np.nan), np.ones(3, dtype=bool))
    assert score.samples == 0 and math.isnan(score.coverage) and math.isnan(score.non_vacuity)


def test_friction_share_and_median_on_a_constructed_case() -> None:
    n = 20
    slip = np.zeros(n)
    slip[:10] = np.radians(np.array([5.0, -6.0, 4.5, -8.0, 10.0, 12.0, -4.1, 7.0, 9.0, 15.0]))
    slip[10] = np.radians(3.9)  # not beyond 4 deg
    truth = np.full(n, 0.35)
    estimate = np.full(n, np.nan)
    estimate[:6] = 0.35 + np.array([0.01, -0.02, 0.03, -0.04, 0.05, 0.20])  # 6 of 10 given
    estimate[10:13] = 0.5  # given outside the sliding samples: counts only overall
    scored = np.ones(n, dtype=bool)
    scored[19] = False
    utilization = np.full(n, 0.8)
    true_utilization = np.full(n, 0.75)
    true_utilization[0] = np.nan
    f = friction_score(estimate, truth, slip, scored, utilization, true_utilization)
    assert (f.samples, f.given) == (10, 6)
    assert f.given_share == pytest.approx(0.6)
    assert f.median_error == pytest.approx(0.035)  # median of 0.01 .. 0.05, 0.20
    assert f.overall_given_share == pytest.approx(9 / 19)
    assert f.median_true == pytest.approx(0.35)
    assert f.utilization_samples == 18
    assert f.utilization_median_error == pytest.approx(0.05)
    # an invalid sample does not count even when sliding
    scored[:3] = False
    assert friction_score(estimate, truth, slip, scored).samples == 7
    # without truth nothing is scored but the overall share
    none = friction_score(estimate, None, slip, np.ones(n, dtype=bool))
    assert none.samples == 0 and math.isnan(none.given_share) and none.overall_given_share == 0.45


def _synthetic(n: int = 1_000) -> tuple[Drive, EstimateTrace]:
    time = 0.01 * np.arange(n)
    slip = np.radians(8.0) * np.sin(time)
    speed = np.full(n, 20.0)
    speed[:100] = 3.0  # below the scoring speed
    zeros = np.zeros(n)
    d = Drive(time, zeros, zeros, zeros, zeros, speed,
              reference={"rear_slip_angle": slip, "body_slip_angle": 0.5 * slip},
              extra={"true_road_friction": np.full(n, 0.3),
                     "true_friction_utilization": np.full(n, 0.9)},
              name="synthetic")
    columns = {name: np.full(n, np.nan if name in OPTIONAL_COLUMNS else 0.0)
               for name in TRACE_COLUMNS}
    columns["rear_slip_angle"] = slip + np.where(np.arange(n) % 10 == 0, 2.0, 0.5) * DEG
    columns["rear_slip_angle_bound"] = np.full(n, 1.0 * DEG)  # misses every 10th row
    columns["body_slip_angle"] = 0.5 * slip
    columns["body_slip_angle_bound"] = np.where(np.arange(n) < 500, 0.1 * DEG, np.nan)
    columns["road_friction"] = np.where(np.abs(slip) > np.radians(4.0), 0.32, np.nan)
    columns["friction_utilization"] = np.full(n, 0.8)
    valid = np.ones(n)
    valid[-100:] = 0.0
    return d, EstimateTrace(time, columns, valid)


def test_score_trust_scores_valid_rows_at_speed_against_the_drive() -> None:
    d, t = _synthetic()
    s = score_trust(d, t)
    assert s.drive == "synthetic"
    assert s.rear.samples == s.body.samples == 800
    assert s.rear.coverage == pytest.approx(0.9)
    assert s.rear.unbounded == 0
    assert s.body.coverage == pytest.approx(400 / 800) and s.body.unbounded == 400
    assert s.friction.given_share == 1.0 and s.friction.median_error == pytest.approx(0.02)
    assert s.friction.utilization_median_error == pytest.approx(0.1)
    assert s.low_mu
    # the accuracy score still counts the trace as finite with NaN trust columns
    assert score_trace(d, t, "x").finite


def _score(name: str, samples: int, covered: int, ratio: float = 0.8, *, mu: float = 1.0,
           sliding: int = 0, given: float = math.nan, error: float = math.nan) -> TrustScore:
    rear = BoundScore(samples, covered, 0, covered / samples, 0.01, 0.005, ratio)
    friction = FrictionScore(sliding, round(sliding * given) if sliding else 0, given, error,
                             0.5, mu, 0, math.nan)
    return TrustScore(name, rear, rear, friction)


def test_pooled_coverage_weighs_drives_by_their_samples() -> None:
    scores = [_score("a", 100, 50), _score("b", 900, 890)]
    pooled = pooled_coverage(scores)
    assert (pooled.samples, pooled.covered) == (1000, 940)
    assert pooled.coverage == pytest.approx(0.94)  # not the mean of 0.5 and 0.989
    assert math.isnan(pooled_coverage([]).coverage)


def test_goals_pass_and_fail_where_they_should() -> None:
    good = [_score("dry", 1000, 950),
            _score("snow", 1000, 960, mu=0.35, sliding=300, given=0.7, error=0.05)]
    assert [g.passed for g in check_goals(good)] == [True, True, True, True]
    # over-covering (a vacuous bound) fails the coverage goal too
    assert check_goals([_score("dry", 1000, 999)])[0].passed is False
    bad = [_score("dry", 1000, 950, ratio=1.2),
           _score("snow", 1000, 960, mu=0.35, sliding=300, given=0.4, error=0.15)]
    results = check_goals(bad)
    assert [g.passed for g in results] == [True, False, False, False]
    assert "dry" in results[1].detail and "snow" in results[2].detail
    # no low-mu drive: the friction goals are not applicable
    assert [g.passed for g in check_goals([_score("dry", 1000, 950)])][2:] == [None, None]
    # a NaN ratio (no bound at all) fails
    assert check_goals([_score("dry", 1000, 0, ratio=math.nan)])[1].passed is False


class _Fixed:
    """An estimator whose every estimate carries given trust values."""

    name = "fixed"

    def step(self, sample: SensorSample, dt: float) -> Estimate:
        return Estimate(0.0, 0.0, 0.0, 0.01, 0.0, 1e5, 1e5, 0.0, 0.0, 0.0, True,
                        rear_slip_angle_bound=0.02, body_slip_angle_bound=0.03,
                        road_friction=0.4, friction_utilization=0.6)

    def reset(self) -> None:
        pass


def test_run_estimator_puts_the_trust_outputs_in_the_trace() -> None:
    d, _ = _synthetic(50)
    t = run_estimator(_Fixed(), d)
    for name, value in (("rear_slip_angle_bound", 0.02), ("body_slip_angle_bound", 0.03),
                        ("road_friction", 0.4), ("friction_utilization", 0.6),
                        ("rear_slip_angle", 0.01)):
        np.testing.assert_array_equal(t.columns[name], np.full(50, value))


def test_true_road_friction_is_mu_times_the_tire_grip() -> None:
    vehicle = SimVehicleParameters(front_tire=PERFORMANCE_TIRE, rear_tire=PERFORMANCE_TIRE)
    mu = lambda t: 0.5 if t < 1.0 else 0.8  # noqa: E731
    d = simulate(Scenario("grip", 2.0, lambda p: OpenLoopDriver(p, constant(20.0),
                                                                 constant(math.radians(20.0))),
                          20.0, mu=mu, vehicle=vehicle))
    np.testing.assert_allclose(d.extra["true_road_friction"], d.extra["mu"] * 1.35)
    assert set(np.round(d.extra["true_road_friction"], 9)) == {0.675, 1.08}
    for name in ("true_friction_utilization", "true_lateral_friction_utilization"):
        assert np.all((d.extra[name] >= 0.0) & (d.extra[name] <= 1.0))


def test_the_outputs_carry_each_axles_tire_friction_limits() -> None:
    p = SimVehicleParameters()
    model = VehicleModel(p)
    state = VehicleState(u=20.0, r=0.2, ay=4.0).as_list()
    out = Outputs()
    model.derivative(state, 0.03, 0.0, 1500.0, 0.6, 0.0, out)
    loads = model._loads(0.0, 4.0, 0.0)
    # braking: the tires' force in the road plane exceeds their lateral force
    assert out.front_axle_total_force > abs(out.front_axle_force) + 100.0
    assert out.rear_axle_total_force > abs(out.rear_axle_force) + 100.0
    assert out.front_axle_peak_force == pytest.approx(
        p.front_tire.peak_force(loads[0], 0.6) + p.front_tire.peak_force(loads[1], 0.6))
    assert out.rear_axle_peak_force == pytest.approx(
        p.rear_tire.peak_force(loads[2], 0.6) + p.rear_tire.peak_force(loads[3], 0.6))
    # about mu x the axle's weight (load sensitivity aside)
    front, rear = p.static_axle_loads()
    assert out.front_axle_peak_force == pytest.approx(0.6 * front, rel=0.05)
    assert out.rear_axle_peak_force == pytest.approx(0.6 * rear, rel=0.05)


def test_friction_utilization_nears_one_in_the_slide_on_snow() -> None:
    d = drive("slow_j_turn_snow")
    np.testing.assert_array_equal(d.extra["true_road_friction"], np.full(len(d), 0.35))
    utilization = d.extra["true_friction_utilization"]
    lateral = d.extra["true_lateral_friction_utilization"]
    for share in (utilization, lateral):
        assert float(np.min(share)) >= 0.0 and float(np.max(share)) <= 1.05
        slide = (d.time > 11.0) & (d.time < 13.0)
        assert float(np.max(share[slide])) > 0.9
        assert float(np.mean(share[slide])) > 0.85
    # straight driving before the turn: no lateral force, the drive force that holds the
    # speed against drag and rolling resistance uses ~0.1 of the rear tires' friction
    straight = d.time < 2.5
    assert float(np.max(lateral[straight])) < 0.01
    p = SimVehicleParameters()
    u = 10.5
    resistance = p.drag_coefficient * u * u + p.rolling_resistance * p.mass * 9.81
    rear_limit = 2.0 * p.rear_tire.peak_force(0.5 * p.static_axle_loads()[1], 0.35)
    np.testing.assert_allclose(utilization[straight], resistance / rear_limit, rtol=0.02)
    # the friction circle counts the brake force too: braking in the slide (from 13 s) uses
    # nearly all of it while the lateral share falls
    assert np.all(utilization >= lateral - 1e-12)
    braking = (d.time > 13.5) & (d.time < 15.0)
    assert float(np.mean(utilization[braking])) > 0.9
    assert float(np.mean(lateral[braking])) < float(np.mean(utilization[braking])) - 0.1




def test_the_benchmark_prints_a_line_per_drive_and_marks_the_goals() -> None:
    bench = load_tool("trust_benchmark")
    scores = [_score("dry", 1000, 950),
              _score("snow", 1000, 960, mu=0.35, sliding=300, given=0.4, error=0.05)]
    text = bench.table(scores)
    assert "\ndry " in text and "\nsnow " in text
    lines = bench.goal_lines(check_goals(scores))
    assert lines[0].strip().startswith("PASS") and lines[2].strip().startswith("FAIL")
    safe = bench._json_safe(dataclasses.asdict(scores[0]))
    assert safe["friction"]["median_error"] is None
