"""Estimation: the observer and its baselines as pure numerics on SensorSample -> Estimate.

SI units and ISO 8855 axes; no file, bus or clock. Imports nothing of smo_can but
:mod:`smo_can.errors`.
"""

from __future__ import annotations

import importlib
import importlib.machinery

COMPILED_CANDIDATES = (
    "records", "bicycle", "plausibility", "sensor_watch", "yaw_drift", "yaw_offset",
    "consistency", "bank", "trust", "base", "observer", "baselines",
)
"""The modules the optional compiled build compiles (pyproject.toml's ``[tool.smo-can]
compiled-modules``, checked equal by a test)."""


def compiled_modules() -> tuple[str, ...]:
    """The modules of this package that run as C extensions (mypyc's build), in
    :data:`COMPILED_CANDIDATES` order; empty for the pure-Python package."""
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    found = []
    for name in COMPILED_CANDIDATES:
        module = importlib.import_module(f"{__name__}.{name}")
        if str(getattr(module, "__file__", "")).endswith(suffixes):
            found.append(name)
    return tuple(found)


def build_description() -> str:
    """One line on how the estimator runs: pure Python, or compiled (how many modules)."""
    compiled = compiled_modules()
    if not compiled:
        return "estimator: pure Python"
    return f"estimator: compiled by mypyc ({len(compiled)} of {len(COMPILED_CANDIDATES)} modules)"
