"""How far ``smo-can draft`` gets on every DBC of the installed opendbc: per DBC, whether the
draft loads as written, else the roles no signal is named as and those whose scale is left
to give (not a test: a measure of the draft's reach, quoted in closing notes).

  .venv/bin/python tools/draft_coverage.py            # one line per DBC, then the count
"""

from __future__ import annotations

import sys
import tempfile
import warnings
from pathlib import Path

from smo_can.can.config import load_can_config
from smo_can.can.dbc import OPENDBC_PREFIX, load_dbc, opendbc_names
from smo_can.can.draft import draft_mapping, draft_toml
from smo_can.errors import ConfigError


def main() -> int:
    warnings.simplefilter("ignore")
    names = opendbc_names()
    loads = 0
    with tempfile.TemporaryDirectory() as folder:
        for name in names:
            spec = OPENDBC_PREFIX + name
            draft = draft_mapping(load_dbc(spec, base=Path(folder), used=()).database, spec)
            missing = [r.role for r in draft.roles if r.chosen is None]
            unscaled = [r.role for r in draft.roles
                        if r.chosen is not None and r.chosen.scale is None]
            path = Path(folder) / f"{name}.toml"
            path.write_text(draft_toml(draft), encoding="utf-8")
            try:
                load_can_config(path)
            except ConfigError:
                verdict = (f"no signal named: {', '.join(missing) or '-'}; scale to give: "
                           f"{', '.join(unscaled) or '-'}")
            else:
                verdict = "loads as drafted"
                loads += 1
            print(f"{name:45s} {verdict}")
    print(f"{loads} of {len(names)} opendbc DBCs load as drafted")
    return 0


if __name__ == "__main__":
    sys.exit(main())
