"""PEP 517 build backend: setuptools, plus mypy (for mypyc) when the compiled build is asked.

``SMO_CAN_COMPILE=1`` in the environment of ``pip install .`` / ``pip wheel .`` adds mypy to
the isolated build's requirements so that setup.py can compile; without it the build is
setuptools' own and the package pure Python.
"""

from __future__ import annotations

import os

from setuptools import build_meta as _setuptools
from setuptools.build_meta import *  # noqa: F403  (the hooks not overridden here)

MYPYC_REQUIREMENT = "mypy>=1.10,<3"
"""mypyc ships with mypy; the compiled build was checked with mypy 2.5."""


REQUIREMENTS_PHASE = "SMO_CAN_BUILD_REQUIREMENTS_PHASE"
"""Set while setuptools runs setup.py only to collect requirements: mypyc is not installed
yet then, and setup.py must not import it."""


def _compiling() -> bool:
    return os.environ.get("SMO_CAN_COMPILE", "") == "1"


def get_requires_for_build_wheel(config_settings: dict[str, object] | None = None) -> list[str]:
    """setuptools' requirements, plus mypy when compiling."""
    extra = [MYPYC_REQUIREMENT] if _compiling() else []
    os.environ[REQUIREMENTS_PHASE] = "1"
    try:
        return list(_setuptools.get_requires_for_build_wheel(config_settings)) + extra
    finally:
        del os.environ[REQUIREMENTS_PHASE]


def get_requires_for_build_editable(config_settings: dict[str, object] | None = None) -> list[str]:
    """An editable install is never compiled: the sources it points at are what runs."""
    return list(_setuptools.get_requires_for_build_editable(config_settings))


def build_editable(wheel_directory: str, config_settings: dict[str, object] | None = None,
                   metadata_directory: str | None = None) -> str:
    """setuptools' editable build, with the compiled build refused rather than half made
    (compiled modules beside their sources would shadow every edit of them)."""
    if _compiling():
        raise RuntimeError("SMO_CAN_COMPILE=1 is for a wheel or a regular install "
                           "(pip install .), not an editable one (pip install -e .)")
    return str(_setuptools.build_editable(wheel_directory, config_settings, metadata_directory))
