"""``smo-can draft``: a mapping drafted from a DBC's names and units, on published DBCs
as they are. The drafts are held against the example mappings written by hand
(dbc/examples/), and one is carried through to inspect on a capture of the car."""

from __future__ import annotations

import hashlib
import math
import tomllib
from pathlib import Path

import pytest
from cantools.database.can import Signal

from smo_can.can.config import load_can_config, parse_can_config
from smo_can.can.dbc import load_dbc
from smo_can.can.draft import (
    FINGERPRINT_MARK,
    assumed_unit,
    draft_mapping,
    draft_toml,
    is_unedited_draft,
    wheel_position,
)
from smo_can.cli.main import main
from smo_can.testing.capture import bus_frames, with_periods, write_capture

pytest.importorskip("opendbc")

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "dbc" / "examples"
DEG = math.pi / 180.0


def drafted(dbc: str) -> dict:
    """The draft of ``dbc`` as the TOML it writes, parsed."""
    database = load_dbc(dbc, base=EXAMPLES, used=()).database
    return tomllib.loads(draft_toml(draft_mapping(database, dbc)))


def chosen(document: dict) -> dict[str, tuple[str, object]]:
    return {role: (t["message"], t["signal"]) for role, t in document["signals"].items()}


@pytest.mark.parametrize("example", ["toyota_new_mc_pt", "vw_mqb", "fca_giorgio",
                                     "hyundai_canfd", "vw_pq"])
def test_the_draft_picks_the_example_mappings_messages_and_checksums(example: str) -> None:
    """The hand-written example's every role is drafted from the same message (the signal
    too, but where the DBC has two sensors: Hyundai's ESC_02 and IMU_01 carry the same
    three), with the same checksum family on the same messages. (FCA's named
    VEHICLE_SPEED has no unit: the rear wheels' m/s are taken, as by hand.)"""
    if example == "vw_mqb":
        pytest.importorskip("e2e")
    hand = tomllib.loads((EXAMPLES / f"{example}.toml").read_text())
    draft = drafted(hand["can"]["dbc"])
    parse_can_config(draft, "draft", EXAMPLES)  # it loads as it is
    hand_roles, draft_roles = chosen(hand), chosen(draft)
    assert set(draft_roles) == set(hand_roles), (draft_roles, hand_roles)
    for role, (message, signal) in hand_roles.items():
        if example == "hyundai_canfd" and message == "ESC_02_10ms":
            assert draft_roles[role][0] in ("ESC_02_10ms", "IMU_01_10ms")
            continue
        assert draft_roles[role] == (message, signal), role
    used = {message for message, _ in draft_roles.values()}
    hand_messages = {n: t for n, t in hand.get("messages", {}).items() if n in used}
    assert hand_messages, "no checksummed message in common"
    for name, table in hand_messages.items():
        for key in ("crc", "crc_algorithm", "counter", "data_id_list"):
            assert draft["messages"][name].get(key) == table.get(key), (name, key)


def test_units_signs_and_parts_as_the_names_say() -> None:
    """deg -> rad, g -> m/s^2, km/h -> m/s; VW's VZ (and MEB's _Sign) bits as reverse_signal; Toyota's
    STEER_FRACTION summed with STEER_ANGLE; a name that says clockwise or right negated
    (other_layout's STEER_ANGLE_CW, YAW_RATE_CW, LAT_ACCEL_RIGHT_G)."""
    pytest.importorskip("e2e")
    vw = drafted("opendbc:vw_mqb")["signals"]
    assert vw["steering_wheel_angle"]["scale"] == pytest.approx(DEG)
    assert vw["steering_wheel_angle"]["reverse_signal"] == "LWI_VZ_Lenkradwinkel"
    assert vw["yaw_rate"]["reverse_signal"] == "ESP_VZ_Gierrate"
    meb = drafted("opendbc:vw_meb")["signals"]  # a newcomer's ID.4: its yaw rate lost its sign
    assert meb["yaw_rate"]["reverse_signal"] == "Yaw_Rate_Sign"
    assert meb["steering_wheel_angle"]["reverse_signal"] == "LWI_VZ_Lenkradwinkel"
    assert vw["lateral_acceleration"]["scale"] == pytest.approx(9.80665)
    assert vw["vehicle_speed"]["scale"] == pytest.approx(1 / 3.6)
    toyota = drafted("opendbc:toyota_new_mc_pt_generated")["signals"]
    assert toyota["steering_wheel_angle"]["signal"] == ["STEER_ANGLE", "STEER_FRACTION"]
    other = drafted(str(EXAMPLES / "other_layout.dbc"))["signals"]
    assert other["steering_wheel_angle"]["scale"] == pytest.approx(-DEG)
    assert other["yaw_rate"]["scale"] == pytest.approx(-DEG)
    assert other["lateral_acceleration"]["scale"] == pytest.approx(-9.80665)
    assert other["longitudinal_acceleration"]["scale"] == pytest.approx(9.80665)
    assert {"wheel_speed_rear_left", "wheel_speed_rear_right"} <= set(other)


def test_german_french_and_bmw_names_and_a_magnitudes_sign_bit() -> None:
    """Found reading the DBCs that drafted nothing for a role: VW PQ's steering angle is
    LW1_LRW [°Grad] with LW1_LRW_Sign, its yaw rate an unsigned magnitude whose sign is
    BR5_Vorzeichen (without it the yaw rate never turns right); BMW's SteeringPosition
    (not its ComplementLow); PSA's VITESSE_LACET [Degré/s] (not the _BRUTE one); GM's
    YawRate2 [grad/s] before YawRate of the same message, whose factor has no unit."""
    pq = drafted("opendbc:vw_pq")
    steering, yaw = pq["signals"]["steering_wheel_angle"], pq["signals"]["yaw_rate"]
    assert (steering["signal"], steering["scale"]) == ("LW1_LRW", pytest.approx(DEG))
    assert steering["reverse_signal"] == "LW1_LRW_Sign"
    assert (yaw["signal"], yaw["reverse_signal"]) == ("BR5_Giergeschw", "BR5_Vorzeichen")
    assert pq["messages"]["Bremse_5"] == {"counter": "COUNTER", "crc": "CHECKSUM",
                                          "crc_algorithm": "xor"}
    bmw = drafted("opendbc:bmw_e9x_e8x")["signals"]["steering_wheel_angle"]
    assert (bmw["message"], bmw["signal"]) == ("SteeringWheelAngle_DSC", "SteeringPosition")
    psa = drafted("opendbc:psa_aee2010_r3")["signals"]["yaw_rate"]
    assert (psa["signal"], psa["scale"]) == ("VITESSE_LACET", pytest.approx(DEG))
    gm = drafted("opendbc:gm_global_a_powertrain_generated")["signals"]["yaw_rate"]
    assert (gm["signal"], gm["scale"]) == ("YawRate2", pytest.approx(DEG))
    fca = drafted("opendbc:fca_giorgio")["signals"]  # a unit in another message: no reorder
    assert "vehicle_speed" not in fca and "wheel_speed_rear_left" in fca


def test_a_unit_first_reorders_one_messages_candidates_only() -> None:
    """A review's DBC: ESP_1 has YawRate (no unit: its factor spans +-1280) and YawRate2
    [deg/s], CHASSIS_INFO a YAW_RATE [deg/s]. ESP_1's own pair swaps in ESP_1's place (a
    sensor's message first); the unit-less one is not pushed behind every other message."""
    import cantools

    from smo_can.can.draft import role_candidates

    database = cantools.database.load_string(
        'VERSION ""\nNS_ :\nBS_:\nBU_: X\nBO_ 100 ESP_1: 8 X\n'
        ' SG_ YawRate : 0|16@1- (0.625,0) [-1280|1280] "" X\n'
        ' SG_ YawRate2 : 16|16@1- (0.01,0) [-327|327] "deg/s" X\n'
        'BO_ 200 CHASSIS_INFO: 8 X\n SG_ YAW_RATE : 0|16@1- (0.01,0) [-327|327] "deg/s" X\n')
    found = [(c.message, c.signal) for c in role_candidates(database, "yaw_rate")]
    assert found[0] == ("ESP_1", "YawRate2") and set(found[1:]) == {
        ("ESP_1", "YawRate"), ("CHASSIS_INFO", "YAW_RATE")}


def test_a_scale_the_dbc_doubts_is_said_so(capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's Giulia: fca_giorgio comments ABS_2's accelerations 'scale TBD' and its
    yaw rate 'scale estimated'; the draft wrote them 'SI already' without a word."""
    database = load_dbc("opendbc:fca_giorgio", base=EXAMPLES, used=()).database
    draft = draft_mapping(database, "opendbc:fca_giorgio")
    doubts = {role: draft.role(role).chosen.doubt for role in (  # type: ignore[union-attr]
        "yaw_rate", "lateral_acceleration", "longitudinal_acceleration", "steering_wheel_angle")}
    assert doubts == {"yaw_rate": "scale estimated", "lateral_acceleration": "scale TBD",
                      "longitudinal_acceleration": "scale TBD", "steering_wheel_angle": None}
    assert "# the DBC's comment on it: 'scale TBD': its author was not sure" in draft_toml(draft)
    assert main(["draft", "opendbc:fca_giorgio", "-o", "-"]) == 0
    assert "yaw_rate: ABS_2.YAW_RATE [rad/s]; the DBC doubts it: 'scale estimated'" in (
        capsys.readouterr().err)


def test_an_accelerometers_axes_named_alone_are_drafted() -> None:
    """A newcomer's Subaru: G_Sensor.Lateral / Longitudinal [m/s2] were 'none named so'."""
    subaru = drafted("opendbc:subaru_global_2017_generated")["signals"]
    for role, signal in (("lateral_acceleration", "Lateral"),
                         ("longitudinal_acceleration", "Longitudinal")):
        assert (subaru[role]["message"], subaru[role]["signal"]) == ("G_Sensor", signal)
        assert subaru[role].get("scale", 1.0) == 1.0  # (m/s2: SI already)


def test_raw_counts_are_a_scale_to_give_and_the_draft_refused_until_then(
        tmp_path: Path) -> None:
    """The 2010 Prius's KINEMATICS.YAW_RATE has no unit and a factor 1 (raw counts; the
    newer DBCs say 0.244 deg/s per count): no unit is assumed, the draft writes a scale the
    loader refuses, naming the key."""
    from smo_can.errors import ConfigError

    dbc = "opendbc:toyota_prius_2010_pt"
    draft = draft_mapping(load_dbc(dbc, base=EXAMPLES, used=()).database, dbc)
    role = draft.role("yaw_rate")
    assert role is not None and role.chosen is not None and role.chosen.scale is None
    path = tmp_path / "m.toml"
    path.write_text(draft_toml(draft))
    with pytest.raises(ConfigError, match=r"\[signals.yaw_rate\]: scale = \"SI per DBC unit"):
        load_can_config(path)


def test_a_unit_the_dbc_does_not_give_is_the_one_its_span_says(tmp_path: Path) -> None:
    """Hyundai's ESP12.YAW_RATE has no unit: its +-40.96 is deg/s (taken as 1 it read deg/s
    as rad/s, 57x); the Palisade's DBC gives SAS_Angle and the accelerations none either.
    The draft loads, and says the unit is assumed."""
    draft = draft_mapping(load_dbc("opendbc:hyundai_kia_generic", base=EXAMPLES,
                                   used=()).database, "opendbc:hyundai_kia_generic")
    text = draft_toml(draft)
    yaw = tomllib.loads(text)["signals"]["yaw_rate"]
    assert (yaw["message"], yaw["signal"], yaw["scale"]) == ("ESP12", "YAW_RATE",
                                                               pytest.approx(DEG))
    assert "[no unit: deg/s assumed from its span +-40.96]" in text
    (tmp_path / "m.toml").write_text(text)
    assert load_can_config(tmp_path / "m.toml").inputs["yaw_rate"].scale == pytest.approx(DEG)
    palisade = drafted("opendbc:hyundai_palisade_2023_generated")["signals"]
    assert palisade["steering_wheel_angle"]["scale"] == pytest.approx(DEG)
    assert "scale" not in palisade["lateral_acceleration"]  # m/s^2: SI already


@pytest.mark.parametrize(("role", "scale", "length", "signed", "expected"), [
    ("yaw_rate", 0.01, 13, True, "deg/s"), ("yaw_rate", 0.0002, 16, True, "rad/s"),
    ("steering_wheel_angle", 0.1, 16, True, "deg"), ("steering_wheel_angle", 0.001, 15, True,
                                                     "rad"),
    ("steering_wheel_angle", 0.00175, 16, True, "rad"),  # +-57.3 rad: 9 turns each way
    ("lateral_acceleration", 0.01, 12, True, "m/s^2"),
    ("lateral_acceleration", 0.001, 12, True, "g"),
    ("yaw_rate", 0.1, 16, True, None),  # +-3277: neither deg/s nor rad/s
    ("lateral_acceleration", 0.01, 16, False, None),  # 0 .. 655
    ("vehicle_speed", 0.01, 16, False, None)])  # km/h and mph overlap: never assumed
def test_the_span_tells_the_unit_only_where_the_two_are_far_apart(
        role: str, scale: float, length: int, signed: bool, expected: str | None) -> None:
    from cantools.database.conversion import LinearConversion

    signal = Signal("S", 0, length, is_signed=signed,
                    conversion=LinearConversion(scale, 0.0, is_float=False))
    found = assumed_unit(role, signal)
    assert (found[0] if found else None) == expected
    signal.unit = "deg"
    assert assumed_unit(role, signal) is None  # the DBC's unit is the unit


def test_ford_names_its_accelerations_a_and_its_yaw_rate_w() -> None:
    """Ford's CAN FD DBC as opendbc's carstate reads it (Yaw_Data_FD1.VehYaw_W_Actl,
    SteeringPinion_Data.StePinComp_An_Est) with the accelerometer's VehLat2_A_Actl /
    VehLong2_A_Actl; the draft loads as written."""
    draft = drafted("opendbc:ford_lincoln_base_pt")
    parse_can_config(draft, "draft", EXAMPLES)
    assert chosen(draft) == {
        "steering_wheel_angle": ("SteeringPinion_Data", "StePinComp_An_Est"),
        "yaw_rate": ("Yaw_Data_FD1", "VehYaw_W_Actl"),
        "lateral_acceleration": ("Accel_Data_FD1", "VehLat2_A_Actl"),
        "longitudinal_acceleration": ("Accel_Data_FD1", "VehLong2_A_Actl"),
        "vehicle_speed": ("BrakeSysFeatures", "Veh_V_ActlBrk")}


@pytest.mark.parametrize("dbc", ["opendbc:gwm_haval_h6_phev_2024", "opendbc:toyota_radar_dsu_tssp",
                                 "opendbc:tesla_radar_bosch_generated", "opendbc:vw_pq",
                                 "opendbc:nissan_x_trail_2017_generated", "opendbc:mazda_3_2019"])
def test_what_is_not_the_cars_own_sensor_is_passed_over(dbc: str) -> None:
    """An odometer's ACCUMULATOR is no acceleration; a radar target's speed or acceleration,
    a navigation unit's gyro, the torque sensor's or a rate message's angle are not the
    car's sensors (what a probe of every opendbc DBC found drafted before)."""
    draft = draft_mapping(load_dbc(dbc, base=EXAMPLES, used=()).database, dbc)
    picked = {r.role: r.chosen.where for r in draft.roles if r.chosen is not None}
    for where in picked.values():
        assert not any(word in where for word in ("ACCUMULATOR", "OBJECT", "Radar", "Navigation",
                                                  "STEER_TORQUE_SENSOR", "STEER_RATE.")), picked


def test_every_string_is_written_as_valid_toml(tmp_path: Path) -> None:
    """A DBC path with a quote and a backslash (and a unit with both) stays valid TOML."""
    dbc = tmp_path / 'a "quoted" \\ name.dbc'
    dbc.write_text((EXAMPLES / "other_layout.dbc").read_text().replace('"deg"', '"deg \\ #"', 1))
    assert main(["draft", str(dbc), "-o", str(tmp_path / "m.toml")]) == 0
    document = tomllib.loads((tmp_path / "m.toml").read_text())
    assert (tmp_path / document["can"]["dbc"]).resolve() == dbc.resolve()


def test_a_role_no_signal_is_named_as_is_left_for_the_user() -> None:
    """Mazda's 2017 DBC has no yaw rate by any name: the draft says to map it by hand (and
    the mapping loader then names the missing role)."""
    text = draft_toml(draft_mapping(load_dbc("opendbc:mazda_2017", base=EXAMPLES,
                                             used=()).database, "opendbc:mazda_2017"))
    assert "# [signals.yaw_rate]: no signal of the DBC is named as one: map it by hand" in text
    assert "[signals.steering_wheel_angle]" in text


def test_a_hondas_yaw_rate_is_drafted_from_the_bits_the_dbc_calls_lat_accel() -> None:
    """opendbc's Honda DBCs carry no yaw-rate name: its bits are KINEMATICS.LAT_ACCEL's. The
    draft decodes them as the hand-written example does (scale and offset), says where that
    comes from, and offers those bits to no other role."""
    hand = tomllib.loads((EXAMPLES / "honda_civic_hatchback_ex_2017_can.toml").read_text())
    for dbc in ("opendbc:honda_civic_hatchback_ex_2017_can_generated",
                "opendbc:acura_rdx_2020_can_generated", "opendbc:honda_bosch_radarless_generated"):
        database = load_dbc(dbc, base=EXAMPLES, used=()).database
        text = draft_toml(draft_mapping(database, dbc))
        yaw = tomllib.loads(text)["signals"]["yaw_rate"]
        expected = hand["signals"]["yaw_rate"]
        assert (yaw["message"], yaw["signal"]) == (expected["message"], expected["signal"])
        assert yaw["scale"] == pytest.approx(expected["scale"], rel=1e-12)
        assert yaw["offset"] == pytest.approx(expected["offset"], rel=1e-12)
        assert "openpilot forks decode them as the yaw rate" in text
        assert "# or: KINEMATICS.LAT_ACCEL" not in text
        parse_can_config(tomllib.loads(text), "draft", EXAMPLES)
    assert draft_mapping(load_dbc("opendbc:toyota_new_mc_pt_generated", base=EXAMPLES,
                                  used=()).database, "opendbc:toyota_new_mc_pt_generated").role(
        "yaw_rate").chosen.note is None  # a named yaw rate: no decoding of another's bits


@pytest.mark.parametrize(("name", "left", "right"), [
    ("WHEEL_SPEED_RL", True, False), ("WHL_SPD_RR", False, True), ("WHL_SpdRLVal", True, False),
    ("ESP_HL_Radgeschw_02", True, False), ("WHL_SpdFLVal", False, False),
    ("CURL_SPEED", False, False)])
def test_rear_wheels_are_told_by_their_names(name: str, left: bool, right: bool) -> None:
    assert (wheel_position(name, True), wheel_position(name, False)) == (left, right)


def test_drafted_then_inspected_on_a_capture_names_the_one_wrong_sign(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The whole path of a newcomer with a Hyundai CAN FD car: draft, then inspect on a
    capture (the car as the example mapping says it sends, its yaw rate clockwise): inspect
    finds exactly the flipped yaw rate and says to negate it."""
    truth = tmp_path / "car.toml"
    truth.write_text((EXAMPLES / "hyundai_canfd.toml").read_text().replace(
        'signal = "ESC_YawRtVal"\nscale = 0.017453292519943295',
        'signal = "ESC_YawRtVal"\nscale = -0.017453292519943295'))
    config = with_periods(truth, {"ESC_02_10ms": 0.01, "STEERING_SENSORS": 0.01,
                                  "WHEEL_SPEEDS": 0.02})
    from conftest import first_minute

    write_capture(bus_frames(first_minute("track_laps_dry"), config), tmp_path / "c.log")
    assert main(["simulate", "track_laps_dry", "-d", str(tmp_path)]) == 0
    mapping = tmp_path / "my-can.toml"
    assert main(["draft", "opendbc:hyundai_canfd_generated", "-o", str(mapping)]) == 0
    document = tomllib.loads(mapping.read_text())
    for role in ("yaw_rate", "lateral_acceleration", "longitudinal_acceleration"):
        document["signals"][role]["message"] = "ESC_02_10ms"  # the sensor this bus carries
        document["signals"][role]["signal"] = document["signals"][role]["signal"].replace(
            "IMU_", "ESC_")
    assert load_can_config(mapping).messages  # the draft as written loads
    capsys.readouterr()
    mapping.write_text(_toml(document))
    code = main(["inspect", str(tmp_path / "c.log"), "--config", str(mapping), "--vehicle",
                 str(tmp_path / "track_laps_dry.toml")])
    out = capsys.readouterr().out
    assert code == 1, out
    findings = out.split("findings (1):", 1)[1]
    assert "yaw_rate: sign: its sign is flipped" in findings, out
    assert "scale = -0.017453292519943295 in [signals.yaw_rate]" in findings, out


@pytest.mark.parametrize("lateral_flipped", [False, True])
def test_a_wrongly_assumed_unit_is_named_by_inspect_with_its_fix(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], lateral_flipped: bool) -> None:
    """The promise of an assumed unit: a Hyundai whose unitless ESP12.YAW_RATE were rad/s,
    not the deg/s its span says. Drafted and inspected on a capture of that car, the yaw
    rate's gain is the finding, snapped to the unit, with the scale that fixes it; with its
    a_y positive right too (a newcomer's probe: 'not judged', exit 0), both are named."""
    mapping = tmp_path / "my-can.toml"
    assert main(["draft", "opendbc:hyundai_kia_generic", "-o", str(mapping)]) == 0
    text = mapping.read_text()
    assumed = 'signal = "YAW_RATE"\nscale = 0.017453292519943295'
    assert assumed in text
    car = tmp_path / "car.toml"
    truth = text.replace(assumed, 'signal = "YAW_RATE"\nscale = 1.0')
    if lateral_flipped:
        truth = truth.replace('signal = "LAT_ACCEL"\n', 'signal = "LAT_ACCEL"\nscale = -1.0\n')
    car.write_text(truth)
    config = with_periods(car, {"ESP12": 0.02, "SAS11": 0.01, "WHL_SPD11": 0.02})
    from conftest import first_minute

    write_capture(bus_frames(first_minute("track_laps_dry"), config), tmp_path / "c.log")
    assert main(["simulate", "track_laps_dry", "-d", str(tmp_path)]) == 0
    capsys.readouterr()
    code = main(["inspect", str(tmp_path / "c.log"), "--config", str(mapping), "--vehicle",
                 str(tmp_path / "track_laps_dry.toml")])
    out = capsys.readouterr().out
    assert code == 1, out
    findings = out.split(f"findings ({1 + lateral_flipped}):", 1)[1]
    assert "yaw_rate: gain" in findings, out
    assert ("scale = 1.0 in [signals.yaw_rate] (now 0.017453292519943295: the signal is in "
            "radians, read as degrees)") in findings, out
    assert ("lateral_acceleration: sign: its sign is flipped" in findings) == lateral_flipped


def test_a_magnitude_without_its_sign_bit_is_named_by_inspect(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's ID.4: ESC_50.Yaw_Rate is a magnitude, Yaw_Rate_Sign its sign. Mapped
    without the sign bit, the yaw rate is 0 in right turns and agrees with the rest in left
    ones: inspect passed it. It now names the sign bit to map."""
    pytest.importorskip("e2e")
    mapping = tmp_path / "my-can.toml"
    assert main(["draft", "opendbc:vw_meb", "-o", str(mapping)]) == 0
    config = with_periods(mapping, {"ESC_50": 0.01, "LWI_01": 0.01, "ESP_21": 0.02})
    from conftest import first_minute

    write_capture(bus_frames(first_minute("track_laps_dry"), config), tmp_path / "c.log")
    assert main(["simulate", "track_laps_dry", "-d", str(tmp_path)]) == 0
    text = mapping.read_text()
    bit = ('reverse_signal = "Yaw_Rate_Sign"\nreverse_value = 1   # 1: negative (a sign bit); '
           "not checked\nforward_value = 0\n")
    assert bit in text
    mapping.write_text(text.replace(bit, ""))
    capsys.readouterr()
    code = main(["inspect", str(tmp_path / "c.log"), "--config", str(mapping), "--vehicle",
                 str(tmp_path / "track_laps_dry.toml")])
    out = capsys.readouterr().out
    assert code == 1, out
    assert "yaw_rate: never negative (min 0," in out, out
    assert 'fix: reverse_signal = "Yaw_Rate_Sign" in [signals.yaw_rate]' in out, out
    assert "findings (1):" in out, out  # (a probe: a_y, right, was called 'unrelated' too)
    mapping.write_text(text)  # the draft as written: no such finding
    assert main(["inspect", str(tmp_path / "c.log"), "--config", str(mapping), "--vehicle",
                 str(tmp_path / "track_laps_dry.toml")]) == 0, capsys.readouterr().out


def _toml(document: dict) -> str:
    lines = ["[can]", f'dbc = "{document["can"]["dbc"]}"']
    for section in ("messages", "signals"):
        for name, table in document.get(section, {}).items():
            lines.append(f"[{section}.{name}]")
            for key, value in table.items():
                lines.append(f"{key} = " + (f'"{value}"' if isinstance(value, str) else
                                            repr(value).replace("'", '"')))
    return "\n".join(lines) + "\n"


def test_a_mapping_of_your_own_is_never_replaced(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A newcomer's probe: draft -o my-can.toml replaced the mapping they had edited (and a
    vehicle TOML named so). A file that is not this very draft is refused, untouched; the
    same draft again is written as before."""
    mapping = tmp_path / "my-can.toml"
    args = ["draft", "opendbc:toyota_new_mc_pt_generated", "-o", str(mapping)]
    assert main(args) == 0 and main(args) == 0  # a re-run: the same text
    edited = mapping.read_text().replace("scale = ", "scale = -", 1)
    mapping.write_text(edited)
    capsys.readouterr()
    assert main(args) == 3
    assert "my-can.toml: exists and is not this draft (edited, or a file of your own?)" in (
        capsys.readouterr().err)
    assert mapping.read_text() == edited


def test_an_unedited_draft_of_an_older_version_is_replaced(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A review: after an upgrade that drafts differently, draft -o refused the user's
    untouched old draft as 'edited?'. A draft signs its text (its last line); one of the same
    DBC whose text still matches its signature is replaced, one edited after it was written
    is not, nor one of another DBC (a review: a kept draft of another car was replaced)."""
    mapping = tmp_path / "my-can.toml"
    args = ["draft", "opendbc:toyota_new_mc_pt_generated", "-o", str(mapping)]
    assert main(args) == 0
    new = mapping.read_text()
    assert is_unedited_draft(new)
    body = new.rpartition(FINGERPRINT_MARK)[0]
    older = body.replace("# or: ", "# or (an older wording): ")  # what an older version wrote
    assert older != body
    older += f"{FINGERPRINT_MARK}{hashlib.sha256(older.encode()).hexdigest()[:16]}\n"
    assert is_unedited_draft(older)
    mapping.write_text(older)
    assert main(args) == 0 and mapping.read_text() == new
    other = tmp_path / "other.toml"  # an unedited draft of another car's DBC: its own
    assert main(["draft", "opendbc:hyundai_canfd_generated", "-o", str(other)]) == 0
    kept = other.read_text()
    capsys.readouterr()
    assert main(["draft", "opendbc:toyota_new_mc_pt_generated", "-o", str(other)]) == 3
    assert other.read_text() == kept and "is not this draft" in capsys.readouterr().err
    edited = older.replace("scale = ", "scale = -", 1)  # edited after it was written
    assert not is_unedited_draft(edited)
    mapping.write_text(edited)
    capsys.readouterr()
    assert main(args) == 3 and mapping.read_text() == edited
    assert "exists and is not this draft (edited, or a file of your own?)" in (
        capsys.readouterr().err)


def test_the_verb_refuses_a_missing_dbc_and_writes_to_stdout(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["draft", "opendbc:no_such_car", "-o", str(tmp_path / "m.toml")]) == 3
    assert "opendbc has no DBC 'no_such_car'" in capsys.readouterr().err
    assert main(["draft", str(tmp_path / "none.dbc"), "-o", str(tmp_path / "m.toml")]) == 3
    assert not (tmp_path / "m.toml").exists()
    assert main(["draft", str(EXAMPLES / "other_layout.dbc"), "-o",
                 str(tmp_path / "no-dir" / "m.toml")]) == 3
    capsys.readouterr()
    assert main(["draft", "opendbc:toyota_new_mc_pt_generated", "-o", "-"]) == 0
    captured = capsys.readouterr()
    assert tomllib.loads(captured.out)["signals"]["yaw_rate"]["signal"] == "YAW_RATE"
    assert "yaw_rate: KINEMATICS.YAW_RATE [deg/s]" in captured.err  # the summary on stderr
    assert main(["draft", str(EXAMPLES / "other_layout.dbc"), "-o", str(tmp_path / "m.toml")]) == 0
    document = tomllib.loads((tmp_path / "m.toml").read_text())
    assert (tmp_path / document["can"]["dbc"]).resolve() == (EXAMPLES / "other_layout.dbc")


def test_the_drafts_reach_over_every_opendbc_dbc(capsys: pytest.CaptureFixture[str]) -> None:
    """tools/draft_coverage.py over the installed opendbc: no DBC makes draft fail, and at
    least the 27 that this change made load as drafted still do (10 before it: the Hyundai
    CAN DBCs wanted a unit, the Honda ones a yaw rate, Ford's the _A_ names)."""
    from conftest import load_tool

    assert load_tool("draft_coverage").main() == 0
    lines = capsys.readouterr().out.splitlines()
    loads = {line.split()[0] for line in lines[:-1] if line.endswith("loads as drafted")}
    for name in ("hyundai_kia_generic", "honda_civic_hatchback_ex_2017_can_generated",
                 "ford_lincoln_base_pt", "vw_meb", "toyota_new_mc_pt_generated"):
        assert name in loads, name
    count = int(lines[-1].split()[0])
    assert count == len(loads) >= 27, lines[-1]
