"""The SocketCAN suite: the daemon as a separate process on a real kernel CAN stack (vcan).

Runs inside a VM (``tools/vm_socketcan.sh``): the runner sets ``SMO_CAN_VCAN`` to
an existing vcan interface. Elsewhere (no AF_CAN in this kernel) it is skipped.

One session scenario drives one daemon process through every phase, so the
slow start of Python under emulation is paid once; each test checks a phase:

A  canplayer plays the bundled drive in real time, cangen adds noise on other IDs,
   candump -L captures everything;
B  a tbf qdisc on vcan0 (txqueuelen 1) and a flood make the daemon's sends fail
   with ENOBUFS (noqueue vcan never does by itself);
C  vcan0 is deleted and re-created; the drive's start is played again;
D  SIGHUP (a reload of the unchanged files, in the background), then SIGTERM.

The VM runs under software emulation on a busy 2-core host (CI shares it): the tests
assert behaviour, and rates only where such a machine always meets them (a loaded CI run
had 499 overruns in 1564 ticks and the player so late that only 429 ticks had fresh
inputs), never the daemon's timing (that is tools/bench_daemon.py's job).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
INTERFACE = os.environ.get("SMO_CAN_VCAN", "")
WATCHDOG_USEC = 2_000_000
LOOP_RATE = 50.0
"""The daemon's loop rate here [Hz]: half the default. Under software emulation a tick costs
4-10 ms and the host's other load takes the vCPUs (at 100 Hz, CI runs gave 18-91 Hz of
estimates and a watchdog gap of 6.9 s); the 100 Hz grid itself is unit-tested on the fake
clock (tests/test_daemon.py). This suite is about the kernel's CAN stack."""
# candump's socket receive buffer (bytes; root forces it past rmem_max). With the default
# ~200 KiB, candump under software emulation fell behind the 400 frames/s of noise plus the
# drive and the kernel dropped ~2% of the frames from its socket (CI run of 2026-12-13).
CAPTURE_BUFFER = str(16 * 1024 * 1024)


def _socketcan_available() -> str | None:
    if not INTERFACE:
        return "SMO_CAN_VCAN is not set: run tools/vm_socketcan.sh (needs a kernel with vcan)"
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no AF_CAN"
    try:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        s.bind((INTERFACE,))
        s.close()
    except OSError as exc:
        return f"cannot bind a CAN_RAW socket to {INTERFACE}: {exc}"
    for tool in ("candump", "canplayer", "cangen", "ip", "tc"):
        if shutil.which(tool) is None:
            return f"{tool} not found (can-utils / iproute2)"
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    reason = _socketcan_available()
    for item in items:
        if "tests/socketcan" in str(item.fspath):
            item.add_marker(pytest.mark.socketcan)
            if reason is not None:
                item.add_marker(pytest.mark.skip(reason=reason))


@dataclass
class Scenario:
    """Everything the phases produced."""

    directory: Path
    log: Path
    vehicle: Path
    capture_a: Path
    capture_c: Path
    stderr: Path
    exit_code: int | None = None
    plays: int = 0
    """How often phase C played the drive's start."""
    notify: list[tuple[float, str]] = field(default_factory=list)
    marks: dict[str, float] = field(default_factory=dict)
    """Phase boundaries [s, monotonic]."""

    def events(self) -> list[dict[str, str]]:
        """The daemon's structured event lines as dicts."""
        out = []
        for line in self.stderr.read_text(errors="replace").splitlines():
            match = re.search(r"event=(\S+)(.*)$", line)
            if match:
                fields = dict(re.findall(r'(\w+)=("[^"]*"|\S+)', match.group(2)))
                fields["event"] = match.group(1)
                out.append({k: v.strip('"') for k, v in fields.items()})
        return out


def _valid_ticks(stderr: Path) -> int:
    """The daemon's valid ticks so far, from its latest health line (0 before the first)."""
    found = re.findall(r"event=health .*?valid_ticks=(\d+)", stderr.read_text(errors="replace"))
    return int(found[-1]) if found else 0


def _sh(command: str) -> None:
    subprocess.run(command, shell=True, check=True)


def _listen(server: socket.socket, out: list[tuple[float, str]], stop: threading.Event) -> None:
    server.settimeout(0.2)
    while not stop.is_set():
        try:
            out.append((time.monotonic(), server.recv(4096).decode()))
        except TimeoutError:
            continue


@pytest.fixture(scope="session")
def scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    directory = Path(os.environ.get("SMO_CAN_ARTIFACTS") or tmp_path_factory.mktemp("socketcan"))
    drives = ROOT / "smo_can" / "data" / "drives"
    s = Scenario(directory, drives / "slow_j_turn_snow.log", drives / "slow_j_turn_snow.toml",
                 directory / "capture_a.log", directory / "capture_c.log",
                 directory / "daemon.stderr")
    address = f"\0smo-can-ci-{os.getpid()}"
    server = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    server.bind(address)
    stop = threading.Event()
    listener = threading.Thread(target=_listen, args=(server, s.notify, stop), daemon=True)
    listener.start()
    env = dict(os.environ, NOTIFY_SOCKET="@" + address[1:], WATCHDOG_USEC=str(WATCHDOG_USEC))
    env.pop("JOURNAL_STREAM", None)  # plain log lines on stderr, not the journal's
    smo_can = str(Path(sys.executable).with_name("smo-can"))
    with s.stderr.open("w") as stderr:
        daemon = subprocess.Popen(
            [smo_can, "run", "--interface", "socketcan", "--channel", INTERFACE,
             "--vehicle", str(s.vehicle), "--health-interval", "1", "--rate", str(LOOP_RATE)],
            stdout=subprocess.DEVNULL, stderr=stderr, env=env,
        )
        try:
            deadline = time.monotonic() + 120.0
            while not any(text.startswith("READY=1") for _, text in s.notify):
                assert daemon.poll() is None, s.stderr.read_text()
                assert time.monotonic() < deadline, "no READY=1 within 120 s"
                time.sleep(0.1)
            s.marks["ready"] = time.monotonic()
            # A: the drive in real time, with noise on other IDs, everything captured
            with s.capture_a.open("w") as capture:
                candump = subprocess.Popen(["candump", "-L", "-r", CAPTURE_BUFFER, INTERFACE], stdout=capture)
                # one noise ID at 100 Hz (the filter test needs more of its frames in the
                # drive's 17 s than the 10% of input frames it lets the kernel lose; two IDs
                # at 200 Hz, then 100, starved the emulated VM's daemon)
                noise = [subprocess.Popen(["cangen", INTERFACE, "-g", "10", "-I", ident, "-L", "8",
                                           "-D", "r"]) for ident in ("7A0",)]
                time.sleep(0.5)
                s.marks["play"] = time.monotonic()
                subprocess.run(["canplayer", "-I", str(s.log), f"{INTERFACE}=can0"], check=True)
                s.marks["played"] = time.monotonic()
                for process in noise:
                    process.terminate()
                time.sleep(0.5)
                candump.terminate()
                candump.wait()
            # B: ENOBUFS on send
            _sh(f"ip link set {INTERFACE} txqueuelen 1")
            _sh(f"tc qdisc add dev {INTERFACE} root tbf rate 50kbit burst 1600 latency 5ms")
            s.marks["flood"] = time.monotonic()
            subprocess.run(["cangen", INTERFACE, "-g", "0", "-I", "7A1", "-L", "8", "-n", "20000",
                            "-i"], check=False)
            time.sleep(1.0)
            _sh(f"tc qdisc del dev {INTERFACE} root")
            s.marks["flooded"] = time.monotonic()
            # C: the interface goes away and comes back
            _sh(f"ip link del {INTERFACE}")
            s.marks["deleted"] = time.monotonic()
            time.sleep(1.5)
            _sh(f"ip link add dev {INTERFACE} type vcan && ip link set up {INTERFACE}")
            s.marks["recreated"] = time.monotonic()
            time.sleep(2.0)
            with s.capture_c.open("w") as capture:
                candump = subprocess.Popen(["candump", "-L", "-r", CAPTURE_BUFFER, INTERFACE], stdout=capture)
                time.sleep(0.3)
                head = directory / "head.log"
                head.write_text("".join(s.log.read_text().splitlines(keepends=True)[:1500]))
                # The drive's start, played again while the daemon has not shown valid ticks
                # since the re-creation (at most 3 times): a stall of the emulated VM over a
                # whole play leaves the inputs stale (one CI run: 5 s of it in a 4.3 s play)
                base = _valid_ticks(s.stderr)
                for _ in range(3):
                    subprocess.run(["canplayer", "-I", str(head), f"{INTERFACE}=can0"],
                                   check=True)
                    s.plays += 1
                    time.sleep(1.2)  # a health line after the play
                    if _valid_ticks(s.stderr) - base >= 20:
                        break
                # D: SIGHUP (same files: a reload keeps everything), then SIGTERM
                s.marks["sighup"] = time.monotonic()
                daemon.send_signal(signal.SIGHUP)
                deadline = time.monotonic() + 60.0
                while ("event=reloaded" not in s.stderr.read_text(errors="replace")
                       and time.monotonic() < deadline and daemon.poll() is None):
                    time.sleep(0.2)
                s.marks["reloaded"] = time.monotonic()
                time.sleep(1.5)  # a health line after the reload
                s.marks["sigterm"] = time.monotonic()
                daemon.send_signal(signal.SIGTERM)
                s.exit_code = daemon.wait(timeout=10)
                s.marks["exited"] = time.monotonic()
                time.sleep(0.3)
                candump.terminate()
                candump.wait()
        finally:
            if daemon.poll() is None:
                daemon.kill()
                daemon.wait()
            stop.set()
            listener.join()
            server.close()
    return s
