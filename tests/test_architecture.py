"""The rooms import one way (docs/architecture.md): a room never imports one to its left."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "smo_can"
FORBIDDEN = {
    "estimation": {"io", "scoring", "can", "daemon", "tuning", "testing", "cli", "sim"},
    "io": {"scoring", "can", "daemon", "tuning", "testing", "cli", "sim"},
    "scoring": {"can", "daemon", "tuning", "testing", "cli", "sim"},
    "can": {"daemon", "tuning", "testing", "cli", "sim"},
    "daemon": {"tuning", "testing", "cli", "sim"},
    "sim": {"can", "scoring", "daemon", "tuning", "testing", "cli"},
}


def imported_rooms(path: Path) -> set[str]:
    """The smo_can sub-packages a module imports (absolute imports only)."""
    rooms = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        names = ([alias.name for alias in node.names] if isinstance(node, ast.Import)
                 else [node.module] if isinstance(node, ast.ImportFrom) and node.module else [])
        for name in names:
            parts = name.split(".")
            if parts[0] == "smo_can" and len(parts) > 1:
                rooms.add(parts[1])
    return rooms


@pytest.mark.parametrize("room", sorted(FORBIDDEN))
def test_a_room_imports_only_the_rooms_below_it(room: str) -> None:
    modules = sorted((PACKAGE / room).rglob("*.py"))
    assert modules, room
    for module in modules:
        wrong = imported_rooms(module) & FORBIDDEN[room]
        assert not wrong, f"{module.relative_to(PACKAGE)} imports {sorted(wrong)}"
