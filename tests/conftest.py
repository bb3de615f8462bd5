"""Shared fixtures: simulated drives are made once per test session; a real Dask cluster on
loopback for the tuning and fleet-replay tests; the tools' scripts as modules."""

from __future__ import annotations

import contextlib
import functools
import json
import logging
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from smo_can.cli.main import main as smo_can_main
from smo_can.estimation.registry import make_estimator
from smo_can.io.drive_csv import Drive
from smo_can.io.estimate_csv import EstimateTrace
from smo_can.scoring.evaluate import DriveScore, run_estimator, score_mask, score_trace
from smo_can.sim.maneuvers import make_drive, vehicle_config_for
from smo_can.testing.scripts import load_script

TOOLS = Path(__file__).resolve().parents[1] / "tools"
"""The repository's tools/ folder (scripts, not a package)."""


def same_state(first: object, second: object) -> bool:
    """Whether two state records hold the same values, NaN fields included (by repr, exact
    for floats): == tells two NaN objects apart unless they are one object, which the
    compiled build, boxing each snapshot's floats anew, never gives."""
    return repr(first) == repr(second)


def load_tool(name: str) -> ModuleType:
    """Import ``tools/<name>.py`` as a module (registered in ``sys.modules``)."""
    return load_script(TOOLS / f"{name}.py")


@functools.cache
def robustness_benchmark() -> ModuleType:
    """tools/robustness_benchmark.py, loaded once (its simulated variants are cached in it)."""
    return load_tool("robustness_benchmark")


@functools.cache
def drive(name: str, seed: int = 1) -> Drive:
    """A library drive, simulated once per session."""
    return make_drive(name, seed)


def first_minute(name: str) -> Drive:
    """The first 60 s of a library drive (a real capture's length)."""
    return drive(name).rows(slice(0, 6001))


def simulated_vehicle(tmp_path_factory: pytest.TempPathFactory, name: str) -> Path:
    """The vehicle TOML ``smo-can simulate`` writes for the library drive ``name`` (what a
    capture of that drive is replayed with)."""
    directory = tmp_path_factory.mktemp("vehicle")
    assert smo_can_main(["simulate", name, "-d", str(directory)]) == 0
    return directory / f"{name}.toml"


def worst_rear_slip_error(drive: Drive, trace: EstimateTrace, rows: np.ndarray) -> float:
    """Largest |rear slip error| [deg] over the scored (valid, at speed) rows among ``rows``
    (0 where none is)."""
    error = np.degrees(np.abs(trace.columns["rear_slip_angle"]
                              - drive.reference["rear_slip_angle"]))
    chosen = rows & score_mask(drive, trace)
    return float(error[chosen].max()) if chosen.any() else 0.0


def daemon_estimates(drive: Drive, name: str, directory: Path
                     ) -> list[tuple[float, dict[str, float]]]:
    """``drive``'s sensor frames (our DBC) through the daemon on a virtual bus with maneuver
    ``name``'s vehicle (its TOML in ``directory``), a health line every 2 s: every
    SMO_Estimate frame decoded, with its time [s] from the first frame sent."""
    import can

    from smo_can.can.config import load_default_can_config
    from smo_can.can.drive_log import frames_from_drive
    from smo_can.daemon.loop import DaemonSettings
    from smo_can.io.vehicle_toml import vehicle_config_to_toml
    from smo_can.testing.harness import run_stepped, virtual_channel

    config = load_default_can_config()
    frames = [can.Message(timestamp=t, arbitration_id=i, data=d, is_extended_id=False)
              for t, i, d in frames_from_drive(drive, config, references=False)]
    vehicle = directory / "v.toml"
    vehicle.write_text(vehicle_config_to_toml(vehicle_config_for(name)))
    run = run_stepped(frames, DaemonSettings(
        vehicle=str(vehicle), interface="virtual", channel=virtual_channel(),
        health_interval=2.0))
    estimate = config.output_database.get_message_by_name("SMO_Estimate")
    origin = run.captured[0].timestamp  # the daemon's clock at the drive's start
    return [(m.timestamp - origin, estimate.decode(bytes(m.data)))
            for m in run.captured if m.arbitration_id == estimate.frame_id]


@functools.cache
def trace(name: str, estimator: str) -> EstimateTrace:
    """An estimator's trace over a library drive with the drive's vehicle TOML."""
    return run_estimator(make_estimator(estimator, vehicle_config_for(name)), drive(name))


@functools.cache
def score(name: str, estimator: str) -> DriveScore:
    """An estimator's score on a library drive."""
    return score_trace(drive(name), trace(name, estimator), estimator)


START_TIMEOUT = 60.0
"""How long [s] the Dask scheduler and workers may take to come up."""
STOP_TIMEOUT = 10.0
"""How long [s] a Dask process may take to stop before it is killed."""


def _stop(processes: list[subprocess.Popen[bytes]]) -> None:
    for process in processes:
        if process.poll() is None:
            process.terminate()
    for process in processes:
        try:
            process.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=STOP_TIMEOUT)


@contextlib.contextmanager
def dask_cluster(root: Path, workers: int = 2) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """(``tcp://127.0.0.1:PORT``, [scheduler, workers...]) of a ``dask scheduler`` with
    ``workers`` ``dask worker`` processes, on free ports the scheduler picked; all stopped
    afterwards."""
    distributed = pytest.importorskip("distributed")
    root.mkdir(parents=True, exist_ok=True)
    scheduler_file = root / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]
    env = dict(os.environ)
    processes: list[subprocess.Popen[bytes]] = []
    logs = []
    try:
        log = (root / "scheduler.log").open("wb")
        logs.append(log)
        processes.append(subprocess.Popen(
            [*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", str(scheduler_file), "--idle-timeout", "600"],
            stdout=log, stderr=subprocess.STDOUT, env=env))
        deadline = time.monotonic() + START_TIMEOUT
        while not scheduler_file.exists() or not scheduler_file.read_text().strip():
            if processes[0].poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"dask scheduler did not start: {(root / 'scheduler.log').read_text()}")
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for k in range(workers):
            log = (root / f"worker{k}.log").open("wb")
            logs.append(log)
            processes.append(subprocess.Popen(
                [*dask, "worker", address, "--no-nanny", "--nthreads", "1", "--host", "127.0.0.1",
                 "--no-dashboard", "--death-timeout", "60", "--name", f"test-worker-{k}"],
                stdout=log, stderr=subprocess.STDOUT, env=env))
        with distributed.Client(address, timeout="20s") as client:
            client.wait_for_workers(workers, timeout=START_TIMEOUT)
        yield address, processes
    finally:
        _stop(processes[1:])
        _stop(processes[:1])
        for log in logs:
            log.close()


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """``tcp://127.0.0.1:PORT`` of a ``dask scheduler`` with two ``dask worker`` processes."""
    with dask_cluster(tmp_path_factory.mktemp("cluster")) as (address, _):
        yield address


@pytest.fixture
def events_logged() -> Iterator[list[str]]:
    """Every event line the daemon logs while the test runs."""
    logger = logging.getLogger("smo_can")
    lines: list[str] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            lines.append(record.getMessage())

    handler = Keep(logging.INFO)
    level = logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    yield lines
    logger.removeHandler(handler)
    logger.setLevel(level)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Under the compiled build (tools/compiled_suite.sh), skip the tests that patch a class
    of the estimator: a compiled class's methods cannot be replaced."""
    if os.environ.get("SMO_CAN_EXPECT_COMPILED") != "1":
        return
    skip = pytest.mark.skip(reason="patches an estimator class: the compiled build's are fixed")
    for item in items:
        if "pure_python" in item.keywords:
            item.add_marker(skip)
