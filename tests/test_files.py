"""Files (issue 31): inputs that are FIFOs or devices never hang and are refused; outputs that
are FIFOs or devices are written through, never replaced; an output that is an input is
refused; the state file is written through a unique temporary file and locked; outputs
honour the umask; errors name the user's path."""

from __future__ import annotations

import json
import os
import shutil
import stat
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from conftest import drive as library_drive
from smo_can.can.config import default_can_config_path
from smo_can.cli.main import main
from smo_can.daemon.loop import Daemon, DaemonSettings
from smo_can.errors import ConfigError
from smo_can.estimation.registry import make_estimator
from smo_can.exit_codes import EXIT_CONFIG
from smo_can.io.drive_csv import read_drive_csv, write_drive_csv
from smo_can.io.files import MAX_TOML_BYTES, output_path, read_regular
from smo_can.io.state_file import StateFileLock, write_state_file
from smo_can.io.toml_files import read_toml
from smo_can.io.vehicle_toml import load_vehicle, vehicle_config_to_toml
from smo_can.sim.maneuvers import vehicle_config_for
from smo_can.testing.harness import FakeClock, virtual_channel

TIMEOUT = 60.0
"""Seconds a call that must not block gets before the test fails (generous: a busy CI)."""


def finishes(call: Callable[[], object]) -> object:
    """``call()``'s result or raised exception, run in a thread; fails the test (instead of
    hanging it) when it has not returned within :data:`TIMEOUT`."""
    outcome: list[object] = []

    def run() -> None:
        try:
            outcome.append(call())
        except BaseException as exc:  # handed to the test
            outcome.append(exc)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(TIMEOUT)
    assert not thread.is_alive(), "blocked"
    return outcome[0]


@pytest.fixture
def umask() -> Iterator[Callable[[int], None]]:
    """Set the process's umask for the test, restored after."""
    old = os.umask(0o022)
    os.umask(old)
    yield lambda mask: os.umask(mask) and None
    os.umask(old)


@pytest.fixture
def vehicle(tmp_path: Path) -> Path:
    path = tmp_path / "car.toml"
    path.write_text(vehicle_config_to_toml(vehicle_config_for("wide_lane_change_low_mu")))
    return path


@pytest.fixture
def can_files(tmp_path: Path) -> Path:
    """A copy of the bundled CAN config and its DBC in tmp_path; the config's path."""
    bundled = default_can_config_path()
    shutil.copy(bundled, tmp_path / bundled.name)
    shutil.copy(bundled.parent / "smo_can.dbc", tmp_path / "smo_can.dbc")
    return tmp_path / bundled.name


def settings(vehicle: Path, **changes: object) -> DaemonSettings:
    values: dict[str, object] = dict(vehicle=str(vehicle), interface="virtual",
                                     channel=virtual_channel())
    values.update(changes)
    return DaemonSettings(**values)  # type: ignore[arg-type]


def drive_csv(tmp_path: Path) -> Path:
    """A 3 s drive CSV (300 rows) in tmp_path."""
    path = tmp_path / "d.csv"
    write_drive_csv(library_drive("slow_j_turn_snow").rows(slice(0, 300)), path)
    return path


# inputs ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("what", ["vehicle file", "CAN config file"])
def test_a_toml_that_is_a_fifo_is_refused_without_blocking(what: str, tmp_path: Path) -> None:
    fifo = tmp_path / "car.toml"
    os.mkfifo(fifo)
    refused = finishes(lambda: read_toml(fifo, what))
    assert isinstance(refused, ConfigError)
    assert str(refused) == f"{fifo}: not a regular file (a FIFO); expected a {what}"


def test_a_vehicle_toml_symlinked_to_dev_zero_is_refused_unread(tmp_path: Path) -> None:
    link = tmp_path / "car.toml"
    link.symlink_to("/dev/zero")
    refused = finishes(lambda: load_vehicle(str(link)))
    assert isinstance(refused, ConfigError)
    assert "not a regular file (a device or socket); expected a vehicle file" in str(refused)


def test_a_toml_above_the_cap_is_refused_unread(tmp_path: Path) -> None:
    path = tmp_path / "car.toml"
    with path.open("wb") as file:
        file.truncate(MAX_TOML_BYTES + 1)  # sparse: nothing is written or read
    with pytest.raises(ConfigError, match=r"car.toml: 16777217 bytes \(16.0 MiB\); a vehicle "
                       r"file of at most 16 MiB is read"):
        read_toml(path, "vehicle file")


def test_the_reader_takes_a_regular_file_to_its_cap(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    path.write_bytes(b"x" * 100)
    assert read_regular(path, "file", 100) == b"x" * 100
    with pytest.raises(ConfigError, match="at most 99 bytes"):
        read_regular(path, "file", 99)


def test_run_with_a_fifo_as_vehicle_or_config_exits_3(vehicle: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    for option, other in (("--vehicle", ["--config", str(default_can_config_path())]),
                          ("--config", ["--vehicle", str(vehicle)])):
        argv = ["run", "--interface", "virtual", "--channel", virtual_channel(), option,
                str(fifo), *other]
        code = finishes(lambda argv=argv: main(argv))  # type: ignore[misc]
        assert code == EXIT_CONFIG
        assert "not a regular file (a FIFO)" in capsys.readouterr().err


@pytest.mark.parametrize("replaced", ["config", "dbc"])
def test_a_reload_naming_a_fifo_fails_and_never_hangs(
    replaced: str, vehicle: Path, can_files: Path
) -> None:
    daemon = Daemon(settings(vehicle, config=str(can_files)), clock=FakeClock())
    if replaced == "config":
        can_files.unlink()
        os.mkfifo(can_files)
    else:
        os.mkfifo(can_files.parent / "fifo.dbc")
        can_files.write_text(can_files.read_text().replace('dbc = "smo_can.dbc"',
                                                           'dbc = "fifo.dbc"'))
    assert finishes(daemon.reload) is False
    assert daemon.reload_failures == 1 and "not a regular file (a FIFO)" in str(
        daemon.last_reload_error)


def test_a_state_file_that_is_a_fifo_is_refused_without_blocking(
    vehicle: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fifo = tmp_path / "s.json"
    os.mkfifo(fifo)
    code = finishes(lambda: main(["run", "--interface", "virtual", "--channel",
                                  virtual_channel(), "--vehicle", str(vehicle),
                                  "--state", str(fifo)]))
    assert code == EXIT_CONFIG
    assert f"{fifo}: not a regular file (a FIFO)" in capsys.readouterr().err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)  # not replaced


# the state file: an input that is an output ----------------------------------------------------
def test_the_state_file_cannot_be_the_vehicle_the_config_or_a_dbc(
    vehicle: Path, can_files: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dbc = can_files.parent / "smo_can.dbc"
    for state in (vehicle, can_files, dbc, Path(os.path.relpath(vehicle))):
        before = state.read_bytes()
        argv = ["run", "--interface", "virtual", "--channel", virtual_channel(), "--vehicle",
                str(vehicle), "--config", str(can_files), "--state", str(state)]
        code = finishes(lambda argv=argv: main(argv))  # type: ignore[misc]
        assert code == EXIT_CONFIG
        assert "--state names an input file" in capsys.readouterr().err
        assert state.read_bytes() == before
    hard = vehicle.parent / "hard.json"  # the same inode under another name
    os.link(vehicle, hard)
    with pytest.raises(ConfigError, match="--state names an input file"):
        Daemon(settings(vehicle, state=str(hard)), clock=FakeClock())


def test_two_daemons_cannot_share_a_state_file(
    vehicle: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    state = tmp_path / "s.json"
    first = Daemon(settings(vehicle, state=str(state)), clock=FakeClock())
    code = finishes(lambda: main(["run", "--interface", "virtual", "--channel",
                                  virtual_channel(), "--vehicle", str(vehicle), "--state",
                                  str(state)]))
    assert code == EXIT_CONFIG
    err = capsys.readouterr().err
    assert f"{state}: state file in use by another smo-can" in err and "s.json.lock" in err
    first.shutdown()  # the lock released at stop
    second = Daemon(settings(vehicle, state=str(state)), clock=FakeClock())
    second.shutdown()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["car.toml", "s.json", "s.json.lock"]


def test_a_lock_is_exclusive_and_released(tmp_path: Path) -> None:
    lock = StateFileLock(tmp_path / "s.json")
    with pytest.raises(ConfigError, match="in use by another smo-can"):
        StateFileLock(tmp_path / "s.json")
    lock.release()
    StateFileLock(tmp_path / "s.json").release()


def test_a_symlinked_state_path_is_refused(vehicle: Path, tmp_path: Path) -> None:
    victim = tmp_path / "victim"
    victim.write_text("precious")
    (tmp_path / "s.json").symlink_to(victim)
    with pytest.raises(ConfigError, match=r"s.json: not a regular file \(a symbolic link\)"):
        Daemon(settings(vehicle, state=str(tmp_path / "s.json")), clock=FakeClock())
    assert victim.read_text() == "precious"


def test_a_planted_lock_symlink_is_never_followed(vehicle: Path, tmp_path: Path) -> None:
    victim = tmp_path / "victim"
    victim.write_text("precious")
    (tmp_path / "s.json.lock").symlink_to(victim)
    with pytest.raises(ConfigError, match=r"s.json.lock: a symbolic link"):
        Daemon(settings(vehicle, state=str(tmp_path / "s.json")), clock=FakeClock())
    assert victim.read_text() == "precious"


def test_a_planted_temporary_symlink_is_never_followed(tmp_path: Path) -> None:
    victim = tmp_path / "victim"
    victim.write_text("precious")
    (tmp_path / "s.json.tmp").symlink_to(victim)
    estimator = make_estimator("smo", vehicle_config_for("wide_lane_change_low_mu"))
    write_state_file(tmp_path / "s.json", estimator.learned(), time.time())  # type: ignore[attr-defined]
    assert victim.read_text() == "precious"
    assert not (tmp_path / "s.json").is_symlink()
    assert json.loads((tmp_path / "s.json").read_text())["format"] == "smo-can estimator state"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json", "s.json.tmp", "victim"]


def test_the_state_file_s_temporary_file_is_a_new_one_each_write(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two writers never share a temporary file (the old FILE.tmp, truncated by each, tore
    the file both renamed)."""
    estimator = make_estimator("smo", vehicle_config_for("wide_lane_change_low_mu"))
    names: list[str] = []
    real = os.replace
    monkeypatch.setattr("smo_can.io.state_file.os.replace",
                        lambda a, b: (names.append(os.fspath(a)), real(a, b)))
    for k in range(3):
        write_state_file(tmp_path / "s.json", estimator.learned(), time.time() + k)  # type: ignore[attr-defined]
    assert len(set(names)) == 3 and all(Path(n).parent == tmp_path for n in names)


# outputs ---------------------------------------------------------------------------------------
def test_an_output_fifo_is_written_through(tmp_path: Path) -> None:
    drive = drive_csv(tmp_path)
    fifo = tmp_path / "out.csv"
    os.mkfifo(fifo)
    received: list[bytes] = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()), daemon=True)
    reader.start()
    code = finishes(lambda: main(["estimate", str(drive), "--csv", str(fifo)]))
    reader.join(TIMEOUT)
    assert code == 0 and not reader.is_alive()
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)  # still the FIFO
    assert received[0].startswith(b"time,") and received[0].count(b"\n") == 301  # header + rows
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.csv", "out.csv"]


def test_dev_null_stays_a_character_device(tmp_path: Path) -> None:
    before = os.stat("/dev/null")
    assert stat.S_ISCHR(before.st_mode)
    assert main(["estimate", str(drive_csv(tmp_path)), "--csv", "/dev/null"]) == 0
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode)
    assert (after.st_ino, after.st_rdev, stat.S_IMODE(after.st_mode)) == (
        before.st_ino, before.st_rdev, stat.S_IMODE(before.st_mode))


def test_output_path_writes_through_a_fifo_and_leaves_nothing_behind(tmp_path: Path) -> None:
    fifo = tmp_path / "out.log"
    os.mkfifo(fifo)
    received: list[bytes] = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()), daemon=True)
    reader.start()

    def write() -> None:
        with output_path(fifo) as temporary:
            assert temporary.suffix == ".log" and temporary.parent != tmp_path
            temporary.write_text("(1.0) can0 123#\n")

    finishes(write)
    reader.join(TIMEOUT)
    assert received == [b"(1.0) can0 123#\n"]
    assert [p.name for p in tmp_path.iterdir()] == ["out.log"]


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_outputs_honour_the_umask(mask: int, tmp_path: Path,
                                  umask: Callable[[int], None]) -> None:
    drive = drive_csv(tmp_path)
    umask(mask)
    assert main(["estimate", str(drive), "--csv", str(tmp_path / "e.csv")]) == 0
    assert main(["csv2log", str(drive), "-o", str(tmp_path / "d.log")]) == 0
    write_drive_csv(read_drive_csv(drive), tmp_path / "w.csv")
    for name in ("e.csv", "d.log", "w.csv"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == 0o666 & ~mask, name


def test_an_output_error_names_the_user_s_path_not_the_temporary_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    drive = drive_csv(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(["csv2log", str(drive), "-o", "./null"]) == EXIT_CONFIG
    err = capsys.readouterr().err
    assert "null: unknown log format 'null'" in err and "-tmp-" not in err, err
    assert not (tmp_path / "null").exists()
    log = tmp_path / "a.log"
    assert main(["csv2log", str(drive), "-o", str(log)]) == 0
    assert main(["replay", str(log), "-o", "./null"]) == EXIT_CONFIG
    err = capsys.readouterr().err
    assert "null: unknown log format 'null'" in err and "-tmp-" not in err, err


def test_a_failure_inside_the_block_names_the_user_s_path(tmp_path: Path) -> None:
    target = tmp_path / "out.csv"
    with pytest.raises(OSError) as caught, output_path(target) as temporary:
        raise ValueError(f"cannot encode {temporary}")
    assert str(caught.value) == f"{target}: cannot write: cannot encode {target}"
    assert [p.name for p in tmp_path.iterdir()] == []


def _write_many(path: str, count: int, first: float) -> None:
    """A writer process: ``count`` state files to ``path``, each with its own saved_at."""
    estimator = make_estimator("smo", vehicle_config_for("wide_lane_change_low_mu"))
    learned = estimator.learned()  # type: ignore[attr-defined]
    for k in range(count):
        write_state_file(path, learned, first + k)


def test_two_writers_and_a_reader_never_see_a_torn_state_file(tmp_path: Path) -> None:
    """The probe's race (541 of 16.7k reads saw the file empty or torn with the old shared
    FILE.tmp): two processes writing the same state file while a third reads it. Every
    read is one whole document, written by one of them."""
    import multiprocessing

    path = tmp_path / "s.json"
    _write_many(str(path), 1, 0.0)
    context = multiprocessing.get_context("fork")
    writers = [context.Process(target=_write_many, args=(str(path), 150, 1000.0 * (w + 1)))
               for w in range(2)]
    for writer in writers:
        writer.start()
    reads, torn = 0, []
    while any(writer.is_alive() for writer in writers) or reads < 200:
        text = path.read_text()
        reads += 1
        try:
            document = json.loads(text)
        except ValueError:
            torn.append(text[:80])
            continue
        if document.get("format") != "smo-can estimator state":
            torn.append(text[:80])
    for writer in writers:
        writer.join()
        assert writer.exitcode == 0
    assert not torn, f"{len(torn)} of {reads} reads torn, e.g. {torn[0]!r}"
    assert not [p.name for p in tmp_path.iterdir() if p.name != "s.json"]  # no temporary left


@pytest.mark.parametrize("verb", ["replay", "log2csv", "estimate"])
def test_a_csv_output_named_gz_is_refused(verb: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """--csv x.csv.gz wrote plain CSV text under a gzip name (no verb reads it back)."""
    bundled = Path(__file__).resolve().parents[1] / "smo_can" / "data" / "drives"
    target = tmp_path / "e.csv.gz"
    if verb == "estimate":
        write_drive_csv(library_drive("step_steer"), tmp_path / "d.csv")
        argv = ["estimate", str(tmp_path / "d.csv"), "--csv", str(target)]
    else:
        option = "--csv" if verb == "replay" else "-o"
        argv = [verb, str(bundled / "slow_j_turn_snow.log"), option, str(target)]
    assert main(argv) == EXIT_CONFIG
    assert f"{target}: CSV outputs are written plain, not gzip-compressed" in (
        capsys.readouterr().err)
    assert not target.exists()
