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
