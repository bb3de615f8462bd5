"""Estimator state: snapshot / restore continue bit for bit; the learned part and its file."""

import dataclasses
import json
import math
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import pytest

from conftest import drive as library_drive
from conftest import same_state
from smo_can.estimation.bank import BankBiasEstimator
from smo_can.estimation.base import EstimatorBase
from smo_can.estimation.plausibility import InputPlausibility
from smo_can.estimation.records import Estimate, SensorSample
from smo_can.estimation.registry import ESTIMATORS
from smo_can.estimation.sensor_watch import SensorWatch
from smo_can.estimation.sensor_watch import _Unchanged as Unchanged
from smo_can.estimation.state import (
    STATE_VERSION,
    EstimatorState,
    LearnedState,
    SlidingModeState,
    StateFileMissing,
    StateRejected,
    tuning_fingerprint,
    vehicle_fingerprint,
)
from smo_can.estimation.trust import TrustEstimator
from smo_can.estimation.vehicle import VehicleConfig
from smo_can.estimation.yaw_drift import YawRateDriftCheck
from smo_can.estimation.yaw_offset import YawRateOffsetEstimator
from smo_can.io.drive_csv import Drive
from smo_can.io.state_file import MAXIMUM_FILE_SIZE, load_state_file, write_state_file
from smo_can.sim.faults import with_dropout, with_spike
from smo_can.sim.maneuvers import vehicle_config_for

LANE_CHANGE = "wide_lane_change_low_mu"


def make(name: str, config: VehicleConfig) -> EstimatorBase:
    estimator = ESTIMATORS[name](config)
    assert isinstance(estimator, EstimatorBase)
    return estimator


def bits(estimate: Estimate) -> tuple[object, ...]:
    """The estimate bit for bit (float.hex tells -0.0 from 0.0 and keeps NaN)."""
    return tuple(v.hex() if isinstance(v, float) else v for v in estimate)


def contents(value: object) -> object:
    """Everything an object holds, recursively, floats bit for bit (for state comparison)."""
    if isinstance(value, float):
        return value.hex()
    if isinstance(value, EstimatorBase):
        names = {name for cls in type(value).__mro__ for name in getattr(cls, "__slots__", ())}
        names.update(getattr(value, "__dict__", {}))
        return tuple((k, contents(getattr(value, k))) for k in sorted(names))
    if isinstance(value, BankBiasEstimator | InputPlausibility | TrustEstimator
                  | YawRateOffsetEstimator | SensorWatch | Unchanged | YawRateDriftCheck):
        return tuple((k, contents(getattr(value, k))) for k in sorted(type(value).__slots__))
    if isinstance(value, list | tuple | deque):
        return tuple(contents(v) for v in value)
    if isinstance(value, dict):
        return tuple((k, contents(v)) for k, v in value.items())
    if dataclasses.is_dataclass(value) and not isinstance(value, type) and not isinstance(
            value, VehicleConfig):
        return (type(value).__name__, contents(dataclasses.astuple(value)))
    return value  # configuration (compared by ==), None, bool, int, str


def rows(drive: Drive) -> list[tuple[float, object]]:
    out: list[tuple[float, object]] = []
    previous: float | None = None
    for t, sample in drive.samples():
        out.append((0.01 if previous is None else t - previous, sample))
        previous = t
    return out


def run(estimator: EstimatorBase, steps: list[tuple[float, object]]) -> list[tuple[object, ...]]:
    return [bits(estimator.step(sample, dt)) for dt, sample in steps]  # type: ignore[arg-type]


def _lane_change() -> tuple[Drive, float]:
    return library_drive(LANE_CHANGE), 3.5


def _lane_change_20hz() -> tuple[Drive, float]:  # substeps along the inputs' ramp
    d = library_drive(LANE_CHANGE)
    return d.rows(slice(None, None, 5)), 3.5


def _spike_and_dropout() -> tuple[Drive, float]:  # held inputs, time away, gap recovery
    d = with_dropout(library_drive(LANE_CHANGE), 3.0, 0.3)
    return with_spike(d, "vehicle_speed", 3.45, 0.1, 90.0), 3.5


def _bank() -> tuple[Drive, float]:  # quasi-steady: the bank estimator's delay line is full
    return library_drive("bank_straight"), 6.0


def _dry_slalom() -> tuple[Drive, float]:  # the dry road's memory is between 0 and 1
    return library_drive("slalom_bank_ramp_dry"), 7.05


def _standstill() -> tuple[Drive, float]:  # the yaw-rate offset is being learned
    return library_drive("standstill_drive_off_stop"), 1.5


DRIVES: dict[str, Callable[[], tuple[Drive, float]]] = {
    "lane change": _lane_change, "lane change at 20 Hz": _lane_change_20hz,
    "spike and dropout": _spike_and_dropout, "bank": _bank, "dry slalom": _dry_slalom,
    "standstill": _standstill,
}


def _default(config: VehicleConfig) -> VehicleConfig:
    return config


def _paper_mode(config: VehicleConfig) -> VehicleConfig:
    return dataclasses.replace(config, observer=dataclasses.replace(config.observer,
                                                                    saturating_tires=False))


def _mounting(config: VehicleConfig) -> VehicleConfig:  # roll pick-up and lever arm filters
    return dataclasses.replace(config, vehicle=dataclasses.replace(
        config.vehicle, roll_gradient=0.007, accelerometer_x=0.5))


CONFIGS: dict[str, Callable[[VehicleConfig], VehicleConfig]] = {
    "default": _default, "paper mode": _paper_mode, "mounting": _mounting}


CASES = [(drive_name, "default") for drive_name in DRIVES] + [
    (drive_name, variant) for drive_name in ("lane change", "lane change at 20 Hz")
    for variant in CONFIGS if variant != "default"]


@pytest.mark.parametrize(("drive_name", "variant"), CASES)
@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_a_restored_estimator_continues_bit_for_bit(name: str, drive_name: str,
                                                    variant: str) -> None:
    d, split = DRIVES[drive_name]()
    config = CONFIGS[variant](vehicle_config_for(LANE_CHANGE))
    steps = rows(d)
    half = int((d.time < split).sum())
    original = make(name, config)
    run(original, steps[:half])
    restored = make(name, config)
    restored.restore(original.snapshot())
    assert contents(restored) == contents(original)  # nothing forgotten
    assert run(restored, steps[half:]) == run(original, steps[half:])
    if drive_name == "spike and dropout":  # the split is inside the held-values window
        assert original.plausibility.counts["vehicle_speed"] > 0
    if drive_name == "bank":
        assert original.bank.bias != 0.0


def test_the_split_states_are_the_interesting_ones() -> None:
    """The parametrized splits fall where the state is hardest to carry."""
    config = vehicle_config_for(LANE_CHANGE)
    for drive_name, check in (
        ("spike and dropout", lambda e: e.plausibility._away[4] > 0.0 and e._recovering > 0.0),
        ("bank", lambda e: len(e.bank._pending) > 0 and e.bank.learning),
        ("lane change at 20 Hz", lambda e: e._previous_sample is not None),
        ("dry slalom", lambda e: 0.0 < e._dry_road < 1.0),
        ("standstill", lambda e: e.yaw_offset._released_time > 0.0 and len(e.yaw_offset._trail) > 0
         and e.yaw_offset._trusted and not e.yaw_offset._committed),
    ):
        d, split = DRIVES[drive_name]()
        estimator = make("smo", config)
        steps = rows(d)
        run(estimator, steps[:int((d.time < split).sum())])
        assert check(estimator), drive_name


def test_the_state_record_is_frozen_versioned_and_names_its_estimator_and_vehicle() -> None:
    config = vehicle_config_for(LANE_CHANGE)
    estimator = make("smo", config)
    steps = rows(library_drive(LANE_CHANGE))
    run(estimator, steps[:300])
    state = estimator.snapshot()
    assert isinstance(state, EstimatorState) and isinstance(state.own, SlidingModeState)
    assert state.version == STATE_VERSION and state.estimator == "smo"
    assert state.vehicle == vehicle_fingerprint(config.vehicle)
    assert state.vehicle_name == config.name and state.tuning == tuning_fingerprint(config)
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.lateral_velocity = 0.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.bank.bias = 0.0  # type: ignore[misc]
    assert isinstance(state.bank.pending, tuple) and isinstance(state.plausibility.away, tuple)
    again = estimator.snapshot()
    run(estimator, steps[300:400])
    assert same_state(state, again)  # a snapshot shares nothing mutable
    assert not same_state(again, estimator.snapshot())
    fw = make("fw", config).snapshot()
    assert fw.own is not None and fw.own.model.estimator == "linear"  # type: ignore[union-attr]


def test_restore_refuses_another_estimator_vehicle_or_version() -> None:
    config = vehicle_config_for(LANE_CHANGE)
    state = make("smo", config).snapshot()
    with pytest.raises(StateRejected, match="'smo' estimator, this one is 'fw'"):
        make("fw", config).restore(state)
    other = dataclasses.replace(config, vehicle=dataclasses.replace(config.vehicle,
                                                                    mass=config.vehicle.mass + 1))
    with pytest.raises(StateRejected, match="another vehicle"):
        make("smo", other).restore(state)
    with pytest.raises(StateRejected, match="version 2, expected 1"):
        make("smo", config).restore(dataclasses.replace(state, version=2))
    renamed = dataclasses.replace(config, name="renamed")  # the name is no part of the car
    make("smo", renamed).restore(state)


def test_restore_into_another_tuning_keeps_the_state_and_clamps_the_learned_values() -> None:
    config = vehicle_config_for(LANE_CHANGE)
    original = make("smo", config)
    run(original, rows(library_drive(LANE_CHANGE))[:400])
    before = original.snapshot()
    assert before.own is not None and isinstance(before.own, SlidingModeState)
    assert before.own.rear_friction < 0.3 and before.own.front_stiffness_factor < 0.995
    tuned = dataclasses.replace(
        config, observer=dataclasses.replace(config.observer, minimum_friction=0.3),
        stiffness_bounds=dataclasses.replace(config.stiffness_bounds, linear_min_fraction=0.995))
    restored = make("smo", tuned)
    restored.restore(before)
    after = restored.snapshot()
    assert isinstance(after.own, SlidingModeState)
    assert after.own.rear_friction == 0.3 and after.own.front_stiffness_factor == 0.995
    assert after.own.rear_stiffness_factor == max(0.995, before.own.rear_stiffness_factor)
    unclamped = dataclasses.replace(after, tuning=before.tuning, own=dataclasses.replace(
        after.own, front_friction=before.own.front_friction,
        rear_friction=before.own.rear_friction,
        front_stiffness_factor=before.own.front_stiffness_factor,
        rear_stiffness_factor=before.own.rear_stiffness_factor))
    assert same_state(unclamped, before)  # everything else carried as it was


@pytest.mark.parametrize("name", list(ESTIMATORS))
def test_the_learned_part_names_the_parameters_and_round_trips_through_a_file(
    name: str, tmp_path: Path
) -> None:
    config = vehicle_config_for(LANE_CHANGE)
    original = make(name, config)
    run(original, rows(library_drive(LANE_CHANGE))[:500])
    learned = original.learned()
    expected_names = ["bank_bias", "yaw_rate_offset"]
    if name == "smo":
        expected_names += ["residual_bias", "accelerometer_gain_error", "front_friction",
                           "rear_friction", "front_stiffness_factor", "rear_stiffness_factor"]
    assert [n for n, _ in learned.values] == expected_names
    assert set(original.learned_bounds()) == set(expected_names)
    path = tmp_path / "state.json"
    write_state_file(path, learned, time.time(), durable=True)
    assert not (tmp_path / "state.json.tmp").exists()
    fresh = make(name, config)
    loaded, age = load_state_file(path, fresh.learned(), fresh.learned_bounds(), now=time.time())
    assert 0.0 <= age < 60.0 and loaded.values == learned.values  # floats exactly
    fresh.restore_learned(loaded)
    assert fresh.learned().values == learned.values
    assert fresh.bank.bias == original.bank.bias
    if name == "smo":  # the reported stiffness before the first step: the learned linear one
        estimate = fresh.step(next(iter(library_drive(LANE_CHANGE).samples()))[1], float("nan"))
        assert estimate.front_cornering_stiffness == (
            learned.as_dict()["front_stiffness_factor"] * config.vehicle.front_cornering_stiffness)


def test_the_paper_mode_learns_the_free_stiffnesses() -> None:
    config = _paper_mode(vehicle_config_for(LANE_CHANGE))
    estimator = make("smo", config)
    run(estimator, rows(library_drive(LANE_CHANGE))[:500])
    values = estimator.learned().as_dict()
    assert list(values) == ["bank_bias", "yaw_rate_offset", "front_cornering_stiffness",
                            "rear_cornering_stiffness"]
    assert values["rear_cornering_stiffness"] == estimator.rear_cornering_stiffness
    low, high = estimator.learned_bounds()["front_cornering_stiffness"]
    assert low == config.stiffness_bounds.min_fraction * config.vehicle.front_cornering_stiffness
    assert high == config.stiffness_bounds.max_fraction * config.vehicle.front_cornering_stiffness


# the state file's checks ---------------------------------------------------------------------
@pytest.fixture
def fresh() -> EstimatorBase:
    return make("smo", vehicle_config_for(LANE_CHANGE))


def _document(estimator: EstimatorBase, saved_at: float) -> dict[str, object]:
    values = dict(estimator.learned().values)
    values.update(front_friction=0.4, rear_friction=0.35, front_stiffness_factor=0.9)
    state = dataclasses.replace(estimator.learned(), values=tuple(values.items()))
    return {"format": "smo-can estimator state", "version": 1, "estimator": state.estimator,
            "vehicle": state.vehicle_name, "vehicle_fingerprint": state.vehicle,
            "tuning_fingerprint": state.tuning, "saved_at": saved_at, "learned": values}


def _learned(document: dict[str, object]) -> dict[str, object]:
    learned = document["learned"]
    assert isinstance(learned, dict)
    return learned


DAY = 86400.0
BREAKAGES: dict[str, tuple[Callable[[dict[str, object]], object], str]] = {
    "not JSON": (lambda d: '{"format": "smo-can estimator state", ', "not JSON"),
    "not UTF-8": (lambda d: b"\xff\xfe{}", "not UTF-8"),
    "too large": (lambda d: " " * (MAXIMUM_FILE_SIZE + 1), "larger than"),
    "nested too deeply": (lambda d: "[" * 60000, "not JSON"),
    "a list": (lambda d: [d], "not a smo-can estimator state file"),
    "another format": (lambda d: {**d, "format": "something else"}, "not a smo-can"),
    "another version": (lambda d: {**d, "version": 2}, "version 2, expected 1"),
    "another estimator": (lambda d: {**d, "estimator": "fw"}, "'fw' estimator"),
    "another vehicle": (lambda d: {**d, "vehicle_fingerprint": "0123456789abcdef"},
                        "another vehicle"),
    "stale": (lambda d: {**d, "saved_at": time.time() - 8 * DAY}, "stale: saved 8.0 days ago"),
    "from the future": (lambda d: {**d, "saved_at": time.time() + 2 * DAY}, "in the future"),
    "no time": (lambda d: {**d, "saved_at": "yesterday"}, "not a time"),
    "no values": (lambda d: {**d, "learned": [1.0]}, "no learned values"),
    "a value missing": (lambda d: {**d, "learned": {
        k: v for k, v in _learned(d).items() if k != "rear_friction"}}, "missing rear_friction"),
    "an unknown value": (lambda d: {**d, "learned": {**_learned(d), "mu": 1.0}},
                         "unexpected mu"),
    "NaN": (lambda d: {**d, "learned": {**_learned(d), "front_friction": math.nan}},
            "front_friction = nan is not finite"),
    "infinite": (lambda d: {**d, "learned": {**_learned(d), "residual_bias": -math.inf}},
                 "residual_bias = -inf is not finite"),
    "out of bounds": (lambda d: {**d, "learned": {**_learned(d), "rear_friction": 1.7}},
                      "rear_friction = 1.7 outside its tuning bounds [0.05, 1.6]"),
    "a string": (lambda d: {**d, "learned": {**_learned(d), "bank_bias": "0.1"}},
                 "bank_bias = '0.1' is not a number"),
    "a boolean": (lambda d: {**d, "learned": {**_learned(d), "bank_bias": True}},
                  "is not a number"),
    "a yaw-rate offset not a number": (
        lambda d: {**d, "learned": {**_learned(d), "yaw_rate_offset": math.nan}},
        "yaw_rate_offset = nan is not finite"),
    # beyond any tuning's limit (0.2 rad/s) an offset is no sensor's: refused, never clamped
    "a yaw-rate offset of 1e308": (
        lambda d: {**d, "learned": {**_learned(d), "yaw_rate_offset": 1e308}},
        "yaw_rate_offset = 1e+308 outside its physical range [-0.2, 0.2] (refused, not clamped)"),
    "a yaw-rate offset of -0.25 rad/s": (
        lambda d: {**d, "learned": {**_learned(d), "yaw_rate_offset": -0.25}},
        "yaw_rate_offset = -0.25 outside its physical range"),
    "an integer too large for a float": (
        lambda d: {**d, "learned": {**_learned(d), "front_friction": 10**400}},
        "front_friction = an integer of 1329 bits, too large for a number"),
    "a yaw-rate offset too large for a float": (
        lambda d: {**d, "learned": {**_learned(d), "yaw_rate_offset": -(10**400)}},
        "yaw_rate_offset = an integer of 1329 bits, too large for a number"),
    "a saved_at too large for a float": (lambda d: {**d, "saved_at": 10**400},
                                         "saved_at = an integer of 1329 bits is not a time"),
}


def write_raw(path: Path, content: object) -> None:
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif isinstance(content, str):
        path.write_text(content)
    else:
        path.write_text(json.dumps(content))  # NaN and Infinity as JSON's extensions


@pytest.mark.parametrize("breakage", list(BREAKAGES))
def test_a_bad_state_file_is_rejected_naming_the_reason(
    breakage: str, fresh: EstimatorBase, tmp_path: Path
) -> None:
    path = tmp_path / "state.json"
    mutate, reason = BREAKAGES[breakage]
    write_raw(path, mutate(_document(fresh, time.time() - 3600.0)))
    with pytest.raises(StateRejected) as caught:
        load_state_file(path, fresh.learned(), fresh.learned_bounds(), now=time.time())
    assert reason in caught.value.reason and not isinstance(caught.value, StateFileMissing)


def test_a_good_state_file_is_taken_and_the_age_limit_is_configurable(
    fresh: EstimatorBase, tmp_path: Path
) -> None:
    path = tmp_path / "state.json"
    now = time.time()
    write_raw(path, _document(fresh, now - 2 * DAY))
    state, age = load_state_file(path, fresh.learned(), fresh.learned_bounds(), now=now)
    assert isinstance(state, LearnedState) and age == pytest.approx(2 * DAY)
    assert state.as_dict()["front_friction"] == 0.4
    with pytest.raises(StateRejected, match=r"stale: saved 2\.0 days ago \(limit 1 days"):
        load_state_file(path, fresh.learned(), fresh.learned_bounds(), now=now, max_age=DAY)
    write_raw(path, _document(fresh, now + 600.0))  # a clock a little behind is tolerated
    load_state_file(path, fresh.learned(), fresh.learned_bounds(), now=now)


def test_a_state_file_from_before_the_yaw_rate_offset_is_taken(
    fresh: EstimatorBase, tmp_path: Path
) -> None:
    """The yaw-rate offset joined the learned values after the state file's version 1
    shipped: a file without it keeps the rest of what was learned, the offset unlearned."""
    path = tmp_path / "state.json"
    now = time.time()
    document = _document(fresh, now - 3600.0)
    document["learned"] = {k: v for k, v in _learned(document).items() if k != "yaw_rate_offset"}
    write_raw(path, document)
    state, _ = load_state_file(path, fresh.learned(), fresh.learned_bounds(), now=now)
    values = state.as_dict()
    assert values["yaw_rate_offset"] == 0.0 and values["front_friction"] == 0.4
    assert [n for n, _ in state.values] == list(fresh.learned_bounds())
    fresh.restore_learned(state)
    assert fresh.front_friction == 0.4  # type: ignore[attr-defined]


@pytest.mark.parametrize("limit", [0.05, 0.01, 0.0])
def test_a_yaw_rate_offset_beyond_the_limit_is_clamped_not_refused(
    limit: float, tmp_path: Path
) -> None:
    """A narrower standstill_yaw_rate_offset_limit (0 turns the learning off) keeps the rest of
    what was learned: only the offset is clamped."""
    config = vehicle_config_for(LANE_CHANGE)
    narrower = make("smo", dataclasses.replace(config, observer=dataclasses.replace(
        config.observer, standstill_yaw_rate_offset_limit=limit)))
    path = tmp_path / "state.json"
    document = _document(narrower, time.time() - 60.0)
    document["learned"] = {**_learned(document), "yaw_rate_offset": 0.06}
    write_raw(path, document)
    state, _ = load_state_file(path, narrower.learned(), narrower.learned_bounds(),
                               now=time.time())
    assert state.as_dict()["yaw_rate_offset"] == limit
    narrower.restore_learned(dataclasses.replace(state, values=tuple(
        (n, 0.06 if n == "yaw_rate_offset" else v) for n, v in state.values)))
    assert narrower.yaw_offset.offset == limit
    assert narrower.front_friction == 0.4  # type: ignore[attr-defined]


def test_the_learned_yaw_rate_offset_survives_a_restart(tmp_path: Path) -> None:
    config = vehicle_config_for(LANE_CHANGE)
    original = make("smo", config)
    for _ in range(400):  # 4 s standing still, the sensor reading 0.02 rad/s
        original.step(SensorSample(0.0, 0.02, 0.0, 0.0, 0.0), 0.01)
    original.step(SensorSample(0.0, 0.02, 0.0, 0.0, 0.5), 0.01)  # rolling off: merged
    assert original.yaw_offset.offset == pytest.approx(0.02)
    path = tmp_path / "state.json"
    write_state_file(path, original.learned(), time.time(), durable=False)
    restarted = make("smo", config)
    loaded, _ = load_state_file(path, restarted.learned(), restarted.learned_bounds(),
                                now=time.time())
    restarted.restore_learned(loaded)
    assert restarted.yaw_offset.offset == original.yaw_offset.offset
    estimate = restarted.step(SensorSample(0.0, 0.02, 0.0, 0.0, 20.0), 0.01)
    assert estimate.yaw_rate == pytest.approx(0.0, abs=1e-9)  # driving off with it taken out


def test_no_state_file_and_an_unreadable_one(fresh: EstimatorBase, tmp_path: Path) -> None:
    with pytest.raises(StateFileMissing, match="no state file yet"):
        load_state_file(tmp_path / "none.json", fresh.learned(), fresh.learned_bounds(),
                        now=time.time())
    with pytest.raises(StateRejected, match="unreadable"):
        load_state_file(tmp_path, fresh.learned(), fresh.learned_bounds(), now=time.time())


def test_restore_learned_checks_the_values_too(fresh: EstimatorBase) -> None:
    learned = fresh.learned()
    bad = dataclasses.replace(learned, values=tuple(
        (k, math.nan if k == "front_friction" else v) for k, v in learned.values))
    with pytest.raises(StateRejected, match="not finite"):
        fresh.restore_learned(bad)
    with pytest.raises(StateRejected, match="another vehicle"):
        fresh.restore_learned(dataclasses.replace(learned, vehicle="x"))
    assert fresh.learned() == learned  # nothing applied


def test_the_write_is_atomic_and_leaves_the_old_file_on_failure(
    fresh: EstimatorBase, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "state.json"
    write_state_file(path, fresh.learned(), time.time())
    inode = path.stat().st_ino
    old = path.read_text()
    write_state_file(path, fresh.learned(), time.time() + 1.0)
    assert path.stat().st_ino != inode  # a new file renamed over the old one
    assert path.stat().st_mode & 0o777 == 0o600
    old = path.read_text()

    def fail(src: object, dst: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("smo_can.io.state_file.os.replace", fail)
    with pytest.raises(OSError):
        write_state_file(path, fresh.learned(), time.time() + 2.0)
    assert path.read_text() == old and sorted(p.name for p in tmp_path.iterdir()) == [
        "state.json"]
    bad = dataclasses.replace(fresh.learned(), values=(("bank_bias", math.nan),))
    with pytest.raises(ValueError):
        write_state_file(path, bad, time.time())
    assert path.read_text() == old
