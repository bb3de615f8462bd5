"""mypyc's class attributes, without needing mypy where the package runs.

The optional compiled build (setup.py, ``SMO_CAN_COMPILE=1``) reads ``@mypyc_attr(...)`` at
compile time; at run time the decorator changes nothing. This module gives the real one
when mypy_extensions is installed and a no-op otherwise, so that the pure-Python package
needs no more than its dependencies. It is not compiled itself.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, TypeVar

_T = TypeVar("_T")

if TYPE_CHECKING:
    from mypy_extensions import mypyc_attr
else:
    try:
        from mypy_extensions import mypyc_attr
    except ImportError:  # the pure-Python package without mypy: nothing to tell a compiler

        def mypyc_attr(*attrs: str, **kwattrs: object) -> Callable[[_T], _T]:
            """The no-op stand-in of mypy_extensions.mypyc_attr."""
            return lambda cls: cls

__all__ = ["mypyc_attr"]
