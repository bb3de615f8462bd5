"""A first mapping of a car's DBC, drafted from its signal names and units.

For each input role the signal whose name says what it is (the names published DBCs give:
opendbc's English ones, VW's German ``LWI_Lenkradwinkel`` / ``ESP_Gierrate``, Hyundai's
``SAS_Angle`` / ``YAW_RATE`` / ``WHL_SpdRLVal`` ...) and whose unit gives its scale to SI;
a sign bit beside it (VW's ``VZ`` signals) becomes ``reverse_signal``; the checksum family
of an opendbc DBC comes from its name as opendbc's own parser picks it (opendbc/can/dbc.py,
``get_checksum_state``). It is a draft, and says so: which candidate is the car's sensor,
and every sign, are for ``smo-can inspect`` to confirm on a capture.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import textwrap
from dataclasses import dataclass

from cantools.database.can import Database, Message, Signal

from smo_can.can.checksums import (
    CHECKSUM_NAME,
    HYUNDAI_BIT_COUNT_COUNTER,
    HYUNDAI_BIT_COUNT_FRAME,
    HYUNDAI_CHECKED_FRAMES,
    make_checksum,
    signal_bits,
)
from smo_can.can.dbc import OPENDBC_PREFIX
from smo_can.can.ranges import raw_span
from smo_can.errors import ConfigError

G = 9.80665
"""Standard gravity [m/s^2]: a signal in g."""
DEG = math.pi / 180.0

UNIT_SCALES: dict[str, float] = {
    "deg": DEG, "degree": DEG, "degrees": DEG, "°": DEG, "unit_degreofarc": DEG,
    "radians": 1.0, "rad/sec": 1.0,
    "deg/s": DEG, "degree/s": DEG, "°/s": DEG, "º/s": DEG, "deg/sec": DEG, "degs": DEG,
    "deg/sek": DEG, "grad/s": DEG, "grad/sec": DEG, "unit_degreofarcpersecon": DEG,
    "unit_degreepersecond": DEG, "unit_degree": DEG, "°grad": DEG, "°grad/s": DEG,
    "degrees/second": DEG, "degrees/sec": DEG, "degré/s": DEG,
    "rad": 1.0, "rad/s": 1.0, "radians/second": 1.0, "radians/sec": 1.0,
    "g": G, "unit_forceofgravi": G,
    "m/s^2": 1.0, "m/s2": 1.0, "m/s²": 1.0, "m/s/s": 1.0, "mps2": 1.0, "m/s**2": 1.0,
    "unit_meterpersecondsquar": 1.0, "unit_meterpersecsquar": 1.0,
    "unit_meterpersecsquare": 1.0, "unit_meterpersecon_squar": 1.0,
    "unit_meterpersecon2": 1.0, "unit_meterperseconsquar": 1.0,
    "unit_meterpersquaresecond": 1.0, "meters/sec/sec": 1.0,
    "km/h": 1 / 3.6, "kph": 1 / 3.6, "kmh": 1 / 3.6, "km^h": 1 / 3.6,
    "unit_kilometerperhour": 1 / 3.6, "unit_kilometerperhou": 1 / 3.6, "km / h": 1 / 3.6,
    "km/hr": 1 / 3.6,
    "m/s": 1.0, "mph": 0.44704,
}
"""SI factor of the units DBCs write (lower case), by what the unit is of. German DBCs
write degrees as "Grad" (VW PQ's ``°Grad``, GM's ``grad/s``), French ones as "degré"."""

_ROLE_NAMES: dict[str, tuple[str, str]] = {
    # role: (a name that is it, a name that is something else beside it)
    "steering_wheel_angle": (
        r"(steer|str|sas|lwi|wheel).*(angle|angl|winkel)|^sas_angle$|lenkradwinkel"
        r"|^stepincomp_an_est$|(^|_)(lrw|blw)(_|$)|steer\w*position",
        r"rate|speed|spd|geschw|req|cmd|target|torque|trq|desired|limit|fraction|offset|ofs"
        r"|complement"
        r"|vz|qbit|qf|stat|sta$|valid|sign|max|min|delta|road|tire|lka|lkas|eps_|hud|_v$"),
    "yaw_rate": (
        r"yaw|gier|lacet",
        r"acc|req|cmd|target|offset|ofs|bias|stat|sta$|qf|qbit|valid|_v$|_ub$|vz|raw|brut|sanity"
        r"|plaus|msalgn|trlr|hitch|stability|index|lin|comp|desired|calc|cnt|_no_|roll"),
    "lateral_acceleration": (
        r"lat\w*acc|(^|_)acc(el)?_?lat|accel_?y$|acc_?y$|querbeschl|^veh_?lat\w*_a_actl$",
        r"stat|sta$|qf|qbit|valid|_v$|raw|offset|req|cmd|target|clean|related|obj|pos|vel"
        r"|group|vz|yaw|jerk"),
    "longitudinal_acceleration": (
        r"lon\w*acc|(^|_)acc(el)?_?lon|accel_?x$|acc_?x$|laengsbeschl|langsbeschl"
        r"|^veh_?long\w*_a_actl$",
        r"stat|sta$|qf|qbit|valid|_v$|raw|offset|req|cmd|target|related|obj|pos|vel|group"
        r"|vz|pedal|jerk|max|min"),
    "vehicle_speed": (
        r"^(vehicle_?speed|veh_?speed|vehspd|speed|esp_v_signal|v_signal|vspd|veh_?spd"
        r"|vehiclespeed|veh_v_actlbrk)$",
        r"req|cmd|target|set|limit|hud|max|min"),
}
"""Patterns (case-insensitive) of the signal names of each role, and of the names beside
them that are not the role (a rate, a request, a status, a quality bit ...). Ford names an
acceleration ``_A_`` (``VehLat_A_Actl``), an angular rate ``_W_``. A cluster's
displayed speed (Hyundai's CF_Clu_Vanz) is not among them: it reads a few percent high."""
_ACCELEROMETER = r"g_?sensor|(^|_)accel(_|$)|imu"
"""Messages of an accelerometer, whose signals may be named by their axis alone."""
_AXIS = {"lateral_acceleration": r"^lat(eral)?$", "longitudinal_acceleration": r"^lon(g|gitudinal)?$"}
"""An accelerometer's signal names by axis alone (Subaru's G_Sensor.Lateral / Longitudinal)."""
_NEVER = r"crc|checksum|chksum|counter|alive|reserv|unknown|new_signal|accumul"
"""Names no role has."""
_OTHER_SENDERS = r"radar|object|point|target|navi|ascm|(^|_)(acc|scc|lkas?|adas|cam)(_|$)"
"""Messages of other ECUs than the car's own sensors: a radar's targets, an ACC or lane
keeping module's requests, a navigation unit's gyro."""
_SENSOR_MESSAGES = (r"esc|esp|abs|brake|bremse|sas|lwi|kinematics|yrs|imu|dynamic|steer|wheel"
                    r"|accel")
"""Messages of the ESC, its sensor cluster or the steering angle sensor: first."""
_CANONICAL: dict[str, str] = {
    "steering_wheel_angle": r"^(steer(ing)?_?(wheel_?)?angle|sas_angle|lwi_lenkradwinkel)$",
    "yaw_rate": r"^(yaw_?rate|esp_gierrate|yrs_yawrate)$",
    "lateral_acceleration": r"^(lat(eral)?_?accel(eration)?|accel_y|esp_querbeschleunigung)$",
    "longitudinal_acceleration": r"^(lon(g|gitudinal)?_?accel(eration)?|accel_x|esp_laengsbeschl)$",
    "vehicle_speed": r"^(vehicle_?speed|speed|esp_v_signal)$",
}
"""The names a role's own signal most often has: before any other candidate."""

_WHEEL_SPEED = r"(?i)(wheel|whl|rad)\w*(speed|spd|geschw|vel)|(speed|spd)\w*(wheel|whl)"
DIMENSIONS: dict[str, tuple[float, ...]] = {
    "steering_wheel_angle": (DEG, 1.0),
    "yaw_rate": (DEG, 1.0),
    "lateral_acceleration": (G, 1.0),
    "longitudinal_acceleration": (G, 1.0),
    "vehicle_speed": (1 / 3.6, 1.0, 0.44704),
}
"""The SI factors a role's unit may have: a unit of another quantity is not the role's."""

FULL_SCALES: dict[str, tuple[tuple[str, float, float, float], ...]] = {
    # role: (unit, SI factor, smallest and largest full scale a sensor has in that unit)
    "steering_wheel_angle": (("deg", DEG, 90.0, 10000.0), ("rad", 1.0, 2.0, 60.0)),
    "yaw_rate": (("deg/s", DEG, 20.0, 1000.0), ("rad/s", 1.0, 0.5, 10.0)),
    "lateral_acceleration": (("m/s^2", 1.0, 5.0, 400.0), ("g", G, 0.8, 4.0)),
    "longitudinal_acceleration": (("m/s^2", 1.0, 5.0, 400.0), ("g", G, 0.8, 4.0)),
}
"""The unit a signal the DBC gives no unit is in, told by its full scale (the largest value
its bits can carry): a steering angle sensor spans 1.5 to 9 turns each way (+-540 .. 3276
deg, +-9 .. 57 rad), a yaw-rate sensor +-40 .. 300 deg/s (+-0.7 .. 5 rad/s), an
accelerometer +-1.3 .. 4 g (+-10 .. 40 m/s^2): each role's two units lie 57x or 9.8x apart,
with no full scale in both windows. A vehicle speed is not told this way (km/h and mph
overlap)."""

CHECKSUM_FAMILIES: tuple[tuple[tuple[str, ...], str], ...] = (
    (("honda_", "acura_"), "honda"),
    (("toyota_", "lexus_"), "toyota"),
    (("hyundai_canfd_generated",), "hyundai-canfd"),
    (("hyundai_kia_generic", "hyundai_2015_ccan"), "hyundai"),
    (("fca_giorgio",), "fca-giorgio"),
    (("vw_pq",), "xor"),
    (("vw_mqb", "vw_mqbevo", "vw_meb"), "autosar-p2"),
)
"""opendbc's checksum of a DBC by its name's start, for its signals named CHECKSUM (as
opendbc/can/dbc.py picks it; Hyundai's classic CAN checksums are not its parser's but its
safety's, on the frames ``HYUNDAI_CHECKED_FRAMES``, their checksum signals named otherwise);
VW's data ID lists are opendbc's own
(``VOLKSWAGEN_MQB_MEB_CONSTANTS``, opendbc/car/volkswagen/mqbcan.py)."""


@dataclass(frozen=True)
class KnownDecoding:
    """A role whose bits a published DBC names as something else, decoded as they are known
    to be: ``per_count`` [SI] per raw count of ``signal``, 0 at ``zero_count``."""

    starts: tuple[str, ...]
    """The opendbc DBC names it holds for (their start)."""
    role: str
    message: str
    signal: str
    length: int
    """The signal's bits in those DBCs (another layout: not these bits)."""
    per_count: float
    zero_count: int
    note: str


KNOWN_DECODINGS = (
    KnownDecoding(
        ("honda_", "acura_"), "yaw_rate", "KINEMATICS", "LAT_ACCEL", 10, -0.244 * math.pi / 180.0,
        513, "opendbc's Honda DBCs name these bits LAT_ACCEL (a factor that cannot be right: "
        "-512 .. -491.5 m/s^2); openpilot forks decode them as the yaw rate, 0.244 deg/s per "
        "count, 0 at count 513, positive clockwise (dbc/examples/"
        "honda_civic_hatchback_ex_2017_can.toml): NOT YET CHECKED on a capture"),
)
"""Roles no signal name gives, where the bits are known (a Honda's yaw rate)."""


@dataclass(frozen=True)
class Candidate:
    """One signal that may be a role."""

    message: str
    signal: str
    unit: str
    scale: float | None
    """SI per DBC unit (None: a unit not known here)."""
    reverse_signal: str | None = None
    """The sign bit beside it (1 is negative), if any: VW's ``VZ_<name>``,
    ``<ECU>_VZ_<name>``, ``<name>_VZ`` (EML_06.Yaw_Rate_VZ), ``<name>_Sign``
    (ESC_50.Yaw_Rate_Sign, MEB), ``<name>Sign`` (PQ's LH3_BLWSign); beside an unsigned one,
    also ``<ECU>_Vorzeichen`` (PQ's BR5_Vorzeichen, one bit) or ``Vorzeichen_<name>``."""
    fraction: str | None = None
    """A finer part beside it, summed with it (Toyota's STEER_ANGLE + STEER_FRACTION)."""
    negated: bool = False
    """Its name says clockwise or to the right (``_CW``, ``RIGHT``): the scale is negative."""
    full_scale: float | None = None
    """Where the DBC gives no unit and ``scale`` is assumed from the signal's full scale
    (FULL_SCALES): that full scale [DBC value]; None: the unit is the DBC's."""
    offset: float = 0.0
    """SI offset (a known decoding of bits the DBC names otherwise: KNOWN_DECODINGS)."""
    note: str | None = None
    """Where the decoding comes from, for a comment (KNOWN_DECODINGS)."""
    doubt: str | None = None
    """The DBC's own comment on the signal where it doubts its scale (fca_giorgio's
    ``"scale TBD"``, ``"scale estimated"``): said beside the scale, and in the summary."""

    @property
    def unit_said(self) -> str:
        """The unit, as a comment or summary says it."""
        if self.full_scale is not None:
            return f"no unit: {self.unit} assumed from its span +-{self.full_scale:g}"
        return re.sub(r"\s+", " ", self.unit) or "no unit"

    @property
    def where(self) -> str:
        return f"{self.message}.{self.signal}"


@dataclass(frozen=True)
class RoleDraft:
    role: str
    chosen: Candidate | None
    others: tuple[Candidate, ...]


@dataclass(frozen=True)
class MessageDraft:
    message: str
    crc: str
    counter: str | None
    algorithm: str | None
    """The family (None: a CHECKSUM whose family is not known from the DBC's name)."""
    data_id_list: tuple[int, ...] = ()
    """autosar-p2's 16 data IDs."""
    note: str = ""
    """A comment on what is left unchecked (none: empty)."""


@dataclass(frozen=True)
class Draft:
    dbc: str
    """How the DBC is named in the mapping (a path or ``opendbc:NAME``)."""
    roles: tuple[RoleDraft, ...]
    messages: tuple[MessageDraft, ...]

    def role(self, name: str) -> RoleDraft | None:
        return next((r for r in self.roles if r.role == name), None)


def wheel_position(name: str, left: bool) -> bool:
    """The signal name says rear left (``RL``, German ``HL``) or rear right (``RR``, ``HR``):
    ``WHEEL_SPEED_RL``, ``WHL_SPD_RR``, ``WHL_SpdRLVal``, ``ESP_HL_Radgeschw_02``."""
    tags = ("RL", "HL") if left else ("RR", "HR")
    return any(re.search(rf"(^|_|[a-z]){tag}(_|$|\d|[A-Z][a-z])", name) for tag in tags)


def unit_scale(signal: Signal) -> float | None:
    """SI per DBC unit of ``signal`` (None: its unit is not known here)."""
    return UNIT_SCALES.get((signal.unit or "").strip().lower())


def full_scale(signal: Signal) -> float | None:
    """The largest magnitude ``signal``'s bits carry [DBC value] (None: a float signal)."""
    span = raw_span(signal)
    return None if span is None else max(abs(span.low), abs(span.high))


def assumed_unit(role: str, signal: Signal) -> tuple[str, float, float] | None:
    """(unit, SI factor, full scale) of a signal of ``role`` the DBC gives no unit, from its
    full scale (FULL_SCALES); None: the DBC gives a unit, the signal is raw counts (factor
    1: Toyota's older KINEMATICS.YAW_RATE, 0.244 deg/s per count), a float, or its full
    scale is in no window or the role has none."""
    if (signal.unit or "").strip() or signal.scale == 1:
        return None
    top = full_scale(signal)
    if top is None:
        return None
    return next(((unit, factor, top) for unit, factor, low, high in FULL_SCALES.get(role, ())
                 if low <= top <= high), None)


def _is(pattern: str, name: str) -> bool:
    return re.search(pattern, name, re.IGNORECASE) is not None


_DOUBT = r"(?i)\b(tbd|todo|estimated?|guess(ed)?|unknown|unsure|not sure|unverified|maybe|probably)\b|\?"
"""A DBC comment that doubts its signal's decoding."""


def _sign_bit(message: Message, signal: Signal) -> str | None:
    """The sign bit beside ``signal`` (see :attr:`Candidate.reverse_signal`), if any."""
    names = {s.name for s in message.signals}
    signs = (f"VZ_{signal.name}", re.sub(r"^([A-Z]+_)", r"\1VZ_", signal.name),
             f"{signal.name}_VZ", f"{signal.name}_Sign", f"{signal.name}Sign")
    named = next((n for n in signs if n in names and n != signal.name), None)
    if named is not None or signal.is_signed:
        return named
    prefix = re.match(r"^[A-Za-z0-9]+_", signal.name)
    for other in message.signals:
        lone = prefix is not None and other.name == f"{prefix.group(0)}Vorzeichen"
        if other.length == 1 and (lone or re.fullmatch(
                rf"(?i)vorzeichen_{re.escape(signal.name)}_*", other.name)):
            return str(other.name)
    return None


def _candidate(message: Message, signal: Signal, role: str | None = None) -> Candidate:
    names = {s.name for s in message.signals}
    reverse = _sign_bit(message, signal)
    fraction: str | None = re.sub(r"(?i)angle", "FRACTION", signal.name)
    if fraction not in names or fraction == signal.name:
        fraction = None
    negated = _is(r"(^|_)(cw|right|rechts)(_|$)", signal.name)
    comment = " ".join(str(signal.comment or "").split())
    doubt = comment[:120] if re.search(_DOUBT, comment) else None
    assumed = None if role is None else assumed_unit(role, signal)
    if assumed is not None:
        unit, factor, top = assumed
        return Candidate(message.name, signal.name, unit, factor, reverse, fraction, negated, top,
                         doubt=doubt)
    return Candidate(message.name, signal.name, signal.unit or "", unit_scale(signal), reverse,
                     fraction, negated, doubt=doubt)


def _fits(role: str, candidate: Candidate) -> bool:
    """Its unit is of the role's quantity, or unknown (then the draft says to give a scale)."""
    return candidate.scale is None or any(
        math.isclose(candidate.scale, s) for s in DIMENSIONS[role])


def _rank(role: str, message: Message, signal: Signal, candidate: Candidate
          ) -> tuple[bool, bool, bool, bool, bool, int]:
    """Best first: a message not named for something else (STEER_TORQUE_SENSOR,
    STEER_RATE), the role's most common name, a sensor's message, a unit the DBC gives, one
    its span tells, a real sensor's resolution (more bits)."""
    return (_is(_ROLE_NAMES[role][1], message.name), not _is(_CANONICAL[role], signal.name),
            not _is(_SENSOR_MESSAGES, message.name), candidate.scale is None,
            candidate.full_scale is not None, -int(signal.length))


def role_candidates(database: Database, role: str) -> list[Candidate]:
    """The signals of ``database`` whose name and unit say they are ``role``, best first."""
    wanted, other = _ROLE_NAMES[role]
    found = []
    for message in database.messages:
        if _is(_OTHER_SENDERS, message.name):
            continue
        by_axis = role in _AXIS and _is(_ACCELEROMETER, message.name)
        for signal in message.signals:
            named = _is(wanted, signal.name) or (by_axis and _is(_AXIS[role], signal.name))
            if (signal.length < 6 or not named or _is(other, signal.name)
                    or _is(_NEVER, signal.name)):
                continue
            candidate = _candidate(message, signal, role)
            if _fits(role, candidate):
                found.append((_rank(role, message, signal, candidate), candidate))
    ranked = [c for _, c in sorted(found, key=lambda item: item[0])]
    # of two in one message, the one the DBC gives a unit first, in the place the first of
    # them had (GM's YawRate2 [grad/s] before YawRate, whose factor 0.625 spans +-1280)
    places: dict[str, list[int]] = {}
    for place, candidate in enumerate(ranked):
        places.setdefault(candidate.message, []).append(place)
    out = list(ranked)
    for spots in places.values():
        own = sorted((ranked[k] for k in spots), key=lambda c: c.scale is None)
        for spot, candidate in zip(spots, own, strict=True):
            out[spot] = candidate
    return out


def rear_wheel_candidates(database: Database) -> list[tuple[Candidate, Candidate]]:
    """(rear left, rear right) wheel speeds in one message, named as such, in a speed unit."""
    pairs = []
    for message in database.messages:
        speeds = [s for s in message.signals if re.search(_WHEEL_SPEED, s.name)
                  and s.length >= 6 and unit_scale(s) in DIMENSIONS["vehicle_speed"]]
        lefts = [s for s in speeds if wheel_position(s.name, True)]
        rights = [s for s in speeds if wheel_position(s.name, False)]
        if len(lefts) == 1 and len(rights) == 1:
            pairs.append((_candidate(message, lefts[0]), _candidate(message, rights[0])))
    return pairs


def _family(dbc: str) -> str | None:
    if not dbc.startswith(OPENDBC_PREFIX):
        return None
    name = dbc.removeprefix(OPENDBC_PREFIX)
    return next((family for starts, family in CHECKSUM_FAMILIES if name.startswith(starts)),
                None)


def _vw_data_ids(frame_id: int) -> tuple[int, ...]:
    """opendbc's data ID list of a VW MQB / MEB message (empty: none, or no opendbc)."""
    try:
        from opendbc.car.volkswagen.mqbcan import VOLKSWAGEN_MQB_MEB_CONSTANTS
    except ImportError:
        return ()
    return tuple(VOLKSWAGEN_MQB_MEB_CONSTANTS.get(frame_id, ()))


def _message_draft(message: Message, family: str | None) -> MessageDraft | None:
    if family == "hyundai":
        return _hyundai_message_draft(message)
    names = {s.name for s in message.signals}
    crc = next((n for n in ("CHECKSUM", "Checksum", "CRC") if n in names), None)
    counter = next((n for n in ("COUNTER", "Counter") if n in names), None)
    if crc is None:
        return None
    data_ids = _vw_data_ids(int(message.frame_id)) if family == "autosar-p2" else ()
    if crc != "CHECKSUM" or (family == "autosar-p2" and len(data_ids) != 16):
        family = None
    return MessageDraft(message.name, crc, counter if family not in (None, "toyota") else None,
                        family, data_ids if family == "autosar-p2" else ())


def _hyundai_message_draft(message: Message) -> MessageDraft | None:
    """The ``"hyundai"`` checksum of a frame opendbc's safety checks, on the first of its
    checksum signals that fits (WHL_SPD11's low half); another frame's checksum is left as a
    comment (opendbc knows its family no more than we do). WHL_SPD11's alive counter is split
    over two signals, which a mapping's ``counter`` cannot join: its low half, a 2-bit count
    of its own, is the counter (a repeated frame is caught, not a jump of 4). opendbc checks
    neither on its legacy cars (``hyundaiLegacy``): the note says so."""
    names = [s.name for s in message.signals if CHECKSUM_NAME.search(s.name)]
    if not names:
        return None
    if int(message.frame_id) not in HYUNDAI_CHECKED_FRAMES:
        return MessageDraft(message.name, names[0], None, None)
    for name in names:
        try:
            make_checksum(algorithm="hyundai", message=message, crc_signal=name, where="draft")
        except ConfigError:
            continue
        if int(message.frame_id) != HYUNDAI_BIT_COUNT_FRAME:
            return MessageDraft(message.name, name, None, "hyundai")
        low = next((s.name for s in message.signals
                    if signal_bits(s) == HYUNDAI_BIT_COUNT_COUNTER[:2]), None)
        return MessageDraft(message.name, name, low, "hyundai", note=(
            "the alive counter's low 2 bits (its high 2, at the top of byte 3, are not "
            "joined to them):\n# a repeated frame is refused, and so is the first after 3 "
            "lost in a row.\n# opendbc's legacy cars (LEGACY_SAFETY_MODE_CAR: Elantra, "
            "Genesis, G70, G80, Ioniq EV Ltd,\n# Ioniq HEV 2022, Veloster, Ceed, Optima) send "
            "neither: if inspect finds them standing still,\n# remove counter and crc")
            if low is not None else "")
    return MessageDraft(message.name, names[0], None, None)


def known_decoding(database: Database, dbc: str, role: str) -> Candidate | None:
    """``role`` in bits ``database`` names otherwise, where KNOWN_DECODINGS knows them."""
    name = dbc.removeprefix(OPENDBC_PREFIX) if dbc.startswith(OPENDBC_PREFIX) else None
    for known in KNOWN_DECODINGS:
        if known.role != role or name is None or not name.startswith(known.starts):
            continue
        try:
            signal = database.get_message_by_name(known.message).get_signal_by_name(known.signal)
        except KeyError:
            continue
        if signal.length != known.length:
            continue
        # SI = per_count (raw - zero), raw = (value - offset) / factor
        scale = known.per_count / float(signal.scale)
        offset = -known.per_count * (float(signal.offset) / float(signal.scale) + known.zero_count)
        return Candidate(known.message, known.signal, f"{known.signal}'s bits, decoded as known",
                         scale, offset=offset, note=known.note)
    return None


def draft_mapping(database: Database, dbc: str) -> Draft:
    """The draft of a mapping of ``database`` (named ``dbc`` in the mapping's ``[can]``)."""
    roles = []
    for role in ("steering_wheel_angle", "yaw_rate", "lateral_acceleration",
                 "longitudinal_acceleration", "vehicle_speed"):
        found = role_candidates(database, role)
        known = None if found else known_decoding(database, dbc, role)
        found = [known] if known is not None else found
        roles.append(RoleDraft(role, found[0] if found else None, tuple(found[1:4])))
    decoded = {r.chosen.where for r in roles if r.chosen is not None and r.chosen.note}
    if decoded:  # bits known to be one role are no other's candidate
        roles = [RoleDraft(r.role, r.chosen, tuple(c for c in r.others if c.where not in decoded))
                 for r in roles]
    wheels = rear_wheel_candidates(database)
    speed = roles[-1]
    if wheels and (speed.chosen is None or speed.chosen.scale is None):
        # the speed from the rear wheels' mean (known units), as for a car without one
        roles[-1:] = [RoleDraft("wheel_speed_rear_left", wheels[0][0], ()),
                      RoleDraft("wheel_speed_rear_right", wheels[0][1], ())]
    used = {r.chosen.message for r in roles if r.chosen is not None}
    family = _family(dbc)
    messages = tuple(d for m in database.messages if m.name in used
                     if (d := _message_draft(m, family)) is not None)
    return Draft(dbc, tuple(roles), messages)


def draft_toml(draft: Draft) -> str:
    """The mapping TOML of a draft, with what is not checked said in comments."""
    lines = [
        f"# Drafted by smo-can draft from {draft.dbc}:",
        "# each signal chosen by its name and unit. NOT CHECKED: which candidate is the car's",
        "# sensor, and every sign. Next: a capture of the car, then",
        "#   smo-can inspect CAPTURE.log --config THIS.toml --vehicle YOUR-CAR.toml",
        "",
        "[can]",
        f"dbc = {_string(draft.dbc)}",
    ]
    for message in draft.messages:
        lines += ["", f"[messages.{_key(message.message)}]"]
        if message.counter is not None:
            lines.append(f"counter = {_string(message.counter)}")
        if message.algorithm is not None:
            lines += [f"crc = {_string(message.crc)}",
                      f"crc_algorithm = {_string(message.algorithm)}"]
            if message.data_id_list:
                lines.append("data_id_list = [" + ", ".join(f"0x{v:02X}" for v in
                                                          message.data_id_list) + "]")
        else:
            lines.append(f"# crc = {_string(message.crc)}   # its family: smo-can inspect "
                         "names it on a capture")
        if message.note:
            lines.append(f"# {message.note}")
    for role in draft.roles:
        lines.append("")
        if role.chosen is None:
            lines += [f"# [signals.{role.role}]: no signal of the DBC is named as one: map it "
                      "by hand (README, Your car)"]
            continue
        lines += [f"[signals.{role.role}]", *_signal_lines(role.chosen)]
        lines += [f"# or: {c.where} [{c.unit_said}]" for c in role.others]
    body = "\n".join(lines) + "\n"
    return body + f"{FINGERPRINT_MARK}{_fingerprint(body)}\n"


FINGERPRINT_MARK = "# unedited draft: "
"""The start of a draft's last line, followed by a digest of everything before it: a draft an
older smo-can wrote and nobody edited may be replaced by a new draft (its text differs)."""


def _fingerprint(body: str) -> str:
    """The digest [16 hex digits] a draft's last line carries of its ``body``."""
    return hashlib.sha256(body.encode("utf-8")).hexdigest()[:16]


def is_unedited_draft(text: str) -> bool:
    """Whether ``text`` is a draft exactly as :func:`draft_toml` wrote it (any version that
    signs its drafts): its last line's digest is that of the lines before it."""
    body, mark, rest = text.rpartition(FINGERPRINT_MARK)
    return bool(mark) and body.endswith("\n") and rest == f"{_fingerprint(body)}\n"


def replaces_draft(new: str, old: str) -> bool:
    """Whether the draft ``new`` may replace the file text ``old``: an unedited draft of the
    same DBC (its first line names it), written by another version (a draft of another
    car's DBC is a mapping of its own: a kept draft inspect confirmed)."""
    return is_unedited_draft(old) and old.partition("\n")[0] == new.partition("\n")[0]


def _string(text: str) -> str:
    """A TOML basic string (JSON's escapes are TOML's)."""
    return json.dumps(text, ensure_ascii=False)


def _key(name: str) -> str:
    """A TOML key: bare where it can be, else quoted."""
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else _string(name)


UNKNOWN_SCALE = "SI per DBC unit: its unit is not known here"
"""What a draft writes as the scale of a signal whose unit it does not know: a string, which
the mapping loader refuses with the key named, so that the draft is not run as if 1."""


def _signal_lines(candidate: Candidate) -> list[str]:
    unit = candidate.unit_said
    signal = (f"[{_string(candidate.signal)}, {_string(candidate.fraction)}]   # summed"
              if candidate.fraction else _string(candidate.signal))
    lines = [f"message = {_string(candidate.message)}", f"signal = {signal}"]
    sign = -1.0 if candidate.negated else 1.0
    said = "negated: its name says clockwise / right" if candidate.negated else "not checked"
    if candidate.scale is None:
        lines.append(f"scale = {_string(UNKNOWN_SCALE)}   # [{unit}]: give it, a number"
                     + ("; negative: its name says clockwise / right" if candidate.negated else ""))
    elif sign * candidate.scale != 1.0:
        lines.append(f"scale = {sign * candidate.scale!r}   # [{unit}] -> SI; the sign {said}")
    else:
        lines.append(f"# [{unit}]: SI already; the sign not checked")
    if candidate.offset:
        lines.append(f"offset = {candidate.offset!r}")
    if candidate.full_scale is not None:
        lines.append("# the unit is not checked either: smo-can inspect's gain check on a capture "
                     "says if it is not")
    if candidate.note is not None:
        lines += [f"# {line}" for line in textwrap.wrap(candidate.note, 88)]
    if candidate.doubt is not None:
        lines += [f"# {line}" for line in textwrap.wrap(
            f"the DBC's comment on it: {candidate.doubt!r}: its author was not sure of the "
            "decoding; smo-can inspect's gain check on a capture tells", 88)]
    if candidate.reverse_signal is not None:
        lines += [f"reverse_signal = {_string(candidate.reverse_signal)}",
                  "reverse_value = 1   # 1: negative (a sign bit); not checked",
                  "forward_value = 0"]
    return lines
