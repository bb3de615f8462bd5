"""The opendbc example mappings (dbc/examples/*.toml) against opendbc's own packer and parser.

Frames are made by opendbc's CANPacker (opendbc 0.3.1, opendbc/can/packer.py), which sets the
alive counter and computes the checksum itself for these DBCs (toyota_checksum,
honda_checksum, volkswagen_mqb_meb_checksum with VOLKSWAGEN_MQB_MEB_CONSTANTS): what a real
car's ECU sends. The expected role values are the conversions the TOMLs' comments document
(degrees -> radians, km/h -> m/s, the sign bits and flipped axes), written out here and not
taken from the mappings' scales. The other direction: frames written by smo-can's
InputEncoder (csv2log's) must be read by opendbc's CANParser (checksum and counter checked)
as the values that were encoded.

Counters: Honda's are 2 bits and VW's 4 bits; every sequence is FRAMES (20) frames long, so
it passes every value of a 4-bit counter and wraps Honda's five times.
"""

from __future__ import annotations

import functools
import importlib.util
import math
import tomllib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from smo_can.can.config import CanConfig, load_can_config, parse_can_config
from smo_can.can.decoder import InputDecoder
from smo_can.can.input_encoder import InputEncoder

opendbc = pytest.importorskip("opendbc")
from opendbc.can import CANPacker, CANParser  # noqa: E402
from opendbc.can.packer import set_value  # noqa: E402
from opendbc.can.parser import get_raw_value  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "dbc" / "examples"
FRAMES = 20
"""Frames of each message in a sequence (>= 16: every 4-bit counter value, Honda's wraps)."""
PERIOD = 0.01
"""[s] between two frames of one message in the sequences (and the period given to the
encoder's config)."""
DEG = math.pi / 180.0
KMH = 1.0 / 3.6
G = 9.80665

Expected = dict[str, tuple[float, float]]
"""role -> (SI value by the documented conversion, tolerance: half an LSB, or ~0 on the grid)."""
Packed = tuple[str, dict[str, float], Expected]
"""(message, the values given to the packer [DBC units], the roles expected from it)."""
BusValues = dict[str, dict[str, tuple[float, float]]]
"""message -> signal -> (the DBC value opendbc's parser must read, tolerance)."""

EXACT = 1e-9


def sign(k: int) -> float:
    """-1 for even k, +1 for odd: consecutive frames carry both signs."""
    return 1.0 if k % 2 else -1.0


# ----------------------------------------------------------------------------- Toyota


def toyota_frames(k: int) -> list[Packed]:
    """Frame k of each mapped message of toyota_new_mc_pt.toml; k = 0 is the named example
    (STEER_ANGLE -12 + STEER_FRACTION -0.3 deg, ACCEL_Y +2 m/s^2 right, 50 km/h)."""
    s = sign(k)
    angle = s * 1.5 * (8 + k)              # STEER_ANGLE: 1.5 deg steps
    fraction = s * 0.1 * ((3 + k) % 8)     # STEER_FRACTION: 0.1 deg, |.| <= 0.7
    yaw = s * (5.0 + 3.0 * k)              # deg/s, positive left
    accel_y = -s * (2.0 + 0.4 * k)         # m/s^2, positive RIGHT on this car
    accel_x = s * (1.0 + 0.3 * k)          # m/s^2, positive BACKWARD on this car
    speed = 50.0 + 7.0 * k                 # km/h
    return [
        ("STEER_ANGLE_SENSOR",
         {"STEER_ANGLE": angle, "STEER_FRACTION": fraction, "STEER_RATE": -s * 100.0},
         {"steering_wheel_angle": ((angle + fraction) * DEG, EXACT)}),
        ("KINEMATICS", {"YAW_RATE": yaw, "ACCEL_Y": accel_y, "ACCEL_X": accel_x},
         {"yaw_rate": (yaw * DEG, 0.122 * DEG),
          "lateral_acceleration": (-accel_y, 0.03589 / 2),
          "longitudinal_acceleration": (-accel_x, 0.03589 / 2)}),
        ("SPEED", {"SPEED": speed, "ENCODER": k % 256},
         {"vehicle_speed": (speed * KMH, 0.005 * KMH)}),
    ]


def toyota_bus(values: dict[str, float]) -> BusValues:
    """What opendbc must read from frames of the role values (SI)."""
    return {
        "STEER_ANGLE_SENSOR": {"STEER_ANGLE+STEER_FRACTION":
                               (values["steering_wheel_angle"] / DEG, 0.05 + EXACT)},
        "KINEMATICS": {"YAW_RATE": (values["yaw_rate"] / DEG, 0.122 + EXACT),
                       "ACCEL_Y": (-values["lateral_acceleration"], 0.03589 / 2),
                       "ACCEL_X": (-values["longitudinal_acceleration"], 0.03589 / 2)},
        "SPEED": {"SPEED": (values["vehicle_speed"] / KMH, 0.005 + EXACT)},
    }


# ----------------------------------------------------------------------------- Honda

HONDA_YAW_ZERO = 513
"""The count of KINEMATICS bits 7|10 ("LAT_ACCEL") that is 0 deg/s."""
HONDA_YAW_STEP = -0.244
"""deg/s per count, positive left (each count is 0.244 deg/s clockwise)."""


def honda_yaw_count(data: bytes) -> int:
    """The 10 raw bits 7|10 (big-endian) of a KINEMATICS frame, read without the DBC."""
    return (data[0] << 2) | (data[1] >> 6)


def honda_lat_accel(count: int) -> float:
    """The DBC value of KINEMATICS.LAT_ACCEL (factor 0.02, offset -512) of a raw count."""
    return count * 0.02 - 512.0


def honda_frames(k: int) -> list[Packed]:
    """Frame k of each mapped message of honda_civic_hatchback_ex_2017_can.toml, COUNTER
    k mod 4; k = 0 carries the yaw count 513 + 41 (-10.004 deg/s). Decoys (the other angle,
    the other speed) carry other values, so a mapping on the wrong signal fails."""
    s = sign(k)
    counter = float(k % 4)
    angle = s * (30.0 + 12.3 * (k // 2))          # deg, positive left (DBC factor -0.1)
    counts = -s * 41 * (1 + k // 2)               # yaw counts from 513
    lat = s * 0.0015 * (1000 + 37 * k)            # m/s^2 (0.0015 per bit)
    lon = -s * 0.0015 * (500 + 29 * k)
    speed = 50.0 + 9.37 * k                       # km/h
    return [
        ("STEERING_SENSORS",
         {"STEER_ANGLE": angle, "STEER_WHEEL_ANGLE": -angle / 2, "STEER_ANGLE_RATE": s * 90.0,
          "COUNTER": counter},
         {"steering_wheel_angle": (angle * DEG, 0.05 * DEG)}),
        ("KINEMATICS",
         {"LAT_ACCEL": honda_lat_accel(HONDA_YAW_ZERO + counts), "LONG_ACCEL": s * 0.5,
          "COUNTER": counter},
         {"yaw_rate": (HONDA_YAW_STEP * counts * DEG, EXACT)}),
        ("VEHICLE_DYNAMICS", {"LAT_ACCEL": lat, "LONG_ACCEL": lon, "COUNTER": counter},
         {"lateral_acceleration": (lat, EXACT), "longitudinal_acceleration": (lon, EXACT)}),
        ("ENGINE_DATA",
         {"XMISSION_SPEED": speed, "XMISSION_SPEED2": speed + 20.0, "ENGINE_RPM": 2000.0 + k,
          "COUNTER": counter},
         {"vehicle_speed": (speed * KMH, 0.005 * KMH)}),
    ]


def honda_bus(values: dict[str, float]) -> BusValues:
    """What opendbc must read from frames of the role values (SI); the yaw rate as the count
    of the LAT_ACCEL bits."""
    return {
        "STEERING_SENSORS": {"STEER_ANGLE": (values["steering_wheel_angle"] / DEG, 0.05 + EXACT)},
        "KINEMATICS": {"yaw count": (HONDA_YAW_ZERO + values["yaw_rate"] / DEG / HONDA_YAW_STEP,
                                     0.5 + EXACT)},
        "VEHICLE_DYNAMICS": {"LAT_ACCEL": (values["lateral_acceleration"], 0.00075 + EXACT),
                             "LONG_ACCEL": (values["longitudinal_acceleration"], 0.00075 + EXACT)},
        "ENGINE_DATA": {"XMISSION_SPEED": (values["vehicle_speed"] / KMH, 0.005 + EXACT)},
    }


# ----------------------------------------------------------------------------- VW MQB


def vw_frames(k: int) -> list[Packed]:
    """Frame k of each mapped message of vw_mqb.toml, COUNTER k mod 16, quality bits 0;
    k = 0: LWI_Lenkradwinkel 30 with VZ 1 (-30 deg), k = 1: 30 with VZ 0 (+30 deg);
    ESP_Querbeschleunigung 0.2 g at k = 0. The steering rate's sign bit is the opposite of
    the angle's (a mapping on the wrong sign bit fails)."""
    counter = float(k % 16)
    angle = 30.0 + 17.3 * (k // 2)                # deg, magnitude
    angle_vz = 1.0 if k % 2 == 0 else 0.0         # 1: to the right (negative)
    yaw = 5.0 + 4.1 * k                           # deg/s, magnitude
    yaw_vz = float((k // 2) % 2)                  # 1: clockwise (negative)
    lat_g = -sign(k) * (0.2 + 0.03 * k)           # g
    lon = sign(k) * (1.0 + 0.5 * k)               # m/s^2
    speed = 50.0 + 11.1 * k                       # km/h
    return [
        ("LWI_01",
         {"LWI_Lenkradwinkel": angle, "LWI_VZ_Lenkradwinkel": angle_vz,
          "LWI_Lenkradw_Geschw": 100.0, "LWI_VZ_Lenkradw_Geschw": 1.0 - angle_vz,
          "LWI_QBit_Lenkradwinkel": 0.0, "COUNTER": counter},
         {"steering_wheel_angle": ((-angle if angle_vz else angle) * DEG, EXACT)}),
        ("ESP_02",
         {"ESP_Gierrate": yaw, "ESP_VZ_Gierrate": yaw_vz, "ESP_Querbeschleunigung": lat_g,
          "ESP_Laengsbeschl": lon, "ESP_QBit_Gierrate": 0.0, "COUNTER": counter},
         {"yaw_rate": ((-yaw if yaw_vz else yaw) * DEG, 0.005 * DEG),
          "lateral_acceleration": (lat_g * G, 0.005 * G),
          "longitudinal_acceleration": (lon, 0.03125 / 2)}),
        ("ESP_21", {"ESP_v_Signal": speed, "COUNTER": counter},
         {"vehicle_speed": (speed * KMH, 0.005 * KMH)}),
    ]


def vw_bus(values: dict[str, float]) -> BusValues:
    """What opendbc must read from frames of the role values (SI): magnitudes and sign bits,
    the quality bits 0."""
    swa, yaw = values["steering_wheel_angle"], values["yaw_rate"]
    return {
        "LWI_01": {"LWI_Lenkradwinkel": (abs(swa) / DEG, 0.05 + EXACT),
                   "LWI_VZ_Lenkradwinkel": (1.0 if swa < 0 else 0.0, 0.0),
                   "LWI_QBit_Lenkradwinkel": (0.0, 0.0)},
        "ESP_02": {"ESP_Gierrate": (abs(yaw) / DEG, 0.005 + EXACT),
                   "ESP_VZ_Gierrate": (1.0 if yaw < 0 else 0.0, 0.0),
                   "ESP_QBit_Gierrate": (0.0, 0.0),
                   "ESP_Querbeschleunigung": (values["lateral_acceleration"] / G, 0.005 + EXACT),
                   "ESP_Laengsbeschl": (values["longitudinal_acceleration"], 0.03125 / 2)},
        "ESP_21": {"ESP_v_Signal": (values["vehicle_speed"] / KMH, 0.005 + EXACT)},
    }


# ----------------------------------------------------------------------------- Hyundai CAN FD


def hyundai_frames(k: int) -> list[Packed]:
    """Frame k of each mapped message of hyundai_canfd.toml (CAN FD, 16 to 32 bytes),
    COUNTER k where the message has one; k = 0: -12.3 deg, -0.2 g, rear wheels 48 / 52 km/h.
    The front wheels and the steering rate carry other values (a mapping on the wrong
    signal fails)."""
    s = sign(k)
    angle = s * (12.3 + 7.7 * k)                  # deg, positive left
    yaw = -s * (3.0 + 1.1 * k)                    # deg/s
    lat_g = s * (0.2 + 0.031 * k)                 # g
    lon_g = -s * (0.05 + 0.02 * k)                # g
    left, right = 48.0 + 3.0 * k, 52.0 + 3.0 * k  # km/h
    return [
        ("STEERING_SENSORS", {"STEERING_ANGLE": angle, "STEERING_RATE": 40.0, "COUNTER": k},
         {"steering_wheel_angle": (angle * DEG, 0.05 * DEG)}),
        ("ESC_02_10ms", {"ESC_YawRtVal": yaw, "ESC_LatAccelVal": lat_g, "ESC_LongAccelVal": lon_g},
         {"yaw_rate": (yaw * DEG, 0.0025 * DEG),
          "lateral_acceleration": (lat_g * G, 0.000127465 / 2 * G),
          "longitudinal_acceleration": (lon_g * G, 0.000127465 / 2 * G)}),
        ("WHEEL_SPEEDS", {"WHL_SpdRLVal": left, "WHL_SpdRRVal": right, "WHL_SpdFLVal": 90.0,
                          "WHL_SpdFRVal": 10.0, "COUNTER": k},
         {"wheel_speed_rear_left": (left * KMH, 0.03125 / 2 * KMH),
          "wheel_speed_rear_right": (right * KMH, 0.03125 / 2 * KMH)}),
    ]


def hyundai_bus(values: dict[str, float]) -> BusValues:
    """What opendbc must read from frames of the role values (SI)."""
    return {
        "STEERING_SENSORS": {"STEERING_ANGLE": (values["steering_wheel_angle"] / DEG,
                                                0.05 + EXACT)},
        "ESC_02_10ms": {"ESC_YawRtVal": (values["yaw_rate"] / DEG, 0.0025 + EXACT),
                        "ESC_LatAccelVal": (values["lateral_acceleration"] / G, 0.000064),
                        "ESC_LongAccelVal": (values["longitudinal_acceleration"] / G, 0.000064)},
        "WHEEL_SPEEDS": {"WHL_SpdRLVal": (values["wheel_speed_rear_left"] / KMH, 0.015625 + EXACT),
                         "WHL_SpdRRVal": (values["wheel_speed_rear_right"] / KMH,
                                          0.015625 + EXACT)},
    }


# ----------------------------------------------------------------------------- FCA Giorgio


def fca_frames(k: int) -> list[Packed]:
    """Frame k of each mapped message of fca_giorgio.toml, COUNTER k mod 16; k = 0:
    -20 deg, a_y -1.5 m/s^2, yaw -0.14 rad/s (YAW_RATE's factor is negative: its raw
    count rises to the right). The front wheels carry other values."""
    s = sign(k)
    counter = float(k % 16)
    angle = s * (20.0 + 9.3 * k)                  # deg
    yaw = s * (0.14 + 0.0281 * k)                 # rad/s
    lat = s * (1.5 + 0.37 * k)                    # m/s^2
    lon = -s * (0.5 + 0.21 * k)                   # m/s^2
    left, right = 10.0 + 1.7 * k, 10.5 + 1.7 * k  # m/s
    return [
        ("EPS_1", {"STEERING_ANGLE": angle, "COUNTER": counter},
         {"steering_wheel_angle": (angle * DEG, 0.05 * DEG + EXACT)}),
        ("ABS_2", {"YAW_RATE": yaw, "LATERAL_ACCEL": lat, "LONG_ACCEL": lon, "COUNTER": counter},
         {"yaw_rate": (yaw, 0.0007 + EXACT), "lateral_acceleration": (lat, 0.005 + EXACT),
          "longitudinal_acceleration": (lon, 0.005 + EXACT)}),
        ("ABS_1", {"WHEEL_SPEED_RL": left, "WHEEL_SPEED_RR": right, "WHEEL_SPEED_FL": 30.0,
                   "WHEEL_SPEED_FR": 1.0, "COUNTER": counter},
         {"wheel_speed_rear_left": (left, 0.0085 + EXACT),
          "wheel_speed_rear_right": (right, 0.0085 + EXACT)}),
    ]


def fca_bus(values: dict[str, float]) -> BusValues:
    """What opendbc must read from frames of the role values (SI)."""
    return {
        "EPS_1": {"STEERING_ANGLE": (values["steering_wheel_angle"] / DEG, 0.05 + EXACT)},
        "ABS_2": {"YAW_RATE": (values["yaw_rate"], 0.0007 + EXACT),
                  "LATERAL_ACCEL": (values["lateral_acceleration"], 0.005 + EXACT),
                  "LONG_ACCEL": (values["longitudinal_acceleration"], 0.005 + EXACT)},
        "ABS_1": {"WHEEL_SPEED_RL": (values["wheel_speed_rear_left"], 0.0085 + EXACT),
                  "WHEEL_SPEED_RR": (values["wheel_speed_rear_right"], 0.0085 + EXACT)},
    }


# ----------------------------------------------------------------------------- platforms


@dataclass(frozen=True)
class Platform:
    toml: str
    dbc: str
    """opendbc's name of the DBC (the packer's and the parser's)."""
    frames: Callable[[int], list[Packed]]
    bus: Callable[[dict[str, float]], BusValues]
    resolution: dict[str, float]
    """role -> half the SI step of its signal(s): how far a value encoded and decoded again
    may be off."""


def resolution(swa_deg: float, yaw_deg: float, lat: float, lon: float,
               speed_kmh: float = 0.005) -> dict[str, float]:
    """Half-LSB tolerances (+ float slack) of the roles; speeds (the vehicle's or the
    wheels') in ``speed_kmh``."""
    speed = speed_kmh * KMH + EXACT
    return {"steering_wheel_angle": swa_deg * DEG + EXACT, "yaw_rate": yaw_deg * DEG + EXACT,
            "lateral_acceleration": lat + EXACT, "longitudinal_acceleration": lon + EXACT,
            "vehicle_speed": speed, "wheel_speed_rear_left": speed,
            "wheel_speed_rear_right": speed}


TOYOTA = Platform("toyota_new_mc_pt", "toyota_new_mc_pt_generated", toyota_frames, toyota_bus,
                  resolution(0.05, 0.122, 0.03589 / 2, 0.03589 / 2))
HONDA = Platform("honda_civic_hatchback_ex_2017_can", "honda_civic_hatchback_ex_2017_can_generated",
                 honda_frames, honda_bus, resolution(0.05, 0.122, 0.00075, 0.00075))
VW = Platform("vw_mqb", "vw_mqb", vw_frames, vw_bus, resolution(0.05, 0.005, 0.005 * G, 0.03125 / 2))
HYUNDAI = Platform("hyundai_canfd", "hyundai_canfd_generated", hyundai_frames, hyundai_bus,
                   resolution(0.05, 0.0025, 0.000064 * G, 0.000064 * G, 0.015625))
FCA = Platform("fca_giorgio", "fca_giorgio", fca_frames, fca_bus,
               resolution(0.05, 0.0007 / DEG, 0.005, 0.005, 0.0085 * 3.6))

needs_e2e = pytest.mark.skipif(importlib.util.find_spec("e2e") is None,
                               reason="vw_mqb's autosar-p2 checksums need autosar-e2e")
PLATFORMS = [pytest.param(TOYOTA, id="toyota"), pytest.param(HONDA, id="honda"),
             pytest.param(VW, id="vw", marks=needs_e2e), pytest.param(HYUNDAI, id="hyundai_canfd"),
             pytest.param(FCA, id="fca_giorgio")]
COUNTED = [pytest.param(HONDA, id="honda"), pytest.param(VW, id="vw", marks=needs_e2e),
           pytest.param(FCA, id="fca_giorgio")]


@functools.cache
def config(name: str) -> CanConfig:
    return load_can_config(EXAMPLES / f"{name}.toml")


@functools.cache
def config_with_periods(name: str) -> CanConfig:
    """The example mapping with ``period = PERIOD`` on every mapped message (the DBCs have no
    GenMsgCycleTime: csv2log's encoder needs one, and the decoder's freshness)."""
    path = EXAMPLES / f"{name}.toml"
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    messages = document.setdefault("messages", {})
    for message in config(name).messages:
        messages.setdefault(message, {})["period"] = PERIOD
    return parse_can_config(document, str(path), path.parent)


@functools.cache
def packer(dbc: str) -> CANPacker:
    return CANPacker(dbc)


def pack(platform: Platform, message: str, values: dict[str, float]) -> tuple[int, bytes]:
    address, data, bus = packer(platform.dbc).make_can_msg(message, 0, values)
    assert bus == 0 and data, (message, values)
    return address, data


def sequence(platform: Platform) -> Iterator[tuple[int, float, Packed, int, bytes]]:
    """(k, timestamp, packed, address, data) of FRAMES frames of every mapped message."""
    for k in range(FRAMES):
        for position, packed in enumerate(platform.frames(k)):
            address, data = pack(platform, packed[0], packed[1])
            yield k, k * PERIOD + position * 1e-4, packed, address, data


def parser_for(platform: Platform, messages: Iterable[str]) -> CANParser:
    """opendbc's parser of ``messages`` on bus 0 (checksums and counters checked)."""
    return CANParser(platform.dbc, [(name, 0) for name in messages], 0)


def nanos(timestamp: float) -> int:
    return round(timestamp * 1e9)


def checksum_mask(platform: Platform, message: str) -> bytes:
    """The bits of a message's CHECKSUM, from opendbc's own DBC (its set_value)."""
    msg = packer(platform.dbc).dbc.name_to_msg[message]
    mask = bytearray(msg.size)
    signal = msg.sigs["CHECKSUM"]
    set_value(mask, signal, (1 << signal.size) - 1)
    return bytes(mask)


def flipped(data: bytes, bit: int) -> bytes:
    corrupted = bytearray(data)
    corrupted[bit // 8] ^= 1 << (bit % 8)
    return bytes(corrupted)


def same(a: list[float], b: list[float]) -> bool:
    """Lists equal, NaN equal to NaN."""
    return len(a) == len(b) and all(x == y or (x != x and y != y) for x, y in zip(a, b, strict=True))


def check_roles(decoder: InputDecoder, expected: Expected, where: object) -> None:
    for role, (value, tolerance) in expected.items():
        got = decoder.value(role)
        assert abs(got - value) <= tolerance, (where, role, "expected", value, "got", got)


# ----------------------------------------------------------------------------- 1. loading


def range_warnings(loaded: CanConfig) -> list[str]:
    return [w for w in loaded.warnings if "not used for rejection" in w]


def test_toyota_warns_of_its_decorative_kinematics_ranges_and_pcs_hud() -> None:
    """toyota_new_mc_pt.toml loads; its warnings name the DBC's [0, 65535] ranges of
    KINEMATICS.YAW_RATE / ACCEL_Y / ACCEL_X (offset signals: not used to reject) and only
    those, and the overlapping PCS_HUD that is left out."""
    loaded = config(TOYOTA.toml)
    assert sorted(loaded.inputs) == sorted(["steering_wheel_angle", "yaw_rate",
                                            "lateral_acceleration", "longitudinal_acceleration",
                                            "vehicle_speed"])
    ranges = range_warnings(loaded)
    assert len(ranges) == 3, loaded.warnings
    for signal in ("YAW_RATE", "ACCEL_Y", "ACCEL_X"):
        assert any(w.startswith(f"KINEMATICS.{signal}: DBC range [0, 65535]") for w in ranges), (
            signal, ranges)
    overlapping = [w for w in loaded.warnings if "overlapping" in w]
    assert len(overlapping) == 1 and "PCS_HUD" in overlapping[0], loaded.warnings


def test_honda_warns_of_the_lat_accel_range() -> None:
    """honda_civic_hatchback_ex_2017_can.toml loads; its one range warning is
    KINEMATICS.LAT_ACCEL's [-20, 20] (its bits carry -512..-491.54: read as the yaw rate,
    never rejected by that range)."""
    loaded = config(HONDA.toml)
    ranges = range_warnings(loaded)
    assert len(ranges) == 1, loaded.warnings
    assert ranges[0].startswith("KINEMATICS.LAT_ACCEL: DBC range [-20, 20]"), ranges
    assert "-512" in ranges[0] and "[signals.yaw_rate]" in ranges[0], ranges


@needs_e2e
def test_vw_warns_of_pla_01_and_uses_every_range() -> None:
    """vw_mqb.toml loads; its warnings name the overlapping PLA_01, and no range of a mapped
    signal is decoration (the ranges reject the Init / error raw values)."""
    loaded = config(VW.toml)
    overlapping = [w for w in loaded.warnings if "overlapping" in w]
    assert len(overlapping) == 1 and "PLA_01" in overlapping[0], loaded.warnings
    assert range_warnings(loaded) == [], loaded.warnings


def test_hyundai_canfd_is_read_as_fd_and_warns_of_the_steering_angle_range() -> None:
    """hyundai_canfd.toml loads: every mapped message is CAN FD (16 to 32 bytes, which only
    FD carries; the DBC has no VFrameFormat), the signed STEERING_ANGLE's [0|255] is warned
    as decoration (taken as real it rejected every right turn), SCC_CONTROL is left out."""
    loaded = config(HYUNDAI.toml)
    assert {name: (s.fd, loaded.database.get_message_by_name(name).length)
            for name, s in loaded.messages.items()} == {
        "STEERING_SENSORS": (True, 16), "ESC_02_10ms": (True, 32), "WHEEL_SPEEDS": (True, 24)}
    assert loaded.fd_keys == {(0x125, False), (0xE5, False), (0xA0, False)}
    ranges = range_warnings(loaded)
    assert len(ranges) == 1 and ranges[0].startswith(
        "STEERING_SENSORS.STEERING_ANGLE: DBC range [0, 255] deg not used for rejection"), ranges
    overlapping = [w for w in loaded.warnings if "overlapping" in w]
    assert len(overlapping) == 1 and "SCC_CONTROL" in overlapping[0], loaded.warnings
    short = [m for m in loaded.database.messages if m.length <= 8]
    assert short and not any(m.is_fd for m in short)  # the DBC's 8-byte messages stay classic


def test_fca_giorgio_warns_of_its_raw_limit_ranges() -> None:
    """fca_giorgio.toml loads from the DBC as published (a 29-bit ID written without its
    flag, repaired and named); its four offset signals' raw-limit ranges are warned as
    decoration, and nothing else."""
    loaded = config(FCA.toml)
    ranges = range_warnings(loaded)
    assert sorted(w.split(":")[0] for w in ranges) == [
        "ABS_2.LATERAL_ACCEL", "ABS_2.LONG_ACCEL", "ABS_2.YAW_RATE", "EPS_1.STEERING_ANGLE"]
    assert any("read as 29-bit (CAM_UNKNOWN_6)" in w for w in loaded.warnings), loaded.warnings
    assert not any(s.fd for s in loaded.messages.values())
    assert {s.checksum.algorithm for s in loaded.messages.values() if s.checksum} == {
        "fca-giorgio"}


def test_a_dbc_range_wider_than_the_bits_is_clamped_at_the_bits() -> None:
    """A newcomer's capture of FCA's ABS_6.VEHICLE_SPEED (11 bits of 0.017 m/s, DBC range
    [0|2047]): 56.6 m/s went out wrapped, read back as 21.8. The encoder clamps at what the
    bits carry."""
    from smo_can.can.codec import encodable_range

    database = config(FCA.toml).database
    low, high = encodable_range(database.get_message_by_name("ABS_6"), "VEHICLE_SPEED")
    assert low == pytest.approx(0.0, abs=1e-6) and high == pytest.approx(2047 * 0.017, abs=1e-6)


# ----------------------------------------------------------------------------- 2. decoding


@pytest.mark.parametrize("platform", PLATFORMS)
def test_the_packer_sets_the_counter_and_computes_the_checksum(platform: Platform) -> None:
    """The premise of the other tests: opendbc's make_can_msg writes the COUNTER given and
    computes the CHECKSUM itself (a CHECKSUM passed in is overwritten), for every mapped
    message that has them."""
    dbc = packer(platform.dbc).dbc
    checked = 0
    for k, _, (message, values, _), address, data in sequence(platform):
        msg = dbc.name_to_msg[message]
        if "COUNTER" in msg.sigs:
            counter = msg.sigs["COUNTER"]
            assert get_raw_value(data, counter) == k % (1 << counter.size), (message, k)
        if "CHECKSUM" in msg.sigs:
            signal = msg.sigs["CHECKSUM"]
            _, given_zero = pack(platform, message, {**values, "CHECKSUM": 0.0})
            assert given_zero == data
            assert get_raw_value(data, signal) == signal.calc_checksum(address, signal,
                                                                      bytearray(data))
            checked += 1
    assert checked >= FRAMES, "no checksummed message"


@pytest.mark.parametrize("platform", PLATFORMS)
def test_packer_frames_decode_to_the_documented_values(platform: Platform) -> None:
    """Every mapped message, FRAMES packer-built frames each (both signs, counters passing
    every value and wrapping): each frame is accepted with no reject of any class, and every
    role equals the documented conversion of what was packed (Toyota: STEER_ANGLE +
    STEER_FRACTION in deg, YAW_RATE deg/s left, ACCEL_Y / ACCEL_X negated, km/h; Honda:
    STEER_ANGLE as is, the LAT_ACCEL bits as -0.244 deg/s per count from 513, the
    VEHICLE_DYNAMICS accelerations as is, XMISSION_SPEED km/h; VW: magnitudes negated on
    VZ = 1, g, m/s^2, km/h). opendbc's own parser accepts the same frames."""
    loaded = config(platform.toml)
    decoder = InputDecoder(loaded)
    parser = parser_for(platform, loaded.messages)
    messages: set[str] = set()
    roles: set[str] = set()
    count = 0
    for k, timestamp, (message, _, expected), address, data in sequence(platform):
        assert address == loaded.messages[message].frame_id
        assert decoder.decode(address, data, timestamp, False, loaded.messages[message].fd), (
            message, k, data.hex(), decoder.counters.describe_rejects())
        check_roles(decoder, expected, (message, k, data.hex()))
        assert address in parser.update([nanos(timestamp), [(address, data, 0)]]), (message, k)
        messages.add(message)
        roles |= set(expected)
        count += 1
    assert messages == set(loaded.messages)
    assert roles == set(loaded.inputs)
    assert decoder.counters.rejected == 0, decoder.counters.describe_rejects()
    assert decoder.counters.accepted == count == FRAMES * len(messages)
    assert decoder.counters.ignored == 0
    for message in messages:
        assert parser.message_states[loaded.messages[message].frame_id].counter_fail == 0


def test_toyota_named_conversions() -> None:
    """The named Toyota conversions: STEER_ANGLE -12 + STEER_FRACTION -0.3 deg ->
    radians(-12.3); ACCEL_Y +2 m/s^2 (right) -> lateral_acceleration -2 within one LSB;
    ACCEL_X +1 (backward) -> longitudinal_acceleration -1; YAW_RATE +10 deg/s -> +radians(10)
    within one LSB; SPEED 50 km/h -> 13.89 m/s."""
    decoder = InputDecoder(config(TOYOTA.toml))
    for message, values in (("STEER_ANGLE_SENSOR", {"STEER_ANGLE": -12.0, "STEER_FRACTION": -0.3}),
                            ("KINEMATICS", {"ACCEL_Y": 2.0, "ACCEL_X": 1.0, "YAW_RATE": 10.0}),
                            ("SPEED", {"SPEED": 50.0})):
        address, data = pack(TOYOTA, message, values)
        assert decoder.decode(address, data, 0.0, False), decoder.counters.describe_rejects()
    assert decoder.value("steering_wheel_angle") == pytest.approx(math.radians(-12.3), abs=EXACT)
    assert abs(decoder.value("lateral_acceleration") - -2.0) <= 0.03589
    assert abs(decoder.value("longitudinal_acceleration") - -1.0) <= 0.03589
    assert abs(decoder.value("yaw_rate") - math.radians(10.0)) <= math.radians(0.244)
    assert decoder.value("vehicle_speed") == pytest.approx(13.8889, abs=1e-4)


def test_honda_yaw_rate_from_the_raw_count() -> None:
    """The KINEMATICS "LAT_ACCEL" bits read as the yaw rate: a frame built from the raw count
    (checked in the frame's bits) 513 is 0 rad/s, 513 + 41 is radians(-10.004) (clockwise),
    513 - 41 is radians(+10.004)."""
    decoder = InputDecoder(config(HONDA.toml))
    for counter, (count, degrees) in enumerate(((513, 0.0), (554, -10.004), (472, 10.004))):
        address, data = pack(HONDA, "KINEMATICS",
                             {"LAT_ACCEL": honda_lat_accel(count), "COUNTER": float(counter)})
        assert honda_yaw_count(data) == count, data.hex()
        assert decoder.decode(address, data, counter * PERIOD, False), (
            decoder.counters.describe_rejects())
        assert decoder.value("yaw_rate") == pytest.approx(math.radians(degrees), abs=EXACT), count


@needs_e2e
def test_vw_named_conversions() -> None:
    """The named VW conversions: LWI_Lenkradwinkel 30 with LWI_VZ_Lenkradwinkel 1 ->
    radians(-30), with 0 -> radians(+30); ESP_Gierrate 12.5 with ESP_VZ_Gierrate 1 ->
    radians(-12.5), 0 -> +; ESP_Querbeschleunigung 0.2 g -> 1.96 m/s^2; ESP_v_Signal 50 km/h
    -> 13.89 m/s."""
    decoder = InputDecoder(config(VW.toml))
    for counter, vz in enumerate((1.0, 0.0)):
        for message, values in (
                ("LWI_01", {"LWI_Lenkradwinkel": 30.0, "LWI_VZ_Lenkradwinkel": vz}),
                ("ESP_02", {"ESP_Gierrate": 12.5, "ESP_VZ_Gierrate": vz,
                            "ESP_Querbeschleunigung": 0.2, "ESP_Laengsbeschl": 0.0}),
                ("ESP_21", {"ESP_v_Signal": 50.0})):
            address, data = pack(VW, message, {**values, "COUNTER": float(counter)})
            assert decoder.decode(address, data, counter * PERIOD, False), (
                decoder.counters.describe_rejects())
        direction = -1.0 if vz else 1.0
        assert decoder.value("steering_wheel_angle") == pytest.approx(direction * math.radians(30.0))
        assert decoder.value("yaw_rate") == pytest.approx(direction * math.radians(12.5))
        assert decoder.value("lateral_acceleration") == pytest.approx(1.96133, abs=1e-5)
        assert decoder.value("vehicle_speed") == pytest.approx(13.8889, abs=1e-4)


# ----------------------------------------------------------------------------- 3. E2E


@pytest.mark.parametrize("platform", PLATFORMS)
def test_a_flipped_bit_is_a_crc_reject_and_changes_nothing(platform: Platform) -> None:
    """Before each genuine frame of a checksummed message, the frame with any one bit
    flipped (every bit of the CHECKSUM among them) is rejected as "crc" and changes no value
    nor time; the genuine frame after it is accepted (counter state untouched)."""
    loaded = config(platform.toml)
    decoder = InputDecoder(loaded)
    checksummed = {name for name, settings in loaded.messages.items() if settings.crc}
    assert checksummed
    corrupted = 0
    for k, timestamp, (message, _, expected), address, data in sequence(platform):
        if message in checksummed:
            mask = checksum_mask(platform, message)
            crc_bits = [b for b in range(8 * len(data)) if mask[b // 8] >> (b % 8) & 1]
            assert crc_bits
            for bit in range(8 * len(data)):
                values, updated = list(decoder.values), list(decoder.updated)
                assert not decoder.decode(address, flipped(data, bit), timestamp, False), (
                    message, k, bit)
                assert same(decoder.values, values) and decoder.updated == updated, (message, bit)
                corrupted += 1
                assert decoder.counters.rejects["crc"] == corrupted, (
                    message, k, bit, bit in crc_bits, decoder.counters.describe_rejects())
        assert decoder.decode(address, data, timestamp, False), decoder.counters.describe_rejects()
        check_roles(decoder, expected, (message, k))
    assert decoder.counters.rejected == corrupted
    for message in checksummed:
        assert (("crc", message)) in decoder.counters.details


@pytest.mark.parametrize("platform", COUNTED)
def test_a_repeated_counter_is_a_counter_reject_and_changes_nothing(platform: Platform) -> None:
    """After each genuine frame, a frame that repeats its COUNTER (valid checksum, other
    values) is rejected as "counter" and changes no value; the next count is accepted."""
    loaded = config(platform.toml)
    decoder = InputDecoder(loaded)
    repeats = 0
    for k, timestamp, (message, values, expected), address, data in sequence(platform):
        assert decoder.decode(address, data, timestamp, False), decoder.counters.describe_rejects()
        check_roles(decoder, expected, (message, k))
        other = next(p for p in platform.frames(k + 1) if p[0] == message)[1]
        _, repeat = pack(platform, message, {**other, "COUNTER": values["COUNTER"]})
        assert repeat != data
        before = list(decoder.values)
        assert not decoder.decode(address, repeat, timestamp + 1e-5, False), (message, k)
        assert same(decoder.values, before)
        repeats += 1
        assert decoder.counters.rejects["counter"] == repeats, decoder.counters.describe_rejects()
    assert decoder.counters.rejected == repeats
    for message in loaded.messages:
        assert ("counter", f"{message}.COUNTER") in decoder.counters.details


# ----------------------------------------------------------------------------- 4. VW status / range


def vw_good(k: int) -> dict[str, tuple[int, bytes]]:
    return {message: pack(VW, message, values) for message, values, _ in vw_frames(k)}


@needs_e2e
@pytest.mark.parametrize(("message", "qbit", "roles"), [
    ("LWI_01", "LWI_QBit_Lenkradwinkel", ["steering_wheel_angle"]),
    ("ESP_02", "ESP_QBit_Gierrate",
     ["yaw_rate", "lateral_acceleration", "longitudinal_acceleration"]),
])
def test_vw_a_quality_bit_faults_the_message_roles(message: str, qbit: str,
                                                   roles: list[str]) -> None:
    """A frame whose quality bit is 1 (valid checksum and counter) is a "status" reject: it
    faults every role of its message at once (status_faulted, faulted_roles, stale_roles)
    and no other role, and keeps the values; the next frame with the bit 0 clears it."""
    decoder = InputDecoder(config_with_periods(VW.toml))
    timestamp = 0.0
    for k in range(4):
        timestamp = k * PERIOD
        for address, data in vw_good(k).values():
            assert decoder.decode(address, data, timestamp, False)
    assert decoder.stale_roles(timestamp) == [] and decoder.faulted_roles() == []
    values = list(decoder.values)
    bad = next(p for p in vw_frames(4) if p[0] == message)[1]
    address, data = pack(VW, message, {**bad, qbit: 1.0})
    assert not decoder.decode(address, data, timestamp, False)
    assert decoder.counters.rejects["status"] == 1 and decoder.counters.rejected == 1
    assert decoder.counters.details[("status", f"{message}.{qbit}")].count == 1
    assert decoder.faulted_roles() == roles
    assert [decoder.roles[i] for i, f in enumerate(decoder.status_faulted) if f] == roles
    assert decoder.stale_roles(timestamp) == roles
    assert same(decoder.values, values)
    good = next(p for p in vw_frames(5) if p[0] == message)
    address, data = pack(VW, message, good[1])
    assert decoder.decode(address, data, timestamp + PERIOD, False)
    assert decoder.faulted_roles() == [] and decoder.stale_roles(timestamp + PERIOD) == []
    check_roles(decoder, good[2], message)


@needs_e2e
@pytest.mark.parametrize(("message", "signal", "start", "bits", "bad", "top", "role", "si"), [
    ("LWI_01", "LWI_Lenkradwinkel", 16, 13, (819.0, 819.1), 800.0, "steering_wheel_angle",
     math.radians(800.0)),
    ("ESP_21", "ESP_v_Signal", 32, 16, (655.33, 655.34, 655.35), 655.32, "vehicle_speed",
     655.32 / 3.6),
])
def test_vw_init_and_error_values_are_range_rejects(
        message: str, signal: str, start: int, bits: int, bad: tuple[float, ...], top: float,
        role: str, si: float) -> None:
    """The raw Init / error values (LWI_Lenkradwinkel 8190 / 8191 = 819.0 / 819.1 deg,
    ESP_v_Signal 65533..65535 = 655.33..655.35 km/h) are "range" rejects that keep the last
    value; the DBC's top value (800 deg, 655.32 km/h) is accepted."""
    decoder = InputDecoder(config(VW.toml))
    counter = 0
    base = next(p for p in vw_frames(1) if p[0] == message)[1]  # VZ 0: positive

    def frame(value: float) -> tuple[int, bytes]:
        nonlocal counter
        address, data = pack(VW, message, {**base, signal: value, "COUNTER": float(counter % 16)})
        counter += 1
        return address, data

    address, data = frame(top)
    assert decoder.decode(address, data, 0.0, False), decoder.counters.describe_rejects()
    assert decoder.value(role) == pytest.approx(si)
    for rejects, value in enumerate(bad, start=1):
        address, data = frame(value)
        raw = (int.from_bytes(data, "little") >> start) & ((1 << bits) - 1)
        assert raw == round(value * 100 if bits == 16 else value * 10), data.hex()
        assert not decoder.decode(address, data, counter * PERIOD, False), value
        assert decoder.counters.rejects["range"] == rejects == decoder.counters.rejected
        assert decoder.value(role) == pytest.approx(si)
    assert decoder.counters.details[("range", f"{message}.{signal}")].count == len(bad)


# ----------------------------------------------------------------------------- encoder


def role_sequence(k: int) -> dict[str, float]:
    """Role values (SI) of frame k, both signs."""
    s = sign(k)
    return {
        "steering_wheel_angle": s * math.radians(5.0 + 13.7 * k),
        "yaw_rate": -s * math.radians(2.0 + 1.9 * k),
        "lateral_acceleration": s * (0.5 + 0.4 * k),
        "longitudinal_acceleration": -s * (0.3 + 0.25 * k),
        "vehicle_speed": 2.0 + 1.7 * k,
        "wheel_speed_rear_left": 1.9 + 1.7 * k,
        "wheel_speed_rear_right": 2.1 + 1.7 * k,
    }


def read_back(vl: dict[str, float], name: str) -> float:
    """What opendbc's parser read: a signal, a sum (``A+B``) or the Honda yaw count."""
    if name == "yaw count":
        return (vl["LAT_ACCEL"] + 512.0) / 0.02
    return sum(vl[part] for part in name.split("+"))


@pytest.mark.parametrize("platform", PLATFORMS)
def test_the_input_encoder_writes_frames_opendbc_reads(platform: Platform) -> None:
    """smo-can's InputEncoder (csv2log's, on the mapping with periods) writes frames that
    opendbc's CANParser accepts (checksum and counter in sequence from the second frame on)
    and reads as the encoded values by the documented conversion (Toyota: STEER_ANGLE +
    STEER_FRACTION = degrees, ACCEL_Y = -a_y; Honda: the yaw count 513 - deg/s / 0.244; VW:
    magnitude and sign bit, g); smo-can's decoder reads them back within half an LSB."""
    loaded = config_with_periods(platform.toml)
    encoder = InputEncoder(loaded)
    periods = encoder.periods()
    assert periods == {(s.frame_id, s.extended): PERIOD for s in loaded.messages.values()}
    decoder = InputDecoder(loaded)
    parser = parser_for(platform, loaded.messages)
    for k in range(FRAMES):
        values = role_sequence(k)
        expected = platform.bus(values)
        for message, settings in loaded.messages.items():
            timestamp = k * PERIOD
            data = encoder.encode((settings.frame_id, settings.extended), values)
            assert settings.frame_id in parser.update(
                [nanos(timestamp), [(settings.frame_id, data, 0)]]), (message, k, data.hex())
            state = parser.message_states[settings.frame_id]
            assert k == 0 or state.counter_fail == 0, (message, k, "opendbc: counter")
            vl = parser.vl[message]
            for name, (value, tolerance) in expected[message].items():
                got = read_back(vl, name)
                assert abs(got - value) <= tolerance, (message, k, name, "expected", value,
                                                       "opendbc read", got)
            assert decoder.decode(settings.frame_id, data, timestamp, False, settings.fd), (
                message, k, decoder.counters.describe_rejects())
        for role in loaded.inputs:
            value, got = values[role], decoder.value(role)
            assert abs(got - value) <= platform.resolution[role], (role, k, value, got)
    assert decoder.counters.rejected == 0
    assert set(expected) == set(loaded.messages)
