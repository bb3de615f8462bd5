import math
import re
import tomllib
from pathlib import Path

import pytest

from smo_can.errors import ConfigError, toml_literal
from smo_can.estimation.vehicle import parse_vehicle_config
from smo_can.io.vehicle_toml import load_default_vehicle_config, load_vehicle_config, vehicle_config_to_toml

GOOD = """
[vehicle]
name = "test"
mass = 1500.0
yaw_inertia = 2500
cg_to_front_axle = 1.1
cg_to_rear_axle = 1.6
steering_ratio = 15.0
front_cornering_stiffness = 90000.0
rear_cornering_stiffness = 100000.0
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "vehicle.toml"
    path.write_text(text)
    return path


def test_loads_a_complete_vehicle(tmp_path: Path) -> None:
    config = load_vehicle_config(write(tmp_path, GOOD))
    assert config.name == "test"
    assert config.vehicle.yaw_inertia == 2500.0
    assert config.vehicle.wheelbase == pytest.approx(2.7)
    # tuning defaults are present without any [observer] table
    assert config.observer.virtual_measurement_bandwidth > 0


def test_missing_key_names_key_and_unit(tmp_path: Path) -> None:
    text = GOOD.replace("yaw_inertia = 2500\n", "")
    with pytest.raises(ConfigError, match=r"missing key 'yaw_inertia'.*kg m\^2"):
        load_vehicle_config(write(tmp_path, text))


@pytest.mark.parametrize(
    ("line", "replacement", "pattern"),
    [
        ("mass = 1500.0", 'mass = "heavy"', r'mass = "heavy": expected a number in kg'),
        ("mass = 1500.0", "mass = -3.0", r"mass = -3.0: expected a positive number in kg"),
        ("mass = 1500.0", "mass = true", r"mass = true: expected a number in kg"),
        ("mass = 1500.0", "mass = nan", r"must be finite"),
        ('name = "test"', 'name = "a\\u0007b\\n"',
         r'name = "a\\u0007b\\n": expected a string of printable characters'),
        ("steering_ratio = 15.0", "steering_ration = 15.0",
         r"missing key\(s\) 'steering_ratio'; unknown key\(s\) 'steering_ration'"),
    ],
)
def test_bad_values_are_named(tmp_path: Path, line: str, replacement: str, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        load_vehicle_config(write(tmp_path, GOOD.replace(line, replacement)))


@pytest.mark.parametrize("value", [True, False, "heavy", 'a "quoted" \\ path', 1500, -3.5,
                                   1e-9, [1, 2.5, "x"], {"a": 1, "b c": [True]}, float("inf")])
def test_an_error_shows_a_value_as_toml_spells_it(value: object) -> None:
    """What an error quotes parses back, as TOML, to the value the file gave (not Python's
    ``True`` or ``'heavy'``)."""
    shown = toml_literal(value)
    assert tomllib.loads(f"key = {shown}")["key"] == value, shown
    assert toml_literal(float("nan")) == "nan" and toml_literal(list(range(100)), 20) == (
        "[0, 1, 2, 3, 4, 5...")


def test_optional_tables_and_their_errors(tmp_path: Path) -> None:
    config = load_vehicle_config(
        write(tmp_path, GOOD + "[observer]\nadaptation_rate = 2.5\n[stiffness_bounds]\n"
              "min_fraction = 0.1\n")
    )
    assert config.observer.adaptation_rate == 2.5
    assert config.stiffness_bounds.min_fraction == 0.1
    with pytest.raises(ConfigError, match=r"\[observer\] adaptation_rate = 0: expected a positive"):
        load_vehicle_config(write(tmp_path, GOOD + "[observer]\nadaptation_rate = 0\n"))
    with pytest.raises(ConfigError, match="min_fraction < 1 < max_fraction"):
        load_vehicle_config(write(tmp_path, GOOD + "[stiffness_bounds]\nmax_fraction = 0.9\n"))
    with pytest.raises(ConfigError, match=r"\[observer\] unknown key\(s\) 'adaptation_rat'"):
        load_vehicle_config(write(tmp_path, GOOD + "[observer]\nadaptation_rat = 2\n"))


@pytest.mark.parametrize("key", ["initial_friction", "dry_road_friction"])
def test_a_friction_is_within_the_adapted_friction_s_bounds(tmp_path: Path, key: str) -> None:
    config = load_vehicle_config(write(tmp_path, GOOD + f"[observer]\n{key} = 0.9\n"))
    assert getattr(config.observer, key) == 0.9
    for value in (0.04, 1.7):  # outside [minimum_friction 0.05, maximum_friction 1.6]
        with pytest.raises(ConfigError, match=rf"\[observer\] expected minimum_friction <= "
                                              rf"{key} <= maximum_friction, got 0.05, {value}"):
            load_vehicle_config(write(tmp_path, GOOD + f"[observer]\n{key} = {value}\n"))


def test_the_friction_starts_between_snow_and_dry_asphalt() -> None:
    """The adapted friction starts at 0.6 (the road is not known yet); until a friction is
    identified the utilization is measured against the adapted one held within [0.6, 1.0]."""
    observer = load_default_vehicle_config().observer
    assert observer.initial_friction == 0.6
    assert observer.dry_road_friction == 1.0


@pytest.mark.parametrize("key", ["residual_bias_time", "dry_residual_bias_time",
                                 "accelerometer_gain_time"])
def test_a_learning_time_is_off_or_at_least_one_step(tmp_path: Path, key: str) -> None:
    """0 turns a learner off; a positive time shorter than a step only overflows its rate
    (1e-310 s gave an infinite rate: a NaN bias or a division by zero in the step)."""
    assert getattr(load_vehicle_config(
        write(tmp_path, GOOD + f"[observer]\n{key} = 0\n")).observer, key) == 0.0
    for value in ("1e-310", "0.001"):
        with pytest.raises(ConfigError, match=rf"\[observer\] expected {key} = 0 \(off\) or at "
                                              rf"least 0.01 s, got {value}"):
            load_vehicle_config(write(tmp_path, GOOD + f"[observer]\n{key} = {value}\n"))


def test_other_tools_keys_and_tables_are_ignored_with_a_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    text = GOOD.replace("mass = 1500.0", "mass = 1500.0\ntrack_front = 1.55\ncg_height = 0.55")
    with caplog.at_level("WARNING", logger="smo_can.estimation.vehicle"):
        config = load_vehicle_config(write(tmp_path, text + "[tires]\nmodel = 'MF 5.2'\n"))
    assert config.vehicle.mass == 1500.0
    assert "'cg_height', 'track_front'" in caplog.text
    assert "unknown table(s) 'tires'" in caplog.text


def test_mounting_keys_signs(tmp_path: Path) -> None:
    text = GOOD.replace("mass = 1500.0", "mass = 1500.0\naccelerometer_x = -0.3")
    assert load_vehicle_config(write(tmp_path, text)).vehicle.accelerometer_x == -0.3
    with pytest.raises(ConfigError, match=r"roll_gradient = -0.01: expected a non-negative"):
        load_vehicle_config(write(tmp_path, GOOD.replace("mass = 1500.0",
                                                         "mass = 1500.0\nroll_gradient = -0.01")))


def test_missing_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="vehicle file not found"):
        load_vehicle_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_vehicle_config(write(tmp_path, "[vehicle\nmass = 1"))
    with pytest.raises(ConfigError, match=r"missing table \[vehicle\]"):
        parse_vehicle_config({}, "x")


def test_default_vehicle_and_toml_round_trip(tmp_path: Path) -> None:
    config = load_default_vehicle_config()
    again = load_vehicle_config(write(tmp_path, vehicle_config_to_toml(config)))
    assert again.vehicle == config.vehicle
    assert again.name == config.name


def test_steady_state_yaw_rate_matches_the_linear_model() -> None:
    vehicle = load_default_vehicle_config().vehicle
    speed, delta = 20.0, 0.02
    k = vehicle.understeer_gradient
    assert vehicle.steady_state_yaw_rate(delta, speed) == pytest.approx(
        speed * delta / (vehicle.wheelbase + k * speed**2)
    )
    assert math.isfinite(vehicle.steady_state_yaw_rate(delta, 0.0))


@pytest.mark.parametrize(("table", "line", "allowed"), [
    ("vehicle", "mass = 1e300", "100 to 100000 kg"),
    ("vehicle", "mass = 1e-300", "100 to 100000 kg"),
    ("vehicle", "front_cornering_stiffness = 1e12", "1000 to 5e+06 N/rad"),
    ("vehicle", "steering_ratio = 1e-300", "1 to 50 -"),
    ("observer", "adaptation_rate = 1e300", "0.0001 to 1000 1/s"),
    ("observer", "linear_handling_rate_share = 2.0", "0 to 1 -"),
    ("bank_estimator", "settle_time = 1e-300", "0.001 to 10 s"),
])
def test_values_outside_their_physical_range_are_refused_naming_the_range(
    tmp_path: Path, table: str, line: str, allowed: str,
) -> None:
    key = line.split(" = ")[0]
    if table == "vehicle":
        text = "\n".join(row for row in GOOD.splitlines() if not row.startswith(f"{key} ="))
        text = text.replace("[vehicle]", f"[vehicle]\n{line}")
    else:
        text = GOOD + f"[{table}]\n{line}\n"
    with pytest.raises(ConfigError, match=rf"\[{table}\] {key} = .*outside its physical range "
                                          rf"{re.escape(allowed)}"):
        load_vehicle_config(write(tmp_path, text))


def test_every_numeric_key_has_a_physical_range() -> None:
    import dataclasses

    from smo_can.estimation.vehicle import (
        BankEstimatorTuning,
        ObserverTuning,
        StiffnessBounds,
        VehicleParameters,
        physical_range,
    )
    for cls in (VehicleParameters, StiffnessBounds, ObserverTuning, BankEstimatorTuning):
        for f in dataclasses.fields(cls):
            if f.type in ("float", float):
                low, high = physical_range(cls, f.name)
                assert low < high, f.name
                default = f.default
                if isinstance(default, float):
                    assert low <= default <= high, f.name
            else:
                with pytest.raises(KeyError, match=f.name):
                    physical_range(cls, f.name)
