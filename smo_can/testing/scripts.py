"""Helpers of the repository's ``tools/*.py`` scripts (scripts, not a package): import one by
its path; the header line of a table one writes."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from types import ModuleType


def load_script(path: str | Path) -> ModuleType:
    """Import the Python file at ``path`` as a module named after it (registered in
    ``sys.modules``, so its dataclasses and pickling work). Raises ImportError."""
    path = Path(path)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    if spec is None or spec.loader is None:
        raise ImportError(f"{path}: not a Python file that can be imported")
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def current_commit() -> str:
    """The short hash of the checkout's HEAD (``git rev-parse --short HEAD`` in the working
    directory), or ``unknown`` outside a git checkout."""
    try:
        done = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=False)
    except OSError:
        return "unknown"
    return done.stdout.strip() or "unknown"


def written_by(command: str) -> str:
    """The header line of a table a tool writes: ``Written by `command` at commit HASH.``"""
    return f"Written by `{command}` at commit {current_commit()}."
