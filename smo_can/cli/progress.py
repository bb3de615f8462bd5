"""Progress bars for long work (tqdm), shown only when stderr is a terminal."""

from __future__ import annotations

import sys
from typing import Any


class _Quiet:
    """What a progress bar offers, doing nothing (stderr is a file or a pipe)."""

    n: float = 0.0

    def update(self, n: float = 1) -> None:
        self.n += n

    def close(self) -> None:
        pass

    def __enter__(self) -> _Quiet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress_bar(total: float | None = None, desc: str = "", unit: str = "it",
                 **options: Any) -> Any:
    """A tqdm bar on stderr when it is a terminal, else a silent stand-in (same methods:
    ``update``, ``close``, context manager)."""
    if not sys.stderr.isatty():
        return _Quiet()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False, **options)
