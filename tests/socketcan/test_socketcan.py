"""The daemon on real SocketCAN (vcan), driven and inspected with can-utils and cantools."""

from __future__ import annotations

import itertools
import math
import re
import subprocess
import sys

import can
import numpy as np

from smo_can.can.config import load_default_can_config
from smo_can.can.drive_log import score_capture
from smo_can.can.e2e import frame_checksum
from smo_can.can.replay import replay
from smo_can.can.tick import TickProcessor
from smo_can.estimation.registry import make_estimator
from smo_can.io.logs import read_log
from smo_can.io.vehicle_toml import load_vehicle_config
from smo_can.scoring.evaluate import DriveScore, score_trace

from .conftest import LOOP_RATE, ROOT, WATCHDOG_USEC, Scenario

CAN = load_default_can_config()
ESTIMATE = CAN.output_database.get_message_by_name("SMO_Estimate")
TRUST = CAN.output_database.get_message_by_name("SMO_Trust")
INPUT_IDS = {0x0C5, 0x130, 0x1B0, 0x500}


def estimates(path):  # type: ignore[no-untyped-def]
    return [m for m in read_log(path) if m.arbitration_id == ESTIMATE.frame_id]


def test_ready_watchdog_and_stopping_over_the_notify_socket(scenario: Scenario) -> None:
    texts = [text for _, text in scenario.notify]
    assert texts[0].startswith("READY=1\nSTATUS=ticks=1 ")
    assert texts[-1] == "STOPPING=1"
    pings = np.array([t for t, text in scenario.notify if text == "WATCHDOG=1"])
    marks = scenario.marks
    gaps = np.diff(pings)
    print(f"WATCHDOG=1: {len(pings)} in {marks['exited'] - marks['ready']:.1f} s, longest gap "
          f"{max(gaps):.2f} s (pinged every {WATCHDOG_USEC / 2e6:.1f} s while on time)")
    # the loop keeps pinging through every phase: the drive, the lost interface, the reload
    for start, end in (("play", "played"), ("recreated", "sighup"), ("sighup", "sigterm")):
        assert any((pings > marks[start]) & (pings < marks[end])), (start, end)
    # The loop pings only while it keeps its deadlines (unit-tested on the fake clock). Here
    # the software-emulated VM reads a frame in 0.5-3 ms, so for seconds at a time every tick
    # overruns (CI runs' longest gaps 1.2-6.5 s, growing with the host's load). So every gap
    # longer than WatchdogSec must be such a stretch, told by the STATUS= the loop sends
    # with each health line (1 s): after the gap's first second each tick was late (an
    # on-time one would have pinged), so the overruns rise from one STATUS= to the next;
    # and STATUS= keeps coming, never more than 2 WatchdogSec apart (the emulator once held
    # a single tick 1.8 s): a loop held in one place (a drain once held it 5 s) sends none.
    status = [(t, dict(re.findall(r"(\w+)=(\S+)", text[text.index("STATUS="):])))
              for t, text in scenario.notify if "STATUS=ticks=" in text]
    for start, end in itertools.pairwise(pings):
        if end - start <= WATCHDOG_USEC / 1e6:
            continue
        phase = [name for name, t in marks.items() if t <= end][-1]
        times = [start] + [t for t, _ in status if start < t < end] + [end]
        assert max(np.diff(times)) < 2 * WATCHDOG_USEC / 1e6, (
            f"no WATCHDOG=1 for {end - start:.2f} s and no STATUS= for {max(np.diff(times)):.2f}"
            f" s of it, ending after phase {phase!r}: the loop stood still")
        overruns = [int(f["overruns"]) for t, f in status if start + 1.0 < t < end]
        assert all(b > a for a, b in itertools.pairwise(overruns)), (
            f"no WATCHDOG=1 for {end - start:.2f} s without overruns throughout, ending after "
            f"phase {phase!r}: {overruns}")
    assert any(text.startswith("STATUS=ticks=") for text in texts)
    # RELOADING=1 for SIGHUP, then READY=1 again with the status
    reloading = next(i for i, text in enumerate(texts) if text.startswith("RELOADING=1\n"))
    assert texts[reloading].split("\n")[1].startswith("MONOTONIC_USEC=")
    assert any(text.startswith("READY=1\nSTATUS=ticks=") for text in texts[reloading + 1:])


def test_captured_frames_decode_with_cantools(scenario: Scenario) -> None:
    lines = scenario.capture_a.read_text().splitlines()[:4000]
    result = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "--single-line",
         str(ROOT / "dbc" / "smo_can.dbc")],
        input="\n".join(lines) + "\n", capture_output=True, text=True, check=True, timeout=300,
    )
    decoded = [line for line in result.stdout.splitlines() if "SMO_Estimate(" in line]
    assert len(decoded) > 100
    assert "LateralVelocity:" in decoded[-1] and " m/s" in decoded[-1]
    assert "RearSlipAngle:" in decoded[-1] and " deg" in decoded[-1]
    assert any("YRS_Inertial(" in line and "deg/s" in line for line in result.stdout.splitlines())
    trust = [line for line in result.stdout.splitlines() if "SMO_Trust(" in line]
    assert len(trust) > 100 and "RearSlipAngleBound:" in trust[-1]


def _offline(messages: list[can.Message], scenario: Scenario) -> DriveScore:
    vehicle = load_vehicle_config(scenario.vehicle)
    run = replay(messages, TickProcessor(CAN, make_estimator("smo", vehicle), rate=LOOP_RATE,
                                         minimum_speed=vehicle.observer.minimum_speed))
    return score_trace(run.drive, run.trace, "smo")


def test_live_capture_scores_like_the_offline_replay(scenario: Scenario) -> None:
    captured = list(read_log(scenario.capture_a))
    drive, trace = score_capture(captured, CAN)
    live = score_trace(drive, trace, "smo")
    # the log as played, and the frames as they reached the bus (candump's timestamps): a
    # player starved by the host leaves gaps that stale the inputs, the same for both
    played = _offline(list(read_log(scenario.log)), scenario)
    received = _offline([m for m in captured if m.arbitration_id in INPUT_IDS], scenario)
    for name, score in (("live", live), ("offline, the log", played),
                        ("offline, as received", received)):
        print(f"{name}: rear slip {score.rear_slip_rms_deg:.2f}/{score.rear_slip_peak_deg:.2f} "
              f"deg RMS/peak, scored {score.scored_fraction:.0%}")
    # Where the live estimate is valid it is as good as offline. How much of it is valid
    # depends on the emulated VM: a stall of more than 0.25 s between the daemon's ticks is a
    # dropout to the estimator, which restarts and stays invalid until 0.5 s of linear
    # handling, i.e. to the end of the J-turn's slide (CI runs scored 0.38 and 0.9 of the
    # rows against 0.93 offline): only that something was valid is asserted on the share.
    assert live.scored_fraction > 0.1
    assert live.rear_slip_rms_deg < received.rear_slip_rms_deg + 0.5


def test_output_rate_counters_and_checksums(scenario: Scenario) -> None:
    frames = estimates(scenario.capture_a)
    times = np.array([m.timestamp for m in frames])
    playing = scenario.marks["played"] - scenario.marks["play"]
    rate = len(frames) / playing
    print(f"SMO_Estimate: {rate:.0f} Hz, median period {np.median(np.diff(times)) * 1e3:.1f} ms")
    # LOOP_RATE on the loop's grid (tests/test_daemon.py on a fake clock); under software
    # emulation a tick costs 4-10 ms and the host's other load takes the vCPUs: CI runs at
    # 100 Hz gave 18-91 Hz. Asserted here: the estimate keeps flowing through the drive at a
    # fifth of its rate, every frame counted and checksummed (below).
    assert rate > 10.0
    # the input lag from SocketCAN's kernel timestamps (printed: the emulated VM's load)
    health = [e for e in scenario.events() if e["event"] == "health"]
    lag = [e["lag_p99_ms"] for e in health if e["lag_p99_ms"] != "-"]
    assert lag and all(float(x) >= 0.0 for x in lag), "no input lag measured on SocketCAN"
    print(f"input lag p99 over the health lines: max {max(map(float, lag)):.1f} ms, "
          f"last {lag[-1]} ms")
    assert all(m.data[7] == frame_checksum(ESTIMATE.frame_id, m.data, 7) for m in frames)
    counters = np.array([m.data[6] >> 4 for m in frames])
    steps = np.diff(counters) % 16
    assert np.mean(steps == 1) > 0.99  # one per frame, none lost on the bus
    # SMO_Trust: one per SMO_Estimate (the same ticks), its own counter and checksum
    trust = [m for m in read_log(scenario.capture_a) if m.arbitration_id == TRUST.frame_id]
    print(f"SMO_Trust: {len(trust)} frames, SMO_Estimate {len(frames)}")
    assert abs(len(trust) - len(frames)) <= 0.01 * len(frames) + 2
    assert all(m.data[7] == frame_checksum(TRUST.frame_id, m.data, 7) for m in trust)
    steps = np.diff(np.array([m.data[6] >> 4 for m in trust])) % 16
    assert np.mean(steps == 1) > 0.99
    # right after an SMO_Estimate with EstimateValid = 0 (the same tick), nothing is available
    valid = None
    invalid = 0
    for m in read_log(scenario.capture_a):
        if m.arbitration_id == ESTIMATE.frame_id:
            valid = ESTIMATE.decode(bytes(m.data))["EstimateValid"]
        elif m.arbitration_id == TRUST.frame_id:
            if valid == 0:
                raw = TRUST.decode(bytes(m.data), decode_choices=False, scaling=False)
                assert (raw["RearSlipAngleBound"], raw["BodySlipAngleBound"], raw["RoadFriction"],
                        raw["FrictionUtilization"]) == (4095, 4095, 255, 255)
                invalid += 1
            valid = None  # a lost SMO_Estimate frame: the next SMO_Trust is not paired
    assert invalid > 0


def test_kernel_filters_pass_only_the_input_ids(scenario: Scenario) -> None:
    captured = list(read_log(scenario.capture_a))
    noise = sum(1 for m in captured if m.arbitration_id == 0x7A0)
    # what canplayer sent: every input frame of the log (candump's capture is no reference
    # for the count: a capturing socket that falls behind loses frames)
    played_inputs = sum(1 for m in read_log(scenario.log) if m.arbitration_id in INPUT_IDS)
    # a leak of the noise into the daemon's socket would make the loss below negative as
    # long as there is more noise than the loss tolerated (10% of ~5950 inputs) plus what
    # falls after the last health line counted (its 1 s interval: 100 noise frames).
    # cangen's count follows the emulated VM's load: at most 1700 (17 s at 100 Hz), 766
    # once when the host ran two benchmarks beside the VM
    assert noise > 0.1 * played_inputs + 100, f"{noise} noise frames for {played_inputs} inputs"
    events = scenario.events()
    flood = next(i for i, e in enumerate(events) if e["event"] == "send_failed")
    before_flood = [e for e in events[:flood] if e["event"] == "health"]
    # the daemon's frame count after playback (phase A): the inputs only, none of the noise
    # (a leak would add the noise's frames). Not read by then: what the kernel
    # dropped from a full socket and what still waited in it (the emulated VM's daemon,
    # overloaded, once had 131 of 5950 unread, 2%)
    frames_in = int(before_flood[-1]["in"])
    lost = played_inputs - frames_in
    assert 0 <= lost < 0.1 * played_inputs, f"{frames_in} of {played_inputs} input frames read"
    # no frame rejected by the decoder (a leaked noise ID, a bad DLC, CRC or counter) but
    # for an alive counter's jump where the kernel lost frames. The estimator's own
    # plausibility rejects are another matter: when the emulated VM stalls (~0.3 s, all
    # inputs stale), canplayer then sends what it owes in a burst and the steering and speed
    # race through the log faster than a car can: rejecting those is right (seen once in
    # CI: implausible_steering_wheel_angle:49, implausible_vehicle_speed:22)
    classes = dict(c.split(":") for c in before_flood[-1]["rejects"].split(",")) if (
        before_flood[-1]["rejects"] != "0") else {}
    decoder = {k: int(v) for k, v in classes.items()
               if not k.startswith(("implausible_", "inconsistent_"))}
    # ... and for a frame the kernel delivered out of order: vcan's loopback goes through
    # the receiving CPU's backlog, and canplayer moving between the VM's two vCPUs let a
    # frame overtake its predecessor (one CI run: every input ID at once, once, with all
    # 5950 frames read). candump's socket sees the same order: its stamps go backwards there
    inverted = _inverted(captured)
    assert int(decoder.pop("counter", 0)) <= lost + inverted, f"{inverted} frames out of order"
    assert not decoder, before_flood[-1]["rejects"]


def _inverted(captured: list) -> int:
    """Input frames received before a frame of their ID stamped earlier (kernel stamps)."""
    last: dict[int, float] = {}
    count = 0
    for message in captured:
        if message.arbitration_id in INPUT_IDS:
            previous = last.get(message.arbitration_id, -math.inf)
            count += message.timestamp < previous
            last[message.arbitration_id] = max(previous, message.timestamp)
    return count


def test_enobufs_drops_frames_without_stalling_the_loop(scenario: Scenario) -> None:
    events = scenario.events()
    failures = [e for e in events if e["event"] == "send_failed"]
    assert failures and failures[0]["errno"] == "105"  # ENOBUFS
    health = [e for e in events if e["event"] == "health"]
    dropped = [int(e["dropped"]) for e in health]
    assert max(dropped) > 0
    ticks = [int(e["ticks"]) for e in health]
    assert all(b > a for a, b in itertools.pairwise(ticks))  # never stalled


def test_interface_removal_and_recreation_recovers(scenario: Scenario) -> None:
    events = scenario.events()
    kinds = [e["event"] for e in events]
    assert "bus_down" in kinds
    assert kinds.count("bus_open") >= 2
    frames = estimates(scenario.capture_c)
    valid = [ESTIMATE.decode(bytes(m.data))["EstimateValid"] for m in frames]
    print(f"after re-creation: {len(frames)} estimate frames, {sum(valid)} valid, "
          f"{scenario.plays} play(s) of the drive's start")
    # valid estimates again after the interface came back (how many depends on how often
    # the starved player left the inputs stale; the start is played up to 3 times)
    assert len(frames) > 100 and sum(valid) > 10


def test_sighup_reloads_in_the_background(scenario: Scenario) -> None:
    events = scenario.events()
    reloaded = [e for e in events if e["event"] == "reloaded"]
    assert len(reloaded) == 1 and reloaded[0]["observer_state"] == "all"
    assert not any(e["event"] == "reload_failed" for e in events)
    after = [e for e in events[events.index(reloaded[0]):] if e["event"] == "health"]
    assert after and after[-1]["reloads"] == "1"  # and the loop went on


def test_sigterm_exits_cleanly_with_a_last_invalid_frame(scenario: Scenario) -> None:
    assert scenario.exit_code == 0
    # within the unit's TimeoutStopSec (5 s): a tick, then the interpreter's exit
    assert scenario.marks["exited"] - scenario.marks["sigterm"] < 5.0
    frames = estimates(scenario.capture_c)
    assert ESTIMATE.decode(bytes(frames[-1].data))["EstimateValid"] == 0
    assert any(e["event"] == "stopped" for e in scenario.events())
