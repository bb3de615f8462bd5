"""SMO_Trust: the bounds, road friction and friction utilization on the bus, in the replay
trace, the estimate CSV, log2csv --estimates and the demo's line; an output DBC without it."""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

from smo_can.can.codec import OutputEncoder
from smo_can.can.config import load_can_config, load_default_can_config
from smo_can.can.drive_log import estimates_from_frames, frames_from_drive
from smo_can.can.e2e import CounterCheck, frame_checksum
from smo_can.can.replay import replay
from smo_can.can.schema import TRUST_MESSAGE
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.cli.subparsers import demo
from smo_can.cli.subparsers import replay as replay_verb
from smo_can.errors import ConfigError
from smo_can.estimation.records import Estimate, Estimator, SensorSample
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive, write_drive_csv
from smo_can.io.estimate_csv import ESTIMATE_COLUMNS, TRACE_COLUMNS, read_estimate_csv
from smo_can.io.logs import frame, open_log_writer, read_log
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.sim.maneuvers import vehicle_config_for

ROOT = Path(__file__).resolve().parents[1]
DBC = ROOT / "dbc" / "smo_can.dbc"
CONFIG = load_default_can_config()
TRUST_ID = 0x302
ESTIMATE_ID = 0x300
TRUST_COLUMNS = ("rear_slip_angle_bound", "body_slip_angle_bound", "road_friction",
                 "friction_utilization")
STEP = math.radians(0.01)
"""The bounds' resolution on the bus [rad]."""
DATABASE = cantools.database.load_file(str(DBC), strict=True)
TRUST = DATABASE.get_message_by_name("SMO_Trust")


def estimate(**changes: float) -> Estimate:
    base = dict(lateral_velocity=-0.8, yaw_rate=0.3, body_slip_angle=-0.05, rear_slip_angle=-0.08,
                front_slip_angle=0.02, front_cornering_stiffness=90000.0,
                rear_cornering_stiffness=120000.0, virtual_lateral_velocity=-0.8,
                lateral_acceleration_bias=0.12, bank_angle=0.012, valid=True,
                rear_slip_angle_bound=math.radians(0.4), body_slip_angle_bound=math.radians(0.25),
                road_friction=0.35, friction_utilization=0.72)
    base.update(changes)
    return Estimate(**base)  # type: ignore[arg-type]


def raw(data: bytes) -> dict[str, int]:
    assert data[7] == frame_checksum(TRUST_ID, data, 7)
    return TRUST.decode(data, decode_choices=False, scaling=False)  # type: ignore[return-value]


def decoded(frames: list[tuple[int, bytes]]) -> dict[str, np.ndarray]:
    """Estimate frames + their SMO_Trust frames through the capture decoder (log2csv's)."""
    messages = [frame(i, d, 0.01 * k, "can0") for k, (i, d) in enumerate(frames)]
    result = estimates_from_frames(messages, CONFIG)
    assert result.rejected == 0
    return result.trace.columns


def test_the_dbc_has_smo_trust_with_notavailable_values() -> None:
    assert TRUST.frame_id == 770 and TRUST.length == 8 and TRUST.senders == ["SMO"]
    assert TRUST.cycle_time == DATABASE.get_message_by_name("SMO_Estimate").cycle_time == 10
    layout = {s.name: (s.start, s.length, s.is_signed, s.scale, s.minimum, s.maximum, s.choices)
              for s in TRUST.signals}
    assert [layout[name][0] for name in ("RearSlipAngleBound", "BodySlipAngleBound",
                                         "RoadFriction", "FrictionUtilization")] == [0, 12, 24, 32]
    for name in ("RearSlipAngleBound", "BodySlipAngleBound"):
        _, length, signed, scale, low, high, choices = layout[name]
        assert (length, signed, scale, low, high) == (12, False, 0.01, 0, 40.94)
        assert {k: str(v) for k, v in choices.items()} == {4095: "NotAvailable"}
        assert TRUST.get_signal_by_name(name).unit == "deg"
        assert "95%" in TRUST.get_signal_by_name(name).comment
    for name in ("RoadFriction", "FrictionUtilization"):
        _, length, signed, scale, low, high, choices = layout[name]
        assert (length, signed, scale, low, high) == (8, False, 0.01, 0, 2.54)
        assert {k: str(v) for k, v in choices.items()} == {255: "NotAvailable"}
        assert TRUST.get_signal_by_name(name).comment
    # the E2E signals where every SMO frame has them
    assert layout["AliveCounter"][:2] == (52, 4) and layout["Checksum"][:2] == (56, 8)
    assert CONFIG.output_messages[TRUST_MESSAGE].period == 0.01


def test_round_trip_rounds_bounds_up_and_clamps_them_to_the_top() -> None:
    encoder = OutputEncoder(CONFIG)
    assert encoder.has_trust and encoder.trust_id == TRUST_ID
    rng = np.random.default_rng(5)
    for _ in range(300):
        values = estimate(rear_slip_angle_bound=float(rng.uniform(0.0, 0.7)),
                          body_slip_angle_bound=float(rng.uniform(0.0, 0.7)),
                          road_friction=float(rng.uniform(0.0, 2.54)),
                          friction_utilization=float(rng.uniform(0.0, 2.54)))
        back = decoded([encoder.estimate_frame(values, False, False),
                        encoder.trust_frame(values, True)])
        for name in ("rear_slip_angle_bound", "body_slip_angle_bound"):
            sent = getattr(values, name)
            # never smaller than it is, at most one step larger
            assert sent <= back[name][0] < sent + STEP + 1e-12
        assert back["road_friction"][0] == pytest.approx(values.road_friction, abs=0.005 + 1e-12)
        assert back["friction_utilization"][0] == pytest.approx(values.friction_utilization,
                                                                abs=0.005 + 1e-12)
    # a bound on the grid is not moved up a step by the last bits of its float
    assert raw(encoder.trust_frame(estimate(), True)[1])["RearSlipAngleBound"] == 40
    # too large: the top of the range, never the NotAvailable value or a wrapped raw value
    for bound in (math.radians(40.95), math.radians(60.0), 1e9, math.inf):
        data = encoder.trust_frame(estimate(rear_slip_angle_bound=bound,
                                            body_slip_angle_bound=bound), True)[1]
        assert raw(data)["RearSlipAngleBound"] == raw(data)["BodySlipAngleBound"] == 4094
    data = encoder.trust_frame(estimate(road_friction=3.0, friction_utilization=7.5), True)[1]
    assert (raw(data)["RoadFriction"], raw(data)["FrictionUtilization"]) == (254, 254)
    back = decoded([encoder.estimate_frame(estimate(), False, False),
                    encoder.trust_frame(estimate(rear_slip_angle_bound=1.0), True)])
    assert back["rear_slip_angle_bound"][0] == pytest.approx(math.radians(40.94))


@pytest.mark.parametrize(
    "changes",
    [dict(rear_slip_angle_bound=math.nan, body_slip_angle_bound=math.nan, road_friction=math.nan,
          friction_utilization=math.nan),
     dict(rear_slip_angle_bound=-0.01, body_slip_angle_bound=-math.inf, road_friction=-0.2,
          friction_utilization=-1.0),
     dict(road_friction=math.inf, friction_utilization=-math.inf,
          rear_slip_angle_bound=math.nan, body_slip_angle_bound=-1.0)],
    ids=["nan", "negative", "infinite"],
)
def test_nan_and_nonsense_go_out_as_notavailable_and_decode_as_nan(changes: dict[str, float]
                                                                   ) -> None:
    encoder = OutputEncoder(CONFIG)
    values = estimate(**changes)
    data = encoder.trust_frame(values, True)[1]
    assert raw(data) | {"AliveCounter": 0, "Checksum": 0} == {
        "RearSlipAngleBound": 4095, "BodySlipAngleBound": 4095, "RoadFriction": 255,
        "FrictionUtilization": 255, "AliveCounter": 0, "Checksum": 0}
    back = decoded([encoder.estimate_frame(values, False, False), (TRUST_ID, data)])
    assert all(np.isnan(back[name][0]) for name in TRUST_COLUMNS)


def test_an_estimate_that_is_not_valid_sends_every_value_notavailable() -> None:
    encoder = OutputEncoder(CONFIG)
    data = encoder.trust_frame(estimate(), False)[1]
    assert raw(data)["RearSlipAngleBound"] == 4095 and raw(data)["RoadFriction"] == 255
    assert raw(data)["BodySlipAngleBound"] == 4095 and raw(data)["FrictionUtilization"] == 255


def test_counter_and_checksum_pass_the_e2e_checks() -> None:
    encoder = OutputEncoder(CONFIG)
    check = CounterCheck(16, 0)  # no missed frame tolerated
    counters = []
    for k in range(40):
        data = encoder.trust_frame(estimate(road_friction=0.01 * k), k % 3 != 0)[1]
        assert data[7] == frame_checksum(TRUST_ID, data, 7)
        counters.append(data[6] >> 4)
        assert check.accept(data[6] >> 4)
    assert counters[:18] == [*range(16), 0, 1]
    # a flipped bit fails the checksum: the capture decoder counts it and keeps NaN
    good = encoder.estimate_frame(estimate(), False, False)
    for byte in range(8):
        data = bytearray(encoder.trust_frame(estimate(), True)[1])
        data[byte] ^= 0x10
        messages = [frame(*good, 0.0, "can0"), frame(TRUST_ID, bytes(data), 0.0, "can0")]
        result = estimates_from_frames(messages, CONFIG)
        assert result.rejected == 1
        assert np.isnan(result.trace.columns["road_friction"][0])


class Scripted:
    """An estimator whose every output field differs per step (and from every other field)."""

    name = "scripted"

    def __init__(self) -> None:
        self.steps = 0

    def reset(self) -> None:
        self.steps = 0

    def step(self, sample: SensorSample, dt: float) -> Estimate:
        k = self.steps
        self.steps += 1
        if not sample.is_finite():
            return estimate(valid=False)
        values = {name: 0.001 * (i + 1) + 1e-5 * (k % 97) for i, name in enumerate(TRACE_COLUMNS)}
        values["front_cornering_stiffness"] = 90000.0 + k
        values["rear_cornering_stiffness"] = 120000.0 + k
        values["rear_slip_angle_bound"] = 0.002 + 0.0005 * (k % 20)
        values["road_friction"] = math.nan if k % 3 == 0 else 0.3 + 0.01 * (k % 7)
        return Estimate(valid=True, yaw_rate=sample.yaw_rate, **values)


def smooth_drive(seconds: float = 3.0) -> Drive:
    t = np.arange(0.0, seconds, 0.01)
    return Drive(t, 0.3 * np.sin(t), 0.1 * np.sin(t), 1.5 * np.sin(t), np.zeros_like(t),
                 np.full_like(t, 15.0), reference={}, name="smooth")


def _replay(estimator: Estimator, seconds: float = 3.0) -> tuple[object, TickProcessor]:
    processor = TickProcessor(CONFIG, estimator, rate=100.0, minimum_speed=3.0)
    messages = [frame(i, d, t, "can0")
                for t, i, d in frames_from_drive(smooth_drive(seconds), CONFIG)]
    return replay(messages, processor), processor


def test_replay_trace_holds_every_estimate_field_and_the_frames_carry_them() -> None:
    result, processor = _replay(Scripted())
    trace = result.trace  # type: ignore[attr-defined]
    # each column is its own field of the Estimate (in TRACE_COLUMNS order, none shifted)
    valid = trace.valid > 0.5
    assert valid.sum() > 200
    for i, name in enumerate(TRACE_COLUMNS):
        if name in ("front_cornering_stiffness", "rear_cornering_stiffness", "road_friction",
                    "rear_slip_angle_bound"):
            continue
        column = trace.columns[name][valid]
        assert np.all((column >= 0.001 * (i + 1)) & (column < 0.001 * (i + 1) + 0.00097)), name
    assert np.isnan(trace.columns["road_friction"][valid]).sum() > 50
    # one SMO_Trust per SMO_Estimate, right after it; the frames decode to the trace's values
    frames = result.output_frames  # type: ignore[attr-defined]
    ids = [i for _, i, _ in frames]
    assert ids.count(TRUST_ID) == ids.count(ESTIMATE_ID) == processor.counters.ticks
    assert all(ids[k + 1] == TRUST_ID for k, i in enumerate(ids) if i == ESTIMATE_ID)
    back = estimates_from_frames([frame(i, d, t, "can0") for t, i, d in frames], CONFIG).trace
    assert np.array_equal(back.valid, trace.valid)
    bound, sent = back.columns["rear_slip_angle_bound"], trace.columns["rear_slip_angle_bound"]
    assert np.all((bound[valid] >= sent[valid]) & (bound[valid] < sent[valid] + STEP + 1e-12))
    friction = back.columns["road_friction"]
    assert np.array_equal(np.isnan(friction[valid]), np.isnan(trace.columns["road_friction"][valid]))
    assert np.nanmax(np.abs(friction - trace.columns["road_friction"])[valid]) <= 0.005 + 1e-12
    assert np.all(np.isnan(np.column_stack([back.columns[c][~valid] for c in TRUST_COLUMNS])))
    # the last frames when stopping: SMO_Trust too, nothing available
    final = processor.final_frames()
    assert [i for i, _ in final] == [ESTIMATE_ID, TRUST_ID, 0x301]
    assert raw(final[1][1])["RoadFriction"] == 255


def test_a_capture_pairs_each_trust_frame_with_its_estimate_frame_and_an_old_log_gives_nan(
) -> None:
    result, _ = _replay(Scripted())
    frames = result.output_frames  # type: ignore[attr-defined]
    # a live capture: each frame a few microseconds after the one before
    messages = [frame(i, d, t + 1e-5 * k, "can0") for k, (t, i, d) in enumerate(frames)]
    back = estimates_from_frames(messages, CONFIG).trace
    sent = result.trace.columns["rear_slip_angle_bound"]  # type: ignore[attr-defined]
    valid = back.valid > 0.5
    bound = back.columns["rear_slip_angle_bound"]
    assert np.all((bound[valid] >= sent[valid]) & (bound[valid] < sent[valid] + STEP + 1e-12))
    # a lost SMO_Trust frame: that row holds the one before (fresh), its neighbours their own
    lost = next(k for k, (_, i, _) in enumerate(frames) if i == TRUST_ID and k > 200)
    row = sum(1 for _, i, _ in frames[:lost] if i == ESTIMATE_ID) - 1
    held = estimates_from_frames(messages[:lost] + messages[lost + 1:], CONFIG).trace
    column = held.columns["rear_slip_angle_bound"]
    assert column[row] == bound[row - 1] and column[row + 1] == bound[row + 1]
    # a log from before SMO_Trust existed: the columns are NaN, the others unchanged
    old = estimates_from_frames([m for m in messages if m.arbitration_id != TRUST_ID], CONFIG).trace
    for name in TRUST_COLUMNS:
        assert np.all(np.isnan(old.columns[name]))
    for name in ("lateral_velocity", "rear_slip_angle", "front_cornering_stiffness"):
        assert np.array_equal(old.columns[name], back.columns[name], equal_nan=True)
    # SMO_Trust frames that stop: the values go stale after 4 periods
    stopped = [m for m in messages if m.arbitration_id != TRUST_ID or m.timestamp < 1.0]
    late = estimates_from_frames(stopped, CONFIG).trace
    after = late.time > 1.0 + 4 * 0.01 + 1e-6
    assert np.all(np.isnan(late.columns["rear_slip_angle_bound"][after]))


class WithTrust:
    """A real estimator with bounds and friction added (what the observer will compute)."""

    def __init__(self, inner: Estimator) -> None:
        self.inner = inner
        self.name = inner.name
        self.steps = 0

    def reset(self) -> None:
        self.inner.reset()

    def step(self, sample: SensorSample, dt: float) -> Estimate:
        k = self.steps
        self.steps += 1
        return self.inner.step(sample, dt)._replace(
            rear_slip_angle_bound=0.002 + 0.0005 * (k % 20),
            body_slip_angle_bound=0.001 * (k % 7),
            road_friction=math.nan if k % 3 else 0.2 + 0.01 * (k % 11),
            friction_utilization=0.05 * (k % 13))


def _logs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[Path, Path]:
    """A drive log, and the replay's estimate CSV and output frames with trust values."""
    name = "lane_change_ice"
    from conftest import drive as library_drive

    write_drive_csv(library_drive(name), tmp_path / "d.csv")
    (tmp_path / "d.toml").write_text(vehicle_config_to_toml(vehicle_config_for(name)))
    assert main(["csv2log", str(tmp_path / "d.csv"), "-o", str(tmp_path / "d.log")]) == 0
    monkeypatch.setattr(replay_verb, "make_estimator",
                        lambda name, vehicle: WithTrust(make_estimator(name, vehicle)))
    assert main(["replay", str(tmp_path / "d.log"), "--csv", str(tmp_path / "r.csv"),
                 "-o", str(tmp_path / "out.log")]) == 0
    capture = sorted([*read_log(tmp_path / "d.log"), *read_log(tmp_path / "out.log")],
                     key=lambda m: m.timestamp)
    for path, keep in ((tmp_path / "capture.log", lambda m: True),
                       (tmp_path / "old.log", lambda m: m.arbitration_id != TRUST_ID)):
        writer = open_log_writer(path)
        for message in capture:
            if keep(message):
                writer.on_message_received(message)
        writer.stop()
    return tmp_path / "r.csv", tmp_path / "capture.log"


def _table(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open() as handle:
        rows = list(csv.reader(handle))
    return rows[0], rows[1:]


def test_replay_csv_and_log2csv_write_the_four_columns(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    estimates, capture = _logs(tmp_path, monkeypatch)
    header, rows = _table(estimates)
    assert tuple(header) == ESTIMATE_COLUMNS
    assert header[-4:] == list(TRUST_COLUMNS)
    index = {name: header.index(name) for name in TRUST_COLUMNS}
    # NaN is written as the other estimate columns write it, and reads back as NaN
    assert {r[index["road_friction"]] for r in rows} >= {"nan"}
    trace, _, _ = read_estimate_csv(estimates)
    friction = trace.columns["road_friction"]
    assert np.isnan(friction).sum() > len(friction) / 2 and np.nanmax(friction) == pytest.approx(0.3)
    assert np.all(np.isfinite(trace.columns["friction_utilization"]))
    # log2csv --estimates: the same columns, decoded from SMO_Trust (within the bus's steps)
    assert main(["log2csv", "--estimates", str(capture), "-o", str(tmp_path / "cap.csv")]) == 0
    header, rows = _table(tmp_path / "cap.csv")
    assert header[:len(ESTIMATE_COLUMNS)] == list(ESTIMATE_COLUMNS)
    back, _, _ = read_estimate_csv(tmp_path / "cap.csv")
    assert len(back.time) == len(trace.time)
    valid = back.valid > 0.5
    assert valid.sum() > 0.5 * len(valid)
    bound, sent = back.columns["rear_slip_angle_bound"], trace.columns["rear_slip_angle_bound"]
    assert np.all((bound[valid] >= sent[valid]) & (bound[valid] < sent[valid] + STEP + 1e-12))
    use = back.columns["friction_utilization"]
    assert np.max(np.abs(use - trace.columns["friction_utilization"])[valid]) <= 0.005 + 1e-12
    assert np.array_equal(np.isnan(back.columns["road_friction"][valid]), np.isnan(friction[valid]))
    assert np.all(np.isnan(use[~valid]))  # not valid: NotAvailable on the bus
    # a capture without SMO_Trust (recorded before it existed): the four columns are NaN
    assert main(["log2csv", "--estimates", str(tmp_path / "old.log"),
                 "-o", str(tmp_path / "old.csv")]) == 0
    old, _, _ = read_estimate_csv(tmp_path / "old.csv")
    for name in TRUST_COLUMNS:
        assert np.all(np.isnan(old.columns[name]))
    assert np.array_equal(old.columns["rear_slip_angle"], back.columns["rear_slip_angle"])


def test_estimate_csv_has_the_four_columns(tmp_path: Path) -> None:
    drive = smooth_drive()
    write_drive_csv(drive, tmp_path / "d.csv")
    assert main(["estimate", str(tmp_path / "d.csv"), "--csv", str(tmp_path / "e.csv")]) == 0
    header, rows = _table(tmp_path / "e.csv")
    assert header[-4:] == list(TRUST_COLUMNS)
    assert all(len(r) == len(header) for r in rows)
    trace, _, _ = read_estimate_csv(tmp_path / "e.csv")  # every cell a number or nan
    assert all(len(trace.columns[name]) == len(rows) for name in TRUST_COLUMNS)


OLD_DBC = re.compile(r"BO_ 770 SMO_Trust:.*?\n\n|CM_ (BO_|SG_) 770 [^\n]*\n|BA_ [^\n]* 770 [^\n]*\n"
                     r"|VAL_ 770 [^\n]*\n", re.S)


def _user_config(tmp_path: Path, dbc: str) -> Path:
    (tmp_path / "car.dbc").write_text(dbc)
    toml = (ROOT / "dbc" / "smo_can.toml").read_text().replace(
        'dbc = "smo_can.dbc"', 'dbc = "smo_can.dbc"\noutput_dbc = "car.dbc"')
    (tmp_path / "can.toml").write_text(toml)
    return tmp_path / "can.toml"


def test_an_output_dbc_without_smo_trust_still_loads_and_sends_without_it(tmp_path: Path) -> None:
    text = DBC.read_text()
    old_text = OLD_DBC.sub("", text)
    assert "770" not in old_text and "SMO_Trust" not in old_text
    config = load_can_config(_user_config(tmp_path, old_text))
    assert TRUST_MESSAGE not in config.output_messages
    assert set(config.output_messages) == {"SMO_Estimate", "SMO_Parameters"}
    encoder = OutputEncoder(config)
    assert not encoder.has_trust
    processor = TickProcessor(config, Scripted(), rate=100.0, minimum_speed=3.0)
    messages = [frame(i, d, t, "can0") for t, i, d in frames_from_drive(smooth_drive(1.0), config)]
    result = replay(messages, processor)
    ids = {i for _, i, _ in result.output_frames}
    assert ids == {ESTIMATE_ID, 0x301}
    assert [i for i, _ in processor.final_frames()] == [ESTIMATE_ID, 0x301]
    back = estimates_from_frames([frame(i, d, t, "can0") for t, i, d in result.output_frames],
                                 config).trace
    assert all(np.all(np.isnan(back.columns[name])) for name in TRUST_COLUMNS)
    # the trace still has the estimator's values (the CSV of a replay does not need the frame)
    assert np.nanmax(result.trace.columns["road_friction"]) > 0.3


def _without_signal(text: str, frame_id: int, name: str) -> str:
    """The DBC text without a signal, its comment and its value table."""
    text = re.sub(rf" SG_ {name} :[^\n]*\n", "", text)
    return re.sub(rf"(CM_ SG_|VAL_) {frame_id} {name} [^\n]*\n", "", text)


@pytest.mark.parametrize(
    ("edit", "pattern"),
    [(lambda t: t.replace('VAL_ 770 RoadFriction 255 "NotAvailable" ;\n', ""),
      r"SMO_Trust.RoadFriction: needs a NotAvailable raw value"),
     (lambda t: t.replace('VAL_ 770 RoadFriction 255 "NotAvailable"',
                          'VAL_ 770 RoadFriction 100 "NotAvailable"'),
      r"SMO_Trust.RoadFriction: its NotAvailable raw value 100 \(1\) lies in its range"),
     (lambda t: _without_signal(t, 770, "FrictionUtilization"),
      r"message SMO_Trust has no signal\(s\) FrictionUtilization"),
     (lambda t: _without_signal(t, 769, "BankAngle"),
      r"message SMO_Parameters has no signal\(s\) BankAngle")],
    ids=["no NotAvailable", "NotAvailable in range", "no utilization", "no bank angle"],
)
def test_an_output_dbc_that_cannot_send_its_frames_is_refused(
        tmp_path: Path, edit: Callable[[str], str], pattern: str) -> None:
    text = DBC.read_text()
    edited = edit(text)
    assert edited != text
    with pytest.raises(ConfigError, match=pattern):
        load_can_config(_user_config(tmp_path, edited))


BIG_ENDIAN_TRUST = """BO_ 770 SMO_Trust: 8 SMO
 SG_ RearSlipAngleBound : 7|12@0+ (0.01,0) [0|40.94] "deg" Vector__XXX
 SG_ BodySlipAngleBound : 11|12@0+ (0.01,0) [0|40.94] "deg" Vector__XXX
 SG_ RoadFriction : 31|8@0+ (0.01,0) [0|2.54] "" Vector__XXX
 SG_ FrictionUtilization : 39|8@0+ (0.01,0) [0|2.54] "" Vector__XXX
 SG_ AliveCounter : 55|4@0+ (1,0) [0|15] "" Vector__XXX
 SG_ Checksum : 63|8@0+ (1,0) [0|255] "" Vector__XXX

"""


def test_the_fast_path_matches_cantools_and_another_layout_goes_through_cantools(
        tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    samples = [estimate(rear_slip_angle_bound=float(rng.uniform(-0.01, 0.8)),
                        body_slip_angle_bound=float(rng.choice([math.nan, 0.3, 1e9])),
                        road_friction=float(rng.uniform(-0.1, 3.0)),
                        friction_utilization=float(rng.choice([math.nan, 0.5, math.inf])))
               for _ in range(200)]
    # the default DBC: packed in one integer, bit for bit what cantools packs of its raw values
    encoder = OutputEncoder(CONFIG)
    for k, values in enumerate(samples):
        data = encoder.trust_frame(values, True)[1]
        signals = raw(data)
        again = bytearray(TRUST.encode(signals, scaling=False))
        assert bytes(again) == data and signals["AliveCounter"] == k % 16
    # a big-endian SMO_Trust in the user's output DBC: the same raw values, through cantools
    text = re.sub(r"BO_ 770 SMO_Trust:.*?\n\n", BIG_ENDIAN_TRUST, DBC.read_text(), flags=re.S)
    config = load_can_config(_user_config(tmp_path, text))
    big = config.output_database.get_message_by_name("SMO_Trust")
    assert big.signals[0].byte_order == "big_endian"
    other = OutputEncoder(config)
    reference = OutputEncoder(CONFIG)
    for k, values in enumerate(samples):
        data = other.trust_frame(values, k % 5 != 0)[1]
        assert data[7] == frame_checksum(TRUST_ID, data, 7)
        decoded_big = big.decode(data, decode_choices=False, scaling=False)
        expected = raw(reference.trust_frame(values, k % 5 != 0)[1])
        assert decoded_big | {"Checksum": 0} == expected | {"Checksum": 0}  # other bytes
    result, _ = _replay_with(config)
    back = estimates_from_frames([frame(i, d, t, "can0") for t, i, d in result.output_frames],
                                 config).trace
    valid = back.valid > 0.5
    sent = result.trace.columns["rear_slip_angle_bound"]
    bound = back.columns["rear_slip_angle_bound"]
    assert valid.sum() > 50
    assert np.all((bound[valid] >= sent[valid]) & (bound[valid] < sent[valid] + STEP + 1e-12))


def _replay_with(config: object) -> tuple[object, TickProcessor]:
    processor = TickProcessor(config, Scripted(), rate=100.0, minimum_speed=3.0)  # type: ignore[arg-type]
    messages = [frame(i, d, t, "can0")
                for t, i, d in frames_from_drive(smooth_drive(2.0), config)]  # type: ignore[arg-type]
    return replay(messages, processor), processor


def test_demo_line_shows_the_bound_friction_and_utilization(capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    printer = demo.LivePrinter(CONFIG, interval=0.0)
    encoder = OutputEncoder(CONFIG)
    values = estimate(rear_slip_angle=math.radians(3.21), road_friction=math.nan)
    estimate_frame = encoder.estimate_frame(values, False, False)
    for frame_id, data in (encoder.trust_frame(values, True), estimate_frame):
        printer.on_message_received(can.Message(arbitration_id=frame_id, data=data, timestamp=1.0,
                                                is_extended_id=False))
    line = capsys.readouterr().out.strip()
    assert "\n" not in line
    assert "rear slip  +3.21 +- 0.40 deg" in line
    assert "mu --" in line and "use 72%" in line and "valid=1" in line
    values = estimate(road_friction=0.35, friction_utilization=math.nan,
                      rear_slip_angle_bound=math.nan)
    for frame_id, data in (encoder.trust_frame(values, True), estimate_frame):
        printer.on_message_received(can.Message(arbitration_id=frame_id, data=data, timestamp=1.0,
                                                is_extended_id=False))
    line = capsys.readouterr().out.strip()
    assert "+- -- deg" in line and "mu 0.35" in line and "use --" in line


def test_demo_line_takes_only_the_estimates_own_format(capsys: pytest.CaptureFixture[str]) -> None:
    printer = demo.LivePrinter(CONFIG, interval=0.0)
    encoder = OutputEncoder(CONFIG)
    frame_id, data = encoder.estimate_frame(estimate(rear_slip_angle=math.radians(3.21)), False,
                                            False)
    printer.on_message_received(can.Message(arbitration_id=frame_id, data=data, timestamp=1.0,
                                            is_extended_id=True))  # another sender's 29-bit ID
    assert capsys.readouterr().out == ""
    assert printer.decoder.counters.ignored == 1  # no input's either: ignored, counted
    printer.on_message_received(can.Message(arbitration_id=frame_id, data=data, timestamp=1.0,
                                            is_extended_id=False))
    assert "rear slip  +3.21" in capsys.readouterr().out
