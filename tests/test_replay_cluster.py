"""``smo-can replay LOG... --scheduler``: on a real Dask cluster on loopback (a ``dask
scheduler`` and two ``dask worker`` processes started and stopped here) the estimate CSVs,
output logs and summary equal a local replay's (but for timings); an unreachable scheduler
or a missing cluster extra is a clear exit 3."""

from __future__ import annotations

import contextlib
import dataclasses
import gzip
import re
import socket
import sys
import threading
import time
from pathlib import Path

import pytest

from conftest import drive as library_drive
from smo_can.cli.main import main
from smo_can.errors import ConfigError
from smo_can.io.drive_csv import Drive, write_drive_csv
from smo_can.io.vehicle_toml import vehicle_config_to_toml
from smo_can.sim import faults
from smo_can.sim.maneuvers import vehicle_config_for

BUNDLED = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
LINES_PER_SECOND = 350
"""Frames per second of the bundled log (6 s: 2100 lines)."""


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two CAN logs with reference frames: seconds 0-6 of the bundled log with its vehicle
    TOML beside it, and seconds 6-12 gzip-compressed (no TOML: the embedded sedan); and a log
    of another bus."""
    root = tmp_path_factory.mktemp("logs")
    lines = (BUNDLED / "slow_j_turn_snow.log").read_text().splitlines(keepends=True)
    n = LINES_PER_SECOND * 6
    (root / "first.log").write_text("".join(lines[:n]))
    (root / "first.toml").write_text((BUNDLED / "slow_j_turn_snow.toml").read_text())
    with gzip.open(root / "second.log.gz", "wt") as handle:
        handle.write("".join(lines[n:2 * n]))
    (root / "other_bus.log").write_text("(1.000000) can0 7FF#00\n(1.010000) can0 7FF#00\n")
    (root / "spaced.log").write_text("(1.000000) can0 0C5#0011223344556677\n"
                                     "(1.010000)  can0   0C5#ZZ\n")
    return root


def _untimed(text: str) -> str:
    """A replay's report without its timings."""
    return re.sub(r"in [0-9.]+ s \([0-9,]+ ticks/s\)", "in T s (N ticks/s)", text)


def test_cluster_replay_writes_and_reports_what_a_local_replay_does(
        logs: Path, scheduler: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    inputs = [str(logs / "first.log"), str(logs / "second.log.gz")]
    reports = {}
    for where, extra in (("local", ["--jobs", "2"]), ("cluster", ["--scheduler", scheduler])):
        (tmp_path / where).mkdir()
        assert main(["replay", *inputs, "--csv", str(tmp_path / where / "csv"),
                     "-o", str(tmp_path / where / "out"), *extra]) == 0, where
        out, err = capsys.readouterr()
        assert "Traceback" not in err
        reports[where] = out
    names = {"first.csv", "second.log.csv"}
    for kind, suffix in (("csv", ".csv"), ("out", ".log")):
        files = sorted(p.name for p in (tmp_path / "local" / kind).iterdir())
        assert files == sorted(n.removesuffix(".csv") + suffix for n in names)
        for name in files:
            local = (tmp_path / "local" / kind / name).read_bytes()
            assert local and (tmp_path / "cluster" / kind / name).read_bytes() == local, name
    assert _untimed(reports["cluster"]) == _untimed(reports["local"])
    assert "vehicle " + str(logs / "first.toml") in reports["cluster"]
    assert "vehicle <embedded default>" in reports["cluster"]  # each log's own vehicle
    table = reports["cluster"].splitlines()[-3:]  # the scores, one row per log
    assert table[0].startswith("drive ") and "rear slip RMS [deg]" in table[0]
    assert table[1].startswith("first ") and table[2].startswith("second.log ")

def _logged(drive: Drive, name: str, stem: Path) -> Path:
    """``drive`` written as ``stem``.log by csv2log, the library vehicle ``name`` beside it
    as ``stem``.toml (the one replay takes for it)."""
    write_drive_csv(drive, stem.with_suffix(".csv"))
    assert main(["csv2log", str(stem.with_suffix(".csv")), "-o", str(stem.with_suffix(".log"))]) == 0
    stem.with_suffix(".toml").write_text(vehicle_config_to_toml(vehicle_config_for(name)))
    return stem.with_suffix(".log")


def _local_and_cluster(capsys: pytest.CaptureFixture[str], scheduler: str, *argv: str
                       ) -> list[str]:
    """The summaries, timings masked, of ``smo-can replay ARGV`` run locally, then on the
    cluster at ``scheduler``; both must exit 0."""
    capsys.readouterr()
    reports = []
    for extra in ([], ["--scheduler", scheduler]):
        assert main(["replay", *argv, *extra]) == 0, extra
        reports.append(_untimed(capsys.readouterr().out))
    return reports


def test_cluster_replay_reports_a_stuck_sensor_as_a_local_replay(
        tmp_path: Path, scheduler: str, capsys: pytest.CaptureFixture[str]) -> None:
    """A yaw rate frozen behind fresh frames from 5 s on: the summary names it, and a worker
    of the other build (the compiled suite's workers import the pure source) reports what a
    local replay does (before, the shipped estimator lost its watch on the way: no stuck)."""
    name = "wide_lane_change_low_mu"
    drive = library_drive(name)
    frozen = faults.with_frozen(drive, "yaw_rate", float(drive.time[0]) + 5.0, 1e4)
    reports = _local_and_cluster(capsys, scheduler, str(_logged(frozen, name, tmp_path / "stuck")))
    found = re.search(r"\(stuck: yaw_rate (\d+)\)", reports[0])
    assert found is not None and int(found[1]) > 100, reports[0]
    assert reports[1] == reports[0]


def test_cluster_replay_reports_a_flipped_sign_as_a_local_replay(
        tmp_path: Path, scheduler: str, capsys: pytest.CaptureFixture[str]) -> None:
    """A yaw rate with its sign flipped: the mapping check's findings, fast and slow, and
    the caveat on one sign of three cross from a worker of the other build (a Finding and a
    MappingConsistency came back with their attributes undefined: exit 70)."""
    name = "track_laps_dry"
    drive = library_drive(name).rows(slice(0, 4501))
    flipped = dataclasses.replace(drive, yaw_rate=-drive.yaw_rate)
    reports = _local_and_cluster(capsys, scheduler,
                                 str(_logged(flipped, name, tmp_path / "flipped")))
    assert "mapping: yaw_rate: sign contradicted by the data" in reports[0], reports[0]
    assert "unless steering_wheel_angle and lateral_acceleration are both flipped" in reports[0]
    assert reports[1] == reports[0]


def test_cluster_replay_reads_the_input_channel_as_a_local_replay(
        logs: Path, scheduler: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A capture of two buses (candump -L any): seconds 0-6 of the bundled log on can0 and
    seconds 6-12, stamped 0-6, on can1. ``--input-channel can1`` reads the second on both
    paths (the cluster's client read every channel before: two buses, exit 3)."""
    lines = (BUNDLED / "slow_j_turn_snow.log").read_text().splitlines()
    n = LINES_PER_SECOND * 6
    frames = list(lines[:n])
    for line in lines[n:2 * n]:
        stamp, _, rest = line.split(" ", 2)
        frames.append(f"({float(stamp[1:-1]) - 6.0:.6f}) can1 {rest}")
    frames.sort(key=lambda line: float(line.split(" ", 1)[0][1:-1]))
    (tmp_path / "two.log").write_text("\n".join(frames) + "\n")
    reports = _local_and_cluster(capsys, scheduler, str(tmp_path / "two.log"),
                                 "--input-channel", "can1", "--vehicle", str(logs / "first.toml"))
    assert reports[1] == reports[0]
    assert main(["replay", str(tmp_path / "two.log"), "--scheduler", scheduler]) == 3
    assert "--input-channel" in capsys.readouterr().err  # two buses, none chosen


@pytest.mark.parametrize(("bad", "reason"), [
    ("other_bus.log", "other_bus.log: no usable frame: 2 frames read, 0 accepted"),
    ("spaced.log", "spaced.log: line 2: '(1.010000)  can0   0C5#ZZ' is not a candump -L line"),
])
def test_cluster_replay_fails_a_log_as_a_local_replay(
        bad: str, reason: str, logs: Path, scheduler: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """The same error, word for word: the cluster's collapsed the spaces of a quoted line."""
    inputs = [str(logs / "first.log"), str(logs / bad)]
    errors = []
    for where, extra in (("local", ["--jobs", "2"]), ("cluster", ["--scheduler", scheduler])):
        assert main(["replay", *inputs, "--csv", str(tmp_path / where), *extra]) == 3, where
        errors.append(capsys.readouterr().err)
    assert f"{logs}/{reason}" in errors[1]
    assert errors[1] == errors[0]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def test_unreachable_scheduler_is_exit_3(logs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    start = time.monotonic()
    assert main(["replay", str(logs / "first.log"), "--scheduler", address]) == 3
    err = capsys.readouterr().err
    assert f"smo-can replay: error: cannot reach the Dask scheduler {address}" in err
    assert "Traceback" not in err and time.monotonic() - start < 60.0


def test_without_the_cluster_extra_scheduler_is_exit_3(
        logs: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    assert main(["replay", str(logs / "first.log"), "--scheduler", "tcp://127.0.0.1:1"]) == 3
    assert "pip install 'smo-can[cluster]'" in capsys.readouterr().err


@pytest.mark.parametrize("reply", [b"", b"HTTP/1.0 400 Bad Request\r\n\r\n" * 50])
def test_a_port_that_is_no_scheduler_is_a_clear_refusal(
        reply: bytes, monkeypatch: pytest.MonkeyPatch) -> None:
    """A server that accepts and never answers hung the client for good (Dask's timeout does
    not end it); one that answers bytes gave exit 70 (a 3 EiB array from its 'frame'). Both
    are a ConfigError naming the address (the timeout injected: 0.5 s + 0.5 s)."""
    pytest.importorskip("distributed")
    from smo_can.tuning import engine

    monkeypatch.setattr(engine, "CONNECT_GRACE", 0.5)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    accepted: list[socket.socket] = []

    def serve() -> None:
        with contextlib.suppress(OSError):
            while True:
                connection, _ = server.accept()
                accepted.append(connection)
                if reply:
                    connection.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    outcome: list[BaseException] = []

    def connect() -> None:
        try:
            engine.DaskEngine(scheduler=address, connect_timeout=0.5)
        except BaseException as exc:
            outcome.append(exc)

    trying = threading.Thread(target=connect, daemon=True)
    trying.start()
    trying.join(60.0)  # (a bound on a hang, not a timing: the refusal takes ~1 s)
    server.close()
    for connection in accepted:
        connection.close()
    assert not trying.is_alive(), "still connecting"
    assert len(outcome) == 1 and isinstance(outcome[0], ConfigError), outcome
    text = str(outcome[0])
    assert text.startswith(f"cannot reach the Dask scheduler {address}: ")
    assert ("no answer within 1 s" if not reply else "is not a Dask scheduler") in text
