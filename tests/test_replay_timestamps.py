"""A log's timestamps (issue 31): a replay's ticks and rows follow its frames, never the
time it spans; one stray stamp is that frame's problem (dropped, counted by reason), never
a silence or a bridge for the frames after it."""

from __future__ import annotations

import math
from pathlib import Path

import can
import numpy as np
import pytest

from smo_can.can.config import load_default_can_config
from smo_can.can.replay import MAX_GAP, MAX_GAP_LIMIT, ReplayResult, replay
from smo_can.can.tick import TickProcessor
from smo_can.cli.main import main
from smo_can.estimation.registry import make_estimator
from smo_can.io.logs import open_log_writer, read_log
from smo_can.io.vehicle_toml import load_default_vehicle_config

LOG = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives" / "slow_j_turn_snow.log"
VEHICLE = load_default_vehicle_config()
CONFIG = load_default_can_config()


def processor() -> TickProcessor:
    return TickProcessor(CONFIG, make_estimator("smo", VEHICLE), rate=100.0,
                         minimum_speed=VEHICLE.observer.minimum_speed)


def frames() -> list[can.Message]:
    return list(read_log(LOG))


def run(items: list[can.Message], **options: float) -> tuple[ReplayResult, TickProcessor]:
    p = processor()
    return replay(items, p, **options), p


@pytest.fixture(scope="module")
def clean() -> tuple[ReplayResult, TickProcessor]:
    return run(frames())


def write(path: Path, items: list[can.Message]) -> Path:
    writer = open_log_writer(path)
    for message in items:
        writer.on_message_received(message)
    writer.stop()
    return path


def assert_as_clean(result: ReplayResult, p: TickProcessor,
                    clean: tuple[ReplayResult, TickProcessor], lost: int = 0) -> None:
    """The same ticks and the same valid rows as the clean log (within ``lost``)."""
    normal, q = clean
    assert not result.discontinuities
    assert p.counters.ticks == q.counters.ticks
    assert p.counters.input_fault_ticks <= q.counters.input_fault_ticks + lost
    assert result.trace.valid.sum() >= normal.trace.valid.sum() - lost


@pytest.mark.parametrize("shift", [-3.0, 3.0, -1e6, 1e6, -0.5, 0.5])
def test_one_frame_stamped_off_is_dropped_not_a_silence(shift: float, clean) -> None:
    items = frames()
    items[2999].timestamp += shift
    result, p = run(items)
    assert_as_clean(result, p, clean)  # (3 s back: 302 input-fault ticks and a bridge)
    reason = "ahead" if shift > 0 else "behind"
    assert result.dropped.counts == {"not_finite": 0, "beyond_limit": 0, "behind": 0,
                                     "ahead": 0, reason: 1}
    frame, stamp, step = result.dropped.first[reason]
    assert frame == 3000 and stamp == items[2999].timestamp
    assert step == pytest.approx(shift, abs=0.01)


def test_nan_negative_and_infinite_stamps_every_500_frames(clean) -> None:
    items = frames()
    groups = range(499, len(items) - 4, 500)
    for k in groups:
        for j, stamp in enumerate((math.nan, -5.0, math.inf, -math.inf)):
            items[k + j].timestamp = stamp
    result, p = run(items)
    assert_as_clean(result, p, clean)  # (before: 19 bridges, 2369 input-fault ticks)
    assert result.dropped.counts["not_finite"] == 3 * len(groups)
    assert result.dropped.counts["behind"] == len(groups)
    assert result.bad_timestamps == 4 * len(groups)


def test_a_stamp_beyond_the_time_limit_is_counted_apart(clean) -> None:
    items = frames()
    items[100].timestamp = 1e300
    result, p = run(items)
    assert_as_clean(result, p, clean)
    assert result.dropped.counts["beyond_limit"] == 1 and result.dropped.total == 1


def test_two_frames_5e5_s_apart_give_two_ticks_at_most() -> None:
    """The largest --max-gap, a log spanning 5e5 s: the rows follow the frames."""
    items = frames()
    first, again = [m for m in items if m.arbitration_id == items[0].arbitration_id][:2]
    again.timestamp = first.timestamp + 5e5
    result, p = run([first, again], max_gap=MAX_GAP_LIMIT)
    assert p.counters.ticks <= 2 and len(result.trace.time) <= 2
    assert result.dropped.counts["ahead"] == 1  # no later frame goes on from it


def test_max_gap_has_an_upper_bound(tmp_path: Path, capsys) -> None:
    with pytest.raises(ValueError, match="max_gap"):
        run(frames()[:10], max_gap=1e6)
    log = write(tmp_path / "a.log", frames()[:50])
    assert main(["replay", str(log), "--max-gap", str(MAX_GAP_LIMIT + 1)]) == 2
    assert "up to 60 s" in capsys.readouterr().err


def test_a_silence_within_max_gap_is_replayed_tick_by_tick(clean) -> None:
    """A silence the frames after it confirm: input-fault ticks for its length, no more."""
    items = frames()
    for message in items[3000:]:
        message.timestamp += 5.0
    result, p = run(items)
    q = clean[1]
    assert not result.discontinuities and not result.dropped.total
    assert p.counters.ticks == pytest.approx(q.counters.ticks + 500, abs=1)
    assert p.counters.input_fault_ticks <= 500 + 10


@pytest.mark.parametrize("shift", [2.0 * MAX_GAP, -5.0])
def test_a_jump_the_next_frames_confirm_is_one_bridge(shift: float, clean) -> None:
    items = frames()
    for message in items[3000:]:
        message.timestamp += shift
    result, p = run(items)
    assert [d.frame for d in result.discontinuities] == [3001]
    assert not result.dropped.total
    assert abs(p.counters.ticks - clean[1].counters.ticks) <= 2  # no tick for the jump


def test_a_last_frame_beyond_max_gap_is_dropped_after_a_silence_taken(clean) -> None:
    items = frames()
    items[-1].timestamp += 2.0 * MAX_GAP
    result, p = run(items)
    assert result.dropped.counts["ahead"] == 1 and not result.discontinuities
    items = frames()
    items[-1].timestamp += 1.0
    result, p = run(items)
    assert not result.dropped.total
    assert p.counters.ticks == pytest.approx(clean[1].counters.ticks + 100, abs=1)


def test_the_summary_names_each_reason_with_its_first_frame(tmp_path: Path, capsys) -> None:
    items = frames()
    items[2999].timestamp -= 3.0
    items[3999].timestamp += 1e6
    log = write(tmp_path / "stray.log", items)
    assert main(["replay", str(log)]) == 0
    out = capsys.readouterr().out
    assert "2 frames dropped for their timestamp" in out
    assert "behind 1 (first frame 3000," in out and "ahead 1 (first frame 4000," in out
    assert "bridged" not in out


@pytest.mark.parametrize(("offset", "reason"), [(3600.0, "ahead"), (-3600.0, "behind")])
def test_a_stray_first_frame_is_dropped_not_a_discontinuity(offset: float, reason: str
                                                            ) -> None:
    """A log whose first frame is stamped an hour off (a logger's header frame): dropped
    and counted, no discontinuity, and the replay is the one without it (it set the clock
    and made a discontinuity of the frames after it)."""
    items = frames()
    clean, _ = run(items[1:])
    stray = can.Message(timestamp=items[0].timestamp + offset,
                        arbitration_id=items[0].arbitration_id, data=items[0].data,
                        is_extended_id=items[0].is_extended_id)
    result, _ = run([stray, *items[1:]])
    assert result.dropped.counts[reason] == 1 and result.dropped.total == 1
    assert result.dropped.first[reason][0] == 1  # frame 1
    assert not result.discontinuities
    np.testing.assert_array_equal(result.trace.time, clean.trace.time)
    np.testing.assert_array_equal(result.trace.valid, clean.trace.valid)


def test_short_logs_keep_their_frames() -> None:
    """One or two frames: nothing to judge the first by, each kept."""
    items = frames()
    for count in (1, 2):
        result, p = run(items[:count])
        assert result.dropped.total == 0 and p.decoder.counters.accepted == count
