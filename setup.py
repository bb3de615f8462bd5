"""Build hook of the optional compiled estimation package.

``SMO_CAN_COMPILE=1 pip install .`` (or ``pip wheel .``) compiles the estimator's modules
listed in pyproject.toml's ``[tool.smo-can] compiled-modules`` with mypyc, which turns the
strictly typed Python into C extensions of the same behaviour (bit for bit:
tools/estimate_hashes.py); without it the package is pure Python, the source of truth.
Only the backend's wheel phase compiles (tools/build/smo_can_build.py). Everything else
about the build is in pyproject.toml.
"""

from __future__ import annotations

import atexit
import inspect
import os
import shlex
import shutil
import sys
import sysconfig
import tempfile
import tomllib
from pathlib import Path

from setuptools import setup

ROOT = Path(__file__).resolve().parent
sys.path.insert(0, str(ROOT / "tools" / "build"))
from smo_can_build import WHEEL_PHASE, compile_requested  # noqa: E402

REMEDY = ("apt-get install gcc python3-dev (a Python of its own, e.g. pyenv's, brings its "
          "headers), or install without SMO_CAN_COMPILE for the pure-Python package")


def compiled_sources() -> list[str]:
    """The source files mypyc compiles, from pyproject.toml (one list, also checked by
    tests/test_compiled_build.py)."""
    with open(ROOT / "pyproject.toml", "rb") as file:
        modules = tomllib.load(file)["tool"]["smo-can"]["compiled-modules"]
    return [f"smo_can/{module.replace('.', '/')}.py" for module in modules]


def check_toolchain() -> None:
    """Fail at once, with the remedy, when no C compiler or no Python.h is there (else the
    build would fail a minute later on gcc's own words)."""
    compiler = shlex.split(os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc")[0]
    if shutil.which(compiler) is None:
        sys.exit(f"SMO_CAN_COMPILE=1: no C compiler {compiler!r} found; {REMEDY}")
    headers = Path(sysconfig.get_paths()["include"]) / "Python.h"
    if not headers.is_file():
        sys.exit(f"SMO_CAN_COMPILE=1: Python's headers are missing ({headers}); {REMEDY}")


def ext_modules() -> list[object]:
    """mypyc's extensions when the compiled build is asked for and a wheel is built."""
    if not compile_requested() or os.environ.get(WHEEL_PHASE) != "1":
        return []
    check_toolchain()
    try:
        from mypyc.build import mypycify
    except ImportError:
        sys.exit("SMO_CAN_COMPILE=1 needs mypy (mypyc) in the build environment: pip "
                 "installs it in an isolated build; with --no-build-isolation, pip install "
                 "'mypy>=1.10,<3' first")
    options: dict[str, str] = {"opt_level": "3", "target_dir": str(BUILD_BASE / "mypyc")}
    if "group_name" in inspect.signature(mypycify).parameters:
        options["group_name"] = "smo_can"  # the shared runtime library's name, not a hash
    return list(mypycify(compiled_sources(), **options))


BUILD_BASE = Path(tempfile.mkdtemp(prefix="smo-can-build-"))
"""A fresh build directory per compiled build: a build/ left by an earlier one (other
modules, another runtime library) is never reused or packaged."""
atexit.register(shutil.rmtree, BUILD_BASE, ignore_errors=True)
compiled = ext_modules()
setup(ext_modules=compiled, options={"build": {"build_base": str(BUILD_BASE)}} if compiled else {})
