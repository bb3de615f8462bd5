"""Loading a DBC as opendbc and CANdb++ publish them: a problem in a message the CAN mapping
does not use is a warning, never a refusal of the whole file.

cantools refuses a whole file for one bad statement anywhere in it (strict=True: overlapping
signals, a signal outside its message; even strict=False: a VAL_ naming no signal, a 29-bit
ID written without bit 31, one line its grammar cannot read). Here the text is loaded with
strict=False and, where cantools refuses it, repaired line by line for what lies outside the
used messages; every message is then checked with cantools' own strict rules. A problem in a
used message (it does not parse, its signals overlap or do not fit, it shares its frame
identity or its name) is a :class:`~smo_can.errors.ConfigError`; the same problem in an
unused message is counted in :attr:`LoadedDbc.warnings` and the message is left out of the
database. Lines that parse are never rewritten.

A message longer than 8 bytes is a CAN FD one (``Message.is_fd``) whether or not the DBC says
so with ``VFrameFormat``: a classic frame carries at most 8, and opendbc's CAN FD DBCs
(``hyundai_canfd_generated``: 16 to 64 bytes) have no such attribute, which left cantools
taking them as classic and every frame on the bus as another sender's.

``load_dbc("opendbc:NAME", ...)`` reads a DBC of the installed ``opendbc`` package.
"""

from __future__ import annotations

import bisect
import difflib
import functools
import importlib
import os
import re
import sys
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

from cantools.database.can import Database, Message
from cantools.database.can.formats import dbc as dbc_format
from cantools.database.can.internal_database import InternalDatabase
from cantools.database.errors import Error as CantoolsError
from textparser import Grammar, ParseError, Parser

from smo_can.errors import ConfigError
from smo_can.io.files import read_regular

MAX_DBC_BYTES = 64 * 1024 * 1024
"""The largest DBC file read [bytes] (the largest opendbc ships is under 1 MiB)."""

OPENDBC_PREFIX = "opendbc:"
"""``opendbc:NAME`` names a DBC of the installed opendbc package instead of a file."""

_FOLLOWING = "\nBS_:"
"""A statement valid anywhere, put after one parsed on its own."""

_MAX_PASSES = 64
"""Repairs tried before giving up (each is one more parse of the whole text)."""

CLASSIC_LENGTH = 8
"""The most bytes a classic CAN frame carries: a longer message is a CAN FD one."""

_SHOWN_NAMES = 5
_EXTENDED = 0x80000000
"""Bit 31 of a DBC frame ID: the ID is a 29-bit (extended) one."""
_INDEPENDENT = "VECTOR__INDEPENDENT_SIG_MSG"
"""CANdb++'s pseudo message of unassigned signals (cantools skips it by name)."""

_GRAMMAR_KINDS = frozenset({
    "VERSION", "NS_", "BS_", "BU_", "BO_", "EV_", "ENVVAR_DATA_", "CM_", "BA_DEF_", "BA_DEF_DEF_",
    "BA_", "BA_DEF_REL_", "BA_DEF_DEF_REL_", "BA_REL_", "VAL_", "VAL_TABLE_", "SIG_VALTYPE_",
    "SG_MUL_VAL_", "BO_TX_BU_", "SIG_GROUP_",
})
"""The statements cantools' DBC grammar reads."""
_OTHER_KINDS = frozenset({
    "BA_DEF_SGTYPE_", "BA_SGTYPE_", "CAT_", "CAT_DEF_", "EV_DATA_", "FILTER", "NS_DESC_",
    "SGTYPE_", "SGTYPE_VAL_", "SIG_TYPE_REF_", "SIGTYPE_VALTYPE_",
})
"""DBC statements cantools' tokenizer knows but its grammar does not read."""
_STATEMENT_KINDS = _GRAMMAR_KINDS | _OTHER_KINDS

_STRING_OR_COMMENT = re.compile(r'"(?:\\"|[^"])*?"|//[^\n]*', re.DOTALL)
"""A string or a // comment, as cantools' tokenizer reads them."""
_FIRST_WORD = re.compile(r"[ \t\r\f\v]*([A-Za-z0-9_]+)")
_NS_END = re.compile(r"[ \t\r\f\v]*[A-Za-z0-9_]+[ \t\r\f\v]*:")
_QUOTED = r'"(?:\\"|[^"])*?"'
_REFERENCES: dict[str, re.Pattern[str]] = {
    kind: re.compile(r"\s*" + pattern) for kind, pattern in {
        "BO_": r"BO_\s+(?P<id>\d+)\s+(?P<word>\w+)",
        "CM_": r"CM_\s+(?:BO_|SG_)\s+(?P<id>\d+)",
        "VAL_": r"VAL_\s+(?P<id>\d+)\s+(?P<word>\w+)",
        "BA_": rf"BA_\s+{_QUOTED}\s+(?:BO_|SG_)\s+(?P<id>\d+)",
        "BA_REL_": rf"BA_REL_\s+{_QUOTED}\s+(?:BU_SG_REL_\s+\w+\s+SG_|BU_BO_REL_\s+\w+)\s+(?P<id>\d+)",
        "SIG_VALTYPE_": r"SIG_VALTYPE_\s+(?P<id>\d+)\s+(?P<word>\w+)",
        "BO_TX_BU_": r"BO_TX_BU_\s+(?P<id>\d+)",
        "SG_MUL_VAL_": r"SG_MUL_VAL_\s+(?P<id>\d+)",
        "SIG_GROUP_": r"SIG_GROUP_\s+(?P<id>\d+)",
        "SIG_TYPE_REF_": r"SIG_TYPE_REF_\s+(?P<id>\d+)",
    }.items()
}
"""Where each statement names the DBC frame ID of its message (and a name after it)."""
_UNNUMBERED_BLOCK = re.compile(r"\s*BO_\s+\S+\s+([^\s:]+)")
"""A BO_ whose ID is no number: its name, to say which message it is."""
_LONG_NAME = re.compile(r'\s*BA_\s+"SystemMessageLongSymbol"\s+BO_\s+(\d+)\s+"((?:\\"|[^"])*?)"')
_BARE_FRACTION = re.compile(r'"(?:\\"|[^"])*?(?:"|$)|//.*|(?<![\w.])([-+]?)\.(?=\d)')
"""A number written without its leading 0 (``.25``), outside strings and comments."""
_UNUSED = re.compile(r"unused (VAL_|SIG_VALTYPE_) entries in DBC:")
_UNUSED_ENTRY = re.compile(r"(VAL_|SIG_VALTYPE_) (\d+) (\S+)")
_IN_MESSAGE = re.compile(r"in message (\w+)\.$")

_KINDS = {
    "numbers": "number{s} written without the leading 0 completed",
    "extended": "frame ID{s} above 0x7FF written without bit 31 read as 29-bit",
    "beyond": "message{s} with a frame ID beyond 29 bits ignored",
    "collides": "message{s} whose ID above 0x7FF without the 29-bit flag is another's with it "
                "ignored",
    "VAL_": "VAL_ statement{s} naming no signal removed",
    "SIG_VALTYPE_": "SIG_VALTYPE_ statement{s} naming no signal removed",
    "semicolon": "comment{s} without the closing ';' completed",
    "comment": "comment{s} cantools cannot parse dropped",
    "unparsed": "message{s} cantools cannot parse ignored",
    "statement": "statement{s} cantools cannot parse dropped",
    "unread": "statement{s} cantools does not read dropped",
    "refused": "message{s} cantools refuses ignored",
    "overlapping": "message{s} with overlapping signals ignored",
    "outside": "message{s} with signals outside their length ignored",
    "strict": "message{s} failing cantools' strict checks ignored",
    "identity": "message{s} sharing a frame identity ignored",
    "name": "message{s} sharing a name ignored",
}
"""The warning of each kind of problem: ``N <text> (names)``."""


@dataclass(frozen=True)
class LoadedDbc:
    """A DBC loaded for a CAN mapping: the database and what was left out or repaired."""

    database: Database
    """The messages that pass cantools' strict checks (every used message does)."""
    source: str
    """The file path, or ``opendbc:NAME``."""
    warnings: tuple[str, ...]
    """One line per kind of problem outside the used messages, counted and named."""

    @property
    def path(self) -> Path | None:
        """The file it was read from (None for an opendbc name: composed or packaged)."""
        return None if self.source.startswith(OPENDBC_PREFIX) else Path(self.source)

    @property
    def label(self) -> str:
        """How messages name it: the file name, or ``opendbc:NAME``."""
        return self.source if self.path is None else self.path.name


def _printable(text: str) -> str:
    """``text`` with control characters shown as escapes (a binary file's bytes in an error
    must not drive the terminal)."""
    return "".join(c if c.isprintable() or c in "\n\t" else repr(c)[1:-1] for c in text)


def load_dbc(name_or_path: str | Path, *, base: Path, used: Collection[str]) -> LoadedDbc:
    """Load a DBC file or ``opendbc:NAME``; a problem in a message outside ``used`` (the
    names of the messages the CAN mapping uses) is a warning, in a used one a ConfigError.

    A relative path is looked for beside ``base`` (the config's folder), then in the
    bundled dbc/ directory. A used name the DBC lacks is not checked here."""
    spec = str(name_or_path)
    try:
        if spec.startswith(OPENDBC_PREFIX):
            return parse_dbc_text(opendbc_dbc_text(spec[len(OPENDBC_PREFIX):]), source=spec,
                                  used=used)
        path = _resolve(Path(name_or_path), base)
        notes = _Notes()
        text = _decode(_read_capped(path), path, notes)
        return _load(text, str(path), frozenset(used), notes)
    except ConfigError as exc:
        raise ConfigError(_printable(str(exc))) from None


def parse_dbc_text(text: str, *, source: str, used: Collection[str]) -> LoadedDbc:
    """Load DBC text (see :func:`load_dbc`); ``source`` names it in messages and warnings."""
    return _load(text, source, frozenset(used), _Notes())


def opendbc_names() -> list[str]:
    """Every DBC name of the installed opendbc (``opendbc:NAME``), its generated ones too."""
    opendbc = _opendbc("")
    directory = str(opendbc.DBC_PATH)
    return sorted({p[:-4] for p in os.listdir(directory) if p.endswith(".dbc")}
                  | set(_generated(opendbc)))


def opendbc_dbc_text(name: str) -> str:
    """The text of opendbc's DBC ``name`` (no ``.dbc``): a ``*_generated`` one as opendbc
    composes it from its generator sources, any other read from its dbc/ folder."""
    opendbc = _opendbc(name)
    generated = _generated(opendbc) if name.endswith("_generated") else {}
    if name in generated:
        return generated[name]
    directory = str(opendbc.DBC_PATH)
    path = Path(os.path.join(directory, f"{name}.dbc"))
    if re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9_.-]*", name) and path.is_file():
        return _decode(_read_capped(path), path, _Notes())
    known = opendbc_names()
    close = difflib.get_close_matches(name, known, n=5, cutoff=0.5)
    brand = [k for k in known if k.split("_")[0] == name.split("_")[0] and k not in close]
    hint = f"; close matches: {', '.join(close)}" if close else f"; it has: {_listed(known, 12)}"
    if brand:
        hint += f"; its other {name.split('_')[0]}_* DBCs: {_listed(brand, 12)}"
    raise ConfigError(f"{OPENDBC_PREFIX}{name}: opendbc has no DBC {name!r}{hint} (a car's DBC is "
                      "named in opendbc/car/<brand>/values.py, its dbc_dict)")


# --- files -----------------------------------------------------------------------------------


def _opendbc(name: str) -> ModuleType:
    """The opendbc package (an optional dependency)."""
    try:
        return importlib.import_module("opendbc")
    except ImportError:
        raise ConfigError(f"{OPENDBC_PREFIX}{name} needs the opendbc package: "
                          "pip install 'smo-can[opendbc]'") from None


def _generated(opendbc: ModuleType) -> dict[str, str]:
    """opendbc's generated DBCs by name (older opendbc wrote them into its dbc/ folder)."""
    get = getattr(opendbc, "get_generated_dbcs", None)
    return dict(get()) if callable(get) else {}


def _resolve(path: Path, base: Path) -> Path:
    """``path`` itself if absolute, else beside ``base``, else in the bundled dbc/."""
    if path.is_absolute():
        candidates = [path]
    else:
        candidates = [base / path]
        bundled = _bundled_directory()
        if bundled is not None:
            candidates.append(bundled / path)
    for candidate in candidates:
        if os.path.lexists(candidate):
            return candidate
    raise ConfigError(f"DBC file {str(path)!r} not found (looked for "
                      f"{', '.join(str(c) for c in candidates)})")


def bundled_dbc_directory() -> Path:
    """Where the project's own DBC files are (source tree, or installed data files: in the
    environment's prefix, or beside the package after ``pip install --target DIR``)."""
    beside_package = Path(__file__).resolve().parents[2]
    candidates = [
        beside_package / "dbc",
        Path(sys.prefix) / "share" / "smo-can" / "dbc",
        beside_package / "share" / "smo-can" / "dbc",
    ]
    for candidate in candidates:
        if (candidate / "smo_can.dbc").exists():
            return candidate
    raise ConfigError(
        "cannot find the bundled dbc/smo_can.dbc (looked in "
        + ", ".join(str(c) for c in candidates) + ")"
    )


def _bundled_directory() -> Path | None:
    """The project's dbc/ directory, None if it is not installed."""
    try:
        return bundled_dbc_directory()
    except ConfigError:
        return None


def _read_capped(path: Path) -> bytes:
    """The bytes of a regular file of at most MAX_DBC_BYTES; never blocks on a FIFO or a
    device (:func:`smo_can.io.files.read_regular`)."""
    return read_regular(path, "DBC file", MAX_DBC_BYTES)


def _decode(data: bytes, path: Path, notes: _Notes) -> str:
    """UTF-8 (a BOM dropped), else Windows-1252: CANdb++ writes that."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        high = sum(1 for byte in data if byte >= 0x80)
        notes.add_line(f"not UTF-8 (byte {data[exc.start]:#04x} at line {line}): read as "
                       f"Windows-1252, CANdb++'s encoding ({high} non-ASCII bytes)")
        return data.decode("cp1252", errors="replace")


# --- the text and its statements ----------------------------------------------------------


@dataclass
class _Text:
    """The DBC as lines (split at \\n only, as cantools counts them), each with its line
    number in the text as given (lines are replaced or removed, never inserted)."""

    lines: list[str]
    origin: list[int]
    protected: dict[int, str] = field(default_factory=dict)
    """Line number in the text as given -> the used message it belongs to (its BO_ and SG_
    lines, and the statements naming its ID): no repair may remove one."""
    source: str = ""

    @classmethod
    def of(cls, text: str) -> _Text:
        lines = text.split("\n")
        return cls(lines, list(range(1, len(lines) + 1)))

    def protect(self, used: frozenset[str], source: str) -> None:
        """Mark the lines of the used messages (read line by line, before any repair)."""
        self.source = source
        ids: dict[int, str] = {}
        block: str | None = None
        for number, line in zip(self.origin, self.lines, strict=True):
            start = _BLOCK_START.match(line)
            if start is not None:  # an SG_ line is its latest BO_'s, even one out of place
                block = start.group(2) if start.group(2) in used else None
                if block is not None:
                    ids[int(start.group(1))] = block
                    self.protected[number] = block
            elif block is not None and _SIGNAL_LINE.match(line):
                self.protected[number] = block
        for number, line in zip(self.origin, self.lines, strict=True):
            naming = _NAMING.match(line)
            if naming is not None and int(naming.group(1)) in ids:
                self.protected[number] = ids[int(naming.group(1))]

    def joined(self) -> str:
        return "\n".join(self.lines)


@dataclass(frozen=True)
class _Statement:
    """One DBC statement: lines [start, stop) of the text (a BO_ with its SG_ lines)."""

    kind: str
    start: int
    stop: int
    frame: int | None = None
    """The DBC frame ID of the message it belongs to (bit 31: extended), if it names one."""
    frame_at: tuple[int, int, int] | None = None
    """(line, first column, end column) of that ID."""
    word: str | None = None
    """The name after the ID: a BO_'s message, a VAL_'s or SIG_VALTYPE_'s signal."""


class _Index:
    """The statements of a text and the messages they belong to."""

    def __init__(self, text: _Text) -> None:
        self.text = text
        self.line_starts = list(_line_starts(text.lines))
        self.inside = _lines_inside_strings(text.joined(), self.line_starts)
        """The lines that begin inside a string (a comment's continuation lines)."""
        self.statements = _statements(text.lines, self.inside)
        self.statement_at = [-1] * len(text.lines)
        for k, statement in enumerate(self.statements):
            following = (self.statements[k + 1].start if k + 1 < len(self.statements)
                         else len(text.lines))
            self.statement_at[statement.start:following] = [k] * (following - statement.start)
        self.long_names = _long_names(text.lines, self.statements)
        self.blocks: dict[int, list[_Statement]] = {}
        self.references: dict[int, list[_Statement]] = {}
        for statement in self.statements:
            if statement.frame is not None:
                group = self.blocks if statement.kind == "BO_" else self.references
                group.setdefault(statement.frame, []).append(statement)

    def name(self, block: _Statement) -> str:
        """The message's name as cantools gives it (SystemMessageLongSymbol, if set)."""
        word = block.word or "?"
        return word if block.frame is None else self.long_names.get(block.frame, word)

    def block_named(self, name: str) -> _Statement | None:
        return next((b for bs in self.blocks.values() for b in bs if self.name(b) == name), None)

    def owner(self, statement: _Statement, used: frozenset[str]) -> str | None:
        """The used message a statement belongs to (a BO_: its own), None if none."""
        if statement.kind == "BO_":
            return self.name(statement) if self.name(statement) in used else None
        if statement.frame is None:
            return None
        names = (self.name(b) for b in self.blocks.get(statement.frame, ()))
        return next((n for n in names if n in used), None)

    def text_of(self, statement: _Statement) -> str:
        return "\n".join(self.text.lines[statement.start:statement.stop])

    def where(self, line: int) -> str:
        return f"line {self.text.origin[line]}"


def _line_starts(lines: list[str]) -> Iterable[int]:
    offset = 0
    for line in lines:
        yield offset
        offset += len(line) + 1


_BLOCK_START = re.compile(r"[ \t]*BO_[ \t]+(\d+)[ \t]+(\w+)[ \t]*:")
_SIGNAL_LINE = re.compile(r"[ \t]*SG_[ \t]")
_NAMING = re.compile(r'[ \t]*(?:CM_[ \t]+(?:BO_|SG_)|BA_[ \t]+"[^"]*"[ \t]+(?:BO_|SG_)|VAL_|'
                     r"SIG_VALTYPE_|BO_TX_BU_|SG_MUL_VAL_|SIG_GROUP_)[ \t]+(\d+)")
"""A statement naming a message by its ID (as written: before any rewrite)."""
_SWALLOWED = re.compile(r"\n[ \t]*(?:SG_|BO_|CM_|BA_|BA_DEF_|VAL_|VAL_TABLE_|SIG_VALTYPE_|"
                        r"BO_TX_BU_|SG_MUL_VAL_|EV_|BU_|BS_|NS_)[ \t]")
"""A line of a DBC statement inside a string: the string is an unclosed quote, not a
comment spanning lines (it must not swallow the statements after it)."""


def _lines_inside_strings(text: str, line_starts: list[int]) -> set[int]:
    """The lines that begin inside a string spanning lines (a comment's continuation); a
    string whose lines are DBC statements is an unclosed quote and counts for none."""
    inside: set[int] = set()
    for match in _STRING_OR_COMMENT.finditer(text):
        if "\n" in match.group() and not _SWALLOWED.search(match.group()):
            first = bisect.bisect_right(line_starts, match.start())
            last = bisect.bisect_right(line_starts, match.end() - 1)
            inside.update(range(first, last))
    return inside


def _statements(lines: list[str], inside: set[int]) -> list[_Statement]:
    """Split the lines into statements: one begins at a line whose first word is a DBC
    keyword, outside a string and outside the NS_ list (whose lines are keywords)."""
    starts: list[tuple[int, str]] = []
    in_names = False
    for i, line in enumerate(lines):
        if i in inside:
            continue
        if in_names:
            if not _NS_END.match(line):
                continue
            in_names = False
        match = _FIRST_WORD.match(line)
        if match and match.group(1) in _STATEMENT_KINDS:
            starts.append((i, match.group(1)))
            in_names = match.group(1) == "NS_"
    statements = []
    for k, (start, kind) in enumerate(starts):
        following = starts[k + 1][0] if k + 1 < len(starts) else len(lines)
        stop = start + 1
        for i in range(start + 1, following):
            stripped = lines[i].strip()
            if i in inside or (stripped and not stripped.startswith("//")):
                stop = i + 1
        statements.append(_referencing(lines, kind, start, stop))
    return statements


def _referencing(lines: list[str], kind: str, start: int, stop: int) -> _Statement:
    """The statement with the frame ID (and name) it names, if it names one."""
    pattern = _REFERENCES.get(kind)
    text = "\n".join(lines[start:stop])
    match = pattern.match(text) if pattern else None
    if match is None:
        named = _UNNUMBERED_BLOCK.match(text) if kind == "BO_" else None
        return _Statement(kind, start, stop, word=named.group(1) if named else None)
    position = match.start("id")
    line = start + text.count("\n", 0, position)
    column = position - (text.rfind("\n", 0, position) + 1)
    return _Statement(kind, start, stop, int(match.group("id")),
                      (line, column, column + len(match.group("id"))),
                      match.groupdict().get("word"))


def _long_names(lines: list[str], statements: list[_Statement]) -> dict[int, str]:
    """SystemMessageLongSymbol of each frame ID: the name cantools gives the message."""
    names = {}
    for statement in statements:
        if statement.kind == "BA_" and statement.frame is not None:
            match = _LONG_NAME.match("\n".join(lines[statement.start:statement.stop]))
            if match:
                names[statement.frame] = match.group(2).replace('\\"', '"')
    return names


@dataclass
class _Edits:
    """Line edits collected over one pass, applied at once (indices stay valid)."""

    replaced: dict[int, str] = field(default_factory=dict)
    removed: set[int] = field(default_factory=set)

    def replace(self, line: int, text: str) -> None:
        self.replaced[line] = text

    def remove(self, statement: _Statement) -> None:
        self.removed.update(range(statement.start, statement.stop))

    def drop_message(self, index: _Index, block: _Statement) -> None:
        """Remove a BO_ block and, unless another BO_ has its ID, what names that ID."""
        self.remove(block)
        if block.frame is not None and len(index.blocks[block.frame]) == 1:
            for reference in index.references.get(block.frame, ()):
                self.remove(reference)

    def apply(self, text: _Text) -> bool:
        """Edit ``text``; False if there was nothing to do. A repair that would remove a
        line of a used message is a ConfigError naming it (its decoding would change)."""
        for line in sorted(self.removed):
            owner = text.protected.get(text.origin[line])
            if owner is not None:
                raise ConfigError(
                    f"{text.source}: line {text.origin[line]}: repairing the DBC would remove "
                    f"this line of message {owner}, which the mapping uses: "
                    f"{text.lines[line].strip()[:120]!r}; fix the DBC around it")
        for line, content in self.replaced.items():
            text.lines[line] = content
        kept = [i for i in range(len(text.lines)) if i not in self.removed]
        text.lines = [text.lines[i] for i in kept]
        text.origin = [text.origin[i] for i in kept]
        return bool(self.replaced or self.removed)


class _Notes:
    """The warnings: the names of what was repaired or left out, by kind of problem."""

    def __init__(self) -> None:
        self._lines: list[str] = []
        self._names: dict[str, list[str]] = {}

    def add(self, kind: str, name: str) -> None:
        self._names.setdefault(kind, []).append(name)

    def add_line(self, line: str) -> None:
        self._lines.append(line)

    def warnings(self, source: str) -> tuple[str, ...]:
        counted = [f"{len(names)} {_KINDS[kind].format(s='' if len(names) == 1 else 's')} "
                   f"({_listed(list(dict.fromkeys(names)), _SHOWN_NAMES)})"
                   for kind, names in self._names.items()]
        return tuple(f"{source}: {line}" for line in [*self._lines, *counted])


def _listed(names: list[str], shown: int) -> str:
    return ", ".join(names[:shown]) + (", ..." if len(names) > shown else "")


# --- loading -----------------------------------------------------------------------------


def _load(text: str, source: str, used: frozenset[str], notes: _Notes) -> LoadedDbc:
    document = _Text.of(text.removeprefix("\ufeff"))
    document.protect(used, source)
    try:
        index = _prepare(document, source, used, notes)
        internal = _load_repairing(document, index, source, used, notes)
        database = _checked_database(internal, source, used, notes)
    except (LookupError, TypeError, AttributeError, ArithmeticError, AssertionError) as exc:
        # text no repair understands (garbage): refused, never a traceback
        raise ConfigError(f"{source}: cannot load DBC: {type(exc).__name__}: {exc}") from None
    return LoadedDbc(database, source, notes.warnings(source))


def _prepare(text: _Text, source: str, used: frozenset[str], notes: _Notes) -> _Index | None:
    """What cantools always refuses and is repaired alike everywhere: 29-bit IDs without
    bit 31, frame IDs beyond 29 bits, numbers without their leading 0. Returns the index
    of the text if it was left as it was."""
    index = _Index(text)
    edits = _Edits()
    _mark_extended(index, edits, source, used, notes)
    for line in range(len(text.lines)):
        if line not in edits.removed:
            _complete_numbers(index, line, edits, notes)
    return None if edits.apply(text) else index


def _mark_extended(index: _Index, edits: _Edits, source: str, used: frozenset[str],
                   notes: _Notes) -> None:
    """opendbc writes 29-bit IDs as plain numbers above 0x7FF: an ID above 0x7FF can only be
    a 29-bit one, so bit 31 is set in its BO_ and in every statement naming it."""
    plain: set[int] = set()
    marked = {frame for frame in index.blocks if frame & _EXTENDED}
    for block in (b for bs in index.blocks.values() for b in bs):
        assert block.frame is not None
        name = index.name(block)
        if name == _INDEPENDENT or block.frame <= 0x7FF:
            continue
        if block.frame & ~_EXTENDED > 0x1FFFFFFF:
            if name in used:
                raise ConfigError(f"{source}: {index.where(block.start)}: message {name} (used by "
                                  f"the mapping) has frame ID {block.frame:#x}, beyond 29 bits")
            edits.drop_message(index, block)
            notes.add("beyond", name)
        elif not block.frame & _EXTENDED and block.frame | _EXTENDED in marked:
            # read as 29-bit it would be another message's frame: left out, never merged
            if name in used:
                raise ConfigError(f"{source}: {index.where(block.start)}: message {name} (used by "
                                  f"the mapping) has frame ID {block.frame:#x} without the "
                                  "29-bit flag, and another message has it with the flag")
            edits.drop_message(index, block)
            notes.add("collides", name)
        elif not block.frame & _EXTENDED:
            plain.add(block.frame)
            notes.add("extended", name)
    for statement in index.statements:
        if statement.frame in plain and statement.frame_at is not None:
            line, begin, end = statement.frame_at
            content = edits.replaced.get(line, index.text.lines[line])
            edits.replace(line, f"{content[:begin]}{statement.frame | _EXTENDED}{content[end:]}")


def _complete_numbers(index: _Index, line: int, edits: _Edits, notes: _Notes) -> None:
    """``.25`` -> ``0.25`` outside strings and comments (cantools reads no such number)."""
    if line in index.inside:
        return
    content = edits.replaced.get(line, index.text.lines[line])
    count = 0

    def complete(match: re.Match[str]) -> str:
        nonlocal count
        if match.group(1) is None:
            return match.group()
        count += 1
        return f"{match.group(1)}0."

    completed = _BARE_FRACTION.sub(complete, content)
    if count:
        edits.replace(line, completed)
        k = index.statement_at[line]
        name = index.name(index.statements[k]) if k >= 0 and index.statements[k].kind == "BO_" \
            else None
        for _ in range(count):
            notes.add("numbers", name or index.where(line))


def _load_repairing(text: _Text, index: _Index | None, source: str, used: frozenset[str],
                    notes: _Notes) -> InternalDatabase:
    """cantools' non-strict load, repairing what it refuses outside the used messages
    (``index``: of ``text`` as it is, None if not built yet)."""
    swept = blocks_swept = False
    for _ in range(_MAX_PASSES):
        edits = _Edits()
        try:
            internal = dbc_format.load_string(text.joined(), strict=False)
        except (ParseError, CantoolsError, ValueError) as exc:
            index = _Index(text)
            if isinstance(exc, ParseError) and not swept:
                swept = True
                _sweep(index, edits, source, used, notes)
            elif isinstance(exc, CantoolsError) and not blocks_swept:
                blocks_swept = True
                _sweep_messages(index, edits, source, used, notes)
            _repair(index, edits, exc, source, used, notes)
        except (LookupError, TypeError, AttributeError, ArithmeticError) as exc:
            raise ConfigError(f"{source}: cannot load DBC: {type(exc).__name__}: {exc}") from None
        else:
            index = index or _Index(text)
            if not _repair_last(index, edits, source, used, notes):
                return internal
        if not edits.apply(text):
            raise AssertionError("a repair made no edit")  # each repair edits or raises
        index = None
    raise ConfigError(f"{source}: cannot load DBC: still refused after {_MAX_PASSES} repairs")


def _repair_last(index: _Index, edits: _Edits, source: str, used: frozenset[str],
                 notes: _Notes) -> bool:
    """cantools (textparser) silently skips an incomplete last statement (e.g. a VAL_
    without its ';', an SG_ without its receiver): repair it as if it had refused it.
    True if there was something to repair."""
    last = index.statements[-1] if index.statements else None
    if last is None or last.kind == "NS_":
        return False
    text = index.text_of(last)
    error = _parse_error(text)
    if error is None:
        return False
    line = last.start + text.count("\n", 0, error.offset)
    _repair_statement(index, edits, last, line, error, source, used, notes)
    return True


def _repair(index: _Index, edits: _Edits, exc: Exception, source: str,
            used: frozenset[str], notes: _Notes) -> None:
    """Repair what cantools' error names (unless a sweep already repaired something)."""
    if edits.replaced or edits.removed:
        return
    if isinstance(exc, ParseError):
        _repair_at(index, edits, exc, source, used, notes)
    elif isinstance(exc, CantoolsError):
        _repair_message(index, edits, exc, source, used, notes)
    elif isinstance(exc, ValueError):
        _remove_unused(index, edits, exc, source, used, notes)


@functools.cache
def _statement_parser() -> Parser | None:
    """cantools' own DBC grammar, built once, to parse one statement at a time (None with a
    cantools that does not expose it: then one repair per pass)."""
    try:
        base: type[Parser] = importlib.import_module(
            "cantools.database.can.formats.dbc.dbc_loader").DbcParser
    except (ImportError, AttributeError):  # a cantools that keeps its parser elsewhere
        return None

    class StatementParser(base):  # type: ignore[valid-type,misc]
        def __init__(self) -> None:
            self._grammar: Grammar = super().grammar()

        def grammar(self) -> Grammar:
            return self._grammar

    parser: Parser = StatementParser()
    return parser


def _parse_error(text: str) -> ParseError | None:
    """cantools' parse error of one statement, None if it parses. A statement follows it:
    textparser accepts an incomplete last statement whose tokens ran out (it skips it)."""
    parser = _statement_parser()
    try:
        if parser is not None:
            parser.parse(text + _FOLLOWING)
    except ParseError as exc:
        return ParseError(text, min(exc.offset, len(text)))
    return None


def _sweep(index: _Index, edits: _Edits, source: str, used: frozenset[str],
           notes: _Notes) -> None:
    """Parse every statement on its own (cantools' grammar): all syntax errors at once."""
    for statement in index.statements:
        if statement.kind == "NS_" or statement.start in edits.removed:
            continue  # NS_: its list ends only at the next statement
        text = index.text_of(statement)
        error = _parse_error(text)
        if error is not None:
            line = statement.start + text.count("\n", 0, error.offset)
            _repair_statement(index, edits, statement, line, error, source, used, notes)


def _repair_at(index: _Index, edits: _Edits, exc: ParseError, source: str,
               used: frozenset[str], notes: _Notes) -> None:
    """Repair the statement cantools' error points into; at the first word of a statement
    it reads, the one before it is incomplete (a missing ';')."""
    line = bisect.bisect_right(index.line_starts, exc.offset) - 1
    k = index.statement_at[line] if 0 <= line < len(index.statement_at) else -1
    if k < 0:
        raise ConfigError(f"{source}: cannot load DBC: {exc}")
    statement = index.statements[k]
    first = index.line_starts[statement.start] + len(index.text.lines[statement.start]) \
        - len(index.text.lines[statement.start].lstrip())
    if exc.offset == first and statement.kind in _GRAMMAR_KINDS and k > 0:
        statement = index.statements[k - 1]
        line = statement.stop - 1
    _repair_statement(index, edits, statement, line, exc, source, used, notes)


def _repair_statement(index: _Index, edits: _Edits, statement: _Statement, line: int,
                      exc: ParseError, source: str, used: frozenset[str], notes: _Notes) -> None:
    """A comment is completed or dropped (comments never matter for decoding); another
    statement is dropped unless it belongs to a used message: then a ConfigError."""
    where = index.where(line)
    if statement.kind == "CM_":
        if not _complete_semicolon(index, edits, statement):
            edits.remove(statement)
            notes.add("comment", where)
        else:
            notes.add("semicolon", where)
        return
    if statement.kind in _OTHER_KINDS:
        edits.remove(statement)
        notes.add("unread", f"{statement.kind} at {where}")
        return
    owner = index.owner(statement, used)
    if owner is not None:
        quoted = index.text.lines[line].strip()[:160]
        what = "" if statement.kind == "BO_" else f"a {statement.kind} statement of "
        raise ConfigError(f"{source}: {where}: {what}message {owner} (used by the mapping) "
                          f"cannot be parsed: {quoted!r} ({_column(exc)})")
    if statement.kind == "BO_":
        edits.drop_message(index, statement)
        notes.add("unparsed", f"{index.name(statement)} at {where}")
    else:
        edits.remove(statement)
        notes.add("statement", f"{statement.kind} at {where}")


def _column(exc: ParseError) -> str:
    return f"cantools: invalid syntax at column {exc.column}"


def _complete_semicolon(index: _Index, edits: _Edits, statement: _Statement) -> bool:
    """Add the ';' a comment lacks, if that makes it parse."""
    last = index.text.lines[statement.stop - 1]
    body = last.rstrip(" \t\r")
    if body.endswith(";"):
        return False
    completed = f"{body};{last[len(body):]}"
    lines = [*index.text.lines[statement.start:statement.stop - 1], completed]
    if _statement_parser() is None or _parse_error("\n".join(lines)) is not None:
        return False
    edits.replace(statement.stop - 1, completed)
    return True


_HEADER = 'VERSION ""\nBS_:\nBU_:\n'
"""What a BO_ block needs around it to be loaded on its own."""


def _sweep_messages(index: _Index, edits: _Edits, source: str, used: frozenset[str],
                    notes: _Notes) -> None:
    """Load every BO_ block on its own: every message cantools refuses to build at once (one
    full parse per refused message made a DBC of thousands of messages take minutes)."""
    for block in (b for bs in index.blocks.values() for b in bs):
        try:
            dbc_format.load_string(_HEADER + index.text_of(block), strict=False)
        except CantoolsError as exc:
            if _IN_MESSAGE.search(str(exc)):
                _repair_message(index, edits, exc, source, used, notes)
        except (ParseError, ValueError, LookupError, TypeError, AttributeError,
                ArithmeticError):
            continue  # not this sweep's kind of problem: the passes see it


def _repair_message(index: _Index, edits: _Edits, exc: CantoolsError, source: str,
                    used: frozenset[str], notes: _Notes) -> None:
    """A message cantools refuses to build (e.g. a signal of length 0): left out unless used."""
    match = _IN_MESSAGE.search(str(exc))
    block = index.block_named(match.group(1)) if match else None
    if match is None or block is None:
        raise ConfigError(f"{source}: cannot load DBC: {exc}")
    name = match.group(1)
    if name in used:
        raise ConfigError(f"{source}: {index.where(block.start)}: message {name} (used by the "
                          f"mapping): {exc}")
    edits.drop_message(index, block)
    notes.add("refused", name)


def _remove_unused(index: _Index, edits: _Edits, exc: ValueError, source: str,
                   used: frozenset[str], notes: _Notes) -> None:
    """Remove the VAL_ / SIG_VALTYPE_ statements that name no signal; in a used message
    that is a ConfigError (its misspelt value table or type would be lost silently)."""
    if not _UNUSED.match(str(exc)):
        raise ConfigError(f"{source}: cannot load DBC: {exc}") from None
    for kind, frame, signal in _UNUSED_ENTRY.findall(str(exc)):
        for statement in index.references.get(int(frame), ()):
            if statement.kind == kind and statement.word == signal:
                owner = index.owner(statement, used)
                if owner is not None:
                    raise ConfigError(
                        f"{source}: {index.where(statement.start)}: {kind} {frame} {signal} "
                        f"names no signal of message {owner} (used by the mapping); expected "
                        f"one of its signals") from None
                edits.remove(statement)
                notes.add(kind, f"{signal} of {_frame_name(index, int(frame))}")
    if not edits.removed:
        raise ConfigError(f"{source}: cannot load DBC: {exc}") from None


def _frame_name(index: _Index, frame: int) -> str:
    """The message with a DBC frame ID, or the ID (11-bit 0x123, 29-bit 0x12345678x)."""
    blocks = index.blocks.get(frame)
    if blocks:
        return index.name(blocks[0])
    return f"{frame & ~_EXTENDED:#x}{'x' if frame & _EXTENDED else ''}"


# --- the messages --------------------------------------------------------------------------


def _checked_database(internal: InternalDatabase, source: str, used: frozenset[str],
                      notes: _Notes) -> Database:
    """The messages that pass cantools' strict checks and have their own frame identity and
    name; a used message that does not is a ConfigError."""
    identities = _groups(internal.messages, _identity)
    names = _groups(internal.messages, lambda m: m.name)
    kept = []
    for message in internal.messages:
        problem = (_strict_problem(message) or _shared_identity(identities[_identity(message)])
                   or _shared_name(names[message.name]))
        if problem is None:
            if message.length > CLASSIC_LENGTH:  # only CAN FD carries it (module docstring)
                message.is_fd = True
            kept.append(message)
        elif message.name in used:
            raise ConfigError(f"{source}: message {message.name} (used by the mapping): "
                              f"{problem[1]}")
        else:
            notes.add(problem[0], message.name)
    return Database(messages=kept, nodes=internal.nodes, buses=internal.buses,
                    version=internal.version, dbc_specifics=internal.dbc, strict=False)


def _strict_problem(message: Message) -> tuple[str, str] | None:
    """(kind, cantools' text) of a message its strict checks refuse: overlapping signals or
    one outside the message. refresh(strict=True) builds the same codecs as the non-strict
    load, then checks; the Database built from the kept messages refreshes them non-strict."""
    try:
        message.refresh(strict=True)
    except CantoolsError as exc:
        text = str(exc)
        kind = ("overlapping" if "overlapping" in text else "outside" if "does not fit" in text
                else "strict")
        return kind, text
    return None


def _identity(message: Message) -> tuple[int, bool]:
    """A frame's identity on the bus: its ID and whether it is a 29-bit one."""
    return message.frame_id, bool(message.is_extended_frame)


def _groups(messages: list[Message], key: Callable[[Message], object]) -> dict[object, list[Message]]:
    groups: dict[object, list[Message]] = {}
    for message in messages:
        groups.setdefault(key(message), []).append(message)
    return groups


def _shared_identity(group: list[Message]) -> tuple[str, str] | None:
    if len(group) < 2:
        return None
    frame, extended = _identity(group[0])
    names = [m.name for m in group]
    listed = " and ".join(names) if len(names) == 2 else ", ".join(names)
    return "identity", (f"messages {listed} share the "
                        f"{'29' if extended else '11'}-bit frame ID {frame:#x}; every frame ID "
                        "must belong to one message")


def _shared_name(group: list[Message]) -> tuple[str, str] | None:
    if len(group) < 2:
        return None
    return "name", (f"{len(group)} messages are named {group[0].name} (frame IDs "
                    f"{', '.join(f'{m.frame_id:#x}' for m in group)}); a name must be unique")
