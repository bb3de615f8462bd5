"""The systemd unit verifies and stays hardened (systemd-analyze, offline)."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "systemd" / "smo-can@.service"
ANALYZE = shutil.which("systemd-analyze")

pytestmark = pytest.mark.skipif(
    ANALYZE is None and os.environ.get("CI") != "true",
    reason="systemd-analyze is not installed (mandatory in CI)",
)


def instance(tmp_path: Path) -> Path:
    """The unit as an instance for vcan0, ExecStart pointing at this environment's smo-can."""
    executable = Path(sys.executable).with_name("smo-can")
    text = UNIT.read_text().replace("/opt/smo-can/.venv/bin/smo-can", str(executable))
    path = tmp_path / "smo-can@vcan0.service"
    path.write_text(text)
    return path


def test_unit_verifies(tmp_path: Path) -> None:
    assert ANALYZE is not None, "systemd-analyze missing in CI"
    result = subprocess.run([ANALYZE, "verify", str(instance(tmp_path))],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "smo-can" not in result.stderr, result.stderr


def test_unit_security_exposure_is_low(tmp_path: Path) -> None:
    assert ANALYZE is not None
    result = subprocess.run([ANALYZE, "security", "--offline=true", str(instance(tmp_path))],
                            capture_output=True, text=True, timeout=60)
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", result.stdout)
    assert match, result.stdout + result.stderr
    assert float(match.group(1)) <= 1.2  # measured 1.2 "OK": the state directory costs nothing


def test_unit_has_the_contract() -> None:
    text = UNIT.read_text()
    for line in ("Type=notify", "WatchdogSec=", "Restart=on-failure", "BindsTo=sys-subsystem-net-",
                 "DynamicUser=yes", "NoNewPrivileges=yes", "ProtectSystem=strict",
                 "RestrictAddressFamilies=AF_CAN AF_UNIX AF_NETLINK", "CapabilityBoundingSet=\n",
                 "MemoryDenyWriteExecute=yes", "RestartPreventExitStatus=3", "ExecReload=",
                 "StateDirectory=smo-can\n", " --state /var/lib/smo-can/%i.json"):
        assert line in text, line
    # the state directory is the only writable path: no ReadWritePaths= beside it
    assert "ReadWritePaths=" not in text
