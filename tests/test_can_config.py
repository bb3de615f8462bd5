"""CAN configuration: the shipped configs load; mapping errors list what exists."""

import re
from pathlib import Path

import pytest

from smo_can.can.config import load_can_config, load_default_can_config
from smo_can.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = (ROOT / "dbc" / "smo_can.toml").read_text()


def test_shipped_configs_load() -> None:
    default = load_default_can_config()
    assert default.messages["SAS_Steering"].period == 0.01  # from GenMsgCycleTime
    assert default.messages["YRS_Inertial"].crc == "Checksum"
    assert not default.uses_wheel_speeds
    other = load_can_config(ROOT / "dbc" / "examples" / "other_layout.toml")
    assert other.uses_wheel_speeds
    assert other.messages["STEER_ANGLE"].data_id == 0x1234
    assert other.output_messages["SMO_Estimate"].frame_id == 0x300


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "smo_can.dbc").write_text((ROOT / "dbc" / "smo_can.dbc").read_text())
    path = tmp_path / "c.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("old", "new", "pattern"),
    [
        ('message = "SAS_Steering"', 'message = "SAS_Steer"',
         r"no message 'SAS_Steer' in smo_can.dbc; did you mean SAS_Steering\? it has: "
         r".*SAS_Steering"),
        ('signal = "SteeringWheelAngle"', 'signal = "SWA"',
         r"no signal 'SWA' in message SAS_Steering; it has: SteeringWheelAngle, SteeringWheelRate"),
        ('signal = "SteeringWheelAngle"', 'signal = "SteeringWheelAngel"',  # (a newcomer's)
         r"no signal 'SteeringWheelAngel' in message SAS_Steering; did you mean "
         r"SteeringWheelAngle, SteeringWheelRate\? it has: "),
        ('[signals.yaw_rate]\nmessage = "YRS_Inertial"\nsignal = "YawRate"\n'
         "scale = 0.017453292519943295   # deg/s -> rad/s\n", "",
         r"role\(s\) not mapped in \[signals\]: yaw_rate"),
        ("[signals.vehicle_speed]", "[signals.vehicle_sped]", r"unknown role\(s\) vehicle_sped"),
        ('crc = "Checksum"          #', 'crc = "AliveCounter"  #', "must be one whole byte"),
        ("stale_periods = 4 ", "stale_periods = 0 ", "stale_periods = 0.0: expected 1 to 100"),
        ("stale_periods = 4 ", "stale_periods = 1e300 ", "stale_periods = 1e.*300: expected 1 to"),
        ("max_counter_skips = 2 ", "max_counter_skips = 15 ", "expected an integer 0 to 14"),
        ("max_counter_skips = 2 ", "max_counter_skips = 1e3 ", "expected an integer 0 to 14"),
        ("scale = 0.2777777777777778", "scale = 1e-300", r"scale = 1e-300: expected a factor"),
        ("scale = 0.2777777777777778", "scale = 0.0", r"scale = 0.0: expected a factor"),
        ("[signals.yaw_rate]\n", "[signals.yaw_rate]\noffset = 1e300\n",
         r"offset = 1e\+300: expected -1e6 to 1e6 rad/s"),
        ("[messages.SAS_Steering]\n", "[messages.SAS_Steering]\nperiod = 1e-300\n",
         r"period = 1e-300: expected 0.0001 to 10 s"),
        ('dbc = "smo_can.dbc"', 'dbc = "missing.dbc"', "DBC file 'missing.dbc' not found"),
        ("scale = 0.2777777777777778", 'scale = "kmh"', r'scale = "kmh": expected a finite'),
    ],
)
def test_mapping_errors_name_what_exists(tmp_path: Path, old: str, new: str, pattern: str) -> None:
    assert old in DEFAULT
    with pytest.raises(ConfigError, match=pattern):
        load_can_config(write(tmp_path, DEFAULT.replace(old, new, 1)))


def test_an_error_names_the_file_and_in_a_large_dbc_the_close_names(tmp_path: Path) -> None:
    """A newcomer's probe: '[signals.yaw_rate]: no signal ...' named the key but not the
    file, and a misspelt message of a car's DBC listed all 124 of its messages."""
    pytest.importorskip("opendbc")
    example = (ROOT / "dbc" / "examples" / "toyota_new_mc_pt.toml").read_text()
    path = tmp_path / "my-can.toml"
    path.write_text(example.replace('signal = "YAW_RATE"', 'signal = "YAW_RAT"', 1))
    with pytest.raises(ConfigError) as error:
        load_can_config(path)
    assert str(error.value).startswith(f"{path}: [signals.yaw_rate]: no signal 'YAW_RAT'")
    path.write_text(example.replace('message = "KINEMATICS"', 'message = "KINEMATIC"', 1))
    with pytest.raises(ConfigError, match=r"no message 'KINEMATIC' in opendbc:\S+; did you mean "
                                          r"KINEMATICS\b.*\? \(it has \d+ messages\)$"):
        load_can_config(path)
    path.write_text(example.replace('message = "KINEMATICS"', 'message = "QQQ"', 1))
    with pytest.raises(ConfigError, match=r"no message 'QQQ' .*; none of its \d+ messages is "
                                          "named alike$"):
        load_can_config(path)


def test_missing_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="CAN config file not found"):
        load_can_config(tmp_path / "none.toml")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_can_config(write(tmp_path, "[can\n"))
    (tmp_path / "bad.dbc").write_text("BO_ this is not a dbc")
    with pytest.raises(ConfigError, match="cannot load DBC"):
        load_can_config(write(tmp_path, DEFAULT.replace('dbc = "smo_can.dbc"', 'dbc = "bad.dbc"')))


def test_dbc_readme_lists_every_key_the_loader_takes() -> None:
    """README.md sends a user to dbc/README.md for every key: each key the loader accepts
    has its row there (a key added without its row fails here)."""
    from smo_can.can import config as can_config

    text = (ROOT / "dbc" / "README.md").read_text()
    rows = {key for line in text.splitlines() if line.startswith("| `")
            for key in re.findall(r"`([a-z_]+)`", line.split("|")[1])}
    for keys in (can_config._CAN_KEYS, can_config._MESSAGE_KEYS, can_config._SIGNAL_KEYS):
        assert set(keys) <= rows, sorted(set(keys) - rows)


def test_a_list_where_one_signal_is_expected_is_named(tmp_path: Path) -> None:
    """counter = [two signals]: says the key takes one signal name, not that the signal
    is missing."""
    text = DEFAULT.replace(
        'counter = "AliveCounter"', 'counter = ["AliveCounter", "Checksum"]', 1)
    (tmp_path / "smo_can.dbc").write_text((ROOT / "dbc" / "smo_can.dbc").read_text())
    (tmp_path / "m.toml").write_text(text)
    with pytest.raises(ConfigError, match=r"\[messages.SAS_Steering\] counter: \['AliveCounter', "
                                          r"'Checksum'\]: expected one signal name"):
        load_can_config(tmp_path / "m.toml")


def test_every_example_mapping_is_installed() -> None:
    """A newcomer's probe: the README lists hyundai_canfd.toml and fca_giorgio.toml among the
    examples, and a pip install left them out (pyproject's data-files is a hand list)."""
    import tomllib

    listed = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "data-files"]["share/smo-can/dbc/examples"]
    shipped = sorted(f"dbc/examples/{p.name}" for p in (ROOT / "dbc" / "examples").iterdir()
                     if p.suffix in (".toml", ".dbc"))
    assert sorted(listed) == shipped
