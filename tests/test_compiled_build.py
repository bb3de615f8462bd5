"""The optional compiled build: its module list in one place, and which build runs.

tools/compiled_suite.sh runs the whole suite against the compiled wheel with
SMO_CAN_EXPECT_COMPILED=1; the ordinary run checks that it runs pure Python.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

from smo_can.estimation import COMPILED_CANDIDATES, build_description, compiled_modules

ROOT = Path(__file__).resolve().parents[1]
EXPECT_COMPILED = os.environ.get("SMO_CAN_EXPECT_COMPILED") == "1"


def test_the_build_compiles_the_modules_the_package_lists() -> None:
    with open(ROOT / "pyproject.toml", "rb") as file:
        listed = tomllib.load(file)["tool"]["smo-can"]["compiled-modules"]
    assert listed == [f"estimation.{name}" for name in COMPILED_CANDIDATES]
    for name in COMPILED_CANDIDATES:
        assert (ROOT / "smo_can" / "estimation" / f"{name}.py").is_file(), name


def test_the_expected_build_runs() -> None:
    expected = COMPILED_CANDIDATES if EXPECT_COMPILED else ()
    assert compiled_modules() == expected
    assert ("compiled by mypyc (12 of 12 modules)" if EXPECT_COMPILED
            else "pure Python") in build_description()


def test_version_names_the_build() -> None:
    result = subprocess.run([sys.executable, "-c", "from smo_can.cli.main import main; main()",
                             "--version"], capture_output=True, text=True, check=False,
                            cwd=ROOT / "tests")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("smo-can 0.1.0 (estimator: ")
    assert build_description() in result.stdout


def _backend(code: str, **environment: str) -> subprocess.CompletedProcess[str]:
    """Run ``code`` with the build backend imported as ``backend``, in the repository, as
    pip runs a PEP 517 hook (its own process, the backend-path on sys.path)."""
    env = {key: value for key, value in os.environ.items() if key != "SMO_CAN_COMPILE"}
    env.update(environment)
    prelude = ("import sys; sys.path.insert(0, 'tools/build'); import smo_can_build as backend\n")
    return subprocess.run([sys.executable, "-c", prelude + code], cwd=ROOT, env=env,
                          capture_output=True, text=True, check=False)


def test_the_compile_request_reads_yes_no_and_refuses_anything_else() -> None:
    code = "print(backend.compile_requested())"
    for value, expected in (("1", "True"), ("Yes", "True"), ("on", "True"), ("0", "False"),
                            ("", "False"), ("off", "False")):
        result = _backend(code, SMO_CAN_COMPILE=value)
        assert result.returncode == 0 and result.stdout.strip() == expected, value
    refused = _backend(code, SMO_CAN_COMPILE="please")
    assert refused.returncode != 0
    assert "SMO_CAN_COMPILE='please': expected 1 (or true, yes, on)" in refused.stderr


def test_an_editable_install_is_never_compiled() -> None:
    for hook in ("get_requires_for_build_editable()",
                 "prepare_metadata_for_build_editable('.')", "build_editable('.')"):
        result = _backend(f"backend.{hook}", SMO_CAN_COMPILE="1")
        assert result.returncode != 0, hook
        assert "not an editable one (pip install -e .)" in result.stderr, hook
    assert "mypy" not in _backend("print(backend.get_requires_for_build_editable())").stdout


def test_mypy_is_a_build_requirement_only_when_compiling() -> None:
    code = "print(backend.get_requires_for_build_wheel())"
    assert "mypy>=" in _backend(code, SMO_CAN_COMPILE="1").stdout
    assert "mypy" not in _backend(code).stdout


def test_the_sdist_carries_the_build_backend(tmp_path: Path) -> None:
    import tarfile

    result = _backend(f"print(backend.build_sdist({str(tmp_path)!r}))")
    assert result.returncode == 0, result.stderr
    with tarfile.open(tmp_path / result.stdout.split()[-1]) as sdist:
        names = {name.split("/", 1)[1] for name in sdist.getnames() if "/" in name}
    assert {"tools/build/smo_can_build.py", "setup.py", "pyproject.toml",
            "smo_can/estimation/observer.py"} <= names
