"""Build hook of the optional compiled estimation package.

``SMO_CAN_COMPILE=1 pip install .`` (or ``pip wheel .``) compiles the estimator's modules
listed in pyproject.toml's ``[tool.smo-can] compiled-modules`` with mypyc, which turns the
strictly typed Python into C extensions of the same behaviour (bit for bit:
tools/estimate_hashes.py); without it the package is pure Python, the source of truth.
Everything else about the build is in pyproject.toml.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

from setuptools import setup

COMPILE_VARIABLE = "SMO_CAN_COMPILE"
"""Environment variable that asks for the compiled build ("1"; anything else: pure Python)."""


def compiled_sources() -> list[str]:
    """The source files mypyc compiles, from pyproject.toml (one list, read by the build
    and by tools/compiled_suite.sh's check)."""
    root = Path(__file__).resolve().parent
    with open(root / "pyproject.toml", "rb") as file:
        modules = tomllib.load(file)["tool"]["smo-can"]["compiled-modules"]
    return [f"smo_can/{module.replace('.', '/')}.py" for module in modules]


def ext_modules() -> list[object]:
    """mypyc's extensions when the compiled build is asked for, else none."""
    if os.environ.get(COMPILE_VARIABLE, "") != "1":
        return []
    if os.environ.get("SMO_CAN_BUILD_REQUIREMENTS_PHASE") == "1":
        return []  # the backend only collects requirements: mypy is not installed yet
    from mypyc.build import mypycify  # a build requirement only when compiling

    return list(mypycify(compiled_sources(), opt_level="3"))


setup(ext_modules=ext_modules())
