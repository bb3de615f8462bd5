"""PEP 517 build backend: setuptools, plus mypy (for mypyc) when the compiled build is asked.

``SMO_CAN_COMPILE=1`` in the environment of ``pip install .`` / ``pip wheel .`` adds mypy to
the isolated build's requirements, and only :func:`build_wheel` tells setup.py to compile
(the other hooks never import mypyc); without it the build is setuptools' own and the
package pure Python. setup.py reads the request through :func:`compile_requested` too.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F403  (the hooks not overridden here)

COMPILE_VARIABLE = "SMO_CAN_COMPILE"
"""Environment variable that asks for the compiled build."""
YES = ("1", "true", "yes", "on")
NO = ("", "0", "false", "no", "off")
"""The values of :data:`COMPILE_VARIABLE` that ask for the compiled or the pure build (any
case); any other value is refused rather than read as either."""
MYPYC_REQUIREMENT = "mypy>=1.10,<3"
"""mypyc ships with mypy; the compiled build was checked with mypy 2.5."""
WHEEL_PHASE = "SMO_CAN_BUILDING_WHEEL"
"""Set while :func:`build_wheel` runs setup.py: the one phase that compiles (requirements,
metadata and sdists never need mypyc, which is not installed before requirements are)."""


def compile_requested() -> bool:
    """Whether the environment asks for the compiled build; a value that is neither yes nor
    no raises ValueError naming the accepted ones."""
    value = os.environ.get(COMPILE_VARIABLE, "").strip().lower()
    if value in YES:
        return True
    if value in NO:
        return False
    raise ValueError(f"{COMPILE_VARIABLE}={os.environ[COMPILE_VARIABLE]!r}: expected 1 (or "
                     f"true, yes, on) for the compiled build, or 0 / unset for pure Python")


def _refuse_editable() -> None:
    if compile_requested():
        raise RuntimeError(f"{COMPILE_VARIABLE}=1 is for a wheel or a regular install "
                           "(pip install .), not an editable one (pip install -e .): compiled "
                           "modules beside their sources would hide every edit of them; "
                           f"unset {COMPILE_VARIABLE} for the editable, pure-Python install")


@contextlib.contextmanager
def _wheel_phase() -> Iterator[None]:
    os.environ[WHEEL_PHASE] = "1"
    try:
        yield
    finally:
        del os.environ[WHEEL_PHASE]


def get_requires_for_build_wheel(config_settings: dict[str, object] | None = None) -> list[str]:
    """setuptools' requirements, plus mypy when compiling."""
    extra = [MYPYC_REQUIREMENT] if compile_requested() else []
    return list(_setuptools.get_requires_for_build_wheel(config_settings)) + extra


def build_wheel(wheel_directory: str, config_settings: dict[str, object] | None = None,
                metadata_directory: str | None = None) -> str:
    """setuptools' wheel, compiled when asked (setup.py sees :data:`WHEEL_PHASE`)."""
    with _wheel_phase():
        return str(_setuptools.build_wheel(wheel_directory, config_settings, metadata_directory))


def get_requires_for_build_editable(config_settings: dict[str, object] | None = None) -> list[str]:
    """An editable install is never compiled: refused when asked, else setuptools' own."""
    _refuse_editable()
    return list(_setuptools.get_requires_for_build_editable(config_settings))


def prepare_metadata_for_build_editable(metadata_directory: str,
                                        config_settings: dict[str, object] | None = None) -> str:
    """setuptools' editable metadata, the compiled build refused (as above)."""
    _refuse_editable()
    return str(_setuptools.prepare_metadata_for_build_editable(metadata_directory,
                                                               config_settings))


def build_editable(wheel_directory: str, config_settings: dict[str, object] | None = None,
                   metadata_directory: str | None = None) -> str:
    """setuptools' editable build, the compiled build refused (as above)."""
    _refuse_editable()
    return str(_setuptools.build_editable(wheel_directory, config_settings, metadata_directory))
